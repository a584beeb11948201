"""The critical step's power iteration (solver.time.stability, Eq. 3-5) gives the same estimate on
2 ranks as on 1: its start vector is a function of the node positions scaled by the largest
coordinate over all ranks (with each rank's own largest, the start, the 40-iteration estimate
and so dt depended on the partition: 9.41e-8 s on 1 rank, 9.40e-8 s on 2 for the triaxial
default)."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import critical_time_step
from tests.meshing.test_partition import _row_of_cubes


def _estimate(comm, arrays):
    x, c, b = arrays if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b)
    model = build_model(mbm, {k: LinearElastic(1e8, 0.3, 2000.0) for k in range(1, 5)})
    free = np.ones(len(model.x0), dtype=np.uint8)
    # few iterations, stopped early: the estimate depends on the start vector (the regime of
    # the solver's default tolerance, 1e-4 over 10 iterations)
    return critical_time_step(model, free, iterations=40, tol=1e-4)


def test_critical_step_is_partition_independent():
    world = MPI.COMM_WORLD
    if world.size != 2:
        pytest.skip("run under mpirun -n 2")
    arrays = _row_of_cubes(4, sizes=[3, 2, 3, 2])  # a row along x: the ranks' largest |x| differ
    both = _estimate(world, arrays)
    alone = _estimate(MPI.COMM_SELF, arrays)
    assert both.iterations == alone.iterations
    # the same iteration from the same start: round-off of the reductions only (sums of ~1e3
    # terms in another order, amplified by 40 products: 1e-12 relative is a loose bound; the
    # partition-dependent start differed by ~1e-4)
    assert both.omega_max == pytest.approx(alone.omega_max, rel=1e-12)
    assert both.dt_mesh == pytest.approx(alone.dt_mesh, rel=1e-12)
