"""Force balance between two strain levels (ch. 7.3.4): per-node records, common nodes, the
changes of force and displacement magnitude, the summary and the picture."""

import numpy as np
import pytest

from fem_grains.analysis.force_balance import (
    ForceBalance,
    NodalForces,
    force_balance,
    force_balance_summary,
    nodal_contact_forces,
    plot_force_balance,
)
from fem_grains.errors import InputError


def test_a_node_touching_two_grains_is_one_record_with_summed_forces():
    # node 7 touches two grains: F_n adds, the tangential vectors add (|(3, 4, 0)| = 5);
    # node 2's row with fn = 0 is not active; the output is sorted by node id
    rec = nodal_contact_forces(
        node=[7, 3, 7, 2],
        normal_force=[1.0, 2.0, 0.5, 0.0],
        tangential_force=[[3.0, 0, 0], [0, 0.1, 0], [0, 4.0, 0], [9.0, 9.0, 9.0]],
        displacement=[[1e-6, 0, 0], [0, 2e-6, 0], [1e-6, 0, 0], [5e-6, 0, 0]])
    assert rec.node.tolist() == [3, 7]
    assert rec.normal_force.tolist() == [2.0, 1.5]
    assert rec.tangential_magnitude == pytest.approx([0.1, 5.0], rel=1e-15)
    assert rec.displacement_magnitude == pytest.approx([2e-6, 1e-6], rel=1e-15)


def test_tangential_magnitudes_are_accepted():
    rec = nodal_contact_forces([4, 1], [1.0, 2.0], [0.25, 0.5], np.zeros((2, 3)))
    assert rec.tangential_magnitude.tolist() == [0.5, 0.25]


def _record(ids, fn, ft, u):
    return nodal_contact_forces(np.asarray(ids), np.asarray(fn, float), np.asarray(ft, float),
                                np.asarray(u, float).reshape(-1, 3))


def test_changes_at_the_common_nodes_only():
    # first: nodes 1, 2, 5; second: nodes 2, 5, 9: common 2 and 5 (1 lost, 9 gained)
    a = _record([5, 1, 2], [3.0, 1.0, 2.0], [[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]],
                [[0, 0, 4e-6], [1e-6, 0, 0], [3e-6, 0, 0]])
    b = _record([2, 9, 5], [2.5, 7.0, 1.0], [[0, 2.0, 0], [1.0, 0, 0], [0.6, 0.8, 0]],
                [[0, 4e-6, 0], [0, 0, 0], [0, 0, 1e-6]])
    fb = force_balance(a, b)
    assert fb.node.tolist() == [2, 5]
    assert fb.d_normal_force == pytest.approx([0.5, -2.0], abs=1e-15)
    assert fb.d_tangential_force == pytest.approx([1.0, 0.0], abs=1e-15)
    # Delta U = |u_b| - |u_a|: node 2 moved from 3 um along x to 4 um along y (|du| = 5 um)
    assert fb.d_displacement == pytest.approx([1e-6, -3e-6], abs=1e-21)
    assert fb.displacement_increment == pytest.approx([5e-6, 3e-6], abs=1e-21)
    sm = force_balance_summary(fb, (0.025, 0.055))
    assert sm["strains"] == [0.025, 0.055] and sm["common_nodes"] == 2
    assert (sm["active_nodes_first"], sm["active_nodes_second"], sm["nodes_lost"], sm["nodes_gained"]) == (3, 3, 1, 1)
    assert sm["fraction_gaining"] == {"normal": 0.5, "tangential": 0.5}
    assert sm["fraction_losing"] == {"normal": 0.5, "tangential": 0.0}
    assert sm["fraction_gaining_normal"] == 0.5
    assert sm["d_normal_force"]["mean"] == pytest.approx(-0.75) and sm["d_normal_force"]["median"] == pytest.approx(-0.75)
    assert sm["d_normal_force"]["std"] == pytest.approx(1.25)


def test_a_symmetric_exchange_reads_balanced_and_a_uniform_gain_does_not():
    """Known answer: half the nodes gain what the other half lose (the thesis's balance: mean and
    median 0, half gaining); a uniform 10 % load increase: every node gains, mean 0.1 <F_n>."""
    rng = np.random.default_rng(3)
    n = 2000
    ids = rng.permutation(10 * n)[:n]
    fn = rng.uniform(1.0, 5.0, n)
    ft = rng.normal(size=(n, 3)) * 0.2
    u = rng.normal(size=(n, 3)) * 1e-5
    a = _record(ids, fn, ft, u)
    delta = rng.uniform(0.1, 0.9, n // 2)
    shift = np.concatenate([delta, -delta])
    b = _record(ids, fn + shift, ft, u)
    sm = force_balance_summary(force_balance(a, b))
    assert sm["common_nodes"] == n and sm["fraction_gaining_normal"] == 0.5
    assert sm["fraction_losing"]["normal"] == 0.5 and sm["fraction_gaining_tangential"] == 0.0
    assert abs(sm["d_normal_force"]["mean"]) < 1e-13 and abs(sm["d_normal_force"]["median"]) < 0.1
    assert sm["d_displacement"]["mean"] == 0.0 and sm["d_tangential_force"]["std"] == 0.0
    c = _record(ids, 1.1 * fn, ft, 2.0 * u)
    sm = force_balance_summary(force_balance(a, c))
    assert sm["fraction_gaining_normal"] == 1.0
    assert sm["d_normal_force"]["mean"] == pytest.approx(0.1 * fn.mean(), rel=1e-12)
    assert sm["d_displacement"]["mean"] == pytest.approx(np.linalg.norm(u, axis=1).mean(), rel=1e-12)


def test_no_common_nodes():
    a = _record([1], [1.0], [[0, 0, 0]], [[0, 0, 0]])
    b = _record([2], [1.0], [[0, 0, 0]], [[0, 0, 0]])
    sm = force_balance_summary(force_balance(a, b))
    assert sm["common_nodes"] == 0 and sm["fraction_gaining_normal"] is None and sm["d_normal_force"]["mean"] is None


@pytest.mark.parametrize("args, word", [
    (([1.5], [1.0], [[0, 0, 0]], [[0, 0, 0]]), "integer"),
    (([1], [-1.0], [[0, 0, 0]], [[0, 0, 0]]), ">= 0"),
    (([1], [np.nan], [[0, 0, 0]], [[0, 0, 0]]), "finite"),
    (([1, 2], [1.0], [[0, 0, 0]], [[0, 0, 0]]), "normal_force"),
    (([1], [1.0], [[0, 0]], [[0, 0, 0]]), "tangential_force"),
    (([1], [1.0], [[0, 0, 0]], [0, 0, 0]), "displacement"),
    (([1, 1], [1.0, 1.0], [[0, 0, 0]] * 2, [[0, 0, 0], [1, 0, 0]]), "different displacements"),
])
def test_bad_input(args, word):
    with pytest.raises(InputError, match=word):
        nodal_contact_forces(*args)


def test_unsorted_records_are_refused():
    bad = NodalForces(np.array([3, 1]), np.ones(2), np.zeros((2, 3)), np.zeros((2, 3)))
    good = _record([1], [1.0], [[0, 0, 0]], [[0, 0, 0]])
    with pytest.raises(InputError, match="increasing"):
        force_balance(bad, good)
    with pytest.raises(InputError, match="ForceBalance"):
        force_balance_summary(good)


def test_the_picture(tmp_path):
    rng = np.random.default_rng(0)
    ids = np.arange(300)
    a = _record(ids, rng.uniform(1, 2, 300), rng.normal(size=(300, 3)), rng.normal(size=(300, 3)) * 1e-5)
    b = _record(ids[50:], rng.uniform(1, 2, 250), rng.normal(size=(250, 3)), rng.normal(size=(250, 3)) * 1e-5)
    fb = force_balance(a, b)
    assert isinstance(fb, ForceBalance) and len(fb) == 250
    path = plot_force_balance([(fb, force_balance_summary(fb, (0.025, 0.055)))] * 2, tmp_path / "fb.png")
    assert path.stat().st_size > 10_000
