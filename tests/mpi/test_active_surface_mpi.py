"""The split bar of tests/solver/test_active_surface.py on 1 and on 2 ranks: the rebuilt surface
(exterior faces of the remaining cells, the pieces' labels) and the contact through the new
faces do not depend on the number of ranks."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from tests.solver.test_active_surface import bar, erode_middle


def run(comm):
    s, t_load, h = bar(comm, plane=True)
    erode_middle(s, h)
    s.run(1.2 * t_load, n_records=20, progress=False)
    m = s.model
    x = m.x0.reshape(-1, 3)
    # the rebuilt surface by its triangles' centroids and the pieces by their nodes' positions
    tri = comm.allgather(np.round(x[m.surface_triangles()].mean(axis=1) * 1e9).astype(np.int64))
    tri = np.concatenate(tri)
    tri = tri[np.lexsort(tri.T[::-1])]
    own = np.arange(m.n_owned)
    lab = np.concatenate(comm.allgather(np.column_stack([np.round(x[own] * 1e9).astype(np.int64),
                                                         m.node_piece[own]])))
    lab = lab[np.lexsort(lab.T[::-1])]
    wall = comm.allreduce(len(s.interactions[2].nodes))
    return tri, lab, wall, s.history.array("end_reaction_x"), s.history.array("contact_n_active")


def test_one_and_two_ranks_rebuild_the_same_surface():
    t1, l1, w1, f1, n1 = run(MPI.COMM_SELF)
    t2, l2, w2, f2, n2 = run(MPI.COMM_WORLD)
    assert np.array_equal(t1, t2) and np.array_equal(l1, l2) and w1 == w2
    assert len(np.unique(l1[:, 3])) == 2
    assert np.array_equal(n1, n2) and n1[-1] > 0
    # the same contacts and arithmetic up to the order of the ghost and halo sums (round-off)
    assert f2 == pytest.approx(f1, rel=1e-9, abs=1e-9 * np.abs(f1).max())
