"""The exterior surface of the cells that remain after some have left the model (erosion, App. C).

When cells leave the model (a ``damage`` cell eroded, :mod:`fem_grains.solver.materials.damage`),
the bodies' contact surfaces are rebuilt from the remaining (*active*) cells: a face of an active
cell is exterior when no other active cell shares it, i.e. its neighbour is eroded or absent.
The newly exposed faces then take part in contact like the original surface (App. C: fragments
that keep touching each other, the platens and the other grains).

Both functions here are collective and independent of the number of ranks:

* :func:`exterior_facets` counts, per facet of the mesh, the active cells around it across
  ranks (one ghosted vector over the facet index map: every rank adds the active cells it owns,
  a reverse scatter sums them at the facet's owner, a forward scatter hands the sums back), so
  that a facet on a rank boundary is exterior exactly when one active cell is left on either
  side, and it is reported by the rank that owns that cell;
* :func:`piece_labels` labels the pieces of the bodies that lost cells: the node-connected
  components of their remaining cells (two cells are in one piece when they share a node: a
  shared node moves with both, so only pieces with no common node are free to separate and
  touch). The components are found on rank 0 from the input node numbers of the mesh
  (``geometry.input_global_indices``, which do not depend on the partition); the piece with the
  body's lowest input node keeps the body id, every other piece gets
  ``base + (its lowest input node)``, so a label does not change when another piece splits.

Cost: a rebuild gathers the cells of the bodies that lost cells to rank 0 (erosion events are
rare; the time loop only counts the eroded cells at its checks). SI units.
"""

from __future__ import annotations

import dolfinx.la
import numpy as np
import numpy.typing as npt

__all__ = ["exterior_facets", "node_input_index", "piece_labels"]


def exterior_facets(mesh, n_cells: int, removed: npt.NDArray[np.bool_]) -> tuple[npt.NDArray, npt.NDArray]:
    """Facets of the active cells that no other active cell shares (collective).

    Parameters
    ----------
    mesh
        The dolfinx tetrahedral mesh.
    n_cells
        Number of owned cells (the first ``n_cells`` local cells).
    removed
        (n_cells,) True for the owned cells that have left the model.

    Returns
    -------
    facets : (k,) int32 array
        Local facet indices, ascending.
    cells : (k,) int32 array
        The owned active cell each facet bounds.
    """
    removed = np.asarray(removed, dtype=bool)
    mesh.topology.create_connectivity(2, 3)
    f2c = mesh.topology.connectivity(2, 3)
    imap = mesh.topology.index_map(2)
    n_f = imap.size_local + imap.num_ghosts
    cell = f2c.array
    facet = np.repeat(np.arange(n_f), np.diff(f2c.offsets)[:n_f])
    # only owned cells count here (their owner counts ghost cells): any ghost mode
    mine = cell < n_cells
    live = np.zeros(len(cell), dtype=bool)
    live[mine] = ~removed[cell[mine]]
    count = dolfinx.la.vector(imap, 1, dtype=np.float64)
    count.array[:] = np.bincount(facet[live], minlength=n_f)[: len(count.array)]
    count.scatter_reverse(dolfinx.la.InsertMode.add)
    count.scatter_forward()
    sel = live & (count.array[facet] == 1.0)
    order = np.argsort(facet[sel], kind="stable")
    return facet[sel][order].astype(np.int32), cell[sel][order].astype(np.int32)


def node_input_index(model) -> npt.NDArray[np.int64]:
    """(n_local,) input index of the mesh node of every local P1 node (partition-independent)."""
    mesh = model.mbm.mesh
    geo = mesh.geometry
    n_cells = len(model.cells)
    out = np.full(len(model.x0) // 3, -1, dtype=np.int64)
    # P1 on a P1 mesh: the dof and geometry layouts of a cell list its vertices in one order
    out[model.cells.ravel()] = np.asarray(geo.input_global_indices, dtype=np.int64)[geo.dofmaps[0][:n_cells].ravel()]
    return out


def piece_labels(model, removed: npt.NDArray[np.bool_], base: int) -> npt.NDArray[np.int64]:
    """(n_local,) contact label of every local node: its body id, or a new id for the nodes of a
    piece split off its body (collective; see the module docstring).

    Parameters
    ----------
    model
        The :class:`~fem_grains.solver.model.DiscreteModel`.
    removed
        (m,) True for the owned cells that have left the model.
    base
        The first label of a split-off piece (above every body id); a piece's label is
        ``base + its lowest input node index``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    comm = model.comm
    removed = np.asarray(removed, dtype=bool)
    labels = np.asarray(model.node_body, dtype=np.int64).copy()
    hit = np.unique(model.cell_body[removed]) if removed.any() else np.zeros(0, np.int64)
    hit = np.unique(np.concatenate(comm.allgather(hit.astype(np.int64)))) if comm.size > 1 else hit.astype(np.int64)
    if len(hit) == 0:
        return labels
    nin = node_input_index(model)
    keep = ~removed & np.isin(model.cell_body, hit)
    cells_in = nin[model.cells[keep]]
    parts = comm.gather((cells_in, model.cell_body[keep].astype(np.int64)), root=0)
    table = None
    if comm.rank == 0 and sum(len(p[1]) for p in parts) == 0:  # the bodies that lost cells are gone
        table = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    elif comm.rank == 0:
        cg = np.concatenate([p[0] for p in parts]).reshape(-1, 4)
        bg = np.concatenate([p[1] for p in parts])
        nodes, inv = np.unique(cg, return_inverse=True)
        inv = inv.reshape(-1, 4)
        n_n, n_c = len(nodes), len(cg)
        # node-cell incidence: nodes joined through the cells they share
        g = coo_matrix((np.ones(4 * n_c), (inv.ravel(), np.repeat(np.arange(n_c), 4) + n_n)),
                       shape=(n_n + n_c, n_n + n_c))
        _, comp = connected_components(g, directed=False)
        comp_node = comp[:n_n]
        node_b = np.empty(n_n, dtype=np.int64)
        node_b[inv.ravel()] = np.repeat(bg, 4)
        low = np.full(comp.max() + 1, np.iinfo(np.int64).max)
        np.minimum.at(low, comp_node, nodes)  # nodes ascending: the lowest input node of each piece
        piece_low = low[comp_node]
        body_low = {}
        for b in np.unique(node_b):
            body_low[int(b)] = int(nodes[node_b == b].min())
        first = np.array([body_low[int(b)] for b in node_b], dtype=np.int64)
        lab = np.where(piece_low == first, node_b, base + piece_low)
        table = (nodes, lab)
    nodes, lab = comm.bcast(table, root=0)
    j = np.minimum(np.searchsorted(nodes, nin), max(len(nodes) - 1, 0))
    found = (nin >= 0) & (nodes[j] == nin) if len(nodes) else np.zeros(len(nin), bool)
    labels[found] = lab[j[found]]
    return labels
