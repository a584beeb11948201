"""Synthetic photographs of an irregular grain (a union of ellipsoids) and its volume."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem_grains import theory
from fem_grains.errors import InputError
from fem_grains.imaging.synthetic_photographs import (irregular_grain, render_photographs, render_union_photographs,
                                                      tilted_rotation, union_volume)

PX = 8e-6


def test_one_ellipsoid_renders_as_the_analytic_photograph():
    """A union of one ellipsoid is the ellipsoid: its sub-pixel coverage (4 x 4) agrees with the
    analytic one (exact along rows) to the sub-sampling error, a fraction of an edge pixel."""
    A = theory.ellipsoid_matrix([0.3e-3, 0.2e-3, 0.15e-3], tilted_rotation(30.0, 20.0))
    angles = np.array([0.0, 0.7, 2.0])
    a = render_photographs(A, angles, PX, (96, 110), noise=0.0, quantise=False, supersample=16)
    b = render_union_photographs([(A, np.zeros(3))], angles, PX, (96, 110), noise=0.0, quantise=False, supersample=8)
    cover_a, cover_b = (a - 40.0) / 160.0, (b - 40.0) / 160.0
    assert np.abs(cover_a - cover_b).max() < 0.15  # one edge pixel, 8 x 8 sub-pixels
    assert cover_b.sum() == pytest.approx(cover_a.sum(), rel=2e-3)  # the silhouette areas


def test_union_volume_and_the_irregular_grain():
    a = np.array([0.3e-3, 0.2e-3, 0.15e-3])
    A = theory.ellipsoid_matrix(a)
    assert union_volume([(A, np.zeros(3))], 5e-6) == pytest.approx(4 / 3 * math.pi * a.prod(), rel=0.01)
    parts = irregular_grain(0.8e-3, n_bumps=4, seed=3)
    assert len(parts) == 5
    v = union_volume(parts, 8e-6)
    v_main = 4 / 3 * math.pi * np.prod([0.5, 0.37, 0.3]) * 0.8e-3**3
    assert v_main < v < 2.0 * v_main  # the bumps add to the main body, overlapping it
    img = render_union_photographs(parts, [0.0, 1.0], PX, (140, 160))
    assert img.shape == (2, 140, 160) and img.min() >= 0 and img.max() <= 255
    for im in img:  # the grain lies inside the frame: a background border
        assert np.median(np.concatenate([im[0], im[-1], im[:, 0], im[:, -1]])) < 60
    with pytest.raises(InputError, match="n_bumps"):
        irregular_grain(n_bumps=-1)
    with pytest.raises(InputError, match="no ellipsoids"):
        render_union_photographs([], [0.0], PX, (20, 20))
