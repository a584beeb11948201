"""Surface rebuild after erosion (fem_grains.solver.active_surface, the ``"surface"`` hook): a bar
whose middle layer of cells is eroded becomes two pieces; the faces this exposes take part in
contact, so that the free piece, pushed back, presses on the other through them; a resume from a
checkpoint rebuilds the same surfaces."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.active_surface import exterior_facets
from fem_grains.solver.boundaries import PrescribedMotion, RigidPlane, Symmetry, smooth_ramp
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.materials import DamageMaterial
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L = 1e-3       # cross-section side, m
N = 3          # cells per side; the bar is 2 L long, cut into N layers along x
E = 63e9
PUSH = 1.1     # travel of the pushed end, in layers


def bar(comm=MPI.COMM_WORLD, contact=True, plane=False):
    x, c = box_arrays(N, size=L)
    x[:, 0] *= 2.0
    mbm = assembly.from_arrays(comm, x, c, np.ones(len(c), np.int32))
    # strengths (30 / 15 GPa) far above the stresses here: the erosion of the middle layer is set by hand
    mat = DamageMaterial(E, 0.3, 2500.0, 30e9, 1.0, material_length=1e-3, erosion_limit=0.9, name="bar")
    model = build_model(mbm, {1: mat})
    t_load = 200 * 2 * L / mat.wave_speed
    h = 2 * L / N
    # the right end moves back by 1.1 layers: it closes the eroded layer's gap h, then presses 0.1 h
    push = PrescribedMotion("end", lambda x0: x0[:, 0] > 2 * L * (1 - 1e-9),
                            smooth_ramp((-1, 0, 0), PUSH * h, t_load), components=(0,))
    acts = [push]
    if contact:
        acts.append(BodyContact("contact"))
    if plane:
        acts.append(RigidPlane("wall", (3 * L, 0, 0), (-1, 0, 0), reach=4 * L))
    s = ExplicitSolver(model, acts, [Symmetry(0), Symmetry(1), Symmetry(2)], Settings(damping=0.0))
    s.prepare()
    return s, t_load, h


def erode_middle(s, h):
    (index, st), = s.material_states()
    cen = s.model.x0.reshape(-1, 3)[s.model.cells[index]].mean(axis=1)
    mid = (cen[:, 0] > h) & (cen[:, 0] < 2 * h)
    st.eroded[mid] = 1.0
    st.d_t[mid] = 1.0
    return s.comm.allreduce(int(mid.sum()))


def test_exterior_facets_of_the_remaining_cells():
    """Faces of a remaining cell whose neighbour is eroded or absent: the 2 x 2 x N^2 faces of a
    cube's surface per layer kept, plus the two faces exposed on each side of the eroded layer."""
    s, _, h = bar(contact=False)
    m = s.model
    facets0, _ = exterior_facets(m.mbm.mesh, len(m.cells), np.zeros(len(m.cells), bool))
    n0 = s.comm.allreduce(len(facets0))
    assert n0 == s.comm.allreduce(int(np.count_nonzero(m.mbm.facet_tags.values >= 0))) == 6 * 2 * N * N
    cen = m.x0.reshape(-1, 3)[m.cells].mean(axis=1)
    gone = (cen[:, 0] > h) & (cen[:, 0] < 2 * h)
    facets, cells = exterior_facets(m.mbm.mesh, len(m.cells), gone)
    # the middle layer's 4 N side squares leave (2 triangles each), its two end faces appear twice
    assert s.comm.allreduce(len(facets)) == n0 - 4 * N * 2 + 2 * N * N * 2
    assert not gone[cells].any()


def test_split_bar_presses_through_the_new_faces(tmp_path):
    s, t_load, h = bar(plane=True)
    n_mid = erode_middle(s, h)
    assert n_mid == 6 * N * N
    wall = s.interactions[2]
    n_wall0 = s.comm.allreduce(len(wall.nodes))
    s.run(0.02 * t_load, progress=False)  # the check after the erosion rebuilds the surfaces
    m = s.model
    assert m.removed is not None and s.comm.allreduce(int(m.removed.sum())) == n_mid
    labels = np.unique(np.concatenate(s.comm.allgather(np.unique(m.node_piece[m.cells[~m.removed]]))))
    assert len(labels) == 2 and labels[0] == 1  # the piece with the lowest input node keeps the body id
    # the wall now also sees the interior nodes of the two exposed faces ((N - 1)^2 each)
    assert s.comm.allreduce(len(wall.nodes)) == n_wall0 + 2 * (N - 1) ** 2
    ck = s.write_checkpoint(tmp_path / "ck.h5")
    s.run(1.5 * t_load, progress=False)
    f = -s.history.array("end_reaction_x")  # compressive force at the pushed end (N)
    d = s.history.array("t") / t_load
    # the two pieces (one layer h each) in series, compressed by (PUSH - 1) h once the gap h is closed
    elastic = E * L * L * (PUSH - 1) * h / (2 * h)
    # before the gap closes the free piece only moves: a force of its inertia, small
    early = d < 0.5  # smooth ramp: travel PUSH h (3 s^2 - 2 s^3) <= 0.55 h
    assert np.abs(f[early]).max() < 0.05 * elastic
    # held at the end: the mean force over the hold (it rings about it) is the series bar's, less
    # the penalty's give (softer, never stiffer; measured 0.70 of it at penalty_scale 1)
    hold = f[d > 1.05].mean()
    assert 0.5 * elastic < hold < 1.02 * elastic
    assert s.comm.allreduce(s.interactions[1].n_active()) > 0
    # a resume rebuilds the same surfaces and continues bitwise
    s2, _, _ = bar(plane=True)
    s2.load_checkpoint(ck)
    s2.run(1.5 * t_load, progress=False)
    assert np.array_equal(s2.u.array, s.u.array)
    assert s2.history.array("end_reaction_x")[-1] == s.history.array("end_reaction_x")[-1]


def test_without_the_rebuild_the_pieces_pass_through():
    """The same push with no body contact: nothing resists the free piece (the test above can fail)."""
    s, t_load, h = bar(contact=False)
    erode_middle(s, h)
    s.run(1.5 * t_load, progress=False)
    f = -s.history.array("end_reaction_x")
    assert np.abs(f).max() < 0.05 * E * L * L * (PUSH - 1) * h / (2 * h)
