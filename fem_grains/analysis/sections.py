"""Exact planar sections of a tetrahedral mesh, coloured by a cell field (thesis Fig. 3-13).

A plane ``(x - p) . n = 0`` cuts a linear tetrahedron in a triangle (one vertex on one side) or
a quadrilateral (two on each side). Each node gets its signed distance ``d = (x - p) . n``; a
node with ``d >= 0`` counts as above the plane (a symbolic shift of the plane by an
infinitesimal amount: a node lying exactly on it never makes a degenerate cut, and a face lying
in the plane is cut once, by the cell below it). On an edge (i, j) whose ends lie on both sides
the cut point is ``x_i + d_i / (d_i - d_j) (x_j - x_i)`` (exact for P1 geometry: the edge is
straight). The polygon's corners follow from a table of the 16 sign patterns, in cyclic order:
for the 2-2 pattern with {a, b} below and {c, d} above, the edges ac, ad, bd, bc (consecutive
corners share a face of the tetrahedron). Every cell is cut at once (numpy, no per-cell loop).

Each corner is labelled by the mesh edge it lies on (the pair of its nodes' ids). Two cells
sharing a face produce the same polygon edge, so an edge of the section that only one polygon
has lies on the boundary of the cut body: with global node ids (bodies that share no nodes,
as the grains of a :class:`~fem_grains.meshing.assembly.MultiBodyMesh`), these are exactly the
grain outlines in the section, also when the polygons came from several MPI ranks.

Functions: :func:`plane_section` (the polygons), :func:`section_areas`, :func:`section_outlines`,
:func:`plane_axes` / :func:`to_plane` (in-plane coordinates) and :func:`plot_sections` (the
picture: one panel per section and time, colour bar in MPa). Lengths in m, stresses in Pa.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.geometry import validate_points

__all__ = ["PlaneSection", "plane_section", "section_areas", "section_outlines", "plane_axes", "to_plane",
           "concatenate_sections", "plot_sections"]

# the six edges of a tetrahedron as local vertex pairs
_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])


def _pattern_table() -> npt.NDArray[np.int64]:
    """(16, 4, 2) local vertex pairs of the polygon corners per sign pattern (bit k: vertex k
    above); a triangle repeats its last corner; patterns 0 and 15 are not cut (-1)."""
    table = np.full((16, 4, 2), -1, dtype=np.int64)
    for bits in range(1, 15):
        above = [k for k in range(4) if bits >> k & 1]
        below = [k for k in range(4) if not bits >> k & 1]
        if len(above) == 1 or len(below) == 1:
            lone = above[0] if len(above) == 1 else below[0]
            rest = [k for k in range(4) if k != lone]
            table[bits] = [(lone, rest[0]), (lone, rest[1]), (lone, rest[2]), (lone, rest[2])]
        else:
            (a, b), (c, d) = below, above
            table[bits] = [(a, c), (a, d), (b, d), (b, c)]
    return table


_TABLE = _pattern_table()


@dataclass(frozen=True)
class PlaneSection:
    """The polygons of a plane cutting a tetrahedral mesh.

    Attributes
    ----------
    point, normal : (3,) arrays
        The plane (unit normal).
    vertices : (k, 4, 3) array
        Corners of each polygon, m, in cyclic order; a triangle repeats its third corner.
    n_corners : (k,) int array
        3 or 4.
    cell : (k,) int array
        Row of the cut cell in the ``cells`` given.
    edge_nodes : (k, 4, 2) int array
        Node ids (sorted pair) of the mesh edge each corner lies on.
    """

    point: npt.NDArray[np.float64]
    normal: npt.NDArray[np.float64]
    vertices: npt.NDArray[np.float64]
    n_corners: npt.NDArray[np.int64]
    cell: npt.NDArray[np.int64]
    edge_nodes: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.cell)


def _plane(point, normal) -> tuple[npt.NDArray, npt.NDArray]:
    p = np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    if p.shape != (3,) or n.shape != (3,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
        raise InputError(f"a plane needs a finite point and normal of 3 components, got {p.shape} and {n.shape}")
    norm = float(np.linalg.norm(n))
    if not norm > 0:
        raise InputError("the plane's normal must not be zero")
    return p, n / norm


def plane_section(
    x: npt.ArrayLike, cells: npt.ArrayLike, point: npt.ArrayLike, normal: npt.ArrayLike,
    node_ids: npt.ArrayLike | None = None,
) -> PlaneSection:
    """The exact section of P1 tetrahedra by a plane (vectorised over the cells).

    Parameters
    ----------
    x : (n, 3) array
        Node coordinates, m (reference or deformed).
    cells : (m, 4) int array
        Tetrahedra as node rows of ``x``.
    point, normal : (3,) arrays
        A point of the plane and its normal (need not be unit).
    node_ids : (n,) int array, optional
        Ids labelling the nodes in :attr:`PlaneSection.edge_nodes` (e.g. global node numbers
        under MPI, so that sections of several ranks join up); default the row numbers.

    Returns
    -------
    PlaneSection
        One triangle or quadrilateral per cut cell.
    """
    x = validate_points(x, "x")
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 4 or not np.issubdtype(cells.dtype, np.integer):
        raise InputError(f"cells must be an (m, 4) integer array, got {cells.shape} {cells.dtype}")
    if cells.size and (cells.min() < 0 or cells.max() >= len(x)):
        raise InputError("cells refer to nodes outside x")
    ids = np.arange(len(x), dtype=np.int64) if node_ids is None else np.asarray(node_ids, dtype=np.int64)
    if ids.shape != (len(x),):
        raise InputError(f"node_ids must have one id per node ({len(x)}), got shape {ids.shape}")
    p, n = _plane(point, normal)
    d = (x - p) @ n
    dc = d[cells]
    bits = ((dc >= 0) * (1 << np.arange(4))).sum(axis=1)
    cut = np.flatnonzero((bits > 0) & (bits < 15))
    pairs = _TABLE[bits[cut]]  # (k, 4, 2) local vertex pairs
    rows = np.arange(len(cut))[:, None]
    ci = cells[cut]
    ni = ci[rows, pairs[..., 0]]
    nj = ci[rows, pairs[..., 1]]
    di, dj = d[ni], d[nj]
    t = di / (di - dj)  # one end is < 0, the other >= 0: never 0 / 0
    verts = x[ni] + t[..., None] * (x[nj] - x[ni])
    gi, gj = ids[ni], ids[nj]
    edge = np.stack([np.minimum(gi, gj), np.maximum(gi, gj)], axis=-1)
    n_corners = np.where(np.isin(bits[cut], (3, 5, 6, 9, 10, 12)), 4, 3)
    return PlaneSection(point=p, normal=n, vertices=verts, n_corners=n_corners.astype(np.int64),
                        cell=cut.astype(np.int64), edge_nodes=edge)


def concatenate_sections(parts: list[PlaneSection], offsets: list[int] | None = None) -> PlaneSection:
    """One section from the sections of several pieces of one mesh (e.g. MPI ranks): the
    polygons one after another, ``cell`` shifted by ``offsets`` (default 0 each)."""
    if not parts:
        raise InputError("concatenate_sections needs at least one section")
    off = [0] * len(parts) if offsets is None else list(offsets)
    return PlaneSection(
        point=parts[0].point, normal=parts[0].normal,
        vertices=np.concatenate([s.vertices.reshape(-1, 4, 3) for s in parts]),
        n_corners=np.concatenate([s.n_corners for s in parts]).astype(np.int64),
        cell=np.concatenate([s.cell + o for s, o in zip(parts, off)]).astype(np.int64),
        edge_nodes=np.concatenate([s.edge_nodes.reshape(-1, 4, 2) for s in parts]).astype(np.int64))


def section_areas(section: PlaneSection) -> npt.NDArray[np.float64]:
    """Area of each polygon, m^2 (half the norm of sum_k v_k x v_(k+1); a repeated corner adds
    nothing)."""
    v = section.vertices
    cross = np.cross(v, np.roll(v, -1, axis=1)).sum(axis=1)
    return 0.5 * np.linalg.norm(cross, axis=1)


def section_outlines(section: PlaneSection) -> npt.NDArray[np.float64]:
    """Edges of the section that only one polygon has: the outlines of the cut bodies.

    Returns
    -------
    (e, 2, 3) array
        Segments (two end points each), m.
    """
    k = len(section)
    if k == 0:
        return np.zeros((0, 2, 3))
    e = section.edge_nodes  # (k, 4, 2)
    a, b = e, np.roll(e, -1, axis=1)
    real = ~np.all(a == b, axis=2)  # the repeated corner of a triangle gives no edge
    # an edge of the section: the unordered pair of its two corner keys (each a node pair)
    first = (a[..., 0] < b[..., 0]) | ((a[..., 0] == b[..., 0]) & (a[..., 1] <= b[..., 1]))
    lo = np.where(first[..., None], a, b)
    hi = np.where(first[..., None], b, a)
    keys = np.concatenate([lo, hi], axis=2)[real]  # (q, 4)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    once = counts[inverse.ravel()] == 1
    v = section.vertices
    seg = np.stack([v, np.roll(v, -1, axis=1)], axis=2)[real]  # (q, 2, 3)
    return seg[once]


def plane_axes(normal: npt.ArrayLike) -> tuple[npt.NDArray, npt.NDArray]:
    """Two orthonormal in-plane axes for drawing a section: the first is x (y when the normal
    is along x), the second z (y when the normal is along z), made orthogonal to the first.
    Vertical sections are drawn with z up, a horizontal one in x-y."""
    _, n = _plane(np.zeros(3), normal)
    e = np.eye(3)

    def inplane(v):
        w = v - (v @ n) * n
        return w, float(np.linalg.norm(w))

    u, nu = inplane(e[0])
    if nu < 1e-6:
        u, nu = inplane(e[1])
    u = u / nu
    w, nw = inplane(e[2])
    if nw < 1e-6:
        w = e[1] - (e[1] @ n) * n
    w = w - (w @ u) * u
    return u, w / np.linalg.norm(w)


def to_plane(points: npt.ArrayLike, point: npt.ArrayLike, axes: tuple[npt.NDArray, npt.NDArray]) -> npt.NDArray:
    """In-plane coordinates ((..., 3) -> (..., 2)) of points with respect to ``point`` and ``axes``."""
    q = np.asarray(points, dtype=np.float64) - np.asarray(point, dtype=np.float64)
    return np.stack([q @ axes[0], q @ axes[1]], axis=-1)


def plot_sections(
    frames: list[dict], path: str | Path, title: str = "", clip_percentile: float = 99.0,
    length_unit: tuple[str, float] = ("mm", 1e3),
) -> Path:
    """Sections coloured by a cell value (von Mises stress), one row per time (Fig. 3-13).

    Parameters
    ----------
    frames
        One dict per time: ``label`` (row title, e.g. ``"t = 0.5 t_end"``) and ``sections``: a
        list of ``(name, PlaneSection, values)`` with ``values`` (k,) Pa, one per polygon.
    path
        The PNG written.
    clip_percentile
        The colour scale (shared by every panel) ends at this percentile of all polygon values
        (the peak cells at the contacts would otherwise darken every grain); the colour bar says
        so and gives the maximum.
    length_unit
        Axis unit name and factor from m.
    """
    from matplotlib.collections import LineCollection, PolyCollection

    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    if not frames:
        raise InputError("plot_sections needs at least one frame")
    ncol = max(len(f["sections"]) for f in frames)
    allv = np.concatenate([np.asarray(v, dtype=np.float64).ravel() for f in frames for _, _, v in f["sections"]]
                          + [np.zeros(1)])
    vmax_all = float(allv.max())
    vmax = float(np.percentile(allv, clip_percentile)) if allv.size else 0.0
    vmax = vmax if vmax > 0 else (vmax_all if vmax_all > 0 else 1.0)
    unit, scale = length_unit
    origin = np.zeros(3)  # in-plane coordinates of the points themselves: axis-aligned cuts show x, y, z
    # panel c shows the c-th section of every frame: its box holds them all
    widths, heights, boxes = [], [], []
    for c in range(ncol):
        pts = [to_plane(sec.vertices.reshape(-1, 3), origin, plane_axes(sec.normal)) * scale
               for f in frames if c < len(f["sections"]) for _, sec, _ in [f["sections"][c]] if len(sec)]
        uv = np.concatenate(pts) if pts else np.zeros((1, 2))
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        pad = 0.03 * float((hi - lo).max() or 1.0)
        boxes.append((lo - pad, hi + pad))
        widths.append(float(hi[0] - lo[0] + 2 * pad) or 1.0)
        heights.append(float(hi[1] - lo[1] + 2 * pad) or 1.0)
    row_h = 3.2
    fig_w = sum(row_h * w / max(heights) for w in widths) + 1.6
    fig, axes = plt.subplots(len(frames), ncol, figsize=(min(fig_w, 16), row_h * len(frames) + 0.6),
                             squeeze=False, gridspec_kw={"width_ratios": widths})
    # a fixed layout (matplotlib's constrained layout doubles the drawing time)
    fig.subplots_adjust(left=0.07, right=0.84, bottom=0.06, top=0.92 if title else 0.95, hspace=0.45, wspace=0.25)
    cmap = plt.get_cmap("jet")
    norm = plt.Normalize(0.0, vmax / 1e6)
    for r, frame in enumerate(frames):
        for c in range(ncol):
            ax = axes[r, c]
            if c >= len(frame["sections"]):
                ax.axis("off")
                continue
            name, sec, values = frame["sections"][c]
            ax_uv = plane_axes(sec.normal)
            if len(sec):
                poly = to_plane(sec.vertices, origin, ax_uv) * scale
                pc = PolyCollection(poly, array=np.asarray(values) / 1e6, cmap=cmap, norm=norm, edgecolors="face",
                                    linewidths=0.2)
                ax.add_collection(pc)
                seg = to_plane(section_outlines(sec), origin, ax_uv) * scale
                ax.add_collection(LineCollection(seg, colors="k", linewidths=0.6))
            lo, hi = boxes[c]
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_aspect("equal")
            ax.set_facecolor("0.93")
            ax.tick_params(labelsize=7)
            lab = ("xyz"[int(np.argmax(np.abs(ax_uv[0])))], "xyz"[int(np.argmax(np.abs(ax_uv[1])))])
            ax.set_xlabel(f"{lab[0]} ({unit})", fontsize=8)
            ax.set_ylabel(f"{lab[1]} ({unit})", fontsize=8)
            peak = float(np.max(values)) / 1e6 if len(values) else 0.0
            ax.set_title(f"{frame.get('label', '')}  {name}\npeak {peak:.3g} MPa", fontsize=8)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    cax = fig.add_axes((0.87, 0.12, 0.02, 0.76))
    cb = fig.colorbar(sm, cax=cax, extend="max" if vmax_all > vmax else "neither")
    cb.set_label(f"von Mises stress (MPa)\nscale to the {clip_percentile:g}th percentile, max {vmax_all / 1e6:.3g} MPa",
                 fontsize=8)
    cb.ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)
