"""Frictional platen + servo + tied base on 2 ranks give the serial history (1e-8 relative).

A coarse version of the ``mindlin`` case (quarter sphere, servo normal force, tangential
platen motion with Coulomb friction, equator tied in x): each rank also runs it serially on
COMM_SELF from the same mesh arrays; only the summation order of ghost accumulation and of the
global reductions differs, i.e. round-off, far below the 1e-8 of issue 3.

Deformable-deformable contact across ranks: tests/mpi/test_body_contact_mpi.py.
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver.boundaries import RigidCore, ServoPlane
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.boundaries import Symmetry
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from fem_grains.validation.contact_common import smooth
from fem_grains.validation.mindlin import MindlinParams, quarter_sphere_arrays

P = MindlinParams(mr=0.25, h_contact=20e-6, flat="rigid")  # the rigid-platen model (ServoPlane)


def _run(comm, arrays):
    x, c, b = arrays if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b)
    mat = LinearElastic(P.E, P.nu, P.rho)
    model = build_model(mbm, {1: mat})
    a, dn = P.hertz()
    T = 2 * P.R / mat.wave_speed
    top = ServoPlane("top", (0, 0, P.R), (0, 0, -1), approach=dn, t_approach=4 * T, normal_force=P.Fn,
                     k_servo=1.5 * P.Fn / dn, tau=2 * T, mu=P.mu, penalty_scale=4.0,
                     tangential=lambda t: np.array([0.5e-6 * smooth(t, 5 * T, 9 * T), 0, 0]))
    base = RigidCore("base", (0, 0, 0), plane=(2, 0.0), components=(0,))
    s = ExplicitSolver(model, [top, base], [Symmetry(1), Symmetry(2)], Settings(), travel=2 * dn)
    h = s.run(9 * T, n_records=30, progress=False)
    return s, h


def test_frictional_servo_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    arrays = None
    if world.rank == 0:
        a, _ = P.hertz()
        arrays = quarter_sphere_arrays(P.R, P.mr, P.contact_size, a)
    arrays = world.bcast(arrays, root=0)
    par, hp = _run(world, arrays)
    ser, hs = _run(MPI.COMM_SELF, arrays)
    assert par.dt == ser.dt
    for key in ("top_force", "top_tforce_x", "base_force_x", "internal", "kinetic", "external", "friction"):
        a, b = hp.array(key), hs.array(key)
        assert len(a) == len(b)
        assert np.max(np.abs(a - b)) <= 1e-8 * np.max(np.abs(b)), key
    assert np.max(np.abs(hs.array("friction"))) > 0  # the platen really slid
