"""Remote contact surfaces under MPI: each rank receives the surface triangles of the other
ranks that lie near its own slave nodes, and keeps them current every step.

The contact search of :class:`~fem_grains.solver.contact.body_contact.BodyContact` works on a compact
*surface node array* per rank: first the rank's slave nodes (owned surface nodes), then the
other nodes of its own surface triangles (ghosts), then the *halo*: nodes of remote triangles
that this rank does not hold. :class:`SurfaceHalo` builds and refreshes the halo:

* at a rebuild (collective; whenever some surface node on any rank has moved more than half
  the skin since the last one), every rank publishes the bounding box of its slave nodes
  inflated by the search distance, sends each other rank the triangles of its own surface
  whose boxes overlap that rank's box (as global node ids and body ids), and answers which of
  their nodes the receiver lacks;
* every step, the owners of those nodes send their current positions and displacement
  increments (6 numbers per halo node, and every rank's rebuild flag on the same exchange), and after the contact law the receiver sends back the
  master-side forces that it put on halo nodes, which the owner adds to its force vector
  before the solver's reverse ghost scatter.

A triangle reaches a rank once: triangles it holds itself win, and among copies that arrive
from several ranks (not possible with dolfinx's unghosted facets, but cheap to guard) the
first is kept; each halo node is served by one rank. Every contact is thus found once, by the
rank that owns its slave node, against the same candidate triangles as in a serial run, in
the same order (triangle ranks from global node ids): the 1- and 2-rank forces agree to
round-off (the order in which contributions are summed).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from mpi4py import MPI
from numba import njit

from fem_grains.solver.contact.node_to_surface import local_index_array
from fem_grains.solver.contact.surface_bins import SurfaceGrid

__all__ = ["SurfaceHalo", "canonical_triangles", "triangle_ranks"]


def canonical_triangles(tri: npt.NDArray, gid: npt.NDArray) -> npt.NDArray[np.int64]:
    """Rotate each triangle (keeping its orientation) so that its lowest global id comes first.

    Parameters
    ----------
    tri : (t, 3) int array
        Triangles as indices into ``gid``.
    gid : (n,) int array
        Global node id of every index.
    """
    tri = np.asarray(tri, dtype=np.int64).reshape(-1, 3)
    if tri.size == 0:
        return tri.copy()
    first = np.argmin(gid[tri], axis=1)
    cols = (first[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(tri, cols, axis=1)


def triangle_ranks(tri_gid: npt.NDArray) -> npt.NDArray[np.int64]:
    """Rank of every triangle in the lexicographic order of its sorted global node ids."""
    k = np.sort(np.asarray(tri_gid, dtype=np.int64).reshape(-1, 3), axis=1)
    order = np.lexsort((k[:, 2], k[:, 1], k[:, 0]))
    rank = np.empty(len(k), dtype=np.int64)
    rank[order] = np.arange(len(k))
    return rank


def _rows_in(sorted_keys: npt.NDArray, keys: npt.NDArray) -> npt.NDArray[np.bool_]:
    """Mask of the rows of ``keys`` (k, 3) present in ``sorted_keys`` (lexsorted (m, 3))."""
    if len(sorted_keys) == 0 or len(keys) == 0:
        return np.zeros(len(keys), dtype=bool)
    a = np.ascontiguousarray(sorted_keys).view([("", np.int64)] * 3).ravel()
    b = np.ascontiguousarray(keys).view([("", np.int64)] * 3).ravel()
    i = np.minimum(np.searchsorted(a, b), len(a) - 1)
    return a[i] == b


@njit(cache=True, nogil=True)
def _add_rows(f, idx, rows):  # pragma: no cover - compiled
    """f[idx[i]] += rows[i] in the order of i (np.add.at's result, without its per-element cost)."""
    for i in range(idx.shape[0]):
        j = idx[i]
        for k in range(3):
            f[j, k] += rows[i, k]


def _lexsorted(keys: npt.NDArray) -> npt.NDArray:
    keys = np.sort(np.asarray(keys, dtype=np.int64).reshape(-1, 3), axis=1)
    return keys[np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))]


class SurfaceHalo:
    """The remote part of one rank's contact surface (see the module docstring).

    Parameters
    ----------
    comm
        The model's communicator.
    gid : (n_s,) int array
        Global node id of each local surface node (compact order: slaves first).
    triangles : (t, 3) int array
        This rank's own surface triangles, as compact local ids.
    tri_body : (t,) int array
        Body id of each of them.
    n_slaves : int
        Number of slave nodes (the first ``n_slaves`` compact ids).
    """

    def __init__(self, comm: MPI.Comm, gid: npt.NDArray, triangles: npt.NDArray, tri_body: npt.NDArray,
                 n_slaves: int):
        self.comm = comm
        self.gid = np.asarray(gid, dtype=np.int64)
        self.n_s = len(self.gid)
        self.tri = local_index_array(np.asarray(triangles).reshape(-1, 3), "surface triangles")
        self.tri_body = np.asarray(tri_body, dtype=np.int64)
        self.n_slaves = int(n_slaves)
        self._gsort = np.argsort(self.gid, kind="stable")
        self._gsorted = self.gid[self._gsort]
        self.halo_gid = np.empty(0, dtype=np.int64)
        self._send_idx = np.empty(0, dtype=np.int64)
        self._send_counts = np.zeros(comm.size, dtype=np.int64)
        self._recv_slots = np.empty(0, dtype=np.int64)
        self._recv_counts = np.zeros(comm.size, dtype=np.int64)
        self.n_rebuilds = 0

    @property
    def n_ext(self) -> int:
        """Rows of the surface node array: local surface nodes plus halo nodes."""
        return self.n_s + len(self.halo_gid)

    @property
    def ext_gid(self) -> npt.NDArray[np.int64]:
        """Global node id of every row of the surface node array."""
        return np.concatenate([self.gid, self.halo_gid])

    def _local_index(self, g: npt.NDArray) -> npt.NDArray[np.int64]:
        """Compact local id of each global id (-1 where this rank holds no such surface node)."""
        if self.n_s == 0:
            return np.full(len(g), -1, dtype=np.int64)
        i = np.minimum(np.searchsorted(self._gsorted, g), self.n_s - 1)
        return np.where(self._gsorted[i] == g, self._gsort[i], -1)

    def rebuild(self, x_surf: npt.NDArray, reach: float) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray, npt.NDArray]:
        """Exchange the triangles near every rank's slaves (collective).

        Parameters
        ----------
        x_surf : (n_s, 3) float array
            Current coordinates of the local surface nodes, m.
        reach : float
            Search distance plus skin, m: triangles whose bounding box comes within ``reach`` of
            a rank's slave box are sent to it.

        Returns
        -------
        triangles : (T, 3) int array
            Own and remote triangles as rows of the new surface node array.
        tri_body : (T,) int array
        tri_rank : (T,) int array
            Canonical rank of each triangle (:func:`triangle_ranks`).
        old_to_new : (n_ext_old,) int array
            New row of every row of the previous surface node array (-1 if it is gone).
        """
        comm = self.comm
        old_gid = self.ext_gid
        tri_gid_own = self.gid[self.tri]
        if comm.size == 1:
            remote_gid = np.empty((0, 3), dtype=np.int64)
            remote_body = np.empty(0, dtype=np.int64)
            self.halo_gid = np.empty(0, dtype=np.int64)
        else:
            remote_gid, remote_body = self._exchange_triangles(x_surf, reach)
        tri_gid = np.concatenate([tri_gid_own, remote_gid])
        tri_body = np.concatenate([self.tri_body, remote_body])
        # rows: own surface nodes, then halo nodes in global-id order
        loc = self._local_index(remote_gid.ravel()).reshape(-1, 3)
        halo_idx = np.searchsorted(self.halo_gid, remote_gid.ravel()).reshape(-1, 3) + self.n_s
        rows_remote = np.where(loc >= 0, loc, halo_idx)
        triangles = np.concatenate([self.tri, rows_remote])
        new_gid = self.ext_gid
        order = np.argsort(new_gid, kind="stable")
        j = np.minimum(np.searchsorted(new_gid[order], old_gid), len(new_gid) - 1)
        old_to_new = np.where(new_gid[order][j] == old_gid, order[j], -1) if len(new_gid) else np.full(len(old_gid), -1)
        self.n_rebuilds += 1
        # rows, bodies and ranks as int32 (the contact keeps these arrays; issue 19 item 4)
        return (local_index_array(triangles, "surface triangles"), local_index_array(tri_body, "tri_body"),
                local_index_array(triangle_ranks(tri_gid), "tri_rank"), old_to_new)

    def _exchange_triangles(self, x_surf: npt.NDArray, reach: float) -> tuple[npt.NDArray, npt.NDArray]:
        comm, rank, size = self.comm, self.comm.rank, self.comm.size
        if self.n_slaves:
            xs = x_surf[: self.n_slaves]
            box = np.concatenate([xs.min(axis=0) - reach, xs.max(axis=0) + reach])
        else:
            box = np.array([np.inf] * 3 + [-np.inf] * 3)
        boxes = np.empty((size, 6))
        comm.Allgather(box, boxes)
        if len(self.tri):
            p = x_surf[self.tri]
            tlo, thi = p.min(axis=1), p.max(axis=1)
            near = [q != rank and np.any(np.all(tlo <= boxes[q, 3:], axis=1) & np.all(thi >= boxes[q, :3], axis=1))
                    for q in range(size)]
        else:
            tlo = thi = np.empty((0, 3))
            near = [False] * size
        # the slave boxes of a rank interleave with the others' parts: the grid cells around its
        # slaves say which of the triangles inside its box it needs (surface_bins)
        corner = np.concatenate([x_surf.min(axis=0), x_surf.max(axis=0)]) if len(x_surf) else box
        grid = SurfaceGrid(comm, np.minimum(box[:3], corner[:3]), np.maximum(box[3:], corner[3:]), reach,
                           float(np.max(thi - tlo)) if len(tlo) else 0.0)
        mine = grid.node_cells(x_surf[: self.n_slaves], reach)
        wanted = comm.alltoall(near)  # q wants my cells when its triangles come near my box
        cells_of = comm.alltoall([mine if w else None for w in wanted])
        outgoing = []
        for q in range(size):
            if not near[q]:
                outgoing.append(None)
                continue
            sel = grid.triangles_touching(tlo, thi, cells_of[q])
            outgoing.append((self.gid[self.tri[sel]], self.tri_body[sel]) if sel.any() else None)
        incoming = comm.alltoall(outgoing)
        gids, bodies, source = [], [], []
        for p_, msg in enumerate(incoming):
            if msg is not None:
                gids.append(msg[0])
                bodies.append(msg[1])
                source.append(np.full(len(msg[1]), p_, dtype=np.int64))
        if not gids:
            remote_gid, remote_body, src = np.empty((0, 3), np.int64), np.empty(0, np.int64), np.empty(0, np.int64)
        else:
            remote_gid, remote_body, src = np.concatenate(gids), np.concatenate(bodies), np.concatenate(source)
        # drop triangles this rank holds itself, and repeated copies (first source wins)
        # (the sorted keys of the own triangles are made here, at the rare rebuilds, not kept:
        # 48 bytes a triangle, issue 19 item 4)
        keep = ~_rows_in(_lexsorted(self.gid[self.tri]), remote_gid)
        keys = np.sort(remote_gid, axis=1)
        _, first = np.unique(keys, axis=0, return_index=True) if len(keys) else (None, np.empty(0, np.int64))
        uniq = np.zeros(len(keys), dtype=bool)
        uniq[first] = True
        keep &= uniq
        remote_gid, remote_body, src = remote_gid[keep], remote_body[keep], src[keep]
        # halo nodes: nodes of remote triangles this rank lacks, each served by the first
        # (lowest) rank that sent one of its triangles
        g = remote_gid.ravel()
        s = np.repeat(src, 3)
        lack = self._local_index(g) < 0
        g, s = g[lack], s[lack]
        order = np.lexsort((s, g))
        g, s = g[order], s[order]
        first_of = np.ones(len(g), dtype=bool)
        first_of[1:] = g[1:] != g[:-1]
        self.halo_gid = g[first_of]
        server = s[first_of]
        # ask each server for its nodes; it answers with its compact ids to send every step
        requests = [self.halo_gid[server == p_] for p_ in range(size)]
        asked = comm.alltoall(requests)
        send = [self._local_index(a) if a is not None and len(a) else np.empty(0, np.int64) for a in asked]
        if any(np.any(sidx < 0) for sidx in send):
            raise RuntimeError("surface exchange: a rank asked for a node it was not sent")
        self._send_idx = np.concatenate(send) if send else np.empty(0, np.int64)
        self._send_counts = np.array([len(sidx) for sidx in send], dtype=np.int64)
        self._recv_slots = np.concatenate([np.flatnonzero(server == p_) for p_ in range(size)]) + self.n_s
        self._recv_counts = np.array([len(r) for r in requests], dtype=np.int64)
        return remote_gid, remote_body

    def update(self, x: npt.NDArray, du: npt.NDArray, flag: bool = False) -> bool:
        """Fill the halo rows of ``x`` and ``du`` ((n_ext, 3) each) from their owners (collective).

        ``flag`` rides on the same exchange (one number to every rank, its own included, after
        the rows it gets): the return value is the logical or of every rank's flag (the
        candidate-list rebuild decision), so that the decision costs no reduction of its own.
        """
        return self.finish_update(self.start_update(x, du, flag), x, du)

    def start_update(self, x: npt.NDArray, du: npt.NDArray, flag: bool = False):
        """:meth:`update` without waiting: the owned rows are sent (a non-blocking alltoallv);
        :meth:`finish_update` with the returned handle waits and fills the halo rows."""
        if self.comm.size == 1:
            return bool(flag)
        rows = np.concatenate([x[self._send_idx], du[self._send_idx]], axis=1).ravel()
        send = 6 * self._send_counts
        sbuf = np.insert(rows, np.cumsum(send), 1.0 if flag else 0.0)
        recv = 6 * self._recv_counts + 1
        rbuf = np.empty(int(recv.sum()))
        req = self.comm.Ialltoallv([sbuf, send + 1], [rbuf, recv])
        return req, sbuf, rbuf, recv

    def finish_update(self, handle, x: npt.NDArray, du: npt.NDArray) -> bool:
        """Wait for the exchange :meth:`start_update` began; fill the halo rows of ``x`` and
        ``du``; returns the logical or of every rank's flag."""
        if self.comm.size == 1:
            return bool(handle)
        req, _, rbuf, recv = handle
        req.Wait()
        flags = np.cumsum(recv) - 1
        any_flag = bool(np.any(rbuf[flags] != 0.0))
        data = np.delete(rbuf, flags).reshape(-1, 6)
        x[self._recv_slots] = data[:, :3]
        du[self._recv_slots] = data[:, 3:]
        return any_flag

    def return_forces(self, f: npt.NDArray) -> None:
        """Send the forces on halo rows of ``f`` (n_ext, 3) to their owners and add what this
        rank receives into its own rows (collective)."""
        if self.comm.size == 1:
            return
        sbuf = np.ascontiguousarray(f[self._recv_slots])
        rbuf = np.empty((len(self._send_idx), 3))
        self.comm.Alltoallv([sbuf, 3 * self._recv_counts], [rbuf, 3 * self._send_counts])
        _add_rows(f, self._send_idx, rbuf)
