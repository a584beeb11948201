"""The rolling sphere pair (``rolling`` case, RollingPairContact) on 2 ranks gives the serial history.

A very coarse pair (MR 0.3, h = a/2) rolls with creep during its prescribed approach; each rank
also runs it serially on COMM_SELF from the same mesh arrays. The rolling body's frame, its mapped
positions and slip increments, the forces rotated back and the force reductions all cross the
rank boundary; only the summation order differs (round-off). The servo phase is left out: with
the servo closing the loop on the contact force, a coarse contact amplifies round-off (a node
entering contact a step earlier; measured 9e-2 in the normal force after 4 transit times of
servo and rolling), the sensitivity the deformable-flat ``mindlin`` model shows too
(docs/contact_cases.md).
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
                              roll=lambda t: 1.5 * a / P.R * smooth(t, 2 * T, 6 * T), creep_ratio=lambda t: 0.02,
                              approach=dn, t_approach=6 * T, normal_force=P.Fn, k_servo=1.5 * P.Fn / dn, tau=2 * T,
                              mu=P.mu, penalty_scale=2.0, tangential_scale=4.0, force_factor=2.0)
    cores = [RigidCore("c1", (0, 0, 0), r_core=0.5 * P.R, body=1),
             RigidCore("c2", (2 * P.R, 0, 0), r_core=0.5 * P.R, body=2)]
    s = ExplicitSolver(model, [pair, *cores], [Symmetry(2)], Settings(), travel=2 * dn)
    h = s.run(6 * T, n_records=24, progress=False)
    return s, h


def test_rolling_pair_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    arrays = None
    if world.rank == 0:
        a, _ = P.hertz()
        arrays = sphere_pair_track_arrays(P.R, P.mr, P.contact_size, a, 1.5 * a / P.R)
    arrays = world.bcast(arrays, root=0)
    par, hp = _run(world, arrays)
    ser, hs = _run(MPI.COMM_SELF, arrays)
    assert par.dt == ser.dt
    rel = {}
    for key in ("pair_force", "pair_tforce", "pair_moment", "internal", "kinetic", "friction"):
        a, b = hp.array(key), hs.array(key)
        assert len(a) == len(b)
        rel[key] = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
    print("2 ranks vs serial:", rel)
    assert max(rel.values()) <= TOL, rel
    assert np.max(np.abs(hs.array("friction"))) > 0  # the pair really rolled with creep


#: Relative agreement asserted: issue 3's 1e-8 (measured: 6e-10 in the tangential force and the
#: moment, 6e-11 in the normal force, 3e-12 in the internal energy).
TOL = 1e-8
