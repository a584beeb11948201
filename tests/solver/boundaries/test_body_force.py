"""Gravity as a BodyForce: a free fall is exact to round-off with the central-difference update,
a grain at rest on a platen presses on it with its weight, and the work closes the energy ledger."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import BodyForce, RigidPlane
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L, E, NU, RHO, G = 1e-3, 1e8, 0.25, 2500.0, np.array([0.0, 0.0, -9.81])


def _block(n=2, seed=4):
    x, c = box_arrays(n, size=L, seed=seed)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    return build_model(mbm, {1: LinearElastic(E, NU, RHO)})


def test_free_fall_is_exact_to_round_off():
    """Every node falls by g dt^2 n (n + 1) / 2 after n steps (the central-difference trajectory
    with v(-dt/2) = 0): the internal forces of a rigid translation are zero, so the only error is
    round-off, ~n eps relative; the work of gravity equals the kinetic energy (at the half step
    the ledger's kinetic energy is 1/2 M v^{n-1/2}^2, so the balance residual is the work of the
    last half step, W_n - W_{n-1/2}: checked against its closed form)."""
    model = _block()
    s = ExplicitSolver(model, [BodyForce("gravity", G)], settings=Settings(dt=1e-7))
    n = 400
    h = s.run(n * 1e-7, n_records=4, progress=False)
    assert s.step_count == n
    uz = s.u.array.reshape(-1, 3)[: model.n_owned]
    expect = G[2] * 1e-14 * n * (n + 1) / 2
    assert np.max(np.abs(uz[:, 2] - expect)) <= 1e-11 * abs(expect)
    assert np.max(np.abs(uz[:, :2])) <= 1e-11 * abs(expect)  # round-off of sum_a gv_a = 0
    mass = MPI.COMM_WORLD.allreduce(float(model.mass[0:3 * model.n_owned:3].sum()))
    assert mass == pytest.approx(RHO * L**3, rel=1e-12)
    assert h.array("gravity_work")[-1] == pytest.approx(mass * G[2] * expect, rel=1e-11)
    assert h.array("gravity_weight_z")[-1] == pytest.approx(mass * G[2], rel=1e-12)
    # E_K at the half step n - 1/2: 1/2 M (g dt n)^2; W = M g^2 dt^2 n (n+1)/2; difference M g^2 dt^2 n / 2
    gap = mass * G[2] ** 2 * 1e-14 * n / 2
    assert s.energies.residual() == pytest.approx(-gap, rel=1e-9)


def test_grain_at_rest_on_a_platen_presses_with_its_weight():
    """A block on a fixed frictionless platen under gravity, with mass-proportional damping near
    the critical value of its bouncing mode: once the motion has died (E_K ~ 1e-30 of the work),
    the platen reaction equals M g to round-off (the internal forces of a body sum to zero
    exactly, so the reaction balances the weight and the inertia of what is still moving), and
    the energy ledger closes with the damping."""
    model = _block()
    wave = model.materials[0].wave_speed
    # bouncing mode on the penalty springs ~ c / L: damping of that order kills every mode
    alpha = 2.0 * wave / L
    plate = RigidPlane("base", [0, 0, 0], [0, 0, 1])
    s = ExplicitSolver(model, [BodyForce("gravity", G), plate], settings=Settings(damping=alpha))
    s.prepare()
    mass = MPI.COMM_WORLD.allreduce(float(model.mass[0:3 * model.n_owned:3].sum()))
    t_end = 150 * L / wave
    h = s.run(t_end, n_records=50, progress=False)
    force = h.array("base_force")
    assert force[-1] == pytest.approx(mass * abs(G[2]), rel=1e-10)
    assert h.array("kinetic")[-1] < 1e-20 * abs(h.array("gravity_work")[-1])
    # the work of gravity goes into the penalty springs, the strain energy and the damping
    en = s.energies
    assert abs(en.residual()) < 1e-6 * en.external
    assert en.damping > 0.4 * en.external  # a damped drop loses a good part of the work


def test_bad_acceleration_is_refused():
    with pytest.raises(InputError, match="finite 3-vector"):
        BodyForce("gravity", [0.0, np.nan, -9.81])
    with pytest.raises(InputError, match="finite 3-vector"):
        BodyForce("gravity", [0.0, -9.81])
