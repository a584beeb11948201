"""The explicit multi-body finite-element solver (thesis ch. 3.2.3).

Sub-packages: :mod:`~fem_grains.solver.materials` (constitutive models behind one protocol),
:mod:`~fem_grains.solver.contact`, :mod:`~fem_grains.solver.boundaries`,
:mod:`~fem_grains.solver.time` (the loop, stable step, energies), :mod:`~fem_grains.solver.io`
(checkpoints, fields). This module holds the discrete model and the interaction protocol.
"""

from fem_grains.solver.interaction import Interaction
from fem_grains.solver.model import DiscreteModel, build_model

__all__ = ["DiscreteModel", "Interaction", "build_model"]
