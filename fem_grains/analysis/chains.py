"""Force chains and stress chains of a grain assembly (thesis ch. 2.4, ch. 7.3.5, Fig. 7-8).

Array-in/array-out tools, serial (gather the nodal contacts to one rank first), SI units:

* :func:`pair_contact_forces`: the grain-pair contacts from the nodal contacts of the
  node-to-surface contact (:class:`~fem_grains.solver.contact.node_to_surface.ContactStep`). **The
  force of a grain-pair contact is the sum of its nodal contact forces**: every active slave node
  of grain a against grain b and of b against a (the contact is treated both ways) adds its
  normal force magnitude ``fn`` to the pair's normal force, and its force vector, oriented as the
  force that the lower-numbered grain receives, to the pair's resultant.
* :func:`force_chains`: the strong network, the grain-pair contacts whose normal force exceeds
  ``factor`` (3 in ch. 7.3.5) times the mean normal force of all active grain-pair contacts, and
  the grains taking part in them (the force-chain grains);
* :func:`stress_chains`: the same number of grains with the highest value of a per-grain stress
  measure (the mean von Mises stress in ch. 7.3.5; the major principal stress is another);
* :func:`chain_overlap`: the share of the force-chain grains that are also stress-chain grains,
  per cent (ch. 7.3.5: 47.8 % of about 200 grains at 9.5 % axial strain in triaxial compression);
* :func:`chain_summary`: all of it as one JSON-ready block; :func:`plot_chains`: the picture of
  both networks between the grain centroids.

Solver-level helpers (collective under MPI): :func:`gather_nodal_contacts` (the nodal contacts
of a solver's :class:`~fem_grains.solver.contact.BodyContact`, gathered to rank 0) and
:func:`grain_centroids`.

Contacts with rigid walls or platens are not grain-pair contacts and are left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.contact import BodyContact

__all__ = ["PairForces", "ForceChains", "pair_contact_forces", "force_chains", "stress_chains", "chain_overlap",
           "chain_summary", "plot_chains", "gather_nodal_contacts", "grain_centroids"]

#: Strong-chain threshold of ch. 7.3.5: 3 x the mean normal contact force.
STRONG_FACTOR = 3.0


@dataclass(frozen=True)
class PairForces:
    """Grain-pair contacts (sorted by pair).

    Attributes
    ----------
    pairs : (p, 2) int array
        Grain ids (lower first).
    normal_force : (p,) array
        Sum of the nodal normal contact forces of the pair, N.
    force : (p, 3) array
        Resultant contact force on the lower-numbered grain of the pair, N.
    n_nodes : (p,) int array
        Active nodal contacts of the pair (both ways).
    """

    pairs: npt.NDArray[np.int64]
    normal_force: npt.NDArray[np.float64]
    force: npt.NDArray[np.float64]
    n_nodes: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.pairs)


@dataclass(frozen=True)
class ForceChains:
    """The strong contact network (:func:`force_chains`).

    Attributes
    ----------
    strong : (p,) bool array
        Grain-pair contacts above the threshold.
    mean_normal_force, threshold : float
        Mean normal force of the active grain-pair contacts and ``factor`` times it, N.
    grains : (g,) int array
        Sorted ids of the grains in at least one strong contact.
    """

    strong: npt.NDArray[np.bool_]
    mean_normal_force: float
    threshold: float
    grains: npt.NDArray[np.int64]


def _ids(a, name: str) -> npt.NDArray[np.int64]:
    arr = np.asarray(a)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise InputError(f"{name} must be a 1-D integer array, got shape {arr.shape} {arr.dtype}")
    return arr.astype(np.int64)


def pair_contact_forces(
    slave_grain: npt.ArrayLike, master_grain: npt.ArrayLike, normal_force: npt.ArrayLike,
    force: npt.ArrayLike | None = None,
) -> PairForces:
    """Grain-pair contact forces as sums of the nodal contact forces.

    Parameters
    ----------
    slave_grain, master_grain : (c,) int arrays
        For each active nodal contact, the grain of its slave node and the grain of the master
        surface (e.g. ``model.node_body[BodyContact.nodes[step.slave]]`` and ``step.master_body``).
    normal_force : (c,) array
        Normal force magnitude of each nodal contact, N (>= 0).
    force : (c, 3) array, optional
        Force on the slave node, N; default the zero vector (then :attr:`PairForces.force` is 0).

    Returns
    -------
    PairForces
        One row per grain pair with at least one nodal contact.
    """
    a, b = _ids(slave_grain, "slave_grain"), _ids(master_grain, "master_grain")
    fn = np.asarray(normal_force, dtype=np.float64)
    if a.shape != b.shape or fn.shape != a.shape:
        raise InputError(f"slave_grain {a.shape}, master_grain {b.shape} and normal_force {fn.shape} must have "
                         "the same length")
    if not np.all(np.isfinite(fn)) or np.any(fn < 0):
        raise InputError("normal contact forces must be finite and >= 0")
    if np.any(a == b):
        raise InputError("a nodal contact joins a grain to itself: not a grain-pair contact")
    f = np.zeros((len(a), 3)) if force is None else np.asarray(force, dtype=np.float64)
    if f.shape != (len(a), 3) or not np.all(np.isfinite(f)):
        raise InputError(f"force must be a finite ({len(a)}, 3) array, got {f.shape}")
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    pairs, inv = np.unique(np.stack([lo, hi], axis=1).reshape(-1, 2), axis=0, return_inverse=True)
    inv = inv.ravel()
    p = len(pairs)
    sign = np.where(a == lo, 1.0, -1.0)  # force on the slave -> force on the lower grain
    fs = f * sign[:, None]
    res = np.stack([np.bincount(inv, fs[:, k], minlength=p) for k in range(3)], axis=1) if p else np.zeros((0, 3))
    return PairForces(pairs=pairs.astype(np.int64), normal_force=np.bincount(inv, fn, minlength=p),
                      force=res, n_nodes=np.bincount(inv, minlength=p).astype(np.int64))


def force_chains(pairs: npt.ArrayLike, normal_force: npt.ArrayLike, factor: float = STRONG_FACTOR) -> ForceChains:
    """The strong network: grain-pair contacts with a normal force above ``factor`` x the mean.

    The mean is taken over the active grain-pair contacts (normal force > 0), as the thesis's
    "3 times the mean normal contact force" (ch. 7.3.5).

    Parameters
    ----------
    pairs : (p, 2) int array
        Grain ids of each contact.
    normal_force : (p,) array
        Normal force of each contact, N (e.g. :attr:`PairForces.normal_force`).
    factor : float
        Threshold over the mean (> 0).
    """
    pr = np.asarray(pairs)
    fn = np.asarray(normal_force, dtype=np.float64)
    if pr.ndim != 2 or pr.shape[1] != 2 or fn.shape != (len(pr),):
        raise InputError(f"pairs must be (p, 2) and normal_force (p,), got {pr.shape} and {fn.shape}")
    if not np.all(np.isfinite(fn)) or np.any(fn < 0):
        raise InputError("normal contact forces must be finite and >= 0")
    if not (np.isfinite(factor) and factor > 0):
        raise InputError(f"the strong-chain factor must be > 0, got {factor}")
    active = fn > 0
    mean = float(fn[active].mean()) if active.any() else 0.0
    threshold = factor * mean
    strong = active & (fn > threshold)
    grains = np.unique(pr[strong].astype(np.int64)) if strong.any() else np.zeros(0, np.int64)
    return ForceChains(strong=strong, mean_normal_force=mean, threshold=threshold, grains=grains)


def stress_chains(grain_ids: npt.ArrayLike, values: npt.ArrayLike, n: int) -> npt.NDArray[np.int64]:
    """The ``n`` grains with the highest ``values`` (e.g. mean von Mises stress, Pa), sorted by id.

    Ties are broken by the lower grain id, so that the choice is reproducible.
    """
    ids = _ids(grain_ids, "grain_ids")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != ids.shape or not np.all(np.isfinite(v)):
        raise InputError(f"values must be finite, one per grain ({ids.shape}), got {v.shape}")
    if len(np.unique(ids)) != len(ids):
        raise InputError("grain_ids holds repeated ids")
    n = int(n)
    if n < 0 or n > len(ids):
        raise InputError(f"n must lie in [0, {len(ids)}] (the number of grains), got {n}")
    order = np.lexsort((ids, -v))  # highest value first, then the lower id
    return np.sort(ids[order[:n]])


def chain_overlap(force_grains: npt.ArrayLike, stress_grains: npt.ArrayLike) -> float:
    """Per cent of the force-chain grains that are also stress-chain grains (NaN when there
    are no force-chain grains). With sets of the same size, as in ch. 7.3.5, it is symmetric."""
    f = np.unique(_ids(force_grains, "force_grains"))
    s = np.unique(_ids(stress_grains, "stress_grains"))
    if f.size == 0:
        return float("nan")
    return 100.0 * np.intersect1d(f, s).size / f.size


def chain_summary(pf: PairForces, grain_ids: npt.ArrayLike, von_mises_mean: npt.ArrayLike,
                  factor: float = STRONG_FACTOR, extra_measures: dict | None = None) -> dict:
    """Force chains, stress chains and their overlap as one JSON-ready block.

    Parameters
    ----------
    pf
        The grain-pair contacts (:func:`pair_contact_forces`).
    grain_ids, von_mises_mean : (g,) arrays
        Every grain and its volume-mean von Mises stress, Pa.
    factor
        The strong-chain threshold over the mean normal force.
    extra_measures
        Other per-grain stress measures (name -> (g,) values) whose top grains are compared
        with the force chains as well (e.g. ``{"major_principal_stress": ...}``).

    Returns
    -------
    dict
        ``definition`` (text), ``strong_factor``, ``n_pair_contacts``, ``mean_normal_force_N``,
        ``threshold_N``, ``n_strong_contacts``, ``n_force_chain_grains``, ``n_stress_chain_grains``,
        ``n_both``, ``overlap_percent`` (None when there is no strong contact),
        ``force_chain_grains`` and ``stress_chain_grains`` (ids), and per extra measure
        ``overlap_percent_<name>``.
    """
    fc = force_chains(pf.pairs, pf.normal_force, factor)
    ids = _ids(grain_ids, "grain_ids")
    n = len(fc.grains)
    sc = stress_chains(ids, von_mises_mean, n)
    ov = chain_overlap(fc.grains, sc)
    out = {
        "definition": (f"force chains: grains in grain-pair contacts whose normal force (the sum of the pair's "
                       f"nodal normal contact forces, both ways) exceeds {factor:g} x the mean over the active "
                       "grain-pair contacts; stress chains: the same number of grains with the highest "
                       "volume-mean von Mises stress; overlap: per cent of the force-chain grains in both "
                       "(ch. 7.3.5)"),
        "strong_factor": float(factor),
        "n_pair_contacts": int(np.count_nonzero(pf.normal_force > 0)),
        "mean_normal_force_N": fc.mean_normal_force,
        "threshold_N": fc.threshold,
        "n_strong_contacts": int(fc.strong.sum()),
        "n_force_chain_grains": n,
        "n_stress_chain_grains": int(len(sc)),
        "n_both": int(np.intersect1d(fc.grains, sc).size),
        "overlap_percent": None if not np.isfinite(ov) else float(ov),
        "force_chain_grains": fc.grains.tolist(),
        "stress_chain_grains": sc.tolist(),
    }
    for name, vals in (extra_measures or {}).items():
        o = chain_overlap(fc.grains, stress_chains(ids, vals, n))
        out[f"overlap_percent_{name}"] = None if not np.isfinite(o) else float(o)
    return out


def plot_chains(
    centroids: npt.ArrayLike, grain_ids: npt.ArrayLike, pf: PairForces, von_mises_mean: npt.ArrayLike,
    summary: dict, path: str | Path, title: str = "", length_unit: tuple[str, float] = ("mm", 1e3),
) -> Path:
    """Force network beside stress chains (Fig. 7-8), both in 3-D between the grain centroids.

    Left: every grain-pair contact as a line between the two centroids, width by normal force,
    the strong ones (:func:`force_chains`) red, the others grey. Right: every grain as a dot at
    its centroid, the stress-chain grains coloured by their mean von Mises stress, the ones also
    on a force chain ringed, the force-chain grains outside the stress chains as red crosses and
    the strong chains as thin red lines, with the overlap in per cent.

    Parameters
    ----------
    centroids : (g, 3) array
        Grain centroids, m, one per ``grain_ids``.
    grain_ids, von_mises_mean : (g,) arrays
        Grains and their mean von Mises stress, Pa.
    pf
        Grain-pair contacts.
    summary
        :func:`chain_summary` of the same data.
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: F401  (registers the 3-D axes)

    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    ids = _ids(grain_ids, "grain_ids")
    c = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    if len(c) != len(ids):
        raise InputError(f"centroids {c.shape} must have one row per grain ({len(ids)})")
    unit, scale = length_unit
    c = c * scale
    row = {int(g): k for k, g in enumerate(ids)}
    fc = force_chains(pf.pairs, pf.normal_force, summary.get("strong_factor", STRONG_FACTOR))
    keep = np.array([int(a) in row and int(b) in row for a, b in pf.pairs], dtype=bool)
    fig = plt.figure(figsize=(12.5, 5.6))
    ax1 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    fmax = float(pf.normal_force.max()) if len(pf) else 1.0
    if keep.any():
        seg = np.stack([c[[row[int(a)] for a in pf.pairs[keep, 0]]], c[[row[int(b)] for b in pf.pairs[keep, 1]]]],
                       axis=1)
        width = 0.4 + 5.6 * pf.normal_force[keep] / (fmax or 1.0)
        strong = fc.strong[keep]
        for mask, colour, label in ((~strong, "0.6", "contact"), (strong, "tab:red", f"strong (> {fc.threshold:.3g} N)")):
            if mask.any():
                ax1.add_collection3d(Line3DCollection(seg[mask], colors=colour, linewidths=width[mask], label=label))
    ax1.scatter(*c.T, s=6, c="k", depthshade=False)
    ax1.set_title(f"contact-force network: {summary['n_pair_contacts']} grain-pair contacts, "
                  f"{summary['n_strong_contacts']} strong (> {summary['strong_factor']:g} x mean "
                  f"{summary['mean_normal_force_N']:.3g} N)\nline width by normal force (max {fmax:.3g} N)", fontsize=8)
    if ax1.get_legend_handles_labels()[0]:
        ax1.legend(fontsize=7, loc="upper left")
    vm = np.asarray(von_mises_mean, dtype=np.float64) / 1e6
    stress = np.isin(ids, summary["stress_chain_grains"])
    both = stress & np.isin(ids, summary["force_chain_grains"])
    ax2.scatter(*c[~stress].T, s=10, c="0.75", depthshade=False, label="other grains")
    sc = ax2.scatter(*c[stress].T, s=70, c=vm[stress], cmap="jet", vmin=0.0, vmax=max(float(vm.max()), 1e-12),
                     depthshade=False, label="stress-chain grains")
    if both.any():
        ax2.scatter(*c[both].T, s=160, facecolors="none", edgecolors="k", linewidths=1.2, depthshade=False,
                    label="also on a force chain")
    only_force = np.isin(ids, summary["force_chain_grains"]) & ~stress
    if only_force.any():
        ax2.scatter(*c[only_force].T, s=50, marker="x", c="tab:red", depthshade=False,
                    label="force chain only")
    if keep.any() and fc.strong[keep].any():  # the strong chains, thin, for orientation
        ax2.add_collection3d(Line3DCollection(seg[fc.strong[keep]], colors="tab:red", linewidths=0.8, alpha=0.5))
    cb = fig.colorbar(sc, ax=ax2, shrink=0.7, pad=0.08)
    cb.set_label("grain's mean von Mises stress (MPa)", fontsize=8)
    ov = summary.get("overlap_percent")
    ax2.set_title(f"stress chains: the {summary['n_stress_chain_grains']} grains of highest mean von Mises stress\n"
                  f"overlap with the {summary['n_force_chain_grains']} force-chain grains: "
                  f"{'n/a' if ov is None else f'{ov:.1f} %'} (thesis ch. 7.3.5: 47.8 %)", fontsize=8)
    ax2.legend(fontsize=7, loc="upper left")
    lo, hi = c.min(axis=0), c.max(axis=0)
    for ax in (ax1, ax2):
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(hi - lo, 1e-12))
        ax.view_init(elev=18, azim=-60)
        for lab, setter in zip("xyz", (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)):
            setter(f"{lab} ({unit})", fontsize=7)
        ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.02, right=0.95, bottom=0.04, top=0.88, wspace=0.12)
    return save_figure(fig, path)


# ================================================================== solver level (collective)
def grain_centroids(model, u: npt.ArrayLike, labels: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Volume-weighted centroids (m) of the grains ``labels`` (sorted body ids) in the
    configuration x0 + u of a :class:`~fem_grains.solver.model.DiscreteModel`, on every rank
    (collective: owned cells, one allreduce; the cell centroids weighted by the reference
    volumes)."""
    labels = np.asarray(labels, dtype=np.int64)
    x = model.x0.reshape(-1, 3) + np.asarray(u).reshape(-1, 3)
    c = x[model.cells].mean(axis=1)
    g = np.searchsorted(labels, model.cell_body)
    n = len(labels)
    local = np.column_stack([np.bincount(g, model.vol, minlength=n)]
                            + [np.bincount(g, model.vol * c[:, k], minlength=n) for k in range(3)])
    glob = np.empty_like(local)
    model.comm.Allreduce(np.ascontiguousarray(local), glob, op=MPI.SUM)
    return glob[:, 1:] / np.maximum(glob[:, :1], 1e-300)


def gather_nodal_contacts(model, interactions) -> tuple[npt.NDArray, ...] | None:
    """The active grain-grain nodal contacts of the last step, gathered to rank 0 (collective).

    Parameters
    ----------
    model
        The :class:`~fem_grains.solver.model.DiscreteModel`.
    interactions
        The solver's interactions; every :class:`~fem_grains.solver.contact.BodyContact` among
        them contributes its last :class:`~fem_grains.solver.contact.node_to_surface.ContactStep`.

    Returns
    -------
    tuple or None
        On rank 0 the arguments of :func:`pair_contact_forces`: slave grain, master grain,
        normal force (N) and force on the slave (N) of each nodal contact (found once, by the
        rank owning its slave node); None on the other ranks.
    """
    rows = [np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))]
    parts = [rows]
    for p in interactions:
        st = getattr(p, "last", None) if isinstance(p, BodyContact) else None
        if st is not None and st.n_active:
            slave_body = model.node_body[np.asarray(p.nodes)[st.slave]].astype(np.int64)
            parts.append([slave_body, np.asarray(st.master_body, np.int64), np.asarray(st.fn),
                          np.asarray(st.force).reshape(-1, 3)])
    mine = [np.concatenate([q[k] for q in parts]) for k in range(4)]
    allp = model.comm.gather(mine, root=0)
    if model.comm.rank != 0:
        return None
    return tuple(np.concatenate([q[k] for q in allp]) for k in range(4))
