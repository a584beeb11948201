"""Validation case ``rough_contact``: a rough (or smooth) spherical cap pressed on a rigid flat,
frictionless and elastic (thesis ch. 6, Figs. 6-5, 6-11 to 6-13; issue 16 item 3).

The volume of interest (:mod:`fem_grains.meshing.rough_cap`) is a cap of the sphere ``R`` of
depth ``depth`` whose flat base is clamped (a distant boundary standing for the rest of the
grain); the height map is added along the normal in a square ``window`` about the pole,
tapered to zero over its outer ``taper`` fraction. Surface elements of ``h_patch`` (default
the map's spacing) fill the window down to ``fine_depth``, graded to ``h_far`` beyond.

The normal loading is solved statically (elastic, frictionless: the explicit run would only
approach this equilibrium): the P1 compliance of the window's surface nodes
(:mod:`fem_grains.solver.static_contact`, one Cholesky factorisation) inside the constrained
conjugate-gradient contact solver of Polonsky & Keer (1999), the load imposed exactly.

Reported per normal force (``series``):

* ``contact_area`` (m^2): the *projected* (onto the platen) nodal tributary area - a third of
  each surface triangle's projected area per vertex - of the nodes that carry a compressive
  contact force (> 0);
* ``approach`` (m): the platen's displacement from first touch relative to the clamped base
  (Hertz's ``a^2 / R`` is relative to a half-space at infinity: the difference is the
  compliance below the base, ~F / (pi E* depth));
* ``max_pressure`` (Pa): the largest nodal force over its tributary area;
* ``contact_area_hertz``: ``pi a0^2``, Eq. 6-1; ``contact_area_pr``: Pastewka & Robbins,
  Eq. 6-2 *corrected* (``pi`` alone under the root, :func:`fem_grains.theory.pastewka_robbins_area`)
  at the map's own rms slope g and kappa = 2; ``contact_area_pr_fit`` at the best-fit g;
* ``contact_area_bem``: the independent boundary-element solution of the same surface on a
  half-space (:mod:`fem_grains.validation.bem_contact`), on the map's bilinear interpolant (the
  surface the mesh samples) with ``bem_refine`` cells per map spacing (default 2);
  ``contact_area_bem_map_grid`` on the map's own grid (its cell count overestimates the area by
  ~5 % at 1 N, ~3 % at 10 N against 4 cells per spacing for the benchmark map).

``max_rel_error`` is the FE area against the BEM (rough map) or against Hertz (smooth cap).
Eq. 6-2 as printed puts ``sqrt(pi E* g)`` in the denominator of the erf's argument: that
argument then has units of sqrt(Pa), not 1; the record's ``pr_as_printed_argument`` shows its
value (about 10^4 at 1 N for g = 0.06, so erf = 1: no roughness effect at all) against the
corrected one (below 1). Small-load limit of the corrected law: ``A = kappa F / (E* g)``.

``--tangential``: at each normal force the platen shears the contact along x (monotonic, to
0.98 mu F_N), statically, Mindlin's uncoupled problem (normal forces held, Coulomb's law at each
node, slip along the load); ``series["tangential"]`` holds per normal force the displacement
delta_t (m, of the stick nodes against the clamped base), the force (N), Eq. 4-3 with the Hertz
approach, and ``effective_mu``: the mu of the Eq. 4-3 curve that fits the computed points best.
By construction sliding sets in at mu F_N; a lower effective mu comes from the curve's shape.

Not built (InputError): ``--history`` and ``--yield-stress`` (the elastic-plastic VoI).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.framework import (Case, Curve, Switch, as_float_array, curve_chart, finite_or_none,
                                             make_record, param, params_record, validate_fields)

#: Points across the contact radius at the smallest load below which a map is too coarse (warning).
MIN_POINTS_PER_RADIUS = 10


@dataclass
class RoughContactParams:
    """Inputs of the ``rough_contact`` case (SI units; thesis Table 6-1 defaults: the 1.2 mm
    borosilicate bead, E = 70 GPa, nu = 0.2, mu = 0.2)."""

    case_name = "rough_contact"
    height_map: str | None = param(None, "height map file (.npy/.npz/.csv/.txt/.tif, heights in m); default a "
                                         "smooth cap", kind=str)
    spacing: float | None = param(None, "height-map grid spacing (needed unless the file carries it)",
                                  unit="length", check="positive")
    form: str = param("plane", "form removed from the map first", choices=("plane", "sphere", "none"))
    R: float = param(0.6e-3, "sphere radius (m, or e.g. '0.6mm')", unit="length", check="positive")
    E: float = param(70e9, "Young's modulus (Pa, or e.g. '70GPa')", unit="pressure", check="positive")
    nu: float = param(0.2, "Poisson's ratio", check=(-1.0, 0.5))
    mu: float = param(0.2, "friction coefficient (used by --tangential)", check="nonneg")
    yield_stress: float | None = param(None, "initial yield stress of the elastic-plastic VoI of --history (default "
                                             "10 MPa, ch. 3; giving it implies --history)",
                                       unit="pressure", check="positive")
    plastic_modulus: float = param(2e9, "--history: hardening slope d sigma_y / d eps_p (thesis E_t = 2 GPa: 10 to "
                                        "110 MPa at 0.05)", unit="pressure", check="positive")
    hardening_strain: float = param(0.05, "--history: plastic strain where the hardening ends (perfectly plastic "
                                          "beyond)", check="positive")
    unload_fraction: float = param(0.5, "--history: the normal force after unloading, a fraction of each --forces "
                                        "value (thesis 2/4/8 N to 1/2/4 N)", check=(0.0, 1.0))
    slide_ratio: float = param(2.0, "--history: shear travel / Mindlin's delta_t,max at the unloaded force",
                               check="positive")
    mass_scaling: float = param(2.0, "--history: explicit step asked / the unscaled mesh step (selective mass "
                                     "scaling of the small patch cells; 1: none)", check=(1.0, 100.0))
    damping_periods: float = param(2.0, "--history: mass-proportional damping 2 / (this * T) during the holds and "
                                        "the release (T = 2 depth / c_d)", check="positive")
    rho: float = param(2500.0, "density (kg/m^3; --history)", check="positive")
    history_time_scale: float = param(1.0, "--history: factor on every phase duration (quasi-static check)",
                                      check="positive")
    forces: str = param("1,2,4,6,8,10", "normal forces F1,F2,... (N)", kind=str)
    window: float = param(100e-6, "side of the square window carrying the map", unit="length", check="positive")
    taper: float = param(0.2, "fraction of the window's half-width over which the heights taper to 0",
                         check=(0.0, 1.0))
    h_patch: float | None = param(None, "surface element size in the window (default the map spacing, or "
                                        "3 um for the smooth cap)", unit="length", check="positive")
    h_far: float = param(40e-6, "element size away from the window", unit="length", check="positive")
    fine_depth: float = param(10e-6, "depth below the pole meshed at h_patch", unit="length", check="positive")
    grading: float = param(0.25, "element size increase per unit distance beyond the fine zone", check=(0.0, 2.0))
    depth: float = param(150e-6, "depth of the cap (its clamped base)", unit="length", check="positive")
    bem_refine: int = param(2, "BEM cells per map spacing, on the bilinear interpolant of the map (1: the map's "
                                  "own grid)", check=(0.5, 16.5))
    tol: float = param(1e-8, "contact solver tolerance (relative change of the force distribution)",
                       check="positive")
    extra: dict = field(default_factory=dict)

    def force_list(self) -> np.ndarray:
        try:
            f = np.array([float(v) for v in str(self.forces).split(",") if v.strip()])
        except ValueError:
            raise InputError(f"{self.case_name}: --forces must be numbers F1,F2,... (N), got {self.forces!r}") from None
        if f.size == 0 or np.any(~np.isfinite(f)) or np.any(f <= 0):
            raise InputError(f"{self.case_name}: --forces must be positive numbers (N), got {self.forces!r}")
        return np.sort(f)

    def validate(self) -> None:
        validate_fields(self, self.case_name)
        self.force_list()
        if self.depth > self.R:
            raise InputError(f"{self.case_name}: --depth {self.depth:.4g} m exceeds R = {self.R:.4g} m")
        from fem_grains.meshing.rough_cap import check_window_fits

        check_window_fits(self.R, self.depth, self.window, self.case_name)
        if self.h_patch is not None and self.h_patch > self.h_far:
            raise InputError(f"{self.case_name}: --h-patch exceeds --h-far")
        if self.spacing is not None and self.height_map is None:
            raise InputError(f"{self.case_name}: --spacing given without --height-map")

    @property
    def e_star(self) -> float:
        return self.E / (1.0 - self.nu**2)


def _load_map(p: RoughContactParams):
    """(levelled heights on the window's grid, spacing, stats) or (None, None, None)."""
    if p.height_map is None:
        return None, None, None
    from fem_grains.imaging.surface import read_height_map, remove_form

    hm = read_height_map(p.height_map, p.spacing)
    side = (np.asarray(hm.shape) - 1) * hm.spacing
    if p.window > side.min() * (1 + 1e-9):
        raise InputError(f"{p.case_name}: the window ({p.window * 1e6:.2f} um) is larger than the height map "
                         f"({side[0] * 1e6:.2f} x {side[1] * 1e6:.2f} um); use a smaller --window")
    resid, info = remove_form(hm.heights, hm.spacing, p.form)
    return resid, hm.spacing, info


def _window_grid(heights, spacing, window):
    """The map's points inside the window: (heights, x, y) of the sub-grid centred on the pole."""
    from fem_grains.imaging.surface import grid_coordinates

    gx, gy = grid_coordinates(heights.shape, spacing)
    ix = np.flatnonzero(np.abs(gx) <= 0.5 * window + 1e-12 * window)
    iy = np.flatnonzero(np.abs(gy) <= 0.5 * window + 1e-12 * window)
    return heights[np.ix_(ix, iy)], gx[ix], gy[iy]


def _fit_mu(d, q, F, delta_n, mu, nu) -> float:
    """The friction coefficient whose Mindlin-Deresiewicz curve fits the points (d, q) best."""
    from fem_grains import theory

    cands = np.linspace(0.3 * mu, 1.5 * mu, 1201)
    err = [np.sum((theory.mindlin_deresiewicz_force(d, F, delta_n, m, nu) - q) ** 2) for m in cands]
    return float(cands[int(np.argmin(err))])


def _bilinear_window(heights, spacing, window, refine: int):
    """The map's bilinear interpolant on a grid of ``spacing / refine`` over the window (centred
    on the pole): (heights, coordinates). The surface the FE mesh samples, resolved finer."""
    from scipy.interpolate import RegularGridInterpolator

    from fem_grains.imaging.surface import grid_coordinates

    gx, gy = grid_coordinates(heights.shape, spacing)
    dx = spacing / refine
    n = int(math.floor(window / dx + 1e-9)) + 1
    x = (np.arange(n) - 0.5 * (n - 1)) * dx
    X, Y = np.meshgrid(x, x, indexing="ij")
    h = RegularGridInterpolator((gx, gy), heights)(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(n, n)
    return h, x


def _pr_best_g(force, area, R, e_star, kappa=2.0) -> float:
    """The rms slope g for which Eq. 6-2 (corrected) fits ``area`` best (least squares in log A)."""
    from fem_grains.theory import pastewka_robbins_area

    gs = np.logspace(-3, 0.5, 400)
    err = [np.sum(np.log(pastewka_robbins_area(force, R, e_star, g, kappa) / area) ** 2) for g in gs]
    g0 = gs[int(np.argmin(err))]
    fine = np.linspace(g0 / 1.05, g0 * 1.05, 201)
    err = [np.sum(np.log(pastewka_robbins_area(force, R, e_star, g, kappa) / area) ** 2) for g in fine]
    return float(fine[int(np.argmin(err))])


#: Tangential load levels, fractions of mu F_N, of the monotonic shear at each normal force.
SHEAR_LEVELS = (0.1, 0.25, 0.4, 0.55, 0.7, 0.8, 0.9, 0.95, 0.98)


def _shear(C, f_nodes, F, mu, tol) -> dict:
    """Monotonic shear along x at the normal nodal forces ``f_nodes`` (Mindlin's uncoupled
    problem: the normal forces stay, Coulomb's law node by node, slip collinear with the load).

    At a tangential force Q the nodal forces q, 0 <= q_i <= mu f_i, stick (x-displacement = the
    platen's delta_t) where q_i < mu f_i and lag (<= delta_t) where they slide. With the
    reserves r = mu f - q this is the normal problem again: r >= 0, g = -C_t (mu f) + C_t r -
    (-delta_t) >= 0, r g = 0, sum r = mu F - Q, solved by the same Polonsky-Keer iteration.
    """
    from fem_grains.validation.bem_contact import solve_flat_contact

    on = np.flatnonzero(f_nodes > 0)
    op = C.tangential(on, 0)
    cap = mu * f_nodes[on]
    gap0 = -op(cap)
    r = None
    disp, force = [0.0], [0.0]
    for level in SHEAR_LEVELS:
        q_total = level * mu * F
        r, alpha, _ = solve_flat_contact(op, gap0, mu * F - q_total, 1.0, tol=tol, p0=r)
        disp.append(float(-alpha))
        force.append(float(q_total))
    return {"normal_force": float(F), "displacement": disp, "force": force}


def _solve_fe(p: RoughContactParams, heights, spacing, forces, h_patch, progress, tangential=False,
              shear_at=None):
    """The FE normal loading (and, with ``tangential``, the shear at each force, or at those in
    ``shear_at`` only); returns a dict of arrays and sizes, and the mesh (``x``, ``cells``)."""
    from fem_grains.geometry import vertex_areas
    from fem_grains.meshing.quality import check_cells
    from fem_grains.meshing.rough_cap import apply_heights, boundary_faces, mesh_cap
    from fem_grains.solver.static_contact import FlatContactCompliance
    from fem_grains.validation.bem_contact import solve_flat_contact

    t0 = time.perf_counter()
    x, cells = mesh_cap(p.R, p.depth, p.window, h_patch, p.h_far, grading=p.grading, fine_depth=p.fine_depth)
    if heights is not None:
        x = apply_heights(x, p.R, heights, spacing, p.window, p.taper)
        check_cells(x, cells)  # InputError if the heights crushed an element
    z_base = p.R - p.depth
    tri = boundary_faces(cells)
    on_base = np.all(np.abs(x[tri][:, :, 2] - z_base) < 1e-9 * p.R, axis=1)
    top = tri[~on_base]
    proj = x.copy()
    proj[:, 2] = 0.0
    trib = vertex_areas(proj, top)
    surf = np.unique(top)
    half = 0.5 * p.window
    cand = surf[(np.abs(x[surf, 0]) <= half) & (np.abs(x[surf, 1]) <= half)]
    fixed = np.flatnonzero(np.abs(x[:, 2] - z_base) < 1e-9 * p.R)
    t_mesh = time.perf_counter() - t0
    if progress:
        print(f"rough_contact: mesh {len(x)} nodes, {len(cells)} cells, {cand.size} contact candidates "
              f"(h_patch {h_patch * 1e6:.3g} um) in {t_mesh:.1f} s; factorising", flush=True)
    C = FlatContactCompliance(x, cells, p.E, p.nu, fixed, cand)
    t_fact = time.perf_counter() - t0 - t_mesh
    gap0 = x[cand, 2].max() - x[cand, 2]
    area, appr, pmax, its, shear = [], [], [], [], []
    edge_r = half - 1.5 * h_patch
    f_nodes = None
    for F in forces:
        f_nodes, delta, it = solve_flat_contact(C, gap0, F, 1.0, tol=p.tol, p0=f_nodes)
        if tangential and (shear_at is None or any(math.isclose(F, s, rel_tol=1e-12) for s in shear_at)):
            shear.append(_shear(C, f_nodes, F, p.mu, p.tol))
        on = f_nodes > 0
        if np.any(np.maximum(np.abs(x[cand[on], 0]), np.abs(x[cand[on], 1])) > edge_r):
            raise InputError(f"{p.case_name}: at {F} N the contact reaches the edge of the {p.window * 1e6:.1f} um "
                             f"window; use a larger --window or smaller --forces")
        area.append(float(trib[cand[on]].sum()))
        appr.append(float(delta))
        pmax.append(float(np.max(f_nodes[on] / trib[cand[on]])))
        its.append(it)
        if progress:
            print(f"rough_contact: F = {F:g} N: area {area[-1] * 1e12:.1f} um^2 in {it} iterations", flush=True)
    t_contact = time.perf_counter() - t0 - t_mesh - t_fact
    field_out = {"x": x[cand, :2], "force": f_nodes, "trib": trib[cand]}
    C.close()
    return {"area": np.array(area), "approach": np.array(appr), "max_pressure": np.array(pmax), "iterations": its,
            "n_nodes": len(x), "n_cells": len(cells), "n_candidates": int(cand.size), "mesh_s": t_mesh,
            "factor_s": t_fact, "contact_s": t_contact, "last_field": field_out, "shear": shear, "x": x,
            "cells": cells}


def run_rough_contact(p: RoughContactParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir: str | Path | None = None,
                      progress: bool = True, tangential: bool = False, history: bool = False,
                      bem: bool = True) -> dict:
    """Run the case (on rank 0; the record is broadcast) and return its record."""
    p.validate()
    history = history or p.yield_stress is not None  # --yield-stress: the elastic-plastic VoI of --history
    if (tangential or history) and not p.mu > 0:
        raise InputError(f"{p.case_name}: --tangential and --history need a friction coefficient --mu > 0")
    forces = peaks = lows = p.force_list()
    if history:
        if not 0.0 < p.unload_fraction <= 1.0:
            raise InputError(f"{p.case_name}: --unload-fraction must be in (0, 1], got {p.unload_fraction}")
        from fem_grains.solver.materials import J2Plastic

        lows = p.unload_fraction * peaks
        forces = np.unique(np.concatenate([peaks, lows]))  # the static elastic reference at both
        sy = 10e6 if p.yield_stress is None else p.yield_stress
        from fem_grains.validation.rough_history import history_hardening

        J2Plastic(p.E, p.nu, p.rho, history_hardening(sy, p.plastic_modulus, p.hardening_strain))  # checks
    heights, spacing, form_info = _load_map(p)
    from fem_grains import theory

    e_star = p.e_star
    a0 = np.cbrt(3.0 * forces * p.R / (4.0 * e_star))  # Eq. 6-1
    notes = []
    if heights is not None:
        from fem_grains.imaging.surface import rms_height, rms_slope

        win_h, wx, wy = _window_grid(heights, spacing, p.window)
        g, h_rms = rms_slope(win_h, spacing), rms_height(win_h)
        if a0[0] / spacing < MIN_POINTS_PER_RADIUS:
            msg = (f"{p.case_name}: the map is coarse for this contact: {a0[0] / spacing:.1f} points across the Hertz "
                   f"radius at {forces[0]:g} N (fewer than {MIN_POINTS_PER_RADIUS})")
            warnings.warn(msg, stacklevel=2)
            notes.append(msg)
        h_patch = p.h_patch if p.h_patch is not None else spacing
    else:
        win_h = wx = wy = None
        g = h_rms = None
        h_patch = p.h_patch if p.h_patch is not None else 3e-6
    if a0[0] / h_patch < MIN_POINTS_PER_RADIUS:
        msg = (f"{p.case_name}: the mesh is coarse for this contact: h_patch {h_patch * 1e6:.3g} um gives {a0[0] / h_patch:.1f} elements across the "
               f"Hertz radius at {forces[0]:g} N (fewer than {MIN_POINTS_PER_RADIUS})")
        warnings.warn(msg, stacklevel=2)
        notes.append(msg)
    record = None
    if comm.rank == 0:
        t0 = time.perf_counter()
        fe = _solve_fe(p, heights, spacing, forces, h_patch, progress, tangential or history,
                       shear_at=None if tangential else lows)
        area_hertz = np.pi * a0**2
        t_bem = time.perf_counter()
        if bem:
            from fem_grains.meshing.rough_cap import window_taper
            from fem_grains.validation.bem_contact import rough_sphere_bem

            if heights is not None:
                taper = window_taper(wx[:, None], wy[None, :], p.window, p.taper)
                res_map = rough_sphere_bem(win_h, win_h.shape, spacing, p.R, p.E, p.nu, forces, taper=taper,
                                           tol=p.tol)
                bem_map_area = res_map.contact_area
                res = res_map
                if p.bem_refine > 1:
                    fine_h, fx = _bilinear_window(heights, spacing, p.window, int(p.bem_refine))
                    taper = window_taper(fx[:, None], fx[None, :], p.window, p.taper)
                    res = rough_sphere_bem(fine_h, fine_h.shape, fx[1] - fx[0], p.R, p.E, p.nu, forces, taper=taper,
                                           tol=p.tol)
            else:
                dx = min(h_patch, a0[0] / 20.0)  # a smooth half-space is cheap: resolve it (~1 % area)
                n = int(round(p.window / dx)) + 1
                res = rough_sphere_bem(None, (n, n), dx, p.R, p.E, p.nu, forces, tol=p.tol)
            bem_area, bem_appr, bem_pmax = res.contact_area, res.approach, res.max_pressure
        else:
            bem_area = bem_appr = bem_pmax = np.full(forces.size, np.nan)
        if not (bem and heights is not None):
            bem_map_area = np.full(forces.size, np.nan)
        t_bem = time.perf_counter() - t_bem
        err_hertz = fe["area"] / area_hertz - 1.0
        err_bem = fe["area"] / bem_area - 1.0
        scalars = {
            "rms_slope": g, "rms_height": h_rms,
            "rms_slope_definition": "finite differences (numpy.gradient) over the window's map points",
            "effective_mu": None, "effective_mu_note": "needs --tangential",
            "max_rel_error_vs_hertz": float(np.max(np.abs(err_hertz))),
            "max_rel_error_vs_bem": float(np.nanmax(np.abs(err_bem))) if bem else None,
            "contact_area_definition": "projected nodal tributary area of the nodes with contact force > 0",
            "h_patch": h_patch, "n_nodes": fe["n_nodes"], "n_cells": fe["n_cells"],
            "n_candidates": fe["n_candidates"], "mesh_s": fe["mesh_s"], "factor_s": fe["factor_s"],
            "contact_s": fe["contact_s"], "bem_s": t_bem, "iterations": fe["iterations"],
            "base_compliance_estimate": "approach lacks ~F / (pi E* depth) below the clamped base",
        }
        if g is not None:
            pr = theory.pastewka_robbins_area(forces, p.R, e_star, g)
            g_fit = _pr_best_g(forces, fe["area"], p.R, e_star)
            pr_fit = theory.pastewka_robbins_area(forces, p.R, e_star, g_fit)
            scalars |= {"pr_kappa": 2.0, "pr_best_fit_g": g_fit,
                        "pr_small_load_limit_area": float(2.0 * forces[0] / (e_star * g)),
                        "pr_corrected_argument": float(2.0 * forces[0] / (2 * math.sqrt(math.pi) * e_star * g * a0[0]**2)),
                        "pr_as_printed_argument": float(2.0 * forces[0] / (2 * math.sqrt(math.pi * e_star * g) * a0[0]**2)),
                        "form": form_info}
        else:
            pr = pr_fit = np.full(forces.size, np.nan)
        series_t = {}
        if tangential:
            curves, mus = [], []
            for sh, F, a in zip(fe["shear"], forces, a0):
                d = np.asarray(sh["displacement"])
                md = theory.mindlin_deresiewicz_force(d, F, a**2 / p.R, p.mu, p.nu)  # Eq. 4-3, Hertz delta_n
                mu_eff = _fit_mu(d, np.asarray(sh["force"]), F, a**2 / p.R, p.mu, p.nu)
                curves.append(sh | {"force_mindlin": md.tolist(), "effective_mu": mu_eff})
                mus.append(mu_eff)
            series_t = {"tangential": curves}
            scalars |= {"effective_mu": mus, "effective_mu_note": (
                "mu of the Mindlin-Deresiewicz curve (Eq. 4-3, Hertz delta_n at F_N) fitting the computed "
                "tangential force-displacement points best (least squares); uncoupled shear, normal forces held")}
        if history:
            from fem_grains.validation.rough_history import history_study

            series_h, scalars_h = history_study(p, fe, forces, peaks, lows, sy, h_patch, progress)
            series_t |= {"history": series_h}
            scalars |= scalars_h
        max_err = scalars["max_rel_error_vs_bem"] if (heights is not None and bem) else scalars["max_rel_error_vs_hertz"]
        record = make_record(
            p.case_name, params_record(p, h_patch=h_patch, map_spacing=spacing), max_err, time.perf_counter() - t0,
            series={"force": forces.tolist(), "contact_area": fe["area"].tolist(), "approach": fe["approach"].tolist(),
                    "max_pressure": fe["max_pressure"].tolist(), "contact_area_hertz": area_hertz.tolist(),
                    "approach_hertz": (a0**2 / p.R).tolist(),
                    "max_pressure_hertz": (1.5 * forces / (np.pi * a0**2)).tolist(),
                    "contact_area_pr": finite_or_none(pr), "contact_area_pr_fit": finite_or_none(pr_fit),
                    "contact_area_bem": finite_or_none(bem_area),
                    "contact_area_bem_map_grid": finite_or_none(bem_map_area), "approach_bem": finite_or_none(bem_appr),
                    "max_pressure_bem": finite_or_none(bem_pmax)} | series_t,
            scalars=scalars, notes=notes)
        record["_field"] = fe["last_field"]
    record = comm.bcast(record, root=0)
    fld = record.pop("_field")
    if out_dir is not None and comm.rank == 0:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        np.savez(out / "contact_field.npz", **fld)
    return record


def plot(record: dict, path) -> Path:
    """Contact area against load: FE, BEM, Hertz, Pastewka-Robbins (cf. Fig. 6-13), and the
    relative differences of the FE area."""
    s = record["series"]
    f = np.asarray(s["force"])
    a, ah = np.asarray(s["contact_area"]) * 1e12, np.asarray(s["contact_area_hertz"]) * 1e12
    ab = as_float_array(s["contact_area_bem"]) * 1e12
    pr, prf = as_float_array(s["contact_area_pr"]) * 1e12, as_float_array(s["contact_area_pr_fit"]) * 1e12
    sc = record["scalars"]
    curves = [Curve(ah, "k--", "Hertz pi a0^2 (Eq. 6-1)"), Curve(ab, "bs-", "BEM, half-space (same surface)", {"ms": 4})]
    if s.get("contact_area_bem_map_grid") is not None:
        curves.append(Curve(as_float_array(s["contact_area_bem_map_grid"]) * 1e12, "c:", "BEM on the map's own grid"))
    if sc.get("rms_slope") is not None:
        curves += [Curve(pr, "g-", f"Pastewka-Robbins (Eq. 6-2 corr.), g = {sc['rms_slope']:.3f}"),
                   Curve(prf, "g:", f"Pastewka-Robbins, best-fit g = {sc['pr_best_fit_g']:.3f}")]
    curves.append(Curve(a, "ro", f"FE static, h_patch {sc['h_patch'] * 1e6:.3g} um", {"ms": 5}))
    errors = [Curve(a / ah - 1, "k--", "FE vs Hertz"), Curve(a / ab - 1, "b-", "FE vs BEM")]
    kind = "rough map" if record["params"].get("height_map") else "smooth cap"
    if s.get("tangential"):
        _tangential_chart(record, Path(path).with_name(Path(path).stem + "_tangential.png"), kind)
    if s.get("history"):
        from fem_grains.validation.rough_history import plot_history

        plot_history(record, Path(path).with_name(Path(path).stem + "_history.png"))
    return curve_chart(path, f, curves, errors, xlabel="normal force F_N (N)", ylabel="contact area (um^2)",
                       title=f"Contact area of a {kind} on a rigid flat (cf. Fig. 6-13)",
                       error_title=f"max |FE/BEM - 1| {100 * (sc['max_rel_error_vs_bem'] or float('nan')):.1f} %, "
                                   f"|FE/Hertz - 1| {100 * sc['max_rel_error_vs_hertz']:.1f} %; wall "
                                   f"{record['wall_s']:.0f} s", legend={"fontsize": 7})


def _tangential_chart(record: dict, path: Path, kind: str) -> Path:
    """Tangential force against displacement per normal force, with Eq. 4-3 (cf. Fig. 6-7)."""
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.8, 4.6))
    mu = record["params"]["mu"]
    for k, c in enumerate(record["series"]["tangential"]):
        col = f"C{k}"
        d = np.asarray(c["displacement"]) * 1e6
        ax.plot(d, c["force"], "o-", color=col, ms=3,
                label=f"F_N = {c['normal_force']:g} N (effective mu {c['effective_mu']:.3f})")
        dd = np.linspace(0, d.max(), 100)
        ax.plot(dd, theory_md(dd * 1e-6, c["normal_force"], record, mu), "--", color=col, lw=0.9)
    ax.plot([], [], "k--", lw=0.9, label=f"Mindlin-Deresiewicz Eq. 4-3, mu = {mu:g}")
    ax.set_xlabel("tangential displacement (um, stick nodes against the clamped base)")
    ax.set_ylabel("tangential force (N)")
    ax.set_title(f"Shear of the {kind} (static, uncoupled; cf. Fig. 6-7)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def theory_md(d, F, record, mu):
    """Eq. 4-3 at normal force F with the Hertz approach of the record's sphere."""
    from fem_grains import theory

    pr = record["params"]
    e_star = pr["E"] / (1 - pr["nu"] ** 2)
    a = (3 * F * pr["R"] / (4 * e_star)) ** (1 / 3)
    return theory.mindlin_deresiewicz_force(d, F, a**2 / pr["R"], mu, pr["nu"])


def _summary(record: dict) -> str:
    sc = record["scalars"]
    kind = "rough" if record["params"].get("height_map") else "smooth"
    bem = sc["max_rel_error_vs_bem"]
    text = (f"rough_contact ({kind}): max |A/A_BEM - 1| {100 * bem:.2f} %, " if bem is not None else
            f"rough_contact ({kind}): ")
    text += f"max |A/A_Hertz - 1| {100 * sc['max_rel_error_vs_hertz']:.2f} %"
    if sc.get("rms_slope") is not None:
        text += f", rms slope g {sc['rms_slope']:.3f}, rms height {sc['rms_height'] * 1e6:.3f} um, PR best-fit g {sc['pr_best_fit_g']:.3f}"
    if isinstance(sc.get("effective_mu"), list):
        text += ", effective mu " + "/".join(f"{m:.3f}" for m in sc["effective_mu"])
    return text + f", {sc['n_cells']} cells, wall {record['wall_s']:.1f} s"


CASE = Case(
    "rough_contact", RoughContactParams, run_rough_contact,
    options=("height_map", "spacing", "form", "R", "E", "nu", "mu", "yield_stress", "forces", "window", "taper",
             "h_patch", "h_far", "fine_depth", "grading", "depth", "bem_refine", "tol", "plastic_modulus",
             "hardening_strain", "unload_fraction", "slide_ratio", "mass_scaling", "damping_periods", "rho",
             "history_time_scale",
             Switch("--tangential", "shear along x at each normal force (uncoupled, static)", "tangential"),
             Switch("--history", "load, unload to --unload-fraction, shear and release an elastic and an "
                    "elastic-plastic VoI (explicit, quasi-static)", "history"),
             Switch("--no-bem", "skip the boundary-element reference", "bem", invert=True)),
    plot=plot, summary=_summary, help="rough/smooth cap on a rigid flat: contact area vs Hertz, BEM, Pastewka-Robbins (ch. 6)",
    description=__doc__, raw_description=True)
