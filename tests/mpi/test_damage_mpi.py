"""The ``damage`` bar of tests/solver/materials/test_damage_erosion.py on 1 and on 2 ranks: the
same eroded set, fragments and dissipation (erosion is per cell, so rank-count independent)."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.analysis.fragments import count_fragments
from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import PrescribedMotion, Symmetry, smooth_ramp
from fem_grains.solver.materials import DamageMaterial
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L = 1e-3


def run(comm):
    x, c = box_arrays(3, size=L)
    mbm = assembly.from_arrays(comm, x, c, np.ones(len(c), np.int32))
    mat = DamageMaterial(63e9, 0.3, 2500.0, 2000e6, 9.0, material_length=1e-3, erosion_limit=0.9, name="bar")
    model = build_model(mbm, {1: mat})
    t_load = 150 * L / mat.wave_speed
    pull = PrescribedMotion("end", lambda x0: x0[:, 0] > L * (1 - 1e-9),
                            smooth_ramp((1, 0, 0), 12 * 200e6 / 63e9 * L, t_load), components=(0,))
    s = ExplicitSolver(model, [pull], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings())
    s.prepare()
    s.run(t_load, progress=False)
    (index, st), = s.material_states()
    # eroded cells by their centroid (the same cells on any partition)
    cen = model.x0.reshape(-1, 3)[model.cells[index]].mean(axis=1)
    gone = comm.allgather(np.round(cen[st.eroded > 0] / L * 1e6).astype(np.int64))
    gone = np.concatenate(gone)
    gone = gone[np.lexsort(gone.T[::-1])]
    w = comm.allreduce(float(np.dot(model.vol[index], st.w_damage)))
    eroded = np.zeros(len(model.cells))
    eroded[index] = st.eroded
    return gone, w, count_fragments(model, eroded), s.energies.plastic


def test_one_and_two_ranks_erode_the_same_cells():
    g1, w1, f1, p1 = run(MPI.COMM_SELF)
    g2, w2, f2, p2 = run(MPI.COMM_WORLD)
    assert len(g1) > 0 and np.array_equal(g1, g2)
    assert f1["fragments"] == f2["fragments"] and f1["sizes"] == f2["sizes"]
    # the same arithmetic up to the order of the ghost sums: round-off of the force, amplified by the softening
    assert w2 == pytest.approx(w1, rel=1e-6) and p2 == pytest.approx(w2, rel=1e-12)
