"""Coulomb friction with an elastic stick predictor and return to the slip cone.

Plain arrays in, arrays out; vectorised over contacts with numba.  Sign convention: ``ft`` is
the tangential force *on the slave* (the node) from the master (triangle or rigid surface);
``du_t`` is the tangential increment of the slave's displacement relative to the master's
material point under it.

The law (a regularised Coulomb law, the penalty form of the thesis's "Coulomb friction in the
tangential direction", ch. 3.2.3 and 4.2; the sliding limit is the mu F_N of Eq. 4-3):

* stick predictor: ``ft_trial = ft_old - k_t du_t`` (elastic tangential spring ``k_t``);
* slip cone: ``|ft| <= mu fn``; if the trial force lies outside, return radially to the cone,
  ``ft = mu fn ft_trial / |ft_trial|``;
* plastic slip increment ``du_p = du_t + (ft - ft_old) / k_t`` and frictional dissipation
  ``dD = -ft . du_p = mu fn (|ft_trial| - mu fn) / k_t >= 0`` (zero while sticking);
* ``fn = 0`` (separated) gives ``ft = 0``; ``mu = 0`` gives ``ft = 0`` exactly.

The return mapping is exact (for any increment size) in one tangential direction: the
elastic-to-slip transition inside a step is resolved exactly.

:func:`coulomb_one` and :func:`transport_one` are the compiled law on one contact, inlined into
the contact kernels (:func:`fem_grains.solver.contact.penalty.contact_law_one`);
:func:`per_contact` is the check of a per-contact coefficient that every contact entry point
uses.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fem_grains.errors import InputError
from fem_grains.geometry import validate_points

__all__ = [
    "coulomb_update", "transport_tangential", "tangential_energy", "per_contact", "coulomb_one",
    "transport_one",
]


@njit(cache=True, inline="always")
def coulomb_one(f0, f1, f2, d0, d1, d2, fn, kt, mu):
    """The law on one contact (compiled, inlined into other kernels): old force f, tangential
    increment d, normal force fn, stiffness kt, coefficient mu; returns (ft0, ft1, ft2,
    dissipation, slipping)."""
    t0 = f0 - kt * d0
    t1 = f1 - kt * d1
    t2 = f2 - kt * d2
    cap = mu * fn
    if fn <= 0.0 or cap <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, fn > 0.0 and (t0 != 0.0 or t1 != 0.0 or t2 != 0.0)
    tn = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    if tn <= cap:
        return t0, t1, t2, 0.0, False
    s = cap / tn
    return s * t0, s * t1, s * t2, cap * (tn - cap) / kt, True


@njit(cache=True)
def _coulomb_kernel(ft_old, du_t, fn, kt, mu, ft_new, diss, slip):
    for k in range(ft_old.shape[0]):
        a, b, c, d, s = coulomb_one(ft_old[k, 0], ft_old[k, 1], ft_old[k, 2],
                                     du_t[k, 0], du_t[k, 1], du_t[k, 2], fn[k], kt[k], mu[k])
        ft_new[k, 0] = a
        ft_new[k, 1] = b
        ft_new[k, 2] = c
        diss[k] = d
        slip[k] = s


@njit(cache=True, inline="always")
def transport_one(f0, f1, f2, n0, n1, n2):
    """Rotate a tangential force into the plane of unit normal n, keeping its magnitude
    (compiled, inlined into other kernels)."""
    mag2 = f0 * f0 + f1 * f1 + f2 * f2
    if mag2 == 0.0:
        return 0.0, 0.0, 0.0
    fn = f0 * n0 + f1 * n1 + f2 * n2
    p0 = f0 - fn * n0
    p1 = f1 - fn * n1
    p2 = f2 - fn * n2
    pm2 = p0 * p0 + p1 * p1 + p2 * p2
    if pm2 <= 1e-24 * mag2:
        return 0.0, 0.0, 0.0  # history along the new normal: no tangential direction left
    s = np.sqrt(mag2 / pm2)
    return s * p0, s * p1, s * p2


@njit(cache=True)
def _transport_kernel(ft, normal, out):
    for k in range(ft.shape[0]):
        a, b, c = transport_one(ft[k, 0], ft[k, 1], ft[k, 2], normal[k, 0], normal[k, 1], normal[k, 2])
        out[k, 0] = a
        out[k, 1] = b
        out[k, 2] = c


def per_contact(value, k: int, name: str, allow_zero: bool) -> np.ndarray:
    """A contact coefficient (``fn``, ``k_n``, ``k_t``, ``mu``...) as one finite float64 value per
    contact: a scalar is broadcast to ``k`` values, an array must have shape (k,); all values
    > 0 (or >= 0 with ``allow_zero``).  An InputError names ``name`` otherwise."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(k, float(arr))
    if arr.shape != (k,):
        raise InputError(f"{name} must be a scalar or have shape ({k},); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    if allow_zero and np.any(arr < 0):
        raise InputError(f"{name} must be >= 0; min {arr.min()}")
    if not allow_zero and np.any(arr <= 0):
        raise InputError(f"{name} must be > 0; min {arr.min()}")
    return np.ascontiguousarray(arr)


def coulomb_update(
    ft_old: np.ndarray,
    du_t: np.ndarray,
    fn: np.ndarray | float,
    k_t: np.ndarray | float,
    mu: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coulomb friction update: elastic predictor, return to the slip cone.

    Parameters
    ----------
    ft_old : (k, 3) float array
        Tangential force on the slave at the previous step [N], already transported into the
        current tangent plane (:func:`transport_tangential`).
    du_t : (k, 3) float array
        Tangential slip increment of the slave relative to the master over the step [m].
    fn : float or (k,) array
        Normal force magnitude [N] (>= 0; 0 means separated).
    k_t : float or (k,) array
        Tangential penalty stiffness [N/m] (> 0).
    mu : float or (k,) array
        Friction coefficient (>= 0).

    Returns
    -------
    ft : (k, 3) float array
        New tangential force on the slave [N]; ``|ft| <= mu fn``.
    dissipation : (k,) float array
        Frictional dissipation increment [J], ``mu fn (|ft_trial| - mu fn) / k_t`` when
        slipping, 0 when sticking.
    slipping : (k,) bool array
        True where the contact slides (on the cone).
    """
    f0 = validate_points(ft_old, "ft_old")
    d = validate_points(du_t, "du_t")
    k = f0.shape[0]
    if d.shape[0] != k:
        raise InputError(f"du_t has {d.shape[0]} rows, ft_old has {k}")
    fn_a = per_contact(fn, k, "fn", allow_zero=True)
    kt_a = per_contact(k_t, k, "k_t", allow_zero=False)
    mu_a = per_contact(mu, k, "mu", allow_zero=True)
    ft = np.empty((k, 3))
    diss = np.empty(k)
    slip = np.empty(k, dtype=np.bool_)
    _coulomb_kernel(f0, d, fn_a, kt_a, mu_a, ft, diss, slip)
    return ft, diss, slip


def transport_tangential(ft: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Carry tangential history into a new tangent plane (rotate, keep the magnitude).

    The force is projected on the plane of ``normal`` and rescaled to its old length; a force
    that lies along the new normal is dropped (no tangential direction survives).

    Parameters
    ----------
    ft : (k, 3) float array
        Tangential force history [N].
    normal : (k, 3) float array
        Unit normal of the new tangent plane.

    Returns
    -------
    (k, 3) float array
        Transported force [N].
    """
    f = validate_points(ft, "ft")
    n = validate_points(normal, "normal")
    if n.shape != f.shape:
        raise InputError(f"normal has shape {n.shape}, ft has {f.shape}")
    out = np.empty_like(f)
    _transport_kernel(f, n, out)
    return out


def tangential_energy(ft: np.ndarray, k_t: np.ndarray | float) -> float:
    """Elastic energy stored in the tangential penalty springs, sum |ft|^2 / (2 k_t) [J].

    Parameters
    ----------
    ft : (k, 3) float array
        Tangential forces [N].
    k_t : float or (k,) array
        Tangential stiffness [N/m].

    Returns
    -------
    float
        Stored energy [J].
    """
    f = validate_points(ft, "ft")
    kt = per_contact(k_t, f.shape[0], "k_t", allow_zero=False)
    return float(np.sum(np.einsum("ij,ij->i", f, f) / (2.0 * kt)))
