"""The measured collectives of a step (fem_grains.solver.time.profiling), serial: what a step
and a check step call through the communicator, against what the solver declares."""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane, ServoControl, ServoWall
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.time.profiling import StepProfile, counted_model, rank_work
from tests.meshing.test_partition import _row_of_cubes


def _solver(comm, servo_on: bool):
    x, c, b = _row_of_cubes(2)
    model = build_model(assembly.from_arrays(comm, x, c, b), {1: LinearElastic(1e8, 0.3, 2000.0),
                                                             2: LinearElastic(1e8, 0.3, 2000.0)})
    counter = counted_model(model)
    servo = ServoControl(lambda t: 1e3, lambda: 0.25e-6, 1e5, 1e-6)
    wall = ServoWall("wall", (1.0e-3, 0.0, 0.0), (-1.0, 0.0, 0.0), servo=servo, displacement=lambda t: 0.0)
    if not servo_on:
        servo.switch_time = 0.0
    acts = [BodyContact("contact", mu=0.2), wall, RigidPlane("base", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))]
    s = ExplicitSolver(model, acts, settings=Settings(contact_mass_ratio=None, check_every=5,
                                                      inversion_check_every=1000))
    s.prepare()
    return s, counter


def test_one_serial_step_calls_no_collective_once_the_servo_is_off():
    s, counter = _solver(MPI.COMM_SELF, servo_on=False)
    prof = StepProfile(s, counter)
    s.run(2.5 * s.dt, progress=False)  # the first force evaluation, two steps (the second a check)
    prof.reset()
    s.step()
    # the halo exchange is skipped on one rank and the servo's input is not measured under
    # displacement control: nothing goes through the communicator
    assert counter.total == 0, dict(counter.counts)
    assert prof.counts["ghost_scatter_forward"] == 1 and prof.counts["ghost_scatter_reverse"] == 1
    bd = prof.breakdown()
    assert bd["steps"] == 1 and bd["phases"]["internal_force"]["s_per_step"] > 0
    assert set(bd["phases"]) >= {"apply:contact", "apply:wall", "apply:base", "update_and_rest"}
    work = rank_work(s)
    assert work["cells"] == 324 and work["ghost_nodes"] == 0 and work["slave_nodes"] == 112


def test_servo_step_has_one_reduction_and_a_check_one_more():
    s, counter = _solver(MPI.COMM_SELF, servo_on=True)
    s.run(7.5 * s.dt, progress=False)  # 7 steps: past the inversion check of the first checks
    counter.reset()
    e_int = s.step()
    assert dict(counter.counts) == {"Allreduce": 1}  # the servo's input
    counter.reset()
    s._check(e_int, 5, None)
    # one fused reduction: energies, contact count, stop flag and the finiteness of u together
    assert dict(counter.counts) == {"Allreduce": 1}
