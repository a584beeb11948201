"""Erosion of ``damage`` cells in the explicit solver: stress and force vanish, the ledger holds the
damage dissipation, the checkpoint holds the eroded set, the inversion check skips eroded cells."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import PrescribedMotion, Symmetry, smooth_ramp
from fem_grains.solver.materials import DamageMaterial
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L = 1e-3


def make_solver(stretch):
    x, c = box_arrays(3, size=L)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    mat = DamageMaterial(63e9, 0.3, 2500.0, 2000e6, 9.0, material_length=1e-3, erosion_limit=0.9, name="bar")
    model = build_model(mbm, {1: mat})
    t_load = 150 * L / mat.wave_speed
    pull = PrescribedMotion("end", lambda x0: x0[:, 0] > L * (1 - 1e-9), smooth_ramp((1, 0, 0), stretch, t_load),
                            components=(0,))
    s = ExplicitSolver(model, [pull], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings(damping=0.0))
    s.prepare()
    return s, t_load, mat


def test_a_bar_pulled_apart_erodes_one_band_and_carries_nothing(tmp_path):
    """Softening localises: the bar fails in one band of cells, which erodes (d >= 0.9); the bar
    then carries no force, the ledger's material dissipation is the damage dissipation, and a
    continuation from a checkpoint ends with the same eroded set bitwise."""
    from fem_grains.analysis.fragments import count_fragments

    s, t_load, mat = make_solver(12 * mat_strain())
    s.run(0.25 * t_load, progress=False)  # 1.9 sigma_t / E: softening has started
    (_, st), = s.material_states()
    assert s.comm.allreduce(int(np.count_nonzero(st.d_t > 0.0))) > 0
    ck = s.write_checkpoint(tmp_path / "ck.h5")
    s.run(t_load, progress=False)
    (_, st), = s.material_states()
    n_er = s.comm.allreduce(int(st.eroded.sum()))
    assert 0 < n_er < 0.5 * s.model.n_global_cells() and np.all(st.d_c == 0.0)
    f = s.history.array("end_reaction_x")
    # once the band has eroded the end only drives the free piece beyond it: what is left is its
    # ringing (inertia), no longer a force through the bar (peak sigma_t A = 200 N)
    tail = f[int(0.75 * len(f)):]
    assert np.abs(tail).max() < 0.2 * np.abs(f).max()
    # the band is one whole layer of cells (at the pulled end, where the wave reflects): the bar
    # keeps one piece, its nodes on the pulled face now belong to no remaining cell
    frag = count_fragments(s.model, st.eroded)
    cen = s.model.x0.reshape(-1, 3)[s.model.cells].mean(axis=1)
    layer = np.floor(cen[st.eroded > 0, 0] / (L / 3))
    assert len(np.unique(layer)) == 1 and n_er == 54  # 6 tets x 3 x 3 cubes
    assert frag["fragments"] == 1 and frag["sizes"] == [162 - 54]
    # the ledger: the material dissipation term is the damage dissipation, and the balance closes
    w = s.comm.allreduce(float(np.dot(s.model.vol, st.w_damage)))
    assert w == pytest.approx(s.energies.plastic, rel=1e-12)
    # the residual the damage adds: from the record before the first damage to the mean over the
    # ringing tail (the mean removes the kinetic/strain staggering of the ringing piece). The part
    # before the damage is the prescribed motion's first-order step error (2.96 %, 1.47 %, 0.73 %
    # of W_ext at dt_safety 0.9, 0.45, 0.225: not the material). The strain split adds -0.2 %; the
    # Lee-Fenves stress split, which has no potential, added -3.5 % (and passed a check of the
    # end value only because the two cancelled)
    h = s.history
    res = h.array("kinetic") + h.array("internal") + h.array("penalty") + h.array("damping") - h.array("external")
    i0 = int(np.argmax(h.array("plastic") > 0.0))
    tail = res[int(0.75 * len(res)):]
    assert abs(tail.mean() - res[i0 - 1]) < 1e-2 * s.energies.external
    s2, _, _ = make_solver(12 * mat_strain())
    s2.load_checkpoint(ck)
    s2.run(t_load, progress=False)
    (_, st2), = s2.material_states()
    assert np.array_equal(st2.eroded, st.eroded) and np.array_equal(st2.d_t, st.d_t)


def mat_strain():
    return 200e6 / 63e9 * L  # sigma_t / E times the length: the stretch at the peak
