"""The shell's hinges under 2 ranks: each rank evaluates the hinges of its block of triangles
(solver.boundaries.membrane_bending, HingeBending.block); their sum over the ranks, as the
membrane's allreduce forms it, is the whole shell's force and energy."""

import math

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.solver.boundaries.membrane import Membrane

comm = MPI.COMM_WORLD
pytestmark = pytest.mark.skipif(comm.size != 2, reason="runs on 2 ranks")


def test_hinge_blocks_tile_the_shell_and_sum_to_its_forces():
    surf = cylinder_surface(1e-3, 2e-3, 0.3e-3)
    mem = Membrane(surf, 0.3e-3, 17e6, 0.49, 930.0, bending=True, wrinkling=True)
    m = len(mem.tri)
    blocks = [mem.bending.block(slice(r * m // comm.size, (r + 1) * m // comm.size), m) for r in range(comm.size)]
    assert blocks[0][0] == 0 and blocks[-1][1] == mem.bending.n_hinges
    assert all(a[1] == b[0] for a, b in zip(blocks[:-1], blocks[1:]))
    rng = np.random.default_rng(11)  # the same state on both ranks
    mem.u[:] = 0.05 * surf.element_size * rng.standard_normal(mem.u.shape)
    mem.compute_forces(50e3)
    f_all, e_all = mem.f.copy(), mem.strain_energy
    mem.compute_forces(50e3, slice(comm.rank * m // comm.size, (comm.rank + 1) * m // comm.size))
    f = comm.allreduce(mem.f, op=MPI.SUM)
    e = comm.allreduce(mem.strain_energy, op=MPI.SUM)
    # the same terms summed in another order: round-off of the force scale
    assert np.abs(f - f_all).max() < 1e-12 * np.abs(f_all).max()
    assert e == pytest.approx(e_all, rel=1e-12)
    assert mem.bending.energy(mem.x) > 0.01 * e_all
