"""Helpers shared by the material tests: single-point strain paths and tensor algebra.

Rows are ``[xx, yy, zz, yz, xz, xy]`` tensor components, as in :mod:`fem_grains.solver.materials`.
"""

from __future__ import annotations

import numpy as np

from fem_grains.solver.materials import LinearElastic, MaterialState

_IDX = ((0, 5, 4), (5, 1, 3), (4, 3, 2))


def to_matrix(rows: np.ndarray) -> np.ndarray:
    """(n, 6) rows to (n, 3, 3) symmetric tensors."""
    rows = np.atleast_2d(rows)
    return rows[:, np.array(_IDX)]


def to_rows(mats: np.ndarray) -> np.ndarray:
    """(n, 3, 3) symmetric tensors to (n, 6) rows."""
    return np.stack([mats[:, 0, 0], mats[:, 1, 1], mats[:, 2, 2],
                     mats[:, 1, 2], mats[:, 0, 2], mats[:, 0, 1]], axis=1)


def ddot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise double contraction a:b of symmetric tensors stored as rows."""
    return (a[:, :3] * b[:, :3]).sum(axis=1) + 2.0 * (a[:, 3:] * b[:, 3:]).sum(axis=1)


def hooke(mat: LinearElastic, eps_e: np.ndarray) -> np.ndarray:
    """Reference isotropic Hooke law written independently of the compiled kernel."""
    tr = eps_e[:, :3].sum(axis=1, keepdims=True)
    sig = 2.0 * mat.mu * eps_e
    sig[:, :3] += mat.lam * tr
    return sig


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random proper rotation matrices (QR of Gaussian matrices, sign-fixed)."""
    q, r = np.linalg.qr(rng.standard_normal((n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    det = np.linalg.det(q)
    q[det < 0, :, 0] *= -1.0
    return q


def uniaxial_stress_point(mat, state: MaterialState, exx: float, lateral: float) -> tuple:
    """Stress at one point for axial strain ``exx`` with the lateral strains making syy = szz = 0.

    The lateral strain ``l = eps_yy = eps_zz`` (equal by symmetry, shear zero) is found by a
    secant iteration on ``sigma_yy(l) = 0``, each trial evaluated on a copy of the state, to
    machine precision (it stops when the residual is zero or stops decreasing).

    Returns
    -------
    (sigma (6,), lateral strain, updated state)
    """

    def residual(lat: float):
        st = state.copy()
        eps = np.array([[exx, lat, lat, 0.0, 0.0, 0.0]])
        sig = mat.stress(eps, st)
        return sig[0, 1], sig[0], st

    slope = 2.0 * (mat.lam + mat.mu)  # elastic d sigma_yy / d l
    l0 = lateral
    r0, sig0, st0 = residual(l0)
    best = (abs(r0), l0, sig0, st0)
    l1 = l0 - r0 / slope
    for _ in range(60):
        r1, sig1, st1 = residual(l1)
        if abs(r1) < best[0]:
            best = (abs(r1), l1, sig1, st1)
        if r1 == 0.0 or r1 == r0 or l1 == l0:
            break
        l0, l1, r0 = l1, l1 - r1 * (l1 - l0) / (r1 - r0), r1
    _, lat, sig, st = best
    state.eps_p[...] = st.eps_p
    state.alpha[...] = st.alpha
    state.w_plastic[...] = st.w_plastic
    return sig, lat, state
