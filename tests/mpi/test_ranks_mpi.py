"""Whole grains to ranks (``partition="grains"``) on 2 ranks: the partition, the measured
collectives of a step, and the results against the serial run.

Four touching cubes in a row (one body each), pressed together by an initial displacement
(uniform 1e-3 shortening along the row: 0.5 um penetration at every interface) and released,
with Coulomb contact: the contact between the second and the third cube crosses the ranks.
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.time.profiling import StepProfile, counted_model
from tests.meshing.test_partition import _row_of_cubes
from tests.mpi.test_body_contact_mpi import _gather_by_coordinates

STEPS = 40  # < 2 check_every: the energy check (no external work here) does not stop the run


def _run(comm, arrays, partition):
    x, c, b = arrays if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b, partition=partition)
    mat = LinearElastic(1e8, 0.3, 2000.0)
    model = build_model(mbm, {k: mat for k in range(1, 5)})
    counter = counted_model(model)
    contact = BodyContact("contact", mu=0.3, penetration_tol=1e-6)
    s = ExplicitSolver(model, [contact], settings=Settings(contact_mass_ratio=None, check_every=30))
    s.prepare()
    x0 = model.x0.reshape(-1, 3)
    s.u.array[:] = np.column_stack([-1e-3 * x0[:, 0], 0 * x0[:, 0], 0 * x0[:, 0]]).ravel()
    s.u.scatter_forward()
    prof = StepProfile(s, counter)
    s.run(STEPS * s.dt * (1 - 1e-6), progress=False)
    counter.reset()
    s.step()  # a plain step (no check, no record)
    counts = dict(counter.counts)
    return model, s, contact, counts


def test_grains_partition_runs_like_serial_with_two_exchanges_per_step():
    world = MPI.COMM_WORLD
    arrays = world.bcast(_row_of_cubes(4) if world.rank == 0 else None, root=0)
    model, s, contact, counts = _run(world, arrays, "grains")
    # whole grains: two cubes per rank, no ghost nodes, no body on both ranks
    bodies = np.unique(model.cell_body)
    assert len(bodies) == 2
    assert not set(bodies) & set(world.allgather(bodies)[1 - world.rank])
    assert len(model.x0) // 3 == model.n_owned
    # the measured collectives of a plain step: the halo's two exchanges (positions with the
    # rebuild flags, non-blocking, started before the internal force; forces back), nothing else
    assert counts == {"Ialltoallv": 1, "Wait": 1, "Alltoallv": 1}, counts
    declared = [c for c in s.step_collectives() if "scatter" not in c]
    assert len(declared) == 2
    n_act = world.allreduce(contact.n_active())
    assert n_act > 0 and contact.halo.n_ext > len(contact._surf)  # contacts, some across the ranks
    # the serial run: the same displacements to round-off (the order of summation differs)
    ms, ss, cs, counts_s = _run(MPI.COMM_SELF, arrays, "grains")
    assert counts_s == {}
    xp, up = _gather_by_coordinates(model, s.u.array)
    _, us = _gather_by_coordinates(ms, ss.u.array)
    assert np.array_equal(xp, _gather_by_coordinates(ms, ss.u.array)[0])
    # 1e-8 of the largest displacement, the tolerance of the other 2-rank runs (issue 3)
    assert np.max(np.abs(up - us)) <= 1e-8 * np.max(np.abs(us))
    assert n_act == cs.n_active()
