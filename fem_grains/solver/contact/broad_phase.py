"""Broad phase of the contact search: body boxes, a spatial hash on triangle boxes, skin tracking.

Plain numpy arrays in SI units (metres); nothing depends on dolfinx.

* :func:`candidate_pairs` -- every (point, triangle of another body) pair within a search
  distance: bounding boxes per body first (sort and sweep; bodies with no neighbour drop out),
  then a spatial hash on the surface triangles' boxes inflated by the distance (cell size about
  the mean triangle box, counting sort into a dense grid or a power-of-two table: O(n) build and
  query; Teschner et al. 2003, "Optimized spatial hashing for collision detection of deformable
  objects").  ``prune=True`` keeps only the pairs whose exact distance
  (:func:`fem_grains.geometry.closest_point_indexed`) is within it.
* :func:`candidate_pairs_dense` and :func:`prune_pairs` -- the same on arrays validated once
  (the per-step path of :class:`~fem_grains.solver.contact.node_to_surface.SurfaceContact`).
* :func:`body_boxes` -- axis-aligned bounding box of each body's points.
* :class:`SkinTracker` -- tells when the candidate list must be rebuilt: when some point has
  moved more than ``skin / 2`` since the last build (then no pair closer than ``radius`` can
  have been missed by a search with ``radius + skin``; the Verlet-list rule).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fem_grains.errors import InputError
from fem_grains.geometry import closest_point_indexed, validate_points, validate_triangles

__all__ = ["candidate_pairs", "candidate_pairs_dense", "prune_pairs", "body_boxes", "SkinTracker"]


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
def prune_pairs(points, x, tri, pair_point, pair_tri, max_dist):
    """Keep the pairs whose exact point-triangle distance is <= max_dist (order preserved).

    Compiled; ``points``, ``x``, ``tri`` and the pairs as for :func:`candidate_pairs_dense`.
    """
    k = pair_point.shape[0]
    keep = np.empty(k, dtype=np.bool_)
    n = 0
    for q in range(k):
        i = pair_point[q]
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        _, _, _, _, _, _, _, qx, qy, qz = closest_point_indexed(px, py, pz, x, tri, pair_tri[q])
        dx = px - qx
        dy = py - qy
        dz = pz - qz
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


def candidate_pairs_dense(points, point_body, x, tri, tri_body, nbody, radius, cell_size,
                          self_contact, point_ids, tri_nodes):
    """:func:`candidate_pairs` on validated arrays, for callers that validated them once.

    ``points`` (n, 3) and ``x`` (N, 3) C-contiguous float64 [m], ``tri`` (m, 3) int32 or int64 corner
    indices into ``x``, ``point_body`` and ``tri_body`` dense body indices 0..nbody-1 (int32 or int64),
    ``radius`` [m], ``cell_size`` [m] or None, ``point_ids`` and ``tri_nodes`` int64 arrays
    (empty unless self-contact excludes a point's own triangles).  Returns (pair_point,
    pair_tri) as :func:`candidate_pairs` (without pruning: see :func:`prune_pairs`).
    """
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
    pts = validate_points(points, "points")
    x, tri = validate_triangles(tri_x)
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
    pp, pt = candidate_pairs_dense(pts, pbd, x, tri, tbd, nbody, float(radius), cell_size,
                                   bool(self_contact), ids_p, tn)
    if prune:
        pp, pt = prune_pairs(pts, x, tri, pp, pt, float(radius))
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
    pts = validate_points(points, "points")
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

    def mark_built(self, x: np.ndarray | None) -> None:
        """Record ``x`` (n, 3) [m] as the positions of the latest build; None counts the build
        without keeping positions (a caller that applies the skin rule itself), and the next
        :meth:`needs_rebuild` is then True."""
        if x is None:
            self._x_ref = None
        elif self._x_ref is None or self._x_ref.shape != x.shape:
            self._x_ref = np.array(x, dtype=np.float64, copy=True)
        else:
            self._x_ref[...] = x
        self.n_builds += 1
