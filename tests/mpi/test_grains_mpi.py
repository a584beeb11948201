"""Per-grain statistics and material-point probes on 2 ranks equal the serial ones (round-off).

Each rank also builds the same two-body model on COMM_SELF; the displacement is a function of
the reference coordinates, so both runs hold the same field whatever the partition. Only the
order of the per-grain sums differs between them (owned nodes and cells of each rank, then the
reduction), i.e. round-off: 1e-10 of each column's scale is far above it and far below any
double counting of a shared node or cell (which would change a column by O(1 / number of
nodes) ~ 1e-2).
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.analysis.grains import MaterialPointProbe, grain_statistics
from tests.analysis.test_grains import A, fake_contacts, set_motion, two_boxes


def _state(comm):
    s = two_boxes(comm)
    set_motion(s)
    x = s.model.x0.reshape(-1, 3)
    # a non-uniform strain on top, so that every cell has its own stress
    s.u.array.reshape(-1, 3)[:] += 2e-7 * np.sin(x[:, [1, 2, 0]] * (7.0 / A))
    return s


def test_grain_statistics_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    par = _state(world)
    assert world.allreduce(min(par.model.n_owned, 1)) == 2  # both ranks own part of the mesh
    ser = _state(MPI.COMM_SELF)
    sp = grain_statistics(par, *fake_contacts(par))
    ss = grain_statistics(ser, *fake_contacts(ser))
    if world.rank != 0:
        assert sp is None
        return
    assert sp.keys() == ss.keys()
    for k in ("label", "n_cells", "n_active_contacts"):
        assert sp[k].tolist() == ss[k].tolist(), k
    assert ss["n_active_contacts"].tolist() == [0, 16]
    for k in ss:
        scale = np.abs(ss[k]).max()
        assert np.max(np.abs(sp[k] - ss[k])) <= 1e-10 * scale, (k, sp[k], ss[k])


def test_probe_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    pts = np.array([[0.31 * A, 0.52 * A, 0.77 * A], [0.43 * A, 0.58 * A, 0.61 * A], [2.1 * A, 0.4 * A, 0.6 * A],
                    [1.9 * A, 0.9 * A, 0.2 * A]])
    par, ser = _state(world), _state(MPI.COMM_SELF)
    pp, ps = MaterialPointProbe(par, pts), MaterialPointProbe(ser, pts)
    assert pp.labels.tolist() == ps.labels.tolist() == [1, 1, 2, 2]
    a, b = pp.sample(), ps.sample()
    if world.rank != 0:
        assert a is None
        return
    # generic points (on no face): the same cell holds each point in both runs
    assert np.max(np.abs(a["displacement"] - b["displacement"])) <= 1e-12 * np.abs(b["displacement"]).max()
    assert np.max(np.abs(a["stress"] - b["stress"])) <= 1e-10 * np.abs(b["stress"]).max()
