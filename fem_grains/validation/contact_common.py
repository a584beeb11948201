"""Shared pieces of the contact validation cases (ch. 4.2): the sphere's parameters, meshes, curve errors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.framework import param

#: Help texts shared by the cases' mesh options.
MR_HELP = "meshing ratio MR = s/2R (Eq. 4-1)"
H_CONTACT_HELP = "element size at the contact (m, or e.g. '6um'); default about a/8"
REFINE_RADIUS_HELP = "radius of the refined zone at the pole"


@dataclass
class SphereParams:
    """The elastic sphere of the contact cases (SI units; Table 4-1 defaults).

    Attributes
    ----------
    E, nu, rho, R
        Young's modulus (Pa), Poisson's ratio, density (kg/m^3), radius (m).
    """

    E: float = param(63e9, "Young's modulus (Pa, or e.g. '63GPa')", unit="pressure", check="positive")
    nu: float = param(0.22, "Poisson's ratio", check=(-1.0, 0.5))
    rho: float = param(2500.0, "density (kg/m^3)", check="positive")
    R: float = param(1.1e-3, "sphere radius (m, or e.g. '1.1mm')", unit="length", check="positive")


@dataclass
class ContactSphereParams(SphereParams):
    """A sphere pressed on a flat at a normal force (the friction cases), SI units.

    Attributes
    ----------
    mu
        Friction coefficient.
    Fn
        Normal force (N).
    mr
        Meshing ratio MR = s/2R (Eq. 4-1) away from the contact.
    h_contact
        Element size at the contact (m); default a / 8 (a: Hertz contact radius at Fn).
    penalty_scale, tangential_scale
        Platen penalty scale s (k_n = s E A_i^2 / V_i) and k_t / k_n of its stick springs.
    approach_periods, hold_periods
        The platen's approach (prescribed) and its hold at Fn (servo), in wave transit times 2R/c_d.
    """

    mu: float = param(0.22, "friction coefficient", check="nonneg")
    Fn: float = param(5.0, "normal force (N)", check="positive")
    mr: float = param(0.09, MR_HELP, check=(0.0, 1.0))
    h_contact: float | None = param(None, H_CONTACT_HELP, unit="length", check="positive")
    penalty_scale: float = param(4.0, "platen penalty scale s", check="positive")
    tangential_scale: float = param(4.0, "stick spring k_t / k_n", check="positive")
    approach_periods: float = param(12.0, check="positive")
    hold_periods: float = param(6.0, check="positive")

    def hertz(self) -> tuple[float, float]:
        """(contact radius a, approach delta_n) of Hertz at Fn (Eq. 4-2), sphere on a rigid flat
        (a case with another contact overrides this)."""
        from fem_grains import theory

        a = float(theory.hertz_contact_radius(self.Fn, self.R, self.E, self.nu))
        return a, a * a / self.R

    @property
    def contact_size(self) -> float:
        """Element size at the contact: ``h_contact``, default a / 8."""
        return self.h_contact if self.h_contact is not None else self.hertz()[0] / 8.0


def validate_friction(mu: float, needs: str) -> None:
    """InputError unless mu > 0; ``needs`` names what mu = 0 leaves nothing of."""
    if not mu > 0:
        raise InputError(f"this case needs mu > 0 (--mu; with mu = 0 there is {needs})")


def validate_core(r_core: float | None, R: float) -> None:
    """InputError unless a given rigid core radius lies in (0, R)."""
    if r_core is not None and not (0 < r_core < R):
        raise InputError(f"the rigid core must be smaller than its sphere: r_core = {r_core} m, R = {R} m")


def mirror_z(x: npt.NDArray, cells: npt.NDArray, z0: float = 0.0) -> tuple[npt.NDArray, npt.NDArray]:
    """Mirror a tet mesh about the plane z = z0 (cells re-oriented positively)."""
    from fem_grains.meshing.primitives import orient_positive

    y = np.array(x, dtype=np.float64, copy=True)
    y[:, 2] = 2.0 * z0 - y[:, 2]
    return y, orient_positive(y, cells)


def build_mesh(comm: MPI.Comm, make, partition: str = "graph") -> object:
    """Mesh on rank 0 with ``make() -> (x, cells, body)``, distributed by :func:`from_arrays`
    (``partition``: see there)."""
    from fem_grains.meshing import assembly

    if comm.rank == 0:
        x, cells, body = make()
    else:
        x = cells = body = None
    return assembly.from_arrays(comm, x, cells, body, partition=partition)


def rms_rel(y: npt.NDArray, y_ref: npt.NDArray, scale: float) -> float:
    """RMS of (y - y_ref) / scale; NaN when empty."""
    y, y_ref = np.asarray(y, float), np.asarray(y_ref, float)
    return float(np.sqrt(np.mean(((y - y_ref) / scale) ** 2))) if y.size else float("nan")


def smooth(t: float, t0: float, t1: float) -> float:
    """Smoothstep from 0 at t0 to 1 at t1 (zero rate at both ends): the solver's
    :func:`~fem_grains.solver.boundaries.smoothstep` of (t - t0) / (t1 - t0)."""
    from fem_grains.solver.boundaries import smoothstep

    return smoothstep((t - t0) / (t1 - t0))
