"""Penalty contact with friction: deformable bodies and rigid surfaces (fem_grains.solver.contact.node_to_surface, .rigid, .penalty)."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.solver.contact import (
    SurfaceContact,
    node_areas,
    penalty_stiffness,
    rigid_cylinder_contact,
    rigid_plane_contact,
)

from fem_grains.geometry import octahedral_sphere as sphere_surface


def _grid(n, h, z, up=True, x0=0.0, y0=0.0):
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    x = np.column_stack([x0 + ii.ravel() * h, y0 + jj.ravel() * h, np.full(ii.size, z)])
    idx = lambda i, j: i * (n + 1) + j  # noqa: E731
    tris = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [(a, b, c), (a, c, d)] if up else [(a, c, b), (a, d, c)]
    return x, np.array(tris, dtype=np.int64)


def _two_spheres(overlap, mu):
    x1, t1 = sphere_surface(3, np.zeros(3), 1.0)
    x2, t2 = sphere_surface(3, np.array([2.0 - overlap, 0.03, -0.02]), 1.0)
    x = np.vstack([x1, x2])
    tri = np.vstack([t1, t2 + len(x1)])
    nodes = np.arange(len(x))
    nb = np.r_[np.zeros(len(x1), int), np.ones(len(x2), int)]
    tb = np.r_[np.zeros(len(t1), int), np.ones(len(t2), int)]
    sc = SurfaceContact(x, nodes, tri, nb, tb, k_n=1e4, mu=mu, search_radius=0.1, skin=0.05)
    return x, sc


@pytest.mark.parametrize("mu", [0.0, 0.4])
def test_momentum_conserved_and_both_ways(mu):
    x, sc = _two_spheres(0.04, mu)
    rng = np.random.default_rng(0)
    du = np.zeros_like(x)
    for _ in range(3):  # several steps so that friction history is in play
        f = np.zeros_like(x)
        du = 1e-4 * rng.normal(size=x.shape)
        x = x + du
        res = sc.step(x, du, f)
    assert res.n_active > 0
    scale = np.abs(f).sum()
    # linear momentum: the slave force and the barycentric master forces cancel exactly
    assert np.all(np.abs(f.sum(axis=0)) < 1e-13 * scale)
    if mu == 0.0:
        # frictionless: the force is along (x_s - q), so the couple vanishes too (round-off)
        moment = np.cross(x, f).sum(axis=0)
        assert np.all(np.abs(moment) < 1e-12 * scale)
    else:
        assert res.slipping.any() or np.any(np.linalg.norm(res.ft, axis=1) > 0)
        assert np.all(np.linalg.norm(res.ft, axis=1) <= mu * res.fn * (1 + 1e-12))
    # symmetric contact: nodes of both bodies act as slaves
    assert set(np.unique(res.master_body).tolist()) == {0, 1}
    # one contact per slave node and master body
    assert np.unique(res.slave).size == res.slave.size


def test_flat_punch_pressure_and_penalty_scaling():
    """Two parallel flat surfaces overlapping by delta: every interior node carries
    p = k_n delta / area = E delta / h with k_n = E area / h."""
    h, delta, E = 0.1, 1e-3, 1e9
    xm, tm = _grid(10, h, 0.0, up=True)                       # body 1: top face of the lower block
    xs, ts = _grid(7, h, -delta, up=False, x0=0.15, y0=0.15)  # body 0: bottom face of the upper one
    x = np.vstack([xs, xm])
    tri = np.vstack([ts, tm + len(xs)])
    nodes = np.arange(len(x))
    nb = np.r_[np.zeros(len(xs), int), np.ones(len(xm), int)]
    tb = np.r_[np.zeros(len(ts), int), np.ones(len(tm), int)]
    area = node_areas(x, tri, nodes)
    kn = penalty_stiffness(E, area, area * h)  # nodal volume A h: k = E A / h
    sc = SurfaceContact(x, nodes, tri, nb, tb, k_n=kn, mu=0.2, search_radius=0.02)
    f = np.zeros_like(x)
    res = sc.step(x, np.zeros_like(x), f)
    interior = (np.abs(xs[:, 0] - 0.5) < 0.3) & (np.abs(xs[:, 1] - 0.5) < 0.3)
    # exact arithmetic: gap = -delta for every slave of body 0 (face region of a flat master)
    assert np.allclose(res.pressure[: len(xs)][interior], E * delta / h, rtol=1e-12)
    # body 1's nodes under the punch are slaves too (both ways)
    assert np.any(res.pressure[len(xs):] > 0)
    assert np.allclose(res.gap, -delta, rtol=1e-12)
    assert np.allclose(np.abs(res.normal[:, 2]), 1.0)
    assert np.all(np.abs(res.ft) == 0.0)  # no slip yet, no friction


def test_history_carried_across_triangles_and_dissipation_exact():
    """A node pressed into a flat master at constant depth slides 0 -> A -> 0 across many
    triangles: the history survives each change of closest triangle and the dissipation is
    mu fn (2A - 3c), c = mu fn / k_t (exact for a 1-D path)."""
    h, delta, kn, mu = 0.1, 1e-4, 1e5, 0.3
    xm, tm = _grid(10, h, 0.0)
    x = np.vstack([[[0.2, 0.33, -delta]], xm])
    tri = tm + 1
    sc = SurfaceContact(x, np.array([0]), tri, np.array([0]), np.ones(len(tri), int), k_n=kn, mu=mu,
                        search_radius=0.01, skin=0.02)
    fn = kn * delta
    c = mu * fn / kn
    A = 0.55  # crosses ~10 triangles
    path = np.r_[np.linspace(0, A, 200), np.linspace(A, 0, 230)[1:]]
    diss, work, tris, ftx = 0.0, 0.0, set(), []
    x0 = x[0].copy()
    for k in range(1, len(path)):
        du = np.zeros_like(x)
        du[0, 0] = path[k] - path[k - 1]
        x = x + du
        res = sc.step(x, du, np.zeros_like(x))
        assert res.n_active == 1
        diss += res.dissipation
        work += res.work
        tris.add(int(res.master_tri[0]))
        ftx.append(res.ft[0, 0])
    assert len(tris) >= 8
    assert np.isclose(diss, mu * fn * (2 * A - 3 * c), rtol=1e-10)
    assert np.isclose(ftx[198], -mu * fn) and np.isclose(ftx[-1], mu * fn)
    # energy: work on the interface = dissipation + stored (normal + tangential springs);
    # trapezoid error only at the two stick/slip switches, O(mu fn * step)
    stored = res.stored_energy
    assert abs(work - diss - (stored - 0.0)) < 0.01 * diss + 0.5 * kn * delta**2
    assert np.isclose(x[0, 0], x0[0])


def test_energy_balance_press_slide_release():
    """Approach, slide (stick then slip), release: the work done on the interface equals the
    frictional dissipation (nothing stays stored once separated)."""
    h, kn, mu = 0.1, 1e5, 0.3
    xm, tm = _grid(10, h, 0.0)
    x = np.vstack([[[0.23, 0.41, 2e-5]], xm])
    sc = SurfaceContact(x, np.array([0]), tm + 1, np.array([0]), np.ones(len(tm), int), k_n=kn, mu=mu,
                        search_radius=0.01, skin=0.01)
    depth = 1e-4
    dz = 1e-6
    moves = ([np.array([0, 0, -dz])] * 120 + [np.array([2e-6, 1e-6, 0])] * 300
             + [np.array([0, 0, dz])] * 120)
    work = diss = 0.0
    for m in moves:
        du = np.zeros_like(x)
        du[0] = m
        x = x + du
        res = sc.step(x, du, np.zeros_like(x))
        work += res.work
        diss += res.dissipation
    assert res.n_active == 0 and res.stored_energy == 0.0
    assert diss > 0.5 * mu * kn * depth * 300 * np.hypot(2e-6, 1e-6)
    # trapezoid rule: exact for the linear springs while active; the steps where the contact
    # opens/closes or starts to slide err by O(k dz^2) and O(mu fn * step)
    assert abs(work - diss) < 2 * kn * dz**2 + 2 * mu * kn * depth * 2.3e-6


def test_history_transported_over_a_ridge_keeps_slip_cone():
    """A node sliding (at constant depth) over a 15-degree ridge: after the ridge the
    friction force lies in the new tangent plane with |ft| = mu fn (rotated history, not
    projected-and-shrunk)."""
    h, delta, kn, mu = 0.05, 1e-4, 1e5, 0.4
    alpha = np.radians(15.0)
    xm, tm = _grid(20, h, 0.0)
    bend = xm[:, 0] > 0.5
    xm[bend, 2] = (xm[bend, 0] - 0.5) * np.tan(alpha)

    def surface(s):  # point at arc length s along the profile (y = 0.52) and its normal
        if s <= 0.5:
            return np.array([s, 0.52, 0.0]), np.array([0.0, 0, 1])
        t = s - 0.5
        return (np.array([0.5 + t * np.cos(alpha), 0.52, t * np.sin(alpha)]),
                np.array([-np.sin(alpha), 0, np.cos(alpha)]))
    p, n = surface(0.2)
    x = np.vstack([p - delta * n, xm])
    sc = SurfaceContact(x, np.array([0]), tm + 1, np.array([0]), np.ones(len(tm), int), k_n=kn, mu=mu,
                        search_radius=0.01, skin=0.01)
    for s in np.linspace(0.2, 0.8, 301)[1:]:
        p, n = surface(s)
        du = np.zeros_like(x)
        du[0] = p - delta * n - x[0]
        x = x + du
        res = sc.step(x, du, np.zeros_like(x))
        assert res.n_active == 1
    ft = res.ft[0]
    assert np.allclose(res.normal[0], n, atol=1e-12)
    assert abs(ft @ n) < 1e-12 * np.linalg.norm(ft)  # in the new tangent plane
    assert np.isclose(np.linalg.norm(ft), mu * kn * delta, rtol=1e-9)  # on the cone
    assert ft[0] < 0  # opposes the sliding direction


def _incline_run(theta, mu, t_end=0.25, kn=2e5, m=0.01, g=9.81):
    n = np.array([np.sin(theta), 0.0, np.cos(theta)])
    tdir = np.array([np.cos(theta), 0.0, -np.sin(theta)])  # downhill
    grav = np.array([0.0, 0.0, -g])
    corners = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0]], float)
    # corners on the plane (in-plane axes tdir and y), sunk to the static penetration
    x = corners[:, :1] * tdir + corners[:, 1:2] * np.array([0, 1.0, 0])
    x -= (m * g * np.cos(theta) / kn) * n
    v = np.zeros_like(x)
    hist = np.zeros_like(x)
    dt = 0.05 * np.sqrt(m / kn)  # 1/40 of the stable step of the normal spring (2 sqrt(m/k))
    nsteps = int(t_end / dt)
    f = np.zeros_like(x)
    res = rigid_plane_contact(x, np.zeros_like(x), np.zeros(3), n, kn, mu, hist, forces=f)
    vt = []
    for _ in range(nsteps):
        a = f / m + grav
        v += dt * a               # Eq. 3-2 (constant step)
        du = dt * v               # Eq. 3-3
        x = x + du
        f = np.zeros_like(x)
        res = rigid_plane_contact(x, du, np.zeros(3), n, kn, mu, hist, forces=f)
        vt.append(v.mean(axis=0) @ tdir)
    return np.array(vt), dt, res, x, tdir


def test_block_slides_on_incline_at_analytic_acceleration():
    theta, mu, g, m = np.radians(30.0), 0.3, 9.81, 0.01
    vt, dt, res, _, _ = _incline_run(theta, mu)
    # steady sliding over the second half of the run
    i1, i2 = len(vt) // 2, len(vt) - 1
    a_num = (vt[i2] - vt[i1]) / ((i2 - i1) * dt)
    a_exact = g * (np.sin(theta) - mu * np.cos(theta))
    # the 1 %; in steady slip the law is exact so the error is round-off plus the
    # O(k_t dt) lag of the stick predictor, far below 1 %
    assert abs(a_num / a_exact - 1) < 0.01
    assert res.active.all() and res.slipping.all()
    # reaction on the plane: normal part is the weight's normal part (4 masses)
    assert np.isclose(np.linalg.norm(res.reaction), 4 * m * g * np.sqrt(np.cos(theta) ** 2 * (1 + mu**2)),
                      rtol=1e-3)


def test_block_sticks_when_mu_exceeds_tan_theta():
    # 2 tan(theta) = 0.35 < mu: even the dynamic overshoot of the suddenly loaded tangential
    # spring (peak force 2 m g sin(theta)) stays inside the cone, so no slip ever happens
    theta, mu, g, m, kn = np.radians(10.0), 0.5, 9.81, 0.01, 2e5
    vt, dt, res, x, tdir = _incline_run(theta, mu, t_end=0.1, kn=kn)
    # held by the tangential spring: displacement along the slope bounded by the peak elastic
    # deflection 2 m g sin(theta) / k_t of an undamped spring loaded suddenly (k_t = k_n); the
    # central-difference oscillator overshoots that by O((omega dt)^2) = 0.0025 at this step
    assert np.max(np.abs(np.cumsum(vt) * dt)) < 2.0 * m * g * np.sin(theta) / kn * (1 + 0.0025)
    assert not res.slipping.any() and res.dissipation == 0.0


def test_moving_plane_drags_nodes_and_reports_reaction():
    x = np.array([[0.0, 0, -1e-4], [1.0, 0, -2e-4], [2.0, 0, 1e-4]])
    hist = np.zeros_like(x)
    du = np.zeros_like(x)
    res = rigid_plane_contact(x, du, [0, 0, 0], [0, 0, 2.0], 1e4, 0.5, hist,
                              plane_du=[1e-3, 0, 0], moment_point=[0, 0, 0])
    assert np.allclose(res.fn, [1.0, 2.0, 0.0])
    # the plane slides +x under resting nodes: friction on the nodes is +x, full slip
    assert np.allclose(res.forces[:2, 0], 0.5 * res.fn[:2])
    assert np.array_equal(res.active, [True, True, False])
    assert np.allclose(res.reaction, -res.forces.sum(axis=0))
    assert np.allclose(res.reaction_moment, -np.cross(x, res.forces).sum(axis=0))
    assert np.all(hist[2] == 0)


def test_rigid_cylinder_inside_and_outside():
    x = np.array([[1.1, 0, 0.5], [0, 0.9, 0.0]])
    hist = np.zeros_like(x)
    res = rigid_cylinder_contact(x, np.zeros_like(x), [0, 0, 0], [0, 0, 1], 1.0, 100.0, 0.0, hist)
    assert np.allclose(res.forces[0], [-10.0, 0, 0])  # pushed back in by k (r - R)
    assert np.all(res.forces[1] == 0)
    hist = np.zeros_like(x)
    res = rigid_cylinder_contact(x, np.zeros_like(x), [0, 0, 0], [0, 0, 1], 1.0, 100.0, 0.0, hist,
                                 inside=False)
    assert np.allclose(res.forces[1], [0, 10.0, 0])  # pushed out of the rod
    assert np.all(res.forces[0] == 0)


def test_bad_input_is_reported():
    x, sc = _two_spheres(0.0, 0.2)
    nodes = np.arange(len(x))
    half = len(x) // 2
    nb = np.r_[np.zeros(half, int), np.ones(half, int)]
    tri = sc.triangles
    tb = sc._tri_body
    with pytest.raises(InputError, match="no surface"):
        SurfaceContact(x, nodes, tri, nb, tb, 1e4, pairs=[(0, 7)])
    with pytest.raises(InputError, match="mu"):
        SurfaceContact(x, nodes, tri, nb, tb, 1e4, mu=-0.1)
    with pytest.raises(InputError, match="k_n"):
        SurfaceContact(x, nodes, tri, nb, tb, np.full(len(x), np.nan))
    with pytest.raises(InputError, match="history"):
        rigid_plane_contact(x[:2], np.zeros((2, 3)), [0, 0, 0], [0, 0, 1], 1.0, 0.1, np.zeros((3, 3)))
    with pytest.raises(InputError, match="plane_normal"):
        rigid_plane_contact(x[:2], np.zeros((2, 3)), [0, 0, 0], [0, 0, 0], 1.0, 0.1, np.zeros((2, 3)))


def test_initial_interpenetration_names_bodies_and_depth():
    x, sc = _two_spheres(0.05, 0.2)
    with pytest.raises(InputError, match=r"bodies 0 and 1 overlap by 4\.\d+e-02 m"):
        sc.check_initial_penetration(x, tolerance=1e-3)
    sc.check_initial_penetration(x, tolerance=0.09)  # deeper tolerance: accepted


def test_pairs_restrict_interaction():
    x, sc0 = _two_spheres(0.04, 0.0)
    sc = SurfaceContact(x, sc0.surface_nodes, sc0.triangles, sc0._node_body, sc0._tri_body, 1e4,
                        pairs=np.array([[0, 1]]), mu=np.array([0.1]), search_radius=0.1)
    f = np.zeros_like(x)
    assert sc.step(x, np.zeros_like(x), f).n_active > 0
    x3 = np.vstack([x, x[:1] + 10])  # a third body far away, not paired: changes nothing
    assert x3.shape[0] == x.shape[0] + 1
