"""Strain-free seating of a meshed sphere packing (meshing.seat_packing)."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing.from_labels import boundary_triangles
from fem_grains.meshing.overlap import closest_on_surface
from fem_grains.meshing.primitives import SphereSpec, mesh_spheres
from fem_grains.meshing.seat_packing import seat_sphere_packing

R, GAP = 0.25e-3, 1e-6


@pytest.fixture(scope="module")
def pair():
    # two spheres 2R + gap apart along a lattice direction, on a platen at z = 0
    d = (2 * R + GAP) / np.sqrt(2.0)
    centres = np.array([[0.0, 0.0, R + GAP], [d, 0.0, R + GAP + d]])
    x, cells, body = mesh_spheres([SphereSpec(R, 0.3, center=tuple(c)) for c in centres])
    return x, cells, body, centres


def _gap(x, cells, body):
    """Smallest signed distance of grain 1's surface nodes to grain 2's surface, and vice versa."""
    tris = boundary_triangles(cells)
    nb = np.zeros(len(x), int)
    nb[cells.ravel()] = np.repeat(body, 4)
    t1, t2 = tris[nb[tris[:, 0]] == 1], tris[nb[tris[:, 0]] == 2]
    d12 = closest_on_surface(x[np.unique(t1)], x, t2)[1]
    d21 = closest_on_surface(x[np.unique(t2)], x, t1)[1]
    return min(d12.min(), d21.min())


def test_contacts_and_platen_closed(pair):
    x, cells, body, c = pair
    g0 = _gap(x, cells, body)
    assert g0 > GAP  # the facets lie inside the spheres: the meshes do not touch
    xn, rep = seat_sphere_packing(x, cells, body, c, R, GAP, z_lo=0.0)
    assert rep["pairs"] == 1 and rep["pairs_seated"] == 1
    g1 = _gap(xn, cells, body)
    # seated nodes lie on the neighbour's facets: zero gap up to the closest-point round-off
    # (relative 1e-12 of R), and no node moved inside the neighbour
    assert abs(g1) < 1e-9 * R
    assert rep["max_move"] <= rep["tolerance"] * 1.01
    assert np.isclose(xn[:, 2].min(), 0.0, atol=1e-15) and rep["nodes_moved_platens"] >= 1
    assert not np.allclose(xn, x) and np.array_equal(x, pair[0])  # a new array, input untouched


def test_bad_tolerance(pair):
    x, cells, body, c = pair
    with pytest.raises(InputError, match="tolerance"):
        seat_sphere_packing(x, cells, body, c, R, GAP, tol=-1.0)
