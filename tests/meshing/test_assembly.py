"""Building the multi-body mesh from every rank's own bodies (assembly.from_local_bodies)."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from tests.conftest import box_arrays


def _two_cubes():
    xb, cb = box_arrays(3, 1e-3)
    x = np.concatenate([xb, xb + [2e-3, 0.0, 0.0]])
    c = np.concatenate([cb, cb + len(xb)])
    b = np.repeat(np.array([7, 9], dtype=np.int32), len(cb))
    return x, c, b


def _volume_by_body(mbm):
    m = mbm.mesh
    n = m.topology.index_map(3).size_local
    p = m.geometry.x[m.geometry.dofmaps[0][:n]]
    v = np.abs(np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))) / 6
    centre_x = p[:, :, 0].mean(axis=1)
    body = mbm.cell_body()[:n]
    return {int(k): (v[body == k].sum(), centre_x[body == k].min(), centre_x[body == k].max()) for k in np.unique(body)}


def test_local_bodies_match_root_arrays():
    x, c, b = _two_cubes()
    a = _volume_by_body(assembly.from_arrays(MPI.COMM_SELF, x, c, b))
    m = assembly.from_local_bodies(MPI.COMM_SELF, x, c, b)
    assert list(m.body_ids) == [7, 9]
    got = _volume_by_body(m)
    assert got.keys() == a.keys()
    for k in a:
        assert got[k] == pytest.approx(a[k], rel=1e-12)
    # body 9 is the cube at x in [2, 3] mm: each cell kept its own body id
    assert a[9][1] > 2e-3 and a[7][2] < 1e-3


def test_local_bodies_bad_input():
    x, c, b = _two_cubes()
    with pytest.raises(InputError, match="nodes that do not exist"):
        assembly.from_local_bodies(MPI.COMM_SELF, x, c + 1000, b)
    with pytest.raises(InputError, match="body ids"):
        assembly.from_local_bodies(MPI.COMM_SELF, x, c, b[:-1])
