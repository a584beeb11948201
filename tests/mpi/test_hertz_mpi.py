"""The hertz case on 2 ranks gives the serial force history (to 1e-8 relative).

Each rank also runs the same model serially on COMM_SELF; both use the same mesh arrays, the
same (rank-independent) time step and added contact mass, so only the summation order of the
ghost accumulation differs: round-off, far below the 1e-8 the issue allows.
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.boundaries import Symmetry
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane, smooth_ramp

R, E, NU, RHO, DELTA = 1.1e-3, 63e9, 0.22, 2500.0, 10e-6


def _run(comm, arrays):
    x, c, b = arrays if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b)
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    t_load = 24 * 2 * R / model.materials[0].wave_speed
    top = RigidPlane("top", (0, 0, R), (0, 0, -1), motion=smooth_ramp((0, 0, -1), DELTA, t_load), penalty_scale=4.0)
    s = ExplicitSolver(model, [top], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings(), travel=DELTA)
    h = s.run(t_load, n_records=50, progress=False)
    return s, h


def test_hertz_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    arrays = None
    if world.rank == 0:
        arrays = mesh_spheres([SphereSpec(R, 0.12, part="octant",
                                          refine=Refinement(((0, 0, R),), 25e-6, 1.3 * np.sqrt(R * DELTA)))])
    arrays = world.bcast(arrays, root=0)
    par, hp = _run(world, arrays)
    ser, hs = _run(MPI.COMM_SELF, arrays)
    assert par.model.n_owned < len(par.model.x0) // 3 or world.rank == 0  # really partitioned
    assert par.dt == ser.dt
    fp, fs = hp.array("top_force"), hs.array("top_force")
    assert len(fp) == len(fs)
    assert np.max(np.abs(fp - fs)) <= 1e-8 * np.max(np.abs(fs))
    for key in ("internal", "kinetic", "external"):
        a, b = hp.array(key), hs.array(key)
        assert np.max(np.abs(a - b)) <= 1e-8 * np.max(np.abs(b)), key
