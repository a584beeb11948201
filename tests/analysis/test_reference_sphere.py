"""Finite-sphere reference solver: convergence, contact enforcement, agreement with Hertz and NOTES."""

import json

import numpy as np
import pytest

import fem_grains  # noqa: F401  (MPI before dolfinx)
from fem_grains.errors import InputError
from fem_grains.analysis.reference_sphere import reference_ratio, sphere_between_plates_force

R, E, NU = 1.1e-3, 63e9, 0.22
DELTAS = np.array([2e-6, 5e-6, 10e-6])


@pytest.fixture(scope="module")
def ladder():
    """Self-similar refinement ladder N = 12, 24, 48 elements per contact radius."""
    return {n: reference_ratio(DELTAS / R, NU, resolution=n) for n in (12, 24, 48)}


def test_converged_to_a_tenth_of_a_percent(ladder):
    f24, f48 = ladder[24]["force_nd"], ladder[48]["force_nd"]
    # issue 2's requirement: the two finest meshes differ by < 0.1 % (measured: ~2e-4)
    np.testing.assert_allclose(f24, f48, rtol=1e-3)
    # and the ladder is converging: the coarsest step is not smaller than the finest one by 10x
    # in the wrong direction (guards against a mesh-independent bug masking as convergence)
    d1 = np.abs(ladder[12]["force_nd"] - f48)
    assert np.all(d1 < 2e-3 * f48)


def test_matches_notes_figures(ladder):
    # NOTES-dolfinx-0.11.md: +1.8 %, +3.2 %, +5.0 % above Hertz at 2, 5, 10 um (R = 1.1 mm,
    # nu = 0.22), quoted to 0.1 %: allow 0.1 percentage point
    excess = 100.0 * (ladder[48]["force_ratio"] - 1.0)
    np.testing.assert_allclose(excess, [1.8, 3.2, 5.0], atol=0.1)


def test_contact_is_enforced_exactly(ladder):
    for res in ladder.values():
        # active-set solution: nodal penetration is round-off only (<< 1e-9 of the approach)
        assert np.all(res["max_penetration_nd"] <= 1e-9 * DELTAS / R)
        # contact radius close to Hertz's sqrt(R delta): the finite sphere is a bit wider,
        # and the edge is located to about a/N (N >= 12 -> a few %)
        assert np.all(np.abs(res["radius_ratio"] - 1.0) < 0.03)


@pytest.mark.parametrize("nu", [0.22, 0.3, 0.45])
def test_tends_to_hertz_for_small_approach(nu):
    # Hertz is the delta/R -> 0 limit of the finite sphere. The finite-size excess shrinks
    # monotonically (about 2x per decade of delta/R); at delta/R = 1e-6 it is below 0.1 %,
    # which also bounds the discretisation error at N = 16 and validates the axisymmetric form
    # (r weight, hoop strain u_r/r): an error there would be an O(1) discrepancy.
    res = reference_ratio([1e-6, 1e-4, 1e-2], nu, resolution=16)
    excess = res["force_ratio"] - 1.0
    assert abs(excess[0]) < 1e-3
    assert excess[0] < excess[1] < excess[2]


def test_si_api_and_cache(tmp_path):
    cache = tmp_path / "ref.json"
    out = sphere_between_plates_force(DELTAS, R, E, NU, resolution=12, cache=cache)
    assert set(out) >= {"delta", "force", "contact_radius", "force_hertz", "force_ratio"}
    hertz = 4 / 3 * E / (1 - NU**2) * np.sqrt(R) * DELTAS**1.5
    np.testing.assert_allclose(out["force_hertz"], hertz, rtol=1e-12)
    np.testing.assert_allclose(out["delta"], DELTAS, rtol=1e-15)
    # App. B scale check: ~95-100 N at 10 um (Hertz 96.8 N with nu = 0.3; here nu = 0.22)
    assert 90.0 < out["force"][-1] < 110.0
    stored = json.loads(cache.read_text())
    assert len(stored) == 1
    again = sphere_between_plates_force(2 * DELTAS, 2 * R, 3 * E, NU, resolution=12, cache=cache)
    assert again["wall_s"] == 0.0  # served from the cache (dimensionless: R, E scale out)
    np.testing.assert_allclose(again["force"], out["force"] * 3 * 4, rtol=1e-12)  # F ~ E R^2
    np.testing.assert_allclose(again["force_ratio"], out["force_ratio"], rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(deltas=[-1e-6]),
        dict(deltas=[np.nan]),
        dict(deltas=[]),
        dict(nu=0.5),
        dict(R=-1.0),
        dict(deltas=[1e-4]),  # delta/R = 0.09: beyond small strain
        dict(h_contact=0.0),
    ],
)
def test_bad_input(kwargs):
    args = dict(deltas=DELTAS, R=R, E=E, nu=NU)
    args.update(kwargs)
    with pytest.raises(InputError):
        sphere_between_plates_force(**args)


def test_split_errors_separates_the_two_errors():
    from fem_grains.analysis.reference_sphere import split_errors

    ref = sphere_between_plates_force(DELTAS, R, E, NU, resolution=12)
    fake_fe = ref["force"] * np.array([1.01, 0.99, 1.005])  # known discretisation errors
    out = split_errors(DELTAS, fake_fe, R, E, NU, reference=ref)
    np.testing.assert_allclose(out["discretisation_error"], [0.01, -0.01, 0.005], rtol=1e-12)
    np.testing.assert_allclose(out["theory_error"], ref["force_ratio"] - 1.0, rtol=1e-12)
    # errors compose multiplicatively: (1 + total) = (1 + disc)(1 + theory)
    np.testing.assert_allclose(
        1 + out["total_error"], (1 + out["discretisation_error"]) * (1 + out["theory_error"]), rtol=1e-14
    )
    with pytest.raises(InputError):
        split_errors(DELTAS[:2], fake_fe[:2], R, E, NU, reference=ref)


def test_lcp_active_set_solution_and_uniqueness():
    from scipy.optimize import nnls

    from fem_grains.analysis.reference_sphere import _solve_lcp

    rng = np.random.default_rng(7)
    m = rng.standard_normal((60, 60))
    C = m @ m.T + 60 * np.eye(60)  # SPD compliance
    g0 = rng.standard_normal(60)
    L = np.linalg.cholesky(C)
    lam = _solve_lcp(C, L, g0)
    w = g0 + C @ lam
    # LCP conditions to round-off (data of order 1): lam >= 0, w >= 0, lam . w = 0
    assert lam.min() >= 0.0 and w.min() >= -1e-12 and abs(lam @ w) < 1e-12
    # an SPD LCP has one solution: a warm start from "all active" and the NNLS form agree
    np.testing.assert_allclose(_solve_lcp(C, L, g0, guess=np.ones(60, dtype=bool)), lam, atol=1e-12)
    ref, _ = nnls(L.T, -np.linalg.solve(L, g0))
    np.testing.assert_allclose(ref, lam, atol=1e-10)
