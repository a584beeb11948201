"""The boundary-element reference (issue 16 item 2): Love's influence coefficients, the
Polonsky-Keer solver's constraints, and a smooth sphere against Hertz."""

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.validation import bem_contact as bem

R, E, NU = 0.6e-3, 70e9, 0.2
E_STAR = E / (1 - NU**2)


def test_influence_coefficients():
    dx = 1e-6
    k = bem.boussinesq_influence(16, 16, dx, E_STAR)
    # centre of a uniformly loaded square of side c: 4 c ln(1 + sqrt 2) p / (pi E*) (Johnson 1985)
    assert k[0, 0] == pytest.approx(4 * dx * math.log(1 + math.sqrt(2)) / (math.pi * E_STAR), rel=1e-12)
    # far from the cell: a point force dx^2 p, w = F / (pi E* r); the correction is O((dx/r)^2)
    assert k[10, 0] == pytest.approx(dx * dx / (math.pi * E_STAR * 10 * dx), rel=2e-3)
    assert k[0, 10] == pytest.approx(k[10, 0], rel=1e-12)
    assert k[-10, 0] == pytest.approx(k[10, 0], rel=1e-12)  # wrapped negative offsets


def test_hertz_sphere():
    forces = [1.0, 3.0]
    res = bem.rough_sphere_bem(None, (64, 64), 1e-6, R, E, NU, forces)
    a = np.cbrt(3 * np.array(forces) * R / (4 * E_STAR))
    # ~18-27 cells across a: the cell count at the edge scatters the area by ~1 %, hence 3 %
    np.testing.assert_allclose(res.contact_area, np.pi * a**2, rtol=0.03)
    np.testing.assert_allclose(res.approach, a**2 / R, rtol=5e-3)  # half-space: exact to O(dx^2 / a^2)
    np.testing.assert_allclose(res.max_pressure, 1.5 * np.array(forces) / (np.pi * a**2), rtol=5e-3)


def test_solver_constraints_and_edge():
    dx = 1e-6
    op = bem.half_space_operator((32, 32), dx, E_STAR)
    x = (np.arange(32) - 15.5) * dx
    surf = -(x[:, None] ** 2 + x[None, :] ** 2) / (2 * R)
    gap0 = surf.max() - surf
    p, delta, _ = bem.solve_flat_contact(op, gap0, 0.5, dx * dx, tol=1e-10)
    assert np.sum(p) * dx * dx == pytest.approx(0.5, rel=1e-12)  # load imposed exactly
    assert p.min() >= 0.0
    g = gap0 + op(p) - delta
    assert np.all(g[p > 0] == pytest.approx(0.0, abs=1e-4 * delta))  # closed where loaded
    assert g[p == 0].min() > -1e-4 * delta  # no penetration elsewhere
    with pytest.raises(InputError, match="edge"):
        bem.rough_sphere_bem(None, (16, 16), dx, R, E, NU, [5.0])
