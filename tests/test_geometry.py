"""Neutral geometry (fem_grains.geometry): input checks, triangle and vertex areas.

The closest-point routines are tested against brute force in tests/solver/contact/test_contact_geometry.py.
"""

import numpy as np
import pytest

from fem_grains import geometry as geom
from fem_grains.errors import InputError
from fem_grains.solver.contact import node_areas


def _octahedron():
    x = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    tri = np.array([(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)])
    return x, tri


def test_triangle_and_vertex_areas_of_an_octahedron():
    x, tri = _octahedron()
    # each face is equilateral with edge sqrt(2): area sqrt(3)/4 * 2 = sqrt(3)/2
    a = geom.triangle_areas(x, tri)
    assert np.allclose(a, np.sqrt(3) / 2, rtol=1e-14)
    # every vertex has 4 faces: 4/3 of a face each; the lumping keeps the total
    v = geom.vertex_areas(x, tri)
    assert np.allclose(v, 4 * np.sqrt(3) / 6, rtol=1e-14)
    assert v.sum() == pytest.approx(a.sum(), rel=1e-14)
    # the contact's node areas are the same lumping, at the nodes asked for
    assert np.array_equal(node_areas(x, tri, [4, 0]), v[[4, 0]])


def test_a_vertex_in_no_triangle_has_zero_area():
    x, tri = _octahedron()
    x = np.vstack([x, [5.0, 5.0, 5.0]])
    assert geom.vertex_areas(x, tri)[-1] == 0.0


def test_validate_points_and_index_name_the_array():
    p = geom.validate_points([[0, 0, 0], [1, 2, 3]], "probe")
    assert p.dtype == np.float64 and p.flags.c_contiguous and p.shape == (2, 3)
    with pytest.raises(InputError, match=r"probe must have shape \(n, 3\)"):
        geom.validate_points(np.zeros((2, 2)), "probe")
    with pytest.raises(InputError, match="probe contains NaN"):
        geom.validate_points([[0, np.nan, 0]], "probe")
    assert geom.validate_index([0, 2], "ids", 3).dtype == np.int64
    with pytest.raises(InputError, match="ids must hold integers"):
        geom.validate_index([0.5], "ids", 3)
    with pytest.raises(InputError, match=r"ids has indices outside \[0, 3\)"):
        geom.validate_index([0, 3], "ids", 3)
    with pytest.raises(InputError, match="ids must be 2-dimensional"):
        geom.validate_index([0, 1], "ids", 3, ndim=2)


def test_validate_triangles_accepts_both_forms():
    x, tri = _octahedron()
    xi, ti = geom.validate_triangles((x, tri))
    assert np.array_equal(xi[ti], x[tri])
    xc, tc = geom.validate_triangles(x[tri])
    assert np.array_equal(xc[tc], x[tri])
    with pytest.raises(InputError, match="tri has indices outside"):
        geom.validate_triangles((x, tri + 1))
    with pytest.raises(InputError, match=r"\(m, 3, 3\)"):
        geom.validate_triangles(np.zeros((4, 3)))


def test_validate_vectors():
    assert np.array_equal(geom.validate_unit_vector([0, 0, 2.0], "normal"), [0, 0, 1.0])
    with pytest.raises(InputError, match="normal must not be the zero vector"):
        geom.validate_unit_vector([0, 0, 0], "normal")
    with pytest.raises(InputError, match="point must be a finite 3-vector"):
        geom.validate_vector3([0, np.inf, 0], "point")
    with pytest.raises(InputError, match="point must be a finite 3-vector"):
        geom.validate_vector3([0, 1], "point")
