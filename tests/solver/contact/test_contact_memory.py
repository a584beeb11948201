"""The contact arrays kept lean (issue 19 item 4): int32 local indices, slave rows as a view of
the node array, no skin-rule copies when the caller applies the rule; forces unchanged."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.geometry import octahedral_sphere as sphere_surface
from fem_grains.solver.contact import SurfaceContact
from fem_grains.solver.contact.broad_phase import SkinTracker
from fem_grains.solver.contact.node_to_surface import local_index_array


def _spheres(shift: int):
    """Two pressed spheres' surfaces; ``shift`` dummy rows first (then the slaves are not the
    node array's first rows, and their positions are gathered)."""
    x1, t1 = sphere_surface(3, np.zeros(3), 1.0)
    x2, t2 = sphere_surface(3, np.array([1.96, 0.03, -0.02]), 1.0)
    x = np.vstack([np.full((shift, 3), 50.0), x1, x2])
    tri = np.vstack([t1, t2 + len(x1)]) + shift
    nodes = np.arange(len(x1) + len(x2)) + shift
    nb = np.r_[np.zeros(len(x1), int), np.ones(len(x2), int)]
    tb = np.r_[np.zeros(len(t1), int), np.ones(len(t2), int)]
    return x, SurfaceContact(x, nodes, tri, nb, tb, k_n=1e4, mu=0.3, search_radius=0.1, skin=0.05)


def _run(shift: int, rebuilds=None):
    x, sc = _spheres(shift)
    rng = np.random.default_rng(1)
    forces, flags = [], []
    for k in range(6):  # friction history in play, the skin rule rebuilds along the way
        du = np.zeros_like(x)
        du[shift:] = 4e-3 * rng.normal(size=(len(x) - shift, 3))
        x = x + du
        f = np.zeros_like(x)
        st = sc.step(x, du, f, rebuild=None if rebuilds is None else rebuilds[k])
        forces.append(f[shift:].copy())
        flags.append(st.rebuilt)
    return sc, np.array(forces), flags


def test_slave_view_and_caller_skin_rule_give_the_same_forces():
    view, f_view, flags = _run(0)
    gathered, f_gather, flags_g = _run(3)
    assert view._xs is None and gathered._xs is not None  # view of the first rows / gathered copy
    assert flags == flags_g and sum(flags) >= 2  # built at the start and rebuilt by the skin rule
    assert np.abs(f_view).max() > 0
    assert np.array_equal(f_view, f_gather)  # the same numbers, bit for bit
    # the caller applying the same decisions: same forces, and no positions kept for the rule
    ruled, f_ruled, _ = _run(0, rebuilds=flags)
    assert np.array_equal(f_ruled, f_view)
    assert ruled.tracker._x_ref is None and ruled._xt is None and ruled.tracker.n_builds == sum(flags)
    for a in (ruled.triangles, ruled._tri_body, ruled._node_body, ruled._tri_rank, ruled.surface_nodes):
        assert a.dtype == np.int32


def test_tracker_without_positions_asks_for_a_rebuild():
    t = SkinTracker(0.1)
    x = np.zeros((4, 3))
    t.mark_built(x)
    assert not t.needs_rebuild(x + 0.01)
    t.mark_built(None)  # counted, positions not kept
    assert t.n_builds == 2 and t.needs_rebuild(x)


def test_local_index_array_refuses_what_int32_cannot_hold():
    a = local_index_array(np.array([[0, 5, 2**31 - 1]], dtype=np.int64), "triangles")
    assert a.dtype == np.int32 and a.flags.c_contiguous and a[0, 2] == 2**31 - 1
    with pytest.raises(InputError, match="triangles.*int32"):
        local_index_array(np.array([0, 2**31]), "triangles")
