"""Whole grains to MPI ranks by a cost model of the explicit step (issue 19 item 3).

dolfinx's graph partitioners (SCOTCH, KaHIP, ParMETIS) balance *cells* and take no weights
through its Python layer; they cut grains. The step of a grain assembly costs more than its
cells: every surface node is tracked by the contact search, and a surface node that faces
another grain is a contact candidate (nearest-triangle search, penalty law, friction), which
costs several cells' internal force. A partition that balances cells leaves one rank with more
contact surface than the other, and that rank makes the other wait at every exchange.

:func:`grain_partition` assigns *whole bodies* to ranks:

1. cost of a body b: ``C_b = n_cells + w_s n_surface + w_c n_candidate`` (in units of one
   cell's internal force), with ``n_surface`` its exterior nodes and ``n_candidate`` those
   within ``reach`` of another body's exterior nodes (the contact candidates at the start);
   the weights :data:`SURFACE_WEIGHT` and :data:`CANDIDATE_WEIGHT` come from the measured
   per-step cost of a J2 cell against the cost per tracked surface node and per candidate
   node (``benchmarks/ranks.py``, ``benchmarks/results/oedometer.json``: ~60 ns per J2 cell,
   ~150-320 ns per candidate node with open contacts, more with closed ones);
2. recursive coordinate bisection of the body centroids: the bodies are sorted along the
   longest extent of the current set and cut where the cumulative cost reaches the share of
   the first half of the ranks, recursively, so that each rank gets a compact block of grains
   (its contact halo is the block's boundary, not the whole sample).

Bodies share no nodes, so a rank holds no ghost nodes at all: the solver's ghost scatters move
nothing, and the only exchange between ranks is the contact halo. Results do not depend on the
partition beyond round-off (the contact search orders its candidates by global ids).

When the bodies are too few or too unequal for whole-body blocks to balance (the largest block
cost above ``max_imbalance`` times the mean), :func:`grain_partition` returns None and the
caller falls back to dolfinx's graph partition (cells balanced, grains cut).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = ["SURFACE_WEIGHT", "CANDIDATE_WEIGHT", "BodyCosts", "body_costs", "grain_partition", "rank_costs"]

#: Cost of tracking one exterior node per step (gather, skin check, halo), in cells' internal force.
SURFACE_WEIGHT = 1.0
#: Extra cost of one contact candidate node per step (search, law, friction), in cells.
CANDIDATE_WEIGHT = 5.0
#: Largest accepted ratio of the most loaded rank's cost to the mean (else: graph partition).
MAX_IMBALANCE = 1.10


@dataclass(frozen=True)
class BodyCosts:
    """Per-body figures of the cost model (arrays ordered as ``ids``)."""

    ids: npt.NDArray[np.int64]
    cells: npt.NDArray[np.int64]
    surface: npt.NDArray[np.int64]
    candidates: npt.NDArray[np.int64]
    centroid: npt.NDArray[np.float64]

    @property
    def cost(self) -> npt.NDArray[np.float64]:
        """C_b = cells + SURFACE_WEIGHT surface + CANDIDATE_WEIGHT candidates (cell units)."""
        return self.cells + SURFACE_WEIGHT * self.surface + CANDIDATE_WEIGHT * self.candidates


def exterior_nodes(cells: npt.NDArray) -> npt.NDArray[np.int64]:
    """Nodes on the exterior triangles (faces used by one tetrahedron only) of a tet mesh."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    if len(cells) == 0:
        return np.zeros(0, np.int64)
    faces = np.sort(cells[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1)
    n = int(cells.max()) + 1
    if n < 2_000_000:  # one int64 key per face (n^3 < 2^63): a plain sort
        key = (faces[:, 0] * n + faces[:, 1]) * n + faces[:, 2]
        _, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    else:
        _, inv, count = np.unique(faces, axis=0, return_inverse=True, return_counts=True)
    return np.unique(faces[count[inv.ravel()] == 1])


def body_costs(x: npt.ArrayLike, cells: npt.ArrayLike, cell_body: npt.ArrayLike,
               reach: float | None = None) -> BodyCosts:
    """Cells, exterior nodes, contact candidate nodes and centroid of every body.

    Parameters
    ----------
    x : (n, 3) float array
        Node coordinates, m.
    cells : (m, 4) int array
        Tetrahedra.
    cell_body : (m,) int array
        Body id of each cell.
    reach : float, optional
        Distance (m) within which an exterior node of another body makes a node a contact
        candidate; default the mean exterior edge length (about one element: the contact's
        search distance plus skin plus the loading's first relative motions).
    """
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    body = np.asarray(cell_body, dtype=np.int64).reshape(-1)
    if len(body) != len(cells):
        raise InputError(f"{len(cells)} cells but {len(body)} body ids")
    ids, inv, n_cells = np.unique(body, return_inverse=True, return_counts=True)
    node_body = np.full(len(x), -1, dtype=np.int64)
    node_body[cells.ravel()] = np.repeat(inv.ravel(), 4)
    surf = exterior_nodes(cells)
    n_surf = np.bincount(node_body[surf], minlength=len(ids))
    if reach is None:
        # mean edge of the exterior: a sample of the cells' edges at surface nodes
        e = np.linalg.norm(x[cells[:, 1]] - x[cells[:, 0]], axis=1)
        reach = float(e.mean()) if len(e) else 0.0
    cand = np.zeros(len(ids), np.int64)
    if len(surf) and reach > 0:
        tree = cKDTree(x[surf])
        pairs = tree.query_pairs(reach, output_type="ndarray")
        if len(pairs):
            b = node_body[surf][pairs]
            other = pairs[b[:, 0] != b[:, 1]].ravel()
            is_cand = np.zeros(len(surf), bool)
            is_cand[other] = True
            cand = np.bincount(node_body[surf][is_cand], minlength=len(ids))
    centroid = np.zeros((len(ids), 3))
    used = node_body >= 0
    for k in range(3):
        centroid[:, k] = np.bincount(node_body[used], x[used, k], minlength=len(ids))
    centroid /= np.maximum(np.bincount(node_body[used], minlength=len(ids)), 1)[:, None]
    return BodyCosts(ids.astype(np.int64), n_cells.astype(np.int64), n_surf.astype(np.int64),
                     cand.astype(np.int64), centroid)


def _bisect(order_idx: npt.NDArray, centroid: npt.NDArray, cost: npt.NDArray, n_parts: int, first: int,
            out: npt.NDArray) -> None:
    """Recursive coordinate bisection of the bodies ``order_idx`` into ranks first..first+n_parts-1."""
    if n_parts == 1 or len(order_idx) <= 1:
        out[order_idx] = first
        return
    c = centroid[order_idx]
    axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
    idx = order_idx[np.lexsort((order_idx, c[:, axis]))]  # ties by body index: deterministic
    k = n_parts // 2
    cum = np.cumsum(cost[idx])
    target = cum[-1] * k / n_parts
    # cut after body j: the cumulative cost closest to the target, at least one body each side
    j = int(np.clip(np.argmin(np.abs(cum - target)), 0, len(idx) - 2))
    _bisect(idx[: j + 1], centroid, cost, k, first, out)
    _bisect(idx[j + 1:], centroid, cost, n_parts - k, first + k, out)


def grain_partition(x: npt.ArrayLike, cells: npt.ArrayLike, cell_body: npt.ArrayLike, n_parts: int,
                    max_imbalance: float = MAX_IMBALANCE) -> npt.NDArray[np.int32] | None:
    """Destination rank of every cell: whole bodies, cost-balanced blocks (module docstring).

    Returns None when ``n_parts`` blocks of whole bodies cannot be balanced within
    ``max_imbalance`` (fewer bodies than ranks, or a body too large): the caller then uses a
    graph partition. ``n_parts == 1`` gives all zeros.
    """
    if n_parts < 1:
        raise InputError(f"n_parts must be >= 1, got {n_parts}")
    body = np.asarray(cell_body, dtype=np.int64).reshape(-1)
    if n_parts == 1:
        return np.zeros(len(body), np.int32)
    bc = body_costs(x, cells, body)
    if len(bc.ids) < n_parts:
        return None
    part = np.zeros(len(bc.ids), np.int32)
    _bisect(np.arange(len(bc.ids)), bc.centroid, bc.cost.astype(np.float64), n_parts, 0, part)
    load = np.bincount(part, bc.cost, minlength=n_parts)
    if load.max() > max_imbalance * load.mean():
        return None
    return part[np.searchsorted(bc.ids, body)].astype(np.int32)


def rank_costs(bc: BodyCosts, part: npt.NDArray) -> dict[str, list[float]]:
    """Per rank: cells, exterior nodes, candidates and cost of the bodies it holds (``part``:
    the rank of each body of ``bc``), for reports."""
    n = int(part.max()) + 1 if len(part) else 1
    return {k: np.bincount(part, v.astype(np.float64), minlength=n).tolist()
            for k, v in (("cells", bc.cells), ("surface_nodes", bc.surface), ("candidate_nodes", bc.candidates),
                         ("cost", bc.cost))}
