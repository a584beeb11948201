"""The ``damage`` material (App. C): closed-form softening, crack band objectivity, bad input."""

import fem_grains  # noqa: F401
import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing.quality import p1_gradients
from fem_grains.solver.materials import DamageMaterial, material_from_mapping
from fem_grains.solver.materials.damage import internal_force_damage, longest_edges
from tests.conftest import box_arrays

E, NU, RHO, SC = 63e9, 0.3, 2500.0, 2000e6


def closed_form(strain, f0, G_f, l):
    """Uniaxial stress of the exponential crack-band law at |strain| (module docstring)."""
    r = E * np.abs(strain)
    A = 1.0 / (G_f * E / (l * f0 * f0) - 0.5)
    return np.where(r <= f0, r, f0 * np.exp(A * (1.0 - r / f0)))


#: Share of the elastic energy of the strain path [e, -nu e, -nu e] in the mechanism's part of the
#: strain split, psi0+ / (E e^2 / 2) = (lam (1 - 2 nu)^2 + 2 mu) / E: the lateral strains of the
#: other sign keep the rest (2 nu^2 / (1 + nu)), undamaged.
SHARE = (1 + 2 * NU) * (1 - NU) / (1 + NU)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_single_point_uniaxial_follows_the_closed_form_softening(sign):
    m = DamageMaterial(E, NU, RHO, SC, 9.0, erosion_limit=1.0, name="t")
    assert m.sigma_t == pytest.approx(200e6, rel=1e-14)  # Eq. C-3: 2000 / (1 + 9)
    f0, G = (m.sigma_t, m.fracture_energy) if sign > 0 else (m.sigma_c, m.crushing_energy)
    l = 1e-4
    st = m.new_state(1)
    # the strain path of uniaxial stress: sigma_bar stays uniaxial (the damage drivers), the
    # axial stress follows the closed form; the lateral strains (other sign) are not degraded by
    # this mechanism, so the lateral stress is -d 2 mu nu e (strain split, module docstring)
    e = sign * np.linspace(0.0, 60.0 * f0 / E, 6001)
    sig = np.array([m.stress(np.array([[x, -NU * x, -NU * x, 0, 0, 0]]), st, length=l)[0] for x in e])
    ref = sign * closed_form(e, f0, G, l)
    d_ref = 1.0 - np.divide(ref, E * e, out=np.ones_like(e), where=e != 0)
    lat = -d_ref * E * NU / (1 + NU) * e
    assert np.max(np.abs(sig[:, 0] - ref)) < 1e-9 * f0  # the law itself: round-off only
    assert np.max(np.abs(sig[:, 1:3] - lat[:, None])) < 1e-9 * f0
    assert np.max(np.abs(sig[:, 3:])) < 1e-9 * f0
    d_own, d_other = (st.d_t, st.d_c) if sign > 0 else (st.d_c, st.d_t)
    assert d_own[0] > 0.99 and d_other[0] == 0.0  # one mechanism only
    # dissipation -> SHARE x G_f / l: the area under the axial curve is G_f / l, of which the
    # split releases the share of its part (trapezoid in d; the tail beyond 60 f0/E is < 1e-9)
    assert st.w_damage[0] == pytest.approx(SHARE * G / l, rel=2e-3)


def _frozen(m, st):
    """A copy of the state whose damage cannot grow (thresholds infinite): psi and sigma at fixed d."""
    fr = st.copy()
    fr.r_t[:] = np.inf
    fr.r_c[:] = np.inf
    return fr


def test_stress_is_the_derivative_of_the_degraded_energy():
    """sigma = d psi / d eps at fixed damage (central differences), for the strain split at random
    mixed-sign strains and damage; the Lee-Fenves stress split fails this (no potential)."""
    rng = np.random.default_rng(3)
    for split, holds in (("strain", True), ("stress", False)):
        m = DamageMaterial(E, NU, RHO, SC, 9.0, erosion_limit=1.0, split=split, name="t")
        worst = 0.0
        for _ in range(20):
            st = m.new_state(1)
            st.d_t[:], st.d_c[:] = rng.uniform(0.1, 0.9, 2)
            eps = rng.normal(0.0, 2e-3, 6)
            sig = m.stress(eps[None], _frozen(m, st))[0]
            h = 1e-9
            num = np.empty(6)
            for k in range(6):
                dk = np.zeros(6)
                dk[k] = h
                up = m.strain_energy_density((eps + dk)[None], st)[0]
                dn = m.strain_energy_density((eps - dk)[None], st)[0]
                num[k] = (up - dn) / (2 * h) / (1.0 if k < 3 else 2.0)  # tensor shears: d/d eps_ij twice
            worst = max(worst, np.max(np.abs(num - sig)) / np.max(np.abs(sig)))
        # psi ~ 1e6 J/m^3, round-off 1e-16 psi / h ~ 0.1 Pa against stresses ~ 1e8 Pa: 1e-6 is
        # conditioning; the stress split's mismatch (d_c - d_t)(...) is O(0.1) of the stress
        assert (worst < 1e-6) if holds else (worst > 1e-2), (split, worst)


@pytest.mark.parametrize("legs", [[[0, -1, 0, 0, 0, 0], [1, -1, 0, 0, 0, 0]],   # compress y, then pull x
                                  [[1, 0, 0, 0, 0, 0], [1, -1, 0, 0, 0, 0]],    # pull x, then compress y
                                  [[1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 1]]])    # pull, then rotate axes
def test_ledger_closes_at_a_point_on_paths_that_change_direction(legs):
    """W = int sigma : d eps equals psi + w_damage where tension follows compression (or the
    reverse) on a damaged point (benchmarks/damage_energy_paths.py; the stress split missed
    +12 % / -41 % there)."""
    m = DamageMaterial(E, NU, RHO, SC, 49.0, fracture_energy=160.0, erosion_limit=1.0, name="t")
    st = m.new_state(1)
    ep = 6.0 * m.sigma_t / E
    wt = np.array([1, 1, 1, 2, 2, 2.0])
    work, s_prev, e_prev, start = 0.0, np.zeros(6), np.zeros(6), np.zeros(6)
    for leg in legs:
        end = np.asarray(leg, float) * ep
        for k in range(1, 401):
            e = start + (end - start) * k / 400
            s = m.stress(e[None], st, length=1e-4)[0]
            work += 0.5 * np.dot((s + s_prev) * wt, e - e_prev)
            s_prev, e_prev = s, e
        start = end
    assert st.d_t[0] > 0.5
    psi = m.strain_energy_density(e_prev[None], st)[0]
    # both W (trapezoid in eps) and w_damage (trapezoid in d) are second order: 400 steps a leg
    # leave ~1e-4 (5000 leave 1e-8, the benchmark); the stress split's error is 0.1 - 0.4
    assert abs(work - psi - st.w_damage[0]) < 1e-3 * work


def test_unloading_is_secant_and_compression_closes_the_crack():
    m = DamageMaterial(E, NU, RHO, SC, 9.0, name="t")
    st = m.new_state(1)
    x = 3.0 * m.sigma_t / E
    for t in np.linspace(0, 1, 200):
        m.stress(np.array([[t * x, -NU * t * x, -NU * t * x, 0, 0, 0]]), st, length=1e-4)
    d = st.d_t[0]
    assert 0 < d < 1
    half = m.stress(np.array([[0.5 * x, -NU * 0.5 * x, -NU * 0.5 * x, 0, 0, 0]]), st, length=1e-4)[0, 0]
    assert half == pytest.approx((1 - d) * E * 0.5 * x, rel=1e-12)  # secant unloading, no new damage
    comp = m.stress(np.array([[-x / 10, NU * x / 10, NU * x / 10, 0, 0, 0]]), st, length=1e-4)[0, 0]
    assert comp == pytest.approx(-E * x / 10, rel=1e-12)  # the crack closes: full compressive stiffness


@pytest.mark.parametrize("n", [2, 4, 8])
def test_crack_band_dissipates_G_f_per_area_whatever_the_element_size(n):
    """One layer of cells across a cube (Kuhn tetrahedra, x-extent h = size/n each) pulled in
    uniaxial tension to full damage dissipates G_f x size^2, for any n (the crack band)."""
    size = 1e-3
    m = DamageMaterial(E, NU, RHO, SC, 9.0, material_length=0.6e-3, erosion_limit=1.0, name="t")
    x, cells = box_arrays(n, size=size)
    cen = x[cells].mean(axis=1)
    layer = cells[cen[:, 0] < size / n].astype(np.int32)
    grads, vol = p1_gradients(x, layer)
    gv = np.ascontiguousarray(grads * vol[:, None, None])
    st = m.new_state(len(layer))
    sig = np.empty((len(layer), 6))
    f = np.zeros(x.size)
    # to where the law's remaining energy is exp(-25) of it but d < 1 in double precision (a
    # point at d = 1.0 would erode, with the undamaged lateral energy of the split)
    den = m.fracture_energy * E / (size / n * m.sigma_t ** 2) - 0.5
    for e in np.linspace(0.0, (1.0 + 25.0 * den) * m.sigma_t / E, 3001):
        u = np.column_stack([e * x[:, 0], -NU * e * x[:, 1], -NU * e * x[:, 2]]).ravel()
        _, w = internal_force_damage(layer, gv, 1.0 / vol, vol, *(st[k] for k in m.state_names), m.kernel_args,
                                     u, f, sig, False)
    np.testing.assert_allclose(st.l_t, size / n, rtol=1e-12)  # Oliver's width of a Kuhn tet along x
    assert w == pytest.approx(SHARE * m.fracture_energy * size * size, rel=3e-3)  # SHARE: see above
    assert np.all(st.d_c == 0.0)


def test_longest_edges_from_gradients():
    x, cells = box_arrays(2, size=1.0, seed=1)
    grads, vol = p1_gradients(x, cells)
    h = longest_edges(grads * vol[:, None, None], 1.0 / vol)
    ref = np.array([max(np.linalg.norm(x[c[i]] - x[c[j]]) for i in range(4) for j in range(i + 1, 4)) for c in cells])
    np.testing.assert_allclose(h, ref, rtol=1e-10)


def test_bad_inputs_are_refused_before_stepping():
    base = {"model": "damage", "E": "63GPa", "nu": 0.3, "rho": 2500, "sigma_c": "2000MPa", "chi": 9}
    assert isinstance(material_from_mapping(base, name="g"), DamageMaterial)
    for key, bad, msg in [("chi", 0, "chi"), ("chi", -3, "chi"), ("sigma_c", 0, "sigma_c"),
                          ("erosion_limit", 0.0, "erosion_limit"), ("erosion_limit", 1.5, "erosion_limit"),
                          ("fracture_energy", -1.0, "fracture energy"), ("split", "spectral", "split")]:
        with pytest.raises(InputError, match=msg):
            material_from_mapping({**base, key: bad}, name="g")
    with pytest.raises(InputError, match="unknown keys"):
        material_from_mapping({**base, "sigma_t": 1e6}, name="g")


def test_snap_back_mesh_is_refused_with_the_largest_admissible_size():
    from mpi4py import MPI
    from fem_grains.meshing import assembly
    from fem_grains.solver import build_model
    from fem_grains.solver.materials import group_cells

    x, cells = box_arrays(2, size=1e-3)
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, cells, np.ones(len(cells), np.int32))
    m = DamageMaterial(E, NU, RHO, SC, 9.0, fracture_energy=10.0, name="g")  # 2 E G / f^2 = 31.5 um
    model = build_model(mbm, {1: m})
    with pytest.raises(InputError, match=r"only up to 3.15e-05 m"):
        group_cells(model.materials, model.mat, model.cells, model.gv, 1.0 / model.vol, model.vol)
