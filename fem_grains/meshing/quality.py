"""Quality of linear tetrahedra: volumes, dihedral angles, radius ratio, element stable step.

All functions take node coordinates ``x`` of shape (n, 3) in metres and cells ``cells`` of shape
(m, 4) (node indices) and are vectorised over cells.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

# Faces of a tetrahedron, each opposite the vertex of the same index, ordered so that the normal
# (b - a) x (c - a) points outward for a positively oriented tetrahedron.
_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
# Edge (i, j) is shared by the faces opposite the two other vertices (k, l).
_EDGE_FACES = np.array([[2, 3], [1, 3], [1, 2], [0, 3], [0, 2], [0, 1]])


def _corners(x: npt.NDArray, cells: npt.NDArray) -> npt.NDArray:
    x = np.asarray(x, dtype=np.float64)
    cells = np.asarray(cells)
    if x.ndim != 2 or x.shape[1] != 3 or cells.ndim != 2 or cells.shape[1] != 4:
        raise InputError(f"expected x (n, 3) and cells (m, 4), got {x.shape} and {cells.shape}")
    return x[cells]  # (m, 4, 3)


def tet_volumes(x: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Signed volumes (m^3); negative for an inverted (negatively oriented) cell."""
    p = _corners(x, cells)
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def _face_normals(p: npt.NDArray) -> npt.NDArray:
    f = p[:, _FACES]  # (m, 4, 3, 3)
    return np.cross(f[:, :, 1] - f[:, :, 0], f[:, :, 2] - f[:, :, 0])  # (m, 4, 3), |n| = 2 area


def dihedral_angles(x: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Six interior dihedral angles of each cell, in degrees, shape (m, 6)."""
    p = _corners(x, cells)
    n = _face_normals(p)
    n /= np.linalg.norm(n, axis=2, keepdims=True) + 1e-300
    cos = np.einsum("mek,mek->me", n[:, _EDGE_FACES[:, 0]], n[:, _EDGE_FACES[:, 1]])
    return 180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def radius_ratio(x: npt.ArrayLike, cells: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Normalised radius ratio 3 r_in / r_circ: 1 for the regular tetrahedron, 0 for a flat one."""
    p = _corners(x, cells)
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    vol = np.abs(det) / 6.0
    area = 0.5 * np.linalg.norm(_face_normals(p), axis=2).sum(axis=1)
    r_in = 3.0 * vol / area
    num = (
        np.sum(a * a, axis=1)[:, None] * np.cross(b, c)
        + np.sum(b * b, axis=1)[:, None] * np.cross(c, a)
        + np.sum(c * c, axis=1)[:, None] * np.cross(a, b)
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        r_circ = np.linalg.norm(num, axis=1) / np.abs(2.0 * det)
        out = 3.0 * r_in / r_circ
    return np.nan_to_num(out, nan=0.0, posinf=0.0)


def check_cells(
    x: npt.ArrayLike,
    cells: npt.ArrayLike,
    cell_body: npt.ArrayLike | None = None,
    rel_tol: float = 1e-10,
) -> npt.NDArray[np.float64]:
    """Raise :class:`InputError` on a non-finite node, an inverted or a zero-volume cell.

    Parameters
    ----------
    x, cells
        Node coordinates (n, 3) in metres and cells (m, 4).
    cell_body
        Body id of each cell, named in the message.
    rel_tol
        A cell whose volume is below ``rel_tol`` times the mean volume counts as zero.

    Returns
    -------
    numpy.ndarray
        The (positive) cell volumes, m^3.
    """
    x = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        bad = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
        raise InputError(f"mesh has {bad.size} node(s) with non-finite coordinates (first: node {bad[0]})")
    vol = tet_volumes(x, cells)
    if vol.size == 0:
        raise InputError("mesh has no cells")
    scale = np.mean(np.abs(vol))
    bad = np.flatnonzero(vol <= rel_tol * scale)
    if bad.size:
        first = bad[np.argmin(vol[bad])]
        kind = "inverted" if vol[first] < 0 else "zero-volume"
        where = "" if cell_body is None else f" of body {int(np.asarray(cell_body)[first])}"
        raise InputError(
            f"mesh has {bad.size} inverted or zero-volume cell(s); worst: {kind} cell {int(first)}{where} "
            f"with volume {vol[first]:.3e} m^3 (mean {scale:.3e} m^3)"
        )
    return vol


def p1_gradients(x: npt.ArrayLike, cells: npt.ArrayLike) -> tuple[npt.NDArray, npt.NDArray]:
    """Shape-function gradients of P1 tetrahedra.

    Returns
    -------
    grads : numpy.ndarray
        (m, 4, 3): d N_a / d x_j of each cell (1/m).
    vol : numpy.ndarray
        (m,) signed volumes (m^3).
    """
    p = _corners(x, cells)
    jac = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)  # dx/dxi
    vol = np.linalg.det(jac) / 6.0
    inv = np.linalg.inv(jac)  # dxi/dx, (m, 3, 3)
    ref = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    grads = np.einsum("ak,mkj->maj", ref, inv)
    return grads, vol


def element_max_frequency(
    x: npt.ArrayLike, cells: npt.ArrayLike, E: float, nu: float, rho: float
) -> npt.NDArray[np.float64]:
    """Largest eigenfrequency omega_max (rad/s) of each P1 element with its lumped mass.

    The element stiffness K_e (12 x 12) and lumped mass rho V / 4 per node give
    omega_max^element of Eq. 3-5 exactly (a generalised eigenproblem per element).
    """
    grads, vol = p1_gradients(x, cells)
    vol = np.abs(vol)
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    # K_e[a i, b j] = V (lam g_ai g_bj + mu g_aj g_bi + mu delta_ij g_a . g_b)
    gg = np.einsum("mak,mbk->mab", grads, grads)
    k = (
        lam * np.einsum("mai,mbj->maibj", grads, grads)
        + mu * np.einsum("maj,mbi->maibj", grads, grads)
        + mu * np.einsum("mab,ij->maibj", gg, np.eye(3))
    ) * vol[:, None, None, None, None]
    k = k.reshape(-1, 12, 12)
    m_node = rho * vol / 4.0
    lam_max = np.linalg.eigvalsh(k)[:, -1] / m_node
    return np.sqrt(np.maximum(lam_max, 0.0))


def element_stable_dt(
    x: npt.ArrayLike, cells: npt.ArrayLike, E: float, nu: float, rho: float
) -> npt.NDArray[np.float64]:
    """Element-by-element stable step 2 / omega_max^element of Eq. 3-5 (s), per cell.

    The minimum over cells is a conservative bound of the global stable step (on gmsh meshes
    3-5x below the global value, see :func:`fem_grains.solver.time.stability.critical_time_step`).
    """
    return 2.0 / element_max_frequency(x, cells, E, nu, rho)


def quality_summary(x: npt.ArrayLike, cells: npt.ArrayLike, worst: int = 5) -> dict:
    """Mesh quality figures: counts, dihedral angle and radius ratio extremes, worst cells."""
    dih = dihedral_angles(x, cells)
    rr = radius_ratio(x, cells)
    vol = tet_volumes(x, cells)
    min_dih = dih.min(axis=1)
    order = np.argsort(min_dih)[:worst]
    return {
        "n_cells": int(len(vol)),
        "n_nodes": int(np.unique(np.asarray(cells)).size),
        "volume_m3": float(np.sum(vol)),
        "min_dihedral_deg": float(min_dih.min()),
        "max_dihedral_deg": float(dih.max()),
        "min_radius_ratio": float(rr.min()),
        "mean_radius_ratio": float(rr.mean()),
        "worst_cells": [
            {"cell": int(c), "min_dihedral_deg": float(min_dih[c]), "radius_ratio": float(rr[c])} for c in order
        ],
    }
