"""Shared pieces of the contact validation cases (ch. 4.2): meshes, curve errors, JSON helpers."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError


def check_common(E: float, nu: float, R: float, mr: float, mu: float | None = None, *, Fn: float | None = None,
                 needs_friction: str | None = None, r_core: float | None = None) -> None:
    """InputError for out-of-range material, size, meshing ratio (Eq. 4-1), friction, normal
    force or rigid core.

    ``needs_friction`` names what mu = 0 would leave nothing of (e.g. "no twisting moment"):
    then mu must be > 0. ``Fn`` (N) must be > 0 when given; a given ``r_core`` (m) must lie in
    (0, R).
    """
    if not (E > 0 and math.isfinite(E)):
        raise InputError(f"E must be > 0, got {E}")
    if not (-1 < nu < 0.5):
        raise InputError(f"nu must be in (-1, 0.5), got {nu}")
    if not (R > 0 and math.isfinite(R)):
        raise InputError(f"R must be > 0, got {R}")
    if not (0 < mr < 1):
        raise InputError(f"MR = s/2R (Eq. 4-1) must be in (0, 1), got {mr}")
    if mu is not None and not (math.isfinite(mu) and mu >= 0):
        raise InputError(f"friction coefficient mu must be >= 0, got {mu}")
    if Fn is not None and not (Fn > 0 and math.isfinite(Fn)):
        raise InputError(f"Fn must be > 0, got {Fn}")
    if needs_friction is not None and not (mu is not None and mu > 0):
        raise InputError(f"this case needs mu > 0 (with mu = 0 there is {needs_friction})")
    if r_core is not None and not (0 < r_core < R):
        raise InputError(f"the rigid core must be smaller than its sphere: r_core = {r_core} m, R = {R} m")


def mirror_z(x: npt.NDArray, cells: npt.NDArray, z0: float = 0.0) -> tuple[npt.NDArray, npt.NDArray]:
    """Mirror a tet mesh about the plane z = z0 (cells re-oriented positively)."""
    from fem_grains.meshing.primitives import orient_positive

    y = np.array(x, dtype=np.float64, copy=True)
    y[:, 2] = 2.0 * z0 - y[:, 2]
    return y, orient_positive(y, cells)


class HertzContactMixin:
    """``hertz()`` and ``contact_size`` of the sphere-on-flat friction cases (needs the fields
    ``Fn``, ``R``, ``E``, ``nu``, ``h_contact``); a case with another contact overrides ``hertz``."""

    def hertz(self) -> tuple[float, float]:
        """(contact radius a, approach delta_n) of Hertz at Fn (Eq. 4-2), sphere on a rigid flat."""
        from fem_grains import theory

        a = float(theory.hertz_contact_radius(self.Fn, self.R, self.E, self.nu))
        return a, a * a / self.R

    @property
    def contact_size(self) -> float:
        """Element size at the contact: ``h_contact``, default a / 8."""
        return self.h_contact if self.h_contact is not None else self.hertz()[0] / 8.0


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
    """Smoothstep from 0 at t0 to 1 at t1 (zero rate at both ends)."""
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def ke_ratio(hist, mask=None) -> float:
    """Largest kinetic / internal energy ratio over the records (where internal > 0)."""
    ke, ie = hist.array("kinetic"), hist.array("internal")
    m = ie > 0.05 * ie.max() if mask is None else mask & (ie > 0)
    return float(np.max(ke[m] / ie[m])) if np.any(m) else 0.0
