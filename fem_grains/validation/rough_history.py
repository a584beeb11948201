"""Loading history of a rough (or smooth) cap on a rigid platen: load, unload, shear, release
(thesis section 6.2.6, Figs. 6-8 and 6-9; issue 16 items 3 and 4, ``rough_contact --history``).

Method: an explicit dynamic run (:class:`fem_grains.solver.time.ExplicitSolver`, central
differences, Eqs. 3-1 to 3-5) of the volume of interest of :mod:`fem_grains.meshing.rough_cap`
(the cap, clamped at its flat base by a :class:`~fem_grains.solver.boundaries.PrescribedMotion`)
pressed by a rigid platen with Coulomb friction mu
(:class:`~fem_grains.solver.boundaries.ServoPlane`, penalty contact, its force held by the
servo), run slowly enough to be quasi-static. A static solve cannot follow this history: the
elastic-plastic VoI's response depends on its path, and the tangential response couples with the
normal one. The elastic runs are checked against the static elastic solution of the same mesh
(:mod:`fem_grains.solver.static_contact`, ``rough_contact``'s own normal and tangential solves):
that difference is the error of the explicit, quasi-static, penalty and mass-scaled run.

Material: isotropic elasticity (E, nu, rho) or, for the elastic-plastic VoI, J2 plasticity
(:class:`~fem_grains.solver.materials.J2Plastic`, radial return) with the thesis's hardening
(ch. 3.3.1, section 6.2.6): yield ``yield_stress`` (default 10 MPa) hardening linearly with the
plastic modulus H (default 2 GPa, the thesis's "E_t = 2 GPa" = 100 MPa / 0.05) up to the
plastic strain ``hardening_strain`` (0.05), perfectly plastic beyond: 10 MPa to 110 MPa at 0.05.

Schedule per peak load F (times in units of T = 2 depth / c_d, the cap's longitudinal wave
transit; :data:`PHASES`, all multiplied by ``history_time_scale``): approach to first contact force (displacement control), servo-ramped
normal force to F, hold, unload to F* = ``unload_fraction`` F, hold (damped), shear of the
platen along x to ``slide_ratio`` times Mindlin's sliding displacement delta_t,max at F*
(Eq. 4-3 with the Hertz approach at F*), then release of the normal force to 2 % of F* (the
residual deformation). Three runs per level: ``elastic`` (the same path), ``plastic`` (pre-loaded
to F, the thesis's "unloading history") and ``virgin`` (elastic-plastic loaded only to F*).
Mass-proportional damping (``damping_periods``: alpha = 2 / (damping_periods T)) acts during the
holds and the release only; its work is part of the solver's energy balance.

Selective mass scaling (:func:`fem_grains.solver.time.stability.selective_mass_scaling`): the
step asked is ``mass_scaling`` times the unscaled mesh step (the small patch elements get the
added mass; reported as ``added_mass_fraction``, with the contact nodes' own added mass).

Reported per run: the force, approach and contact area (the projected, reference-configuration
tributary area of the platen's candidate nodes whose penalty spring is closed) along the whole
history, the area at the peak load, after unloading and at the end of the shear; the tangential
force against the platen's tangential displacement (relative to the clamped base: the cap's own
compliance included, as in the static case); the sliding force (mean over the last 20 % of the
shear) over F* (``effective_mu``); the initial tangential stiffness (secant to 10 % of mu F*);
for the plastic runs the plastic dissipation, the yielded cells and the largest equivalent
plastic strain; after the release the residual indentation (the largest downward displacement of
a surface node, relative to the base) and the residual surface profile along y = 0. SI units.
"""

from __future__ import annotations

import math
import time

import numpy as np
from mpi4py import MPI

__all__ = ["PHASES", "history_hardening", "history_study", "plot_history", "run_history_level"]

#: Phase durations in units of T = 2 depth / c_d: approach, load, hold, unload, hold, shear, release.
PHASES = {"approach": 2.0, "load": 10.0, "hold": 8.0, "unload": 8.0, "hold2": 8.0, "shear": 16.0, "release": 8.0}
#: Servo time constant in units of T (its loop settles in ~tau / 2; the holds are 8 T).
SERVO_TAU = 1.0
#: Platen penalty scale (k_i = s E A_i^2 / V_i), as the mindlin case's platen.
PENALTY_SCALE = 4.0
#: First contact force (fraction of the first target) reached under displacement control.
APPROACH_FRACTION = 0.2


def history_hardening(yield_stress: float, plastic_modulus: float, hardening_strain: float):
    """The thesis's ch. 3 curve: ``sigma_y = Y + H alpha`` to ``alpha = hardening_strain``, flat beyond."""
    from fem_grains.solver.materials.hardening import HardeningCurve

    return HardeningCurve(np.array([0.0, hardening_strain]),
                          np.array([yield_stress, yield_stress + plastic_modulus * hardening_strain]))


def _schedule(T: float, peak: float, low: float, unload: bool, time_scale: float = 1.0):
    """Phase end times and the servo's target force ``target(t)`` (N)."""
    from fem_grains.validation.contact_common import smooth

    ends, t = {}, 0.0
    for name, n in PHASES.items():
        t += n * T * time_scale
        ends[name] = t
    f0 = APPROACH_FRACTION * peak
    top = peak if unload else low
    rel = 0.02 * low

    def target(t: float) -> float:
        if t <= ends["load"]:
            return f0 + (top - f0) * smooth(t, ends["approach"], ends["load"])
        if t <= ends["hold"]:
            return top
        if t <= ends["unload"]:
            return top - (top - low) * smooth(t, ends["hold"], ends["unload"])
        if t <= ends["shear"]:
            return low
        return low - (low - rel) * smooth(t, ends["shear"], ends["release"])

    return ends, target


def _surface(x0: np.ndarray, cells: np.ndarray, z_base: float):
    """Projected (onto the platen) tributary area of each node of the top surface (0 elsewhere)."""
    from fem_grains.geometry import vertex_areas
    from fem_grains.meshing.rough_cap import boundary_faces

    tri = boundary_faces(cells)
    on_base = np.all(np.abs(x0[tri][:, :, 2] - z_base) < 1e-9 * max(abs(z_base), 1e-30), axis=1)
    proj = x0.copy()
    proj[:, 2] = 0.0
    return vertex_areas(proj, tri[~on_base]), np.unique(tri[~on_base])


def run_history_level(x, cells, p, material, peak: float, low: float, unload: bool, label: str, h_patch: float,
                      progress: bool = False) -> dict:
    """One run (module docstring) of ``material`` on the mesh ``(x, cells)`` (one rank).

    Parameters
    ----------
    x, cells
        The VoI (m), its base at ``z = p.R - p.depth`` (clamped).
    p
        :class:`fem_grains.validation.rough_contact.RoughContactParams`.
    material
        ``LinearElastic`` or ``J2Plastic``.
    peak, low
        Peak normal force F and the force F* after unloading (N); ``unload=False`` loads to
        ``low`` only (the virgin contact).
    label
        Name of the run (progress lines).
    h_patch
        The patch element size (m): the residual profile takes the surface nodes within
        0.6 h_patch of y = 0.
    """
    from fem_grains import theory
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import PrescribedMotion, ServoPlane
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.validation.contact_common import build_mesh, smooth

    t0 = time.perf_counter()
    comm = MPI.COMM_SELF
    z_base = p.R - p.depth
    mbm = build_mesh(comm, lambda: (x, cells, np.ones(len(cells), np.int32)))
    model = build_model(mbm, {1: material})
    x0 = model.x0.reshape(-1, 3)
    trib, surf = _surface(x0, model.cells, z_base)
    z_top = float(x0[surf, 2].max())
    T = 2.0 * p.depth / material.wave_speed
    e_star = p.E / (1 - p.nu**2)
    first = peak if unload else low
    a1 = (3 * first * p.R / (4 * e_star)) ** (1 / 3)
    dn1 = a1 * a1 / p.R  # Hertz approach at the first target
    a_low = (3 * low * p.R / (4 * e_star)) ** (1 / 3)
    dn_low = a_low**2 / p.R
    d_end = p.slide_ratio * float(theory.mindlin_delta_t_max(dn_low, p.mu, p.nu))
    ends, target = _schedule(T, peak, low, unload, p.history_time_scale)

    def shear(t: float) -> np.ndarray:
        return np.array([d_end * smooth(t, ends["hold2"], ends["shear"]) if t > ends["hold2"] else 0.0, 0.0, 0.0])

    def solver_for(settings):
        top = ServoPlane("top", (0.0, 0.0, z_top), (0.0, 0.0, -1.0), approach=APPROACH_FRACTION ** (2 / 3) * dn1,
                         t_approach=ends["approach"], normal_force=target, k_servo=1.5 * first / dn1, tau=SERVO_TAU * T,
                         tangential=shear, mu=p.mu, penalty_scale=PENALTY_SCALE)
        base = PrescribedMotion("base", lambda xx: np.abs(xx[:, 2] - z_base) < 1e-9 * p.R, lambda t: np.zeros(3))
        s = ExplicitSolver(model, [top, base], [], settings, travel=max(20.0 * dn1, 0.2 * p.depth))
        s.prepare()
        return s, top

    solver, top = solver_for(Settings())
    if p.mass_scaling > 1.0:
        solver, top = solver_for(Settings(mass_scaling_dt=p.mass_scaling * solver.dt))
    cand_trib = trib[top.nodes]
    rows = {k: [] for k in ("t", "force", "approach", "contact_area", "max_pressure", "tangential_displacement",
                            "tangential_force", "kinetic_to_internal")}

    reach_edge = [False]
    half_w = 0.5 * p.window - 1.5 * h_patch

    def on_record(sol, rec):
        on = top.gap < 0
        if np.any(np.maximum(np.abs(x0[top.nodes[on], 0]), np.abs(x0[top.nodes[on], 1])) > half_w):
            reach_edge[0] = True
        area = float(cand_trib[on].sum())
        pres = (top.k[on] * -top.gap[on]) / np.maximum(cand_trib[on], 1e-300)
        rows["t"].append(rec["t"])
        rows["force"].append(rec["top_force"])
        rows["approach"].append(rec["top_disp"])
        rows["contact_area"].append(area)
        rows["max_pressure"].append(float(pres.max()) if pres.size else 0.0)
        rows["tangential_displacement"].append(rec["top_tdisp_x"])
        rows["tangential_force"].append(-rec["top_tforce_x"])  # the platen's force on the VoI
        rows["kinetic_to_internal"].append(rec["kinetic"] / max(rec["internal"], 1e-300))

    marks = {}
    for name, n_rec in (("approach", 4), ("load", 30), ("hold", 8), ("unload", 20), ("hold2", 8), ("shear", 50),
                        ("release", 15)):
        solver.settings.damping = 2.0 / (p.damping_periods * T) if name in ("hold", "hold2", "release") else 0.0
        solver.run(ends[name], n_records=n_rec, on_record=on_record, progress=progress, label=f"{label} {name}")
        marks[name] = len(rows["t"]) - 1
    r = {k: np.asarray(v) for k, v in rows.items()}
    sh = slice(marks["hold2"], marks["shear"] + 1)
    d_t, q_t = r["tangential_displacement"][sh], r["tangential_force"][sh]
    n_tail = max(2, int(0.2 * (marks["shear"] - marks["hold2"])))
    q_slide = float(np.mean(q_t[-n_tail:]))
    n_slide = float(np.mean(r["force"][sh][-n_tail:]))  # the normal force held by the servo meanwhile
    # initial tangential stiffness: secant to the first point at or above 10 % of mu F*
    k_init = math.nan
    hit = np.flatnonzero(q_t >= 0.1 * p.mu * low)
    if hit.size and d_t[hit[0]] > d_t[0]:
        k_init = float((q_t[hit[0]] - q_t[0]) / (d_t[hit[0]] - d_t[0]))
    out_of_window = reach_edge[0]
    u = solver.u.array.reshape(-1, 3)
    uz = u[surf, 2]
    line = surf[np.abs(x0[surf, 1]) <= 0.6 * h_patch]
    line = line[np.argsort(x0[line, 0])]
    line = line[np.abs(x0[line, 0]) <= 0.5 * p.window]
    out = {
        "label": label, "material": "elastic-plastic" if hasattr(material, "hardening") else "elastic",
        "peak_force": float(first), "unloaded_force": float(low), "preloaded": bool(unload),
        "series": {k: v.tolist() for k, v in r.items()},
        "phase_end_index": marks,
        "contact_area_peak": float(r["contact_area"][marks["hold"]]),
        "contact_area_unloaded": float(r["contact_area"][marks["hold2"]]),
        "contact_area_sheared": float(r["contact_area"][marks["shear"]]),
        "approach_peak": float(r["approach"][marks["hold"]]),
        "approach_unloaded": float(r["approach"][marks["hold2"]]),
        "force_peak": float(r["force"][marks["hold"]]), "force_unloaded": float(r["force"][marks["hold2"]]),
        "sliding_force": q_slide, "sliding_normal_force": n_slide, "effective_mu": q_slide / n_slide, "tangential_stiffness_initial": k_init,
        "shear_displacement_end": d_end,
        "residual_indentation": float(max(0.0, -uz.min())),
        "contact_beyond_window": out_of_window,
        "residual_profile_x": x0[line, 0].tolist(), "residual_profile_uz": u[line, 2].tolist(),
        # loaded phases only (after the release the internal energy tends to 0)
        "max_kinetic_to_internal_quasistatic": float(np.max(r["kinetic_to_internal"][marks["approach"] + 1:
                                                                                     marks["shear"] + 1])),
        "wave_transit_T": T, "wall_s": time.perf_counter() - t0, "solver": solver.report(),
        "energies": {k: float(v) for k, v in vars(solver.energies).items()},
    }
    states = solver.material_states()
    if states and hasattr(states[0][1], "alpha"):
        alpha = states[0][1].alpha
        out |= {"max_plastic_strain": float(alpha.max()), "yielded_cells": int(np.count_nonzero(alpha > 0)),
                "plastic_dissipation": float(solver.energies.plastic)}
    return out


def _static_stiffness(curve: dict, mu: float, low: float) -> float:
    """Secant tangential stiffness of a static shear curve to 10 % of mu F* (its first level)."""
    d, q = np.asarray(curve["displacement"]), np.asarray(curve["force"])
    hit = np.flatnonzero(q >= 0.1 * mu * low * (1 - 1e-9))
    return float((q[hit[0]] - q[0]) / (d[hit[0]] - d[0])) if hit.size and d[hit[0]] > d[0] else math.nan


def history_study(p, fe: dict, forces, peaks, lows, yield_stress: float, h_patch: float,
                  progress: bool = False) -> tuple[list, dict]:
    """The three runs per level (module docstring) and their comparison with the static elastic
    solution ``fe`` of ``rough_contact`` at ``forces`` (which hold ``peaks`` and ``lows``).

    Returns ``(series, scalars)``: one entry per peak force with the runs (``elastic``,
    ``plastic``, ``virgin``) and the static reference; the scalars per level."""
    from fem_grains.solver.materials import J2Plastic, LinearElastic

    forces = np.asarray(forces)

    def static_at(F):
        return int(np.argmin(np.abs(forces - F)))

    shear_static = {round(float(c["normal_force"]), 12): c for c in fe["shear"]}
    curve = history_hardening(yield_stress, p.plastic_modulus, p.hardening_strain)
    levels = []
    keys = ("elastic", "plastic", "virgin")
    sc = {f"history_{k}_{q}": [] for k in keys for q in ("effective_mu", "contact_area_unloaded",
                                                          "tangential_stiffness", "residual_indentation")}
    sc |= {"history_static_area_rel_diff_peak": [], "history_static_area_rel_diff_unloaded": [],
           "history_static_approach_rel_diff_peak": [], "history_static_tangential_stiffness": [],
           "history_contact_area_peak_plastic": [], "history_max_plastic_strain": [], "history_added_mass_fraction": [],
           "history_wall_s": [], "history_contact_beyond_window": []}
    for F, Fs in zip(peaks, lows):
        runs = {}
        for key, unload in (("elastic", True), ("plastic", True), ("virgin", False)):
            mat = (LinearElastic(p.E, p.nu, p.rho, name="voi") if key == "elastic"
                   else J2Plastic(p.E, p.nu, p.rho, curve, name="voi"))
            runs[key] = run_history_level(fe["x"], fe["cells"], p, mat, float(F), float(Fs), unload,
                                          f"history {key} {F:g}->{Fs:g} N", h_patch, progress)
            if progress:
                r = runs[key]
                print(f"rough_contact --history: {key} {F:g}->{Fs:g} N: area peak {r['contact_area_peak'] * 1e12:.0f} "
                      f"um^2, unloaded {r['contact_area_unloaded'] * 1e12:.0f} um^2, effective mu "
                      f"{r['effective_mu']:.3f}, {r['solver']['steps']} steps, {r['wall_s']:.0f} s", flush=True)
        i_hi, i_lo = static_at(F), static_at(Fs)
        st = shear_static.get(round(float(forces[i_lo]), 12))
        static = {"force": [float(forces[i_lo]), float(forces[i_hi])],
                  "contact_area": [float(fe["area"][i_lo]), float(fe["area"][i_hi])],
                  "approach": [float(fe["approach"][i_lo]), float(fe["approach"][i_hi])],
                  "tangential": st}
        e = runs["elastic"]
        sc["history_static_area_rel_diff_peak"].append(e["contact_area_peak"] / fe["area"][i_hi] - 1)
        sc["history_static_area_rel_diff_unloaded"].append(e["contact_area_unloaded"] / fe["area"][i_lo] - 1)
        sc["history_static_approach_rel_diff_peak"].append(e["approach_peak"] / fe["approach"][i_hi] - 1)
        sc["history_static_tangential_stiffness"].append(_static_stiffness(st, p.mu, Fs) if st else math.nan)
        for k in keys:
            sc[f"history_{k}_effective_mu"].append(runs[k]["effective_mu"])
            sc[f"history_{k}_contact_area_unloaded"].append(runs[k]["contact_area_unloaded"])
            sc[f"history_{k}_tangential_stiffness"].append(runs[k]["tangential_stiffness_initial"])
            sc[f"history_{k}_residual_indentation"].append(runs[k]["residual_indentation"])
        sc["history_contact_area_peak_plastic"].append(runs["plastic"]["contact_area_peak"])
        sc["history_max_plastic_strain"].append(runs["plastic"].get("max_plastic_strain", math.nan))
        sc["history_added_mass_fraction"].append(runs["plastic"]["solver"].get("added_mass_fraction", 0.0))
        sc["history_wall_s"].append(sum(r["wall_s"] for r in runs.values()))
        beyond = [k for k in keys if runs[k]["contact_beyond_window"]]
        sc["history_contact_beyond_window"].append(", ".join(beyond) or None)
        if beyond:
            import warnings

            warnings.warn(f"rough_contact --history: at {F:g} N the contact of the {', '.join(beyond)} run(s) reaches "
                          f"beyond the {p.window * 1e6:.0f} um window (there the cap is smooth and coarse); use a "
                          "larger --window or smaller --forces", stacklevel=2)
        levels.append({"peak_force": float(F), "unloaded_force": float(Fs), "runs": runs, "static": static})
    sc |= {"history_yield_stress": yield_stress,
           "history_hardening": {"eps_p": curve.eps_p.tolist(), "sigma_y": curve.sigma_y.tolist()},
           "history_method": ("explicit central differences (quasi-static: phases of "
                              + ", ".join(f"{k} {v:g} T" for k, v in PHASES.items())
                              + ", T = 2 depth / c_d), servo platen with Coulomb friction (penalty), clamped base, "
                              f"selective mass scaling to {p.mass_scaling:g} x the unscaled step"),
           "history_contact_area_definition": ("projected reference tributary area of the platen's candidate nodes "
                                               "with a closed penalty spring (gap < 0)")}
    from fem_grains.validation.framework import finite_or_none

    sc = {k: (finite_or_none(v) if isinstance(v, list) and k != "history_contact_beyond_window" else v)
          for k, v in sc.items()}
    return levels, sc


#: Line style of each run in the history chart.
_STYLE = {"elastic": ("-", "elastic, pre-loaded path"), "plastic": ("--", "elastic-plastic, pre-loaded (history)"),
          "virgin": (":", "elastic-plastic, virgin (loaded to F* only)")}


def plot_history(record: dict, path):
    """Four panels (cf. Figs. 6-8, 6-9): normal force against approach, contact area against
    normal force over the history, tangential force against displacement in the shear (with the
    static elastic solve and Eq. 4-3), residual surface displacement along y = 0 after release."""
    from pathlib import Path

    from fem_grains import theory
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    pr = record["params"]
    e_star = pr["E"] / (1 - pr["nu"] ** 2)
    fig, axs = plt.subplots(2, 2, figsize=(11.5, 8.6))
    (a_f, a_a), (a_t, a_r) = axs
    for k, lev in enumerate(record["series"]["history"]):
        col = f"C{k}"
        tag = f"{lev['peak_force']:g}->{lev['unloaded_force']:g} N"
        for key, run in lev["runs"].items():
            ls, what = _STYLE[key]
            s = run["series"]
            i0, i1 = run["phase_end_index"]["hold2"], run["phase_end_index"]["shear"]
            lab = what if k == 0 else None
            a_f.plot(np.asarray(s["approach"]) * 1e6, s["force"], ls, color=col, lw=1.1, label=lab)
            a_a.plot(s["force"][: i0 + 1], np.asarray(s["contact_area"][: i0 + 1]) * 1e12, ls, color=col, lw=1.1,
                     label=lab)
            a_t.plot(np.asarray(s["tangential_displacement"][i0: i1 + 1]) * 1e6, s["tangential_force"][i0: i1 + 1],
                     ls, color=col, lw=1.2, label=f"{tag}: {key}")
            a_r.plot(np.asarray(run["residual_profile_x"]) * 1e6, np.asarray(run["residual_profile_uz"]) * 1e6, ls,
                     color=col, lw=1.0, label=f"{tag} {key}" if key != "elastic" else None)
        st = lev["static"]
        a_f.plot(np.asarray(st["approach"]) * 1e6, st["force"], "s", color=col, ms=6, mfc="none",
                 label="static elastic (same mesh)" if k == 0 else None)
        a_a.plot(st["force"], np.asarray(st["contact_area"]) * 1e12, "s", color=col, ms=6, mfc="none",
                 label="static elastic (same mesh)" if k == 0 else None)
        if st.get("tangential"):
            c = st["tangential"]
            a_t.plot(np.asarray(c["displacement"]) * 1e6, c["force"], "s", color=col, ms=3, mfc="none",
                     label=f"{tag}: static elastic (uncoupled)")
        Fs = lev["unloaded_force"]
        a = (3 * Fs * pr["R"] / (4 * e_star)) ** (1 / 3)
        d = np.linspace(0, lev["runs"]["elastic"]["shear_displacement_end"], 100)
        a_t.plot(d * 1e6, theory.mindlin_deresiewicz_force(d, Fs, a * a / pr["R"], pr["mu"], pr["nu"]), "-",
                 color="0.6", lw=0.8, label="Mindlin-Deresiewicz Eq. 4-3" if k == 0 else None)
    sc = record["scalars"]
    a_f.set(xlabel="approach (um, platen from first touch, relative to the clamped base)", ylabel="normal force (N)",
            title="normal force over the history (load, unload, release)")
    a_a.set(xlabel="normal force (N)", ylabel="contact area (um^2)", title="contact area while loading and unloading")
    a_t.set(xlabel="tangential displacement of the platen (um, relative to the base)", ylabel="tangential force (N)",
            title=f"shear at the unloaded force F* (mu = {pr['mu']:g}; cf. Figs. 6-8, 6-9)")
    a_r.set(xlabel="x (um), y = 0", ylabel="residual u_z (um) after release",
            title=f"residual surface displacement (yield {sc['history_yield_stress'] / 1e6:g} MPa)")
    for ax in axs.ravel():
        ax.legend(fontsize=6.5)
        ax.grid(alpha=0.3)
    kind = "rough map" if pr.get("height_map") else "smooth cap"
    fig.suptitle(f"Loading history of a {kind} (explicit, quasi-static; squares: static elastic solve)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, Path(path))
