"""Closest point on triangles (fem_grains.geometry), broad phase and narrow phase
(fem_grains.solver.contact.broad_phase, .narrow_phase)."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains import geometry as geom
from fem_grains.solver import contact as cg

from fem_grains.geometry import octahedral_sphere as sphere_surface

# Round-off bound of a closest-point computation on O(1) coordinates: some ten dependent
# roundings of O(1) values, and numba's fastmath may contract any of them into FMAs (another
# CPU rounds differently): 32 eps absolute. (np.allclose's default rtol = 1e-5 is switched off.)
EPS = np.finfo(np.float64).eps
TOL = 32 * EPS


def _brute_closest(p, a, b, c):
    """Independent enumeration: projection on the plane if inside, else best of edges/vertices."""
    best = (np.inf, None, None)
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    q = p - np.dot(p - a, n) * n
    # barycentrics of q by least squares
    M = np.column_stack([b - a, c - a])
    vw, *_ = np.linalg.lstsq(M, q - a, rcond=None)
    u = 1 - vw.sum()
    if u >= 0 and vw[0] >= 0 and vw[1] >= 0:
        best = (np.linalg.norm(p - q), q, geom.REGION_FACE)
    for (s, e, reg_e, reg_s, reg_t) in ((a, b, geom.REGION_EDGE01, geom.REGION_VERTEX0, geom.REGION_VERTEX1),
                                        (b, c, geom.REGION_EDGE12, geom.REGION_VERTEX1, geom.REGION_VERTEX2),
                                        (c, a, geom.REGION_EDGE20, geom.REGION_VERTEX2, geom.REGION_VERTEX0)):
        t = np.dot(p - s, e - s) / np.dot(e - s, e - s)
        reg = reg_e if 0 < t < 1 else (reg_s if t <= 0 else reg_t)
        t = min(max(t, 0.0), 1.0)
        qq = s + t * (e - s)
        d = np.linalg.norm(p - qq)
        if d < best[0] - 1e-13:
            best = (d, qq, reg)
    sign = 1.0 if np.dot(p - best[1], n) >= 0 else -1.0
    return sign * best[0], best[1], best[2], n


def test_closest_point_every_region_matches_brute_force():
    rng = np.random.default_rng(1)
    m = 3000
    tri = rng.normal(size=(m, 3, 3))
    # points scattered around each triangle's centroid at the triangle's own scale: every
    # Voronoi region (face, 3 edges, 3 vertices) is hit many times
    pts = tri.mean(axis=1) + 1.5 * rng.normal(size=(m, 3))
    closest, bary, dist, region = cg.closest_points_on_triangles(pts, tri)
    seen = set()
    for i in range(m):
        d, q, reg, n = _brute_closest(pts[i], *tri[i])
        scale = 1.0 + np.abs(tri[i]).max() + np.abs(pts[i]).max()
        # round-off: a few hundred ulps of the coordinates' scale
        assert abs(dist[i] - d) < 1e-10 * scale
        assert np.allclose(closest[i], q, atol=1e-9 * scale)
        # the region is ambiguous only when the point sits on a region boundary (measure zero)
        assert region[i] == reg
        assert np.allclose(bary[i] @ tri[i], closest[i], atol=1e-12 * scale)
        assert bary[i].min() >= -1e-15 and abs(bary[i].sum() - 1) < 1e-14
        seen.add(int(reg))
    assert seen == set(range(7))


def test_signed_distance_face_region_is_plane_distance():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    pts = np.array([[0.2, 0.2, 0.3], [0.2, 0.2, -0.4], [2.0, 2.0, -1.0], [-1.0, -1.0, 0.5]])
    tri = np.broadcast_to(np.stack([a, b, c]), (4, 3, 3))
    _, bary, dist, region = cg.closest_points_on_triangles(pts, tri)
    assert np.allclose(dist[:2], [0.3, -0.4], rtol=0, atol=TOL)
    assert list(region) == [geom.REGION_FACE, geom.REGION_FACE, geom.REGION_EDGE12, geom.REGION_VERTEX0]
    assert dist[2] < 0 and dist[3] > 0
    assert np.isclose(dist[3], 1.5)  # sqrt(1 + 1 + 0.25)
    # index form gives the same answer
    x = np.stack([a, b, c])
    out = cg.closest_points_on_triangles(pts, (x, np.array([[0, 1, 2]])), np.arange(4), np.zeros(4, int))
    assert np.array_equal(out[2], dist)


def test_degenerate_triangle_falls_back_to_segments():
    tri = np.array([[[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]])  # collinear
    _, _, dist, _ = cg.closest_points_on_triangles(np.array([[1.5, 1.0, 0.0]]), tri)
    assert abs(abs(dist[0]) - 1.0) < TOL


def test_closest_points_bad_input():
    with pytest.raises(InputError, match="points"):
        cg.closest_points_on_triangles(np.full((1, 3), np.nan), np.zeros((1, 3, 3)))
    with pytest.raises(InputError, match="pair_tri"):
        cg.closest_points_on_triangles(np.zeros((1, 3)), np.zeros((1, 3, 3)), [0], [5])
    with pytest.raises(InputError, match="one to one"):
        cg.closest_points_on_triangles(np.zeros((2, 3)), np.zeros((1, 3, 3)))


def test_candidate_pairs_equal_brute_force_box_test():
    rng = np.random.default_rng(2)
    xs, ts, bodies_p, bodies_t = [], [], [], []
    off = 0
    for b in range(6):
        x, t = sphere_surface(3, rng.uniform(0, 2.5, size=3), 0.6)
        xs.append(x)
        ts.append(t + off)
        off += len(x)
        bodies_p.append(np.full(len(x), 10 * b + 3))  # arbitrary body ids
        bodies_t.append(np.full(len(t), 10 * b + 3))
    x, tri = np.vstack(xs), np.vstack(ts)
    pb, tb = np.concatenate(bodies_p), np.concatenate(bodies_t)
    r = 0.05
    pp, pt = cg.candidate_pairs(x, pb, (x, tri), tb, r)
    lo = x[tri].min(axis=1) - r
    hi = x[tri].max(axis=1) + r
    inside = np.all((x[:, None] >= lo[None]) & (x[:, None] <= hi[None]), axis=2) & (pb[:, None] != tb[None])
    bp, bt = np.nonzero(inside)
    assert len(pp) > 0
    got = set(zip(pp.tolist(), pt.tolist()))
    assert len(got) == len(pp)  # no duplicates
    assert got == set(zip(bp.tolist(), bt.tolist()))
    assert np.all(np.diff(pp) >= 0)
    # a coarse and a fine explicit cell size give the same set (the hash changes, not the answer)
    for h in (0.01, 1.0):
        pp2, pt2 = cg.candidate_pairs(x, pb, (x, tri), tb, r, cell_size=h)
        assert set(zip(pp2.tolist(), pt2.tolist())) == got


def test_candidate_pairs_isolated_bodies_and_self_contact():
    x1, t1 = sphere_surface(2, np.zeros(3), 1.0)
    x2, t2 = sphere_surface(2, np.array([5.0, 0, 0]), 1.0)
    x = np.vstack([x1, x2])
    tri = np.vstack([t1, t2 + len(x1)])
    pb = np.r_[np.zeros(len(x1), int), np.ones(len(x2), int)]
    tb = np.r_[np.zeros(len(t1), int), np.ones(len(t2), int)]
    pp, _ = cg.candidate_pairs(x, pb, (x, tri), tb, 0.1)
    assert pp.size == 0
    # with self-contact every node finds triangles of its own body but none it is a corner of
    pp, pt = cg.candidate_pairs(x, pb, (x, tri), tb, 0.1, self_contact=True,
                                point_ids=np.arange(len(x)), tri_nodes=tri)
    assert pp.size > 0
    assert not np.any(np.any(tri[pt] == pp[:, None], axis=1))


def _grid_surface(n, h, z=0.0):
    """Flat n x n grid of squares split into triangles, normal +z."""
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    x = np.column_stack([ii.ravel() * h, jj.ravel() * h, np.full(ii.size, z)])
    idx = lambda i, j: i * (n + 1) + j  # noqa: E731
    tris = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [(a, b, c), (a, c, d)]
    return x, np.array(tris, dtype=np.int64)


def test_nearest_one_contact_per_node_on_shared_edges_and_vertices():
    h = 1.0
    xm, tm = _grid_surface(4, h)
    # slave points exactly above interior grid vertices (shared by up to 6 triangles), above
    # edge midpoints (shared by 2) and above face centres, all penetrating by 0.1
    pts = []
    for i in range(1, 4):
        for j in range(1, 4):
            pts += [(i, j), (i + 0.5, j), (i, j + 0.5), (i + 0.5, j + 0.5), (i + 0.25, j + 0.75)]
    pts = np.array([(a * h, b * h, -0.1) for a, b in pts])
    pb = np.zeros(len(pts), int)
    tb = np.ones(len(tm), int)
    pp, pt = cg.candidate_pairs(pts, pb, (xm, tm), tb, 0.3)
    near = cg.nearest_triangles(pts, pb, (xm, tm), tb, pp, pt)
    # each slave point gets exactly one contact although several triangles tie
    assert np.array_equal(np.sort(near["point"]), np.arange(len(pts)))
    assert np.allclose(near["dist"], -0.1, rtol=0, atol=TOL)
    assert np.allclose(near["normal"], [0, 0, 1], rtol=0, atol=TOL)
    # the contact point is the projection, and its barycentrics reproduce it
    q = np.einsum("kj,kjd->kd", near["bary"], xm[tm[near["tri"]]])
    assert np.allclose(q[:, :2], pts[near["point"], :2], rtol=0, atol=4 * TOL)
    assert np.any(near["region"] != geom.REGION_FACE)  # ties on edges/vertices really happened


def test_nearest_at_convex_cube_corner_and_edge():
    # cube [0,1]^3 surface, outward triangles
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    tri = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))], dtype=np.int64)
    n = np.cross(c[tri[:, 1]] - c[tri[:, 0]], c[tri[:, 2]] - c[tri[:, 0]])
    assert np.all(np.einsum("ij,ij->i", n, c[tri].mean(1) - 0.5) > 0)  # outward
    # outside the corner (vertex region of 3-6 triangles) and outside an edge; inside a face
    pts = np.array([[1.1, 1.1, 1.1], [0.5, 1.1, 1.1], [0.5, 0.5, 0.95], [0.9, 0.95, 0.97]])
    pb = np.zeros(4, int)
    tb = np.ones(len(tri), int)
    pp, pt = cg.candidate_pairs(pts, pb, (c, tri), tb, 0.5)
    near = cg.nearest_triangles(pts, pb, (c, tri), tb, pp, pt)
    assert np.array_equal(near["point"], np.arange(4))
    assert np.allclose(near["dist"][:2], [np.sqrt(3) * 0.1, np.sqrt(2) * 0.1], atol=1e-14)
    assert np.allclose(near["normal"][0], np.ones(3) / np.sqrt(3), atol=1e-14)
    assert np.allclose(near["dist"][2], -0.05, atol=1e-14)
    assert np.allclose(near["normal"][2], [0, 0, 1])
    # a node inside near the corner: nearest face is the one 0.03 away (z = 1)
    assert np.isclose(near["dist"][3], -0.03) and np.allclose(near["normal"][3], [0, 0, 1])


def test_skin_tracker_rebuild_rule():
    tr = cg.SkinTracker(0.2)
    x = np.zeros((5, 3))
    assert tr.needs_rebuild(x)
    tr.mark_built(x)
    y = x.copy()
    y[3, 0] = 0.099
    assert not tr.needs_rebuild(y)
    y[3, 0] = 0.101
    assert tr.needs_rebuild(y)
    with pytest.raises(InputError, match="skin"):
        cg.SkinTracker(0.0)


def test_skin_list_stays_complete():
    """Pairs found with radius + skin at the build still contain every pair within radius
    after arbitrary moves below skin / 2."""
    rng = np.random.default_rng(3)
    x1, t1 = sphere_surface(3, np.zeros(3), 1.0)
    x2, t2 = sphere_surface(3, np.array([2.02, 0, 0]), 1.0)
    x = np.vstack([x1, x2])
    tri = np.vstack([t1, t2 + len(x1)])
    pb = np.r_[np.zeros(len(x1), int), np.ones(len(x2), int)]
    tb = np.r_[np.zeros(len(t1), int), np.ones(len(t2), int)]
    radius, skin = 0.05, 0.04
    pp, pt = cg.candidate_pairs(x, pb, (x, tri), tb, radius + skin)
    built = set(zip(pp.tolist(), pt.tolist()))
    move = rng.normal(size=x.shape)
    move *= (0.499 * skin) / np.linalg.norm(move, axis=1, keepdims=True)
    y = x + move
    pp2, pt2 = cg.candidate_pairs(y, pb, (y, tri), tb, radius)
    assert len(pp2) > 0
    assert set(zip(pp2.tolist(), pt2.tolist())) <= built
    # the exact-distance pruned lists keep the same guarantee for pairs within radius
    ppp, ppt = cg.candidate_pairs(x, pb, (x, tri), tb, radius + skin, prune=True)
    assert len(ppp) < len(pp)
    pruned = set(zip(ppp.tolist(), ppt.tolist()))
    q2, t2 = cg.candidate_pairs(y, pb, (y, tri), tb, radius, prune=True)
    assert len(q2) > 0 and set(zip(q2.tolist(), t2.tolist())) <= pruned


def test_candidate_pairs_sparse_domain_uses_hash_and_matches_brute_force():
    """Two touching pairs of spheres 1000 radii apart: the dense grid would be huge, so the
    cells are hashed; the answer must not change."""
    parts = [(sphere_surface(2, np.array(c, float), 1.0), b) for b, c in
             enumerate([(0, 0, 0), (1.98, 0, 0), (1000, 1000, 0), (1000, 1001.98, 0)])]
    xs, ts, pb, tb, off = [], [], [], [], 0
    for (x, t), b in parts:
        xs.append(x)
        ts.append(t + off)
        off += len(x)
        pb.append(np.full(len(x), b))
        tb.append(np.full(len(t), b))
    x, tri, pb, tb = np.vstack(xs), np.vstack(ts), np.concatenate(pb), np.concatenate(tb)
    r = 0.05
    pp, pt = cg.candidate_pairs(x, pb, (x, tri), tb, r)
    lo = x[tri].min(axis=1) - r
    hi = x[tri].max(axis=1) + r
    inside = np.all((x[:, None] >= lo[None]) & (x[:, None] <= hi[None]), axis=2) & (pb[:, None] != tb[None])
    bp, bt = np.nonzero(inside)
    assert len(pp) == len(bp) > 0
    assert set(zip(pp.tolist(), pt.tolist())) == set(zip(bp.tolist(), bt.tolist()))
    assert {0, 1, 2, 3} == set(pb[pp].tolist())


def test_candidate_pairs_bad_input():
    x = np.zeros((3, 3))
    with pytest.raises(InputError, match="radius"):
        cg.candidate_pairs(x, np.zeros(3, int), np.zeros((1, 3, 3)), np.ones(1, int), -1.0)
    with pytest.raises(InputError, match="point_body"):
        cg.candidate_pairs(x, np.zeros(2, int), np.zeros((1, 3, 3)), np.ones(1, int), 1.0)


def test_body_pair_gaps_two_spheres():
    """Body 0 with a sphere 0.1 away (vertices facing on the x axis), one overlapping it by
    0.05 (on the y axis), and those two far apart from each other."""
    x1, t1 = sphere_surface(3, np.zeros(3), 1.0)
    x2, t2 = sphere_surface(3, np.array([2.1, 0, 0]), 1.0)
    x3, t3 = sphere_surface(3, np.array([0, 2.0 - 0.05, 0]), 1.0)
    x = np.vstack([x1, x2, x3])
    n1, n2 = len(x1), len(x1) + len(x2)
    tri = np.vstack([t1, t2 + n1, t3 + n2])
    pb = np.r_[np.zeros(len(x1), int), np.full(len(x2), 5), np.full(len(x3), 9)]
    tb = np.r_[np.zeros(len(t1), int), np.full(len(t2), 5), np.full(len(t3), 9)]
    a, b, gap = cg.body_pair_gaps(x, pb, (x, tri), tb, 0.3)
    got = {(int(i), int(j)): g for i, j, g in zip(a, b, gap)}
    assert set(got) == {(0, 5), (0, 9)}  # 5 and 9 are more than 0.3 apart
    # outside a convex polyhedron, a point in a vertex's normal cone is nearest to that vertex:
    # exactly 0.1 (round-off)
    assert np.isclose(got[(0, 5)], 0.1, atol=1e-12)
    # inside, 0.05 behind a vertex, the nearest point is on a face tilted by phi from the axis:
    # depth 0.05 cos(phi), phi < 10 degrees for faces of edge ~0.2 on a unit sphere
    assert -0.05 <= got[(0, 9)] < -0.05 * np.cos(np.radians(10.0))


# ---------------------------------------------------------------------------------------------
# sign of edge and vertex contacts: angle-weighted pseudo-normal of the closest feature
# ---------------------------------------------------------------------------------------------
def _box_surface(n):
    """Outward triangles of the unit cube with an n x n grid on each face (shared nodes)."""
    g = np.linspace(0.0, 1.0, n + 1)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    tris = []
    for axis in range(3):
        for side in (0, n):
            sl = [slice(None)] * 3
            sl[axis] = side
            f = idx[tuple(sl)]  # (n+1, n+1) grid over the two other axes, in increasing order
            for i in range(n):
                for j in range(n):
                    a, b, c, d = f[i, j], f[i + 1, j], f[i + 1, j + 1], f[i, j + 1]
                    tris += [(a, b, c), (a, c, d)]
    tri = np.array(tris, dtype=np.int64)
    p = x[tri]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.einsum("ij,ij->i", nrm, p.mean(1) - 0.5) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return x, tri


def _all_pairs(n_points, n_tri):
    return np.repeat(np.arange(n_points), n_tri), np.tile(np.arange(n_tri), n_points)


def test_nearest_beside_edge_level_with_face_is_outside():
    # the reported case: a slab node level with a block's bottom face, just beside its edge.
    # The block is rotated so that "level" holds only to round-off: (p - q) . n of the bottom
    # triangles is then +-1e-17, and a sign read from one tied face is a coin toss.
    xb, tri = _box_surface(2)
    delta = 0.05
    ys = np.array([0.0, 0.13, 0.25, 0.5, 0.77, 1.0])  # vertices (0, 0.5, 1) and edge points
    pts = np.concatenate([
        np.column_stack([np.full(ys.size, 1 + delta), ys, np.zeros(ys.size)]),    # beside x = 1
        np.column_stack([ys, np.full(ys.size, -delta), np.zeros(ys.size)]),       # beside y = 0
        [[1 + delta, 1 + delta, 0.0], [-delta, -delta, 0.0]],                      # beside corners
    ])
    expect = np.concatenate([np.full(2 * ys.size, delta), np.full(2, np.sqrt(2) * delta)])
    rng = np.random.default_rng(7)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot *= np.sign(np.linalg.det(rot))  # proper rotation: keeps the orientation
    for r in (np.eye(3), rot):
        x = xb @ r.T
        p = pts @ r.T
        pb = np.zeros(len(p), int)
        tb = np.ones(len(tri), int)
        for order in (np.arange(len(tri)), np.arange(len(tri))[::-1]):  # tie order is irrelevant
            pp, pt = _all_pairs(len(p), len(tri))
            near = cg.nearest_triangles(p, pb, (x, tri[order]), tb, pp, pt)
            assert np.array_equal(near["point"], np.arange(len(p)))
            # round-off of unit-size coordinates: 1e-14
            assert np.allclose(near["dist"], expect, atol=1e-14)
            q = np.einsum("kj,kjd->kd", near["bary"], x[tri[order][near["tri"]]])
            # the contact normal points from the closest point to the (outside) node
            d = p - q
            assert np.allclose(near["normal"], d / np.linalg.norm(d, axis=1)[:, None], atol=1e-12)


def _star_prism(n_tips=8, r_out=1.0, r_in=0.4, h=0.6):
    """Closed prism on a star polygon: sharp convex edges (27 deg tips), sharp reflex edges
    (notches opening 72 deg: the two face normals more than 90 deg apart), vertices."""
    ang = np.pi / 2 + np.arange(2 * n_tips) * np.pi / n_tips
    rad = np.where(np.arange(2 * n_tips) % 2 == 0, r_out, r_in)
    poly = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])  # counter-clockwise
    m = len(poly)
    x = np.concatenate([np.column_stack([poly, np.zeros(m)]), np.column_stack([poly, np.full(m, h)]),
                        [[0.0, 0.0, 0.0], [0.0, 0.0, h]]])
    cb, ct = 2 * m, 2 * m + 1
    tris = []
    for i in range(m):
        j = (i + 1) % m
        tris += [(ct, m + i, m + j), (cb, j, i), (i, j, m + j), (i, m + j, m + i)]
    return x, np.array(tris, dtype=np.int64), poly, h


def test_nearest_sign_is_inside_outside_of_closed_nonconvex_surface():
    from matplotlib.path import Path

    x, tri, poly, h = _star_prism()
    rng = np.random.default_rng(3)
    # points all around the star, many close to its sharp tips and reflex notches
    tips = np.column_stack([poly, rng.uniform(-0.1, h + 0.1, len(poly))])
    pts = np.concatenate([
        rng.uniform([-1.2, -1.2, -0.25], [1.2, 1.2, h + 0.25], (3000, 3)),
        np.repeat(tips, 60, axis=0) + rng.normal(scale=0.06, size=(60 * len(poly), 3)),
    ])
    inside = Path(poly).contains_points(pts[:, :2]) & (pts[:, 2] > 0) & (pts[:, 2] < h)
    _, _, dpair, _ = cg.closest_points_on_triangles(pts, (x, tri), *_all_pairs(len(pts), len(tri)))
    dpair = dpair.reshape(len(pts), len(tri))
    dmin = np.abs(dpair).min(axis=1)
    keep = dmin > 1e-9  # the inside test of Path is undecided on the surface itself
    pts, inside, dpair, dmin = pts[keep], inside[keep], dpair[keep], dmin[keep]
    pb = np.zeros(len(pts), int)
    tb = np.ones(len(tri), int)
    near = cg.nearest_triangles(pts, pb, (x, tri), tb, *_all_pairs(len(pts), len(tri)))
    assert np.array_equal(near["point"], np.arange(len(pts)))
    # magnitude: the unsigned distance to the surface; sign: exactly the inside/outside test
    assert np.allclose(np.abs(near["dist"]), dmin, atol=1e-13)
    assert np.array_equal(near["dist"] < 0, inside)
    # the test really covers the hard cases: nodes nearest to an edge or vertex where one of the
    # tied triangles' own face normal gives the wrong sign (the former rule's failure)
    tied = np.abs(np.abs(dpair) - dmin[:, None]) < 1e-12
    wrong = np.any(tied & ((dpair < 0) != inside[:, None]), axis=1)
    assert wrong.sum() > 20 and np.all(near["region"][wrong] != geom.REGION_FACE)
    assert np.any(inside & wrong) and np.any(~inside & wrong)  # reflex and convex features
    # normal of edge/vertex contacts: from the closest point to the node, outward
    q = np.einsum("kj,kjd->kd", near["bary"], x[tri[near["tri"]]])
    ev = near["region"] != geom.REGION_FACE
    d = (pts - q)[ev] * np.sign(near["dist"][ev])[:, None]
    assert np.allclose(near["normal"][ev], d / np.linalg.norm(d, axis=1)[:, None], atol=1e-10)


def test_nearest_sharp_convex_edge_and_reflex_edge():
    # A 30-degree knife edge along y (faces z = +-tan(15 deg) x, x <= 0, apex at x = 0) and a
    # point outside beyond it whose (p - q) has a negative component along one face normal.
    s, c = np.sin(np.radians(15)), np.cos(np.radians(15))
    n_up, n_dn = np.array([s, 0, c]), np.array([s, 0, -c])
    x = np.array([[0.0, -1, 0], [0.0, 1, 0], [-c, -1, s], [-c, 1, s], [-c, -1, -s], [-c, 1, -s]])
    tri = np.array([[0, 1, 3], [0, 3, 2], [0, 4, 5], [0, 5, 1]], dtype=np.int64)
    nt = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    assert np.allclose(nt / np.linalg.norm(nt, axis=1)[:, None], [n_up, n_up, n_dn, n_dn])
    # in the edge's normal cone (between n_up and n_dn) but below the upper face's plane
    p_out = 0.1 * (0.9 * n_dn + 0.1 * n_up)
    assert p_out @ n_up < 0 and p_out @ n_dn > 0
    # the reflex edge: the same two faces with the body on the other side (normals flipped)
    for tris, p, sign in ((tri, p_out, 1.0), (tri[:, [0, 2, 1]], p_out, -1.0)):
        for order in (np.arange(4), np.arange(4)[::-1]):
            near = cg.nearest_triangles(p[None], [0], (x, tris[order]), np.ones(4, int),
                                        np.zeros(4, int), np.arange(4))
            assert near["region"][0] != geom.REGION_FACE
            assert np.isclose(near["dist"][0], sign * np.linalg.norm(p), rtol=0, atol=TOL)
            assert np.allclose(near["normal"][0], sign * p / np.linalg.norm(p), rtol=0, atol=4 * TOL)
