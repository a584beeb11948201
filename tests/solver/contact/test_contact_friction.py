"""Coulomb friction law (fem_grains.solver.contact.friction)."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.solver.contact import coulomb_update, tangential_energy, transport_tangential

KT = 1e6   # N/m
FN = 2.0   # N
MU = 0.3
CAP = MU * FN


def _drive(path, fn=FN, mu=MU, kt=KT):
    """Drive one contact along a 1-D (x) slip path; returns force history and dissipation."""
    ft = np.zeros((1, 3))
    forces, diss = [], 0.0
    for d in np.diff(path):
        ft, dd, _ = coulomb_update(ft, np.array([[d, 0.0, 0.0]]), fn, kt, mu)
        forces.append(ft[0, 0])
        diss += dd[0]
    return np.array(forces), diss


def test_stick_is_elastic():
    ft, d, slip = coulomb_update(np.zeros((1, 3)), np.array([[1e-7, -2e-7, 0]]), FN, KT, MU)
    # |k_t du| = 0.22 N < cap 0.6 N: pure spring, no dissipation (exact arithmetic)
    assert np.allclose(ft, [[-0.1, 0.2, 0.0]], rtol=1e-14)
    assert d[0] == 0.0 and not slip[0]


def test_slip_returns_to_cone_and_dissipates_cap_times_slip():
    du = np.array([[3e-6, 4e-6, 0.0]])  # |trial| = 5 N >> cap
    ft, d, slip = coulomb_update(np.zeros((1, 3)), du, FN, KT, MU)
    assert slip[0]
    assert np.isclose(np.linalg.norm(ft), CAP, rtol=1e-14)
    assert np.allclose(ft[0] / CAP, -du[0] / np.linalg.norm(du), rtol=1e-14)  # opposes slip
    # slip beyond the elastic part: |du| - cap / k_t; dissipation = cap * that (to round-off)
    assert np.isclose(d[0], CAP * (np.linalg.norm(du) - CAP / KT), rtol=1e-12)


def test_reversal_unloads_elastically_then_slips_back():
    a = 5 * CAP / KT
    path = np.r_[np.linspace(0, a, 51), np.linspace(a, -a, 101)[1:]]
    f, _ = _drive(path)
    assert np.isclose(f[49], -CAP)  # sliding forwards
    # right after reversal the force leaves the cone at the spring rate k_t
    step = path[51] - path[50]
    assert np.isclose(f[50], -CAP - KT * step, rtol=1e-12)
    assert np.isclose(f[-1], CAP)  # sliding backwards


def test_zero_normal_force_gives_zero_force_and_drops_history():
    ft, d, slip = coulomb_update(np.array([[0.3, 0, 0]]), np.array([[1e-8, 0, 0]]), 0.0, KT, MU)
    assert np.all(ft == 0.0) and d[0] == 0.0 and not slip[0]


def test_mu_zero_is_exactly_frictionless():
    ft, d, slip = coulomb_update(np.zeros((3, 3)), np.array([[1e-9, 0, 0], [0, 1.0, 0], [0, 0, 0]]),
                                 np.array([1.0, 5.0, 0.0]), KT, 0.0)
    assert np.all(ft == 0.0) and np.all(d == 0.0)


def test_dissipation_equals_force_times_slip_in_stick_slip_cycle():
    """0 -> +A -> -A -> 0 at constant fn: plastic slip A - c, 2A - 2c, A - 2c (c = cap/k_t).

    The 1-D return mapping is exact for any step, so the sum matches to round-off; steps are
    chosen not to align with the transitions.
    """
    c = CAP / KT
    A = 7.3 * c
    path = np.r_[np.linspace(0, A, 37), np.linspace(A, -A, 71)[1:], np.linspace(-A, 0, 29)[1:]]
    f, diss = _drive(path)
    expected = CAP * (4 * A - 5 * c)
    assert np.isclose(diss, expected, rtol=1e-12)
    # energy: work put in = dissipation + energy left in the spring (trapezoid work is exact for
    # the piecewise-linear force in stick; in slip the force is constant)
    f_full = np.r_[0.0, f]
    work = -np.sum(0.5 * (f_full[1:] + f_full[:-1]) * np.diff(path))
    stored = tangential_energy(np.array([[f[-1], 0, 0]]), KT)
    # error of the trapezoid rule: only in the steps that switch stick <-> slip, O(cap * step)
    step = np.max(np.abs(np.diff(path)))
    assert abs(work - (diss + stored)) < 3 * CAP * step
    assert abs(work - (diss + stored)) < 0.02 * diss


def test_transport_rotates_into_new_plane_keeping_magnitude():
    ft = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    n = np.array([[np.sin(0.1), 0.0, np.cos(0.1)], [0.0, 0.0, 1.0]])
    out = transport_tangential(ft, n)
    # unit vectors a projection, a norm and a rescale deep (about six roundings, FMA or not):
    # 16 eps on the norm and on the residual normal component
    eps = np.finfo(np.float64).eps
    assert np.isclose(np.linalg.norm(out[0]), 1.0, rtol=16 * eps, atol=0)
    assert abs(out[0] @ n[0]) < 16 * eps
    assert np.all(out[1] == 0.0)  # history along the new normal: dropped


def test_bad_input():
    with pytest.raises(InputError, match="mu"):
        coulomb_update(np.zeros((1, 3)), np.zeros((1, 3)), 1.0, KT, -0.1)
    with pytest.raises(InputError, match="k_t"):
        coulomb_update(np.zeros((1, 3)), np.zeros((1, 3)), 1.0, 0.0, 0.1)
    with pytest.raises(InputError, match="du_t"):
        coulomb_update(np.zeros((1, 3)), np.zeros((2, 3)), 1.0, KT, 0.1)
