"""Exact planar sections of tetrahedra (analysis.sections): areas and outlines against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from fem_grains.analysis.sections import (
    concatenate_sections,
    plane_axes,
    plane_section,
    plot_sections,
    section_areas,
    section_outlines,
)
from fem_grains.errors import InputError

CORNER_TET = (np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]), np.array([[0, 1, 2, 3]]))


def box_mesh(n: int, size=(1.0, 1.0, 1.0), jitter: float = 0.0, seed: int = 0):
    """A box of n^3 cubes, six Kuhn tetrahedra each (a conforming mesh), optionally with the
    interior nodes moved at random (the boundary stays planar)."""
    g = np.linspace(0.0, 1.0, n + 1)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    if jitter:
        rng = np.random.default_rng(seed)
        inner = np.all((x > 1e-9) & (x < 1 - 1e-9), axis=1)
        x[inner] += rng.uniform(-jitter, jitter, (inner.sum(), 3)) / n
    x = x * np.asarray(size)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    cube = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]])
    kuhn = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]]
    cells = []
    for i in range(n):
        for j in range(n):
            for k in range(n):
                corner = idx[i + cube[:, 0], j + cube[:, 1], k + cube[:, 2]]
                cells += [corner[t] for t in kuhn]
    return x, np.array(cells)


def outline_length(sec) -> float:
    seg = section_outlines(sec)
    return float(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum())


@pytest.mark.parametrize("h", [0.1, 0.25, 0.5, 0.9])
def test_corner_tet_horizontal_cut_is_the_exact_triangle(h):
    x, cells = CORNER_TET
    sec = plane_section(x, cells, (0, 0, h), (0, 0, 1))
    assert len(sec) == 1 and sec.n_corners[0] == 3
    # the section at height h is the right triangle of legs 1 - h
    assert section_areas(sec)[0] == pytest.approx((1 - h) ** 2 / 2, rel=1e-13)
    assert outline_length(sec) == pytest.approx((1 - h) * (2 + np.sqrt(2)), rel=1e-13)


def test_corner_tet_quad_cut():
    # x + y = s (0 < s < 1) splits {0, 3} from {1, 2}: a quadrilateral (rectangle in the plane),
    # sides s sqrt(2) (along the edge direction (1,-1,0)) and 1 - s (along z, scaled), area
    # int over the cut of the tetrahedron: sqrt(2) s (1 - s)
    x, cells = CORNER_TET
    s = 0.3
    sec = plane_section(x, cells, (s, 0, 0), (1, 1, 0))
    assert sec.n_corners[0] == 4
    assert section_areas(sec)[0] == pytest.approx(np.sqrt(2) * s * (1 - s), rel=1e-13)


def test_missed_cell_gives_an_empty_section():
    x, cells = CORNER_TET
    sec = plane_section(x, cells, (0, 0, 2.0), (0, 0, 1))
    assert len(sec) == 0 and section_areas(sec).shape == (0,) and section_outlines(sec).shape == (0, 2, 3)


@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_box_sections_area_and_outline(jitter):
    x, cells = box_mesh(4, size=(2.0, 1.0, 1.5), jitter=jitter)
    # a horizontal cut through the interior, one through a layer of nodes (z = 0.75 holds the
    # nodes of the unjittered mesh: the symbolic shift must cut every cell once), a vertical
    # cut, and the oblique plane through the middle
    for z in (0.4, 0.75):
        sec = plane_section(x, cells, (0, 0, z), (0, 0, 1))
        assert section_areas(sec).sum() == pytest.approx(2.0, rel=1e-12)
        assert outline_length(sec) == pytest.approx(6.0, rel=1e-12)
    sec = plane_section(x, cells, (0, 0.5, 0), (0, 1, 0))
    assert section_areas(sec).sum() == pytest.approx(3.0, rel=1e-12)
    assert outline_length(sec) == pytest.approx(7.0, rel=1e-12)
    # the unit cube and x + y + z = 1.5: the regular hexagon of side sqrt(2)/2
    x, cells = box_mesh(3, jitter=jitter, seed=1)
    sec = plane_section(x, cells, (0.5, 0.5, 0.5), (1, 1, 1))
    assert section_areas(sec).sum() == pytest.approx(3 * np.sqrt(3) / 4, rel=1e-12)
    assert outline_length(sec) == pytest.approx(3 * np.sqrt(2), rel=1e-12)
    # every corner lies in the plane
    d = (sec.vertices - 0.5) @ (np.ones(3) / np.sqrt(3))
    assert np.abs(d).max() < 1e-14


def test_outlines_of_two_bodies_and_pieces():
    # two boxes side by side with their own nodes (as two grains): the outline is both
    # perimeters, including the shared face's line twice; cut in two pieces (two "ranks") and
    # joined again with global ids, the result is the same
    x1, c1 = box_mesh(3)
    x2 = x1 + [1.0, 0, 0]
    x = np.concatenate([x1, x2])
    cells = np.concatenate([c1, c1 + len(x1)])
    sec = plane_section(x, cells, (0, 0, 0.37), (0, 0, 1))
    assert section_areas(sec).sum() == pytest.approx(2.0, rel=1e-12)
    assert outline_length(sec) == pytest.approx(8.0, rel=1e-12)
    half = len(cells) // 3
    pieces = [cells[:half], cells[half:]]
    parts = [plane_section(x, p, (0, 0, 0.37), (0, 0, 1)) for p in pieces]
    joined = concatenate_sections(parts, [0, half])
    assert outline_length(joined) == pytest.approx(8.0, rel=1e-12)
    assert np.array_equal(np.sort(joined.cell), np.sort(sec.cell))
    # with ids that differ between the pieces (no global numbering) the cut between them would
    # show as an outline too: longer
    own = [plane_section(x, p, (0, 0, 0.37), (0, 0, 1), node_ids=np.arange(len(x)) + k * len(x))
           for k, p in enumerate(pieces)]
    assert outline_length(concatenate_sections(own)) > 8.0 + 0.1


def test_plane_axes_and_bad_input(tmp_path):
    u, w = plane_axes((0, 1, 0))
    assert np.allclose(u, [1, 0, 0]) and np.allclose(w, [0, 0, 1])
    u, w = plane_axes((0, 0, 2))
    assert np.allclose(u, [1, 0, 0]) and np.allclose(w, [0, 1, 0])
    u, w = plane_axes((1, 0, 0))
    assert np.allclose(u, [0, 1, 0]) and np.allclose(w, [0, 0, 1])
    x, cells = CORNER_TET
    with pytest.raises(InputError, match="normal"):
        plane_section(x, cells, (0, 0, 0), (0, 0, 0))
    with pytest.raises(InputError, match="cells"):
        plane_section(x, cells + 1, (0, 0, 0), (0, 0, 1))
    with pytest.raises(InputError, match="node_ids"):
        plane_section(x, cells, (0, 0, 0), (0, 0, 1), node_ids=[1, 2])
    # the picture of a section
    xb, cb = box_mesh(3)
    sec = plane_section(xb, cb, (0, 0.5, 0), (0, 1, 0))
    values = 1e6 * sec.vertices[:, 0, 2]
    png = plot_sections([{"label": "end", "sections": [("y = 0.5", sec, values)]}], tmp_path / "s.png")
    assert png.stat().st_size > 5000
