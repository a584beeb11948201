"""The ``rolling`` validation case (ch. 4.2.5) on a coarse mesh, and its rolling platen."""

from __future__ import annotations

import numpy as np
import pytest

import fem_grains  # noqa: F401  (loads MPI before dolfinx)
from fem_grains.errors import InputError


@pytest.fixture(scope="module")
def full_slip_record():
    """Coarse run (MR 0.12, h = a/4) at twice the full-slip creep: the contact must slide."""
    from fem_grains.validation.rolling import RollingParams, run_rolling

    p = RollingParams(mr=0.12, h_contact=24e-6, creep_ratios=(2.0,), n_records=60)
    return run_rolling(p, progress=False)


def test_full_slip_traction_is_coulomb(full_slip_record):
    """Beyond the full-slip creep every contact node slides: Q = mu F_N (Coulomb), whatever
    the creep law. 3 %: the servo holds F_N within ~1 % and the smoothstep roll decelerates
    at the end, so a few nodes at the leading edge are still sticking."""
    sc = full_slip_record["scalars"]
    mu_fn = full_slip_record["params"]["mu"] * full_slip_record["params"]["Fn"]
    assert sc["steady_tangential_force"][0] == pytest.approx(mu_fn, rel=0.03)
    # Johnson's inverse (Eq. 4-5) also gives full slip there: the reference is mu F_N
    assert sc["steady_tangential_force_johnson"][0] == pytest.approx(mu_fn, rel=1e-12)
    assert sc["rms_moment_vs_johnson"] < 0.03


def test_rolling_moment_is_traction_times_arm(full_slip_record):
    """M_R about the centre = Q (R - delta_n) + the moment of the pressure about the contact
    point; the latter is the pressure centroid's offset times F_N, a small fraction of a
    (bounded here by 3 % of mu F_N R, i.e. an offset of 0.03 mu R = 7 um < a / 10)."""
    s, p = full_slip_record["series"], full_slip_record["params"]
    m = np.asarray(s["rolling_moment"])
    q = np.asarray(s["tangential_force"])
    arm = p["R"] - p["delta_n"]
    assert np.max(np.abs(m - q * arm)) < 0.03 * p["mu"] * p["Fn"] * p["R"]


def test_servo_and_energy(full_slip_record):
    """Servo keeps F_N within 3 % (its time constant is 2 transit times; the normal force
    turns with the platen); energy balance (Eq. 3-6) with frictional dissipation within 1 %."""
    sc = full_slip_record["scalars"]
    assert sc["normal_force_rel_dev_max"] < 0.03
    assert sc["energy_balance_residual"] < 0.01
    assert sc["frictional_dissipation"][0] > 0.0
    assert sc["max_kinetic_to_internal"] < 0.01  # quasi-static
    th = np.asarray(full_slip_record["series"]["roll_angle"])
    assert th[-1] == pytest.approx(full_slip_record["params"]["theta_end"], rel=1e-9)


def test_bad_input():
    from fem_grains.solver.boundaries import RollingPlane
    from fem_grains.validation.rolling import RollingParams

    with pytest.raises(InputError, match="mu > 0"):
        RollingParams(mu=0.0).validate()
    with pytest.raises(InputError, match="creep_ratios"):
        RollingParams(creep_ratios=(0.1, -0.2)).validate()
    with pytest.raises(InputError, match="core"):
        RollingParams(r_core=2e-3).validate()
    with pytest.raises(InputError, match="axis"):
        RollingPlane("top", (1.0, 0, 0), (-1.0, 0, 0), 1e-6, 1e-6, 1.0, 1.0, 1e-6,
                     center=(0, 0, 0), axis=(1.0, 0, 0), roll=lambda t: 0.0)


def test_free_rolling_creep_interpolates_the_sign_change():
    """Zero of a piecewise-linear Q(xi): exact for linear data; None without a sign change."""
    from fem_grains.validation.rolling import free_rolling_creep

    xi = np.array([3e-3, 1e-3, 2e-3])
    assert free_rolling_creep(xi, 5e3 * (xi - 1.5e-3)) == pytest.approx(1.5e-3, rel=1e-12)
    assert free_rolling_creep(xi, xi) is None
