"""Thermal eigenstrain alpha dT I through the materials protocol: a free body heated uniformly
expands by alpha dT without stress, a confined one takes -3 K alpha dT (elastic and J2 alike),
and models that do not declare the pressure shift exact are refused."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import Symmetry, smooth_ramp
from fem_grains.solver.materials import J2Plastic, LinearElastic, material_from_mapping
from fem_grains.solver.materials.thermal import (
    TemperatureHistory,
    ThermalStrain,
    cyclic_temperature,
    thermal_pressure_exact,
)
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L, E, NU, RHO, ALPHA, DT = 1e-3, 63e9, 0.22, 2500.0, 9e-6, 60.0
K = E / (3 * (1 - 2 * NU))


def _model(material, n=3, seed=2):
    x, c = box_arrays(n, size=L, seed=seed)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    return build_model(mbm, {1: material})


def _heating(t_ramp):
    ramp = smooth_ramp((1, 0, 0), DT, t_ramp)
    return lambda t: float(ramp(t)[0])


def test_free_body_expands_by_alpha_dT_without_stress():
    """An unsupported jittered cube heated by 60 K along a smoothstep over 40 transit times and
    held (damped) for 20 more: every cell's strain is alpha dT I and its stress (with the
    eigenstress) vanishes, within the residual dynamics (~ (T_1 / T)^2 ~ 1e-4 after the damped
    hold; 1e-3 of alpha dT and of 3 K alpha dT); the true elastic energy E_U + stored is ~0 and
    the ledger closes."""
    model = _model(LinearElastic(E, NU, RHO, thermal_expansion=ALPHA))
    transit = L / model.materials[0].wave_speed
    th = ThermalStrain(model, _heating(40 * transit))
    s = ExplicitSolver(model, [th], settings=Settings(damping=0.5 / transit))
    s.run(60 * transit, n_records=20, progress=False)
    eps = np.concatenate([g.strain(s.u.array) for g in s._groups])
    target = ALPHA * DT
    assert np.max(np.abs(eps[:, :3] - target)) < 1e-3 * target
    assert np.max(np.abs(eps[:, 3:])) < 1e-3 * target
    sigma = s.cell_stress()
    assert np.max(np.abs(sigma)) < 1e-3 * 3 * K * ALPHA * DT
    en = s.energies
    vol = MPI.COMM_WORLD.allreduce(float(model.vol.sum()))
    free_energy = 4.5 * K * ALPHA**2 * DT**2 * vol  # E_U of the total strain alpha dT I
    assert en.internal == pytest.approx(free_energy, rel=2e-3)
    assert abs(en.internal + MPI.COMM_WORLD.allreduce(th.stored)) < 1e-5 * free_energy
    assert abs(en.residual()) < 1e-3 * free_energy
    assert s.history.array("thermal_dT")[-1] == pytest.approx(DT, rel=1e-12)


@pytest.mark.parametrize("material", [
    LinearElastic(E, NU, RHO, thermal_expansion=ALPHA),
    # yield far below the thermal pressure 3 K alpha dT = 62 MPa: a pressure never yields in J2
    J2Plastic(E, NU, RHO, ([0.0], [10e6]), thermal_expansion=ALPHA),
], ids=["elastic", "j2"])
def test_confined_body_takes_minus_3K_alpha_dT(material):
    """Normal displacement held on all six faces: u stays 0 (the nodal forces of a uniform
    pressure are normal to the faces and balance inside), so the stress is -3 K alpha dT I to
    round-off, for the J2 body too (no plastic strain: the eigenstrain is volumetric)."""
    model = _model(material)
    transit = L / material.wave_speed
    sym = [Symmetry(a, v) for a in range(3) for v in (0.0, L)]
    th = ThermalStrain(model, _heating(5 * transit))
    s = ExplicitSolver(model, [th], sym, Settings())
    s.run(6 * transit, n_records=5, progress=False)
    p = 3 * K * ALPHA * DT
    sigma = s.cell_stress()
    assert np.max(np.abs(s.u.array)) < 1e-9 * ALPHA * DT * L
    assert np.max(np.abs(sigma[:, :3] + p)) < 1e-9 * p
    assert np.max(np.abs(sigma[:, 3:])) < 1e-9 * p
    for _, st in s.material_states():
        assert np.all(st.alpha == 0.0)
    # stored = 9/2 K alpha^2 dT^2 V (the true elastic energy of the blocked expansion), made by the heating
    vol = MPI.COMM_WORLD.allreduce(float(model.vol.sum()))
    assert MPI.COMM_WORLD.allreduce(th.work) == pytest.approx(4.5 * K * (ALPHA * DT) ** 2 * vol, rel=1e-9)
    assert abs(s.energies.residual()) < 1e-9 * s.energies.external


def test_models_that_do_not_declare_the_shift_are_refused():
    class Softening(LinearElastic):
        """A subclass that could change the volumetric law: it inherits nothing of the declaration."""

    assert thermal_pressure_exact(LinearElastic(E, NU, RHO))
    assert thermal_pressure_exact(J2Plastic(E, NU, RHO, ([0.0], [10e6])))
    assert not thermal_pressure_exact(Softening(E, NU, RHO))
    model = _model(Softening(E, NU, RHO, name="grain", thermal_expansion=ALPHA), n=1)
    with pytest.raises(InputError, match=r"material 'grain' \(Softening\) does not declare"):
        ThermalStrain(model, 10.0)
    with pytest.raises(InputError, match="no material has a thermal_expansion"):
        ThermalStrain(_model(LinearElastic(E, NU, RHO), n=1), 10.0)


def test_scene_tables_and_bad_inputs():
    m = material_from_mapping({"model": "j2", "E": "63GPa", "nu": 0.22, "rho": 2500, "yield_stress": "100MPa",
                               "thermal_expansion": 9e-6})
    assert m.thermal_expansion == 9e-6 and m.bulk == pytest.approx(K, rel=1e-12)
    assert material_from_mapping(m.to_dict()).thermal_expansion == 9e-6
    with pytest.raises(InputError, match="thermal_expansion"):
        LinearElastic(E, NU, RHO, thermal_expansion=float("nan"))
    with pytest.raises(InputError, match="NaN"):
        TemperatureHistory([0.0, 1.0], [0.0, float("nan")])
    with pytest.raises(InputError, match="increase strictly"):
        TemperatureHistory([0.0, 1.0, 1.0], [0.0, 1.0, 2.0])
    h = cyclic_temperature(2, 60.0, 4.0)
    assert [h(t) for t in (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 8.0)] == [0.0, 30.0, 60.0, 60.0, 0.0, 0.0, 60.0, 0.0]
    assert h.max_rate() == pytest.approx(60.0)
    # 60 K/s on a 1 mm glass sample: alpha dT/dt size / c = 1e-10 -- fine; 1e-12 is asked
    with pytest.raises(InputError, match=r"use a rate of at most .* K/s"):
        h.check_quasi_static(ALPHA, L, 5000.0, 1e-12)
    h.check_quasi_static(ALPHA, L, 5000.0, 1e-9)
