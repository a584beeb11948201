"""Converged static reference for a finite elastic sphere pressed between two rigid flat plates.

Hertz's formula (thesis Eq. 4-2) is a half-space theory; a finite sphere squeezed between two
rigid frictionless plates is measurably stiffer. This module computes that finite-sphere answer
to well below the accuracy asked of the explicit solver, so that a validation chart can separate

* the *discretisation error* of the explicit FE model (explicit FE against this reference), from
* the *theory error* of Hertz itself (this reference against Eq. 4-2).

Problem solved
--------------
A sphere of radius ``R`` (Young's modulus ``E``, Poisson ratio ``nu``) sits between two rigid,
frictionless plates; each plate approaches the sphere's centre by ``delta`` (the *approach per
contact*, the same ``delta`` as in the sphere-on-rigid-flat Hertz formula
``F = 4/3 E/(1-nu^2) sqrt(R) delta^(3/2)``). Static, linear elastic, small strain, axisymmetric.

Discretisation
--------------
* Quarter disc ``r >= 0, z >= 0, r^2 + z^2 <= R^2`` meshed by gmsh with curved (second-order)
  triangles; symmetry ``u_z = 0`` on ``z = 0`` and ``u_r = 0`` on the axis ``r = 0``.
* P2 Lagrange displacement (dolfinx 0.11), axisymmetric weak form with the ``2 pi r`` weight and
  the hoop strain ``u_r / r``; the reactions are therefore total forces on a plate.
* Self-similar grading: element size ``h(d) = clamp(d / N, h_min, h_max)`` with ``d`` the
  distance from the pole. At the edge of *every* requested contact (radius ``a``) the element
  size is about ``a / N``; ``N = resolution`` (default 32) is the only mesh parameter, the mesh
  refines everywhere (contact zone and bulk) as ``N`` grows.
* Unilateral frictionless contact with the rigid plane ``z = R - delta`` solved exactly at the
  surface nodes (vertices and edge mid-nodes) of a candidate zone near the pole: the stiffness
  matrix is factorised once, condensed onto the candidate ``u_z`` degrees of freedom (compliance
  matrix ``C``), and the linear complementarity problem ``g = g0 + C lam >= 0, lam >= 0,
  g . lam = 0`` is solved exactly by a primal-dual active-set iteration, warm-started from the
  previous approach, with Lawson-Hanson NNLS on the Cholesky factor of ``C`` as the fallback.
  No penalty: the nodal penetration is zero to round-off and is reported.

Scale invariance
----------------
Linear elasticity makes ``F / (E R^2)`` a function of ``delta / R`` and ``nu`` only (and ``a/R``
likewise). The solve is done in these dimensionless units and scaled back, so one factorisation
serves every ``(R, E)``; the optional JSON cache is keyed by ``(nu, resolution, delta/R)``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from fem_grains.errors import InputError, check_positive

#: Default number of elements across a contact radius at the contact edge (self-similar grading).
DEFAULT_RESOLUTION = 32
#: Candidate contact zone, as a multiple of the largest Hertz contact radius.
_CANDIDATE_FACTOR = 1.5
#: Quadrature degree of the axisymmetric stiffness (P2 gradients x r weight, plus u_r^2/r).
_QUAD_DEGREE = 4


class _SingleThreadBlas:
    """Pin the OpenBLAS libraries loaded by numpy/scipy to one thread inside the block.

    On a shared, oversubscribed machine the multithreaded triangular solves of SuperLU ran 4x
    slower than single-threaded ones; the previous thread counts are restored on exit.
    """

    _NAMES = (
        ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
        ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
        ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
        ("openblas_get_num_threads", "openblas_set_num_threads"),
    )

    def __enter__(self):
        import ctypes

        self._saved = []
        try:
            with open("/proc/self/maps") as fh:
                paths = {ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ".so" in ln}
        except OSError:
            return self
        for path in sorted(paths):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for get, set_ in self._NAMES:
                if hasattr(lib, get) and hasattr(lib, set_):
                    self._saved.append((getattr(lib, set_), int(getattr(lib, get)())))
                    getattr(lib, set_)(1)
                    break
        return self

    def __exit__(self, *exc):
        for set_, n in self._saved:
            set_(n)
        return False


def _check_inputs(deltas: Any, R: float, E: float, nu: float, resolution: int) -> np.ndarray:
    d = np.atleast_1d(np.asarray(deltas, dtype=float))
    if d.ndim != 1 or d.size == 0:
        raise InputError(f"deltas must be a non-empty 1-D sequence of approaches, got shape {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise InputError(f"deltas must be finite and > 0 (metres), got {d.tolist()}")
    check_positive(R, "R")
    check_positive(E, "E")
    if not (math.isfinite(nu) and -1.0 < nu < 0.5):
        raise InputError(f"Poisson ratio nu must lie in (-1, 0.5), got {nu}")
    if np.max(d) / R > 0.05:
        raise InputError(
            f"delta/R = {np.max(d) / R:.3g} > 0.05: far outside small-strain contact; "
            "this reference is linear elastic"
        )
    if not (isinstance(resolution, (int, np.integer)) and 4 <= resolution <= 400):
        raise InputError(f"resolution must be an integer in [4, 400], got {resolution!r}")
    return d


# ---------------------------------------------------------------------------------------------
# mesh
# ---------------------------------------------------------------------------------------------
def _quarter_disc_mesh(h_min: float, n_per_d: float, h_max: float):
    """Curved P2 quarter-disc mesh (R = 1) graded toward the pole (0, 1). Returns a dolfinx mesh."""
    import gmsh
    from mpi4py import MPI

    import dolfinx.io.gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(interruptible=False)
    previous = None if own else gmsh.model.getCurrent()
    saved = {}
    opts = {
        "General.Terminal": 0,
        "Mesh.MeshSizeExtendFromBoundary": 0,
        "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.Algorithm": 6,
        "Mesh.ElementOrder": 2,
        "Mesh.HighOrderOptimize": 0,
    }
    for k, v in opts.items():
        saved[k] = gmsh.option.getNumber(k)
        gmsh.option.setNumber(k, v)
    name = f"fem_grains_reference_sphere_{os.getpid()}_{time.monotonic_ns()}"
    try:
        gmsh.model.add(name)
        geo = gmsh.model.geo
        p0 = geo.addPoint(0.0, 0.0, 0.0)
        p1 = geo.addPoint(1.0, 0.0, 0.0)
        p2 = geo.addPoint(0.0, 1.0, 0.0)
        l_bottom = geo.addLine(p0, p1)
        arc = geo.addCircleArc(p1, p0, p2)
        l_axis = geo.addLine(p2, p0)
        loop = geo.addCurveLoop([l_bottom, arc, l_axis])
        surf = geo.addPlaneSurface([loop])
        geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [surf], 1)
        gmsh.model.addPhysicalGroup(1, [l_bottom], 1)
        gmsh.model.addPhysicalGroup(1, [arc], 2)
        gmsh.model.addPhysicalGroup(1, [l_axis], 3)
        fd = gmsh.model.mesh.field.add("Distance")
        gmsh.model.mesh.field.setNumbers(fd, "PointsList", [p2])
        fm = gmsh.model.mesh.field.add("MathEval")
        gmsh.model.mesh.field.setString(
            fm, "F", f"Max({h_min:.17g}, Min({h_max:.17g}, F{fd} / {n_per_d:.17g}))"
        )
        gmsh.model.mesh.field.setAsBackgroundMesh(fm)
        gmsh.model.mesh.generate(2)
        gmsh.model.mesh.setOrder(2)
        data = dolfinx.io.gmsh.model_to_mesh(gmsh.model, MPI.COMM_SELF, 0, gdim=2)
    finally:
        try:
            gmsh.model.remove()
        except Exception:  # pragma: no cover - model already gone
            pass
        for k, v in saved.items():
            gmsh.option.setNumber(k, v)
        if previous:
            try:
                gmsh.model.setCurrent(previous)
            except Exception:  # pragma: no cover - the caller's model vanished meanwhile
                pass
        if own:
            gmsh.finalize()
    return data.mesh


# ---------------------------------------------------------------------------------------------
# condensed contact compliance
# ---------------------------------------------------------------------------------------------
def _condensed_compliance(mesh, nu: float, r_cand: float):
    """Assemble the axisymmetric P2 stiffness (E = 1, R = 1) and condense it on the candidate
    contact DOFs. Returns (r_nodes, z_nodes, C, n_dofs)."""
    import scipy.sparse.linalg as spla
    import ufl

    from dolfinx import fem

    V = fem.functionspace(mesh, ("Lagrange", 2, (2,)))
    u = ufl.TrialFunction(V)
    v = ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(mesh)
    r = x[0]
    lam = nu / ((1.0 + nu) * (1.0 - 2.0 * nu))  # Lame constants for E = 1
    mu = 1.0 / (2.0 * (1.0 + nu))

    def eps(w):
        # axisymmetric small strain in (r, theta, z) components; hoop strain u_r / r
        return ufl.as_tensor(
            [
                [w[0].dx(0), 0.0, 0.5 * (w[0].dx(1) + w[1].dx(0))],
                [0.0, w[0] / r, 0.0],
                [0.5 * (w[0].dx(1) + w[1].dx(0)), 0.0, w[1].dx(1)],
            ]
        )

    def sigma(w):
        e = eps(w)
        return lam * ufl.tr(e) * ufl.Identity(3) + 2.0 * mu * e

    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": _QUAD_DEGREE})
    a_form = fem.form(ufl.inner(sigma(u), eps(v)) * 2.0 * math.pi * r * dx)
    K = fem.assemble_matrix(a_form).to_scipy().tocsr()

    xy = V.tabulate_dof_coordinates()[:, :2]
    nblk = xy.shape[0]
    tol = 1e-10
    fixed = np.zeros(2 * nblk, dtype=bool)
    fixed[2 * np.flatnonzero(np.abs(xy[:, 0]) < tol)] = True  # axis: u_r = 0
    fixed[2 * np.flatnonzero(np.abs(xy[:, 1]) < tol) + 1] = True  # symmetry: u_z = 0
    rho = np.hypot(xy[:, 0], xy[:, 1])
    cand_blk = np.flatnonzero((np.abs(rho - 1.0) < 1e-9) & (xy[:, 0] <= r_cand))
    if cand_blk.size < 8:
        raise InputError(f"only {cand_blk.size} surface nodes in the contact zone: mesh too coarse")
    order = np.argsort(xy[cand_blk, 0])
    cand_blk = cand_blk[order]
    cand = 2 * cand_blk + 1  # u_z DOFs

    free = np.flatnonzero(~fixed)
    pos = -np.ones(2 * nblk, dtype=np.int64)
    pos[free] = np.arange(free.size)
    Kff = K[free][:, free].tocsc()
    lu = spla.splu(Kff, permc_spec="MMD_AT_PLUS_A")  # ~4x less fill than COLAMD here
    cpos = pos[cand]
    nc = cand.size
    C = np.empty((nc, nc))
    chunk = 48
    for j0 in range(0, nc, chunk):
        j1 = min(nc, j0 + chunk)
        rhs = np.zeros((free.size, j1 - j0))
        rhs[cpos[j0:j1], np.arange(j1 - j0)] = 1.0
        C[:, j0:j1] = lu.solve(rhs)[cpos, :]
    C = 0.5 * (C + C.T)  # symmetric up to round-off of the triangular solves
    return xy[cand_blk, 0].copy(), xy[cand_blk, 1].copy(), C, 2 * nblk


def _solve_lcp(C: np.ndarray, L: np.ndarray, g0: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
    """Solve g = g0 + C lam >= 0, lam >= 0, lam . g = 0 for SPD ``C = L L^T`` (exact active set).

    First a primal-dual active-set iteration warm-started from ``guess`` (the active set of a
    neighbouring approach; converges in one to three steps); if it does not settle, the
    equivalent problem ``min 1/2 lam^T C lam + g0^T lam, lam >= 0`` is solved as the
    non-negative least-squares problem ``min |L^T lam + L^-1 g0|`` (Lawson-Hanson).
    """
    import scipy.linalg as sla
    from scipy.optimize import nnls

    scale = float(np.max(np.abs(g0))) or 1.0
    act = (g0 < 0.0) if guess is None else guess.copy()
    for _ in range(30):
        lam = np.zeros_like(g0)
        if np.any(act):
            lam[act] = sla.solve(C[np.ix_(act, act)], -g0[act], assume_a="pos")
        w = g0 + C @ lam
        new = np.where(act, lam > 0.0, w < 0.0)
        if np.array_equal(new, act):
            if np.all(lam >= 0.0) and np.all(w >= -1e-12 * scale):
                return lam
            break
        act = new
    b = -sla.solve_triangular(L, g0, lower=True)
    lam, _ = nnls(L.T, b, maxiter=50 * C.shape[0])
    act = lam > 0.0  # polish on the active set (exact solve of C_AA lam_A = -g0_A)
    if np.any(act):
        lam_a = np.linalg.solve(C[np.ix_(act, act)], -g0[act])
        if np.all(lam_a > 0.0):
            lam = np.zeros_like(lam)
            lam[act] = lam_a
    return lam


def _contact_edge(r: np.ndarray, gap: np.ndarray, active: np.ndarray) -> float:
    """Contact radius from the gap opening ``g ~ (r - a)^(3/2)`` at the first two free nodes."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return 0.0
    last = idx.max()
    if last + 2 >= r.size:
        return float(r[last])
    r1, r2 = r[last + 1], r[last + 2]
    g1, g2 = gap[last + 1], gap[last + 2]
    if g1 <= 0.0 or g2 <= g1:
        return float(r[last])
    q = (g1 / g2) ** (2.0 / 3.0)
    a = (r1 - q * r2) / (1.0 - q)
    return float(min(max(a, r[last]), r1))


# ---------------------------------------------------------------------------------------------
# public API
# ---------------------------------------------------------------------------------------------
def reference_ratio(
    delta_over_R: Any, nu: float = 0.22, *, resolution: int = DEFAULT_RESOLUTION
) -> dict[str, np.ndarray]:
    """Dimensionless finite-sphere solution: force and contact radius relative to Hertz.

    Parameters
    ----------
    delta_over_R
        Approaches per contact divided by the sphere radius (1-D, each > 0 and <= 0.05).
        Contacts are resolved with ``resolution`` elements per radius down to approaches of
        1e-4 of the largest one; smaller ones get proportionally fewer (``a / h = N sqrt(delta /
        delta_floor)``).
    nu
        Poisson ratio.
    resolution
        Elements across a contact radius at the contact edge (self-similar grading).

    Returns
    -------
    dict
        ``delta_over_R``; ``force_nd`` = F / (E R^2); ``force_ratio`` = F / F_Hertz (Eq. 4-2);
        ``contact_radius_nd`` = a / R; ``radius_ratio`` = a / sqrt(R delta) (Eq. 6-1 form);
        ``max_penetration_nd`` (largest nodal penetration / R, >= 0);
        ``n_active`` (nodes in contact); ``n_dofs``; ``wall_s``.
    """
    d = _check_inputs(delta_over_R, 1.0, 1.0, nu, resolution)
    t0 = time.perf_counter()
    a_h = np.sqrt(d)  # Hertz contact radius / R
    n = float(resolution)
    # grade down to the smallest contact, but not below 1e-4 of the largest approach (a ratio
    # of 1e-2): tinier approaches (e.g. the first samples of an FE history) get proportionally
    # fewer elements across their contact instead of an ever finer mesh
    d_floor = max(float(d.min()), 1e-4 * float(d.max()))
    h_min = float(np.sqrt(d_floor)) / n
    h_max = 0.25 / max(1.0, n / 16.0)  # bulk elements also refine with N
    mesh = _quarter_disc_mesh(h_min, n, h_max)
    import scipy.linalg as sla

    with _SingleThreadBlas():
        r_c, z_c, C, ndofs = _condensed_compliance(
            mesh, nu, _CANDIDATE_FACTOR * float(a_h.max())
        )
        L = sla.cholesky(C, lower=True)
    force = np.empty_like(d)
    radius = np.empty_like(d)
    pen = np.empty_like(d)
    nact = np.empty(d.size, dtype=np.int64)
    guess = None
    for i in np.argsort(d):  # increasing approach: each active set warm-starts the next
        di = d[i]
        g0 = (1.0 - di) - z_c  # initial gap to the plane z = R - delta (R = 1)
        with _SingleThreadBlas():
            lam = _solve_lcp(C, L, g0, guess)
        gap = g0 + C @ lam
        active = lam > 0.0
        guess = active
        if active[-1] or active[-2]:
            raise InputError(  # pragma: no cover - guarded by the candidate factor
                f"contact reached the edge of the candidate zone at delta/R = {di:g}"
            )
        force[i] = lam.sum()
        radius[i] = _contact_edge(r_c, gap, active)
        pen[i] = max(0.0, -float(gap.min()))
        nact[i] = int(active.sum())
    e_star = 1.0 / (1.0 - nu**2)
    f_h = 4.0 / 3.0 * e_star * d**1.5  # Eq. 4-2 with E = R = 1
    return {
        "delta_over_R": d,
        "force_nd": force,
        "force_ratio": force / f_h,
        "contact_radius_nd": radius,
        "radius_ratio": radius / a_h,
        "max_penetration_nd": pen,
        "n_active": nact,
        "n_dofs": ndofs,
        "wall_s": time.perf_counter() - t0,
    }


def _cache_key(d: np.ndarray, nu: float, resolution: int) -> str:
    text = json.dumps({"nu": round(nu, 12), "N": int(resolution), "d": [float(f"{x:.10e}") for x in d]})
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def sphere_between_plates_force(
    deltas: Any,
    R: float = 1.1e-3,
    E: float = 63e9,
    nu: float = 0.22,
    *,
    h_contact: float | None = None,
    resolution: int | None = None,
    cache: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Converged finite-sphere force-approach curve for a sphere between two rigid flat plates.

    Parameters
    ----------
    deltas
        Approaches per contact in metres (each plate moves ``delta`` toward the centre; the same
        ``delta`` as the sphere-on-rigid-flat Hertz formula, thesis Eq. 4-2).
    R, E, nu
        Sphere radius (m), Young's modulus (Pa), Poisson ratio.
    h_contact
        Element size (m) at the edge of the *largest* contact; sets ``resolution = a_max /
        h_contact`` (a_max = Hertz radius at the largest delta). Smaller contacts are resolved
        with the same number of elements per contact radius (self-similar grading).
    resolution
        Elements across a contact radius at its edge; default :data:`DEFAULT_RESOLUTION`
        (convergence study in docs/theory.md).
    cache
        Optional JSON file; results are stored under a key of ``(nu, resolution, delta/R)``
        and reused (the dimensionless answer does not depend on R or E).

    Returns
    -------
    dict
        ``delta`` (m), ``force`` (N, on one plate), ``contact_radius`` (m), ``force_hertz`` (N,
        Eq. 4-2), ``force_ratio`` (F / F_Hertz), ``max_penetration`` (m, nodal), ``resolution``,
        ``n_dofs``, ``wall_s``.

    Raises
    ------
    InputError
        Non-positive or non-finite deltas, R, E; nu outside (-1, 0.5); delta/R > 0.05.
    """
    if resolution is not None and h_contact is not None:
        raise InputError("give either h_contact or resolution, not both")
    d = _check_inputs(deltas, R, E, nu, DEFAULT_RESOLUTION) / R
    if h_contact is not None:
        check_positive(h_contact, "h_contact (m)")
        resolution = max(4, int(round(math.sqrt(R * float(d.max()) * R) / h_contact)))
    n = DEFAULT_RESOLUTION if resolution is None else int(resolution)
    _check_inputs(d, 1.0, 1.0, nu, n)

    res = None
    key = _cache_key(d, nu, n)
    if cache is not None:
        path = Path(cache)
        store = json.loads(path.read_text()) if path.exists() else {}
        if key in store:
            res = {k: np.asarray(v) for k, v in store[key].items()}
            res["wall_s"] = 0.0
    if res is None:
        res = reference_ratio(d, nu, resolution=n)
        if cache is not None:
            store[key] = {
                k: (np.asarray(v).tolist()) for k, v in res.items() if k != "wall_s"
            }
            store[key]["nu"] = nu
            store[key]["resolution"] = n
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(store, indent=1))
    scale_f = E * R**2
    return {
        "delta": d * R,
        "force": np.asarray(res["force_nd"]) * scale_f,
        "contact_radius": np.asarray(res["contact_radius_nd"]) * R,
        "force_hertz": np.asarray(res["force_nd"]) * scale_f / np.asarray(res["force_ratio"]),
        "force_ratio": np.asarray(res["force_ratio"]),
        "max_penetration": np.asarray(res["max_penetration_nd"]) * R,
        "resolution": n,
        "n_dofs": int(res["n_dofs"]),
        "wall_s": float(res["wall_s"]),
    }


def split_errors(
    delta: Any,
    force_fe: Any,
    R: float = 1.1e-3,
    E: float = 63e9,
    nu: float = 0.22,
    *,
    reference: dict[str, Any] | None = None,
    resolution: int | None = None,
    cache: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Split an explicit-FE force-approach curve's error into discretisation and theory parts.

    Parameters
    ----------
    delta, force_fe
        Approach per contact (m) and the FE plate force (N) at those approaches.
    R, E, nu
        Sphere parameters (SI).
    reference
        A result of :func:`sphere_between_plates_force` at the same ``delta`` (computed if None).
    resolution, cache
        Passed to :func:`sphere_between_plates_force` when ``reference`` is None.

    Returns
    -------
    dict
        ``force_theory`` (Hertz, Eq. 4-2), ``force_reference`` (finite sphere),
        ``discretisation_error`` = F_FE / F_ref - 1, ``theory_error`` = F_ref / F_Hertz - 1,
        ``total_error`` = F_FE / F_Hertz - 1 (arrays), and ``max_discretisation_error`` /
        ``max_theory_error`` (largest absolute values).
    """
    d = np.atleast_1d(np.asarray(delta, dtype=float))
    f = np.atleast_1d(np.asarray(force_fe, dtype=float))
    if d.shape != f.shape:
        raise InputError(f"delta and force_fe must have the same shape, got {d.shape} and {f.shape}")
    if not np.all(np.isfinite(f)):
        raise InputError("force_fe contains non-finite values")
    if reference is None:
        reference = sphere_between_plates_force(d, R, E, nu, resolution=resolution, cache=cache)
    ref_d = np.asarray(reference["delta"], dtype=float)
    if ref_d.shape != d.shape or not np.allclose(ref_d, d, rtol=1e-12, atol=0.0):
        raise InputError("reference was computed at other approaches than delta")
    f_ref = np.asarray(reference["force"], dtype=float)
    f_h = np.asarray(reference["force_hertz"], dtype=float)
    disc = f / f_ref - 1.0
    theo = f_ref / f_h - 1.0
    return {
        "force_theory": f_h,
        "force_reference": f_ref,
        "discretisation_error": disc,
        "theory_error": theo,
        "total_error": f / f_h - 1.0,
        "max_discretisation_error": float(np.max(np.abs(disc))),
        "max_theory_error": float(np.max(np.abs(theo))),
    }
