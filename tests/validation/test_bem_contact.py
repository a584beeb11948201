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


def _contact_by_bounded_qp(op, gap0, load, dx):
    """An independent solver of the same complementarity problem: at a fixed approach delta the
    pressures minimise 1/2 p.C p + (gap0 - delta).p over p >= 0 (scipy's L-BFGS-B, a
    quasi-Newton bound-constrained method, no conjugate gradients); the approach is then found by
    Brent's method on the load."""
    from scipy.optimize import brentq, minimize

    scale = load / (dx * dx * gap0.size)  # a mean pressure, so the unknowns are O(1)

    def solve(delta):
        def energy(q):  # 1/2 p.(C p) + (gap0 - delta).p with p = scale q, and its gradient
            u = op(q.reshape(gap0.shape) * scale).ravel()
            c = (gap0 - delta).ravel()
            return (0.5 * float(q @ u) + float(q @ c)) * scale, (u + c) * scale

        res = minimize(energy, np.zeros(gap0.size), jac=True, method="L-BFGS-B", bounds=[(0, None)] * gap0.size,
                       options={"maxiter": 20000, "ftol": 1e-15, "gtol": 1e-14})
        return res.x.reshape(gap0.shape) * scale

    d_hi = float(gap0.max())
    delta = brentq(lambda d: float(solve(d).sum()) * dx * dx - load, 0.0, d_hi, xtol=1e-6 * d_hi)
    return solve(delta), delta


def test_rough_contact_against_an_independent_solver():
    """Polonsky-Keer (the solver the FE and BEM share) against L-BFGS-B + Brent on a rough
    sphere: the same contact set and approach (measured: 109 cells both, approach and pressures
    equal to 5e-8; the bounds leave a margin for L-BFGS-B's stopping test, gtol 1e-14 on O(1)
    unknowns, on another CPU)."""
    from fem_grains.imaging.surface import self_affine_surface

    n, dx = 32, 1e-6
    op = bem.half_space_operator((n, n), dx, E_STAR)
    hm = self_affine_surface(n, dx, 0.8, 0.15e-6, rolloff_wavelength=16e-6, short_wavelength=4e-6, seed=3)
    x = (np.arange(n) - 0.5 * (n - 1)) * dx
    surf = -(x[:, None] ** 2 + x[None, :] ** 2) / (2 * R) + hm.heights
    gap0 = surf.max() - surf
    load = 0.3
    p_pk, d_pk, _ = bem.solve_flat_contact(op, gap0, load, dx * dx, tol=1e-12)
    p_qp, d_qp = _contact_by_bounded_qp(op, gap0, load, dx)
    small = 1e-6 * p_pk.max()  # the quasi-Newton iterate leaves round-off-sized pressures
    n_pk, n_qp = np.count_nonzero(p_pk > 0), np.count_nonzero(p_qp > small)
    assert n_pk > 30  # a patchy contact of many cells, not a trivial one
    assert abs(n_pk - n_qp) <= 1, (n_pk, n_qp)
    assert d_qp == pytest.approx(d_pk, rel=1e-5)
    assert np.sum(np.abs(p_pk - p_qp)) * dx * dx < 1e-4 * load
    print(f"cells in contact: PK {n_pk}, L-BFGS-B {n_qp}; approach {d_pk:.6e} / {d_qp:.6e} m; "
          f"L1 pressure difference {np.sum(np.abs(p_pk - p_qp)) * dx * dx / load:.2e} of the load")
