"""Linear elasticity: constants against the thesis, Hooke's law, isotropy, energy."""

import math

import numpy as np
import pytest

from fem_grains.solver.materials import J2Plastic, LinearElastic, von_mises
from mat_paths import ddot, hooke, random_rotations, to_matrix, to_rows

# Round-off bound for quantities built from a few products of O(1)-conditioned terms.
RTOL = 1e-13


def test_thesis_constants():
    # Ch. 3.3.1: E = 100 GPa, nu = 0.15 "corresponding to K = 47.6 GPa and G = 43.5 GPa"
    # (the thesis rounds to 3 figures, hence 5e-4 relative).
    m = LinearElastic(100e9, 0.15, 2650.0, name="grain")
    assert m.bulk == pytest.approx(47.6e9, rel=5e-4)
    assert m.mu == pytest.approx(43.5e9, rel=5e-4)
    # Exact relations between the constants (round-off only).
    assert m.lam + 2.0 * m.mu / 3.0 == pytest.approx(m.bulk, rel=RTOL)
    assert m.mu * (3 * m.lam + 2 * m.mu) / (m.lam + m.mu) == pytest.approx(m.E, rel=RTOL)
    assert m.lam / (2 * (m.lam + m.mu)) == pytest.approx(m.nu, rel=RTOL)
    assert m.wave_speed == pytest.approx(
        math.sqrt(m.E * (1 - m.nu) / ((1 + m.nu) * (1 - 2 * m.nu) * m.rho)), rel=RTOL
    )
    # an elastic material has no internal variables, a J2 one three named arrays (64 bytes a point)
    assert m.state_fields == () and m.new_state(5).nbytes == 0
    assert J2Plastic(63e9, 0.22, 2500.0, ([0.0], [1e8])).new_state(5).nbytes == 5 * 64


def test_hooke_and_uniaxial_stress_closed_form():
    m = LinearElastic(63e9, 0.22, 2500.0)
    # Uniaxial stress: eps = s/E (1, -nu, -nu) gives sigma = (s, 0, 0).
    s = 95e6
    eps = np.array([[s / m.E, -m.nu * s / m.E, -m.nu * s / m.E, 0, 0, 0]])
    sig = m.stress(eps)
    np.testing.assert_allclose(sig[0, 0], s, rtol=RTOL)
    # Lateral stresses cancel: lam tr + 2 mu eps_yy = 0 up to round-off of terms of size ~s.
    assert np.all(np.abs(sig[0, 1:]) <= RTOL * s)
    # Pure shear with tensor components: tau = 2 G eps_xy.
    eps = np.zeros((3, 6))
    eps[0, 3], eps[1, 4], eps[2, 5] = 1e-4, 2e-4, -3e-4
    sig = m.stress(eps)
    np.testing.assert_allclose(sig[:, 3:], 2 * m.mu * eps[:, 3:], rtol=RTOL)
    assert np.all(sig[:, :3] == 0.0)
    # Energy: 1/2 sigma:eps, and s^2/(2E) for uniaxial stress.
    rng = np.random.default_rng(1)
    eps = rng.standard_normal((50, 6)) * 1e-4
    w = m.strain_energy_density(eps)
    np.testing.assert_allclose(w, 0.5 * ddot(m.stress(eps), eps), rtol=1e-12)
    np.testing.assert_allclose(m.stress(eps), hooke(m, eps), rtol=1e-12, atol=1e-9)
    e1 = np.array([[s / m.E, -m.nu * s / m.E, -m.nu * s / m.E, 0, 0, 0]])
    np.testing.assert_allclose(m.strain_energy_density(e1), s**2 / (2 * m.E), rtol=1e-12)


def test_isotropy_and_out_argument():
    m = LinearElastic(100e9, 0.15, 2650.0)
    rng = np.random.default_rng(2)
    eps = rng.standard_normal((40, 6)) * 1e-4
    R = random_rotations(rng, 40)
    eps_rot = to_rows(R @ to_matrix(eps) @ R.transpose(0, 2, 1))
    out = np.empty_like(eps)
    res = m.stress(eps_rot, None, out=out)
    assert res is out
    sig_rot_ref = to_rows(R @ to_matrix(m.stress(eps)) @ R.transpose(0, 2, 1))
    # Stresses of ~1e7 Pa built from ~10 products: absolute round-off ~1e-8 * scale.
    np.testing.assert_allclose(res, sig_rot_ref, rtol=0, atol=1e-12 * np.abs(sig_rot_ref).max())
    np.testing.assert_allclose(von_mises(res), von_mises(m.stress(eps)), rtol=1e-12)


def test_elastic_state_is_empty():
    m = LinearElastic(100e9, 0.15, 2650.0)
    st = m.new_state(1000)
    assert st.n == 1000 and st.names == () and st.nbytes == 0  # n points, no arrays
    eps = np.full((5, 6), 1e-5)
    assert m.stress(eps, st).shape == (5, 6)
    assert m.strain_energy_density(eps, st).shape == (5,)
