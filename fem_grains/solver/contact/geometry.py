"""Contact geometry on plain arrays: closest point on triangles, broad phase, skin tracking.

Everything here works on numpy arrays in SI units (metres); nothing depends on dolfinx.

* :func:`closest_points_on_triangles` -- vectorised closest point of points on triangles, with
  the Voronoi region of the closest point, its barycentric coordinates and the signed distance
  with respect to the triangle's outward normal (triangles oriented outward from their body,
  normal ``(b - a) x (c - a)``).
* :func:`candidate_pairs` -- broad phase: bounding boxes per body (bodies with no neighbour
  drop out), then a spatial hash on the surface triangles' boxes (cell size about the mean
  triangle box, counting sort into a power-of-two table: O(n) build and query).
* :func:`nearest_triangles` -- narrow phase: for each slave point the closest triangle of each
  other body among the candidates (one contact per slave point per master body, however many
  triangles share the closest edge or vertex), signed at edges and vertices by the
  angle-weighted pseudo-normal of the closest feature (an exact inside/outside test for a
  closed oriented surface, Baerentzen & Aanaes 2005).
* :class:`SkinTracker` -- tells when the candidate list must be rebuilt: when some point has
  moved more than ``skin / 2`` since the last build (then no pair closer than ``radius`` can
  have been missed by a search with ``radius + skin``).

Region codes returned by the closest-point routines (module constants):
``REGION_FACE = 0`` (interior of the face), ``REGION_VERTEX0/1/2 = 1/2/3`` (a corner),
``REGION_EDGE01 = 4``, ``REGION_EDGE12 = 5``, ``REGION_EDGE20 = 6`` (an edge, by its two corners).
"""

from __future__ import annotations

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
    "closest_points_on_triangles", "candidate_pairs", "nearest_triangles",
    "body_boxes", "body_pair_gaps", "SkinTracker",
]


# ---------------------------------------------------------------------------------------------
# closest point on one triangle (compiled scalar kernel)
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _dot(ax, ay, az, bx, by, bz):
    return ax * bx + ay * by + az * bz


@njit(cache=True)
def _closest_on_segment(px, py, pz, ax, ay, az, bx, by, bz):
    """Parameter t in [0, 1] of the closest point a + t (b - a) to p (t = 0 if a == b)."""
    ex, ey, ez = bx - ax, by - ay, bz - az
    ee = _dot(ex, ey, ez, ex, ey, ez)
    if ee <= 0.0:
        return 0.0
    t = _dot(px - ax, py - ay, pz - az, ex, ey, ez) / ee
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return t


@njit(cache=True)
def _closest_point_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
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
    scale = _dot(abx, aby, abz, abx, aby, abz) + _dot(acx, acy, acz, acx, acy, acz)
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
            t = _closest_on_segment(px, py, pz, sx, sy, sz, tx, ty, tz)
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
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = _dot(abx, aby, abz, apx, apy, apz)
    d2 = _dot(acx, acy, acz, apx, apy, apz)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0, REGION_VERTEX0, nx, ny, nz, area2
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = _dot(abx, aby, abz, bpx, bpy, bpz)
    d4 = _dot(acx, acy, acz, bpx, bpy, bpz)
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0, REGION_VERTEX1, nx, ny, nz, area2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return 1.0 - t, t, 0.0, REGION_EDGE01, nx, ny, nz, area2
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = _dot(abx, aby, abz, cpx, cpy, cpz)
    d6 = _dot(acx, acy, acz, cpx, cpy, cpz)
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


@njit(cache=True)
def _signed_distance(px, py, pz, qx, qy, qz, nx, ny, nz, region):
    """Signed distance of p from its closest point q (sign of (p - q) . n; exact in the face)."""
    dx, dy, dz = px - qx, py - qy, pz - qz
    if region == REGION_FACE:
        return _dot(dx, dy, dz, nx, ny, nz)
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    if _dot(dx, dy, dz, nx, ny, nz) < 0.0:
        return -d
    return d


@njit(cache=True)
def _closest_pairs_kernel(points, x, tri, pair_point, pair_tri, closest, bary, dist, region):
    """Closest points for pairs; triangle corners are x[tri[t, j]]."""
    for k in range(pair_point.shape[0]):
        i = pair_point[k]
        t = pair_tri[k]
        a = tri[t, 0]
        b = tri[t, 1]
        c = tri[t, 2]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        u, v, w, reg, nx, ny, nz, _ = _closest_point_triangle(
            px, py, pz, x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2],
            x[c, 0], x[c, 1], x[c, 2])
        qx = u * x[a, 0] + v * x[b, 0] + w * x[c, 0]
        qy = u * x[a, 1] + v * x[b, 1] + w * x[c, 1]
        qz = u * x[a, 2] + v * x[b, 2] + w * x[c, 2]
        closest[k, 0] = qx
        closest[k, 1] = qy
        closest[k, 2] = qz
        bary[k, 0] = u
        bary[k, 1] = v
        bary[k, 2] = w
        region[k] = reg
        dist[k] = _signed_distance(px, py, pz, qx, qy, qz, nx, ny, nz, reg)


# ---------------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------------
def _as_points(a, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite coordinates")
    return arr


def _as_index(a, name: str, upper: int, ndim: int = 1) -> np.ndarray:
    arr = np.asarray(a)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise InputError(f"{name} must hold integers; got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.int64)
    if arr.ndim != ndim:
        raise InputError(f"{name} must be {ndim}-dimensional; got shape {arr.shape}")
    if arr.size and (arr.min() < 0 or arr.max() >= upper):
        raise InputError(f"{name} has indices outside [0, {upper}): min {arr.min()}, max {arr.max()}")
    return arr


def _triangles_index_form(triangles) -> tuple[np.ndarray, np.ndarray]:
    """(x, tri) from either a (m, 3, 3) coordinate array or an (x, tri) tuple."""
    if isinstance(triangles, tuple):
        if len(triangles) != 2:
            raise InputError("triangles given as a tuple must be (x, tri)")
        x = _as_points(triangles[0], "triangle vertex coordinates x")
        tri = _as_index(triangles[1], "tri", x.shape[0], ndim=2)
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


def closest_points_on_triangles(
    points: np.ndarray,
    triangles,
    pair_point: np.ndarray | None = None,
    pair_tri: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest point of each (point, triangle) pair, with region, barycentrics, signed distance.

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
    pts = _as_points(points, "points")
    x, tri = _triangles_index_form(triangles)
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
        pp = _as_index(pair_point, "pair_point", pts.shape[0])
        pt = _as_index(pair_tri, "pair_tri", tri.shape[0])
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


# ---------------------------------------------------------------------------------------------
# broad phase: body boxes, then a spatial hash on triangle boxes
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _tri_boxes(x, tri, radius, lo, hi):
    """Axis-aligned box of each triangle inflated by radius; returns the mean box size."""
    total = 0.0
    m = tri.shape[0]
    for t in range(m):
        for d in range(3):
            a = x[tri[t, 0], d]
            b = x[tri[t, 1], d]
            c = x[tri[t, 2], d]
            mn = min(a, min(b, c))
            mx = max(a, max(b, c))
            total += mx - mn
            lo[t, d] = mn - radius
            hi[t, d] = mx + radius
    if m == 0:
        return 0.0
    return total / (3.0 * m)


@njit(cache=True)
def _body_boxes_kernel(points, point_body, x, tri, tri_body, nbody, lo, hi):
    for b in range(nbody):
        for d in range(3):
            lo[b, d] = np.inf
            hi[b, d] = -np.inf
    for i in range(points.shape[0]):
        b = point_body[i]
        for d in range(3):
            v = points[i, d]
            if v < lo[b, d]:
                lo[b, d] = v
            if v > hi[b, d]:
                hi[b, d] = v
    for t in range(tri.shape[0]):
        b = tri_body[t]
        for j in range(3):
            for d in range(3):
                v = x[tri[t, j], d]
                if v < lo[b, d]:
                    lo[b, d] = v
                if v > hi[b, d]:
                    hi[b, d] = v


@njit(cache=True)
def _bodies_with_neighbour(lo, hi, radius):
    """Sort-and-sweep on x: flag bodies whose box (inflated by radius) overlaps another's."""
    nb = lo.shape[0]
    flag = np.zeros(nb, dtype=np.bool_)
    order = np.argsort(lo[:, 0])
    for ii in range(nb):
        a = order[ii]
        if not np.isfinite(lo[a, 0]):
            continue
        for jj in range(ii + 1, nb):
            b = order[jj]
            if lo[b, 0] - radius > hi[a, 0] + radius:
                break
            if not np.isfinite(lo[b, 0]):
                continue
            if (lo[b, 1] - radius <= hi[a, 1] + radius and lo[a, 1] - radius <= hi[b, 1] + radius
                    and lo[b, 2] - radius <= hi[a, 2] + radius
                    and lo[a, 2] - radius <= hi[b, 2] + radius):
                flag[a] = True
                flag[b] = True
    return flag


@njit(cache=True, inline="always")
def _bucket(ix, iy, iz, mask, nx, ny):
    """Bucket of cell (ix, iy, iz): the linear cell index on a dense grid (nx > 0), else a
    spatial hash into a power-of-two table (mask = size - 1)."""
    if nx > 0:
        return ix + nx * (iy + ny * iz)
    h = (ix * np.int64(73856093)) ^ (iy * np.int64(19349663)) ^ (iz * np.int64(83492791))
    return h & mask


_CELL_BITS = 21
_CELL_MAX = (1 << _CELL_BITS) - 1


@njit(cache=True)
def _count_cells(lo, hi, tri_ok, origin, h):
    """Number of (triangle, cell) entries of the grid of cell h."""
    inv = 1.0 / h
    total = 0
    for t in range(lo.shape[0]):
        if not tri_ok[t]:
            continue
        n = 1
        for d in range(3):
            n *= int(np.floor((hi[t, d] - origin[d]) * inv)) - int(np.floor((lo[t, d] - origin[d]) * inv)) + 1
        total += n
    return total


@njit(cache=True)
def _build_hash(lo, hi, tri_ok, origin, h, nt, nx, ny, total):
    """Counting sort of (bucket, triangle, cell) entries, one per cell a triangle box touches.

    Two passes (count per bucket, then fill) so no temporary entry list is needed.  The cell
    is stored packed (21 bits per axis) so a query keeps only the entries of its own cell:
    hash collisions are filtered and no pair is reported twice.
    """
    m = lo.shape[0]
    mask = nt - 1
    inv = 1.0 / h
    counts = np.zeros(nt + 1, dtype=np.int64)
    items = np.empty(total, dtype=np.int64)
    cells = np.empty(total, dtype=np.int64)
    fill = np.empty(0, dtype=np.int64)
    for sweep in range(2):
        if sweep == 1:
            for b in range(nt):
                counts[b + 1] += counts[b]
            fill = counts[:-1].copy()
        for t in range(m):
            if not tri_ok[t]:
                continue
            i0 = int(np.floor((lo[t, 0] - origin[0]) * inv))
            i1 = int(np.floor((hi[t, 0] - origin[0]) * inv))
            j0 = int(np.floor((lo[t, 1] - origin[1]) * inv))
            j1 = int(np.floor((hi[t, 1] - origin[1]) * inv))
            k0 = int(np.floor((lo[t, 2] - origin[2]) * inv))
            k1 = int(np.floor((hi[t, 2] - origin[2]) * inv))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    for k in range(k0, k1 + 1):
                        bkt = _bucket(np.int64(i), np.int64(j), np.int64(k), mask, nx, ny)
                        if sweep == 0:
                            counts[bkt + 1] += 1
                        else:
                            q = fill[bkt]
                            items[q] = t
                            cells[q] = (np.int64(i) | (np.int64(j) << _CELL_BITS)
                                        | (np.int64(k) << (2 * _CELL_BITS)))
                            fill[bkt] = q + 1
    return counts, items, cells


@njit(cache=True)
def _query_hash(points, point_body, point_ok, lo, hi, tri_body, counts, items, cells, origin, h,
                nt, nx, ny, nz, self_contact, point_ids, tri_nodes):
    """All (point, triangle) pairs with the point inside the triangle's inflated box."""
    n = points.shape[0]
    mask = nt - 1
    inv = 1.0 / h
    use_ids = point_ids.shape[0] == n
    offsets = np.zeros(n + 1, dtype=np.int64)
    out_p = np.empty(0, dtype=np.int64)
    out_t = np.empty(0, dtype=np.int64)
    for sweep in range(2):
        if sweep == 1:
            for i in range(n):
                offsets[i + 1] += offsets[i]
            out_p = np.empty(offsets[n], dtype=np.int64)
            out_t = np.empty(offsets[n], dtype=np.int64)
        for i in range(n):
            if not point_ok[i]:
                continue
            px, py, pz = points[i, 0], points[i, 1], points[i, 2]
            ci = np.floor((px - origin[0]) * inv)
            cj = np.floor((py - origin[1]) * inv)
            ck = np.floor((pz - origin[2]) * inv)
            if ci < 0 or cj < 0 or ck < 0 or ci > _CELL_MAX or cj > _CELL_MAX or ck > _CELL_MAX:
                continue  # outside every triangle box
            if nx > 0 and (ci >= nx or cj >= ny or ck >= nz):
                continue
            ii, jj, kk = np.int64(ci), np.int64(cj), np.int64(ck)
            cell = ii | (jj << _CELL_BITS) | (kk << (2 * _CELL_BITS))
            bkt = _bucket(ii, jj, kk, mask, nx, ny)
            c = offsets[i] if sweep == 1 else 0
            for q in range(counts[bkt], counts[bkt + 1]):
                if cells[q] != cell:
                    continue
                t = items[q]
                if tri_body[t] == point_body[i]:
                    if not self_contact:
                        continue
                    if use_ids and (tri_nodes[t, 0] == point_ids[i] or tri_nodes[t, 1] == point_ids[i]
                                    or tri_nodes[t, 2] == point_ids[i]):
                        continue
                if (px < lo[t, 0] or px > hi[t, 0] or py < lo[t, 1] or py > hi[t, 1]
                        or pz < lo[t, 2] or pz > hi[t, 2]):
                    continue
                if sweep == 1:
                    out_p[c] = i
                    out_t[c] = t
                c += 1
            if sweep == 0:
                offsets[i + 1] = c
    return out_p, out_t


@njit(cache=True)
def _prune_pairs(points, x, tri, pair_point, pair_tri, max_dist):
    """Keep the pairs whose exact point-triangle distance is <= max_dist (order preserved)."""
    k = pair_point.shape[0]
    keep = np.empty(k, dtype=np.bool_)
    n = 0
    for q in range(k):
        i = pair_point[q]
        t = pair_tri[q]
        a = tri[t, 0]
        b = tri[t, 1]
        c = tri[t, 2]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        u, v, w, _, _, _, _, _ = _closest_point_triangle(
            px, py, pz, x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2],
            x[c, 0], x[c, 1], x[c, 2])
        dx = px - (u * x[a, 0] + v * x[b, 0] + w * x[c, 0])
        dy = py - (u * x[a, 1] + v * x[b, 1] + w * x[c, 1])
        dz = pz - (u * x[a, 2] + v * x[b, 2] + w * x[c, 2])
        keep[q] = dx * dx + dy * dy + dz * dz <= max_dist * max_dist
        if keep[q]:
            n += 1
    out_p = np.empty(n, dtype=np.int64)
    out_t = np.empty(n, dtype=np.int64)
    j = 0
    for q in range(k):
        if keep[q]:
            out_p[j] = pair_point[q]
            out_t[j] = pair_tri[q]
            j += 1
    return out_p, out_t


def _candidate_pairs_core(points, point_body, x, tri, tri_body, nbody, radius, cell_size,
                          self_contact, point_ids, tri_nodes):
    """Broad phase on validated arrays with dense body indices 0..nbody-1."""
    m = tri.shape[0]
    empty = np.empty(0, dtype=np.int64)
    if m == 0 or points.shape[0] == 0:
        return empty, empty.copy()
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    mean_box = _tri_boxes(x, tri, radius, lo, hi)
    blo = np.empty((nbody, 3))
    bhi = np.empty((nbody, 3))
    _body_boxes_kernel(points, point_body, x, tri, tri_body, nbody, blo, bhi)
    if self_contact:
        body_ok = np.ones(nbody, dtype=np.bool_)
    else:
        body_ok = _bodies_with_neighbour(blo, bhi, radius)
    tri_ok = body_ok[tri_body]
    point_ok = body_ok[point_body]
    if not tri_ok.any() or not point_ok.any():
        return empty, empty.copy()
    # default cell: twice the mean inflated triangle box (measured best of 0.5x..3x on a
    # packing of triangulated spheres: fewer entries per triangle, few per cell)
    h = float(cell_size) if cell_size is not None else 2.0 * (mean_box + 2.0 * radius)
    if not h > 0.0:
        h = 1.0 if not np.any(hi > lo) else float(np.max(hi - lo))
    origin = lo[tri_ok].min(axis=0)
    extent = float(np.max(hi[tri_ok].max(axis=0) - origin))
    h = max(h, extent / (_CELL_MAX - 1))  # packed cell coordinates fit in 21 bits per axis
    n_ok = int(tri_ok.sum())
    total = _count_cells(lo, hi, tri_ok, origin, h)
    if total > 64 * n_ok:  # cells much smaller than triangles: coarsen (same answer, less memory)
        h *= (total / (8.0 * n_ok)) ** (1.0 / 3.0)
        total = _count_cells(lo, hi, tri_ok, origin, h)
    dims = np.floor((hi[tri_ok].max(axis=0) - origin) / h).astype(np.int64) + 1
    if float(np.prod(dims.astype(np.float64))) <= 2.0 * max(total, 16):
        # compact domain (a packing): dense grid, buckets in space order (cache friendly)
        nx, ny, nz = (int(d) for d in dims)
        nt = nx * ny * nz
    else:
        # sparse domain: hash the cells into a power-of-two table about the entry count
        nx = ny = nz = 0
        nt = 1 << min(max(4, int(np.ceil(np.log2(max(total, 2))))), 40)
    counts, items, cells = _build_hash(lo, hi, tri_ok, origin, h, np.int64(nt), np.int64(nx),
                                       np.int64(ny), total)
    return _query_hash(points, point_body, point_ok, lo, hi, tri_body, counts, items, cells, origin, h,
                       np.int64(nt), np.int64(nx), np.int64(ny), np.int64(nz), self_contact,
                       point_ids, tri_nodes)


def _dense_bodies(point_body, tri_body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sorted distinct body ids and the dense index (0..b-1) of each point's and triangle's body."""
    allb = np.concatenate([point_body, tri_body])
    n = point_body.shape[0]
    if allb.size and allb.min() >= 0 and allb.max() < 4 * allb.size + 1024:
        present = np.zeros(int(allb.max()) + 1, dtype=np.int64)
        present[allb] = 1
        ids = np.flatnonzero(present)
        lut = np.cumsum(present) - 1
        inv = lut[allb]
    else:
        ids, inv = np.unique(allb, return_inverse=True)
    return ids, np.ascontiguousarray(inv[:n], dtype=np.int64), np.ascontiguousarray(inv[n:], dtype=np.int64)


def candidate_pairs(
    points: np.ndarray,
    point_body: np.ndarray,
    tri_x,
    tri_body: np.ndarray,
    radius: float,
    *,
    cell_size: float | None = None,
    self_contact: bool = False,
    point_ids: np.ndarray | None = None,
    tri_nodes: np.ndarray | None = None,
    prune: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Broad phase: every (point, triangle of another body) pair within ``radius`` of the box.

    A pair is returned when the point lies inside the triangle's axis-aligned box inflated by
    ``radius``; this keeps every pair whose true distance is at most ``radius``.  Bodies whose
    inflated box overlaps no other body's are dropped first; the rest go through a spatial hash
    (uniform grid of cell ``cell_size`` hashed into a power-of-two table, filled by counting
    sort), so build and query cost O(n) in the number of points and triangles.

    Parameters
    ----------
    points : (n, 3) float array
        Slave points [m].
    point_body : (n,) int array
        Body id of each point (any integers).
    tri_x : (m, 3, 3) float array, or tuple (x, tri)
        Master triangles [m], as for :func:`closest_points_on_triangles`.
    tri_body : (m,) int array
        Body id of each triangle.
    radius : float
        Search distance [m] (>= 0); add the skin when the list is kept for several steps.
    cell_size : float, optional
        Hash cell [m]; default twice the mean triangle box edge plus ``2 radius``.  A cell so small
        that triangles would cover more than 64 cells each on average is coarsened (the result
        does not change, only the memory).
    self_contact : bool
        Also pair points with triangles of their own body (default False).  Triangles having the
        point as a corner are then excluded when ``point_ids`` and ``tri_nodes`` are given.
    point_ids, tri_nodes : int arrays, optional
        Node id of each point and node ids of each triangle's corners (self-contact only).
    prune : bool
        Keep only the pairs whose exact point-to-triangle distance is at most ``radius``
        (about half the box candidates on a packing of spheres; costs one closest-point pass).

    Returns
    -------
    pair_point, pair_tri : (k,) int64 arrays
        Candidate pairs, grouped by point in increasing order; no pair appears twice.
    """
    pts = _as_points(points, "points")
    x, tri = _triangles_index_form(tri_x)
    pb = np.asarray(point_body)
    tb = np.asarray(tri_body)
    if pb.shape != (pts.shape[0],):
        raise InputError(f"point_body must have shape ({pts.shape[0]},); got {pb.shape}")
    if tb.shape != (tri.shape[0],):
        raise InputError(f"tri_body must have shape ({tri.shape[0]},); got {tb.shape}")
    if not (np.isfinite(radius) and radius >= 0):
        raise InputError(f"radius must be finite and >= 0; got {radius}")
    if cell_size is not None and not (np.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"cell_size must be finite and > 0; got {cell_size}")
    ids_p = np.empty(0, dtype=np.int64)
    tn = np.empty((0, 3), dtype=np.int64)
    if self_contact and point_ids is not None and tri_nodes is not None:
        ids_p = np.ascontiguousarray(point_ids, dtype=np.int64)
        tn = np.ascontiguousarray(tri_nodes, dtype=np.int64)
        if ids_p.shape != (pts.shape[0],) or tn.shape != tri.shape:
            raise InputError("point_ids must have shape (n,) and tri_nodes shape (m, 3)")
    _, pbd, tbd = _dense_bodies(pb.astype(np.int64), tb.astype(np.int64))
    nbody = int(max(pbd.max(initial=-1), tbd.max(initial=-1)) + 1)
    pp, pt = _candidate_pairs_core(pts, pbd, x, tri, tbd, nbody, float(radius), cell_size,
                                   bool(self_contact), ids_p, tn)
    if prune:
        pp, pt = _prune_pairs(pts, x, tri, pp, pt, float(radius))
    return pp, pt


def body_boxes(points: np.ndarray, point_body: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis-aligned bounding box of each body's points.

    Parameters
    ----------
    points : (n, 3) float array
        Coordinates [m].
    point_body : (n,) int array
        Body id of each point.

    Returns
    -------
    ids : (b,) int array
        The distinct body ids, sorted.
    lo, hi : (b, 3) float arrays
        Box corners [m] of each body in ``ids``.
    """
    pts = _as_points(points, "points")
    pb = np.asarray(point_body, dtype=np.int64)
    if pb.shape != (pts.shape[0],):
        raise InputError(f"point_body must have shape ({pts.shape[0]},); got {pb.shape}")
    ids, inv = np.unique(pb, return_inverse=True)
    lo = np.empty((ids.size, 3))
    hi = np.empty((ids.size, 3))
    _body_boxes_kernel(pts, np.ascontiguousarray(inv, dtype=np.int64), pts,
                       np.empty((0, 3), dtype=np.int64), np.empty(0, dtype=np.int64), ids.size, lo, hi)
    return ids, lo, hi


# ---------------------------------------------------------------------------------------------
# narrow phase: closest master triangle per slave point and master body
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _corner_angle(x, tri, t, corner):
    """Interior angle [rad] of triangle t at its corner ``corner`` (0, 1 or 2)."""
    i0 = tri[t, corner]
    i1 = tri[t, (corner + 1) % 3]
    i2 = tri[t, (corner + 2) % 3]
    ex, ey, ez = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
    fx, fy, fz = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
    cx = ey * fz - ez * fy
    cy = ez * fx - ex * fz
    cz = ex * fy - ey * fx
    # atan2 of |e x f| and e . f: accurate for small and obtuse angles alike
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), _dot(ex, ey, ez, fx, fy, fz))


@njit(cache=True)
def _feature_weight(x, tri, t, reg, u, v, w):
    """Weight of triangle t's face normal in the angle-weighted pseudo-normal at its closest point.

    Vertex: the triangle's interior angle there; edge (or a face point tied with an edge): pi,
    so that an edge's pseudo-normal is the plain sum of its two face normals.
    """
    if reg == REGION_VERTEX0 or (reg != REGION_FACE and u == 1.0):
        return _corner_angle(x, tri, t, 0)
    if reg == REGION_VERTEX1 or (reg != REGION_FACE and v == 1.0):
        return _corner_angle(x, tri, t, 1)
    if reg == REGION_VERTEX2 or (reg != REGION_FACE and w == 1.0):
        return _corner_angle(x, tri, t, 2)
    return np.pi


@njit(cache=True)
def _nearest_kernel(points, point_body, x, tri, tri_body, pair_point, pair_tri, max_dist,
                    o_point, o_tri, o_body, o_bary, o_dist, o_region, o_normal):
    """Per slave point and master body, the candidate triangle of least distance, signed robustly.

    Candidates must be grouped by point.  Two passes per point: the first finds, per master
    body, the closest point ``q`` (ties -- a point nearest to an edge or vertex shared by several
    triangles -- keep the first triangle met, so each (point, body) gets one contact).  In a face
    region the sign and the normal come from the face.  In an edge or vertex region the second
    pass sums, over the candidate triangles of that body whose closest point is ``q`` (the
    triangles incident to the edge or vertex), their face normals weighted by their angle at
    ``q`` (pi each at an edge, the interior angle at a vertex): the angle-weighted pseudo-normal
    ``N`` of Baerentzen & Aanaes (2005), for which ``sign((p - q) . N)`` is the exact
    inside/outside test of a closed oriented surface.  The contact normal is then
    ``sign * (p - q) / |p - q|`` (``N / |N|`` when p lies on the surface).
    """
    k = pair_point.shape[0]
    # longest candidate group: the size of the per-point scratch arrays
    longest = 0
    start = 0
    while start < k:
        stop = start
        while stop < k and pair_point[stop] == pair_point[start]:
            stop += 1
        longest = max(longest, stop - start)
        start = stop
    s_q = np.empty((longest, 3))
    s_n = np.empty((longest, 3))
    s_bary = np.empty((longest, 3))
    s_reg = np.empty(longest, dtype=np.int8)
    s_d = np.empty(longest)
    nout = 0
    start = 0
    while start < k:
        i = pair_point[start]
        stop = start
        while stop < k and pair_point[stop] == i:
            stop += 1
        first_out = nout
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        # pass 1: closest point on every candidate; per master body the least distance
        for q in range(start, stop):
            j = q - start
            t = pair_tri[q]
            a = tri[t, 0]
            b = tri[t, 1]
            c = tri[t, 2]
            u, v, w, reg, nx, ny, nz, _ = _closest_point_triangle(
                px, py, pz, x[a, 0], x[a, 1], x[a, 2], x[b, 0], x[b, 1], x[b, 2],
                x[c, 0], x[c, 1], x[c, 2])
            qx = u * x[a, 0] + v * x[b, 0] + w * x[c, 0]
            qy = u * x[a, 1] + v * x[b, 1] + w * x[c, 1]
            qz = u * x[a, 2] + v * x[b, 2] + w * x[c, 2]
            d = np.sqrt((px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2)
            s_q[j, 0], s_q[j, 1], s_q[j, 2] = qx, qy, qz
            s_n[j, 0], s_n[j, 1], s_n[j, 2] = nx, ny, nz
            s_bary[j, 0], s_bary[j, 1], s_bary[j, 2] = u, v, w
            s_reg[j] = reg
            s_d[j] = d
            if d > max_dist:
                continue
            body = tri_body[t]
            slot = -1
            for s in range(first_out, nout):
                if o_body[s] == body:
                    slot = s
                    break
            if slot >= 0 and d >= o_dist[slot]:
                continue
            if slot < 0:
                slot = nout
                nout += 1
            o_point[slot] = i
            o_tri[slot] = t
            o_body[slot] = body
            o_bary[slot, 0] = u
            o_bary[slot, 1] = v
            o_bary[slot, 2] = w
            o_dist[slot] = d  # unsigned until pass 2
            o_region[slot] = reg
            o_normal[slot, 0] = float(j)  # scratch row of the winner until pass 2
        # pass 2: sign and normal of each (point, body) contact
        for s in range(first_out, nout):
            jb = int(o_normal[s, 0])
            qx, qy, qz = s_q[jb, 0], s_q[jb, 1], s_q[jb, 2]
            dx, dy, dz = px - qx, py - qy, pz - qz
            d = o_dist[s]
            nx, ny, nz = s_n[jb, 0], s_n[jb, 1], s_n[jb, 2]
            if o_region[s] == REGION_FACE:
                # g = (x_s - q) . n in the face region (the exact plane distance)
                o_dist[s] = _dot(dx, dy, dz, nx, ny, nz)
            else:
                body = o_body[s]
                t0 = pair_tri[start + jb]
                a0 = tri[t0, 0]
                h2 = 0.0
                for cc in range(1, 3):
                    bc = tri[t0, cc]
                    h2 = max(h2, (x[bc, 0] - x[a0, 0]) ** 2 + (x[bc, 1] - x[a0, 1]) ** 2
                             + (x[bc, 2] - x[a0, 2]) ** 2)
                # same closest point: to round-off of the coordinates and of the triangle size
                tol = 1e-9 * (np.sqrt(h2) + abs(qx) + abs(qy) + abs(qz) + d)
                tol2 = tol * tol
                sx, sy, sz = 0.0, 0.0, 0.0
                for q in range(start, stop):
                    j = q - start
                    t = pair_tri[q]
                    if tri_body[t] != body or s_d[j] > max_dist:
                        continue
                    e2 = (s_q[j, 0] - qx) ** 2 + (s_q[j, 1] - qy) ** 2 + (s_q[j, 2] - qz) ** 2
                    if e2 > tol2:
                        continue
                    wgt = _feature_weight(x, tri, t, s_reg[j], s_bary[j, 0], s_bary[j, 1],
                                          s_bary[j, 2])
                    sx += wgt * s_n[j, 0]
                    sy += wgt * s_n[j, 1]
                    sz += wgt * s_n[j, 2]
                sgn = 1.0 if _dot(dx, dy, dz, sx, sy, sz) >= 0.0 else -1.0
                o_dist[s] = sgn * d
                sn = np.sqrt(sx * sx + sy * sy + sz * sz)
                if d > 1e-14 * (1.0 + abs(px) + abs(py) + abs(pz)):
                    nx, ny, nz = sgn * dx / d, sgn * dy / d, sgn * dz / d
                elif sn > 0.0:
                    nx, ny, nz = sx / sn, sy / sn, sz / sn
            o_normal[s, 0] = nx
            o_normal[s, 1] = ny
            o_normal[s, 2] = nz
        start = stop
    return nout


def nearest_triangles(
    points: np.ndarray,
    point_body: np.ndarray,
    triangles,
    tri_body: np.ndarray,
    pair_point: np.ndarray,
    pair_tri: np.ndarray,
    max_distance: float = np.inf,
) -> dict[str, np.ndarray]:
    """Narrow phase: closest candidate triangle of each other body for each slave point.

    Parameters
    ----------
    points : (n, 3) float array
        Slave points [m].
    point_body : (n,) int array
        Body id of each point.
    triangles : (m, 3, 3) float array, or tuple (x, tri)
        Master triangles [m].
    tri_body : (m,) int array
        Body id of each triangle.
    pair_point, pair_tri : (k,) int arrays
        Candidate pairs grouped by point (as returned by :func:`candidate_pairs`).
    max_distance : float
        Pairs with ``|dist| > max_distance`` [m] are ignored.

    Returns
    -------
    dict
        ``point`` (c,), ``tri`` (c,), ``body`` (c,) master body id, ``bary`` (c, 3), ``dist``
        (c,) signed distance [m] (negative = penetration), ``region`` (c,), ``normal`` (c, 3)
        unit outward normal of the master at the closest point.  In a face region the sign and
        the normal are the face's; at an edge or vertex the sign is that of ``(p - q) . N``
        with ``N`` the angle-weighted pseudo-normal of the feature (sum of the normals of the
        candidate triangles whose closest point is ``q``, weighted by their angle at ``q``), and
        the normal is ``sign * (p - q) / |p - q|``.  All triangles of the master incident to
        the feature must be among the candidates (true for any broad phase that keeps every
        triangle within the search distance).  One row per (point, master
        body) that has a candidate; a point on an edge or vertex shared by several triangles of
        one body appears once.
    """
    pts = _as_points(points, "points")
    x, tri = _triangles_index_form(triangles)
    pb = np.ascontiguousarray(point_body, dtype=np.int64)
    tb = np.ascontiguousarray(tri_body, dtype=np.int64)
    if pb.shape != (pts.shape[0],) or tb.shape != (tri.shape[0],):
        raise InputError("point_body must have shape (n,) and tri_body shape (m,)")
    pp = _as_index(pair_point, "pair_point", pts.shape[0])
    pt = _as_index(pair_tri, "pair_tri", tri.shape[0])
    if pp.shape != pt.shape:
        raise InputError("pair_point and pair_tri differ in length")
    if pp.size > 1 and np.any(np.diff(pp) < 0):
        order = np.argsort(pp, kind="stable")
        pp, pt = pp[order], pt[order]
    k = pp.shape[0]
    out = _alloc_nearest(k)
    nout = _nearest_kernel(pts, pb, x, tri, tb, pp, pt, float(max_distance), *out)
    names = ("point", "tri", "body", "bary", "dist", "region", "normal")
    return {nm: arr[:nout] for nm, arr in zip(names, out)}


def body_pair_gaps(
    points: np.ndarray,
    point_body: np.ndarray,
    triangles,
    tri_body: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smallest signed gap between each pair of bodies closer than ``radius``.

    Every point of a body is measured against the surface triangles of the other bodies
    (both ways), so for two meshed grains the result is the gap between their surfaces as seen
    from their nodes; negative means overlap (its depth).

    Parameters
    ----------
    points : (n, 3) float array
        Surface nodes [m].
    point_body : (n,) int array
        Body id of each point.
    triangles : (m, 3, 3) float array, or tuple (x, tri)
        Surface triangles [m], oriented outward.
    tri_body : (m,) int array
        Body id of each triangle.
    radius : float
        Largest gap of interest [m] (> 0); pairs farther apart are not listed.

    Returns
    -------
    body_a, body_b : (p,) int arrays
        Body ids, ``body_a < body_b``.
    gap : (p,) float array
        Smallest signed node-to-surface distance between the two bodies [m].
    """
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"radius must be finite and > 0; got {radius}")
    pp, pt = candidate_pairs(points, point_body, triangles, tri_body, radius)
    near = nearest_triangles(points, point_body, triangles, tri_body, pp, pt, max_distance=radius)
    pb = np.asarray(point_body, dtype=np.int64)[near["point"]]
    a = np.minimum(pb, near["body"])
    b = np.maximum(pb, near["body"])
    if a.size == 0:
        return a, b, np.empty(0)
    key = np.stack([a, b], axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    gap = np.full(uniq.shape[0], np.inf)
    np.minimum.at(gap, inv.ravel(), near["dist"])
    return uniq[:, 0].copy(), uniq[:, 1].copy(), gap


def _alloc_nearest(k: int):
    return (np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64),
            np.empty((k, 3)), np.empty(k), np.empty(k, dtype=np.int8), np.empty((k, 3)))


# ---------------------------------------------------------------------------------------------
# skin (Verlet list) tracking
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _max_move_sq(x, x_ref):
    best = 0.0
    for i in range(x.shape[0]):
        d = (x[i, 0] - x_ref[i, 0]) ** 2 + (x[i, 1] - x_ref[i, 1]) ** 2 + (x[i, 2] - x_ref[i, 2]) ** 2
        if d > best:
            best = d
    return best


class SkinTracker:
    """Decide when a candidate list built with ``radius + skin`` is stale.

    After a build at positions ``x0`` the list stays complete for pairs closer than ``radius``
    as long as every point has moved less than ``skin / 2`` (two points approaching each other
    close the gap by at most ``skin``).

    Parameters
    ----------
    skin : float
        Skin distance [m] (> 0).
    """

    def __init__(self, skin: float):
        if not (np.isfinite(skin) and skin > 0):
            raise InputError(f"skin must be finite and > 0; got {skin}")
        self.skin = float(skin)
        self._x_ref: np.ndarray | None = None
        self.n_builds = 0

    def needs_rebuild(self, x: np.ndarray) -> bool:
        """True before the first build, when the point count changed, or when some point of
        ``x`` (n, 3) [m] moved more than ``skin / 2`` since :meth:`mark_built`."""
        if self._x_ref is None or self._x_ref.shape != x.shape:
            return True
        return _max_move_sq(x, self._x_ref) > (0.5 * self.skin) ** 2

    def mark_built(self, x: np.ndarray) -> None:
        """Record ``x`` (n, 3) [m] as the positions of the latest build."""
        if self._x_ref is None or self._x_ref.shape != x.shape:
            self._x_ref = np.array(x, dtype=np.float64, copy=True)
        else:
            self._x_ref[...] = x
        self.n_builds += 1
