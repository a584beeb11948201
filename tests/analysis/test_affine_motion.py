"""Fluctuating kinetic energy and inertial number (fem_grains.analysis.affine_motion)."""

import math

import numpy as np
import pytest

from fem_grains.analysis.affine_motion import fluctuating_kinetic_energy, inertial_number
from fem_grains.errors import InputError


def _nodes(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, (n, 3)) * [2e-3, 2e-3, 4e-3]
    m = np.repeat(rng.uniform(1e-9, 3e-9, n), 3)
    return rng, x, m


def test_the_platens_affine_motion_has_no_fluctuating_energy():
    rng, x, m = _nodes(500)
    z_bot, z_top, v_bot, v_top = 0.0, 4e-3, 0.1, -0.9
    v = np.zeros_like(x)
    v[:, 2] = v_bot + (v_top - v_bot) * x[:, 2] / (z_top - z_bot)
    total = 0.5 * float(np.sum(m * v.ravel() ** 2))
    e = fluctuating_kinetic_energy(m, v.ravel(), x.ravel(), z_bot, z_top, v_bot, v_top)
    # round-off of ~1e3 terms of size total / n: relative 1e-12 of the total
    assert total > 1e-10 and abs(e) <= 1e-12 * total
    # a rigid translation with both platens is affine too
    v[:, 2] = -0.5
    assert fluctuating_kinetic_energy(m, v.ravel(), x.ravel(), z_bot, z_top, -0.5, -0.5) <= 1e-12 * total


def test_a_random_field_on_the_affine_one_gives_its_own_energy():
    rng, x, m = _nodes(400, seed=3)
    z_bot, z_top, v_bot, v_top = 1e-3, 5e-3, 0.0, -1.0
    x[:, 2] = rng.uniform(z_bot, z_top, len(x))
    w = rng.normal(0.0, 0.2, x.shape)
    v = w.copy()
    v[:, 2] += v_top * (x[:, 2] - z_bot) / (z_top - z_bot)
    e = fluctuating_kinetic_energy(m, v.ravel(), x.ravel(), z_bot, z_top, v_bot, v_top)
    expect = 0.5 * float(np.sum(m * w.ravel() ** 2))
    assert e == pytest.approx(expect, rel=1e-12)
    # the total is larger: it also holds the affine field's energy (a test that cannot pass by returning E_K)
    assert 0.5 * float(np.sum(m * v.ravel() ** 2)) > 1.5 * e


def test_inertial_number():
    # GDR MiDi's definition: 1e-3 1/s, 0.5 mm grains of 2500 kg/m^3 at 100 kPa
    assert inertial_number(-1e3, 0.5e-3, 2500.0, 1e5) == pytest.approx(1e3 * 0.5e-3 * math.sqrt(2500.0 / 1e5))
    assert math.isnan(inertial_number(1.0, 1e-3, 2500.0, 0.0))
    with pytest.raises(InputError):
        inertial_number(1.0, 0.0, 2500.0, 1e5)


def test_bad_arrays_are_refused():
    with pytest.raises(InputError):
        fluctuating_kinetic_energy(np.ones(6), np.ones(6), np.ones(3), 0.0, 1.0, 0.0, 0.0)
    with pytest.raises(InputError):
        fluctuating_kinetic_energy(np.ones(3), np.ones(3), np.ones(3), 1.0, 1.0, 0.0, 0.0)
