"""Properties every radial-return result must have, on random strains and random prior states.

Checked to round-off: the yield condition (q <= sigma_y), the consistency condition for yielded
points (q = sigma_y(alpha_new)), normality and isochoric flow of the plastic-strain increment,
d_alpha = sqrt(2/3) |d eps_p|, sigma = C : (eps - eps_p), the dissipation increment equal to the
area under the hardening curve, idempotence (same strain again changes nothing) and isotropy.
"""

import numpy as np
import pytest

from fem_grains.solver.materials import J2Plastic, von_mises
from fem_grains.solver.materials.return_mapping import YIELD_TOL
from mat_paths import ddot, hooke, random_rotations, to_matrix, to_rows

N = 4000
# Round-off: q* may be ~50 x sigma_y and q = q* - 3 mu d_alpha cancels: relative error on q of
# ~ 50 * few ulp ~ 1e-13 of sigma_y. 1e-12 leaves a margin of 10 and still catches any real bug
# (a wrong segment or a missing factor gives errors of order 1e-3 or more).
RT = 1e-12

CURVES = {
    "linear": ([0.0, 1.0], [100e6, 100e6 + 29.3e9]),
    "thesis_grains": ([0.0, 0.05], [10e6, 110e6]),
    "kinks_flat": ([0.0, 0.002, 0.004, 0.01], [50e6, 90e6, 90e6, 150e6]),
    "perfect": ([0.0], [100e6]),
}
SEEDS = {"linear": 11, "thesis_grains": 12, "kinks_flat": 13, "perfect": 14}


def random_case(curve, seed):
    rng = np.random.default_rng(seed)
    m = J2Plastic(63e9, 0.3, 2500.0, curve, name="rand")
    ey = m.initial_yield / (2 * m.mu)
    st = m.new_state(N)
    # Prior states: deviatoric plastic strain and alpha anywhere along (and past) the curve.
    ep = rng.standard_normal((N, 6)) * 5 * ey
    ep[:, :3] -= ep[:, :3].mean(axis=1, keepdims=True)
    st.eps_p[:] = ep
    st.alpha[:] = rng.uniform(0, 1.5, N) * max(curve[0][-1], 20 * ey)
    st.alpha[: N // 10] = 0.0
    st.w_plastic[:] = m.hardening.plastic_work(st.alpha)
    # Strains from well inside the elastic range to ~50 x the yield strain, with volumetric parts.
    scale = np.exp(rng.uniform(np.log(0.05), np.log(50.0), N))[:, None] * ey
    eps = st.eps_p + rng.standard_normal((N, 6)) * scale
    return m, st, eps


@pytest.mark.parametrize("name", list(CURVES))
def test_yield_consistency_normality(name):
    m, st, eps = random_case(CURVES[name], seed=SEEDS[name])
    old = st.copy()
    sig = m.stress(eps, st)
    d_ep = st.eps_p - old.eps_p
    d_alpha = st.alpha - old.alpha
    plastic = d_alpha > 0
    assert 0.1 * N < plastic.sum() < 0.9 * N  # both branches exercised
    assert m.last_n_plastic == plastic.sum()
    sy_new = m.hardening.yield_stress(st.alpha)
    q = von_mises(sig)
    # Yield condition everywhere (elastic points may sit up to YIELD_TOL/2 above, by design).
    assert np.all(q <= sy_new * (1 + YIELD_TOL / 2 + RT))
    # Consistency on yielded points.
    np.testing.assert_allclose(q[plastic], sy_new[plastic], rtol=RT)
    # Elastic points: state untouched, Hooke stress.
    el = ~plastic
    assert np.array_equal(st.eps_p[el], old.eps_p[el])
    assert np.array_equal(st.w_plastic[el], old.w_plastic[el])
    # Stress = C : (eps - eps_p_new); stress magnitudes include the pressure, scale per row.
    scale = np.abs(hooke(m, eps - st.eps_p)).max(axis=1, keepdims=True)
    assert np.all(np.abs(sig - hooke(m, eps - st.eps_p)) <= RT * scale)
    # Isochoric flow and normality: d eps_p = 3/2 d_alpha s / q. d eps_p and d_alpha are taken
    # as differences of the stored state, so their round-off scales with the state's magnitude.
    dp = d_ep[plastic]
    p_scale = np.abs(dp).max(axis=1) + np.abs(old.eps_p[plastic]).max(axis=1)
    assert np.all(np.abs(dp[:, :3].sum(axis=1)) <= RT * p_scale)
    s = sig[plastic].copy()
    s[:, :3] -= s[:, :3].mean(axis=1, keepdims=True)
    flow = 1.5 * d_alpha[plastic, None] * s / q[plastic, None]
    assert np.all(np.abs(dp - flow) <= RT * p_scale[:, None])
    a_scale = d_alpha[plastic] + old.alpha[plastic] + np.sqrt(ddot(old.eps_p, old.eps_p))[plastic]
    assert np.all(np.abs(np.sqrt(2.0 / 3.0 * ddot(dp, dp)) - d_alpha[plastic]) <= RT * a_scale)
    # Dissipation: the area under the curve between alpha_old and alpha_new (independent numpy
    # implementation of int sigma_y d alpha); absolute round-off ~ ulp of the accumulated total.
    dw_ref = m.hardening.plastic_work(st.alpha) - m.hardening.plastic_work(old.alpha)
    dw = st.w_plastic - old.w_plastic
    assert np.all(np.abs(dw - dw_ref) <= RT * np.maximum(st.w_plastic, 1.0))
    assert np.all(dw[plastic] > 0)


@pytest.mark.parametrize("name", ["thesis_grains", "kinks_flat"])
def test_idempotent_and_isotropic(name):
    m, st, eps = random_case(CURVES[name], seed=7)
    st2 = st.copy()
    sig = m.stress(eps, st)
    after = st.copy()
    # The same strain again: no further plastic flow, same stress (to round-off).
    sig_again = m.stress(eps, st)
    assert np.array_equal(st.alpha, after.alpha) and np.array_equal(st.eps_p, after.eps_p)
    np.testing.assert_allclose(sig_again, sig, rtol=0, atol=RT * np.abs(sig).max())
    # Isotropy: rotate strain and prior plastic strain; stress and plastic strain rotate too.
    R = random_rotations(np.random.default_rng(3), eps.shape[0])
    rot = lambda rows: to_rows(R @ to_matrix(rows) @ R.transpose(0, 2, 1))  # noqa: E731
    st2.eps_p[:] = rot(st2.eps_p)
    sig_r = m.stress(rot(eps), st2)
    scale = np.abs(sig).max(axis=1, keepdims=True)
    # Rotation adds ~10 ulp per component; equivalent-stress comparisons near the yield
    # boundary could flip the branch only for |q* - sigma_y| ~ 1e-15 sigma_y: none at N = 4000.
    assert np.all(np.abs(sig_r - rot(sig)) <= RT * scale)
    np.testing.assert_allclose(st2.alpha, after.alpha, rtol=RT, atol=1e-300)
    ep_scale = np.abs(after.eps_p).max(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(st2.eps_p - rot(after.eps_p)) <= RT * ep_scale)


def test_strain_energy_density():
    m, st, eps = random_case(CURVES["thesis_grains"], seed=11)
    sig = m.stress(eps, st)
    w = m.strain_energy_density(eps, st)
    np.testing.assert_allclose(w, 0.5 * ddot(sig, eps - st.eps_p), rtol=1e-11)
    assert np.all(w >= 0)


def test_point_function_in_a_user_loop():
    """The contract for the solver's fused kernel: j2_point called from another @njit loop with
    ``J2Plastic.kernel_args`` gives bitwise the same stress and state as ``stress()``."""
    from numba import njit

    from fem_grains.solver.materials.return_mapping import j2_point

    @njit
    def user_loop(eps, eps_p, alpha, w, lam, mu, ca, cy, ch, out):
        for i in range(eps.shape[0]):
            r = j2_point(eps[i, 0] - eps_p[i, 0], eps[i, 1] - eps_p[i, 1],
                         eps[i, 2] - eps_p[i, 2], eps[i, 3] - eps_p[i, 3],
                         eps[i, 4] - eps_p[i, 4], eps[i, 5] - eps_p[i, 5],
                         alpha[i], lam, mu, ca, cy, ch)
            for j in range(6):
                out[i, j] = r[j]
                eps_p[i, j] += r[6 + j]
            alpha[i] += r[12]
            w[i] += r[13]

    m, st, eps = random_case(CURVES["kinks_flat"], seed=5)
    st2 = st.copy()
    sig = m.stress(eps, st)
    out = np.empty_like(sig)
    user_loop(eps, st2.eps_p, st2.alpha, st2.w_plastic, *m.kernel_args, out)
    assert np.array_equal(out, sig)
    for key in ("eps_p", "alpha", "w_plastic"):
        assert np.array_equal(getattr(st2, key), getattr(st, key))
