"""Sphere packings that fill a cylinder (meshing.packings.cylinder_dense_sites) and the
membrane surface around them (meshing.membrane)."""

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.meshing.packings import cylinder_dense_sites


def test_spheres_fill_the_cylinder_without_overlap():
    R, gap = 0.25e-3, 1e-6
    pos, rc, hc = cylinder_dense_sites(30, R, 0.4, aspect=2.0, gap=gap, seed=2)
    assert hc == pytest.approx(4 * rc)
    # the solid fraction asked for, of the cylinder
    assert 30 * 4 / 3 * math.pi * R ** 3 / (math.pi * rc ** 2 * hc) == pytest.approx(0.4)
    r = np.hypot(pos[:, 0], pos[:, 1])
    assert np.all(r + R <= rc - gap * (1 - 1e-9))
    assert np.all(pos[:, 2] - R >= gap * (1 - 1e-9)) and np.all(pos[:, 2] + R <= hc - gap * (1 - 1e-9))
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(30) * 1e9
    assert d.min() >= 2 * R - 1e-3 * R


def test_too_dense_is_refused():
    with pytest.raises(InputError, match="solid fraction"):
        cylinder_dense_sites(30, 0.25e-3, 0.7)


def test_membrane_surface_rings_and_sizes():
    s = cylinder_surface(1e-3, 4e-3, 0.2e-3, z0=1e-3)
    assert s.n_theta == math.ceil(2 * math.pi * 1e-3 / 0.2e-3)
    assert len(s.x) == s.n_theta * s.n_rings and len(s.triangles) == 2 * s.n_theta * (s.n_rings - 1)
    assert np.allclose(s.x[s.bottom, 2], 1e-3) and np.allclose(s.x[s.top, 2], 5e-3)
    assert np.allclose(np.hypot(s.x[:, 0], s.x[:, 1]), 1e-3)


def test_fcc_cylinder_is_a_touching_lattice_inside():
    from fem_grains.meshing.packings import cylinder_fcc_sites

    R, gap = 0.25e-3, 1e-6
    pos, rc, hc = cylinder_fcc_sites(40, R, 2.0, gap)
    assert len(pos) >= 40 and hc == pytest.approx(4 * rc)
    assert np.all(np.hypot(pos[:, 0], pos[:, 1]) + R <= rc + 1e-12)
    assert np.all(pos[:, 2] - R >= gap - 1e-12) and np.all(pos[:, 2] + R <= hc + 1e-12)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos))
    # nearest neighbours exactly 2R + gap apart: jammed once the gaps close
    assert d.min() == pytest.approx(2 * R + gap, rel=1e-9)
