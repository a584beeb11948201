"""The multi-body mesh built without any rank holding all of it (issue 19 item 4).

``from_local_bodies``: each rank passes only its own body (local node numbers);
``from_arrays``: the root scatters blocks before dolfinx partitions. Both must give every cell
its own body id (checked by where the cells lie) and the serial mesh's volumes.
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from tests.meshing.test_assembly import _two_cubes, _volume_by_body


def _global(d, comm):
    out = {}
    for part in comm.allgather(d):
        for k, (v, lo, hi) in part.items():
            v0, lo0, hi0 = out.get(k, (0.0, np.inf, -np.inf))
            out[k] = (v0 + v, min(lo0, lo), max(hi0, hi))
    return out


def test_each_rank_builds_its_own_body():
    comm = MPI.COMM_WORLD
    x, c, b = _two_cubes()
    serial = _volume_by_body(assembly.from_arrays(MPI.COMM_SELF, x, c, b))
    mine = b == (7 if comm.rank == 0 else 9)
    nodes = np.unique(c[mine])
    local = np.searchsorted(nodes, c[mine])
    mbm = assembly.from_local_bodies(comm, x[nodes], local, b[mine])
    assert list(mbm.body_ids) == [7, 9]
    assert comm.allreduce(mbm.mesh.topology.index_map(3).size_local) == len(c)
    got = _global(_volume_by_body(mbm), comm)
    assert got.keys() == serial.keys()
    for k in serial:
        assert got[k] == pytest.approx(serial[k], rel=1e-12)


def test_root_arrays_are_scattered_before_partitioning():
    comm = MPI.COMM_WORLD
    x, c, b = _two_cubes()
    serial = _volume_by_body(assembly.from_arrays(MPI.COMM_SELF, x, c, b))
    mbm = assembly.from_arrays(comm, *((x, c, b) if comm.rank == 0 else (None, None, None)))
    got = _global(_volume_by_body(mbm), comm)
    for k in serial:
        assert got[k] == pytest.approx(serial[k], rel=1e-12)
