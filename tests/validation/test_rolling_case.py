"""The ``rolling`` validation case (ch. 4.2.5): Johnson's creep law, the rolling pair's frames, a coarse run."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fem_grains  # noqa: F401  (loads MPI before dolfinx)
from fem_grains.errors import InputError


def _pair(creep=0.0, delta=2e-6):
    from fem_grains.solver.boundaries import RollingPairContact

    R = 1e-3
    c = RollingPairContact("pair", 1, 2, (0.0, 0.0, 0.0), (2 * R, 0.0, 0.0), R, (0.0, 0.0, 1.0),
                           roll=lambda t: 0.3 * t, creep_ratio=lambda t: creep, approach=delta, t_approach=1e-9,
                           normal_force=1.0, k_servo=1e6, tau=1e-6)
    c.delta = delta
    return c, R


@pytest.mark.parametrize("creep", [0.0, 0.02, -0.05])
def test_pair_frame_creep_is_johnsons(creep):
    """The rolling sphere's rigid velocity at the contact point (R - delta/2 from both centres)
    over V = R phi' is xi (1 - delta / 2R): zero creep means equal material velocities there
    (the held sphere's are 0). Central differences of the exact frame, so to 1e-9."""
    c, R = _pair(creep)
    phi0, dphi = 0.2, 1e-6
    c.phi, c.psi = phi0, 2.0 * phi0 - 0.1  # any earlier spin
    q, x0 = c.frame()
    n, tdir = c.directions()
    xc = c.c1 + (R - 0.5 * c.delta) * n
    X = q.T @ (xc - x0)  # the rolling body's material point at the contact
    pos = []
    for sgn in (-1.0, 1.0):
        c.phi, c.psi = phi0, 2.0 * phi0 - 0.1
        c.phi = phi0 + sgn * dphi
        c.psi += (2.0 - creep) * sgn * dphi
        qq, cc = c.frame()
        pos.append(cc + qq @ X)
    v = (pos[1] - pos[0]) / (2 * dphi)  # per unit phi
    assert v @ tdir / R == pytest.approx(creep * (1 - 0.5 * c.delta / R), abs=1e-9)
    assert abs(v @ n) / R < 1e-9


def test_pair_frame_keeps_the_centre_distance():
    """The rolling sphere's centre sits at d0 - delta from the held one, on n(phi)."""
    c, R = _pair()
    c.phi, c.psi = 0.7, 1.1
    q, x0 = c.frame()
    centre = x0 + q @ c.c2
    n, _ = c.directions()
    assert np.allclose(centre, (2 * R - c.delta) * n, atol=1e-15)


def test_johnson_pair_force_is_eq_4_5_inverted():
    """Eq. 4-5 for two identical bodies, xi = eps0 {1 - (1 - Q/mu F_N)^(1/3)} with
    eps0 = 3 mu F_N (4 - 3 nu) / (16 G a^2): its closed-form inverse, signed like xi on body 1,
    and mu F_N from eps0 on (round-off tolerance)."""
    from fem_grains import theory
    from fem_grains.validation.rolling import johnson_pair_force

    Fn, a, mu, G, nu = 70.0, 95.5e-6, 0.22, 25.8e9, 0.22
    eps0 = 3 * mu * Fn * (4 - 3 * nu) / (16 * G * a * a)
    xi = np.array([0.1, 0.5, 0.99, 1.0, 1.5]) * eps0
    q = johnson_pair_force(xi, Fn, a, mu, G, nu)
    closed = mu * Fn * (1 - (1 - np.minimum(xi / eps0, 1.0)) ** 3)
    assert np.allclose(q, closed, rtol=1e-12)
    assert np.allclose(johnson_pair_force(-xi, Fn, a, mu, G, nu), -closed, rtol=1e-12)
    # the forward law (Eq. 4-5) gives the creep back, with Johnson's sign (-Q)
    assert np.allclose(-theory.johnson_creep(q[:3], Fn, a, mu, G, nu), xi[:3], rtol=1e-10)


def test_force_moment_radius_of_a_hertz_pressure():
    """Nodal forces of a Hertz pressure on a fine half-disc grid (z >= 0, the z = 0 row halved
    like a mirrored half model) give a back within 1 % (the grid's quadrature error)."""
    from fem_grains.solver.boundaries import force_moment_radius

    a, h = 1.0, 0.01
    s, z = np.meshgrid(np.arange(-1.2, 1.2, h) + 0.3, np.arange(0.0, 1.2, h), indexing="ij")
    r2 = (s - 0.3) ** 2 + z**2
    f = np.sqrt(np.clip(1 - r2 / a**2, 0, None)) * h * h
    f[:, 0] *= 0.5
    sums = (f.sum(), (f * s).sum(), (f * s * s).sum(), (f * z * z).sum())
    assert force_moment_radius(*sums) == pytest.approx(a, rel=0.01)
    assert force_moment_radius(0.0, 0.0, 0.0, 0.0) == 0.0


def test_steady_window_drift_of_a_ramp():
    """The drift is the change over the window's last a of a straight-line fit: exact for a ramp."""
    from fem_grains.validation.rolling import steady_window

    a = 2.0
    s = np.linspace(0.0, 6 * a, 61)
    win, drift = steady_window(s, 3.0 + 0.5 * s, a, 4.0)
    assert drift == pytest.approx(0.5 * a, rel=1e-12)
    assert np.all(s[win] >= 4 * a) and win.sum() == 21


def test_schedule_rolls_forward_and_back():
    """The rolls alternate direction over the same track; the rigid platen's creep displacement
    is sum xi_k R d theta (each roll adds xi_k R phi_end along its own rolling direction)."""
    from fem_grains.validation.rolling import _Schedule

    sc = _Schedule(1.0, 2.0, 0.5, [0.01, 0.03])
    assert sc.roll(1.0) == 0.0 and sc.roll(3.0) == pytest.approx(0.5) and sc.roll(5.0) == pytest.approx(0.0)
    assert sc.creep(2.0) == 0.01 and sc.creep(4.0) == 0.03
    assert sc.creep_displacement(3.0, 1.0) == pytest.approx(0.005)
    assert sc.creep_displacement(5.0, 1.0) == pytest.approx(0.005 - 0.015)


def test_bad_input():
    from fem_grains.solver.boundaries import RollingPairContact, RollingPlane
    from fem_grains.validation.rolling import RollingParams

    with pytest.raises(InputError, match="mu > 0"):
        RollingParams(mu=0.0).validate()
    with pytest.raises(InputError, match="creep_ratios"):
        RollingParams(creep_ratios=(0.1, -0.2)).validate()
    with pytest.raises(InputError, match="core"):
        RollingParams(r_core=2e-3).validate()
    with pytest.raises(InputError, match="steady_contacts"):
        RollingParams(roll_contacts=4.0, steady_contacts=4.0).validate()
    with pytest.raises(InputError, match="axis"):
        RollingPlane("top", (1.0, 0, 0), (-1.0, 0, 0), 1e-6, 1e-6, 1.0, 1.0, 1e-6,
                     center=(0, 0, 0), axis=(1.0, 0, 0), roll=lambda t: 0.0)
    with pytest.raises(InputError, match="rolling_radius"):
        RollingPlane("top", (1.0, 0, 0), (-1.0, 0, 0), 1e-6, 1e-6, 1.0, 1.0, 1e-6,
                     center=(0, 0, 0), axis=(0, 0, 1.0), roll=lambda t: 0.0, rolling_radius=-1.0)
    with pytest.raises(InputError, match="perpendicular"):
        RollingPairContact("p", 1, 2, (0, 0, 0), (2e-3, 0, 0), 1e-3, (1.0, 0, 0), roll=lambda t: 0.0,
                           creep_ratio=lambda t: 0.0, approach=1e-6, t_approach=1e-6, normal_force=1.0,
                           k_servo=1e6, tau=1e-6)


def test_free_rolling_creep_interpolates_the_sign_change():
    """Zero of a piecewise-linear Q(xi): exact for linear data; None without a sign change."""
    from fem_grains.validation.rolling import free_rolling_creep

    xi = np.array([3e-3, 1e-3, 2e-3])
    assert free_rolling_creep(xi, 5e3 * (xi - 1.5e-3)) == pytest.approx(1.5e-3, rel=1e-12)
    assert free_rolling_creep(xi, xi) is None


@pytest.fixture(scope="module")
def coarse_pair_record():
    """Two identical spheres on a very coarse mesh (MR 0.3, h = a/2), a small and a full-slip
    creep, short rolls: the record's keys and the physics that cannot depend on the mesh."""
    from fem_grains.validation.rolling import RollingParams, run_rolling

    p = RollingParams(mr=0.3, h_contact=48e-6, creep_ratios=(0.2, 1.5), roll_contacts=4.5, steady_contacts=3.0,
                      roll_periods=6.0, approach_periods=4.0, hold_periods=4.0, records_per_roll=20)
    return run_rolling(p, progress=False)


def test_coarse_pair_record(coarse_pair_record):
    """JSON as issue 20 names it, and what cannot depend on the mesh: Q along the creep, larger at
    the larger creep, and Coulomb's mu at 1.5 times the full-slip creep, as the ratio Q / F_N
    (at h = a/2 and short rolls the servo lets F_N swing by tens of per cent as the contact
    crosses the facets; Q / (mu F_N) measured 0.95 there: the facets' tilt and the roll's
    stop; 10 %). The rolling moment is Q times the lever R - delta/2 within 8 % of mu F_N R
    (measured 3.8 %: the pressure centroid's offset, ~h/4 here, times F_N); the measured a within
    20 % of Hertz (-11.5 % measured: few nodes in the contact)."""
    rec = coarse_pair_record
    pr, sc, s = rec["params"], rec["scalars"], rec["series"]
    for k in ("Fn", "mu", "nu", "G", "contact_radius"):
        assert k in pr
    assert pr["G"] == pytest.approx(63e9 / (2 * 1.22))
    assert [set(st) >= {"creep", "tangential_force", "drift"} for st in sc["steady"]] == [True, True]
    d, c = np.asarray(s["roll_distance"]), np.asarray(s["creep"])
    ratio = np.asarray(s["tangential_force"]) / (pr["mu"] * np.asarray(s["normal_force"]))
    win = d >= pr["steady_contacts"] * pr["contact_radius_hertz"]
    r = [float(np.mean(ratio[win & np.isclose(c, st["creep"])])) for st in sc["steady"]]
    assert 0 < r[0] < r[1]
    assert r[1] == pytest.approx(1.0, abs=0.10)
    assert 0 < sc["steady"][0]["tangential_force"] < sc["steady"][1]["tangential_force"]
    assert rec["max_rel_error"] == pytest.approx(math.sqrt(np.mean(np.square(sc["steady_rel_error"]))), rel=1e-12)
    assert sc["rms_moment_vs_definition"] < 0.08
    assert abs(sc["contact_radius_rel_to_hertz"]) < 0.20
    assert sc["energy_balance_residual"] < 0.05
