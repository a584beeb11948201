"""The static P1 compliance (issue 16): rigid-body modes of the stiffness, and a clamped column
under a uniform end load (P1 is exact for uniform strain)."""

import numpy as np
import pytest

from fem_grains.solver.static_contact import FlatContactCompliance, p1_stiffness


def _box(n, L):
    """Structured tetrahedral mesh of the cube [0, L]^3 (6 tets per hex, Kuhn split)."""
    g = np.linspace(0, L, n + 1)
    X = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    c = np.stack([idx[:-1, :-1, :-1], idx[1:, :-1, :-1], idx[1:, 1:, :-1], idx[:-1, 1:, :-1],
                  idx[:-1, :-1, 1:], idx[1:, :-1, 1:], idx[1:, 1:, 1:], idx[:-1, 1:, 1:]], -1).reshape(-1, 8)
    kuhn = [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]]
    cells = np.concatenate([c[:, k] for k in kuhn])
    from fem_grains.meshing.primitives import orient_positive

    return X, orient_positive(X, cells)


def test_stiffness_rigid_modes_and_symmetry():
    x, cells = _box(2, 1e-3)
    K = p1_stiffness(x, cells, 70e9, 0.2)
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()
    for mode in (np.tile([1.0, 0, 0], len(x)), np.column_stack([-x[:, 1], x[:, 0], 0 * x[:, 0]]).ravel()):
        assert np.abs(K @ mode).max() <= 1e-9 * abs(K).max() * 1e-3


def test_clamped_column_under_uniform_load():
    L, E = 1e-3, 70e9
    x, cells = _box(3, L)
    base = np.flatnonzero(x[:, 2] == 0.0)
    top = np.flatnonzero(x[:, 2] == L)
    C = FlatContactCompliance(x, cells, E, 0.0, base, top)  # nu = 0: no lateral constraint effect
    # consistent P1 nodal loads of a uniform pressure on the top face: a third of each triangle
    from fem_grains.geometry import vertex_areas
    from fem_grains.meshing.rough_cap import boundary_faces

    tri = boundary_faces(cells)
    tri = tri[np.all(x[tri][:, :, 2] == L, axis=1)]
    area = vertex_areas(x, tri)[top]
    F = 10.0
    w = C(F * area / area.sum())
    np.testing.assert_allclose(w, F * L / (E * L * L), rtol=1e-9)  # F L / (E A), exact
    C.close()
