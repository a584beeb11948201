"""Shared fixtures: small meshes that build in well under a second."""

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.meshing.primitives import orient_positive


def box_arrays(n: int = 4, size: float = 1e-3, seed: int | None = None):
    """Tetrahedra of a cube [0, size]^3 split into 6 n^3 cells, optionally with jittered nodes."""
    g = np.linspace(0.0, size, n + 1)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    if seed is not None:
        rng = np.random.default_rng(seed)
        interior = np.all((x > 0) & (x < size), axis=1)
        x[interior] += rng.uniform(-0.15, 0.15, (interior.sum(), 3)) * size / n
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    c = idx[:-1, :-1, :-1].ravel()
    corners = [c, c + (n + 1) ** 2, c + (n + 1) ** 2 + (n + 1), c + (n + 1), c + 1, c + (n + 1) ** 2 + 1,
               c + (n + 1) ** 2 + (n + 1) + 1, c + (n + 1) + 1]
    v = np.column_stack(corners)  # hexahedron 0..7 (bottom 0-3, top 4-7)
    tets = np.concatenate([v[:, [0, 1, 2, 6]], v[:, [0, 2, 3, 6]], v[:, [0, 3, 7, 6]],
                           v[:, [0, 7, 4, 6]], v[:, [0, 4, 5, 6]], v[:, [0, 5, 1, 6]]])
    return x, orient_positive(x, tets)


@pytest.fixture
def box_mbm():
    """A jittered unit-millimetre cube as one body on COMM_WORLD."""
    x, cells = box_arrays(4, seed=3)
    return assembly.from_arrays(MPI.COMM_WORLD, x, cells, np.ones(len(cells), np.int32))
