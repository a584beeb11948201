"""The resting face of a grain on a platen: the convex hull's stable face reached by rolling downhill."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.workflow.resting_position import resting_face


def _box(a, b, c, n=4):
    """Surface points of the box [0, a] x [0, b] x [0, c] (a grid on every face)."""
    g = np.linspace(0.0, 1.0, n)
    pts = []
    for i in range(3):
        u, v = np.meshgrid(g, g, indexing="ij")
        for side in (0.0, 1.0):
            p = np.zeros((u.size, 3))
            j, k = [m for m in range(3) if m != i]
            p[:, i], p[:, j], p[:, k] = side, u.ravel(), v.ravel()
            pts.append(p)
    return np.unique(np.concatenate(pts), axis=0) * np.array([a, b, c])


def _rot_x(deg):
    t = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])


def test_a_box_put_down_on_a_face_stays_there():
    x = _box(3.0, 2.0, 1.0)
    f = resting_face(x, x.mean(axis=0))
    assert np.allclose(f.normal, [0, 0, -1], atol=1e-12)
    assert f.rolls == 0 and f.rotation_deg == pytest.approx(0.0, abs=1e-9)
    assert f.point[2] == pytest.approx(0.0)


@pytest.mark.parametrize("tilt, expected", [(30.0, (0.0, 0.0, -1.0)), (-30.0, (0.0, 0.0, -1.0)),
                                            (60.0, (0.0, 0.0, -1.0)), (70.0, (0.0, -1.0, 0.0))])
def test_a_tilted_box_tips_over_its_lowest_edge(tilt, expected):
    """A box 1 wide (x), 2 deep (y), 1 high (z) tilted by ``tilt`` about x lands on an edge; its
    centroid, seen from that edge, lies 26.57 deg = atan(0.5 / 1) above the bottom face: for a tilt
    below 63.43 deg the vertical through it falls on the bottom face's side, and the box falls back
    onto that face (turning by the tilt, even at 60 deg, where the front face is closer to
    horizontal); beyond, it falls onto the front face (turning by 90 - tilt)."""
    R = _rot_x(tilt)
    x = _box(1.0, 2.0, 1.0) @ R.T  # the grain turned; gravity -z in the world = R^T (-z) in the grain
    down = R.T @ np.array([0.0, 0.0, -1.0])
    # the same in the grain's own frame: turned points, or unturned points with turned gravity
    f = resting_face(_box(1.0, 2.0, 1.0), np.array([0.5, 1.0, 0.5]), down)
    f_world = resting_face(x, np.array([0.5, 1.0, 0.5]) @ R.T)
    assert np.allclose(f.normal, expected, atol=1e-9)
    assert f_world.rotation_deg == pytest.approx(f.rotation_deg, abs=1e-9)
    assert f.rotation_deg == pytest.approx(math.degrees(math.acos(np.clip(np.dot(expected, down), -1, 1))), abs=1e-9)


def test_rolling_goes_downhill_to_a_stable_face():
    """A flat triangular prism (a wedge) stood on its sharp edge: the centroid drops at every roll
    and the final face holds the centroid's projection."""
    rng = np.random.default_rng(1)
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 1.5]])
    x = np.concatenate([np.column_stack([tri, np.full(3, z)]) for z in (0.0, 1.0)])[:, [0, 2, 1]]
    x = x @ np.linalg.qr(rng.standard_normal((3, 3)))[0].T
    c = x.mean(axis=0)
    f = resting_face(x, c)
    assert all(b < a for a, b in zip(f.heights, f.heights[1:]))
    assert f.stable_margin >= 0.0
    # stable: the centroid's foot on the plane lies inside the face (its distance to the face equals
    # the smallest distance over the faces that the projection lies in)
    assert f.heights[-1] == pytest.approx(-(f.normal @ c - f.normal @ f.point))


def test_bad_input():
    with pytest.raises(InputError, match="at least 4"):
        resting_face(np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(InputError, match="flat"):
        resting_face(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]), np.zeros(3))
    with pytest.raises(InputError, match="outside"):
        resting_face(_box(1, 1, 1), np.array([5.0, 0.5, 0.5]))
    with pytest.raises(InputError, match="non-zero"):
        resting_face(_box(1, 1, 1), np.full(3, 0.5), down=(0, 0, 0))
