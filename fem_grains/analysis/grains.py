"""Per-grain analysis of a grain assembly (thesis ch. 3.3.4, Table 3-1, Figs. 3-13 to 3-15).

Array-level tools (SI units, serial):

* :func:`rigid_fit`: the best rigid motion of a node set (translation of its weighted centroid,
  rotation by the Kabsch/Umeyama construction without scaling) and the deformation left over;
* :func:`tet_inertia`: the exact inertia tensor (Eq. 3-8) of a body of P1 tetrahedra about its
  centre of mass; :func:`principal_axes`: its principal moments and axes;
* :func:`stress_invariants`: I1, J2 and the von Mises stress of Voigt stress rows (defined in
  :mod:`fem_grains.solver.materials.invariants`, re-exported here).

Solver-level tools (collective under MPI: every rank calls them, each contributes only its
owned nodes and owned cells, the sums are reduced so that 1 and n ranks agree to round-off):

* :func:`grain_statistics`: one row per grain (active contacts N_CA, mean and peak von Mises
  stress, mean stress, rigid-body motion, residual deformation, principal moments of inertia),
  written by :func:`write_grains_csv`;
* :class:`MaterialPointProbe`: stress and displacement at material points, for histories such
  as Fig. 3-15.

Stress rows are ordered ``[xx, yy, zz, yz, xz, xy]`` with tensor shear components, the order
of :mod:`fem_grains.solver.materials`.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.geometry import validate_points
from fem_grains.solver.materials import stress_invariants, von_mises

__all__ = [
    "RigidFit",
    "rigid_fit",
    "tet_inertia",
    "principal_axes",
    "stress_invariants",
    "grain_statistics",
    "write_grains_csv",
    "MaterialPointProbe",
]

# Barycentric tolerance of the point-in-cell test (a point on a shared face belongs to both).
_INSIDE_TOL = 1e-10


@dataclass(frozen=True)
class RigidFit:
    """Best rigid motion x -> R (x - c_ref) + c_ref + translation of a node set.

    Attributes
    ----------
    translation : (3,) array
        Displacement of the weighted centroid, m.
    rotation : (3, 3) array
        Proper rotation matrix R (det R = +1).
    angle_deg : float
        Rotation angle in [0, 180] degrees.
    axis : (3,) array
        Unit rotation axis (right-hand rule with ``angle_deg``); zeros for the identity.
    residual : (n, 3) array
        Deformation left over: ``x_cur - (R (x_ref - c_ref) + c_cur)``, m.
    """

    translation: npt.NDArray[np.float64]
    rotation: npt.NDArray[np.float64]
    angle_deg: float
    axis: npt.NDArray[np.float64]
    residual: npt.NDArray[np.float64]


def _kabsch(h: npt.NDArray) -> npt.NDArray[np.float64]:
    """Rotations R maximising tr(R^T H^T) for cross-covariances H = sum w p q^T, shape (..., 3, 3).

    With H = U S V^T, R = V diag(1, 1, d) U^T and d = sign det(V U^T) (a proper rotation, no
    reflection): the least-squares rotation taking the centred reference points p onto the
    centred current points q (Kabsch 1976; Umeyama 1991 without the scale factor).
    """
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    vt = vt.copy()
    vt[..., 2, :] *= d[..., None]
    return np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)


def _angle_axis(r: npt.NDArray) -> tuple[npt.NDArray, npt.NDArray]:
    """Angles (degrees, in [0, 180]) and unit axes of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    shape = r.shape[:-2]
    rotvec = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_rotvec()
    angle = np.linalg.norm(rotvec, axis=1)
    axis = np.divide(rotvec, angle[:, None], out=np.zeros_like(rotvec), where=angle[:, None] > 0)
    return np.degrees(angle).reshape(shape), axis.reshape(shape + (3,))


def rigid_fit(
    x_ref: npt.ArrayLike, x_cur: npt.ArrayLike, weights: npt.ArrayLike | None = None
) -> RigidFit:
    """Best rigid fit (least squares, weighted) of a node set's motion.

    Parameters
    ----------
    x_ref : (n, 3) array
        Reference positions, m (n >= 3, not all on one line, for the rotation to be defined).
    x_cur : (n, 3) array
        Current positions, m.
    weights : (n,) array, optional
        Non-negative weights (e.g. lumped nodal masses, kg: then the centroid is the centre of
        mass); default equal weights.

    Returns
    -------
    RigidFit
        Translation of the weighted centroid, rotation (Kabsch), angle and axis, and the residual
        deformation ``x_cur - (R (x_ref - c_ref) + c_cur)`` of every node.

    Raises
    ------
    InputError
        Mismatched shapes, fewer than 3 points, non-finite values, negative or all-zero weights.
    """
    p = validate_points(x_ref, "x_ref")
    q = validate_points(x_cur, "x_cur")
    if p.shape != q.shape:
        raise InputError(f"x_ref {p.shape} and x_cur {q.shape} must have the same shape")
    if len(p) < 3:
        raise InputError(f"a rigid fit needs at least 3 points, got {len(p)}")
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(p),) or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
        raise InputError(f"weights must be {len(p)} finite non-negative values with a positive sum")
    wn = w / w.sum()
    c_ref = wn @ p
    t = wn @ (q - p)  # mean displacement: no cancellation between two centroids
    c_cur = c_ref + t
    dp = p - c_ref
    dq = q - c_cur
    rot = _kabsch((dp * wn[:, None]).T @ dq)
    angle, axis = _angle_axis(rot)
    residual = dq - dp @ rot.T
    return RigidFit(translation=t, rotation=rot, angle_deg=float(angle), axis=axis, residual=residual)


def _cell_moments(p: npt.NDArray, center: npt.NDArray) -> tuple[npt.NDArray, npt.NDArray]:
    """|V| and exact second moments int (x - c)(x - c)^T dV of tetrahedra p (m, 4, 3) about
    centres c (m, 3): V / 20 (sum_a d_a d_a^T + (sum_a d_a)(sum_a d_a)^T), d_a = p_a - c
    (exact for any tetrahedron: the integral of a quadratic over the simplex)."""
    d = p - center[:, None, :]
    e = d[:, 1:] - d[:, :1]
    vol = np.abs(np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2]))) / 6.0
    s = d.sum(axis=1)
    m2 = np.einsum("mai,maj->mij", d, d) + s[:, :, None] * s[:, None, :]
    return vol, m2 * (vol / 20.0)[:, None, None]


def _inertia_from_moments(s: npt.NDArray) -> npt.NDArray:
    """Inertia tensor I = tr(S) 1 - S from second moments S = int r r^T dm (Eq. 3-8)."""
    return np.trace(s, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - s


def tet_inertia(
    x: npt.ArrayLike, cells: npt.ArrayLike, density: float | npt.ArrayLike = 1.0
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Centre of mass and inertia tensor (Eq. 3-8) of a body of P1 tetrahedra, exactly.

    Parameters
    ----------
    x : (n, 3) array
        Node coordinates, m.
    cells : (m, 4) int array
        Tetrahedra (either orientation).
    density : float or (m,) array
        Density, kg/m^3 (then the tensor is in kg m^2), scalar or per cell.

    Returns
    -------
    centroid : (3,) array
        Centre of mass, m.
    tensor : (3, 3) array
        ``I = int (|r|^2 1 - r r^T) dm`` with r measured from the centre of mass (moments of
        inertia on the diagonal, products of inertia, with their minus sign, off it).
    """
    x = validate_points(x, "x")
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 4 or not np.issubdtype(cells.dtype, np.integer):
        raise InputError(f"cells must be an (m, 4) integer array, got {cells.shape} {cells.dtype}")
    if cells.size == 0 or cells.min() < 0 or cells.max() >= len(x):
        raise InputError("cells must be non-empty and refer to existing nodes")
    rho = np.broadcast_to(np.asarray(density, dtype=np.float64), (len(cells),))
    if not np.all(np.isfinite(rho)) or np.any(rho < 0):
        raise InputError("density must be finite and non-negative")
    p = x[cells]
    # first pass about the node mean (small numbers), then the exact moments about the centroid
    ref = x[np.unique(cells)].mean(axis=0)
    vol, _ = _cell_moments(p, np.broadcast_to(ref, (len(cells), 3)))
    mass = rho * vol
    if not mass.sum() > 0:
        raise InputError("the body has zero mass")
    centroid = ref + (mass @ (p.mean(axis=1) - ref)) / mass.sum()
    _, m2 = _cell_moments(p, np.broadcast_to(centroid, (len(cells), 3)))
    return centroid, _inertia_from_moments(np.einsum("m,mij->ij", rho, m2))


def principal_axes(tensor: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Principal values and axes of a symmetric 3x3 tensor (e.g. the inertia tensor).

    Parameters
    ----------
    tensor : (3, 3) array
        Symmetric tensor (its symmetric part is used).

    Returns
    -------
    eigenvalues : (3,) array
        Ascending.
    eigenvectors : (3, 3) array
        Unit eigenvectors as columns, each signed so that its largest-magnitude component is
        positive (a reproducible sign).
    """
    t = np.asarray(tensor, dtype=np.float64)
    if t.shape != (3, 3) or not np.all(np.isfinite(t)):
        raise InputError(f"tensor must be a finite (3, 3) array, got shape {t.shape}")
    w, v = np.linalg.eigh(0.5 * (t + t.T))
    big = v[np.argmax(np.abs(v), axis=0), np.arange(3)]
    return w, v * np.where(big < 0, -1.0, 1.0)


# ================================================================== solver level (collective)
def _grain_sums(index: npt.NDArray, values: npt.NDArray, n: int) -> npt.NDArray:
    """Per-grain sums of rows ``values`` (k, ...) grouped by ``index`` (k,), shape (n, ...)."""
    flat = values.reshape(len(values), -1)
    out = np.empty((n, flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.bincount(index, flat[:, j], minlength=n)
    return out.reshape((n,) + values.shape[1:])


def _allreduce(comm: MPI.Comm, a: npt.NDArray, op=MPI.SUM) -> npt.NDArray:
    out = np.empty_like(a)
    comm.Allreduce(np.ascontiguousarray(a), out, op=op)
    return out


def grain_statistics(solver, contact_nodes: npt.ArrayLike, contact_pressure: npt.ArrayLike) -> dict | None:
    """Per-grain statistics of the current state of a solver (collective).

    Parameters
    ----------
    solver : fem_grains.solver.time.explicit.ExplicitSolver
        The solver (its model, displacement ``u`` and :meth:`cell_stress` are used).
    contact_nodes : (k,) int array
        Local ids of owned nodes with a contact pressure (e.g. ``BodyContact.nodes``).
    contact_pressure : (k,) array
        Their contact pressure, Pa (``BodyContact.pressure``); a node with pressure > 0 is in an
        active contact (ch. 3.3.4).

    Returns
    -------
    dict or None
        On rank 0, per-grain arrays sorted by label (None on the other ranks):

        - ``label``, ``n_cells``, ``volume`` (m^3), ``mass`` (kg);
        - ``n_active_contacts``: N_CA, the number of the grain's nodes with pressure > 0;
        - ``von_mises_mean`` (volume-weighted), ``von_mises_max``, ``mean_stress`` (I1 / 3,
          volume-weighted), Pa;
        - ``translation_x/y/z`` (m): displacement of the centre of mass;
          ``rotation_angle_deg`` and ``rotation_axis_x/y/z``: the rotation of the best rigid fit
          (:func:`rigid_fit` with the lumped nodal masses as weights); ``residual_rms`` (m): the
          mass-weighted RMS of the deformation left over;
        - ``inertia_xx/yy/zz/yz/xz/xy`` (kg m^2): the inertia tensor (Eq. 3-8) of the reference
          configuration about the centre of mass, with the material density;
          ``inertia_eig1 >= inertia_eig2 >= inertia_eig3``: the major, intermediate and minor
          principal moments (the I_1, I_2, I_3 of ch. 3.3.4) and ``inertia_axis{1,2,3}_x/y/z``
          their unit principal axes (the minor axis 3 is the grain's long axis).
    """
    model = solver.model
    comm = model.comm
    labels = np.asarray(model.mbm.body_ids, dtype=np.int64)
    ng = len(labels)
    n_own = model.n_owned
    nodes = np.asarray(contact_nodes)
    pressure = np.asarray(contact_pressure, dtype=np.float64)
    if nodes.ndim != 1 or pressure.shape != nodes.shape:
        raise InputError(f"contact_nodes {nodes.shape} and contact_pressure {pressure.shape} must be "
                         "1-D arrays of the same length")
    if nodes.size and (not np.issubdtype(nodes.dtype, np.integer) or nodes.min() < 0 or nodes.max() >= n_own):
        raise InputError(f"contact_nodes must be local ids of owned nodes (0 <= id < {n_own})")
    nodes = nodes.astype(np.int64)  # also an empty list

    # ---- nodes: mass, centre of mass, mean displacement (pass 1)
    node_g = np.searchsorted(labels, model.node_body[:n_own])
    w = model.mass[0 : 3 * n_own : 3]
    x = model.x0.reshape(-1, 3)[:n_own]
    u = solver.u.array.reshape(-1, 3)[:n_own]
    cells = model.cells
    cell_g = np.searchsorted(labels, model.cell_body)
    rho = np.array([m.rho for m in model.materials])[model.mat]
    sigma = solver.cell_stress()
    i1, _, vm = stress_invariants(sigma)
    n_active = np.bincount(node_g[nodes[pressure > 0]], minlength=ng).astype(np.float64)
    local = np.column_stack([
        _grain_sums(node_g, np.column_stack([w, w[:, None] * x, w[:, None] * u]), ng),
        n_active,
        np.bincount(cell_g, minlength=ng).astype(np.float64),
        np.bincount(cell_g, model.vol, minlength=ng),
        np.bincount(cell_g, model.vol * vm, minlength=ng),
        np.bincount(cell_g, model.vol * i1 / 3.0, minlength=ng),
    ])
    glob = _allreduce(comm, local)
    mass = glob[:, 0]
    if np.any(mass <= 0):
        raise InputError(f"grains {labels[mass <= 0].tolist()} have no mass")
    c_ref = glob[:, 1:4] / mass[:, None]
    t = glob[:, 4:7] / mass[:, None]
    vm_max = np.zeros(ng)
    np.maximum.at(vm_max, cell_g, vm)
    vm_max = _allreduce(comm, vm_max, MPI.MAX)

    # ---- cross-covariance of the rigid fit and exact second moments of the cells (pass 2)
    dp = x - c_ref[node_g]
    dq = dp + (u - t[node_g])
    h = _grain_sums(node_g, w[:, None, None] * dp[:, :, None] * dq[:, None, :], ng)
    _, m2 = _cell_moments(model.x0.reshape(-1, 3)[cells], c_ref[cell_g])
    s2 = _grain_sums(cell_g, rho[:, None, None] * m2, ng)
    h, s2 = np.split(_allreduce(comm, np.concatenate([h, s2], axis=1)), 2, axis=1)
    rot = _kabsch(h)
    angle, axis = _angle_axis(rot)

    # ---- residual deformation (pass 3)
    res = dq - np.einsum("kij,kj->ki", rot[node_g], dp)
    r2 = np.bincount(node_g, w * (res * res).sum(axis=1), minlength=ng)
    r2_glob = np.empty(ng) if comm.rank == 0 else None
    comm.Reduce(r2, r2_glob, op=MPI.SUM, root=0)
    if comm.rank != 0:
        return None

    inertia = _inertia_from_moments(s2)
    stats: dict[str, npt.NDArray] = {
        "label": labels,
        "n_cells": np.rint(glob[:, 8]).astype(np.int64),
        "volume": glob[:, 9],
        "mass": mass,
        "n_active_contacts": np.rint(glob[:, 7]).astype(np.int64),
        "von_mises_mean": glob[:, 10] / glob[:, 9],
        "von_mises_max": vm_max,
        "mean_stress": glob[:, 11] / glob[:, 9],
    }
    for k, c in enumerate("xyz"):
        stats[f"translation_{c}"] = t[:, k]
    stats["rotation_angle_deg"] = angle
    for k, c in enumerate("xyz"):
        stats[f"rotation_axis_{c}"] = axis[:, k]
    stats["residual_rms"] = np.sqrt(r2_glob / mass)
    for name, (i, j) in zip(("xx", "yy", "zz", "yz", "xz", "xy"), ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))):
        stats[f"inertia_{name}"] = inertia[:, i, j]
    eig = np.empty((ng, 3))
    vec = np.empty((ng, 3, 3))
    for g in range(ng):  # per grain, not in the time loop
        ev, evec = principal_axes(inertia[g])
        eig[g], vec[g] = ev[::-1], evec[:, ::-1]  # major first: I_1 >= I_2 >= I_3
    for k in range(3):
        stats[f"inertia_eig{k + 1}"] = eig[:, k]
    for k in range(3):
        for j, c in enumerate("xyz"):
            stats[f"inertia_axis{k + 1}_{c}"] = vec[:, j, k]
    return stats


def write_grains_csv(path: str | Path, stats: dict | None) -> Path | None:
    """Write per-grain statistics (:func:`grain_statistics`) as CSV, one row per grain.

    Parameters
    ----------
    path
        Output file (its folder is created).
    stats
        Column name -> per-grain array, all of the same length; ``None`` (the non-root ranks'
        result of :func:`grain_statistics`) writes nothing.

    Returns
    -------
    Path or None
        The file written (None when ``stats`` is None).
    """
    if stats is None:
        return None
    cols = {k: np.asarray(v) for k, v in stats.items()}
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1 or any(v.ndim != 1 for v in cols.values()):
        raise InputError("grain statistics must be 1-D columns of equal length")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = zip(*[v.tolist() for v in cols.values()])
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(list(cols))
        out.writerows(rows)
    return path


class MaterialPointProbe:
    """Stress and displacement at material points of the grains (Fig. 3-15 histories).

    Parameters
    ----------
    solver : fem_grains.solver.time.explicit.ExplicitSolver
        The solver.
    points : (k, 3) array
        Points in the reference configuration, m; each must lie inside a grain.

    Attributes
    ----------
    points : (k, 3) array
        The points.
    labels : (k,) int array
        Grain (body id) holding each point, on every rank.

    Notes
    -----
    Collective: every rank searches its owned cells (bounding boxes, then the barycentric test
    ``lambda_a(p) = 1/4 + grad N_a . (p - centroid) >= -1e-10``, vectorised over the candidate
    cells); a point on a face shared by two ranks goes to the rank where it lies deepest inside
    (the lower rank on a tie).
    """

    def __init__(self, solver, points: npt.ArrayLike):
        self.solver = solver
        model = solver.model
        comm = model.comm
        pts = validate_points(np.atleast_2d(np.asarray(points, dtype=np.float64)), "probe points")
        self.points = pts
        tol = 1e-10 * model.size()  # bounding-box slack, m
        x = model.x0.reshape(-1, 3)
        p = x[model.cells]
        lo, hi = p.min(axis=1), p.max(axis=1)
        center = p.mean(axis=1)
        grads = model.gv / model.vol[:, None, None]
        k = len(pts)
        best = np.full(k, -np.inf)
        cell = np.full(k, -1, dtype=np.int64)
        lam = np.zeros((k, 4))
        for i, q in enumerate(pts):  # a few points, each vectorised over the cells
            cand = np.flatnonzero(np.all((lo <= q + tol) & (hi >= q - tol), axis=1))
            if cand.size == 0:
                continue
            bary = 0.25 + np.einsum("caj,cj->ca", grads[cand], q - center[cand])
            j = int(np.argmax(bary.min(axis=1)))
            if bary[j].min() >= -_INSIDE_TOL:
                best[i], cell[i], lam[i] = bary[j].min(), cand[j], bary[j]
        allbest = np.array(comm.allgather(best))  # (ranks, k)
        owner = np.argmax(allbest, axis=0)  # the first maximum: the lower rank on a tie
        missing = np.flatnonzero(~np.isfinite(allbest.max(axis=0)))
        if missing.size:
            desc = ", ".join(f"point {int(i)} at {pts[i].tolist()} m" for i in missing[:5])
            raise InputError(f"{missing.size} probe point(s) lie outside every grain: {desc}")
        self._mine = np.flatnonzero(owner == comm.rank)
        self._cell = cell[self._mine]
        self._lam = lam[self._mine]
        lab = np.zeros(k, dtype=np.int64)
        lab[self._mine] = model.cell_body[self._cell]
        self.labels = _allreduce(comm, lab)

    def sample(self) -> dict[str, npt.NDArray] | None:
        """Current values at the points (collective).

        Returns
        -------
        dict or None
            On rank 0: ``stress`` (k, 6) (Pa, Voigt ``[xx, yy, zz, yz, xz, xy]``, the stress of the
            P1 cell holding each point), ``von_mises`` (k,) Pa and ``displacement`` (k, 3) m (P1
            interpolation of u); None on the other ranks.
        """
        solver = self.solver
        model = solver.model
        sigma = solver.cell_stress()[self._cell]
        u = solver.u.array.reshape(-1, 3)
        disp = np.einsum("pa,paj->pj", self._lam, u[model.cells[self._cell]])
        parts = model.comm.gather((self._mine, sigma, disp), root=0)
        if model.comm.rank != 0:
            return None
        k = len(self.points)
        stress, displacement = np.zeros((k, 6)), np.zeros((k, 3))
        for idx, s, d in parts:
            stress[idx], displacement[idx] = s, d
        return {"stress": stress, "von_mises": von_mises(stress), "displacement": displacement}
