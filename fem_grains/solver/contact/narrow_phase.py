"""Narrow phase of the contact search: the closest master triangle per slave point and body.

Plain numpy arrays in SI units (metres); nothing depends on dolfinx.

* :func:`nearest_triangles` -- for each slave point the closest triangle of each other body
  among the broad phase's candidates (one contact per slave point per master body, however many
  triangles share the closest edge or vertex), signed at edges and vertices by the
  angle-weighted pseudo-normal of the closest feature: an exact inside/outside test for a
  closed oriented surface (Baerentzen & Aanaes 2005, "Signed distance computation using the
  angle weighted pseudonormal", IEEE TVCG 11(3)).  The feature weights are the triangles'
  interior angles at a vertex and pi at an edge.
* :func:`nearest_triangles_kernel` and :func:`nearest_buffers` -- the compiled core on
  validated arrays (the per-step path of
  :class:`~fem_grains.solver.contact.node_to_surface.SurfaceContact`).
* :func:`body_pair_gaps` -- the smallest signed gap between each pair of bodies closer than a
  distance (broad and narrow phase together).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fem_grains.errors import InputError
from fem_grains.geometry import (
    REGION_FACE,
    REGION_VERTEX0,
    REGION_VERTEX1,
    REGION_VERTEX2,
    closest_point_indexed,
    dot3,
    validate_index,
    validate_points,
    validate_triangles,
)
from fem_grains.solver.contact.broad_phase import candidate_pairs

__all__ = ["nearest_triangles", "nearest_triangles_kernel", "nearest_buffers", "body_pair_gaps"]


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
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), dot3(ex, ey, ez, fx, fy, fz))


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
def nearest_triangles_kernel(points, point_body, x, tri, tri_body, pair_point, pair_tri, max_dist,
                    o_point, o_tri, o_body, o_bary, o_dist, o_region, o_normal):
    """Per slave point and master body, the candidate triangle of least distance, signed robustly.

    Compiled core of :func:`nearest_triangles` on validated arrays (``points``, ``x`` float64,
    ``tri`` int32 or int64, the pairs int64, bodies as dense int32 or int64 indices); the outputs ``o_*`` are the
    arrays of :func:`nearest_buffers`, of which the first ``n`` rows are filled (``n``
    returned).  Candidates must be grouped by point.  Two passes per point: the first finds, per master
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
            u, v, w, reg, nx, ny, nz, qx, qy, qz = closest_point_indexed(px, py, pz, x, tri, t)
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
            o_bary[slot, 0], o_bary[slot, 1], o_bary[slot, 2] = u, v, w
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
                o_dist[s] = dot3(dx, dy, dz, nx, ny, nz)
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
                sgn = 1.0 if dot3(dx, dy, dz, sx, sy, sz) >= 0.0 else -1.0
                o_dist[s] = sgn * d
                sn = np.sqrt(sx * sx + sy * sy + sz * sz)
                if d > 1e-14 * (1.0 + abs(px) + abs(py) + abs(pz)):
                    nx, ny, nz = sgn * dx / d, sgn * dy / d, sgn * dz / d
                elif sn > 0.0:
                    nx, ny, nz = sx / sn, sy / sn, sz / sn
            o_normal[s, 0], o_normal[s, 1], o_normal[s, 2] = nx, ny, nz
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
    pts = validate_points(points, "points")
    x, tri = validate_triangles(triangles)
    pb = np.ascontiguousarray(point_body, dtype=np.int64)
    tb = np.ascontiguousarray(tri_body, dtype=np.int64)
    if pb.shape != (pts.shape[0],) or tb.shape != (tri.shape[0],):
        raise InputError("point_body must have shape (n,) and tri_body shape (m,)")
    pp = validate_index(pair_point, "pair_point", pts.shape[0])
    pt = validate_index(pair_tri, "pair_tri", tri.shape[0])
    if pp.shape != pt.shape:
        raise InputError("pair_point and pair_tri differ in length")
    if pp.size > 1 and np.any(np.diff(pp) < 0):
        order = np.argsort(pp, kind="stable")
        pp, pt = pp[order], pt[order]
    k = pp.shape[0]
    out = nearest_buffers(k)
    nout = nearest_triangles_kernel(pts, pb, x, tri, tb, pp, pt, float(max_distance), *out)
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
    points, point_body, triangles, tri_body
        Surface nodes [m] with their body ids, and the surface triangles [m] (oriented outward)
        with theirs, as for :func:`nearest_triangles`.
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


def nearest_buffers(k: int) -> tuple[np.ndarray, ...]:
    """Output arrays of :func:`nearest_triangles_kernel` for up to ``k`` contacts: point, tri,
    body (int64), bary (k, 3), dist, region (int8), normal (k, 3)."""
    return (np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64),
            np.empty((k, 3)), np.empty(k), np.empty(k, dtype=np.int8), np.empty((k, 3)))
