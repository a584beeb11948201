"""The membrane contact's live list (a second Verlet level inside the skin's candidate list) finds
the same contacts as the plain node-to-surface contact, bitwise, while its narrow phase meets
fewer pairs."""

import math

import numpy as np

from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.solver.boundaries.membrane import _LiveListContact
from fem_grains.solver.contact.node_to_surface import SurfaceContact


def test_live_list_gives_the_plain_contacts_bitwise():
    surf = cylinder_surface(1e-3, 1e-3, 0.1e-3)
    rng = np.random.default_rng(7)
    n_s = 400
    r = 10e-6  # search radius = skin
    # points near the wall, some just inside it (penetrating the inward-facing master), drifting
    th = rng.uniform(0, 2 * math.pi, n_s)
    rad = 1e-3 + rng.uniform(-3 * r, 3 * r, n_s)
    pts = np.column_stack([rad * np.cos(th), rad * np.sin(th), rng.uniform(0.1e-3, 0.9e-3, n_s)])
    x0 = np.concatenate([pts, surf.x])
    tri = surf.triangles[:, [0, 2, 1]] + n_s  # facing inward, as the membrane faces the grains
    args = (x0, np.arange(n_s), tri, np.ones(n_s, np.int64), np.full(len(tri), 2), 1e3)
    kw = dict(mu=0.3, pairs=[(1, 2)], search_radius=r, skin=r)
    plain, live = SurfaceContact(*args, **kw), _LiveListContact(*args, margin=0.25 * r, **kw)
    x = x0.copy()
    v = np.zeros_like(x)
    v[:n_s, :2] = rng.normal(0, 1, (n_s, 2))
    v[:n_s] *= 0.05 * r / np.linalg.norm(v[:n_s], axis=1).max()  # at most r / 20 a step
    n_pairs = []
    for step in range(120):
        du = v.copy()
        x += du
        f1, f2 = np.zeros_like(x), np.zeros_like(x)
        a = plain.step(x, du, f1)
        b = live.step(x, du, f2)
        assert np.array_equal(f1, f2), step
        assert a.n_active == b.n_active and np.array_equal(a.slave, b.slave) and np.array_equal(a.gap, b.gap)
        assert a.stored_energy == b.stored_energy and a.dissipation == b.dissipation and a.work == b.work
        n_pairs.append((len(live._live[0]), a.n_candidates))
    assert sum(st[0] for st in n_pairs) < 0.9 * sum(st[1] for st in n_pairs)  # it left pairs out
    assert live.n_refresh > 1 and plain.tracker.n_builds > 1  # refreshed and rebuilt along the way
    assert max(plain.hist_key.size, 1) > 1  # contacts were active


def test_lean_step_gives_the_full_step_bitwise():
    """step_lean (one compiled call, its drift bound sparing the exact skin checks) against the
    full step of the same live-list contact: forces, energies, history and ContactStep bitwise,
    and the same rebuilds and refreshes; it fails if the bound let a stale list through (the
    narrow phase would then miss or misplace contacts) or if the live slaves were not all gathered."""
    surf = cylinder_surface(1e-3, 1e-3, 0.1e-3)
    rng = np.random.default_rng(11)
    n_s = 300
    r = 10e-6
    th = rng.uniform(0, 2 * math.pi, n_s)
    rad = 1e-3 + rng.uniform(-3 * r, 3 * r, n_s)
    pts = np.column_stack([rad * np.cos(th), rad * np.sin(th), rng.uniform(0.1e-3, 0.9e-3, n_s)])
    x0 = np.concatenate([pts, surf.x])
    tri = surf.triangles[:, [0, 2, 1]] + n_s
    args = (x0, np.arange(n_s), tri, np.ones(n_s, np.int64), np.full(len(tri), 2), 1e3)
    kw = dict(mu=0.3, pairs=[(1, 2)], search_radius=r, skin=r, margin=0.25 * r)
    full, lean = _LiveListContact(*args, **kw), _LiveListContact(*args, **kw)
    x = x0.copy()
    v = np.zeros_like(x)
    v[:n_s, :2] = rng.normal(0, 1, (n_s, 2))
    v[:n_s] *= 0.05 * r / np.linalg.norm(v[:n_s], axis=1).max()
    for step in range(150):
        # a turning drift (not a straight line), so that the summed bound overestimates the moves
        du = v * math.cos(0.07 * step)
        x += du
        f1, f2 = np.zeros_like(x), np.zeros_like(x)
        a = full.step(x, du, f1)
        stored, diss = lean.step_lean(x, du, f2, float(np.max(np.sum(du * du, axis=1))))
        b = lean.last_step()
        assert np.array_equal(f1, f2), step
        assert stored == a.stored_energy and diss == a.dissipation and b.work == a.work
        assert b.n_active == a.n_active and np.array_equal(b.slave, a.slave) and np.array_equal(b.force, a.force)
        assert np.array_equal(b.bary, a.bary) and np.array_equal(b.master_body, a.master_body)
        for k in ("hist_key", "hist_ft", "hist_f", "hist_slave", "hist_m", "hist_w"):
            assert np.array_equal(getattr(full, k), getattr(lean, k)), (step, k)
    assert (lean.tracker.n_builds, lean.n_refresh) == (full.tracker.n_builds, full.n_refresh)
    assert full.n_refresh > 2 and full.hist_key.size > 1
    assert lean.n_exact_checks < 0.5 * 150  # the bound spared most exact checks
    assert lean.n_full_steps < 0.5 * 150  # and most steps took the one compiled call
