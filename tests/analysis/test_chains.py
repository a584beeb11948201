"""Force chains, stress chains and their overlap (analysis.chains) on constructed cases."""

from __future__ import annotations

import numpy as np
import pytest

from fem_grains.analysis.chains import (
    chain_overlap,
    chain_summary,
    force_chains,
    pair_contact_forces,
    plot_chains,
    stress_chains,
)
from fem_grains.errors import InputError


def test_pair_forces_are_sums_of_nodal_forces_both_ways():
    # grain 1 touches 2 with three nodal contacts (two from 1's side, one from 2's side), 3
    # touches 1 once; forces on the slaves
    slave = [1, 1, 2, 3]
    master = [2, 2, 1, 1]
    fn = [1.0, 2.0, 4.0, 0.5]
    f = [[0, 0, -1.0], [0, 0, -2.0], [0, 0, 4.0], [0.5, 0, 0]]
    pf = pair_contact_forces(slave, master, fn, f)
    assert pf.pairs.tolist() == [[1, 2], [1, 3]]
    assert pf.normal_force.tolist() == [7.0, 0.5]
    assert pf.n_nodes.tolist() == [3, 1]
    # on the lower grain (1): -1 - 2 from its own slaves, and -4 (reaction of 2's slave)
    assert np.allclose(pf.force, [[0, 0, -7.0], [-0.5, 0, 0]])
    with pytest.raises(InputError, match="itself"):
        pair_contact_forces([1], [1], [1.0])
    with pytest.raises(InputError, match=">= 0"):
        pair_contact_forces([1], [2], [-1.0])


def test_constructed_chain_overlap():
    # a column of grains 1-2-3-4 carries 10 N per contact, side contacts carry 1 N:
    # mean = (3 * 10 + 6 * 1) / 9 = 4 N, threshold 12 N at factor 3 -> nothing is strong;
    # at factor 2 (8 N) the column's three contacts are strong and its 4 grains are the force
    # chain. The stress ranks put grains 1, 2 and two side grains (5, 6) on top: overlap 50 %.
    pairs = np.array([[1, 2], [2, 3], [3, 4], [1, 5], [2, 6], [3, 7], [4, 8], [5, 6], [7, 8]])
    fn = np.array([10, 10, 10, 1, 1, 1, 1, 1, 1], dtype=float)
    fc = force_chains(pairs, fn, 3.0)
    assert fc.mean_normal_force == pytest.approx(4.0) and fc.threshold == pytest.approx(12.0)
    assert not fc.strong.any() and fc.grains.size == 0
    fc = force_chains(pairs, fn, 2.0)
    assert fc.strong.tolist() == [True] * 3 + [False] * 6
    assert fc.grains.tolist() == [1, 2, 3, 4]
    ids = np.arange(1, 9)
    vm = np.array([9, 8, 1, 2, 7, 6, 3, 0], dtype=float)
    top = stress_chains(ids, vm, len(fc.grains))
    assert top.tolist() == [1, 2, 5, 6]
    assert chain_overlap(fc.grains, top) == pytest.approx(50.0)
    assert np.isnan(chain_overlap([], top))
    # inactive contacts (0 N) do not lower the mean
    fc0 = force_chains(np.vstack([pairs, [[5, 8]]]), np.append(fn, 0.0), 2.0)
    assert fc0.mean_normal_force == pytest.approx(4.0)


def test_stress_chains_ties_and_bad_input():
    assert stress_chains([3, 1, 2], [5.0, 5.0, 1.0], 1).tolist() == [1]
    assert stress_chains([3, 1, 2], [5.0, 5.0, 1.0], 0).tolist() == []
    with pytest.raises(InputError, match="n must"):
        stress_chains([1, 2], [1.0, 2.0], 3)
    with pytest.raises(InputError, match="repeated"):
        stress_chains([1, 1], [1.0, 2.0], 1)
    with pytest.raises(InputError, match="factor"):
        force_chains([[1, 2]], [1.0], 0.0)


def test_summary_and_picture(tmp_path):
    rng = np.random.default_rng(2)
    ids = np.arange(1, 21)
    c = rng.uniform(0, 1e-3, (20, 3))
    slave = rng.integers(1, 21, 200)
    master = (slave + rng.integers(1, 4, 200) - 1) % 20 + 1
    master[master == slave] = master[master == slave] % 20 + 1
    fn = rng.exponential(1.0, 200)
    fn[:3] = 40.0  # three strong nodal contacts make their pairs strong
    pf = pair_contact_forces(slave, master, fn)
    vm = rng.uniform(0, 50e6, 20)
    s = chain_summary(pf, ids, vm, extra_measures={"major_principal_stress": -vm})
    assert s["n_strong_contacts"] >= 1
    assert s["n_force_chain_grains"] == s["n_stress_chain_grains"] == len(s["force_chain_grains"])
    assert s["n_both"] == len(set(s["force_chain_grains"]) & set(s["stress_chain_grains"]))
    assert s["overlap_percent"] == pytest.approx(100 * s["n_both"] / s["n_force_chain_grains"])
    assert 0.0 <= s["overlap_percent_major_principal_stress"] <= 100.0
    png = plot_chains(c, ids, pf, vm, s, tmp_path / "chains.png", title="random")
    assert png.stat().st_size > 10000
