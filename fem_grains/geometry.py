"""Neutral geometry on plain arrays: validated point and triangle arrays, closest point on triangles.

Shared ground for every package (meshing measures the gaps between grain meshes with it, the
solver's contact search is built on it, analysis validates its point sets with it); it depends on
numpy, numba and :mod:`fem_grains.errors` only.  Coordinates are in metres.

* Input checks that raise :class:`~fem_grains.errors.InputError` naming the array:
  :func:`validate_points` ((n, 3) finite coordinates), :func:`validate_index` (integer indices
  in range), :func:`validate_triangles` (triangles as coordinates or as ``(x, tri)``),
  :func:`validate_vector3` and :func:`validate_unit_vector` (one finite 3-vector, normalised).
* :func:`triangle_areas` and :func:`vertex_areas` -- triangle areas and their lumping to the
  vertices (a third of each triangle to each corner).
* :func:`closest_points_on_triangles` -- vectorised closest point of points on triangles, with
  the Voronoi region of the closest point, its barycentric coordinates and the signed distance
  with respect to the triangle's outward normal (triangles oriented outward from their body,
  normal ``(b - a) x (c - a)``).  Voronoi-region walk of Ericson, *Real-Time Collision
  Detection* (2005), sec. 5.1.5.
* Compiled scalar kernels for other compiled code (numba ``njit``; call them from kernels, not
  from Python): :func:`dot3`, :func:`closest_on_segment`, :func:`closest_point_triangle` (one
  point, one triangle given by its corners), :func:`closest_point_indexed` (one point, triangle
  ``t`` of an index form ``(x, tri)``, with the closest point itself) and
  :func:`signed_distance`.

Region codes returned by the closest-point routines (module constants):
``REGION_FACE = 0`` (interior of the face), ``REGION_VERTEX0/1/2 = 1/2/3`` (a corner),
``REGION_EDGE01 = 4``, ``REGION_EDGE12 = 5``, ``REGION_EDGE20 = 6`` (an edge, by its two corners).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from fem_grains.errors import InputError

REGION_FACE = 0
REGION_VERTEX0 = 1
REGION_VERTEX1 = 2
REGION_VERTEX2 = 3
REGION_EDGE01 = 4
REGION_EDGE12 = 5
REGION_EDGE20 = 6

__all__ = [
    "REGION_FACE", "REGION_VERTEX0", "REGION_VERTEX1", "REGION_VERTEX2",
    "REGION_EDGE01", "REGION_EDGE12", "REGION_EDGE20",
    "validate_points", "validate_index", "validate_triangles", "validate_vector3",
    "validate_unit_vector", "triangle_areas", "vertex_areas", "closest_points_on_triangles",
    "dot3", "closest_on_segment", "closest_point_triangle", "closest_point_indexed",
    "signed_distance", "octahedral_sphere",
]


# ---------------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------------
def validate_points(a, name: str) -> np.ndarray:
    """``a`` as a C-contiguous float64 array of shape (n, 3) with finite entries.

    Raises
    ------
    InputError
        Naming ``name`` when the shape is not (n, 3) or an entry is NaN or infinite.
    """
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    return arr


def validate_index(a, name: str, upper: int, ndim: int = 1) -> np.ndarray:
    """``a`` as a C-contiguous int64 array of ``ndim`` dimensions with entries in ``[0, upper)``.

    Raises
    ------
    InputError
        Naming ``name`` when the entries are not integers, the dimension is wrong or an index is
        out of range.
    """
    arr = np.asarray(a)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"{name} must hold integers; got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr.ndim != ndim:
        raise InputError(f"{name} must be {ndim}-dimensional; got shape {arr.shape}")
    if arr.size and (arr.min() < 0 or arr.max() >= upper):
        raise InputError(f"{name} has indices outside [0, {upper}): min {arr.min()}, max {arr.max()}")
    return arr


def validate_triangles(triangles) -> tuple[np.ndarray, np.ndarray]:
    """Triangles in index form ``(x, tri)`` from either a (m, 3, 3) coordinate array or a tuple.

    Parameters
    ----------
    triangles : (m, 3, 3) float array, or tuple (x, tri)
        Corner coordinates ``tri_xyz[t, corner, axis]`` [m], or vertex coordinates ``x`` (N, 3)
        [m] with corner indices ``tri`` (m, 3).

    Returns
    -------
    x : (N, 3) float64 array
        Vertex coordinates [m] (for coordinate input, the corners one after the other).
    tri : (m, 3) int64 array
        Corner indices into ``x``.
    """
    if isinstance(triangles, tuple):
        if len(triangles) != 2:
            raise InputError("triangles given as a tuple must be (x, tri)")
        x = validate_points(triangles[0], "triangle vertex coordinates x")
        tri = validate_index(triangles[1], "tri", x.shape[0], ndim=2)
        if tri.shape[1] != 3:
            raise InputError(f"tri must have shape (m, 3); got {tri.shape}")
        return x, tri
    txyz = np.ascontiguousarray(triangles, dtype=np.float64)
    if txyz.ndim != 3 or txyz.shape[1:] != (3, 3):
        raise InputError(f"triangle coordinates must have shape (m, 3, 3); got {txyz.shape}")
    if not np.all(np.isfinite(txyz)):
        raise InputError("triangle coordinates contain NaN or infinite values")
    m = txyz.shape[0]
    return txyz.reshape(3 * m, 3), np.arange(3 * m, dtype=np.int64).reshape(m, 3)


def validate_vector3(v, name: str) -> np.ndarray:
    """``v`` as a float64 array of shape (3,) with finite entries, or an InputError naming it."""
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be a finite 3-vector; got {v!r}")
    return a


def validate_unit_vector(v, name: str) -> np.ndarray:
    """``v / |v|`` for a finite non-zero 3-vector ``v``, or an InputError naming it."""
    a = validate_vector3(v, name)
    nrm = float(np.linalg.norm(a))
    if nrm == 0.0:
        raise InputError(f"{name} must not be the zero vector")
    return a / nrm


# ---------------------------------------------------------------------------------------------
# triangle areas
# ---------------------------------------------------------------------------------------------
def triangle_areas(x, tris) -> np.ndarray:
    """Area (m^2) of every triangle ``tris`` (m, 3) of the vertices ``x`` (N, 3) [m]."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def vertex_areas(x, tris) -> np.ndarray:
    """A third of the area of the triangles around each vertex (m^2), shape (N,)."""
    return np.bincount(tris.ravel(), np.repeat(triangle_areas(x, tris) / 3.0, 3), minlength=len(x))


# ---------------------------------------------------------------------------------------------
# closest point on one triangle (compiled scalar kernels)
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def dot3(ax, ay, az, bx, by, bz):
    """Dot product of the 3-vectors a and b (compiled, inlined)."""
    return ax * bx + ay * by + az * bz


@njit(cache=True)
def closest_on_segment(px, py, pz, ax, ay, az, bx, by, bz):
    """Parameter t in [0, 1] of the closest point a + t (b - a) to p (t = 0 if a == b)."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    ee = dot3(ex, ey, ez, ex, ey, ez)
    if ee <= 0.0:
        return 0.0
    t = dot3(px - ax, py - ay, pz - az, ex, ey, ez) / ee
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return t


@njit(cache=True, inline="always")
def _edge_dots(abx, aby, abz, acx, acy, acz, rx, ry, rz):
    """(ab . r, ac . r): the two edge projections of the Voronoi-region tests."""
    return dot3(abx, aby, abz, rx, ry, rz), dot3(acx, acy, acz, rx, ry, rz)


@njit(cache=True)
def closest_point_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of p on triangle abc.

    Returns (u, v, w, region, nx, ny, nz, area2): barycentric weights of a, b, c, the region
    code and the unit normal (b - a) x (c - a) / |..| (zero for a degenerate triangle), and
    |(b - a) x (c - a)|.  Voronoi-region walk over the vertex, edge and face regions.
    """
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    area2 = np.sqrt(nx * nx + ny * ny + nz * nz)
    scale = dot3(abx, aby, abz, abx, aby, abz) + dot3(acx, acy, acz, acx, acy, acz)
    if area2 <= 1e-12 * scale or scale == 0.0:
        # degenerate (sliver or point): the closest of the three edges
        best = np.inf
        u = 1.0
        v = 0.0
        w = 0.0
        region = REGION_VERTEX0
        for e in range(3):
            if e == 0:
                sx, sy, sz, tx, ty, tz = ax, ay, az, bx, by, bz
            elif e == 1:
                sx, sy, sz, tx, ty, tz = bx, by, bz, cx, cy, cz
            else:
                sx, sy, sz, tx, ty, tz = cx, cy, cz, ax, ay, az
            t = closest_on_segment(px, py, pz, sx, sy, sz, tx, ty, tz)
            qx = sx + t * (tx - sx)
            qy = sy + t * (ty - sy)
            qz = sz + t * (tz - sz)
            d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
            if d2 < best:
                best = d2
                if e == 0:
                    u, v, w = 1.0 - t, t, 0.0
                    region = REGION_EDGE01
                elif e == 1:
                    u, v, w = 0.0, 1.0 - t, t
                    region = REGION_EDGE12
                else:
                    u, v, w = t, 0.0, 1.0 - t
                    region = REGION_EDGE20
        return u, v, w, region, 0.0, 0.0, 0.0, area2
    inv = 1.0 / area2
    nx *= inv
    ny *= inv
    nz *= inv
    d1, d2 = _edge_dots(abx, aby, abz, acx, acy, acz, px - ax, py - ay, pz - az)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0, REGION_VERTEX0, nx, ny, nz, area2
    d3, d4 = _edge_dots(abx, aby, abz, acx, acy, acz, px - bx, py - by, pz - bz)
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0, REGION_VERTEX1, nx, ny, nz, area2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return 1.0 - t, t, 0.0, REGION_EDGE01, nx, ny, nz, area2
    d5, d6 = _edge_dots(abx, aby, abz, acx, acy, acz, px - cx, py - cy, pz - cz)
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0, REGION_VERTEX2, nx, ny, nz, area2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        return 1.0 - t, 0.0, t, REGION_EDGE20, nx, ny, nz, area2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1.0 - t, t, REGION_EDGE12, nx, ny, nz, area2
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return 1.0 - v - w, v, w, REGION_FACE, nx, ny, nz, area2


@njit(cache=True, inline="always")
def closest_point_indexed(px, py, pz, x, tri, t):
    """Closest point of p on triangle ``t`` of the index form (x, tri).

    Returns (u, v, w, region, nx, ny, nz, qx, qy, qz): as :func:`closest_point_triangle`, with
    the closest point ``q = u x[a] + v x[b] + w x[c]`` in place of the doubled area.
    """
    a = tri[t, 0]
    b = tri[t, 1]
    c = tri[t, 2]
    u, v, w, reg, nx, ny, nz, _ = closest_point_triangle(
        px, py, pz, x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2],
        x[c, 0], x[c, 1], x[c, 2])
    qx = u * x[a, 0] + v * x[b, 0] + w * x[c, 0]
    qy = u * x[a, 1] + v * x[b, 1] + w * x[c, 1]
    qz = u * x[a, 2] + v * x[b, 2] + w * x[c, 2]
    return u, v, w, reg, nx, ny, nz, qx, qy, qz


@njit(cache=True)
def signed_distance(px, py, pz, qx, qy, qz, nx, ny, nz, region):
    """Signed distance of p from its closest point q (sign of (p - q) . n; exact in the face)."""
    dx, dy, dz = px - qx, py - qy, pz - qz
    if region == REGION_FACE:
        return dot3(dx, dy, dz, nx, ny, nz)
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    if dot3(dx, dy, dz, nx, ny, nz) < 0.0:
        return -d
    return d


@njit(cache=True)
def _closest_pairs_kernel(points, x, tri, pair_point, pair_tri, closest, bary, dist, region):
    """Closest points for pairs; triangle corners are x[tri[t, j]]."""
    for k in range(pair_point.shape[0]):
        i = pair_point[k]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        u, v, w, reg, nx, ny, nz, qx, qy, qz = closest_point_indexed(px, py, pz, x, tri, pair_tri[k])
        closest[k, 0], closest[k, 1], closest[k, 2] = qx, qy, qz
        bary[k, 0], bary[k, 1], bary[k, 2] = u, v, w
        region[k] = reg
        dist[k] = signed_distance(px, py, pz, qx, qy, qz, nx, ny, nz, reg)


# ---------------------------------------------------------------------------------------------
# closest points of (point, triangle) pairs
# ---------------------------------------------------------------------------------------------
def closest_points_on_triangles(
    points: np.ndarray,
    triangles,
    pair_point: np.ndarray | None = None,
    pair_tri: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest point of each (point, triangle) pair, with region, barycentrics, signed distance.

    Voronoi-region walk (Ericson 2005, sec. 5.1.5) on each pair, compiled.

    Parameters
    ----------
    points : (n, 3) float array
        Query points [m].
    triangles : (m, 3, 3) float array, or tuple (x, tri)
        Triangle corners [m], either as coordinates ``tri_xyz[t, corner, axis]`` or in index form:
        vertex coordinates ``x`` (N, 3) and corner indices ``tri`` (m, 3).  The outward normal is
        ``(b - a) x (c - a)`` (counter-clockwise seen from outside the body).
    pair_point, pair_tri : (k,) int arrays, optional
        The pairs to evaluate: point ``pair_point[j]`` against triangle ``pair_tri[j]``.  When both
        are omitted, point i is paired with triangle i (n must equal m).

    Returns
    -------
    closest : (k, 3) float array
        Closest point on the triangle [m].
    bary : (k, 3) float array
        Barycentric weights of the closest point with respect to the triangle's corners
        (non-negative, summing to one); ``closest = sum_j bary[:, j] * corner_j``.
    dist : (k,) float array
        Signed distance [m]: ``|p - closest|`` with the sign of ``(p - closest) . n`` (positive
        outside the body).  In the face region it equals ``(p - a) . n``.  A degenerate triangle
        (zero area) has no normal: its distance is returned unsigned.
    region : (k,) int8 array
        ``REGION_FACE`` (0), ``REGION_VERTEX0..2`` (1..3), ``REGION_EDGE01/12/20`` (4..6).
    """
    pts = validate_points(points, "points")
    x, tri = validate_triangles(triangles)
    if pair_point is None and pair_tri is None:
        if pts.shape[0] != tri.shape[0]:
            raise InputError(
                f"without pair arrays points and triangles must be paired one to one; got "
                f"{pts.shape[0]} points and {tri.shape[0]} triangles")
        pp = np.arange(pts.shape[0], dtype=np.int64)
        pt = pp
    elif pair_point is None or pair_tri is None:
        raise InputError("give both pair_point and pair_tri, or neither")
    else:
        pp = validate_index(pair_point, "pair_point", pts.shape[0])
        pt = validate_index(pair_tri, "pair_tri", tri.shape[0])
        if pp.shape != pt.shape:
            raise InputError(f"pair_point and pair_tri differ in length: {pp.shape} vs {pt.shape}")
    k = pp.shape[0]
    closest = np.empty((k, 3))
    bary = np.empty((k, 3))
    dist = np.empty(k)
    region = np.empty(k, dtype=np.int8)
    if k:
        _closest_pairs_kernel(pts, x, tri, pp, pt, closest, bary, dist, region)
    return closest, bary, dist, region


def octahedral_sphere(n_sub: int, center: Sequence[float] = (0.0, 0.0, 0.0),
                      radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated sphere: an octahedron subdivided ``n_sub`` times (each triangle into four),
    vertices projected onto the sphere; outward oriented.

    Returns ``(x (n, 3) [m], triangles (8 * 4**n_sub, 3) int64)``; used as a test and benchmark
    surface of known geometry.
    """
    if int(n_sub) != n_sub or n_sub < 0:
        raise InputError(f"n_sub must be an integer >= 0, got {n_sub!r}")
    verts = [np.array(v, float) for v in
             ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])]
    faces = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    for _ in range(int(n_sub)):
        cache: dict[tuple[int, int], int] = {}
        new = []

        def mid(i: int, j: int) -> int:
            key = (min(i, j), max(i, j))
            if key not in cache:
                v = verts[i] + verts[j]
                verts.append(v / np.linalg.norm(v))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        faces = new
    return np.array(verts) * float(radius) + np.asarray(center, float), np.array(faces, dtype=np.int64)
