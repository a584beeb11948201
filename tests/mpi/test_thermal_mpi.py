"""Gravity, thermal strain, the expanding container and the dead-load piston on 2 ranks: the
serial checks hold, and a block in an expanding container under a piston, heated, gives the same
histories on 1 and 2 ranks (to round-off: only the order of the sums differs); the
thermal_cycling scene runs on 2 ranks."""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import BodyForce, CylinderWall, DeadLoadPiston, ExpandingBase, smooth_ramp
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.materials.thermal import ThermalStrain
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays
from tests.solver.boundaries import test_body_force, test_dead_load
from tests.solver.materials import test_thermal

L, E, NU, RHO = 1e-3, 1e8, 0.25, 2500.0


def test_serial_checks_hold_on_two_ranks():
    test_body_force.test_free_fall_is_exact_to_round_off()
    test_body_force.test_grain_at_rest_on_a_platen_presses_with_its_weight()
    test_thermal.test_free_body_expands_by_alpha_dT_without_stress()
    test_dead_load.test_piston_comes_to_rest_with_its_load()


def _container_run(comm):
    """A jittered cube (half-diagonal 0.707 L) in a wall of radius 0.71 L, heated by 50 K: the cube
    grows by alpha_g dT = 1e-2, the container by 5e-4, so its corners press on the wall."""
    x, c = box_arrays(3, size=L, seed=6)
    x = x - [L / 2, L / 2, 0.0]
    mbm = assembly.from_arrays(comm, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO, thermal_expansion=2e-4)})
    transit = L / model.materials[0].wave_speed
    ramp = smooth_ramp((1, 0, 0), 50.0, 40 * transit)
    dT = lambda t: float(ramp(t - 10 * transit)[0])  # noqa: E731
    acts = [BodyForce("gravity", [0, 0, -1e4]),
            CylinderWall("wall", [0, 0, 0], [0, 0, 1], 0.71 * L, strain=lambda t: 1e-5 * dT(t), mu=0.3),
            ExpandingBase("base", [0, 0, 0], [0, 0, 1], strain=lambda t: 1e-5 * dT(t), mu=0.3),
            DeadLoadPiston("piston", [0, 0, L], [0, 0, -1], load=1e-3, mass=RHO * L**3, damping=0.5 / transit),
            ThermalStrain(model, dT)]
    s = ExplicitSolver(model, acts, settings=Settings(damping=0.5 / transit, dt=0.2 * transit / 3))
    s.run(60 * transit, n_records=20, progress=False)
    return s


def test_one_and_two_ranks_agree():
    world = MPI.COMM_WORLD
    two = _container_run(world)
    one = _container_run(MPI.COMM_SELF)
    assert world.allreduce(len(two.model.cells), op=MPI.MIN) > 0  # both ranks hold cells
    for key in ("piston_position", "piston_force", "wall_normal_force", "base_force", "thermal_work", "kinetic",
                "external"):
        a, b = one.history.array(key), two.history.array(key)
        scale = np.max(np.abs(a))
        assert scale > 0, key
        assert np.max(np.abs(a - b)) <= 1e-9 * scale, key
    assert abs(two.energies.residual()) < 1e-3 * two.energies.external


def test_thermal_cycling_scene_runs_on_two_ranks(tmp_path):
    from fem_grains.scene import resolve_scene
    from fem_grains.workflow.thermal_cycling import run_scene
    from tests.workflow.test_thermal_cycling import TINY, _scene

    out = MPI.COMM_WORLD.bcast(str(tmp_path), root=0)
    s = resolve_scene(_scene(**TINY))
    summary = run_scene(s, out, progress=False)
    assert summary["cycles_completed"] == 2 and summary["ranks"] == 2
    assert len(summary["delta_Dr_per_cycle"]) == 2
    assert abs(summary["energy_balance_residual"]) < 0.01
