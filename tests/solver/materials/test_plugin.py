"""A material defined here, registered, and run through the explicit solver: adding a model
needs no edit anywhere else (issue 12, item 1).

The toy is a bimodular isotropic hyperelastic law, stiffer in compression: with the volumetric
strain ``tr = tr(eps)`` and the deviator ``e = dev(eps)``,

    W = 1/2 K(tr) tr^2 + G e:e,   sigma = K(tr) tr I + 2 G e,   K = K_c if tr < 0 else K_t,

continuous in stress at tr = 0, so conservative. Its per-point state holds the most negative
volumetric strain seen (``tr_min``) and the strain at that moment (``eps_peak``, a (6,) row):
two named arrays of different per-point shapes. In uniaxial stress the axial modulus is
``E(K) = 9 K G / (3 K + G)``, so a bar compressed by ``delta`` over its length ``L`` reacts with
``F = E(K_c) A delta / L`` (the closed form the test checks).
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI
from numba import njit

from fem_grains.errors import InputError, check_positive
from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import PrescribedMotion, Symmetry, smooth_ramp
from fem_grains.solver.kernels import cell_strain, subtract_divergence, volume_strain
from fem_grains.solver.materials import (
    Material,
    StateField,
    check_spec_keys,
    material_from_mapping,
    material_label,
    register_material,
    registered_materials,
)
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L, DELTA = 1e-3, 1e-6
K_C, K_T, G, RHO = 80e9, 20e9, 30e9, 2500.0  # compression four times stiffer in bulk


@njit(cache=False, nogil=True)
def _bimodular_force(cells, gv, inv_vol, vol, tr_min, eps_peak, k_c, k_t, g, u, f):  # pragma: no cover
    """f -= int sigma . grad N dV of the toy law; returns (strain energy, 0.0) and updates the state."""
    energy = 0.0
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = volume_strain(cells, gv, c, u)
        s = inv_vol[c]
        x0, x1, x2 = e00 * s, e11 * s, e22 * s
        x3, x4, x5 = 0.5 * g12 * s, 0.5 * g02 * s, 0.5 * g01 * s
        tr = x0 + x1 + x2
        k = k_c if tr < 0.0 else k_t
        m = tr / 3.0
        d0, d1, d2 = x0 - m, x1 - m, x2 - m
        p = k * tr
        energy += vol[c] * (0.5 * k * tr * tr + g * (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (x3 * x3 + x4 * x4 + x5 * x5)))
        if tr < tr_min[c]:
            tr_min[c] = tr
            eps_peak[c, 0], eps_peak[c, 1], eps_peak[c, 2] = x0, x1, x2
            eps_peak[c, 3], eps_peak[c, 4], eps_peak[c, 5] = x3, x4, x5
        subtract_divergence(cells, gv, c, p + 2.0 * g * d0, p + 2.0 * g * d1, p + 2.0 * g * d2,
                            2.0 * g * x3, 2.0 * g * x4, 2.0 * g * x5, f)
    return energy, 0.0


class Bimodular(Material):
    """The toy law of the module docstring (K_c, K_t, G in Pa, rho in kg/m^3)."""

    model_name = "toy"
    state_fields = (StateField("tr_min", ()), StateField("eps_peak", (6,)))

    def __init__(self, K_c, K_t, G, rho, name=""):
        self.name = name
        where = material_label(name)
        self.K_c, self.K_t = check_positive(K_c, "K_c (Pa)", where), check_positive(K_t, "K_t (Pa)", where)
        self.G, self._rho = check_positive(G, "G (Pa)", where), check_positive(rho, "rho (kg/m^3)", where)

    @classmethod
    def from_mapping(cls, spec, name=""):
        check_spec_keys(spec, cls.model_name, name, required=("K_c", "K_t", "G", "rho"))
        return cls(name=name, **spec)

    # initial moduli of the stiffer branch: they bound the stable step
    @property
    def rho(self):
        return self._rho

    @property
    def _K(self):
        return max(self.K_c, self.K_t)

    @property
    def E(self):
        return 9.0 * self._K * self.G / (3.0 * self._K + self.G)

    @property
    def nu(self):
        return (3.0 * self._K - 2.0 * self.G) / (2.0 * (3.0 * self._K + self.G))

    @property
    def lam(self):
        return self._K - 2.0 * self.G / 3.0

    @property
    def mu(self):
        return self.G

    def internal_force(self, group, u, f):
        st = group.state
        return _bimodular_force(group.cells, group.gv, group.inv_vol, group.vol, st.tr_min, st.eps_peak,
                                self.K_c, self.K_t, self.G, u, f)

    def stress(self, eps, state=None, out=None):
        tr = eps[:, :3].sum(axis=1)
        k = np.where(tr < 0.0, self.K_c, self.K_t)
        sig = 2.0 * self.G * eps if out is None else np.multiply(2.0 * self.G, eps, out=out)
        sig[:, :3] += ((k - 2.0 * self.G / 3.0) * tr)[:, None]
        return sig

    def strain_energy_density(self, eps, state=None):
        tr = eps[:, :3].sum(axis=1)
        d = eps.copy()
        d[:, :3] -= tr[:, None] / 3.0
        k = np.where(tr < 0.0, self.K_c, self.K_t)
        return 0.5 * k * tr**2 + self.G * ((d[:, :3] ** 2).sum(axis=1) + 2.0 * (d[:, 3:] ** 2).sum(axis=1))

    def to_dict(self):
        return {"model": self.model_name, "K_c": self.K_c, "K_t": self.K_t, "G": self.G, "rho": self._rho}


register_material("toy", Bimodular.from_mapping)


def uniaxial_modulus(K):
    return 9.0 * K * G / (3.0 * K + G)


def make_solver():
    """Symmetry planes x = y = z = 0 and a prescribed u_z = -delta on z = L: a homogeneous
    uniaxial compression, which P1 tetrahedra represent exactly (patch test), ramped smoothly over
    60 transit times so that the dynamic error is of order (T_1/T)^2 < 1e-3."""
    x, c = box_arrays(4, size=L, seed=5)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    mat = material_from_mapping({"model": "toy", "K_c": K_C, "K_t": K_T, "G": G, "rho": RHO}, name="bar")
    model = build_model(mbm, {1: mat})
    t_load = 60 * L / mat.wave_speed
    push = PrescribedMotion("top", lambda x0: x0[:, 2] > L * (1 - 1e-9), smooth_ramp((0, 0, -1), DELTA, t_load),
                            components=(2,))
    return ExplicitSolver(model, [push], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings()), 1.2 * t_load


def test_registry_finds_the_toy_and_names_the_known_models():
    assert "toy" in registered_materials()
    m = material_from_mapping({"model": "TOY", "K_c": "80e9", "K_t": 2e10, "G": 3e10, "rho": 2500}, name="b")
    assert isinstance(m, Bimodular) and m.to_dict() == {"model": "toy", "K_c": 8e10, "K_t": 2e10, "G": 3e10,
                                                         "rho": 2500.0}
    with pytest.raises(InputError, match=r"unknown material model 'tyo' \(did you mean 'toy'\?\).*elastic, j2.*toy"):
        material_from_mapping({"model": "tyo", "K_c": 1e9}, name="b")
    with pytest.raises(InputError, match="material 'b': missing G"):
        material_from_mapping({"model": "toy", "K_c": 1e9, "K_t": 1e9, "rho": 1.0}, name="b")
    with pytest.raises(InputError, match="material 'b': K_t"):
        material_from_mapping({"model": "toy", "K_c": 1e9, "K_t": -1.0, "G": 1e9, "rho": 1.0}, name="b")
    with pytest.raises(InputError, match="already registered"):
        register_material("toy", lambda spec, name: None)


_REF = {}


def reference():
    if "s" not in _REF:
        s, t_end = make_solver()
        s.run(t_end, progress=False)
        _REF["s"] = s
    return _REF["s"]


def test_compressed_bar_reacts_with_the_compressive_modulus():
    s = reference()
    h = s.history
    f_expect = uniaxial_modulus(K_C) * L * L * DELTA / L  # tension would give E(K_t), 0.52 of it
    assert h.array("top_disp_z")[-1] == pytest.approx(-DELTA, rel=1e-12)
    assert h.array("top_reaction_z")[-1] == pytest.approx(-f_expect, rel=5e-3)  # the support pushes: -z
    # Eq. 3-6: the strain energy is 1/2 F delta, and the support's work closes the balance
    assert s.energies.internal == pytest.approx(0.5 * f_expect * DELTA, rel=5e-3)
    assert s.energies.plastic == 0.0
    assert abs(s.energies.residual()) < 1e-3 * s.energies.external
    # the state: the most negative volumetric strain seen is at or below the current one in every
    # cell (to the round-off of two evaluations of a sum of 12 products, one fast-math), and the current one is the uniaxial
    # -(1 - 2 nu_c) delta / L; ringing during the ramp overshoots it by well under 1 % (0.35 %
    # seen), against the 1 - 2 nu_t = 0.56 of a law that took the tensile branch
    (index, st), = s.material_states()
    assert len(index) == len(s.model.cells) and st.names == ("tr_min", "eps_peak")
    m = s.model
    eps = np.empty((len(m.cells), 6))
    cell_strain(m.cells, m.gv, 1.0 / m.vol, s.u.array, eps)
    tr_now = eps[:, :3].sum(axis=1)
    nu_c = (3 * K_C - 2 * G) / (2 * (3 * K_C + G))
    tr_expect = -(1 - 2 * nu_c) * DELTA / L
    assert np.allclose(tr_now, tr_expect, rtol=5e-3)
    assert np.all(st.tr_min <= tr_now + 1e-13 * abs(tr_expect)) and np.all(st.tr_min >= 1.01 * tr_expect)
    assert np.allclose(st.eps_peak[:, :3].sum(axis=1), st.tr_min, rtol=1e-12)
    # the output stress is the toy's law at the current strain, and its state is left alone
    before = st.tr_min.copy()
    sigma = s.cell_stress()
    assert np.allclose(sigma[:, 2], -uniaxial_modulus(K_C) * DELTA / L, rtol=5e-3)
    assert np.array_equal(st.tr_min, before)


def test_state_round_trips_through_a_checkpoint(tmp_path):
    """Stopped part way and resumed from the checkpoint, the run ends bitwise as the
    uninterrupted one: the toy's state was written and restored by code that does not know it."""
    ref = reference()
    path = tmp_path / "toy.h5"
    first, t_end = make_solver()
    first.run(t_end, progress=False, checkpoint=path, max_steps=ref.step_count // 2)
    assert first.stopped_early
    resumed, _ = make_solver()
    resumed.load_checkpoint(path)
    (_, st_mid), = resumed.material_states()
    (_, st_first), = first.material_states()
    for k in st_first.names:
        assert np.array_equal(st_mid[k], st_first[k]), k
    resumed.run(t_end, progress=False)
    assert resumed.step_count == ref.step_count
    assert np.array_equal(resumed.u.array, ref.u.array)
    (_, a), = resumed.material_states()
    (_, b), = ref.material_states()
    for k in a.names:
        assert np.array_equal(a[k], b[k]), k
    # a state of the wrong size is refused with the body named
    mat = resumed.model.materials[0]
    with pytest.raises(InputError, match="material 'bar' checkpoint: inconsistent shapes"):
        mat.state_from_dict(a.to_dict(), a.n + 1)


def test_cells_are_grouped_by_kernel():
    """Elastic bodies of different constants share one kernel call (per-cell tables); a J2 body
    and the toy each get their own group, with their own state; stateless groups come first."""
    from fem_grains.solver.materials import J2Plastic, LinearElastic, group_cells

    soft, stiff = LinearElastic(10e9, 0.2, 2500.0), LinearElastic(60e9, 0.3, 2500.0)
    j2 = J2Plastic(60e9, 0.3, 2500.0, ([0.0], [1e8]))
    toy = Bimodular(K_C, K_T, G, RHO)
    mats = [j2, soft, toy, stiff]
    mat = np.array([1, 0, 3, 3, 2, 1, 0], dtype=np.int32)
    n = len(mat)
    cells = np.arange(4 * n, dtype=np.int32).reshape(n, 4)
    gv, vol = np.ones((n, 4, 3)), np.arange(1.0, n + 1.0)
    groups = group_cells(mats, mat, cells, gv, 1.0 / vol, vol)
    assert [g.members for g in groups] == [(soft, stiff), (j2,), (toy,)]
    el, pl, ty = groups
    assert el.index.tolist() == [0, 2, 3, 5] and el.member.tolist() == [0, 1, 1, 0]
    assert np.array_equal(el.cells, cells[[0, 2, 3, 5]]) and np.array_equal(el.vol, vol[[0, 2, 3, 5]])
    lam_tab, mu_tab = el.params
    assert lam_tab.tolist() == [soft.lam, stiff.lam] and mu_tab.tolist() == [soft.mu, stiff.mu]
    assert pl.index.tolist() == [1, 6] and pl.state.names == ("eps_p", "alpha", "w_plastic") and pl.state.n == 2
    assert ty.index.tolist() == [4] and ty.state.eps_peak.shape == (1, 6) and el.state.names == ()
    # one material covering every cell: the model's own arrays, no copies
    (only,) = group_cells([soft], np.zeros(n, np.int32), cells, gv, 1.0 / vol, vol)
    assert only.cells is cells and only.gv is gv
