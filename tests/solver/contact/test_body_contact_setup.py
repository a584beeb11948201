"""Surface arrays that BodyContact builds from the mesh: orientation and symmetry-plane faces."""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.solver.contact.body_contact import oriented_surface_triangles, symmetry_plane_triangles
from fem_grains.solver.boundaries import Symmetry
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from tests.conftest import box_arrays


def _model(seed):
    x, c = box_arrays(3, 1e-3, seed=seed)
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, np.ones(len(c), np.int32))
    return build_model(mbm, {1: LinearElastic(1e9, 0.3, 2000.0)})


def test_triangles_point_out_of_the_body():
    model = _model(seed=3)
    x = model.x0.reshape(-1, 3)
    tri = oriented_surface_triangles(model)
    p = x[tri]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = p.mean(axis=1) - 0.5e-3  # from the cube's centre to the face
    # every face normal points away from the centre of the (convex) cube
    assert np.all(np.einsum("ij,ij->i", n, out) > 0)
    # the oriented faces close the surface: the divergence theorem gives the volume exactly
    vol = np.einsum("ij,ij->i", p[:, 0], n).sum() / 6.0
    assert abs(vol - 1e-9) < 1e-12 * 1e-9 * 1e3


def test_symmetry_plane_faces_are_not_contact_surfaces():
    model = _model(seed=None)
    x = model.x0.reshape(-1, 3)
    tri = oriented_surface_triangles(model)
    on = symmetry_plane_triangles(x, tri, [Symmetry(0), Symmetry(2)], 1e-3)
    # a 3 x 3 grid face has 18 triangles: the faces x = 0 and z = 0
    assert on.sum() == 36
    c = x[tri[on]]
    assert np.all((np.abs(c[..., 0]).max(axis=1) < 1e-15) | (np.abs(c[..., 2]).max(axis=1) < 1e-15))
