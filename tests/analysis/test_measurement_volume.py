"""Exact solid volume in a measurement volume: tetrahedra clipped against convex half-spaces."""

import math

import numpy as np
import pytest

from fem_grains.analysis.measurement_volume import (clipped_volume, polygon_prism_planes, polygon_prism_volume,
                                                    tetra_volumes)
from fem_grains.errors import InputError
from tests.conftest import box_arrays


def _cube(n=6, size=1.0, seed=None):
    x, c = box_arrays(n, size=size, seed=seed)
    return x[c]


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


def test_tilted_plane_cuts_the_unit_cube_exactly():
    """{x + y + z <= a} in the unit cube, 1 <= a <= 2: a^3/6 - 3 (a - 1)^3 / 6 (every case of a
    cut tetrahedron occurs: the plane crosses the 6 n^3 cells at every angle)."""
    p = _cube(6, seed=2)  # jittered nodes: no vertex on the plane by construction
    n = np.array([[1.0, 1.0, 1.0]]) / math.sqrt(3.0)
    for a in (1.2, 1.5, 1.93):
        exact = a**3 / 6 - 3 * (a - 1) ** 3 / 6
        assert clipped_volume(p, n, [a / math.sqrt(3.0)]) == pytest.approx(exact, rel=1e-13)  # round-off
        # the two sides add to the cube
        assert clipped_volume(p, n, [a / math.sqrt(3.0)]) + clipped_volume(p, -n, [-a / math.sqrt(3.0)]) \
            == pytest.approx(1.0, rel=1e-13)


def test_a_rotated_mesh_covering_the_prism_gives_its_volume():
    """A prism (64 sides + 2 caps) inside a jittered, rotated cube mesh: the clipped solid is the
    prism itself, (n/2) r^2 sin(2 pi/n) h, to round-off; a prism outside the mesh gives 0."""
    rot = _rotation(5)
    p = (_cube(5, size=2.0, seed=1) - 1.0) @ rot.T  # the cube [-1, 1]^3 rotated about its centre
    nrm, off = polygon_prism_planes(0.6, -0.5, 0.55, 64, centre=(0.05, -0.1))
    # the prism rotated with the mesh (normals R n, offsets unchanged): it lies inside the cube
    v = clipped_volume(p, nrm @ rot.T, off)
    assert v == pytest.approx(polygon_prism_volume(0.6, -0.5, 0.55, 64), rel=1e-12)  # round-off
    nrm2, off2 = polygon_prism_planes(0.3, 5.0, 6.0, 16)
    assert clipped_volume(p, nrm2, off2) == 0.0
    assert tetra_volumes(p).sum() == pytest.approx(8.0, rel=1e-12)
    # 64 sides: 0.9984 of the circle (the prism, not the cylinder, is the measurement volume)
    assert polygon_prism_volume(1.0, 0.0, 1.0, 64) / math.pi == pytest.approx(0.99839, abs=1e-5)


def test_clipping_refuses_bad_input():
    with pytest.raises(InputError, match="tetrahedra"):
        clipped_volume(np.zeros((3, 3, 3)), [[0, 0, 1]], [0.0])
    with pytest.raises(InputError, match="finite"):
        clipped_volume(np.full((1, 4, 3), np.nan), [[0, 0, 1]], [0.0])
    with pytest.raises(InputError, match="measurement prism"):
        polygon_prism_planes(1.0, 1.0, 0.5)
