"""Time integration: the explicit central-difference loop (Eqs. 3-2 to 3-4), its stable step
(Eq. 3-5) and the energy ledger (Eq. 3-6)."""

from fem_grains.solver.time.explicit import Energies, ExplicitSolver, History, Settings
from fem_grains.solver.time.stability import (
    ContactMassScaling,
    MassScaling,
    StableStep,
    contact_mass_scaling,
    critical_time_step,
    element_frequencies,
    selective_mass_scaling,
)

__all__ = [
    "ContactMassScaling",
    "Energies",
    "ExplicitSolver",
    "History",
    "MassScaling",
    "Settings",
    "StableStep",
    "contact_mass_scaling",
    "critical_time_step",
    "element_frequencies",
    "selective_mass_scaling",
]
