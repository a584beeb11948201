"""Smooth boundary surface of one grain of a labelled volume (thesis ch. 3.2.2, first stage).

The voxels of a grain are turned into a level function whose zero set is the grain surface:

    phi = G*1_grain - c (1 - w) - 0.5 w - s G*1_others,    w = min(1, 2 (G*1_others + G*1_wall))

``G*`` is a Gaussian filter (sigma in voxels), ``1_grain`` the grain's indicator, ``1_others``
the indicator of every other grain of the crop, ``1_wall`` the outside of the image where the
crop reaches the image border, ``c`` the free iso-level and ``s`` the contact-shrink weight.

* Far from other grains and walls (``w = 0``) the surface is the ``c``-level of the smoothed
  indicator; :func:`volume_matching_level` picks ``c`` so that the enclosed volume matches the
  voxel count plus the volume the later remeshing will cut off.
* Where another grain or a wall is near (``w = 1``) the level is pinned at 0.5, the voxel face
  the two share, whatever ``c`` is.
* At a grain contact the ``-s`` term then pulls the surface back by about
  ``1.25 sigma s / (1 + s)`` voxels (``G*1`` has slope ``1 / (sigma sqrt(2 pi))`` at a face):
  both sides of an image contact recede, and so they start with a small gap instead of an
  overlap, while free surfaces (and the grain volume) are left alone.

Coordinates: voxel ``(i, j, k)`` occupies ``[i, i+1] x [j, j+1] x [k, k+1]`` times the voxel
size, so array axis ``a`` is physical axis ``a`` and the image spans ``[0, shape * voxel]``.
Every function takes the voxel size explicitly and returns metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage as ndi

from fem_grains.errors import InputError
from fem_grains.geometry import triangle_areas, vertex_areas


@dataclass
class GrainField:
    """Smoothed fields of one grain on its crop (padded so the grain never touches the edge).

    Attributes
    ----------
    grain
        Gaussian-smoothed indicator of the grain (float32, crop shape).
    others
        Gaussian-smoothed indicator of the other grains of the crop.
    wall
        Gaussian-smoothed indicator of the rigid walls (the outside of the image on the crop
        sides that are the image border; zeros if none).
    origin
        Physical position (m) of the crop's voxel ``(0, 0, 0)`` corner.
    voxel_size
        Voxel edge length (m).
    n_voxels
        Number of voxels of the grain.
    """

    grain: npt.NDArray[np.float32]
    others: npt.NDArray[np.float32]
    wall: npt.NDArray[np.float32]
    origin: npt.NDArray[np.float64]
    voxel_size: float
    n_voxels: int


def grain_field(
    crop: npt.NDArray[np.integer],
    label: int,
    voxel_size: float,
    origin: npt.ArrayLike,
    sigma: float = 0.8,
    pad: int = 3,
    walls: npt.ArrayLike | None = None,
) -> GrainField:
    """Smoothed indicator fields of grain ``label`` on a labelled crop.

    Parameters
    ----------
    crop
        Labelled sub-volume (0 = void) around the grain.
    label
        The grain's label.
    voxel_size
        Voxel edge (m).
    origin
        Physical position (m) of ``crop[0, 0, 0]``'s lower corner.
    sigma
        Gaussian smoothing (voxels), 0.5 to 2.
    pad
        Void voxels added on every side so that the surface closes (a grain cut by the image
        border gets a flat side there).
    walls
        Six booleans ``(lo0, hi0, lo1, hi1, lo2, hi2)``: crop sides that are the image border.
        The padding there is a rigid wall of the sample box (field ``wall``), to which the
        surface is pinned.

    Returns
    -------
    GrainField
    """
    if crop.ndim != 3:
        raise InputError(f"crop must be 3-D, got shape {crop.shape}")
    if not 0.3 <= sigma <= 3.0:
        raise InputError(f"sigma must be in [0.3, 3] voxels, got {sigma}")
    mine = crop == label
    n = int(mine.sum())
    if n == 0:
        raise InputError(f"label {label} is absent from the crop")
    others = (crop != 0) & ~mine
    width = int(pad) + int(np.ceil(3 * sigma))
    mine = np.pad(mine, width)
    others = np.pad(others, width)
    wall = np.zeros_like(others)
    if walls is not None:
        w = np.asarray(walls, dtype=bool).reshape(3, 2)
        for a in range(3):
            for side in range(2):
                if w[a, side]:
                    sl = [slice(None)] * 3
                    sl[a] = slice(0, width) if side == 0 else slice(others.shape[a] - width, None)
                    wall[tuple(sl)] = True
    g = ndi.gaussian_filter(mine.astype(np.float32), sigma, mode="constant")
    o = ndi.gaussian_filter(others.astype(np.float32), sigma, mode="constant")
    wl = ndi.gaussian_filter(wall.astype(np.float32), sigma, mode="constant") if wall.any() else np.zeros_like(o)
    org = np.asarray(origin, dtype=np.float64) - width * voxel_size
    return GrainField(g, o, wl, org, float(voxel_size), n)


def _to_physical(verts_idx: npt.NDArray, origin: npt.NDArray, voxel_size: float) -> npt.NDArray:
    # marching cubes returns voxel-centre index coordinates; centre of voxel i is (i + 0.5) v
    return origin + (verts_idx + 0.5) * voxel_size


def marching_cubes_surface(
    level_field: npt.NDArray,
    origin: npt.ArrayLike,
    voxel_size: float,
    step: int = 1,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Zero level set of ``level_field`` (positive inside) as a closed, outward triangulation.

    Parameters
    ----------
    level_field
        3-D field, positive inside the grain and negative on every face of the array.
    origin
        Physical position (m) of the array's ``[0, 0, 0]`` voxel's lower corner.
    voxel_size
        Voxel edge (m).
    step
        Marching-cubes step in voxels (1 = full resolution, 2 = a quarter of the triangles).

    Returns
    -------
    verts : (n, 3) float array
        Vertex coordinates (m).
    tris : (m, 3) int array
        Triangles, counter-clockwise seen from outside (normal ``(b-a) x (c-a)`` outward).
    """
    from skimage import measure

    if level_field.max() <= 0:
        raise InputError("the grain's level field has no inside (grain vanished after smoothing)")
    verts, tris, _, _ = measure.marching_cubes(level_field, 0.0, step_size=int(step), allow_degenerate=False)
    x = _to_physical(verts.astype(np.float64), np.asarray(origin, dtype=np.float64), voxel_size)
    tris = tris.astype(np.int64)
    if enclosed_volume(x, tris) < 0:
        tris = tris[:, ::-1].copy()
    return x, tris


def vertex_normals(x: npt.NDArray, tris: npt.NDArray) -> npt.NDArray[np.float64]:
    """Area-weighted unit vertex normals of an outward triangulation."""
    fn = np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]])
    n = np.zeros_like(x)
    for c in range(3):
        np.add.at(n, tris[:, c], fn)
    return n / (np.linalg.norm(n, axis=1, keepdims=True) + 1e-300)


def relax_tangential(x: npt.NDArray, tris: npt.NDArray, iterations: int = 4, weight: float = 0.5) -> npt.NDArray:
    """Tangential Laplacian relaxation: spreads vertices evenly without moving the surface.

    Marching cubes makes near-degenerate triangles where the level passes close to a voxel
    centre; those defeat gmsh's reparametrisation. Each iteration moves every vertex a
    ``weight`` fraction toward the centroid of its neighbours, minus the normal component of
    that move (so the surface does not shrink to first order).
    """
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    i, j = edges[:, 0], edges[:, 1]
    deg = np.bincount(i, minlength=len(x)).astype(np.float64)
    y = x.copy()
    for _ in range(int(iterations)):
        s = np.zeros_like(y)
        for c in range(3):
            s[:, c] = np.bincount(i, y[j, c], minlength=len(y))
        move = s / np.maximum(deg, 1)[:, None] - y
        n = vertex_normals(y, tris)
        move -= np.sum(move * n, axis=1, keepdims=True) * n
        y += weight * move
    return y


def enclosed_volume(x: npt.NDArray, tris: npt.NDArray) -> float:
    """Signed volume (m^3) enclosed by a closed triangulation (divergence theorem)."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _derivatives_at(field: npt.NDArray, idx: npt.NDArray, order: int = 1) -> tuple[npt.NDArray, npt.NDArray]:
    """Gradient (n, 3) and Hessian (n, 3, 3) of ``field`` at index coordinates ``idx`` (n, 3).

    Central differences (step one voxel) of the interpolated field, evaluated only at the
    points: no full-grid derivative arrays.
    """
    f = field.astype(np.float64, copy=False)
    e = np.eye(3)

    def at(offset):
        return ndi.map_coordinates(f, (idx + offset).T, order=order, mode="nearest")

    f0 = at(np.zeros(3))
    plus = [at(e[a]) for a in range(3)]
    minus = [at(-e[a]) for a in range(3)]
    g = np.stack([(plus[a] - minus[a]) / 2.0 for a in range(3)], axis=1)
    hess = np.empty((len(idx), 3, 3))
    for a in range(3):
        hess[:, a, a] = plus[a] - 2.0 * f0 + minus[a]
        for b in range(a + 1, 3):
            d = (at(e[a] + e[b]) - at(e[a] - e[b]) - at(-e[a] + e[b]) + at(-e[a] - e[b])) / 4.0
            hess[:, a, b] = hess[:, b, a] = d
    return g, hess


def principal_curvatures(
    field: npt.NDArray, points: npt.NDArray, origin: npt.ArrayLike, voxel_size: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Principal curvatures (1/m) of the level sets of ``field`` at physical ``points``.

    The shape operator of a level set is ``-P H P / |grad f|`` with ``H`` the Hessian and
    ``P = I - n n^T`` the tangent projector, ``n = -grad f / |grad f|`` the outward normal of a
    field that is larger inside; its two non-zero eigenvalues are the principal curvatures,
    positive where the surface is convex.

    Returns
    -------
    k1, k2 : (n,) float arrays
        Larger and smaller principal curvature (1/m).
    """
    idx = (np.asarray(points) - np.asarray(origin)) / voxel_size - 0.5  # index coordinates
    g, hess = _derivatives_at(field, idx)
    norm = np.linalg.norm(g, axis=1) + 1e-30
    n = g / norm[:, None]
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    shape_op = np.einsum("nij,njk,nkl->nil", proj, hess, proj) / norm[:, None, None]
    ev = np.linalg.eigvalsh(shape_op)  # ascending; the one along n is ~0
    # drop the eigenvalue closest to zero (the normal direction); the field grows inward so
    # -H/|g| is positive on convex parts
    order = np.argsort(np.abs(ev), axis=1)
    k = -np.take_along_axis(ev, order[:, 1:], axis=1) / voxel_size
    return np.max(k, axis=1), np.min(k, axis=1)


def curvature_sizes(
    k1: npt.NDArray,
    k2: npt.NDArray,
    chord_tol: float,
    size_min: float,
    size_max: float,
) -> npt.NDArray[np.float64]:
    """Target edge length (m) from curvature: chord deviation ``h^2 kappa / 8 <= chord_tol``.

    A chord of length ``h`` on a curve of curvature ``kappa`` deviates ``h^2 kappa / 8`` from it
    (the sagitta), so ``h = sqrt(8 chord_tol / kappa_max)``, clipped to ``[size_min, size_max]``:
    small triangles on angular features, large ones on flat faces (thesis Fig. 3-2).
    """
    kmax = np.maximum(np.abs(k1), np.abs(k2))
    with np.errstate(divide="ignore"):
        h = np.sqrt(8.0 * chord_tol / np.maximum(kmax, 1e-30))
    return np.clip(h, size_min, size_max)


def predicted_chord_volume(
    areas: npt.NDArray, sizes: npt.NDArray, k1: npt.NDArray, k2: npt.NDArray
) -> float:
    """Volume (m^3) a remeshing with edge ``sizes`` cuts off a smooth surface (signed).

    A triangle of edge ``h`` inscribed in a surface of mean curvature ``H = (k1 + k2) / 2`` lies
    on average ``h^2 H / 8`` inside it (inscribed equilateral triangle: mean of
    ``(rho^2 - r^2) / 2R`` with ``rho^2 = h^2 / 3``, ``<r^2> = h^2 / 12``); convex parts lose
    volume, concave parts gain it.
    """
    return float(np.sum(areas * sizes**2 * 0.5 * (k1 + k2) / 8.0))


def volume_matching_level(
    base: npt.NDArray,
    target_volume: float,
    origin: npt.ArrayLike,
    voxel_size: float,
    step: int = 1,
    iterations: int = 3,
    start: float = 0.5,
    free: npt.NDArray | None = None,
) -> tuple[float, npt.NDArray, npt.NDArray]:
    """Level ``c`` such that the surface ``base - c * free = 0`` encloses ``target_volume`` (m^3).

    ``free`` (1 where the level may move, 0 where it is pinned; all ones if None) lets the
    level act on free surfaces only. Newton steps on ``V(c)`` with
    ``dV/dc = -integral free dA / |grad phi|`` over the surface, evaluated on the
    marching-cubes triangulation; ``c`` stays within [0.3, 0.7].

    Returns
    -------
    level : float
    verts, tris
        The surface at that level, metres.
    """
    free = np.ones_like(base) if free is None else free
    level = float(start)
    x, t = marching_cubes_surface(base - level * free, origin, voxel_size, step)
    org = np.asarray(origin, dtype=np.float64)
    for _ in range(iterations):
        vol = enclosed_volume(x, t)
        if abs(vol / target_volume - 1.0) < 2e-4:
            break
        idx = (x - org) / voxel_size - 0.5
        phi = base - level * free
        gn = np.stack([(ndi.map_coordinates(phi, (idx + e).T, order=1, mode="nearest")
                        - ndi.map_coordinates(phi, (idx - e).T, order=1, mode="nearest")) / 2.0
                       for e in np.eye(3)], axis=1)
        gnorm = np.maximum(np.linalg.norm(gn, axis=1), 1e-3) / voxel_size  # 1/m
        fr = ndi.map_coordinates(free, idx.T, order=1)
        dvdc = -float(np.sum(vertex_areas(x, t) * fr / gnorm))
        if dvdc > -1e-300:
            break
        level = float(np.clip(level + (target_volume - vol) / dvdc, 0.3, 0.7))
        x, t = marching_cubes_surface(base - level * free, origin, voxel_size, step)
    return level, x, t
