"""App. C theory: Christensen's strengths (Eqs. C-1, C-3, C-4 corrected), Russell & Muir Wood (Eqs. C-5, C-6, C-8)."""

import math

import numpy as np
import pytest

from fem_grains import theory
from fem_grains.errors import InputError


def test_christensen_strengths_reproduce_table_c2():
    for chi, sc, st, _ in theory.TABLE_C2:
        out = theory.christensen_strengths(sc, chi)
        assert float(out["sigma_t"]) == pytest.approx(st, rel=1e-14)  # Eq. C-4 with its sign corrected
        assert float(out["sigma_c"]) == pytest.approx(-sc, rel=1e-14)
        assert float(out["kappa"]) == pytest.approx((1 + chi) * sc / math.sqrt(3), rel=1e-14)  # Eq. C-3


def test_eq_c1_surface_passes_through_the_uniaxial_strengths():
    sc, chi = 2000e6, 19.0
    st = sc / (1 + chi)
    s = np.zeros((4, 6))
    s[0, 0], s[1, 0], s[2, 0], s[3, 0] = st, -sc, 0.99 * st, 1.01 * st
    g = theory.christensen_criterion(s, sc, chi)
    assert abs(g[0]) < 1e-12 and abs(g[1]) < 1e-12 and g[2] < 0 < g[3]
    # hydrostatic compression never fails; its tension counterpart does
    assert theory.christensen_criterion(np.array([-1e10, -1e10, -1e10, 0, 0, 0]), sc, chi) < 0
    with pytest.raises(InputError):
        theory.christensen_strengths(sc, 0.0)


def test_russell_muir_wood():
    a0 = float(theory.russell_muir_wood_a(0.0))
    assert a0 == pytest.approx(3 * (3 / 32 + math.sqrt(2) / 24) / (2 - math.sqrt(2)), rel=1e-14)  # Eq. C-6
    R, E, nu = 1.1e-3, 63e9, 0.3
    F = float(theory.russell_muir_wood_force(10e6, 199.0, R, E, nu))
    # Eq. C-5 holds at F with the Hertz contact half-angle sin(theta) = a / R
    a = float(theory.hertz_contact_radius(F, R, E, nu))
    assert 10e6 == pytest.approx(a0 * F / (199.0 * math.pi * R * R * (a / R) ** 2), rel=1e-12)
    # with Eq. C-8's angle (R^2 restored) the force is larger: 512 times at small angles, 117 times here
    F8 = float(theory.russell_muir_wood_force(10e6, 199.0, R, E, nu, angle="eq_c8"))
    th = float(theory.contact_angle_eq_c8(F8, R, E, nu))
    assert 10e6 == pytest.approx(a0 * F8 / (199.0 * math.pi * R * R * math.sin(th) ** 2), rel=1e-9)
    assert 100 < F8 / F < 512
    # Eq. C-8 with R^2 is dimensionless: cos(theta/2) = 1 - delta/R of Hertz (Eq. C-7 corrected)
    d = float(theory.hertz_approach(100.0, R, E, nu))
    assert math.cos(float(theory.contact_angle_eq_c8(100.0, R, E, nu)) / 2) == pytest.approx(1 - d / R, rel=1e-12)
