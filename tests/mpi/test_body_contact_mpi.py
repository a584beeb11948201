"""Deformable-deformable contact across MPI ranks (``BodyContact`` with the surface halo).

Each test builds the same mesh arrays on COMM_WORLD (2 ranks; ``partition="body"`` puts each
body on its own rank, so every contact crosses the rank boundary) and on COMM_SELF (serial),
and compares. Only the order in which contributions are summed differs (ghost accumulation,
forces returned from the other rank, global reductions): one step's forces agree to round-off
(1e-12 relative, issue 8) and whole runs to 1e-8 (issue 3).
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.boundaries import BodyForce, RigidCore
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from tests.solver.contact.test_sliding_friction import _gravity, _two_blocks

E, NU, RHO, MU = 1e8, 0.3, 2000.0, 0.3


def _model(comm, arrays, partition):
    x, c, b = arrays if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b, partition=partition)
    mat = LinearElastic(E, NU, RHO)
    return build_model(mbm, {1: mat, 2: mat})


def _gather_by_coordinates(model, values):
    """Owned nodal values (n, 3) of every rank on every rank, sorted by reference coordinates."""
    n = model.n_owned
    x = model.x0.reshape(-1, 3)[:n]
    v = values.reshape(-1, 3)[:n]
    xs = np.concatenate(model.comm.allgather(x))
    vs = np.concatenate(model.comm.allgather(v))
    order = np.lexsort((xs[:, 2], xs[:, 1], xs[:, 0]))
    return xs[order], vs[order]


def _one_step(comm, arrays, partition):
    model = _model(comm, arrays, partition)
    contact = BodyContact("contact", mu=MU, pairs=[(1, 2)])
    s = ExplicitSolver(model, [contact], settings=Settings(contact_mass_ratio=None))
    s.dt = 1e-9
    x0 = model.x0.reshape(-1, 3)
    top = model.node_body == 2
    # the upper block pressed 2 um into the slab and shifted sideways by a smooth field: every
    # bottom node of the block penetrates, sticks with k_t du or slides on the cone (mu f_n)
    u = np.zeros_like(x0)
    u[top, 2] = -2e-6 * (1.0 + 0.2 * np.sin(3e3 * x0[top, 0]))
    u[top, 0] = 1.0e-6 * np.cos(2e3 * x0[top, 1])
    s.u.array[:] = u.ravel()
    s.u.scatter_forward()
    s.compute_forces(0.0)
    stats = (comm.allreduce(contact.n_active()), comm.allreduce(contact.stored), comm.allreduce(contact.dissipated))
    return _gather_by_coordinates(model, s.f.array), stats


def test_one_step_forces_match_serial_to_round_off():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    arrays = world.bcast(_two_blocks() if world.rank == 0 else None, root=0)
    (xp, fp), (nap, sp, dp) = _one_step(world, arrays, "body")
    (xs, fs), (nas, ss, ds) = _one_step(MPI.COMM_SELF, arrays, "body")
    assert np.array_equal(xp, xs)
    assert nap == nas and nas > 10
    assert ds > 0  # some contacts slide (return to the cone), others stick
    # round-off only (the order of summation): 1e-12 relative to the largest nodal force
    assert np.max(np.abs(fp - fs)) <= 1e-12 * np.max(np.abs(fs))
    assert sp == pytest.approx(ss, rel=1e-12) and dp == pytest.approx(ds, rel=1e-12, abs=1e-30)


def test_every_contact_found_once_on_body_partition():
    """With one body per rank, a contact is detected by the owner of its slave node only: the
    number of active contacts equals the serial count (asserted above) and each rank's slaves
    belong to its own body."""
    world = MPI.COMM_WORLD
    arrays = world.bcast(_two_blocks() if world.rank == 0 else None, root=0)
    model = _model(world, arrays, "body")
    bodies = np.unique(model.node_body[: model.n_owned])
    assert len(bodies) == 1  # whole bodies per rank
    assert sorted(world.allgather(int(bodies[0]))) == [1, 2]


def _slide(comm, arrays, partition):
    model = _model(comm, arrays, partition)
    mat = model.materials[0]
    t_ramp = 10 * 1e-3 / mat.wave_speed
    contact = BodyContact("contact", mu=MU, pairs=[(1, 2)])
    base = RigidCore("base", (0, 0, -0.5e-3), plane=(2, -0.5e-3), body=1)
    grav = BodyForce("gravity", _gravity(t_ramp), bodies=[2])
    s = ExplicitSolver(model, [contact, base, grav], settings=Settings(contact_mass_ratio=None))
    h = s.run(3 * t_ramp, n_records=40, progress=False)
    return s, h


@pytest.mark.parametrize("partition", ["body", "graph"])
def test_sliding_block_two_ranks_match_serial(partition):
    """The block sliding on the deformable slab under gravity (tests/solver/contact/test_sliding_friction.py): histories on
    2 ranks equal the serial ones to 1e-8 relative, with the contact across the rank boundary
    (body partition) or wherever the graph partitioner cuts (graph partition)."""
    world = MPI.COMM_WORLD
    arrays = world.bcast(_two_blocks() if world.rank == 0 else None, root=0)
    par, hp = _slide(world, arrays, partition)
    ser, hs = _slide(MPI.COMM_SELF, arrays, partition)
    assert par.dt == ser.dt
    for key in ("contact_force", "contact_n_active", "internal", "kinetic", "external", "friction", "penalty"):
        a, b = hp.array(key), hs.array(key)
        assert len(a) == len(b)
        assert np.max(np.abs(a - b)) <= 1e-8 * max(np.max(np.abs(b)), 1e-300), key
    # it really slid: frictional dissipation is a good part of the gravity work
    assert hs.array("friction")[-1] > 0.1 * hs.array("external")[-1]


def test_hertz2_two_ranks_match_serial():
    """Issue 3: the ``hertz2`` case (two sphere octants pressed together, frictionless
    BodyContact) on 2 ranks, one sphere per rank, gives the serial force-approach curve and
    energies to 1e-8 relative."""
    from fem_grains.validation.hertz2 import Hertz2Params, run_hertz2

    p = Hertz2Params(mr=0.2, h_contact=40e-6, load_periods=8.0, n_records=20)
    par = run_hertz2(p, MPI.COMM_WORLD, progress=False, plate=False, partition="body")
    ser = run_hertz2(p, MPI.COMM_SELF, progress=False, plate=False, partition="body")
    for key in ("force", "delta", "plate_force"):
        a, b = np.asarray(par["series"][key]), np.asarray(ser["series"][key])
        assert np.max(np.abs(a - b)) <= 1e-8 * np.max(np.abs(b)), key
    assert par["solver"]["dt"] == ser["solver"]["dt"]
    assert max(ser["series"]["force"]) > 0
