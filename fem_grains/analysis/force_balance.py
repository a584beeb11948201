"""Force balance between two strain levels (thesis ch. 7.3.4, Fig. 7-7).

The thesis takes the surface nodes that carry a contact force (the *active* contact nodes of
ch. 7.3.3) at four macroscopic axial strains (2.5, 5.5, 7.5 and 9.5 %), and for each of the three
intervals between consecutive levels (i_1, i_2, i_3) the nodes active at both ends (27,674,
49,168 and 34,057 common nodes). For every common node it plots the change of its normal contact
force Delta F_n and of its tangential contact force Delta F_t against the change of its
displacement magnitude Delta U (U = |u|, u the node's displacement from the start of the test),
and reads the near-symmetry of the distributions about Delta F = 0 as a balance of the rates of
gain and loss of force, the reason of the almost constant stress ratio (Radjai et al. 2012,
2017; Pouragh & Wan 2016).

Array-in/array-out, serial (gather the nodes to one rank first), SI units (N, m):

* :func:`nodal_contact_forces`: one snapshot's per-contact rows (a slave node touching two
  grains has two rows) reduced to **one record per node**: its normal force F_n is the sum of the
  normal force magnitudes of its active contacts (fn > 0), its tangential force vector the sum of
  theirs, F_t = |sum f_t| (the friction force the node receives), its displacement vector u.
  Nodes are named by a partition-independent id (the solver's input node index,
  :func:`~fem_grains.solver.active_surface.node_input_index`), so that the same node is found at
  both levels and on any number of ranks.
* :func:`force_balance`: the common nodes of two such records and their Delta F_n = F_n(b) -
  F_n(a), Delta F_t = F_t(b) - F_t(a), Delta U = |u(b)| - |u(a)| (the thesis's change of the
  displacement magnitude; beside it the length of the displacement increment |u(b) - u(a)|).
* :func:`force_balance_summary`: the JSON-ready block of an interval: node counts (active at each
  level, common, gained and lost), mean / median / std of Delta F_n, Delta F_t and Delta U, and
  the fraction of common nodes gaining (Delta F > 0) and losing (Delta F < 0) force;
  :func:`plot_force_balance`: Fig. 7-7's scatter plots and histograms, one row per interval.
* :func:`gather_nodal_forces` (solver level, collective under MPI): the active grain-grain
  contact nodes of a solver's :class:`~fem_grains.solver.contact.BodyContact`, with their ids,
  forces and displacements, gathered to rank 0 (each node found once, by the rank that owns it:
  the contact's slaves are owned nodes).

Only grain-grain contacts count (as in ch. 7.3.3: the contact areas between grains): the
membrane's and the platens' contacts are other interactions and are left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = ["NodalForces", "ForceBalance", "nodal_contact_forces", "force_balance", "force_balance_summary",
           "plot_force_balance", "gather_nodal_forces"]


@dataclass(frozen=True)
class NodalForces:
    """The active contact nodes of one snapshot, one row per node (sorted by node id).

    Attributes
    ----------
    node : (n,) int array
        Partition-independent node ids (unique, increasing).
    normal_force : (n,) array
        Normal contact force magnitude F_n of the node, N (> 0: only active nodes).
    tangential_force : (n, 3) array
        Tangential (friction) contact force vector on the node, N.
    displacement : (n, 3) array
        Displacement of the node from the reference configuration, m.
    """

    node: npt.NDArray[np.int64]
    normal_force: npt.NDArray[np.float64]
    tangential_force: npt.NDArray[np.float64]
    displacement: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.node)

    @property
    def tangential_magnitude(self) -> npt.NDArray[np.float64]:
        """F_t = |tangential force|, N."""
        return np.linalg.norm(self.tangential_force, axis=1)

    @property
    def displacement_magnitude(self) -> npt.NDArray[np.float64]:
        """U = |u|, m."""
        return np.linalg.norm(self.displacement, axis=1)

    def arrays(self) -> dict[str, npt.NDArray]:
        """The four arrays by attribute name (for ``np.savez``)."""
        return {"node": self.node, "normal_force": self.normal_force, "tangential_force": self.tangential_force,
                "displacement": self.displacement}


@dataclass(frozen=True)
class ForceBalance:
    """One interval between two strain levels (:func:`force_balance`).

    Attributes
    ----------
    node : (m,) int array
        The common nodes (active at both levels), increasing.
    d_normal_force, d_tangential_force : (m,) arrays
        Delta F_n and Delta F_t (later minus earlier), N.
    d_displacement : (m,) array
        Delta U = |u(b)| - |u(a)|, m (the thesis's change of the displacement magnitude).
    displacement_increment : (m,) array
        |u(b) - u(a)|, m (how far the node moved in the interval).
    n_first, n_second : int
        Active nodes at the earlier and at the later level.
    """

    node: npt.NDArray[np.int64]
    d_normal_force: npt.NDArray[np.float64]
    d_tangential_force: npt.NDArray[np.float64]
    d_displacement: npt.NDArray[np.float64]
    displacement_increment: npt.NDArray[np.float64]
    n_first: int
    n_second: int

    def __len__(self) -> int:
        return len(self.node)


def _finite(a, shape_tail: tuple, name: str, n: int | None = None) -> npt.NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail or (n is not None and len(arr) != n):
        want = ("n",) + shape_tail if n is None else (n,) + shape_tail
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def nodal_contact_forces(node: npt.ArrayLike, normal_force: npt.ArrayLike, tangential_force: npt.ArrayLike,
                         displacement: npt.ArrayLike) -> NodalForces:
    """One record per active contact node from the per-contact rows of a snapshot.

    Parameters
    ----------
    node : (c,) int array
        Partition-independent id of the slave node of each nodal contact (a node touching two
        grains appears twice).
    normal_force : (c,) array
        Normal force magnitude of each contact, N (>= 0; rows with 0 are not active and dropped).
    tangential_force : (c, 3) or (c,) array
        Tangential force vector on the slave, N; or its magnitude (then a node's F_t is the sum
        of its contacts' magnitudes, exact for a node with one contact).
    displacement : (c, 3) array
        Displacement of the slave node, m (the same for every row of a node).

    Returns
    -------
    NodalForces
        Sorted by node id; F_n the sum over the node's active contacts, the tangential vector
        their sum (a magnitude input is stored as (F_t, 0, 0)).
    """
    ids = np.asarray(node)
    if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
        raise InputError(f"node must be a 1-D integer array, got shape {ids.shape} {ids.dtype}")
    c = len(ids)
    fn = _finite(normal_force, (), "normal_force", c)
    if np.any(fn < 0):
        raise InputError("normal contact forces must be >= 0")
    ft = np.asarray(tangential_force, dtype=np.float64)
    if ft.ndim == 1:
        ft = np.column_stack([_finite(ft, (), "tangential_force", c), np.zeros((c, 2))])
        if np.any(ft[:, 0] < 0):
            raise InputError("tangential force magnitudes must be >= 0")
    else:
        ft = _finite(ft, (3,), "tangential_force", c)
    u = _finite(displacement, (3,), "displacement", c)
    act = fn > 0
    ids, fn, ft, u = ids[act].astype(np.int64), fn[act], ft[act], u[act]
    uniq, first, inv = np.unique(ids, return_index=True, return_inverse=True)
    inv = inv.ravel()
    m = len(uniq)
    if not np.allclose(u, u[first][inv], rtol=0.0, atol=0.0):
        raise InputError("the rows of one node have different displacements")
    fsum = np.bincount(inv, fn, minlength=m)
    tsum = np.stack([np.bincount(inv, ft[:, k], minlength=m) for k in range(3)], axis=1) if m else np.zeros((0, 3))
    return NodalForces(node=uniq, normal_force=fsum, tangential_force=tsum, displacement=u[first].reshape(-1, 3))


def _validated(r: NodalForces, name: str) -> NodalForces:
    if not isinstance(r, NodalForces):
        raise InputError(f"{name} must be a NodalForces record (nodal_contact_forces), got {type(r).__name__}")
    if len(r.node) > 1 and np.any(np.diff(r.node) <= 0):
        raise InputError(f"{name}.node must be unique and increasing (nodal_contact_forces sorts it)")
    return r


def force_balance(first: NodalForces, second: NodalForces) -> ForceBalance:
    """Changes of the nodal contact forces between two strain levels at their common nodes.

    Parameters
    ----------
    first, second
        The active contact nodes at the earlier and the later level (:func:`nodal_contact_forces`).

    Returns
    -------
    ForceBalance
        Delta F_n, Delta F_t (= |f_t(b)| - |f_t(a)|), Delta U (= |u(b)| - |u(a)|) and |u(b) - u(a)|
        of every node active at both levels (ch. 7.3.4).
    """
    a, b = _validated(first, "first"), _validated(second, "second")
    common, ia, ib = np.intersect1d(a.node, b.node, assume_unique=True, return_indices=True)
    return ForceBalance(
        node=common.astype(np.int64),
        d_normal_force=b.normal_force[ib] - a.normal_force[ia],
        d_tangential_force=b.tangential_magnitude[ib] - a.tangential_magnitude[ia],
        d_displacement=b.displacement_magnitude[ib] - a.displacement_magnitude[ia],
        displacement_increment=np.linalg.norm(b.displacement[ib] - a.displacement[ia], axis=1),
        n_first=len(a), n_second=len(b))


def _stats(x: npt.NDArray) -> dict:
    if len(x) == 0:
        return {"mean": None, "median": None, "std": None}
    return {"mean": float(np.mean(x)), "median": float(np.median(x)), "std": float(np.std(x))}


def force_balance_summary(fb: ForceBalance, strains: tuple[float, float] | None = None) -> dict:
    """The JSON-ready block of one interval (ch. 7.3.4).

    Parameters
    ----------
    fb
        :func:`force_balance` of the interval.
    strains
        The interval's two axial strains (reported as ``strains``).

    Returns
    -------
    dict
        ``common_nodes``; ``active_nodes_first`` / ``_second``; ``nodes_lost`` (active at the
        first level only) and ``nodes_gained`` (at the second only); ``d_normal_force``,
        ``d_tangential_force``, ``d_displacement`` (Delta U) and ``displacement_increment``, each
        ``{mean, median, std}`` (N, m; None without common nodes); ``fraction_gaining`` and
        ``fraction_losing`` ``{normal, tangential}`` (share of the common nodes with Delta F > 0 and
        < 0; the rest did not change); ``fraction_gaining_normal`` and
        ``fraction_gaining_tangential`` (the same, flat). The thesis's reading: near 0.5 gaining
        and 0.5 losing with a median near 0 is the balance of gain and loss.
    """
    if not isinstance(fb, ForceBalance):
        raise InputError(f"fb must be a ForceBalance (force_balance), got {type(fb).__name__}")
    m = len(fb)

    def frac(mask) -> float | None:
        return float(np.count_nonzero(mask)) / m if m else None

    out: dict = {} if strains is None else {"strains": [float(e) for e in strains]}
    gain = {"normal": frac(fb.d_normal_force > 0), "tangential": frac(fb.d_tangential_force > 0)}
    lose = {"normal": frac(fb.d_normal_force < 0), "tangential": frac(fb.d_tangential_force < 0)}
    out.update(common_nodes=m, active_nodes_first=int(fb.n_first), active_nodes_second=int(fb.n_second),
               nodes_lost=int(fb.n_first - m), nodes_gained=int(fb.n_second - m),
               d_normal_force=_stats(fb.d_normal_force), d_tangential_force=_stats(fb.d_tangential_force),
               d_displacement=_stats(fb.d_displacement), displacement_increment=_stats(fb.displacement_increment),
               fraction_gaining=gain, fraction_losing=lose, fraction_gaining_normal=gain["normal"],
               fraction_gaining_tangential=gain["tangential"],
               definition="nodes active (normal contact force > 0) at both strains; dF_n, dF_t: change of the "
               "node's normal force (sum over its grain-grain contacts) and of the magnitude of its tangential "
               "force vector; dU: change of |u| (u the displacement from the start); units N, m (ch. 7.3.4)")
    return out


def plot_force_balance(intervals: list[tuple[ForceBalance, dict]], path: str | Path, title: str = "") -> Path:
    """Fig. 7-7: per interval (one row each) Delta F_n against Delta U, Delta F_t against Delta U
    (scatter, Delta U in um) and the histograms of Delta F_n and Delta F_t (N), with the share of
    the common nodes gaining and losing force and the median.

    Parameters
    ----------
    intervals
        ``(force_balance(a, b), force_balance_summary(...))`` of each interval.
    path
        PNG to write.
    """
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    n = max(1, len(intervals))
    fig, ax = plt.subplots(n, 4, figsize=(15, 3.1 * n), squeeze=False)
    for i, (fb, sm) in enumerate(intervals):
        lab = f"i{i + 1}"
        if sm.get("strains"):
            lab += f": {100 * sm['strains'][0]:.2f} -> {100 * sm['strains'][1]:.2f} %"
        du = 1e6 * fb.d_displacement
        for j, (d, name) in enumerate(((fb.d_normal_force, "n"), (fb.d_tangential_force, "t"))):
            a = ax[i, j]
            a.scatter(du, d, s=3 if len(d) > 2000 else 8, alpha=0.5, lw=0)
            a.axhline(0.0, color="k", lw=0.6)
            a.axvline(0.0, color="k", lw=0.6)
            a.set_xlabel("Delta U (um)")
            a.set_ylabel(f"Delta F_{name} (N)")
            a.set_title(f"{lab}, {len(fb)} common nodes", fontsize=8)
            h = ax[i, 2 + j]
            if len(d):
                lim = float(np.max(np.abs(d))) or 1.0
                h.hist(d, bins=41, range=(-lim, lim), color="C1" if name == "t" else "C0", alpha=0.8)
            h.axvline(0.0, color="k", lw=0.6)
            h.set_xlabel(f"Delta F_{name} (N)")
            h.set_ylabel("nodes")
            key = "normal" if name == "n" else "tangential"
            g, lo = sm["fraction_gaining"][key], sm["fraction_losing"][key]
            med = sm[f"d_{key}_force"]["median"]
            h.set_title("no common nodes" if g is None else
                        f"gaining {100 * g:.1f} %, losing {100 * lo:.1f} %, median {med:.3g} N", fontsize=8)
    if not intervals:
        ax[0, 0].set_title("fewer than two snapshots: no interval", fontsize=9)
    fig.suptitle(title or "force balance between strain levels (cf. Fig. 7-7)")
    fig.tight_layout()
    return save_figure(fig, path)


def gather_nodal_forces(model, interactions, u: npt.ArrayLike) -> NodalForces | None:
    """The active grain-grain contact nodes of the last step, gathered to rank 0 (collective).

    Parameters
    ----------
    model
        The :class:`~fem_grains.solver.model.DiscreteModel`.
    interactions
        The solver's interactions; every :class:`~fem_grains.solver.contact.BodyContact` among
        them contributes its last :class:`~fem_grains.solver.contact.node_to_surface.ContactStep`.
    u : (3 n_local,) array
        The displacement of the local nodes (the solver's ``u.array``), m.

    Returns
    -------
    NodalForces or None
        On rank 0 :func:`nodal_contact_forces` of every rank's contacts, the nodes named by their
        input index (:func:`~fem_grains.solver.active_surface.node_input_index`); None elsewhere.
    """
    from fem_grains.solver.active_surface import node_input_index
    from fem_grains.solver.contact import BodyContact

    uu = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    nin = node_input_index(model)
    parts = [(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))]
    for p in interactions:
        st = getattr(p, "last", None) if isinstance(p, BodyContact) else None
        if st is not None and st.n_active:
            local = np.asarray(p.nodes)[st.slave]
            parts.append((nin[local], np.asarray(st.fn, np.float64), np.asarray(st.ft, np.float64).reshape(-1, 3),
                          uu[local]))
    mine = tuple(np.concatenate([q[k] for q in parts]) for k in range(4))
    allp = model.comm.gather(mine, root=0)
    if model.comm.rank != 0:
        return None
    return nodal_contact_forces(*(np.concatenate([q[k] for q in allp]) for k in range(4)))
