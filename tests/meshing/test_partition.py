"""Whole grains to ranks by step cost (fem_grains.meshing.partition)."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing.partition import (MAX_IMBALANCE, body_costs, exterior_nodes, grain_partition,
                                          rank_costs)
from tests.conftest import box_arrays


def _row_of_cubes(n_bodies: int, gap: float = 0.0, sizes=None):
    """n cubes (0.5 mm, 3^3 x 6 cells each unless ``sizes`` gives the divisions) along x."""
    xs, cs, bs, off = [], [], [], 0
    for k in range(n_bodies):
        n = 3 if sizes is None else sizes[k]
        x, c = box_arrays(n, 0.5e-3)
        xs.append(x + np.array([k * (0.5e-3 + gap), 0.0, 0.0]))
        cs.append(c + off)
        bs.append(np.full(len(c), k + 1, np.int32))
        off += len(x)
    return np.concatenate(xs), np.concatenate(cs), np.concatenate(bs)


def test_exterior_nodes_of_one_and_two_tets():
    assert exterior_nodes(np.array([[0, 1, 2, 3]])).tolist() == [0, 1, 2, 3]
    # two tets sharing the face (1, 2, 3): every node is still on the exterior
    assert exterior_nodes(np.array([[0, 1, 2, 3], [4, 1, 2, 3]])).tolist() == [0, 1, 2, 3, 4]
    # a cube of 3^3 x 6 cells: 4^3 nodes, 2^3 interior
    x, c = box_arrays(3, 1.0)
    assert len(exterior_nodes(c)) == 64 - 8


def test_costs_count_cells_surface_and_facing_nodes():
    x, c, b = _row_of_cubes(3)
    bc = body_costs(x, c, b, reach=1e-6)
    assert bc.cells.tolist() == [162, 162, 162] and bc.surface.tolist() == [56, 56, 56]
    # touching faces (x = 0.5 mm, 1.0 mm): 16 nodes per face face a node of the neighbour
    assert bc.candidates.tolist() == [16, 32, 16]
    far = body_costs(*_row_of_cubes(3, gap=0.1e-3), reach=1e-6)
    assert far.candidates.tolist() == [0, 0, 0]


def test_whole_bodies_in_compact_balanced_blocks():
    x, c, b = _row_of_cubes(8)
    dest = grain_partition(x, c, b, 2)
    for body in range(1, 9):
        assert len(np.unique(dest[b == body])) == 1  # whole bodies
    per_body = np.array([dest[b == body][0] for body in range(1, 9)])
    # a row of equal cubes: the first four on one rank, the last four on the other (compact)
    assert per_body.tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    dest4 = grain_partition(x, c, b, 4)
    per4 = np.array([dest4[b == body][0] for body in range(1, 9)])
    assert per4.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    load = rank_costs(body_costs(x, c, b), per4)["cost"]
    assert max(load) <= MAX_IMBALANCE * np.mean(load)


def test_unbalanceable_bodies_fall_back():
    x, c, b = _row_of_cubes(3, sizes=[6, 2, 2])  # one body of 1296 cells, two of 48
    assert grain_partition(x, c, b, 2) is None
    x, c, b = _row_of_cubes(2)
    assert grain_partition(x, c, b, 3) is None  # fewer bodies than ranks
    assert grain_partition(x, c, b, 1).tolist() == [0] * len(c)
    with pytest.raises(InputError):
        grain_partition(x, c, b, 0)
