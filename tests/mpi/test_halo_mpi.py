"""The contact halo holds only the remote triangles near a rank's slaves (issue 19 item 4).

A row of cubes whose bodies alternate between the two ranks (``partition="body"`` with ids
interleaved along the row): each rank's slave box spans the whole row, so a box filter alone
would send every rank the other's whole surface. The occupancy grid
(:mod:`fem_grains.solver.contact.surface_bins`) sends only the triangles near the rank's own
slaves, and the contact candidates and one step's forces are those of a serial run on the same
mesh (to round-off: only the summation order differs).
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

N_CUBES, SIDE, GAP = 6, 1e-3, 20e-6


def _row():
    xb, cb = box_arrays(5, SIDE)
    # positions 0..5 hold bodies 1, 4, 2, 5, 3, 6: bodies 1-3 (rank 0) and 4-6 (rank 1) alternate
    ids = [1, 4, 2, 5, 3, 6]
    x = np.concatenate([xb + [k * (SIDE + GAP), 0.0, 0.0] for k in range(N_CUBES)])
    c = np.concatenate([cb + k * len(xb) for k in range(N_CUBES)])
    b = np.repeat(np.array(ids, dtype=np.int32), len(cb))
    return x, c, b


def _step(comm):
    x, c, b = _row()
    mbm = assembly.from_arrays(comm, x, c, b, partition="body") if comm.size > 1 else assembly.from_arrays(comm, x, c, b)
    mat = LinearElastic(1e8, 0.3, 2000.0)
    model = build_model(mbm, {i: mat for i in range(1, N_CUBES + 1)})
    contact = BodyContact("contact", mu=0.3)
    s = ExplicitSolver(model, [contact], settings=Settings(contact_mass_ratio=None))
    s.dt = 1e-9
    x0 = model.x0.reshape(-1, 3)
    # every cube pushed 5 um toward the middle of the row: the gaps of 20 um close to 10
    u = np.zeros_like(x0)
    mid = 0.5 * (N_CUBES * SIDE + (N_CUBES - 1) * GAP)
    u[:, 0] = -5e-6 * np.sign(x0[:, 0] - mid) * (1.0 + 0.1 * np.sin(7e3 * x0[:, 1]))
    s.u.array[:] = u.ravel()
    s.u.scatter_forward()
    s.compute_forces(0.0)
    n = model.n_owned
    xs = np.concatenate(comm.allgather(x0[:n]))
    fs = np.concatenate(comm.allgather(s.f.array.reshape(-1, 3)[:n]))
    order = np.lexsort((xs[:, 2], xs[:, 1], xs[:, 0]))
    cand = comm.allreduce(len(contact.contact._pp))
    return fs[order], cand, contact


def test_halo_holds_only_nearby_triangles_and_forces_match_serial():
    comm = MPI.COMM_WORLD
    f2, cand2, contact = _step(comm)
    own = len(contact.halo.tri)
    remote = len(contact._tri) - own
    other_own = comm.allreduce(own) - own
    # the slave box of each rank spans the row: without the grid, remote == other_own
    assert 0 < remote < 0.7 * other_own, (remote, other_own)
    f1, cand1, _ = _step(MPI.COMM_SELF)
    assert cand2 == cand1 > 0
    scale = np.abs(f1).max()
    assert scale > 0
    np.testing.assert_allclose(f2, f1, rtol=0, atol=1e-12 * scale)
