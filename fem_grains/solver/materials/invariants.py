"""Stress invariants of Voigt stress rows ``[xx, yy, zz, yz, xz, xy]`` (tensor shear components).

``I1 = tr sigma``, ``J2 = s : s / 2`` with ``s`` the deviator, and the von Mises stress
``q = sqrt(3 J2) = sqrt(3/2 s : s)``: the equivalent stress of the J2 yield surface
(:mod:`fem_grains.solver.materials.j2`) and of the field output. SI units (Pa).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = ["stress_invariants", "von_mises"]


def von_mises(sigma: np.ndarray) -> np.ndarray:
    """Von Mises equivalent stress ``sqrt(3/2 s:s)`` of stress rows (n, 6), tensor shear."""
    s = np.asarray(sigma, dtype=np.float64)
    mean = s[:, :3].sum(axis=1, keepdims=True) / 3.0
    d = s[:, :3] - mean
    return np.sqrt(1.5 * ((d * d).sum(axis=1) + 2.0 * (s[:, 3:] ** 2).sum(axis=1)))


def stress_invariants(sigma: npt.ArrayLike) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray]:
    """First stress invariant, second deviatoric invariant and von Mises stress.

    Parameters
    ----------
    sigma : (m, 6) array
        Stress rows ``[xx, yy, zz, yz, xz, xy]`` (tensor shear components), Pa.

    Returns
    -------
    I1 : (m,) array
        ``tr sigma``, Pa.
    J2 : (m,) array
        ``s : s / 2`` with s the deviator, Pa^2.
    von_mises : (m,) array
        ``sqrt(3 J2)``, Pa.
    """
    s = np.asarray(sigma, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 6:
        raise InputError(f"stress must have shape (m, 6), got {s.shape}")
    vm = von_mises(s)
    return s[:, :3].sum(axis=1), vm * vm / 3.0, vm
