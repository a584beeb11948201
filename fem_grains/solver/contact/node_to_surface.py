"""Penalty node-to-surface contact with Coulomb friction, on plain arrays (no dolfinx).

Two entry points for the explicit integrator:

* :class:`SurfaceContact` -- contact between deformable bodies.  It holds the surface topology
  (surface node ids into the global node array, surface triangles as node ids, body per node
  and triangle) and, each step, takes the current positions ``x`` and the displacement
  increment ``du`` of the global node array, adds the contact forces into a given force array
  and returns what happened (:class:`ContactStep`).  Every surface node is a slave against the
  triangles of every other body, so each pair of bodies is treated both ways (the thesis's
  symmetric "hard contact", ch. 3.2.3 and 4.2).
* :func:`rigid_plane_contact` and :func:`rigid_cylinder_contact` -- the same law against
  analytic rigid surfaces (platens, walls), which may move; they return the reaction on the
  surface.

The law, per contact (slave node s, closest point q on the master, outward normal n):

* gap ``g = (x_s - q) . n``; active when ``g < 0``;
* normal force on the slave ``fn = k_n (-g)`` (penalty, ``k_n`` per slave node [N/m]);
* tangential force from :mod:`fem_grains.solver.contact.friction` (stick predictor with ``k_t``, return
  to ``|ft| <= mu fn``) on the tangential part of the slip increment
  ``du_rel = du_s - sum_j w_j du_j`` (``w_j`` the closest point's barycentric weights);
* the force ``f = fn n + ft`` acts on the slave; ``-w_j f`` on the master triangle's nodes, so
  the contact forces sum to zero exactly (linear momentum is conserved).

These forces enter Eq. 3-1 as F_c.  The stored penalty energy ``k_n g^2 / 2 + |ft|^2 / (2 k_t)``
and the frictional dissipation are returned for the energy balance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from fem_grains.errors import InputError
from fem_grains.solver.contact.geometry import (
    SkinTracker,
    _alloc_nearest,
    _candidate_pairs_core,
    _nearest_kernel,
    _prune_pairs,
)
from fem_grains.solver.contact.friction import _coulomb_one, _transport_one

__all__ = [
    "SurfaceContact", "ContactStep", "RigidContactResult", "rigid_plane_contact", "plane_contact_nodes",
    "rigid_cylinder_contact", "penalty_stiffness", "node_areas",
]


# ---------------------------------------------------------------------------------------------
# the contact law on one contact (shared by deformable and rigid contact)
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _law_one(gap, n0, n1, n2, r0, r1, r2, kn, kt, mu, h0, h1, h2):
    """Penalty normal force and Coulomb friction for one active contact.

    gap < 0 is the penetration, n the unit outward normal of the master, r the slip increment
    of the slave relative to the master, h the previous tangential force (any plane).
    Returns (f0, f1, f2, fn, ft0, ft1, ft2, dissipation, slipping).
    """
    fn = -kn * gap
    rn = r0 * n0 + r1 * n1 + r2 * n2
    t0 = r0 - rn * n0
    t1 = r1 - rn * n1
    t2 = r2 - rn * n2
    a0, a1, a2 = _transport_one(h0, h1, h2, n0, n1, n2)
    ft0, ft1, ft2, d, s = _coulomb_one(a0, a1, a2, t0, t1, t2, fn, kt, mu)
    return fn * n0 + ft0, fn * n1 + ft1, fn * n2 + ft2, fn, ft0, ft1, ft2, d, s


# ---------------------------------------------------------------------------------------------
# deformable bodies
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _pair_mu(a, b, nbody, all_pairs, mu_all, keys, mus):
    """Friction coefficient of body pair (a, b), or -1 when the pair does not interact."""
    if a == b:
        return -1.0
    if all_pairs:
        return mu_all
    key = a * nbody + b
    i = np.searchsorted(keys, key)
    if i < keys.shape[0] and keys[i] == key:
        return mus[i]
    return -1.0


@njit(cache=True)
def _deformable_kernel(
    nc, c_point, c_tri, c_body, c_bary, c_dist, c_normal,
    surface_nodes, node_body, tri, du, kn, kt, nbody, all_pairs, mu_all, pkeys, pmus,
    hist_key, hist_ft, hist_f, hist_slave, hist_m, hist_w, forces, node_area,
    a_slave, a_tri, a_body, a_gap, a_fn, a_ft, a_f, a_normal, a_bary, a_slip, a_key, pressure,
):
    """Apply the law to every penetrating nearest contact; returns (n_active, diss, stored, work)."""
    na = 0
    diss = 0.0
    stored = 0.0
    work = 0.0
    for s in range(pressure.shape[0]):
        pressure[s] = 0.0
    nh = hist_key.shape[0]
    used = np.zeros(nh, dtype=np.bool_)
    for c in range(nc):
        g = c_dist[c]
        if not g < 0.0:
            continue
        i = c_point[c]
        mb = c_body[c]
        mu = _pair_mu(node_body[i], mb, nbody, all_pairs, mu_all, pkeys, pmus)
        if mu < 0.0:
            continue
        t = c_tri[c]
        gs = surface_nodes[i]
        w0, w1, w2 = c_bary[c, 0], c_bary[c, 1], c_bary[c, 2]
        m0, m1, m2 = tri[t, 0], tri[t, 1], tri[t, 2]
        r0 = du[gs, 0] - w0 * du[m0, 0] - w1 * du[m1, 0] - w2 * du[m2, 0]
        r1 = du[gs, 1] - w0 * du[m0, 1] - w1 * du[m1, 1] - w2 * du[m2, 1]
        r2 = du[gs, 2] - w0 * du[m0, 2] - w1 * du[m1, 2] - w2 * du[m2, 2]
        key = i * nbody + mb
        h0 = 0.0
        h1 = 0.0
        h2 = 0.0
        o0 = 0.0
        o1 = 0.0
        o2 = 0.0
        j = np.searchsorted(hist_key, key)
        if j < nh and hist_key[j] == key:
            h0, h1, h2 = hist_ft[j, 0], hist_ft[j, 1], hist_ft[j, 2]
            o0, o1, o2 = hist_f[j, 0], hist_f[j, 1], hist_f[j, 2]
            used[j] = True
        n0, n1, n2 = c_normal[c, 0], c_normal[c, 1], c_normal[c, 2]
        f0, f1, f2, fn, ft0, ft1, ft2, d, sl = _law_one(
            g, n0, n1, n2, r0, r1, r2, kn[i], kt[i], mu, h0, h1, h2)
        forces[gs, 0] += f0
        forces[gs, 1] += f1
        forces[gs, 2] += f2
        forces[m0, 0] -= w0 * f0
        forces[m0, 1] -= w0 * f1
        forces[m0, 2] -= w0 * f2
        forces[m1, 0] -= w1 * f0
        forces[m1, 1] -= w1 * f1
        forces[m1, 2] -= w1 * f2
        forces[m2, 0] -= w2 * f0
        forces[m2, 1] -= w2 * f1
        forces[m2, 2] -= w2 * f2
        diss += d
        stored += 0.5 * kn[i] * g * g + (ft0 * ft0 + ft1 * ft1 + ft2 * ft2) / (2.0 * kt[i])
        # work done on the interface over the step (trapezoid of old and new force)
        work -= 0.5 * ((f0 + o0) * r0 + (f1 + o1) * r1 + (f2 + o2) * r2)
        if node_area[i] > 0.0:
            pressure[i] += fn / node_area[i]
        a_slave[na] = gs
        a_tri[na] = t
        a_body[na] = mb
        a_gap[na] = g
        a_fn[na] = fn
        a_ft[na, 0] = ft0
        a_ft[na, 1] = ft1
        a_ft[na, 2] = ft2
        a_f[na, 0] = f0
        a_f[na, 1] = f1
        a_f[na, 2] = f2
        a_normal[na, 0] = n0
        a_normal[na, 1] = n1
        a_normal[na, 2] = n2
        a_bary[na, 0] = w0
        a_bary[na, 1] = w1
        a_bary[na, 2] = w2
        a_slip[na] = sl
        a_key[na] = key
        na += 1
    # contacts that were active at the previous call and are not now: their force fell to zero
    # over the step, trapezoid work with the old contact point
    for j in range(nh):
        if used[j]:
            continue
        gs = hist_slave[j]
        m0, m1, m2 = hist_m[j, 0], hist_m[j, 1], hist_m[j, 2]
        w0, w1, w2 = hist_w[j, 0], hist_w[j, 1], hist_w[j, 2]
        r0 = du[gs, 0] - w0 * du[m0, 0] - w1 * du[m1, 0] - w2 * du[m2, 0]
        r1 = du[gs, 1] - w0 * du[m0, 1] - w1 * du[m1, 1] - w2 * du[m2, 1]
        r2 = du[gs, 2] - w0 * du[m0, 2] - w1 * du[m1, 2] - w2 * du[m2, 2]
        work -= 0.5 * (hist_f[j, 0] * r0 + hist_f[j, 1] * r1 + hist_f[j, 2] * r2)
    return na, diss, stored, work


@dataclass
class ContactStep:
    """What one call of :meth:`SurfaceContact.step` found and applied.

    Attributes
    ----------
    n_active : int
        Number of active (penetrating) contacts, one per (slave node, master body).
    slave : (c,) int array
        Node id (a row of the node array given to :meth:`SurfaceContact.step`) of each active
        contact's slave node. Under :class:`~fem_grains.solver.contact.body_contact.BodyContact` that
        array is its compact surface array, whose first rows are the slaves: ``slave`` then
        indexes ``BodyContact.nodes`` (local model node ids), not the model's nodes.
    master_tri : (c,) int array
        Index of the master triangle (row of the ``triangles`` array given to the class).
    master_body : (c,) int array
        Body id of the master.
    gap : (c,) float array
        Signed normal gap [m] (negative: penetration depth).
    fn : (c,) float array
        Normal force magnitude [N].
    ft : (c, 3) float array
        Tangential (friction) force on the slave [N].
    force : (c, 3) float array
        Total contact force on the slave [N] (the master gets its opposite).
    normal : (c, 3) float array
        Unit outward normal of the master at the contact point.
    bary : (c, 3) float array
        Barycentric weights of the contact point on the master triangle.
    slipping : (c,) bool array
        True where the contact slides.
    pressure : (n_surface,) float array
        Contact pressure per surface node [Pa]: normal force over the node's lumped area
        (in the order of ``surface_nodes``).  A buffer owned by the contact object, overwritten
        by the next step: copy it to keep it.
    dissipation : float
        Frictional dissipation increment of the step [J].
    stored_energy : float
        Elastic energy in the penalty springs now [J].
    work : float
        Work done by the bodies on the contact interface over the step [J] (trapezoid rule);
        over a run it matches change of ``stored_energy`` plus accumulated dissipation.
    rebuilt : bool
        Whether the broad phase was rebuilt at this step.
    n_candidates : int
        Size of the candidate list in use.
    """

    n_active: int
    slave: np.ndarray
    master_tri: np.ndarray
    master_body: np.ndarray
    gap: np.ndarray
    fn: np.ndarray
    ft: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    bary: np.ndarray
    slipping: np.ndarray
    pressure: np.ndarray
    dissipation: float
    stored_energy: float
    work: float
    rebuilt: bool
    n_candidates: int


@njit(cache=True)
def _gather_rows(x, idx, out):
    for i in range(idx.shape[0]):
        j = idx[i]
        out[i, 0] = x[j, 0]
        out[i, 1] = x[j, 1]
        out[i, 2] = x[j, 2]


def node_areas(x: np.ndarray, triangles: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Lumped surface area of each node: a third of the area of each triangle it belongs to.

    Parameters
    ----------
    x : (N, 3) float array
        Node coordinates [m].
    triangles : (m, 3) int array
        Surface triangles as node ids into ``x``.
    nodes : (ns,) int array
        The nodes whose area is wanted (global ids).

    Returns
    -------
    (ns,) float array
        Area [m^2]; 0 for a node in no triangle.
    """
    x = np.asarray(x, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    a = x[tri[:, 1]] - x[tri[:, 0]]
    b = x[tri[:, 2]] - x[tri[:, 0]]
    area = 0.5 * np.linalg.norm(np.cross(a, b), axis=1)
    acc = np.bincount(tri.ravel(), weights=np.repeat(area / 3.0, 3), minlength=x.shape[0])
    return acc[np.asarray(nodes, dtype=np.int64)]


def penalty_stiffness(E: float | np.ndarray, area: np.ndarray, h: float | np.ndarray,
                      factor: float = 1.0) -> np.ndarray:
    """Penalty normal stiffness per slave node, ``k_n = factor * E * area / h`` [N/m].

    ``E * area / h`` is the axial stiffness of the column of material under the node (area of
    the node's surface patch, depth one element size ``h``): a penalty of that order keeps the
    penetration a fraction of the elastic approach and lowers the stable time step only by
    ``1 / sqrt(1 + factor)`` or so.

    Parameters
    ----------
    E : float or (ns,) array
        Young's modulus [Pa] of the slave body.
    area : (ns,) float array
        Lumped surface area of each slave node [m^2] (:func:`node_areas`).
    h : float or (ns,) array
        Element size under the node [m].
    factor : float
        Scale (> 0).

    Returns
    -------
    (ns,) float array
        Stiffness [N/m].
    """
    area = np.asarray(area, dtype=np.float64)
    if not (np.isfinite(factor) and factor > 0):
        raise InputError(f"penalty factor must be > 0; got {factor}")
    if np.any(~np.isfinite(area)) or np.any(area < 0):
        raise InputError("node areas must be finite and >= 0")
    E = np.asarray(E, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    if np.any(~(E > 0)) or np.any(~(h > 0)):
        raise InputError("E and h must be > 0")
    return factor * E * area / h


def _per_node(value, n: int, name: str, positive: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"{name} must be a scalar or have shape ({n},); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    if positive and np.any(arr <= 0):
        raise InputError(f"{name} must be > 0; min {arr.min()}")
    if not positive and np.any(arr < 0):
        raise InputError(f"{name} must be >= 0; min {arr.min()}")
    return np.ascontiguousarray(arr)


class SurfaceContact:
    """Node-to-surface penalty contact with Coulomb friction between deformable bodies.

    Parameters
    ----------
    x_ref : (N, 3) float array
        Reference coordinates of the global node array [m] (node areas, default sizes).
    surface_nodes : (ns,) int array
        Global ids of the surface nodes (the slaves).
    triangles : (nt, 3) int array
        Surface triangles as global node ids, oriented outward from their body.
    node_body : (ns,) int array
        Body id of each surface node.
    tri_body : (nt,) int array
        Body id of each triangle.
    k_n : float or (ns,) array
        Normal penalty stiffness per slave node [N/m] (see :func:`penalty_stiffness`).
    mu : float or (p,) array
        Friction coefficient (>= 0); an array gives one value per row of ``pairs``.
    k_t : float or (ns,) array, optional
        Tangential penalty stiffness [N/m]; default ``k_n``.
    pairs : (p, 2) int array, optional
        Body pairs that interact (each pair both ways); default every pair of distinct bodies.
    search_radius : float, optional
        Largest penetration or gap considered [m]; default half the mean surface edge length.
    skin : float, optional
        Extra search distance [m] that lets the candidate list live for several steps; the list
        is rebuilt when some surface node has moved more than ``skin / 2``.  Default
        ``search_radius``.
    body_ids : (b,) int array, optional
        Every body id that can ever take part (sorted).  Default: the bodies of ``node_body``
        and ``tri_body``.  Give it when the master triangles are replaced later
        (:meth:`set_masters`), so that body indices and history keys stay fixed.
    node_area : (ns,) float array, optional
        Lumped surface area of each slave node [m^2] for the contact pressure; default from
        ``triangles`` (pass the area summed over all of a node's triangles when ``triangles``
        holds only part of them, e.g. under MPI).
    tri_rank : (nt,) int array, optional
        A permutation of ``0..nt-1``: the order in which the narrow phase meets the candidate
        triangles of a slave (ties between equally near triangles go to the first).  Default:
        the row order.  Ranks from global node ids make the result partition-independent.

    Notes
    -----
    Pressure, history and active pairs are indexed by slave node; a slave node may touch
    several master bodies (one contact each).  Self-contact is not treated.  Triangle corners
    need not be surface nodes (a master-only surface); the skin rule watches them too.
    A penetration deeper than ``search_radius`` is not seen: keep the penalty stiff enough that
    penetrations stay well below it.
    """

    def __init__(self, x_ref, surface_nodes, triangles, node_body, tri_body, k_n, *, mu=0.0,
                 k_t=None, pairs=None, search_radius=None, skin=None, body_ids=None, node_area=None,
                 tri_rank=None):
        x_ref = np.ascontiguousarray(x_ref, dtype=np.float64)
        if x_ref.ndim != 2 or x_ref.shape[1] != 3 or not np.all(np.isfinite(x_ref)):
            raise InputError(f"x_ref must be a finite (N, 3) array; got shape {x_ref.shape}")
        n_nodes = x_ref.shape[0]
        sn = np.ascontiguousarray(surface_nodes, dtype=np.int64)
        tri = np.ascontiguousarray(triangles, dtype=np.int64)
        if sn.ndim != 1 or sn.size == 0:
            raise InputError("surface_nodes must be a non-empty 1-D array of node ids")
        if tri.ndim != 2 or tri.shape[1] != 3:
            raise InputError(f"triangles must have shape (nt, 3); got {tri.shape}")
        for name, arr in (("surface_nodes", sn), ("triangles", tri)):
            if arr.size and (arr.min() < 0 or arr.max() >= n_nodes):
                raise InputError(f"{name} holds node ids outside [0, {n_nodes})")
        if np.unique(sn).size != sn.size:
            raise InputError("surface_nodes holds repeated node ids")
        nb_ = np.asarray(node_body)
        tb_ = np.asarray(tri_body)
        if nb_.shape != sn.shape:
            raise InputError(f"node_body must have shape {sn.shape}; got {nb_.shape}")
        if tb_.shape != (tri.shape[0],):
            raise InputError(f"tri_body must have shape ({tri.shape[0]},); got {tb_.shape}")
        self.n_nodes = n_nodes
        self.surface_nodes = sn
        self.triangles = tri
        self._tri_rank = self._check_rank(tri_rank, tri.shape[0])
        if body_ids is None:
            self.body_ids = np.unique(np.concatenate([nb_, tb_]).astype(np.int64))
        else:
            self.body_ids = np.unique(np.asarray(body_ids, dtype=np.int64))
        self.nbody = int(self.body_ids.size)
        self._node_body = self._dense_body(nb_, "node_body")
        self._tri_body = self._dense_body(tb_, "tri_body")
        self.k_n = _per_node(k_n, sn.size, "k_n", positive=True)
        self.k_t = self.k_n.copy() if k_t is None else _per_node(k_t, sn.size, "k_t", positive=True)
        # body pairs and friction
        mu_arr = np.asarray(mu, dtype=np.float64)
        if np.any(~np.isfinite(mu_arr)) or np.any(mu_arr < 0):
            raise InputError(f"friction coefficient mu must be finite and >= 0; got {mu}")
        if pairs is None:
            if mu_arr.ndim != 0:
                raise InputError("an array of mu needs the matching pairs array")
            self._all_pairs = True
            self._mu_all = float(mu_arr)
            self._pkeys = np.empty(0, dtype=np.int64)
            self._pmus = np.empty(0)
        else:
            pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            missing = np.setdiff1d(pr.ravel(), self.body_ids)
            if missing.size:
                raise InputError(f"contact pairs name bodies that have no surface: {missing.tolist()}")
            if np.any(pr[:, 0] == pr[:, 1]):
                raise InputError("a contact pair names the same body twice (self-contact is not treated)")
            mus = np.broadcast_to(mu_arr, (pr.shape[0],)) if mu_arr.ndim == 0 else mu_arr
            if mus.shape != (pr.shape[0],):
                raise InputError(f"mu must be a scalar or have one value per pair ({pr.shape[0]})")
            a = np.searchsorted(self.body_ids, pr[:, 0])
            b = np.searchsorted(self.body_ids, pr[:, 1])
            keys = np.concatenate([a * self.nbody + b, b * self.nbody + a])
            vals = np.concatenate([mus, mus])
            order = np.argsort(keys, kind="stable")
            self._all_pairs = False
            self._mu_all = 0.0
            self._pkeys = np.ascontiguousarray(keys[order])
            self._pmus = np.ascontiguousarray(vals[order], dtype=np.float64)
        # sizes
        e = np.concatenate([x_ref[tri[:, 1]] - x_ref[tri[:, 0]], x_ref[tri[:, 2]] - x_ref[tri[:, 1]],
                            x_ref[tri[:, 0]] - x_ref[tri[:, 2]]])
        self.mean_edge = float(np.mean(np.linalg.norm(e, axis=1))) if tri.size else 0.0
        self.search_radius = 0.5 * self.mean_edge if search_radius is None else float(search_radius)
        if not (np.isfinite(self.search_radius) and self.search_radius > 0):
            raise InputError(f"search_radius must be > 0; got {self.search_radius}")
        skin = self.search_radius if skin is None else float(skin)
        self.tracker = SkinTracker(skin)
        self.node_area = node_areas(x_ref, tri, sn) if node_area is None else _per_node(
            node_area, sn.size, "node_area", positive=False)
        # state
        self._xs = np.empty((sn.size, 3))
        self._set_tracking()
        self._pp = np.empty(0, dtype=np.int64)
        self._pt = np.empty(0, dtype=np.int64)
        self._near = _alloc_nearest(0)
        self.hist_key = np.empty(0, dtype=np.int64)
        self.hist_ft = np.empty((0, 3))
        self.hist_f = np.empty((0, 3))
        self.hist_slave = np.empty(0, dtype=np.int64)
        self.hist_m = np.empty((0, 3), dtype=np.int64)
        self.hist_w = np.empty((0, 3))
        self._out = None
        self._pressure = np.zeros(sn.size)
        self.n_steps = 0

    # -----------------------------------------------------------------------------------------
    def _dense_body(self, bodies, name: str) -> np.ndarray:
        b = np.asarray(bodies, dtype=np.int64)
        idx = np.searchsorted(self.body_ids, b)
        if b.size and (idx.max() >= self.nbody or np.any(self.body_ids[np.minimum(idx, self.nbody - 1)] != b)):
            raise InputError(f"{name} holds body ids that are not in body_ids")
        return np.ascontiguousarray(idx, dtype=np.int64)

    def _set_tracking(self) -> None:
        # the skin rule must watch every node that moves a slave or a master triangle
        track = np.union1d(self.surface_nodes, self.triangles.ravel())
        same = track.size == self.surface_nodes.size
        self._track_idx = None if same else np.ascontiguousarray(track)
        self._xt = None if same else np.empty((track.size, 3))

    @staticmethod
    def _check_rank(rank, nt: int) -> np.ndarray:
        if rank is None:
            return np.arange(nt, dtype=np.int64)
        r = np.ascontiguousarray(rank, dtype=np.int64)
        if r.shape != (nt,) or (nt and not np.array_equal(np.sort(r), np.arange(nt))):
            raise InputError(f"tri_rank must be a permutation of 0..{nt - 1}")
        return r

    def set_masters(self, triangles, tri_body, n_nodes: int, node_map=None, tri_rank=None) -> None:
        """Replace the master triangles (and the size of the node array); the next step rebuilds.

        Parameters
        ----------
        triangles : (nt, 3) int array
            New master triangles as node ids into a node array of ``n_nodes`` rows (oriented
            outward from their body).  Slave ids keep their meaning.
        tri_body : (nt,) int array
            Body id of each triangle (one of ``body_ids``).
        n_nodes : int
            Rows of the node arrays given to :meth:`step` from now on.
        node_map : (n_old,) int array, optional
            New id of every old node id (-1 where the node is gone): carries the master nodes
            of the friction history over (the work of a contact released at the next step is
            taken with the old contact point).  Default: ids unchanged.
        tri_rank : (nt,) int array, optional
            As in the constructor.
        """
        tri = np.ascontiguousarray(triangles, dtype=np.int64).reshape(-1, 3)
        if tri.size and (tri.min() < 0 or tri.max() >= n_nodes):
            raise InputError(f"triangles hold node ids outside [0, {n_nodes})")
        if self.surface_nodes.max() >= n_nodes:
            raise InputError("the node array must keep every slave node")
        self.triangles = tri
        self._tri_rank = self._check_rank(tri_rank, tri.shape[0])
        self._tri_body = self._dense_body(tri_body, "tri_body")
        if len(self._tri_body) != len(tri):
            raise InputError("tri_body must have one entry per triangle")
        self.n_nodes = int(n_nodes)
        if node_map is not None and self.hist_m.size:
            nm = np.asarray(node_map, dtype=np.int64)
            m = nm[self.hist_m]
            gone = np.any(m < 0, axis=1)
            # a master node that left the node array: the released contact's work is taken
            # with the slave alone (weights zero), the stick history itself is per slave
            m[gone] = self.hist_slave[gone, None]
            self.hist_w[gone] = 0.0
            self.hist_m = np.ascontiguousarray(m)
        self._set_tracking()
        self.tracker = SkinTracker(self.tracker.skin)

    def _check_arrays(self, x, du, forces):
        shape = (self.n_nodes, 3)
        for name, arr in (("x", x), ("du", du), ("forces", forces)):
            if not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype != np.float64:
                raise InputError(f"{name} must be a float64 array of shape {shape}")
        if not forces.flags.c_contiguous:
            raise InputError("forces must be C-contiguous (it is written in place)")

    def _broad_phase(self, x, rebuild):
        _gather_rows(x, self.surface_nodes, self._xs)
        rebuilt = False
        if rebuild is None or rebuild or self.tracker.n_builds == 0:
            # the tracked nodes' positions are only needed when the skin rule is ours to apply
            if self._track_idx is None:
                xt = self._xs
            else:
                _gather_rows(x, self._track_idx, self._xt)
                xt = self._xt
            if rebuild is None:
                rebuild = self.tracker.needs_rebuild(xt)
        if rebuild or self.tracker.n_builds == 0:
            r = self.search_radius + self.tracker.skin
            self._pp, self._pt = _candidate_pairs_core(
                self._xs, self._node_body, x, self.triangles, self._tri_body, self.nbody, r, None,
                False, np.empty(0, dtype=np.int64), np.empty((0, 3), dtype=np.int64))
            # exact distance filter: the list then holds only pairs that can come within
            # search_radius before the next rebuild (about half the box candidates)
            self._pp, self._pt = _prune_pairs(self._xs, x, self.triangles, self._pp, self._pt, r)
            # canonical order (by point, then by the triangles' rank): the narrow phase breaks
            # ties by candidate order, so the result does not depend on when the list was
            # built, on the hash grid, or (with ranks from global ids) on the MPI partition
            nt = max(self.triangles.shape[0], 1)
            order = np.argsort(self._pp * nt + self._tri_rank[self._pt], kind="stable")
            self._pp, self._pt = self._pp[order], self._pt[order]
            self._near = _alloc_nearest(self._pp.shape[0])
            self.tracker.mark_built(xt)
            rebuilt = True
        nc = _nearest_kernel(self._xs, self._node_body, x, self.triangles, self._tri_body,
                             self._pp, self._pt, self.search_radius, *self._near)
        return nc, rebuilt

    def step(self, x: np.ndarray, du: np.ndarray, forces: np.ndarray, rebuild: bool | None = None) -> ContactStep:
        """Detect contacts at ``x``, apply the law, add the contact forces into ``forces``.

        Parameters
        ----------
        x : (N, 3) float64 array
            Current coordinates of the global node array [m].
        du : (N, 3) float64 array
            Displacement increment since the previous call [m] (``x - x_previous``); it gives
            the friction slip increment.
        forces : (N, 3) float64 C-contiguous array
            Nodal force array [N]; the contact forces are added to it in place.
        rebuild : bool, optional
            Rebuild the candidate list (True) or keep it (False) regardless of the skin rule;
            default: the skin rule decides (give it when a caller watches the motion of more
            nodes than this object sees, e.g. every rank's under MPI).

        Returns
        -------
        ContactStep
            Active contacts, pressures, energies of this step.
        """
        self._check_arrays(x, du, forces)
        nc, rebuilt = self._broad_phase(x, rebuild)
        c_point, c_tri, c_body, c_bary, c_dist, c_region, c_normal = self._near
        k = nc
        if self._out is None or self._out[0].shape[0] < k:
            # work buffers reused from step to step (grown by half when too small): no large
            # allocation, hence no page faults, in the steady stepping loop
            cap = max(16, int(1.5 * k))
            self._out = (np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64),
                         np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap),
                         np.empty((cap, 3)), np.empty((cap, 3)), np.empty((cap, 3)),
                         np.empty((cap, 3)), np.empty(cap, dtype=np.bool_), np.empty(cap, dtype=np.int64))
        out = self._out
        pressure = self._pressure
        na, diss, stored, work = _deformable_kernel(
            nc, c_point, c_tri, c_body, c_bary, c_dist, c_normal,
            self.surface_nodes, self._node_body, self.triangles, du, self.k_n, self.k_t,
            self.nbody, self._all_pairs, self._mu_all, self._pkeys, self._pmus,
            self.hist_key, self.hist_ft, self.hist_f, self.hist_slave, self.hist_m, self.hist_w,
            forces, self.node_area, *out, pressure)
        slave, mtri, mbody, gap, fn, ft, f, normal, bary, slip, key = (a[:na].copy() for a in out)
        order = np.argsort(key, kind="stable")
        self.hist_key = np.ascontiguousarray(key[order])
        self.hist_ft = np.ascontiguousarray(ft[order])
        self.hist_f = np.ascontiguousarray(f[order])
        self.hist_slave = np.ascontiguousarray(slave[order])
        self.hist_m = np.ascontiguousarray(self.triangles[mtri[order]])
        self.hist_w = np.ascontiguousarray(bary[order])
        self.n_steps += 1
        return ContactStep(
            n_active=int(na), slave=slave, master_tri=mtri, master_body=self.body_ids[mbody],
            gap=gap, fn=fn, ft=ft, force=f, normal=normal, bary=bary, slipping=slip,
            pressure=pressure, dissipation=float(diss), stored_energy=float(stored),
            work=float(work), rebuilt=rebuilt, n_candidates=int(self._pp.shape[0]))

    def check_initial_penetration(self, x: np.ndarray, tolerance: float) -> None:
        """Raise InputError when bodies interpenetrate deeper than ``tolerance`` [m] at ``x``.

        The message names each offending body pair and its deepest penetration; nothing is
        pushed apart.  History and candidate lists are left untouched.
        """
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n_nodes, 3) or not np.all(np.isfinite(x)):
            raise InputError(f"x must be a finite array of shape ({self.n_nodes}, 3)")
        xs = x[self.surface_nodes]
        r = self.search_radius
        pp, pt = _candidate_pairs_core(xs, self._node_body, x, self.triangles, self._tri_body,
                                       self.nbody, r, None, False, np.empty(0, dtype=np.int64),
                                       np.empty((0, 3), dtype=np.int64))
        near = _alloc_nearest(pp.shape[0])
        nc = _nearest_kernel(xs, self._node_body, x, self.triangles, self._tri_body, pp, pt, r, *near)
        point, _, body, _, dist = near[0][:nc], near[1][:nc], near[2][:nc], near[3][:nc], near[4][:nc]
        slave_body = self._node_body[point]
        if self._all_pairs:
            ok = slave_body != body
        else:
            ok = np.isin(slave_body * self.nbody + body, self._pkeys)
        deep = ok & (dist < -tolerance)
        if not deep.any():
            return
        a = np.minimum(slave_body[deep], body[deep])
        b = np.maximum(slave_body[deep], body[deep])
        depth = -dist[deep]
        pair_key = a * self.nbody + b
        lines = []
        for key in np.unique(pair_key):
            sel = pair_key == key
            lines.append(f"bodies {self.body_ids[key // self.nbody]} and {self.body_ids[key % self.nbody]}"
                         f" overlap by {depth[sel].max():.3e} m")
        raise InputError("initial interpenetration beyond tolerance "
                         f"{tolerance:.3e} m: " + "; ".join(lines))

    def max_stiffness(self) -> float:
        """Largest normal or tangential penalty stiffness [N/m] (for the stable time step)."""
        return float(max(self.k_n.max(), self.k_t.max()))


# ---------------------------------------------------------------------------------------------
# rigid analytic surfaces
# ---------------------------------------------------------------------------------------------
@dataclass
class RigidContactResult:
    """Result of a contact evaluation against a rigid surface.

    Attributes
    ----------
    forces : (n, 3) float array
        Contact forces on the nodes [N] (the array passed as ``forces``, if any).
    reaction : (3,) float array
        Force on the rigid surface [N] (minus the sum of the nodal forces).
    reaction_moment : (3,) float array
        Moment of the forces on the surface about ``moment_point`` [N m].
    fn : (n,) float array
        Normal force per node [N] (0 where separated).
    active : (n,) bool array
        Nodes in contact.
    slipping : (n,) bool array
        Nodes sliding.
    dissipation : float
        Frictional dissipation increment [J].
    stored_energy : float
        Elastic energy of the penalty springs now [J].
    """

    forces: np.ndarray
    reaction: np.ndarray
    reaction_moment: np.ndarray
    fn: np.ndarray
    active: np.ndarray
    slipping: np.ndarray
    dissipation: float
    stored_energy: float


@njit(cache=True)
def _rigid_kernel(x, du, sdu, sdu_per_node, gap, normal, kn, kt, mu, history, forces, mpoint,
                  fn_out, active, slipping, reaction, moment):
    diss = 0.0
    stored = 0.0
    for d in range(3):
        reaction[d] = 0.0
        moment[d] = 0.0
    for i in range(x.shape[0]):
        g = gap[i]
        if not g < 0.0:
            history[i, 0] = 0.0
            history[i, 1] = 0.0
            history[i, 2] = 0.0
            fn_out[i] = 0.0
            active[i] = False
            slipping[i] = False
            continue
        j = i if sdu_per_node else 0
        r0 = du[i, 0] - sdu[j, 0]
        r1 = du[i, 1] - sdu[j, 1]
        r2 = du[i, 2] - sdu[j, 2]
        f0, f1, f2, fn, ft0, ft1, ft2, dd, sl = _law_one(
            g, normal[i, 0], normal[i, 1], normal[i, 2], r0, r1, r2, kn[i], kt[i], mu[i],
            history[i, 0], history[i, 1], history[i, 2])
        history[i, 0] = ft0
        history[i, 1] = ft1
        history[i, 2] = ft2
        forces[i, 0] += f0
        forces[i, 1] += f1
        forces[i, 2] += f2
        fn_out[i] = fn
        active[i] = True
        slipping[i] = sl
        diss += dd
        stored += 0.5 * kn[i] * g * g + (ft0 * ft0 + ft1 * ft1 + ft2 * ft2) / (2.0 * kt[i])
        reaction[0] -= f0
        reaction[1] -= f1
        reaction[2] -= f2
        # force -f acts on the surface at the node's position
        px = x[i, 0] - mpoint[0]
        py = x[i, 1] - mpoint[1]
        pz = x[i, 2] - mpoint[2]
        moment[0] -= py * f2 - pz * f1
        moment[1] -= pz * f0 - px * f2
        moment[2] -= px * f1 - py * f0
    return diss, stored


@njit(cache=True, nogil=True)
def plane_contact_nodes(x0, u, nodes, x_last, p, n, sdu, d_rot, kn, kt, mu, history, f, gap, fn_out,
                        reaction, moment):  # pragma: no cover - compiled
    """The plane law on the solver's own arrays, fused (gather, geometry, law, scatter).

    For the nodes ``nodes`` of the flat interleaved arrays ``x0`` (reference coordinates) and
    ``u``: current position, increment since ``x_last`` (updated), gap ``(x - p) . n``, the
    law of :func:`rigid_plane_contact` with the plane's material moving by
    ``sdu + d_rot x (x - p)`` (translation at ``p`` and linearised rotation increment ``d_rot``,
    a 3-vector: a spin ``d_angle n`` about the normal, a roll about an in-plane axis), forces
    added into ``f``.
    ``reaction``/``moment`` receive the force on the plane and its moment about ``p``.
    Returns (dissipation, stored energy, active contacts).
    """
    diss = 0.0
    stored = 0.0
    n_act = 0
    n0, n1, n2 = n[0], n[1], n[2]
    w0, w1, w2 = d_rot[0], d_rot[1], d_rot[2]
    for d in range(3):
        reaction[d] = 0.0
        moment[d] = 0.0
    for i in range(nodes.shape[0]):
        j = 3 * nodes[i]
        x_0 = x0[j] + u[j]
        x_1 = x0[j + 1] + u[j + 1]
        x_2 = x0[j + 2] + u[j + 2]
        du0 = x_0 - x_last[i, 0]
        du1 = x_1 - x_last[i, 1]
        du2 = x_2 - x_last[i, 2]
        x_last[i, 0] = x_0
        x_last[i, 1] = x_1
        x_last[i, 2] = x_2
        px = x_0 - p[0]
        py = x_1 - p[1]
        pz = x_2 - p[2]
        g = px * n0 + py * n1 + pz * n2
        gap[i] = g
        if not g < 0.0:
            history[i, 0] = 0.0
            history[i, 1] = 0.0
            history[i, 2] = 0.0
            fn_out[i] = 0.0
            continue
        # slip increment relative to the plane's material point (d_rot x (x - p) for a rotation)
        r0 = du0 - sdu[0] - (w1 * pz - w2 * py)
        r1 = du1 - sdu[1] - (w2 * px - w0 * pz)
        r2 = du2 - sdu[2] - (w0 * py - w1 * px)
        f0, f1, f2, fn, ft0, ft1, ft2, dd, sl = _law_one(
            g, n0, n1, n2, r0, r1, r2, kn[i], kt[i], mu, history[i, 0], history[i, 1], history[i, 2])
        history[i, 0] = ft0
        history[i, 1] = ft1
        history[i, 2] = ft2
        f[j] += f0
        f[j + 1] += f1
        f[j + 2] += f2
        fn_out[i] = fn
        n_act += 1
        diss += dd
        stored += 0.5 * kn[i] * g * g + (ft0 * ft0 + ft1 * ft1 + ft2 * ft2) / (2.0 * kt[i])
        reaction[0] -= f0
        reaction[1] -= f1
        reaction[2] -= f2
        moment[0] -= py * f2 - pz * f1
        moment[1] -= pz * f0 - px * f2
        moment[2] -= px * f1 - py * f0
    return diss, stored, n_act


@njit(cache=True)
def _plane_geometry(x, p, n, gap, normal):
    for i in range(x.shape[0]):
        gap[i] = (x[i, 0] - p[0]) * n[0] + (x[i, 1] - p[1]) * n[1] + (x[i, 2] - p[2]) * n[2]
        normal[i, 0] = n[0]
        normal[i, 1] = n[1]
        normal[i, 2] = n[2]


@njit(cache=True)
def _cylinder_geometry(x, p, a, radius, inside, gap, normal):
    for i in range(x.shape[0]):
        dx = x[i, 0] - p[0]
        dy = x[i, 1] - p[1]
        dz = x[i, 2] - p[2]
        s = dx * a[0] + dy * a[1] + dz * a[2]
        rx = dx - s * a[0]
        ry = dy - s * a[1]
        rz = dz - s * a[2]
        r = np.sqrt(rx * rx + ry * ry + rz * rz)
        if r > 0.0:
            ex, ey, ez = rx / r, ry / r, rz / r
        else:
            ex, ey, ez = 0.0, 0.0, 0.0
        if inside:
            gap[i] = radius - r
            normal[i, 0] = -ex
            normal[i, 1] = -ey
            normal[i, 2] = -ez
        else:
            gap[i] = r - radius
            normal[i, 0] = ex
            normal[i, 1] = ey
            normal[i, 2] = ez
        if r == 0.0 and not inside:
            gap[i] = np.inf  # on the axis of a rod: undefined direction, treated as separated


def _unit3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be a finite 3-vector; got {v!r}")
    nrm = float(np.linalg.norm(a))
    if nrm == 0.0:
        raise InputError(f"{name} must not be the zero vector")
    return a / nrm


def _rigid_common(x, du, k_n, mu, history, surface_du, k_t, forces, moment_point):
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or not np.all(np.isfinite(x)):
        raise InputError(f"x must be a finite (n, 3) array; got shape {x.shape}")
    n = x.shape[0]
    du = np.ascontiguousarray(du, dtype=np.float64)
    if du.shape != x.shape or not np.all(np.isfinite(du)):
        raise InputError(f"du must be a finite array of shape {x.shape}")
    if not isinstance(history, np.ndarray) or history.shape != x.shape or history.dtype != np.float64 \
            or not history.flags.c_contiguous:
        raise InputError(f"history must be a C-contiguous float64 array of shape {x.shape} "
                         "(zeros at the start; it is updated in place)")
    kn = _per_node(k_n, n, "k_n", positive=True)
    kt = kn if k_t is None else _per_node(k_t, n, "k_t", positive=True)
    mu_a = _per_node(mu, n, "mu", positive=False)
    if surface_du is None:
        sdu = np.zeros((1, 3))
        per_node = False
    else:
        sdu = np.ascontiguousarray(surface_du, dtype=np.float64)
        if sdu.shape == (3,):
            sdu = sdu.reshape(1, 3)
            per_node = False
        elif sdu.shape == x.shape:
            per_node = True
        else:
            raise InputError(f"surface_du must be a 3-vector or have shape {x.shape}")
        if not np.all(np.isfinite(sdu)):
            raise InputError("surface_du contains NaN or infinite values")
    if forces is None:
        forces = np.zeros_like(x)
    elif not isinstance(forces, np.ndarray) or forces.shape != x.shape or forces.dtype != np.float64 \
            or not forces.flags.c_contiguous:
        raise InputError(f"forces must be a C-contiguous float64 array of shape {x.shape}")
    mp = np.zeros(3) if moment_point is None else np.asarray(moment_point, dtype=np.float64).reshape(3)
    return x, du, kn, kt, mu_a, sdu, per_node, forces, mp


def _run_rigid(x, du, sdu, per_node, gap, normal, kn, kt, mu_a, history, forces, mp):
    n = x.shape[0]
    fn = np.empty(n)
    active = np.empty(n, dtype=np.bool_)
    slipping = np.empty(n, dtype=np.bool_)
    reaction = np.empty(3)
    moment = np.empty(3)
    diss, stored = _rigid_kernel(x, du, sdu, per_node, gap, normal, kn, kt, mu_a, history, forces,
                                 mp, fn, active, slipping, reaction, moment)
    return RigidContactResult(forces=forces, reaction=reaction, reaction_moment=moment, fn=fn,
                              active=active, slipping=slipping, dissipation=float(diss),
                              stored_energy=float(stored))


def rigid_plane_contact(
    x: np.ndarray,
    du: np.ndarray,
    plane_point,
    plane_normal,
    k_n,
    mu,
    history: np.ndarray,
    *,
    plane_du=None,
    k_t=None,
    forces: np.ndarray | None = None,
    moment_point=None,
) -> RigidContactResult:
    """Penalty contact with Coulomb friction of nodes against a rigid plane (platen, wall).

    Parameters
    ----------
    x : (n, 3) float array
        Current coordinates of the nodes that may touch the plane [m].
    du : (n, 3) float array
        Their displacement increments since the previous call [m].
    plane_point : 3-vector
        A point of the plane now [m] (move it with the platen).
    plane_normal : 3-vector
        Outward normal of the plane (pointing to the side where the bodies are); normalised here.
    k_n : float or (n,) array
        Normal penalty stiffness [N/m].
    mu : float or (n,) array
        Friction coefficient (>= 0).
    history : (n, 3) float64 array
        Tangential force per node [N], zeros at the start; updated in place (zeroed where the
        node separates).  Keep one array per (surface, node set).
    plane_du : 3-vector or (n, 3) array, optional
        Displacement increment of the plane's material point under each node over the step [m]
        (a translating platen: its translation; a rotating one: per node); default at rest.
    k_t : float or (n,) array, optional
        Tangential penalty stiffness [N/m]; default ``k_n``.
    forces : (n, 3) float64 array, optional
        Array to add the nodal forces into; a new one by default.
    moment_point : 3-vector, optional
        Point about which ``reaction_moment`` is taken [m]; default the origin.

    Returns
    -------
    RigidContactResult
        Nodal forces, reaction force and moment on the plane, per-node normal force, active and
        slipping flags, dissipation increment and stored energy.
    """
    xx, dd, kn, kt, mu_a, sdu, per_node, forces, mp = _rigid_common(
        x, du, k_n, mu, history, plane_du, k_t, forces, moment_point)
    p = np.asarray(plane_point, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"plane_point must be a finite 3-vector; got {plane_point!r}")
    nrm = _unit3(plane_normal, "plane_normal")
    gap = np.empty(xx.shape[0])
    normal = np.empty_like(xx)
    _plane_geometry(xx, p, nrm, gap, normal)
    return _run_rigid(xx, dd, sdu, per_node, gap, normal, kn, kt, mu_a, history, forces, mp)


def rigid_cylinder_contact(
    x: np.ndarray,
    du: np.ndarray,
    axis_point,
    axis_direction,
    radius: float,
    k_n,
    mu,
    history: np.ndarray,
    *,
    inside: bool = True,
    surface_du=None,
    k_t=None,
    forces: np.ndarray | None = None,
    moment_point=None,
) -> RigidContactResult:
    """Penalty contact with Coulomb friction of nodes against a rigid circular cylinder.

    Parameters
    ----------
    x, du : (n, 3) float arrays
        Node coordinates and displacement increments [m].
    axis_point : 3-vector
        A point on the cylinder's axis [m].
    axis_direction : 3-vector
        Direction of the axis (normalised here).
    radius : float
        Cylinder radius [m] (> 0).
    k_n, mu, history, k_t, forces, moment_point
        As for :func:`rigid_plane_contact`.
    inside : bool
        True: the bodies are inside the cylinder (a cell wall); False: outside (a rod).
    surface_du : 3-vector or (n, 3) array, optional
        Displacement increment of the cylinder's material point under each node [m].

    Returns
    -------
    RigidContactResult
        As for :func:`rigid_plane_contact`.
    """
    xx, dd, kn, kt, mu_a, sdu, per_node, forces, mp = _rigid_common(
        x, du, k_n, mu, history, surface_du, k_t, forces, moment_point)
    p = np.asarray(axis_point, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"axis_point must be a finite 3-vector; got {axis_point!r}")
    a = _unit3(axis_direction, "axis_direction")
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"cylinder radius must be > 0; got {radius}")
    gap = np.empty(xx.shape[0])
    normal = np.empty_like(xx)
    _cylinder_geometry(xx, p, a, float(radius), bool(inside), gap, normal)
    return _run_rigid(xx, dd, sdu, per_node, gap, normal, kn, kt, mu_a, history, forces, mp)
