"""The kinetic-bound platen motion (workflow.kinetic_ramp) driven against a spring F = K d: the
speed law, the exponential rate it implies in a linear range, the end at rest, the checkpoint
state and the clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.workflow.kinetic_ramp import KineticBoundRamp

M, K, R, W0 = 1e-6, 1e6, 0.005, 1e-12  # kg, N/m: a sample of one "mode" on a linear spring


def _drive(ramp, dt, n, spring=K):
    """Step the ramp like the solver does (force at the previous step); travel per step."""
    d = 0.0
    out = []
    for i in range(1, n + 1):
        ramp_force[0] = spring * d
        d = ramp.advance_to(i * dt)
        out.append(d)
    return np.array(out)


ramp_force = [0.0]


def _ramp(D=1e-6, vc=1.0, t_dec=2e-6, t_max=1.0, t_start=0.0):
    return KineticBoundRamp([0, 0, -1], D, vc, R, M, W0, lambda: ramp_force[0], t_dec, t_max, t_start)


def test_speed_law_gives_the_stiffness_rate_then_the_cap_then_rest():
    dt = 1e-8  # ~800 steps per e-folding of the speed (rate sqrt(3 R K / m) = 1.2e5 /s)
    ramp = _ramp(D=1e-4)
    d = _drive(ramp, dt, 20000)
    v = np.diff(d) / dt
    W = W0 + 0.5 * K * d[:-1] ** 2  # the work done on the spring (exact for F = K d)
    energy_phase = np.arange(1, len(d)) * dt < ramp.t_switch
    # the law: m v^2 / 6 = R W (to the first-order lag of the force: one step)
    ratio = M * v[energy_phase] ** 2 / 6 / (R * W[energy_phase])
    assert np.all(ratio <= 1 + 1e-9) and np.median(ratio) > 0.99
    # on a linear spring, once W >> W0, v = d sqrt(3 R K / m): an exponential of that rate
    # (the packing's transit time T_p / sqrt(3 R)); measured from the travel, to 1 %
    sel = energy_phase & (W > 1e4 * W0)
    rate = np.polyfit(np.arange(len(v))[sel] * dt, np.log(d[:-1][sel]), 1)[0]
    assert rate == pytest.approx(math.sqrt(3 * R * K / M), rel=0.01)
    # then the cap, exactly, and a constant deceleration to rest at D at t_end
    assert ramp.v_switch == pytest.approx(1.0) and ramp.planned
    t_iv = np.arange(1, len(d)) * dt  # v[i] is the speed over [t_iv[i], t_iv[i] + dt]
    const = (t_iv > ramp.t_switch + dt) & (t_iv + dt < ramp.t_const_end)
    assert np.allclose(v[const], 1.0, rtol=1e-9)
    assert ramp.t_end == pytest.approx(ramp.t_switch + (ramp.D - ramp.d_switch) / 1.0 + 0.5 * ramp.t_dec)
    assert ramp.advance_to(ramp.t_end) == pytest.approx(ramp.D, rel=1e-12)
    assert ramp.advance_to(2 * ramp.t_end) == ramp.D
    end = ramp.advance_to(ramp.t_end) - ramp.advance_to(ramp.t_end - dt)
    # at rest at the end: the last step's mean speed of a constant deceleration is a dt / 2
    assert end / dt == pytest.approx(0.5 * ramp.v_switch / ramp.t_dec * dt, rel=1e-6)


def test_smooth_start_and_soft_spring_decelerates_without_the_cap():
    """A soft spring never lets the speed reach the cap: the motion ends with the deceleration
    from the law's own speed; the smoothstep start keeps the speed below the law's."""
    dt = 1e-8
    ramp = _ramp(vc=1e3, t_start=1e-5)
    d = _drive(ramp, dt, 60000, spring=1e4)
    assert ramp.planned and ramp.v_switch < 1e3
    v = np.diff(d) / dt
    assert v[0] < 1e-3 * ramp.v_switch  # from rest
    assert d[-1] == pytest.approx(ramp.D, rel=1e-12)


def test_state_round_trip_continues_identically():
    dt = 1e-8
    a = _ramp(D=1e-4)
    _drive(a, dt, 3000)
    b = _ramp(D=1e-4)
    b.state = a.state
    for i in range(3001, 20000):
        ramp_force[0] = K * a.d
        x = a.advance_to(i * dt)
        y = b.advance_to(i * dt)
        assert x == y


def test_bad_inputs_and_a_sample_that_carries_nothing():
    with pytest.raises(InputError, match="ratio"):
        KineticBoundRamp([0, 0, -1], 1e-6, 1.0, 1.0, M, W0, lambda: 0.0, 1e-6, 1.0)
    with pytest.raises(InputError, match="distance"):
        KineticBoundRamp([0, 0, -1], 0.0, 1.0, R, M, W0, lambda: 0.0, 1e-6, 1.0)
    ramp = _ramp(t_max=1e-6)
    with pytest.raises(InputError, match="carries no load"):
        _drive(ramp, 1e-8, 1000, spring=0.0)
