"""Frictional contact between deformable bodies as a solver :class:`Interaction` (ch. 3.2.3, 4.2).

:class:`BodyContact` wraps the array-level :class:`~fem_grains.solver.contact.SurfaceContact`
(node-to-surface, both ways: every surface node is a slave against the surface triangles of
every other body, the thesis's symmetric "hard contact"; Coulomb friction with an elastic stick
predictor and return to the slip cone) and plugs it into the explicit solver:

* the penalty of each slave node is scaled from the stiffness of the elements under it,
  ``k_i = s E A_i^2 / V_i`` (the same segment stiffness as the rigid platens,
  :class:`~fem_grains.solver.boundaries.platens.RigidPlane`), so that ``k_i / m_i ~ s c^2 / h^2``;
* triangles that lie in a symmetry plane of the solver (cut faces of an octant or quarter mesh)
  are not contact surfaces and are left out of the master surface;
* ``stored`` holds the penalty spring energy now, ``dissipated`` the cumulative frictional
  dissipation; the contact forces are internal (they sum to zero), so ``work`` stays 0 and the
  solver's energy balance reads E_K + E_U + stored + dissipated = W_ext (Eq. 3-6);
* ``pressure`` holds the contact pressure (Pa) of each slave node after every step.

MPI: each rank treats the slave nodes it owns, against its own surface triangles and the
remote ones near them (:class:`~fem_grains.solver.contact.halo.SurfaceHalo`: bounding-box
exchange at every rebuild, positions every step, master-side forces sent back to the owners);
a contact between grains on different ranks is found once, by the owner of its slave node.
The search runs on a compact array of the rank's surface nodes (slaves first), so its cost
does not grow with the interior of the grains.
"""

from __future__ import annotations

import copy

import dolfinx.la
import numpy as np
import numpy.typing as npt
from mpi4py import MPI
from numba import njit

from fem_grains.errors import InputError, check_positive
from fem_grains.geometry import vertex_areas
from fem_grains.solver.contact.broad_phase import SkinTracker
from fem_grains.solver.contact.halo import SurfaceHalo, canonical_triangles
from fem_grains.solver.contact.node_to_surface import SurfaceContact
from fem_grains.solver.contact.penalty import penalty_stiffness
from fem_grains.solver.interaction import Interaction

__all__ = ["BodyContact", "symmetry_plane_triangles", "oriented_surface_triangles", "carry_penalty"]


def symmetry_plane_triangles(x: npt.NDArray, triangles: npt.NDArray, symmetry, size: float) -> npt.NDArray[np.bool_]:
    """Mask of the triangles whose three corners lie on one of the symmetry planes.

    Parameters
    ----------
    x : (N, 3) float array
        Node coordinates, m.
    triangles : (t, 3) int array
        Triangles as node ids.
    symmetry
        Objects with ``axis``, ``value`` and ``tol`` (relative to ``size``), like
        :class:`~fem_grains.solver.time.explicit.Symmetry`.
    size : float
        Model size, m.
    """
    on = np.zeros(len(triangles), dtype=bool)
    for s in symmetry:
        c = x[triangles, s.axis]
        on |= np.all(np.abs(c - s.value) <= s.tol * size, axis=1)
    return on


def carry_penalty(old_nodes: npt.NDArray, old_k: npt.NDArray, nodes: npt.NDArray, k_law: npt.NDArray,
                  k_cap: npt.NDArray) -> npt.NDArray[np.float64]:
    """Penalties after a surface rebuild: a node that was already a contact node keeps its
    ``old_k`` (its spring's energy does not jump); a new one takes the law's ``k_law``, at most
    ``k_cap`` (the largest k / m of the old nodes times its mass: the stable step, estimated with
    the old nodes, stays valid)."""
    k = np.minimum(np.asarray(k_law, dtype=np.float64), k_cap)
    old_nodes = np.asarray(old_nodes, dtype=np.int64)
    order = np.argsort(old_nodes, kind="stable")
    j = np.minimum(np.searchsorted(old_nodes[order], nodes), max(len(old_nodes) - 1, 0))
    if len(old_nodes):
        was = old_nodes[order][j] == nodes
        k[was] = np.asarray(old_k)[order][j[was]]
    return k


def oriented_surface_triangles(model) -> npt.NDArray[np.int64]:
    """Exterior triangles of the model as local node ids, oriented outward from their body.

    The facet tags (or the surface rebuilt after erosion) give the triangles in arbitrary vertex
    order; each is flipped so that its normal ``(b - a) x (c - a)`` points away from the centroid
    of the (remaining) cell it bounds.
    """
    import dolfinx.mesh

    mesh = model.mbm.mesh
    facets, cell = model.surface_facets()  # the facet tags, or the surface rebuilt after erosion
    tris = model.surface_triangles().astype(np.int64)
    if len(facets) == 0:
        return tris.reshape(0, 3)
    geo = dolfinx.mesh.entities_to_geometry(mesh, 3, cell.astype(np.int32))
    centroid = mesh.geometry.x[geo].mean(axis=1)
    x = model.x0.reshape(-1, 3)
    p = x[tris]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.einsum("ij,ij->i", n, p.mean(axis=1) - centroid) < 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return tris


def global_percentile(comm, values: npt.NDArray, q: float) -> float:
    """``np.percentile(all_values, q)`` (linear method, to the bit) of the values spread over the
    ranks of ``comm``, without gathering them: the two order statistics it interpolates are
    found by bisection on the bit patterns of the non-negative float64 values (monotone in the
    value), one allreduce of a count per bisection step (collective; ``values >= 0``)."""
    v = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if v.size and v.min() < 0:
        raise InputError("global_percentile takes non-negative values")
    n = comm.allreduce(v.size)
    if n == 0:
        raise InputError("global_percentile of an empty set")
    bits = np.sort(v.view(np.int64))
    virtual = np.true_divide(q, 100) * (n - 1)  # numpy's 'linear' virtual index
    k = int(np.floor(virtual))
    t = virtual - k

    def kth(k: int) -> float:  # the k-th smallest (0-based) of the global set
        lo, hi = 0, comm.allreduce(int(bits[-1]) if bits.size else 0, op=MPI.MAX)
        while lo < hi:  # smallest pattern with more than k values at or below it
            mid = (lo + hi) // 2
            if comm.allreduce(int(np.searchsorted(bits, mid, side="right"))) > k:
                hi = mid
            else:
                lo = mid + 1
        return float(np.array([lo], dtype=np.int64).view(np.float64)[0])

    a = kth(k)
    b = kth(min(k + 1, n - 1))
    d = b - a
    return float(b - d * (1 - t)) if t >= 0.5 else float(a + d * t)


@njit(cache=True, nogil=True)
def _gather_surface(x0c, u, surf, uc_prev, xc, duc):  # pragma: no cover - compiled
    """Rows of the surface node array from the flat displacement ``u``: position x0 + u, the
    increment since the previous call, and that call's displacement updated."""
    for i in range(surf.shape[0]):
        j = 3 * surf[i]
        for k in range(3):
            v = u[j + k]
            xc[i, k] = x0c[i, k] + v
            duc[i, k] = v - uc_prev[i, k]
            uc_prev[i, k] = v


@njit(cache=True, nogil=True)
def _scatter_surface(f, surf, fc):  # pragma: no cover - compiled
    """Add the forces of the local surface rows to the flat force vector and clear those rows."""
    for i in range(surf.shape[0]):
        j = 3 * surf[i]
        for k in range(3):
            f[j + k] += fc[i, k]
            fc[i, k] = 0.0


class BodyContact(Interaction):
    """Penalty node-to-surface contact with Coulomb friction between the deformable bodies.

    Parameters
    ----------
    name
        Label (prefix of the history columns ``<name>_force``, ``<name>_n_active``,
        ``<name>_max_pressure``, ``<name>_min_gap``).
    mu
        Coulomb coefficient (>= 0; Table 4-1: 0.22), for every pair.
    pairs
        Body pairs that interact, e.g. ``[(1, 2)]``; default every pair of distinct bodies. A
        pair naming a body that is not in the model is an InputError.
    penalty_scale
        Dimensionless s of the normal penalty ``k_i = s E A_i^2 / V_i``.
    tangential_scale
        ``k_t = tangential_scale * k_n`` (the stick spring; it must be much stiffer than the
        Mindlin tangential stiffness of the contact).
    search_radius, skin
        Contact search distance and skin of the candidate list (m); default a quarter of the
        finest surface edges (5th percentile of the edge lengths) each.
    penetration_tol
        Initial interpenetration allowed (m); deeper overlap is an InputError naming the bodies
        and the depth. Default 1e-3 of the mean surface edge.
    force_axis
        Direction along which ``<name>_force`` reports the total compressive force that body
        ``pairs[0][0]`` (or the lowest body id) receives, multiplied by ``force_factor``.
    force_factor
        Symmetry multiplier of the reported force (e.g. 4 for a quarter model).
    """

    hooks = ("apply", "stiffness", "record", "exchange", "surface")
    step_collectives = ("non-blocking alltoallv of the halo's surface positions and increments, with every rank's "
                        "candidate-list rebuild flag, started before the internal force and finished in apply "
                        "(more than one rank; allgather, alltoalls and an alltoallv when the halo is rebuilt)",
                        "alltoallv returning the contact forces on halo nodes to their owners (more than one rank)")

    def __init__(
        self,
        name: str = "contact",
        mu: float = 0.0,
        pairs: list[tuple[int, int]] | None = None,
        penalty_scale: float = 1.0,
        tangential_scale: float = 1.0,
        search_radius: float | None = None,
        skin: float | None = None,
        penetration_tol: float | None = None,
        force_axis: npt.ArrayLike = (0.0, 0.0, 1.0),
        force_factor: float = 1.0,
    ):
        super().__init__()
        self.name = name
        where = f"contact {name!r}"
        self.mu = check_positive(mu, "friction coefficient mu", where, allow_zero=True)
        check_positive(penalty_scale, "penalty_scale", where)
        check_positive(tangential_scale, "tangential_scale", where)
        self.pairs = None if pairs is None else [tuple(int(b) for b in p) for p in pairs]
        if self.pairs is not None and any(len(p) != 2 for p in self.pairs):
            raise InputError(f"contact {name!r}: each pair must name two bodies, got {pairs}")
        self.penalty_scale = float(penalty_scale)
        self.tangential_scale = float(tangential_scale)
        self.search_radius, self.skin, self.penetration_tol = search_radius, skin, penetration_tol
        a = np.asarray(force_axis, dtype=np.float64)
        self.force_axis = a / np.linalg.norm(a)
        self.force_factor = float(force_factor)
        self.contact = None
        self.last = None
        #: spring energy released / created by surface rebuilds (erosion), J, this rank (:meth:`rebuild_surface`)
        self.rebuild_released = 0.0
        self.rebuild_created = 0.0

    # ------------------------------------------------------------------ set-up
    def attach(self, view) -> None:
        """Build the surface arrays, the penalties, the first halo, and check the initial
        configuration (collective); ``view`` is the solver's
        :class:`~fem_grains.solver.interaction.SolverView`."""

        comm = view.comm
        self.comm = comm
        ids = sorted(view.body_ids)
        if self.pairs is not None:
            missing = sorted({b for p in self.pairs for b in p} - set(ids))
            if missing:
                raise InputError(f"contact {self.name!r}: pairs name bodies {missing} that are not in the model "
                                 f"(bodies: {ids})")
            if any(a == b for a, b in self.pairs):
                raise InputError(f"contact {self.name!r}: a pair names the same body twice (no self-contact)")
        x0 = view.x0.reshape(-1, 3)
        tris, slaves, surf, gid, tri_c = self._surface_arrays(view)
        tri_body = view.node_body[tris[:, 0]].astype(np.int64)
        self._view = view
        self._labels = np.asarray(ids, dtype=np.int64)  # contact labels: the bodies, until one splits
        self._label_body = self._labels.copy()
        self.nodes = slaves.astype(np.int32)
        self._surf = surf
        self._x0c = np.ascontiguousarray(x0[surf])
        self.k_n = penalty_stiffness(*view.penalty_geometry(self.nodes), self.penalty_scale)
        if comm.allreduce(len(slaves)) == 0:
            raise InputError(f"contact {self.name!r}: the model has no contact surface")
        edges = np.linalg.norm(x0[tris[:, [1, 2, 0]]] - x0[tris], axis=2).ravel()
        # statistics of the global edge set without gathering it on one rank (issue 19 item 4)
        n_edges = comm.allreduce(len(edges))
        mean_edge = comm.allreduce(float(edges.sum())) / n_edges if n_edges else 0.0
        fine = global_percentile(comm, edges, 5.0) if n_edges else 0.0
        self.mean_edge = mean_edge
        # the search only needs to see penetrations (a few per cent of an element) and the list
        # is rebuilt whenever a node moved more than skin / 2: both are sized from the finest
        # surface edges (5th percentile), so a graded mesh does not flood the candidate list
        self._radius = 0.25 * fine if self.search_radius is None else float(self.search_radius)
        self._skin = 0.25 * fine if self.skin is None else float(self.skin)
        tol = 1e-3 * mean_edge if self.penetration_tol is None else float(self.penetration_tol)
        self.halo = SurfaceHalo(comm, gid, tri_c, tri_body, len(slaves))
        self._tracker = SkinTracker(self._skin)
        self._xc = np.ascontiguousarray(self._x0c.copy())
        self._duc = np.zeros_like(self._xc)
        self._uc_prev = np.zeros((len(surf), 3))
        self._rebuild(self._xc[: len(surf)].copy(), first=True)
        self.contact = None
        if len(slaves):
            self.contact = SurfaceContact(
                self._xc, np.arange(len(slaves)), self._tri, view.node_body[slaves], self._tri_body,
                self.k_n, mu=self.mu, k_t=self.tangential_scale * self.k_n, pairs=self.pairs,
                search_radius=self._radius, skin=self._skin, body_ids=ids,
                node_area=self._node_area(view, tris, slaves), tri_rank=self._tri_rank)
        err = None
        if self.contact is not None:
            try:
                self.contact.check_initial_penetration(self._xc, tol)
            except InputError as e:
                err = str(e)
        errs = [e for e in comm.allgather(err) if e]
        if errs:
            raise InputError(f"contact {self.name!r}: " + "; ".join(dict.fromkeys(errs)))
        self.pressure = np.zeros(len(slaves))
        self._pending_hist = None
        self._pending = None  # a halo exchange started by begin_exchange
        self._force_rebuild = False
        self._n_active = 0
        self._force = 0.0
        self._min_gap = np.inf
        first = self.pairs[0][0] if self.pairs else ids[0]
        self._report_body = first

    def _surface_arrays(self, view) -> tuple[npt.NDArray, ...]:
        """The contact surface of the view's current exterior (collective): oriented triangles
        (local nodes, symmetry-plane faces left out), slaves (owned nodes on a contact triangle
        of any rank: a node's triangles may all lie in cells of another rank), the compact
        surface node array (slaves first), its global ids and the triangles into it."""
        x0 = view.x0.reshape(-1, 3)
        n_local = len(x0)
        tris = oriented_surface_triangles(view)  # the view has the model's mesh getters
        tris = tris[~symmetry_plane_triangles(x0, tris, view.symmetry, view.size)]
        flag = view.new_vector()
        f3 = flag.array.reshape(-1, 3)
        f3[np.unique(tris), 0] = 1.0
        flag.scatter_reverse(dolfinx.la.InsertMode.add)
        slaves = np.flatnonzero(f3[: view.n_owned, 0] > 0).astype(np.int64)
        others = np.setdiff1d(np.unique(tris), slaves)
        surf = np.concatenate([slaves, others]).astype(np.int64)
        lut = np.full(n_local, -1, dtype=np.int64)
        lut[surf] = np.arange(len(surf))
        gid = view.global_node_ids(np.arange(n_local, dtype=np.int32))[surf]
        return tris, slaves, surf, gid, canonical_triangles(lut[tris], gid)

    def body_of(self, labels: npt.NDArray) -> npt.NDArray[np.int64]:
        """Body id of each contact label (``master_body`` of a step; a piece of a split body has a
        label of its own, :meth:`rebuild_surface`)."""
        return self._to_body(labels)

    def _to_body(self, labels: npt.NDArray) -> npt.NDArray[np.int64]:
        """Body id of each contact label (a piece of a split body has a label of its own)."""
        j = np.searchsorted(self._labels, np.asarray(labels, dtype=np.int64))
        return self._label_body[np.minimum(j, len(self._labels) - 1)]

    def _label_pairs(self) -> list[tuple[int, int]] | None:
        """The interacting pairs of contact labels: those of the pairs of bodies asked for, and
        the pieces of one body with each other (fragments of a split grain touch); None: all."""
        if self.pairs is None:
            return None
        want = {tuple(sorted(p)) for p in self.pairs}
        lab, body = self._labels, self._label_body
        out = []
        for i in range(len(lab)):
            for j in range(i + 1, len(lab)):
                a, b = int(body[i]), int(body[j])
                if a == b or tuple(sorted((a, b))) in want:
                    out.append((int(lab[i]), int(lab[j])))
        return out

    def rebuild_surface(self) -> None:
        """Cells left the model (erosion): the contact surface becomes the exterior of the
        remaining cells (collective; hook ``"surface"``).

        Every piece of a body that split gets a contact label of its own (the view's
        :meth:`~fem_grains.solver.interaction.SolverView.node_piece`), so that fragments touch
        each other as well as the other bodies and the pairs asked for extend to their pieces.
        The slave nodes that remain keep their penalty (no jump of a spring's energy); those of
        the new faces follow the one law, capped so that no node's k / m exceeds the largest
        before the rebuild (the stable step stays valid, :func:`carry_penalty`); the surface positions,
        the halo and the candidate lists are rebuilt at the current displacement; the friction
        history is carried over for the contacts whose slave node and master piece remain. Search radius
        and skin stay those of the set-up.

        The energy ledger across the rebuild (:meth:`_book_rebuild`): the springs' energy is
        evaluated at the same positions before (the last step's) and after (a probe step of the
        new contact on a copy, no slip increment); the springs that lose their master face or
        their slave node (an eroded cell's faces, a node of no remaining cell) release their
        energy, springs of new faces that start inside a neighbour hold energy that nobody's work
        put there. The difference is booked in ``dissipated`` (the energy the erosion of the
        contact takes out; negative where new faces start inside a neighbour), released and
        created parts also in :attr:`rebuild_released` and :attr:`rebuild_created` (J, this rank),
        so that the residual of the balance does not jump at a rebuild.
        """
        before, booked, last = self.stored, self.dissipated, self.last
        old_surf, old_kt = self._surf, None if self.contact is None else self.contact.k_t
        view = self._view
        comm = self.comm
        x0 = view.x0.reshape(-1, 3)
        u3 = view.u.reshape(-1, 3)
        m3 = view.mass.reshape(-1, 3)
        old_nodes, old_contact = self.nodes, self.contact
        ratio = comm.allreduce(float(np.max(self._k_bound() / m3[old_nodes, 0])) if len(old_nodes) else 0.0,
                               op=MPI.MAX)
        tris, slaves, surf, gid, tri_c = self._surface_arrays(view)
        piece = view.node_piece()
        tri_body = piece[tris[:, 0]].astype(np.int64)
        pairs = np.unique(np.column_stack([piece[surf], np.asarray(view.node_body)[surf]]), axis=0)
        pairs = np.unique(np.concatenate(comm.allgather(pairs.reshape(-1, 2).astype(np.int64))), axis=0)
        self._labels, self._label_body = pairs[:, 0].copy(), pairs[:, 1].copy()
        carried = self._carry_history(old_contact, old_nodes, slaves)
        self.nodes = slaves.astype(np.int32)
        self._surf = surf
        self._x0c = np.ascontiguousarray(x0[surf])
        self.k_n = carry_penalty(old_nodes, self.k_n, self.nodes,
                                 penalty_stiffness(*view.penalty_geometry(self.nodes), self.penalty_scale),
                                 ratio * m3[self.nodes, 0] / (4.0 * max(1.0, self.tangential_scale)))
        self.halo = SurfaceHalo(comm, gid, tri_c, tri_body, len(slaves))
        self._tracker = SkinTracker(self._skin)
        self._uc_prev = np.ascontiguousarray(u3[surf])
        self._xc = np.ascontiguousarray(self._x0c + self._uc_prev)
        self._duc = np.zeros_like(self._xc)
        self._rebuild(self._xc[: len(surf)].copy(), first=True)
        self.contact = None
        if len(slaves):
            self.contact = SurfaceContact(
                self._xc, np.arange(len(slaves)), self._tri, piece[slaves], self._tri_body,
                self.k_n, mu=self.mu, k_t=self.tangential_scale * self.k_n, pairs=self._label_pairs(),
                search_radius=self._radius, skin=self._skin, body_ids=self._labels,
                node_area=self._node_area(view, tris, slaves), tri_rank=self._tri_rank)
            if carried is not None:
                self._restore_hist(carried)
        self.pressure = np.zeros(len(slaves))
        self._pending_hist = None
        self._force_rebuild = False
        self._book_rebuild(before, booked, last, old_surf, old_kt)

    def _spring_energy_by_node(self, st, surf: npt.NDArray, kt: npt.NDArray) -> tuple[npt.NDArray, npt.NDArray]:
        """(model node ids, spring energy k_n g^2 / 2 + |f_t|^2 / (2 k_t) of each, J) of the slave
        nodes in contact in the contact step ``st`` (surface rows ``surf``, stick stiffness ``kt``)."""
        if st is None or st.n_active == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        e = 0.5 * st.fn * (-st.gap) + np.einsum("ij,ij->i", st.ft, st.ft) / (2.0 * kt[st.slave])
        node, inv = np.unique(np.asarray(surf)[st.slave], return_inverse=True)
        return node, np.bincount(inv.ravel(), weights=e, minlength=len(node))

    def _book_rebuild(self, before: float, booked: float, last, old_surf: npt.NDArray,
                      old_kt: npt.NDArray | None) -> None:
        """Book the jump of the springs' energy across a surface rebuild (:meth:`rebuild_surface`).

        ``before``: the stored energy at the last step (the current positions, old surface);
        ``booked``: ``dissipated`` before the rebuild (the friction history's carry-over may have
        added the stick springs it dropped: replaced here by the whole difference). After: a
        probe step of the new contact on a copy at the current positions with no slip increment,
        its stored energy plus what its return to the friction cone dissipates (the carried
        stick force of a contact whose normal force fell; the next real step dissipates it).
        """
        after, new_st = 0.0, None
        if self.contact is not None:
            probe = copy.deepcopy(self.contact)
            zero = np.zeros_like(self._xc)
            new_st = probe.step(self._xc, zero, np.zeros_like(self._xc), rebuild=True)
            after = new_st.stored_energy + new_st.dissipation
        # per node, released and created energy (the same positions: every change is the rebuild's)
        none = (np.zeros(0, np.int64), np.zeros(0))
        n0, e0 = none if old_kt is None else self._spring_energy_by_node(last, old_surf, old_kt)
        n1, e1 = none if new_st is None else self._spring_energy_by_node(new_st, self._surf, self.contact.k_t)
        nodes = np.union1d(n0, n1)
        d = np.zeros(len(nodes))
        d[np.searchsorted(nodes, n1)] += e1
        d[np.searchsorted(nodes, n0)] -= e0
        self.rebuild_created += float(d[d > 0].sum())
        self.rebuild_released += float(before - after + d[d > 0].sum())
        self.dissipated = booked + (before - after)
        self.stored = after - (0.0 if new_st is None else new_st.dissipation)

    def _carry_history(self, old, old_nodes: npt.NDArray, slaves: npt.NDArray) -> dict | None:
        """The friction history of ``old`` (the contact before a surface rebuild, ``self.halo``
        still the old one) in the new slave and label numbering (master nodes as global ids, for :meth:`_restore_hist`); the
        stick-spring energy of the contacts that cannot be carried is added to ``dissipated``."""
        if old is None or old.hist_key.size == 0:
            return None
        nb = old.nbody
        slave_old = old.hist_key // nb
        m_label = old.body_ids[old.hist_key % nb]
        lut = np.full(len(self._view.x0) // 3, -1, dtype=np.int64)
        lut[slaves] = np.arange(len(slaves))
        s_new = lut[old_nodes[slave_old]]
        j = np.minimum(np.searchsorted(self._labels, m_label), len(self._labels) - 1)
        piece = self._view.node_piece()
        ok = (s_new >= 0) & (self._labels[j] == m_label)
        ok &= np.where(s_new >= 0, piece[old_nodes[slave_old]] != m_label, False)
        ft = old.hist_ft.reshape(-1, 3)
        kt = old.k_t[slave_old]
        self.dissipated += float(np.sum(0.5 * np.einsum("ij,ij->i", ft[~ok], ft[~ok]) / kt[~ok]))
        if not ok.any():
            return None
        key = s_new[ok] * len(self._labels) + j[ok]
        order = np.argsort(key, kind="stable")
        sel = np.flatnonzero(ok)[order]
        return {"hist_key": key[order], "hist_ft": ft[sel], "hist_f": old.hist_f.reshape(-1, 3)[sel],
                "hist_slave": s_new[sel], "hist_m_gid": self.halo.ext_gid[old.hist_m[sel]],
                "hist_w": old.hist_w.reshape(-1, 3)[sel]}

    @staticmethod
    def _node_area(model, tris: npt.NDArray, nodes: npt.NDArray) -> npt.NDArray:
        """Contact-surface area lumped to the given owned nodes, summed over ranks (m^2)."""
        acc = model.new_vector()
        a3 = acc.array.reshape(-1, 3)
        a3[:, 0] = vertex_areas(model.x0.reshape(-1, 3), tris)
        acc.scatter_reverse(dolfinx.la.InsertMode.add)
        return a3[nodes, 0].copy()

    def _rebuild(self, x_surf: npt.NDArray, first: bool = False) -> None:
        """New halo and master triangles at the current surface positions (collective)."""
        tri, tri_body, tri_rank, old_to_new = self.halo.rebuild(x_surf, self._radius + self._skin)
        self._tri, self._tri_body, self._tri_rank = tri, tri_body, tri_rank
        n_s = len(self._surf)
        xc = np.empty((self.halo.n_ext, 3))
        duc = np.empty((self.halo.n_ext, 3))
        xc[:n_s] = x_surf
        duc[:n_s] = self._duc[:n_s]
        self.halo.update(xc, duc)
        self._xc, self._duc = xc, duc
        self._fc = np.zeros_like(xc)
        self._tracker.mark_built(x_surf)
        if not first and self.contact is not None:
            pending = self._pending_hist
            self.contact.set_masters(tri, tri_body, self.halo.n_ext,
                                     node_map=None if pending is not None else old_to_new, tri_rank=tri_rank)
            if pending is not None:
                self._restore_hist(pending)
                self._pending_hist = None

    def _k_bound(self) -> npt.NDArray[np.float64]:
        """4 max(k_n, k_t) per slave: where the two surfaces' nodes face each other (node to
        node, e.g. mirrored meshes at a contact) both passes put a spring k between the same two
        nodes of about equal mass m, and the pair's eigenvalue is (2 k)(1/m + 1/m) = 4 k / m."""
        return 4.0 * np.maximum(self.k_n, self.tangential_scale * self.k_n)

    def penalty_nodes(self) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.float64]]:
        """Slave nodes and the bound :meth:`_k_bound` of their penalty (for contact mass
        scaling and the stable step)."""
        return self.nodes, self._k_bound()

    def stiffness_action(self, x: npt.NDArray, y: npt.NDArray) -> None:
        """y -= 4 k x at the slave nodes, all components (normal and stick springs closed)."""
        if len(self.nodes) == 0:
            return
        y.reshape(-1, 3)[self.nodes] -= self._k_bound()[:, None] * x.reshape(-1, 3)[self.nodes]

    # ------------------------------------------------------------------ stepping
    def begin_exchange(self, u: npt.NDArray, t: float) -> None:
        """Gather the owned surface rows at ``u`` and start the halo exchange (with this rank's
        rebuild flag) without waiting; :meth:`apply` at the same ``u`` finishes it."""
        n_s = len(self._surf)
        _gather_surface(self._x0c, u, self._surf, self._uc_prev, self._xc, self._duc)
        need = self._force_rebuild or self._tracker.needs_rebuild(self._xc[:n_s])
        self._pending = self.halo.start_update(self._xc, self._duc, bool(need))

    def _update_surface(self, n_s: int) -> tuple[npt.NDArray, npt.NDArray, bool]:
        """After the owned surface rows of ``_xc``/``_duc`` were filled: refresh the halo rows
        (the exchange carries the rebuild flags), and rebuild the candidate lists when a surface
        node has moved far enough on any rank (collective); returns the surface arrays (x, du) to use (new ones after a rebuild) and
        whether the lists were rebuilt."""
        # the halo's exchange carries every rank's flag (no reduction of its own); after a
        # rebuild the halo rows are exchanged again on the new halo
        pending, self._pending = self._pending, None
        if pending is None:  # not started by begin_exchange (a run's first force evaluation)
            need = self._force_rebuild or self._tracker.needs_rebuild(self._xc[:n_s])
            pending = self.halo.start_update(self._xc, self._duc, bool(need))
        need = self.halo.finish_update(pending, self._xc, self._duc)
        if need:
            self._rebuild(self._xc[:n_s].copy())
            self._force_rebuild = False
        return self._xc, self._duc, bool(need)

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Detect the contacts at x0 + u, add the forces to ``f``, update the energies
        (collective: every rank takes part in the surface exchange)."""
        n_s = len(self._surf)
        if self._pending is None:  # else begin_exchange gathered them at this u
            _gather_surface(self._x0c, u, self._surf, self._uc_prev, self._xc, self._duc)
        xc, duc, rebuilt = self._update_surface(n_s)
        fc = self._fc  # zero here: _scatter_surface clears what it adds
        st = None
        if self.contact is not None:
            st = self.contact.step(xc, duc, fc, rebuild=rebuilt)
        self.halo.return_forces(fc)
        _scatter_surface(f, self._surf, fc)
        fc[n_s:] = 0.0
        self.last = st
        if st is None:
            return
        self.stored = st.stored_energy
        self.dissipated += st.dissipation
        self._n_active = st.n_active
        self.pressure = st.pressure
        if st.n_active:
            body = self._to_body(self.contact.body_ids[self.contact._node_body])
            # force that the reported body receives from the others, along force_axis
            on_slave = body[st.slave] == self._report_body
            on_master = self._to_body(st.master_body) == self._report_body
            fa = st.force @ self.force_axis
            self._force = float(fa[on_slave].sum() - fa[on_master].sum())
            self._min_gap = float(st.gap.min())
        else:
            self._force = 0.0
            self._min_gap = np.inf

    def n_active(self) -> int:
        return self._n_active

    def active_body_pairs(self) -> npt.NDArray[np.int64]:
        """(k, 2) the distinct pairs of bodies (lower id first) in contact at the last step on
        this rank (its slave nodes); gather them across ranks for a global count (coordination
        numbers)."""
        st = self.last
        if st is None or not st.n_active:
            return np.zeros((0, 2), np.int64)
        body = self._to_body(self.contact.body_ids[self.contact._node_body])
        a, b = body[st.slave].astype(np.int64), self._to_body(st.master_body)
        other = a != b  # pieces of one split grain touching each other are no contact between grains
        a, b = a[other], b[other]
        return np.unique(np.column_stack([np.minimum(a, b), np.maximum(a, b)]), axis=0)

    def record(self, comm) -> dict[str, float]:
        force = comm.allreduce(self._force) * self.force_factor
        pmax = comm.allreduce(float(self.pressure.max()) if len(self.pressure) else 0.0, op=MPI.MAX)
        gap = comm.allreduce(self._min_gap, op=MPI.MIN)
        return {
            f"{self.name}_force": force,
            f"{self.name}_n_active": float(comm.allreduce(self._n_active)),
            f"{self.name}_max_pressure": pmax,
            f"{self.name}_min_gap": gap if np.isfinite(gap) else 0.0,
        }

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, npt.NDArray | float]:
        """This rank's contact state: accumulators, the displacement of the surface nodes at the
        last call, and the friction history (its master nodes as global node ids)."""
        out: dict[str, npt.NDArray | float] = {
            "stored": self.stored, "dissipated": self.dissipated, "work": self.work,
            "rebuild_released": self.rebuild_released, "rebuild_created": self.rebuild_created,
            "u_prev": self._uc_prev.copy()}
        if self.contact is not None:
            c = self.contact
            out.update(hist_key=c.hist_key.copy(), hist_ft=c.hist_ft.copy(), hist_f=c.hist_f.copy(),
                       hist_slave=c.hist_slave.copy(), hist_m_gid=self.halo.ext_gid[c.hist_m],
                       hist_w=c.hist_w.copy(), pressure=self.pressure.copy())
        return out

    def load_state(self, d) -> None:
        """Restore :meth:`state` (same mesh and rank count); the halo is rebuilt at the next
        step and the history's master nodes are mapped back to it."""
        self.stored, self.dissipated, self.work = float(d["stored"]), float(d["dissipated"]), float(d["work"])
        self.rebuild_released = float(d.get("rebuild_released", 0.0))
        self.rebuild_created = float(d.get("rebuild_created", 0.0))
        u_prev = np.asarray(d["u_prev"], dtype=np.float64)
        if u_prev.shape != self._uc_prev.shape:
            raise InputError(f"contact {self.name!r}: checkpoint holds {u_prev.shape[0]} surface nodes on this "
                             f"rank, the model has {self._uc_prev.shape[0]}")
        self._uc_prev = np.ascontiguousarray(u_prev)
        if self.contact is not None and "hist_key" in d:
            self._pending_hist = {k: np.asarray(d[k]) for k in
                                  ("hist_key", "hist_ft", "hist_f", "hist_slave", "hist_m_gid", "hist_w")}
            self.pressure = np.asarray(d["pressure"], dtype=np.float64).copy()
        self._force_rebuild = True

    def _restore_hist(self, h: dict) -> None:
        c = self.contact
        g = self.halo.ext_gid
        order = np.argsort(g, kind="stable")
        mg = h["hist_m_gid"].astype(np.int64).reshape(-1, 3)
        j = np.minimum(np.searchsorted(g[order], mg), len(g) - 1)
        rows = np.where(g[order][j] == mg, order[j], -1)
        w = h["hist_w"].astype(np.float64).reshape(-1, 3).copy()
        gone = np.any(rows < 0, axis=1)
        rows[gone] = h["hist_slave"].astype(np.int64)[gone, None]
        w[gone] = 0.0
        c.hist_key = np.ascontiguousarray(h["hist_key"], dtype=np.int64)
        c.hist_ft = np.ascontiguousarray(h["hist_ft"], dtype=np.float64).reshape(-1, 3)
        c.hist_f = np.ascontiguousarray(h["hist_f"], dtype=np.float64).reshape(-1, 3)
        c.hist_slave = np.ascontiguousarray(h["hist_slave"], dtype=np.int64)
        c.hist_m = np.ascontiguousarray(rows)
        c.hist_w = np.ascontiguousarray(w)
