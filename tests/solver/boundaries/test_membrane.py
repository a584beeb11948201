"""The membrane body (solver/boundaries/membrane.py): kernel consistency, objectivity, the
cylinder's volume, the stable step and bad input."""

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.solver.boundaries.membrane import Membrane, _membrane_forces


def _membrane(**kw):
    surf = cylinder_surface(5e-3, 6e-3, 1.5e-3)
    args = dict(thickness=0.3e-3, E=125e6, nu=0.49, rho=930.0)
    args.update(kw)
    return Membrane(surf, **args)


def _forces(mem, x, p=0.0):
    f = np.zeros_like(x)
    fp = np.zeros_like(x)
    e, vol, worst, _ = _membrane_forces(x, mem.tri, mem.grad, mem.a0t, mem.k_plane, mem.nu, p, mem.n_ref, mem.a0,
                                        f, fp)
    return f, e, vol


def test_mesh_is_outward_and_encloses_the_polygon_volume():
    s = cylinder_surface(5e-3, 6e-3, 1e-3)
    p = s.x[s.triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    radial = p.mean(axis=1) * np.array([1.0, 1.0, 0.0])
    assert np.all(np.einsum("ij,ij->i", n, radial) > 0)
    mem = Membrane(s, 0.3e-3, 125e6, 0.49)
    # every ring is a regular n-gon: the prism volume up to the staggered facets' O(h^2) sag
    v_poly = 0.5 * s.n_theta * s.radius ** 2 * math.sin(2 * math.pi / s.n_theta) * s.height
    assert mem.enclosed_volume() == pytest.approx(v_poly, rel=2e-3)
    assert mem.enclosed_volume() < math.pi * s.radius ** 2 * s.height


def test_forces_are_minus_the_energy_gradient():
    mem = _membrane()
    rng = np.random.default_rng(3)
    x = mem.x0 * (1.0 + 0.01 * rng.standard_normal(mem.x0.shape))
    f, e, _ = _forces(mem, x)
    i, c = 7, 1
    h = 1e-9
    xp, xm = x.copy(), x.copy()
    xp[i, c] += h
    xm[i, c] -= h
    de = (_forces(mem, xp)[1] - _forces(mem, xm)[1]) / (2 * h)
    # central difference of a smooth quartic energy: relative truncation ~ (h / strain scale)^2
    assert f[i, c] == pytest.approx(-de, rel=1e-5)


def test_rigid_rotation_is_stress_free_and_uniform_stretch_exact():
    mem = _membrane()
    a = 1.1  # a large rotation (63 degrees) about a tilted axis
    k = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    Q = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K
    f, e, _ = _forces(mem, mem.x0 @ Q.T + 1e-3)
    scale = mem.E * mem.thickness * mem.surface.element_size  # force of a unit strain on one edge
    assert np.abs(f).max() < 1e-9 * scale
    assert e < 1e-12 * mem.E * mem.a0t.sum()
    # a uniform axial stretch lam: E_zz = lam + lam^2/2 in every triangle whose edges lie in
    # planes through the axis or on rings -> energy = V t k E_zz^2 / 2 up to the facets' tilt
    lam = 0.01
    x = mem.x0.copy()
    x[:, 2] *= 1 + lam
    ezz = lam + 0.5 * lam ** 2
    _, e, _ = _forces(mem, x)
    assert e == pytest.approx(0.5 * mem.k_plane * ezz ** 2 * mem.a0t.sum(), rel=2e-2)


def test_pressure_force_follows_the_deformed_area():
    mem = _membrane()
    x = mem.x0 * np.array([1.2, 1.2, 1.0])
    f, _, vol = _forces(mem, x, p=1e5)
    f0, _, _ = _forces(mem, x, p=0.0)
    fp = f - f0
    # total radial pressure force on the deformed surface: p times its lateral area, inward
    r_hat = x * np.array([1, 1, 0]) / np.hypot(x[:, 0], x[:, 1])[:, None]
    lateral = 1e5 * vol * 2 / (1.2 * mem.surface.radius)  # p * (2 V / r) = p * lateral area of a prism
    assert -np.sum(fp * r_hat) == pytest.approx(lateral, rel=1e-2)
    assert abs(fp.sum(axis=0)).max() < 1e-9 * lateral


def test_stable_step_against_the_plate_wave_bound():
    mem = _membrane()
    dt = mem.stable_time_step()
    c = math.sqrt(mem.E / (mem.rho * (1 - mem.nu ** 2)))
    h = mem.surface.element_size
    # a lumped CST: omega_max between the 1D bound 2 c / h and a few times it
    assert 0.2 * h / c < dt < h / c
    # springs on the nodes can only shorten it
    assert mem.stable_time_step(np.full(mem.n, 1e6)) < dt


@pytest.mark.parametrize("kw, word", [({"thickness": 0.0}, "thickness"), ({"thickness": -1e-3}, "thickness"),
                                      ({"nu": 0.5}, "nu"), ({"nu": 0.6}, "nu"), ({"E": 0.0}, "E"),
                                      ({"rho": -1.0}, "rho"), ({"ends": "glued"}, "ends")])
def test_bad_membrane_input(kw, word):
    with pytest.raises(InputError, match=word):
        _membrane(**kw)


def test_bad_surface_input():
    with pytest.raises(InputError, match="element size"):
        cylinder_surface(1e-3, 1e-3, 2e-3)
    with pytest.raises(InputError, match="radius"):
        cylinder_surface(0.0, 1e-3, 1e-4)


def _forces_wrinkling(mem, x):
    f = np.zeros_like(x)
    fp = np.zeros_like(x)
    e = _membrane_forces(x, mem.tri, mem.grad, mem.a0t, mem.k_plane, mem.nu, 0.0, mem.n_ref, mem.a0, f, fp, True)[0]
    return f, e


def test_wrinkling_membrane_carries_no_compression_and_stays_conservative():
    mem = _membrane(wrinkling=True)
    # a radial shrink by 1 %: hoop compression; the plain membrane resists it, the wrinkling one
    # does not (both principal strains <= 0 in every triangle: no energy, no force)
    x = mem.x0 * np.array([0.99, 0.99, 1.0])
    f_plain, e_plain, _ = _forces(mem, x)
    f_w, e_w = _forces_wrinkling(mem, x)
    assert e_plain > 0 and np.abs(f_plain).max() > 0
    assert e_w == 0.0 and np.abs(f_w).max() == 0.0
    # pure tension (uniform 1 % stretch in every direction): the same as the plain law
    x = mem.x0 * 1.01
    f_plain, e_plain, _ = _forces(mem, x)
    f_w, e_w = _forces_wrinkling(mem, x)
    assert e_w == pytest.approx(e_plain, rel=1e-12)
    assert np.allclose(f_w, f_plain, rtol=1e-10, atol=1e-12 * np.abs(f_plain).max())
    # mixed state (axial stretch, hoop shrink, noise): forces are minus the energy gradient
    rng = np.random.default_rng(5)
    x = mem.x0 * np.array([0.995, 0.995, 1.01]) + 2e-6 * rng.standard_normal(mem.x0.shape)
    f, _ = _forces_wrinkling(mem, x)
    h = 1e-9
    for i, c in ((7, 0), (12, 2), (20, 1)):
        xp, xm = x.copy(), x.copy()
        xp[i, c] += h
        xm[i, c] -= h
        de = (_forces_wrinkling(mem, xp)[1] - _forces_wrinkling(mem, xm)[1]) / (2 * h)
        # C^1 energy, central difference: truncation ~ (h / strain scale)^2, far below 1e-4
        assert f[i, c] == pytest.approx(-de, rel=1e-4, abs=1e-9 * np.abs(f).max())


def test_force_moments_split_the_pressure():
    """MembraneInteraction.force_moments: the follower pressure's Love moment is -p V in xx and
    yy (divergence theorem over the closed surface), and pressure + internal + rim + contact is
    the moment of the free nodes' unbalanced forces (the rim reaction is -f at the driven dofs)."""
    from fem_grains.solver.boundaries.membrane import MembraneInteraction

    mem = _membrane()
    rng = np.random.default_rng(3)
    mem.u[:] = 1e-5 * rng.standard_normal(mem.u.shape)  # a stretched, distorted state
    mem.u[mem.bottom] = 0.0
    mem.u[mem.top] = 2e-5
    p = 1e5
    mem.compute_forces(p)
    mi = MembraneInteraction(mem, lambda t: p, contact=False)
    mi.grain_nodes = np.zeros(0, np.int64)
    mi._fc = np.zeros((mem.n, 3))
    m = mi.force_moments()
    v = mem.volume
    assert m["pressure"][0, 0] == pytest.approx(-p * v, rel=1e-9)
    assert m["pressure"][1, 1] == pytest.approx(-p * v, rel=1e-9)
    x = mem.x0 + mem.u
    free = mem.free.reshape(-1, 3).astype(float)
    expected = np.einsum("ki,kj->ij", mem.f * free, x)
    total = m["pressure"] + m["internal"] + m["rim"] + m["contact"]
    scale = np.abs(m["internal"]).max()
    assert scale > 0 and np.abs(m["rim"]).max() > 1e-3 * scale
    assert np.allclose(total, expected, atol=1e-9 * scale)


def test_end_areas_close_the_pressure_moment():
    """Membrane.end_areas: the polygons inside the rims are the platen discs that close the
    membrane's surface, so the follower pressure's zz moment is -p (V - z_t A_t + z_b A_b)
    (divergence theorem; the rims moved radially and axially, the wall distorted)."""
    from fem_grains.solver.boundaries.membrane import MembraneInteraction

    mem = _membrane(ends="sliding")
    rng = np.random.default_rng(5)
    mem.u[:] = 2e-5 * rng.standard_normal(mem.u.shape)
    x0 = mem.x0
    for ring, dz, shrink in ((mem.bottom, 1e-5, 0.03), (mem.top, -4e-5, 0.08)):
        mem.u[ring, :2] = -shrink * x0[ring, :2] + 1e-6 * rng.standard_normal((len(ring), 2))
        mem.u[ring, 2] = dz
    a_b, a_t = mem.end_areas()
    r_t = np.hypot(*(x0[mem.top, :2] + mem.u[mem.top, :2]).T)
    # a polygon inside the ring of its vertices: smaller than the circle through the largest
    assert 0 < a_t < math.pi * r_t.max() ** 2 and a_t < a_b
    p = 1e5
    mem.compute_forces(p)
    mi = MembraneInteraction(mem, lambda t: p, contact=False)
    mi.grain_nodes = np.zeros(0, np.int64)
    mi._fc = np.zeros((mem.n, 3))
    z_b, z_t = mem.x[mem.bottom[0], 2], mem.x[mem.top[0], 2]
    expected = -p * (mem.volume - z_t * a_t + z_b * a_b)
    assert mi.force_moments()["pressure"][2, 2] == pytest.approx(expected, rel=1e-9)
