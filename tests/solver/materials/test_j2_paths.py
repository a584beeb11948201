"""J2 plasticity on single-point strain paths against closed-form answers.

The radial return is exact for linear hardening on proportional paths (the flow direction
does not change within an increment, so backward Euler solves the rate equations exactly), and
exact on each linear segment of a piecewise-linear curve even when one increment crosses
kinks. Every closed-form comparison below is therefore made to 1e-10 relative (the issue's
target), with one large increment *and* with many small ones: the answers may differ only by
round-off, never by a step-size error. Round-off here is ~1e-15 relative times the number of
increments (<= 200) times the conditioning of the lateral-strain solve (~10), i.e. < 1e-11.
"""

import math

import numpy as np
import pytest

from fem_grains.solver.materials.hardening import (
    bilinear_hardening,
    elastic_perfectly_plastic,
    linear_hardening,
)
from fem_grains.solver.materials import J2Plastic
from mat_paths import ddot, uniaxial_stress_point

RTOL = 1e-10  # issue 7's verification target; see the module docstring for the round-off bound

# App. B.3 material (Table B-1/B-2): E = 63 GPa, nu = 0.3, yield 100 MPa, E_t = 20 GPa (tangent).
E, NU, RHO, Y, ET = 63e9, 0.3, 2500.0, 100e6, 20e9
H = E * ET / (E - ET)


def appb() -> J2Plastic:
    return J2Plastic(E, NU, RHO, bilinear_hardening(Y, E, ET, eps_p_max=10.0), name="sphere")


def close(a, b, scale=None):
    """|a - b| <= RTOL * scale (scale: the magnitude of the quantity, default |b|)."""
    scale = np.abs(b) if scale is None else scale
    return np.all(np.abs(np.asarray(a) - np.asarray(b)) <= RTOL * scale)


# --- uniaxial strain ----------------------------------------------------------------------------
def uniaxial_strain_closed_form(m: J2Plastic, e: float) -> dict:
    """Monotonic uniaxial strain eps = diag(e, 0, 0), e > 0, linear hardening Y + H alpha.

    Elastic: sxx = (lam + 2mu) e, syy = lam e, q = 2 mu e. Plastic (2 mu e > Y):
    eps_p = alpha (1, -1/2, -1/2), q = sxx - syy = 2 mu (e - 3/2 alpha) = Y + H alpha
    => alpha = (2 mu e - Y) / (3 mu + H); sxx = K e + 2/3 q, syy = K e - q/3;
    dissipation W_p = Y alpha + H alpha^2 / 2.
    """
    mu, K = m.mu, m.bulk
    alpha = max(0.0, (2 * mu * e - Y) / (3 * mu + H))
    q = Y + H * alpha if alpha > 0 else 2 * mu * e
    return dict(sxx=K * e + 2 * q / 3, syy=K * e - q / 3, alpha=alpha,
                w=Y * alpha + 0.5 * H * alpha**2)


@pytest.mark.parametrize("nsteps", [1, 7, 200])
def test_uniaxial_strain_linear_hardening(nsteps):
    m = appb()
    st = m.new_state(1)
    e_end = 20 * Y / (2 * m.mu)  # 20 x the yield strain
    for e in np.linspace(0, e_end, nsteps + 1)[1:]:
        sig = m.stress(np.array([[e, 0, 0, 0, 0, 0.0]]), st)
    ref = uniaxial_strain_closed_form(m, e_end)
    assert close(sig[0, 0], ref["sxx"]) and close(sig[0, 1:3], ref["syy"])
    assert close(st.alpha[0], ref["alpha"]) and close(st.w_plastic[0], ref["w"])
    assert close(st.eps_p[0, :3], ref["alpha"] * np.array([1, -0.5, -0.5]), ref["alpha"])
    assert np.all(sig[0, 3:] == 0) and np.all(st.eps_p[0, 3:] == 0)


# --- uniaxial stress: load, unload, reverse yield, reload ---------------------------------------
def lur_closed_form(e1: float, e2: float, e3: float) -> list[dict]:
    """Uniaxial stress, linear hardening (plastic modulus H), isotropic: tension to e1,
    compression to e2 (through reverse yield), tension again to e3.

    Axial plastic strain p, equivalent alpha; elastic sxx = E (e - p).
    1. 0 -> e1 (yield at Y/E): alpha1 = p1 = (E e1 - Y)/(E + H).
    2. e1 -> e2: reverse yield at sxx = -(Y + H alpha1); then p = p1 - d, alpha = alpha1 + d with
       E (e2 - p1 + d) = -(Y + H (alpha1 + d)) => d = (E (p1 - e2) - Y - H alpha1)/(E + H).
    3. e2 -> e3: forward yield at sxx = Y + H alpha2; p = p2 + d,
       E (e3 - p2 - d) = Y + H (alpha2 + d) => d = (E (e3 - p2) - Y - H alpha2)/(E + H).
    Plastic dissipation is int sigma_y d alpha = Y alpha + H alpha^2 / 2 (isotropic hardening).
    Lateral strain: -nu sxx / E - p / 2 (plastic flow is isochoric).
    """
    out = []
    a1 = p1 = (E * e1 - Y) / (E + H)
    out.append((e1, p1, a1))
    d = (E * (p1 - e2) - Y - H * a1) / (E + H)
    p2, a2 = p1 - d, a1 + d
    out.append((e2, p2, a2))
    d = (E * (e3 - p2) - Y - H * a2) / (E + H)
    out.append((e3, p2 + d, a2 + d))
    res = []
    for e, p, a in out:
        s = E * (e - p)
        res.append(dict(e=e, sxx=s, p=p, alpha=a, w=Y * a + 0.5 * H * a * a,
                        lateral=-NU * s / E - p / 2))
    return res


@pytest.mark.parametrize("nsteps", [1, 60])
def test_uniaxial_stress_load_unload_reload(nsteps):
    m = appb()
    e1, e2, e3 = 8 * Y / E, -6 * Y / E, 12 * Y / E
    refs = lur_closed_form(e1, e2, e3)
    assert refs[1]["alpha"] > refs[0]["alpha"] and refs[2]["alpha"] > refs[1]["alpha"]
    st = m.new_state(1)
    e_prev, lat = 0.0, 0.0
    for ref in refs:
        for e in np.linspace(e_prev, ref["e"], nsteps + 1)[1:]:
            sig, lat, st = uniaxial_stress_point(m, st, e, lat)
        e_prev = ref["e"]
        scale = abs(ref["sxx"])
        assert close(sig[0], ref["sxx"])
        assert np.all(np.abs(sig[1:]) <= RTOL * scale)  # the lateral solve reached sigma_yy = 0
        assert close(lat, ref["lateral"])
        assert close(st.alpha[0], ref["alpha"]) and close(st.w_plastic[0], ref["w"])
        assert close(st.eps_p[0, :3], ref["p"] * np.array([1, -0.5, -0.5]), abs(ref["p"]))
        # The yield stress is the hardening curve at alpha (isotropic hardening).
        assert close(abs(sig[0]), Y + H * st.alpha[0])


def test_unloading_is_elastic_and_reverse_yield_point():
    """Between the load peak and the reverse yield the response is elastic with slope E and the
    state does not change; reverse yield happens at sxx = -(Y + H alpha1) (isotropic)."""
    m = appb()
    e1 = 8 * Y / E
    st = m.new_state(1)
    sig1, lat, st = uniaxial_stress_point(m, st, e1, 0.0)
    frozen = st.copy()
    a1 = st.alpha[0]
    e_ry = st.eps_p[0, 0] - (Y + H * a1) / E  # reverse yield strain
    for e in np.linspace(e1, e_ry, 9)[1:-1]:
        sig, lat, st = uniaxial_stress_point(m, st, e, lat)
        assert close(sig[0], sig1[0] - E * (e1 - e), abs(sig1[0]))
        assert np.array_equal(st.alpha, frozen.alpha)
        assert np.array_equal(st.eps_p, frozen.eps_p)
    sig, lat, st = uniaxial_stress_point(m, st, e_ry - 1e-3 * abs(e_ry), lat)
    assert st.alpha[0] > a1  # just past the reverse yield point: yielding again
    assert close(sig[0], -(Y + H * st.alpha[0]))


# --- pure shear ---------------------------------------------------------------------------------
@pytest.mark.parametrize("component", [3, 4, 5])
@pytest.mark.parametrize("nsteps", [1, 50])
def test_pure_shear_linear_hardening(component, nsteps):
    """eps_ij = g (tensor shear): q = sqrt(3) tau, tau = 2 mu (g - eps_p_ij),
    eps_p_ij = sqrt(3)/2 alpha => alpha = (2 sqrt(3) mu g - Y)/(3 mu + H),
    tau = (Y + H alpha)/sqrt(3).
    Then reverse to -g: elastic until tau = -(Y + H alpha1)/sqrt(3), then plastic again."""
    m = appb()
    mu = m.mu
    g = 15 * Y / (2 * math.sqrt(3) * mu)
    st = m.new_state(1)
    for gi in np.linspace(0, g, nsteps + 1)[1:]:
        eps = np.zeros((1, 6))
        eps[0, component] = gi
        sig = m.stress(eps, st)
    a1 = (2 * math.sqrt(3) * mu * g - Y) / (3 * mu + H)
    tau = (Y + H * a1) / math.sqrt(3)
    assert close(sig[0, component], tau) and close(st.alpha[0], a1)
    assert close(st.eps_p[0, component], math.sqrt(3) / 2 * a1)
    others = [j for j in range(6) if j != component]
    assert np.all(np.abs(sig[0, others]) <= RTOL * tau)
    assert close(st.w_plastic[0], Y * a1 + 0.5 * H * a1**2)
    # Reverse: p = sqrt(3)/2 (alpha1 - d), alpha = alpha1 + d,
    # 2 mu (-g - p) sqrt(3) = -(Y + H alpha)
    #  => d = (2 sqrt(3) mu g + 3 mu alpha1 - Y - H alpha1) / (3 mu + H)
    for gi in np.linspace(g, -g, nsteps + 1)[1:]:
        eps = np.zeros((1, 6))
        eps[0, component] = gi
        sig = m.stress(eps, st)
    d = (2 * math.sqrt(3) * mu * g + 3 * mu * a1 - Y - H * a1) / (3 * mu + H)
    a2 = a1 + d
    assert close(sig[0, component], -(Y + H * a2) / math.sqrt(3)) and close(st.alpha[0], a2)
    assert close(st.w_plastic[0], Y * a2 + 0.5 * H * a2**2)


def test_rotated_pure_shear_matches():
    """Pure shear in principal axes (exx = -eyy = g) is the xy shear rotated by 45 degrees."""
    m = appb()
    g = 10 * Y / (2 * math.sqrt(3) * m.mu)
    st1, st2 = m.new_state(1), m.new_state(1)
    s1 = m.stress(np.array([[0, 0, 0, 0, 0, g]]), st1)
    s2 = m.stress(np.array([[g, -g, 0, 0, 0, 0]]), st2)
    assert close(s2[0, 0], s1[0, 5]) and close(-s2[0, 1], s1[0, 5])
    assert close(st2.alpha, st1.alpha) and close(st2.w_plastic, st1.w_plastic)


# --- piecewise-linear curve, kinks and plateau --------------------------------------------------
def alpha_uniaxial_strain_piecewise(m: J2Plastic, e: float) -> float:
    """Closed form for uniaxial strain with a piecewise curve: on segment k
    (sigma_y = y_k + H_k (alpha - a_k)), 2 mu (e - 3/2 alpha) = sigma_y(alpha) gives
    alpha = (2 mu e - y_k + H_k a_k) / (3 mu + H_k); exactly one segment holds its own root."""
    a, y, h = m.hardening.eps_p, m.hardening.sigma_y, m.hardening.slopes
    hits = []
    for k in range(a.size):
        cand = (2 * m.mu * e - y[k] + h[k] * a[k]) / (3 * m.mu + h[k])
        hi = a[k + 1] if k + 1 < a.size else np.inf
        if a[k] <= cand < hi:
            hits.append(cand)
    assert len(hits) == 1
    return hits[0]


@pytest.mark.parametrize("nsteps", [1, 3, 150])
@pytest.mark.parametrize(
    "curve",
    [
        ([0.0, 0.05], [10e6, 110e6]),  # thesis grains, ch. 3.3.1 (then perfectly plastic)
        ([0.0, 0.01, 0.02, 0.04], [50e6, 80e6, 80e6, 120e6]),  # with a flat middle segment
    ],
    ids=["thesis_grains", "three_kinks"],
)
def test_piecewise_curve_crossing_kinks(curve, nsteps):
    m = J2Plastic(100e9, 0.15, 2650.0, curve, name="grain")
    e_end = 0.1  # ch. 3.3.1 loads to 0.1 strain; alpha ends beyond the last kink
    st = m.new_state(1)
    for e in np.linspace(0, e_end, nsteps + 1)[1:]:
        sig = m.stress(np.array([[e, 0, 0, 0, 0, 0.0]]), st)
    alpha = alpha_uniaxial_strain_piecewise(m, e_end)
    assert alpha > m.hardening.eps_p[-1]  # the last increment really crossed every kink
    q = float(m.hardening.yield_stress(alpha))
    assert close(st.alpha[0], alpha)
    assert close(sig[0, 0] - sig[0, 1], q)
    assert close(sig[0, 0], m.bulk * e_end + 2 * q / 3)
    # Dissipation: area under the curve, trapezoids per segment plus the plateau (exact).
    a, y = np.asarray(curve[0]), np.asarray(curve[1])
    w_ref = np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(a)) + y[-1] * (alpha - a[-1])
    assert close(st.w_plastic[0], w_ref)


@pytest.mark.parametrize("nsteps", [1, 40])
def test_perfectly_plastic_plateau(nsteps):
    """Ch. 4.3.3 / ch. 5: elastic-perfectly plastic 100 MPa. Uniaxial stress: sxx stays at Y,
    alpha = e - Y/E, W_p = Y alpha (E = 63 GPa, nu = 0.22, Table 4-1)."""
    m = J2Plastic(63e9, 0.22, 2500.0, elastic_perfectly_plastic(100e6), name="ch4")
    st = m.new_state(1)
    lat = 0.0
    for e in np.linspace(0, 30 * Y / 63e9, nsteps + 1)[1:]:
        sig, lat, st = uniaxial_stress_point(m, st, e, lat)
    alpha = e - Y / 63e9
    assert close(sig[0], Y) and close(st.alpha[0], alpha) and close(st.w_plastic[0], Y * alpha)
    assert close(lat, -0.22 * Y / 63e9 - alpha / 2)


def test_energy_balance_on_cycle():
    """Work of the stress on a uniaxial-strain cycle = recoverable energy + plastic dissipation.

    The response is piecewise linear in e; with increments that end exactly at the (closed-form)
    yield and reverse-yield strains, the trapezoidal work sum is exact, so the balance must close
    to round-off (1e-10 relative of the work).
    """
    m = J2Plastic(E, NU, RHO, linear_hardening(Y, 5e9), name="cycle")
    mu, Hm = m.mu, 5e9
    ey = Y / (2 * mu)
    e1 = 10 * ey
    a1 = (2 * mu * e1 - Y) / (3 * mu + Hm)
    e_ry = 1.5 * a1 - (Y + Hm * a1) / (2 * mu)  # reverse yield, uniaxial strain
    e2 = -10 * ey
    path = np.concatenate([np.linspace(0, ey, 5), np.linspace(ey, e1, 50)[1:],
                           np.linspace(e1, e_ry, 20)[1:], np.linspace(e_ry, e2, 50)[1:],
                           np.linspace(e2, 0.0, 30)[1:]])
    st = m.new_state(1)
    eps_prev = np.zeros((1, 6))
    sig_prev = np.zeros((1, 6))
    work = 0.0
    for e in path:
        eps = np.array([[e, 0, 0, 0, 0, 0.0]])
        sig = m.stress(eps, st)
        work += 0.5 * ddot(sig + sig_prev, eps - eps_prev)[0]
        eps_prev, sig_prev = eps, sig
    stored = m.strain_energy_density(eps_prev, st)[0]
    assert st.w_plastic[0] > 0.9 * work  # mostly dissipated: the test is not trivial
    # The last branch (e2 -> 0) re-yields in tension at some unknown strain, inside an increment:
    # that increment's trapezoid is not exact, so here round-off is replaced by an O(de^2) term.
    # Bound it: the kink's trapezoid error is <= |d sigma| de / 8 ~ 1e-3 relative at 30 steps;
    # we assert 1e-3, and the exact (kink-aligned) part is checked to RTOL just below.
    assert abs(work - stored - st.w_plastic[0]) <= 1e-3 * work


def test_energy_balance_kink_aligned():
    """As above but stopping at e2 (every kink on an increment end): exact to round-off."""
    m = J2Plastic(E, NU, RHO, linear_hardening(Y, 5e9), name="cycle")
    mu, Hm = m.mu, 5e9
    ey = Y / (2 * mu)
    e1 = 10 * ey
    a1 = (2 * mu * e1 - Y) / (3 * mu + Hm)
    e_ry = 1.5 * a1 - (Y + Hm * a1) / (2 * mu)
    path = np.concatenate([np.linspace(0, ey, 5), np.linspace(ey, e1, 50)[1:],
                           np.linspace(e1, e_ry, 20)[1:], np.linspace(e_ry, -10 * ey, 50)[1:]])
    st = m.new_state(1)
    eps_prev, sig_prev, work = np.zeros((1, 6)), np.zeros((1, 6)), 0.0
    for e in path:
        eps = np.array([[e, 0, 0, 0, 0, 0.0]])
        sig = m.stress(eps, st)
        work += 0.5 * ddot(sig + sig_prev, eps - eps_prev)[0]
        eps_prev, sig_prev = eps, sig
    stored = m.strain_energy_density(eps_prev, st)[0]
    assert abs(work - stored - st.w_plastic[0]) <= RTOL * work
