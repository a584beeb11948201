"""The rolling sphere pair (``rolling`` case, RollingPairContact) on 2 ranks gives the serial history.

A very coarse pair (MR 0.3, h = a/2): approach, then a short roll with creep; each rank also runs
it serially on COMM_SELF from the same mesh arrays. The rolling body's frame, its mapped
positions, the forces rotated back and the servo's force reduction all cross the rank boundary;
only the summation order differs (round-off).
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidCore, RollingPairContact, Symmetry
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.validation.contact_common import smooth
from fem_grains.validation.rolling import RollingParams, sphere_pair_track_arrays

P = RollingParams(mr=0.3, h_contact=48e-6)


def _run(comm, arrays):
    x, c, b = arrays if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b)
    mat = LinearElastic(P.E, P.nu, P.rho)
    model = build_model(mbm, {1: mat, 2: mat})
    a, dn = P.hertz()
    T = 2 * P.R / mat.wave_speed
    pair = RollingPairContact("pair", 1, 2, (0, 0, 0), (2 * P.R, 0, 0), P.R, (0, 0, 1),
                              roll=lambda t: 2 * a / P.R * smooth(t, 4 * T, 8 * T), creep_ratio=lambda t: 0.02,
                              approach=dn, t_approach=3 * T, normal_force=P.Fn, k_servo=1.5 * P.Fn / dn, tau=2 * T,
                              mu=P.mu, penalty_scale=2.0, tangential_scale=4.0, force_factor=2.0)
    cores = [RigidCore("c1", (0, 0, 0), r_core=0.5 * P.R, body=1),
             RigidCore("c2", (2 * P.R, 0, 0), r_core=0.5 * P.R, body=2)]
    s = ExplicitSolver(model, [pair, *cores], [Symmetry(2)], Settings(), travel=2 * dn)
    h = s.run(8 * T, n_records=24, progress=False)
    return s, h


def test_rolling_pair_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    arrays = None
    if world.rank == 0:
        a, _ = P.hertz()
        arrays = sphere_pair_track_arrays(P.R, P.mr, P.contact_size, a, 2 * a / P.R)
    arrays = world.bcast(arrays, root=0)
    par, hp = _run(world, arrays)
    ser, hs = _run(MPI.COMM_SELF, arrays)
    assert par.dt == ser.dt
    for key in ("pair_force", "pair_tforce", "pair_moment", "pair_approach", "internal", "kinetic", "friction"):
        a, b = hp.array(key), hs.array(key)
        assert len(a) == len(b)
        assert np.max(np.abs(a - b)) <= TOL * np.max(np.abs(b)), key
    assert np.max(np.abs(hs.array("friction"))) > 0  # the pair really rolled with creep


#: Relative agreement asserted (measured: see the module docstring once run).
TOL = 1e-6
