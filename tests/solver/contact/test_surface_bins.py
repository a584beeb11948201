"""The occupancy grid that picks the remote triangles a rank needs (surface_bins.SurfaceGrid).

The grid must be conservative (every triangle whose bounding box overlaps some slave's box
``[x - reach, x + reach]`` is selected: a missed one would be a missed contact) and useful (far
triangles are left out: otherwise every rank holds the whole surface).
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.solver.contact.surface_bins import SurfaceGrid


def _triangles(rng, n, size):
    corner = rng.uniform(0.0, 1.0, (n, 1, 3))
    p = corner + rng.uniform(-size, size, (n, 3, 3))
    return p.min(axis=1), p.max(axis=1)


def test_every_triangle_near_a_slave_is_selected_and_far_ones_are_not():
    rng = np.random.default_rng(3)
    reach = 0.01
    slaves = rng.uniform(0.0, 0.3, (200, 3))  # a corner of the unit box
    tlo, thi = _triangles(rng, 10000, 0.004)
    grid = SurfaceGrid(MPI.COMM_SELF, np.minimum(slaves.min(0), tlo.min(0)), np.maximum(slaves.max(0), thi.max(0)),
                       reach, float(np.max(thi - tlo)))
    sel = grid.triangles_touching(tlo, thi, grid.node_cells(slaves, reach))
    # brute force: a triangle's box overlaps a slave's box
    x = slaves[:, None, :]
    near = np.any(np.all((tlo[None] <= x + reach) & (thi[None] >= x - reach), axis=2), axis=0)
    assert near.sum() > 20
    assert np.all(sel[near])  # conservative
    # useful: nothing farther than a few grid cells from every slave is selected
    gap = np.linalg.norm(np.maximum(np.maximum(tlo[None] - x, x - thi[None]), 0.0), axis=2).min(axis=0)
    assert not np.any(sel & (gap > 2 * np.sqrt(3) * grid.h))
    assert sel.mean() < 0.2


def test_keys_of_boxes_on_cell_faces():
    """Boxes that only touch (share a face) at a grid line are still matched."""
    grid = SurfaceGrid(MPI.COMM_SELF, np.zeros(3), np.ones(3), 0.05, 0.0)
    h = grid.h
    x = np.array([[h - 0.05, 0.5 * h, 0.5 * h]])  # its box ends exactly on the line x = h
    tlo = np.array([[h, 0.4 * h, 0.4 * h]])
    thi = np.array([[h + 0.01, 0.6 * h, 0.6 * h]])
    assert grid.triangles_touching(tlo, thi, grid.node_cells(x, 0.05))[0]
    far = tlo + [3 * h, 0.0, 0.0]
    assert not grid.triangles_touching(far, far + 0.01, grid.node_cells(x, 0.05))[0]
