"""Exact solid volume of a tetrahedral mesh inside a convex measurement volume (App. A, issue 18).

The solid fraction of a packing in a measurement volume away from the walls is
phi = V_s / V, V_s the volume of the grains' tetrahedra inside the volume. Cells cut by its
boundary must count by the part inside; here that part is computed exactly by clipping every
tetrahedron against the half-spaces n_k . x <= c_k that bound the (convex) volume, one plane
after the other (Sutherland-Hodgman in 3-D): a tetrahedron cut by a plane leaves

* one vertex inside: the tetrahedron (a, ab, ac, ad) (ab the point where edge a-b crosses);
* two inside (a, b): the wedge a, ac, ad / b, bc, bd;
* three inside (a, b, c): the wedge a, b, c / ad, bd, cd;

and a wedge (a triangular prism with planar sides) is three tetrahedra,
(p0 p1 p2 q0), (p1 p2 q0 q1), (p2 q0 q1 q2). Pieces entirely inside are kept, entirely
outside dropped, so the work grows only with the number of cells the boundary cuts. The
result is exact up to round-off (the pieces' volumes add to the clipped polyhedron's).

A cylinder is measured as the regular ``n_sides``-gon prism inscribed in it
(:func:`polygon_prism_planes`); the prism itself is the measurement volume (its volume
(n/2) r^2 sin(2 pi / n) h is exact), so phi stays exact; with 64 sides its cross-section is
0.9984 of the circle's. SI units (any consistent length unit).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = ["clipped_volume", "polygon_prism_planes", "polygon_prism_volume", "tetra_volumes"]


def tetra_volumes(p: npt.NDArray) -> npt.NDArray[np.float64]:
    """Unsigned volumes of tetrahedra ``p`` (m, 4, 3)."""
    return np.abs(np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])) / 6.0


def polygon_prism_planes(radius: float, z_lo: float, z_hi: float, n_sides: int = 64,
                         centre: tuple[float, float] = (0.0, 0.0)) -> tuple[npt.NDArray, npt.NDArray]:
    """Half-spaces n . x <= c of the regular ``n_sides``-gon prism inscribed in the cylinder of
    ``radius`` about the vertical line through ``centre``, ``z_lo`` <= z <= ``z_hi``:
    normals (n_sides + 2, 3) and offsets (n_sides + 2,)."""
    if not (radius > 0 and z_hi > z_lo and n_sides >= 3):
        raise InputError(f"measurement prism: need radius > 0, z_hi > z_lo and >= 3 sides, got {radius}, "
                         f"{z_lo}..{z_hi}, {n_sides}")
    th = (np.arange(n_sides) + 0.5) * 2 * math.pi / n_sides  # face normals between the vertices
    nrm = np.zeros((n_sides + 2, 3))
    nrm[:n_sides, 0], nrm[:n_sides, 1] = np.cos(th), np.sin(th)
    nrm[n_sides, 2], nrm[n_sides + 1, 2] = 1.0, -1.0
    apothem = radius * math.cos(math.pi / n_sides)
    off = np.empty(n_sides + 2)
    off[:n_sides] = apothem + nrm[:n_sides, 0] * centre[0] + nrm[:n_sides, 1] * centre[1]
    off[n_sides], off[n_sides + 1] = z_hi, -z_lo
    return nrm, off


def polygon_prism_volume(radius: float, z_lo: float, z_hi: float, n_sides: int = 64) -> float:
    """Volume of the prism of :func:`polygon_prism_planes`."""
    return 0.5 * n_sides * radius**2 * math.sin(2 * math.pi / n_sides) * (z_hi - z_lo)


def _cut(p: npt.NDArray, s: npt.NDArray) -> npt.NDArray:
    """Pieces (k, 4, 3) of tetrahedra ``p`` (m, 4, 3) on the side s <= 0 of one plane (s: the
    signed distances of the vertices, (m, 4); every tetrahedron has vertices on both sides)."""
    order = np.argsort(s, axis=1, kind="stable")  # inside (s <= 0) first
    q = np.take_along_axis(p, order[:, :, None], axis=1)
    d = np.take_along_axis(s, order, axis=1)
    n_in = (d <= 0).sum(axis=1)

    def cross(i, j, sel):  # point where edge i-j of the selected tetrahedra crosses the plane
        w = (d[sel, i] / (d[sel, i] - d[sel, j]))[:, None]
        return q[sel, i] + w * (q[sel, j] - q[sel, i])

    out = []
    one = n_in == 1
    if one.any():
        a = q[one, 0]
        out.append(np.stack([a, cross(0, 1, one), cross(0, 2, one), cross(0, 3, one)], axis=1))
    for sel, (p0, p1, p2, q0, q1, q2) in (
            (n_in == 2, (q[n_in == 2, 0], cross(0, 2, n_in == 2), cross(0, 3, n_in == 2),
                         q[n_in == 2, 1], cross(1, 2, n_in == 2), cross(1, 3, n_in == 2))),
            (n_in == 3, (q[n_in == 3, 0], q[n_in == 3, 1], q[n_in == 3, 2],
                         cross(0, 3, n_in == 3), cross(1, 3, n_in == 3), cross(2, 3, n_in == 3)))):
        if sel.any():
            out += [np.stack([p0, p1, p2, q0], axis=1), np.stack([p1, p2, q0, q1], axis=1),
                    np.stack([p2, q0, q1, q2], axis=1)]
    return np.concatenate(out) if out else np.zeros((0, 4, 3))


def clipped_volume(p: npt.ArrayLike, normals: npt.ArrayLike, offsets: npt.ArrayLike) -> float:
    """Volume of the union of tetrahedra ``p`` (m, 4, 3) inside the convex region
    n_k . x <= c_k (``normals`` (K, 3), ``offsets`` (K,)), exact up to round-off (module
    docstring). The tetrahedra must not overlap one another (a mesh)."""
    p = np.asarray(p, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    off = np.asarray(offsets, dtype=np.float64).reshape(-1)
    if p.ndim != 3 or p.shape[1:] != (4, 3) or len(nrm) != len(off):
        raise InputError(f"clipped_volume: need tetrahedra (m, 4, 3) and as many offsets as normals, got "
                         f"{p.shape}, {nrm.shape}, {off.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(nrm)) and np.all(np.isfinite(off))):
        raise InputError("clipped_volume: coordinates and planes must be finite")
    s_all = np.einsum("mvd,kd->mvk", p, nrm) - off  # (m, 4, K)
    inside = (s_all <= 0).all(axis=(1, 2))
    outside = (s_all > 0).all(axis=1).any(axis=1)  # all four vertices beyond one plane
    total = float(tetra_volumes(p[inside]).sum())
    pending = p[~inside & ~outside]  # only the cells the boundary cuts are clipped
    for k in range(len(nrm)):
        if len(pending) == 0:
            break
        s = pending @ nrm[k] - off[k]  # (m, 4)
        keep = (s <= 0).all(axis=1)
        cut = ~keep & (s <= 0).any(axis=1)
        pending = np.concatenate([pending[keep], _cut(pending[cut], s[cut])])
    return total + float(tetra_volumes(pending).sum())
