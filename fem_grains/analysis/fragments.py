"""Fragments of broken grains: connected pieces of the cells that remain after erosion (App. C).

A grain whose damaged cells are eroded (:mod:`fem_grains.solver.materials.damage`) may split;
its fragments are the connected components of its remaining cells, two cells being connected
when they share a face. The count is made on rank 0 from global node numbers, so that it does
not depend on the number of ranks, and a model cut by symmetry planes counts each piece with
its mirror images.
"""

from __future__ import annotations

import numpy as np

__all__ = ["count_fragments"]


def count_fragments(model, eroded_owned: np.ndarray, planes: tuple[int, ...] = (), tol: float = 1e-9) -> dict:
    """Connected pieces of the remaining cells (face neighbours), counted for the whole body.

    Cells are gathered to rank 0 by global node numbers (so the count does not depend on the
    number of ranks). ``planes`` are the axes of the model's symmetry planes through the origin
    (``(0, 1, 2)``: an octant): a piece with faces on k of them stands for 2^(m - k) pieces of the
    whole body (m = len(planes); its mirror images join it across those planes). Returns
    ``{"fragments", "octant_pieces", "sizes", "body"}`` (``octant_pieces``: pieces of the model
    itself; sizes: their cell counts, largest first; ``body``: the grain id of each piece), the
    same on every rank. Pieces never join across grains (only cells that share a face join).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    comm = model.comm
    imap = model.V.dofmap.index_map
    gnodes = imap.local_to_global(np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32))
    keep = eroded_owned == 0.0
    cells_g = gnodes[model.cells[keep]].astype(np.int64)
    body_l = np.asarray(model.cell_body)[keep]
    x = model.x0.reshape(-1, 3)
    xc = x[model.cells[keep]]  # (k, 4, 3)
    parts = comm.gather((cells_g, xc, body_l), root=0)
    out = None
    if comm.rank == 0:
        cg = np.concatenate([p[0] for p in parts])
        xg = np.concatenate([p[1] for p in parts])
        bg = np.concatenate([p[2] for p in parts])
        n = len(cg)
        if n == 0:
            out = {"fragments": 0, "octant_pieces": 0, "sizes": [], "body": []}
        else:
            faces = np.sort(np.concatenate([cg[:, [1, 2, 3]], cg[:, [0, 2, 3]], cg[:, [0, 1, 3]], cg[:, [0, 1, 2]]]),
                            axis=1)
            owner = np.tile(np.arange(n), 4)
            order = np.lexsort(faces.T[::-1])
            fs, ow = faces[order], owner[order]
            same = np.all(fs[1:] == fs[:-1], axis=1)
            a, b = ow[:-1][same], ow[1:][same]
            g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
            k, lab = connected_components(g, directed=False)
            # symmetry planes touched: a face whose three nodes lie on the plane
            touched = np.zeros((k, 3), bool)
            # a canonical order: pieces by their smallest global node (rank-count independent)
            first = np.full(k, np.iinfo(np.int64).max)
            np.minimum.at(first, lab, cg.min(axis=1))
            rank_of = np.argsort(np.argsort(first))
            lab = rank_of[lab]
            size = np.max(np.abs(xg))
            face_nodes = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]
            for fn in face_nodes:
                fx = xg[:, fn, :]
                for axis in planes:
                    on = np.all(np.abs(fx[:, :, axis]) <= tol * size, axis=1)
                    touched[lab[on], axis] = True
            mult = 2.0 ** (len(planes) - touched.sum(axis=1))
            sizes = np.bincount(lab, minlength=k)
            body = np.zeros(k, np.int64)
            body[lab] = bg
            out = {"fragments": int(round(mult.sum())), "octant_pieces": int(k),
                   "sizes": sorted((int(s) for s in sizes), reverse=True), "body": body.tolist()}
    return comm.bcast(out, root=0)
