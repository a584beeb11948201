"""Validation case ``hertz_plastic``: elastic-plastic spheres between rigid platens (ch. 3.3.3, Fig. 3-8).

The sphere octant of the ``hertz`` case (:func:`fem_grains.validation.hertz.build_sphere_octant`)
is loaded by a frictionless rigid platen to the approach ``delta_max`` per contact. The case
has three parts:

1. **Yield-stress sweep (Fig. 3-8).** J2 spheres with the ch. 3.3.1 grain constants (E = 100 GPa,
   nu = 0.15) and initial yield stresses 10, 20, 30 and 40 MPa. The thesis's grains yield at
   10 MPa and harden linearly to 110 MPa at a plastic strain of 0.05 (plastic modulus 2 GPa),
   then flow perfectly plastically. The thesis does not give the hardening of the 20 to 40 MPa
   grains. By default (``sweep_hardening = "same_modulus"``) each sweep grain keeps the thesis
   curve's shape: the same 2 GPa plastic modulus over the same 0.05 plastic strain, i.e. yield Y
   hardening to Y + 100 MPa at 0.05, so that only the initial yield differs.
   ``"same_ceiling"`` keeps the 110 MPa ceiling and the 2 GPa modulus instead (Y to 110 MPa at
   (110 MPa - Y) / 2 GPa). Expected trend (thesis): a lower yield stress gives a softer
   response; at a given force it needs a larger approach and dissipates more plastic energy.
2. **Theory anchor.** An elastic-perfectly plastic sphere (ch. 4/5: E = 63 GPa, nu = 0.22,
   yield 100 MPa), compared over ``[delta_min, delta_max]`` with the FE-fitted sphere-on-flat
   model of R. L. Jackson and I. Green, "A finite element study of elasto-plastic hemispherical
   contact against a rigid flat", J. Tribol. 127 (2005) 343-354
   (:func:`fem_grains.theory.jackson_green_force`). The limit is 15 %. Thornton's (1997)
   truncated-Hertz law (:func:`fem_grains.theory.thornton_plastic_force`, with
   ``R_eff = R`` and ``E* = E/(1 - nu^2)``, its sphere-on-rigid-flat form) and Hertz (Eq. 4-2)
   are drawn for reference.
3. **First yield below the surface.** Hertz theory puts the largest von Mises stress on the axis
   at depth ``z/a = hertz_max_subsurface_stress(nu)`` (0.454 at nu = 0.22; 0.48 at nu = 0.3).
   For the 100 MPa sphere first yield comes at an approach of 14 nm (a = 4 um), which no
   practical mesh resolves. The depth ratio z/a does not depend on the yield stress, so the check
   uses an elastic-perfectly plastic sphere whose yield stress is chosen so that, by theory, it
   first yields when a = ``first_yield_a_over_h`` contact elements. The run records the cells
   with alpha > 0 at the first record where any cell has yielded, and their depth below the
   platen over the Hertz a at that approach.

Energies (Eqs. 3-6, 3-7; :mod:`fem_grains.analysis.energy`) are reported per contact: the
octant's energies times 4, the two symmetry planes through the loading axis.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.contact_common import H_CONTACT_HELP, MR_HELP, REFINE_RADIUS_HELP, SphereParams
from fem_grains.validation.framework import (Case, make_record, param, params_record, pyplot, save_with_energies,
                                             validate_fields)

#: Ch. 3.3.1 thesis grain: yield 10 MPa, 110 MPa at 0.05 plastic strain (plastic modulus 2 GPa).
THESIS_HARDENING_RISE = 100e6
THESIS_HARDENING_STRAIN = 0.05


@dataclass
class HertzPlasticParams(SphereParams):
    """Inputs of the ``hertz_plastic`` case (SI units).

    Attributes
    ----------
    E, nu, rho, R
        Anchor and first-yield sphere (Table 4-1): Young's modulus (Pa), Poisson's ratio, density
        (kg/m^3), radius (m).
    sweep_E, sweep_nu
        Elastic constants of the yield-stress sweep (ch. 3.3.1 grains: 100 GPa, 0.15).
    yield_stresses
        Initial yield stresses of the sweep (Pa); Fig. 3-8: 10, 20, 30, 40 MPa.
    sweep_hardening
        ``"same_modulus"`` (Y to Y + 100 MPa at 0.05) or ``"same_ceiling"`` (Y to 110 MPa with a
        2 GPa plastic modulus); see the module docstring.
    anchor_yield
        Yield stress of the elastic-perfectly plastic anchor sphere (Pa); ch. 5: 100 MPa.
    mr, h_contact
        Meshing ratio MR = s/2R (Eq. 4-1) and element size at the contact (m).
    refine_radius
        Radius of the refined zone around the pole (m); default 1.3 sqrt(2.5 R delta_max),
        enough for the plastic contact radius (about sqrt(2.4 R delta) for the anchor).
    delta_max, delta_min
        Largest approach per contact (m); smallest approach of the anchor comparison (m).
    penalty_scale
        Platen penalty scale s (k_i = s E A_i^2 / V_i).
    load_periods
        Loading time in units of the dilatational transit time 2R/c_d.
    n_records
        History records per run.
    n_grid
        Points of the common approach grid of the ``series``.
    first_yield_a_over_h
        Contact radius at theoretical first yield in contact elements (the first-yield run).
    tolerance
        Largest relative force difference against Jackson-Green accepted (0.15).
    """

    sweep_E: float = param(100e9, "Young's modulus of the sweep (ch. 3.3.1: 100 GPa)", unit="pressure",
                           check="positive")
    sweep_nu: float = param(0.15, "Poisson's ratio of the sweep (ch. 3.3.1: 0.15)", check=(-1.0, 0.5))
    yield_stresses: tuple[float, ...] = param((10e6, 20e6, 30e6, 40e6), "initial yield stresses of the sweep (Pa or "
                                              "'10MPa'; default 10 20 30 40 MPa)", unit="pressure", check="positive")
    sweep_hardening: str = param("same_modulus", "hardening of the sweep grains (see the description)",
                                 choices=("same_modulus", "same_ceiling"))
    anchor_yield: float = param(100e6, "yield stress of the perfectly plastic anchor", unit="pressure",
                                check="positive")
    mr: float = param(0.09, MR_HELP, check=(0.0, 1.0))
    h_contact: float = param(10e-6, H_CONTACT_HELP, unit="length", check="positive")
    refine_radius: float | None = param(None, REFINE_RADIUS_HELP, unit="length", check="positive")
    delta_max: float = param(10e-6, "largest approach per contact", unit="length", check="positive")
    delta_min: float = param(2e-6, "smallest approach of the anchor comparison", unit="length", check="positive")
    penalty_scale: float = param(4.0, "platen penalty scale s", check="positive")
    load_periods: float = param(24.0, "loading time in transit times 2R/c_d", check="positive")
    n_records: int = param(120, "history records per run")
    n_grid: int = 41
    first_yield_a_over_h: float = param(8.0, "contact radius at first yield, in contact elements", check="positive")
    tolerance: float = param(0.15, check="positive")
    extra: dict = field(default_factory=dict)

    def validate(self) -> None:
        """Raise :class:`InputError` for out-of-range inputs (before any meshing)."""
        validate_fields(self, "hertz_plastic")
        if not (self.delta_max < 0.2 * self.R):
            raise InputError(f"hertz_plastic: delta_max must be below 0.2 R = {0.2 * self.R:.3g} m, got {self.delta_max}")
        if not (self.delta_min < self.delta_max):
            raise InputError(f"hertz_plastic: delta_min must be below delta_max, got {self.delta_min}")
        if not (self.h_contact < 0.5 * self.R):
            raise InputError(f"hertz_plastic: h_contact must be below R/2, got {self.h_contact}")
        ys = np.asarray(self.yield_stresses, dtype=float)
        if ys.ndim != 1 or ys.size == 0:
            raise InputError(f"hertz_plastic: yield_stresses must be a non-empty list of positive stresses, got {self.yield_stresses!r}")
        if len(set(np.round(ys / 1e6, 6))) != ys.size:
            raise InputError(f"hertz_plastic: yield_stresses must differ (in MPa), got {self.yield_stresses!r}")
        if self.sweep_hardening == "same_ceiling" and np.any(ys >= 10e6 + THESIS_HARDENING_RISE):
            raise InputError("hertz_plastic: 'same_ceiling' hardening needs yield stresses below 110 MPa, got "
                             f"{self.yield_stresses!r}")
        if self.refine_radius is not None and not (self.refine_radius < self.R):
            raise InputError(f"hertz_plastic: refine_radius must be in (0, R), got {self.refine_radius}")
        if self.n_records < 10 or self.n_grid < 2:
            raise InputError("hertz_plastic: n_records must be >= 10 and n_grid >= 2")
        a_fy = self.first_yield_a_over_h * self.h_contact
        if not (a_fy ** 2 / self.R < self.delta_max):
            raise InputError(
                f"hertz_plastic: first_yield_a_over_h x h_contact = {a_fy:.3g} m gives a first-yield approach "
                f"a^2/R = {a_fy ** 2 / self.R:.3g} m beyond delta_max; lower first_yield_a_over_h")


def sweep_hardening_curve(sigma_y0: float, kind: str = "same_modulus") -> tuple[list[float], list[float]]:
    """Hardening table ``(eps_p, sigma_y)`` of a sweep grain with initial yield ``sigma_y0`` (Pa).

    ``"same_modulus"``: the ch. 3.3.1 curve shifted, Y to Y + 100 MPa at 0.05 (plastic modulus
    2 GPa), perfectly plastic beyond. ``"same_ceiling"``: Y to 110 MPa with the same 2 GPa
    modulus, i.e. at ``(110 MPa - Y) / 2 GPa``. At Y = 10 MPa both are the thesis's grain.
    """
    h = THESIS_HARDENING_RISE / THESIS_HARDENING_STRAIN  # 2 GPa
    if kind == "same_modulus":
        return [0.0, THESIS_HARDENING_STRAIN], [sigma_y0, sigma_y0 + THESIS_HARDENING_RISE]
    if kind == "same_ceiling":
        top = 10e6 + THESIS_HARDENING_RISE
        if sigma_y0 >= top:
            raise InputError(f"same_ceiling hardening needs a yield stress below 110 MPa, got {sigma_y0!r} Pa")
        return [0.0, (top - sigma_y0) / h], [sigma_y0, top]
    raise InputError(f"unknown sweep hardening {kind!r} (use 'same_modulus' or 'same_ceiling')")


def first_yield_stress(a_over_h: float, h: float, R: float, E: float, nu: float) -> float:
    """Yield stress (Pa) at which a Hertz contact first yields when ``a = a_over_h * h``.

    ``p0 = 2 E* a / (pi R)`` (Eq. 4-2 with ``a^2 = R delta``), ``sigma_y = p0 max(sigma_vm/p0)``.
    """
    from fem_grains import theory

    e_star = float(theory.effective_modulus(E, nu))
    a = a_over_h * h
    p0 = 2.0 * e_star * a / (math.pi * R)
    return float(p0 * theory.hertz_max_subsurface_stress(nu)["von_mises_over_p0"])


def pole_node(model) -> int:
    """Local index of the owned node nearest the pole (0, 0, R_max), or -1 if another rank has it."""
    x0 = model.x0.reshape(-1, 3)[: model.n_owned]
    if len(x0) == 0:
        d_loc = np.inf
    else:
        top = float(x0[:, 2].max())
        d = np.hypot(np.hypot(x0[:, 0], x0[:, 1]), x0[:, 2] - top)
        d_loc = float(d.min())
    d_min = model.comm.allreduce(d_loc, op=MPI.MIN)
    # ties: the lowest rank holding the minimum
    mine = model.comm.rank if d_loc == d_min else model.comm.size
    owner = model.comm.allreduce(mine, op=MPI.MIN)
    return int(np.argmin(d)) if model.comm.rank == owner and len(x0) else -1


@dataclass
class SphereRun:
    """One explicit run of the sphere octant: its solver, history and per-contact factor."""

    solver: object
    history: object
    factor: float
    t_load: float
    wall_s: float
    extra: dict = field(default_factory=dict)


def run_sphere(
    mbm,
    material,
    motion,
    t_end: float,
    travel: float,
    R: float,
    penalty_scale: float,
    n_records: int,
    comm: MPI.Comm,
    on_record=None,
    progress: bool = True,
    label: str = "sphere",
    out_dir: str | Path | None = None,
    solver_hook=None,
    check_every: int = 10,
) -> SphereRun:
    """Run the sphere octant ``mbm`` with one material and a top-platen motion to ``t_end``.

    Parameters
    ----------
    mbm
        Mesh from :func:`~fem_grains.validation.hertz.build_sphere_octant`.
    material
        ``LinearElastic`` or ``J2Plastic``.
    motion
        Platen displacement (3,) in m as a function of t (s).
    t_end
        End time (s).
    travel
        Largest platen travel (m), for the contact candidates.
    R
        Sphere radius (m): the platen starts at z = R.
    solver_hook
        Optional ``f(solver)`` called after ``prepare`` and before the run, or, if it returns
        a callable ``g(solver) -> History``, ``g`` runs instead of the single ``run`` call
        (used to run in phases).
    check_every
        Steps between the solver's energy and stability checks.
    """
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidPlane

    t0 = time.perf_counter()
    model = build_model(mbm, {int(mbm.body_ids[0]): material})
    top = RigidPlane("top", (0.0, 0.0, R), (0.0, 0.0, -1.0), motion=motion, penalty_scale=penalty_scale)
    solver = ExplicitSolver(model, [top], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings(check_every=check_every), travel=travel)
    solver.prepare()
    phased = solver_hook(solver) if solver_hook is not None else None
    if callable(phased):
        hist = phased(solver)
    else:
        hist = solver.run(t_end, n_records=n_records, on_record=on_record, out_dir=out_dir,
                          progress=progress, label=label)
    return SphereRun(solver, hist, top.force_factor, t_end, time.perf_counter() - t0)


def sphere_mesh(p: HertzPlasticParams, comm: MPI.Comm):
    from fem_grains.validation.hertz import HertzParams, build_sphere_octant

    r_ref = p.refine_radius if p.refine_radius is not None else 1.3 * math.sqrt(2.5 * p.R * p.delta_max)
    # build_sphere_octant refines a disc of radius 1.3 sqrt(R delta_max): pass the delta that
    # gives the wanted radius (the plastic contact is wider than the Hertz one)
    hp = HertzParams(E=p.E, nu=p.nu, rho=p.rho, R=p.R, mr=p.mr, refine=True, h_contact=p.h_contact,
                     delta_max=min((r_ref / 1.3) ** 2 / p.R, 0.19 * p.R), delta_min=min(p.delta_min, 1e-9))
    return build_sphere_octant(hp, comm)


def _mpa(y: float) -> str:
    v = y / 1e6
    return f"{v:g}"


def _loading_branch(run: SphereRun) -> tuple[np.ndarray, np.ndarray, dict]:
    from fem_grains.analysis.energy import energy_series

    h = run.history
    d = h.array("top_disp")
    f = h.array("top_force")
    e = energy_series(h, run.factor)
    return d, f, e


def _on_grid(d: np.ndarray, y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Interpolate y(d) (d increasing while loading) onto the grid; NaN beyond the data."""
    order = np.argsort(d, kind="stable")
    d, y = d[order], y[order]
    out = np.interp(grid, np.concatenate([[0.0], d]), np.concatenate([[0.0], y]))
    out[grid > d.max() * (1 + 1e-9)] = np.nan
    return out


def run_hertz_plastic(p: HertzPlasticParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir: str | Path | None = None,
                      progress: bool = True) -> dict:
    """Run the sweep, the anchor and the first-yield check; return the validation record.

    Returns
    -------
    dict
        The record (:func:`~fem_grains.validation.framework.make_record`) with ``energies``:
        ``series`` holds ``delta`` (m, common grid), ``force_<Y>MPa`` (N) per sweep
        yield stress and for the anchor, ``plastic_dissipation_<Y>MPa`` (J per contact),
        ``force_jackson_green``, ``force_thornton``, ``force_hertz_anchor`` and
        ``force_hertz_sweep``; ``max_rel_error`` is the largest relative difference of the
        anchor against Jackson-Green over ``[delta_min, delta_max]``; ``energies`` holds the
        per-contact energy histories of every run (for :func:`plot`).
    """
    from fem_grains import theory
    from fem_grains.analysis.energy import energy_summary
    from fem_grains.solver.materials.hardening import elastic_perfectly_plastic
    from fem_grains.solver.materials import J2Plastic
    from fem_grains.solver.boundaries import smooth_ramp

    p.validate()
    t0 = time.perf_counter()
    mbm = sphere_mesh(p, comm)
    t_mesh = time.perf_counter() - t0
    down = (0.0, 0.0, -1.0)
    grid = np.linspace(0.0, p.delta_max, p.n_grid)
    series: dict[str, list] = {"delta": grid.tolist()}
    scalars: dict[str, float] = {"setup_s": t_mesh}
    energies: dict[str, dict] = {}
    residuals: list[float] = []
    solver_report = {}

    def transit(mat) -> float:
        return p.load_periods * 2.0 * p.R / mat.wave_speed

    # 1. the Fig. 3-8 sweep (ch. 3.3.1 grain constants)
    sweep = sorted(float(y) for y in p.yield_stresses)
    for y in sweep:
        key = f"{_mpa(y)}MPa"
        mat = J2Plastic(p.sweep_E, p.sweep_nu, p.rho, sweep_hardening_curve(y, p.sweep_hardening), name=f"sphere_{key}")
        t_load = transit(mat)
        run = run_sphere(mbm, mat, smooth_ramp(down, p.delta_max, t_load), t_load, p.delta_max, p.R,
                         p.penalty_scale, p.n_records, comm, progress=progress, label=f"hertz_plastic {key}",
                         out_dir=out_dir)
        d, f, e = _loading_branch(run)
        series[f"force_{key}"] = _on_grid(d, f, grid).tolist()
        series[f"plastic_dissipation_{key}"] = _on_grid(d, e["plastic"], grid).tolist()
        summ = energy_summary(run.history, run.factor)
        energies[key] = {k: list(v) for k, v in run.history.columns.items()}
        residuals.append(summ["energy_balance_residual"])
        scalars[f"energy_balance_residual_{key}"] = summ["energy_balance_residual"]
        scalars[f"plastic_dissipation_{key}"] = summ["plastic_dissipation"]
        scalars[f"external_work_{key}"] = summ["external_work"]
        scalars[f"plastic_index_{key}"] = summ["plastic_index"]
        scalars[f"max_kinetic_to_internal_{key}"] = summ["max_kinetic_to_internal"]
        scalars[f"peak_force_{key}"] = float(f[-1])
        scalars[f"wall_s_{key}"] = run.wall_s
        energies[key]["_curve"] = {"delta": d.tolist(), "force": f.tolist(), "plastic": e["plastic"].tolist()}
        solver_report = run.solver.report()
    # plastic dissipation at a common force: the smallest peak force of the sweep
    f_common = min(scalars[f"peak_force_{_mpa(y)}MPa"] for y in sweep)
    scalars["common_force"] = f_common
    for y in sweep:
        key = f"{_mpa(y)}MPa"
        c = energies[key]["_curve"]
        d, f, wp = (np.asarray(c[k]) for k in ("delta", "force", "plastic"))
        i = int(np.argmax(f >= f_common * (1 - 1e-12)))
        # interpolate between the records around the first crossing of f_common
        if i > 0 and f[i] > f[i - 1]:
            w = (f_common - f[i - 1]) / (f[i] - f[i - 1])
            scalars[f"delta_at_common_force_{key}"] = float(d[i - 1] + w * (d[i] - d[i - 1]))
            scalars[f"plastic_dissipation_at_common_force_{key}"] = float(wp[i - 1] + w * (wp[i] - wp[i - 1]))
        else:
            scalars[f"delta_at_common_force_{key}"] = float(d[i])
            scalars[f"plastic_dissipation_at_common_force_{key}"] = float(wp[i])
    e_sweep = float(theory.effective_modulus(p.sweep_E, p.sweep_nu))
    series["force_hertz_sweep"] = theory.hertz_force(grid, p.R, p.sweep_E, p.sweep_nu).tolist()  # Eq. 4-2

    # 2. the elastic-perfectly plastic anchor against Jackson-Green (2005)
    key = f"{_mpa(p.anchor_yield)}MPa_epp"
    mat = J2Plastic(p.E, p.nu, p.rho, elastic_perfectly_plastic(p.anchor_yield), name="sphere_anchor")
    t_load = transit(mat)
    run = run_sphere(mbm, mat, smooth_ramp(down, p.delta_max, t_load), t_load, p.delta_max, p.R,
                     p.penalty_scale, p.n_records, comm, progress=progress, label=f"hertz_plastic {key}",
                     out_dir=out_dir)
    d, f, e = _loading_branch(run)
    f_grid = _on_grid(d, f, grid)
    series[f"force_{key}"] = f_grid.tolist()
    series[f"plastic_dissipation_{key}"] = _on_grid(d, e["plastic"], grid).tolist()
    e_star = float(theory.effective_modulus(p.E, p.nu))
    f_jg = theory.jackson_green_force(grid, p.R, p.E, p.nu, p.anchor_yield)
    p_y = float(theory.hertz_first_yield_pressure(p.anchor_yield, p.nu))
    # Thornton (1997) for a sphere on a rigid flat: R_eff = R, E* = E / (1 - nu^2)
    f_th = theory.thornton_plastic_force(grid, p.R, e_star, p_y)
    series["force_jackson_green"] = f_jg.tolist()
    series["force_thornton"] = f_th.tolist()
    series["force_hertz_anchor"] = theory.hertz_force(grid, p.R, p.E, p.nu).tolist()  # Eq. 4-2
    # the FE curve at its own records (no interpolation error) against the model
    rng = (d >= p.delta_min * (1 - 1e-9)) & (d <= p.delta_max * (1 + 1e-9))
    jg_rec = theory.jackson_green_force(d[rng], p.R, p.E, p.nu, p.anchor_yield)
    rel_jg = f[rng] / jg_rec - 1.0
    rel_th = f[rng] / theory.thornton_plastic_force(d[rng], p.R, e_star, p_y) - 1.0
    # Jackson-Green fitted their model for w = delta/delta_c up to about 110; the range above
    # (delta_min, delta_max) is beyond it, so report the FE against the model inside it too,
    # where the FE contact (a > 4 elements) is resolved
    d_c = float(theory.hertz_first_yield_approach(p.anchor_yield, p.R, p.E, p.nu))
    fit = (d <= 110.0 * d_c) & (np.sqrt(2.4 * p.R * np.maximum(d, 0.0)) >= 4.0 * p.h_contact)
    rel_fit = (f[fit] / theory.jackson_green_force(d[fit], p.R, p.E, p.nu, p.anchor_yield) - 1.0) if np.any(fit) else np.zeros(0)
    summ = energy_summary(run.history, run.factor)
    energies[key] = {k: list(v) for k, v in run.history.columns.items()}
    residuals.append(summ["energy_balance_residual"])
    scalars.update({
        "anchor_max_rel_error_vs_jackson_green_in_fit_range": float(np.max(np.abs(rel_fit))) if rel_fit.size else None,
        "anchor_fit_range_delta_min": float(d[fit].min()) if rel_fit.size else None,
        "anchor_fit_range_delta_max": float(d[fit].max()) if rel_fit.size else None,
        "anchor_max_rel_error_vs_jackson_green": float(np.max(np.abs(rel_jg))),
        "anchor_rel_error_vs_jackson_green_at_delta_max": float(rel_jg[-1]),
        "anchor_max_rel_error_vs_thornton": float(np.max(np.abs(rel_th))),
        "anchor_force_at_delta_max": float(f[-1]),
        "jackson_green_force_at_delta_max": float(f_jg[-1]),
        "thornton_force_at_delta_max": float(f_th[-1]),
        "hertz_force_at_delta_max": float(theory.hertz_force(p.delta_max, p.R, p.E, p.nu)),
        "anchor_critical_interference_over_delta_max": float(theory.hertz_first_yield_approach(p.anchor_yield, p.R, p.E, p.nu) / p.delta_max),
        f"energy_balance_residual_{key}": summ["energy_balance_residual"],
        f"plastic_dissipation_{key}": summ["plastic_dissipation"],
        f"external_work_{key}": summ["external_work"],
        f"plastic_index_{key}": summ["plastic_index"],
        f"wall_s_{key}": run.wall_s,
    })

    # 3. first yield below the surface
    fy = first_yield(p, mbm, comm, progress=progress, out_dir=out_dir)
    residuals.append(fy.pop("energy_balance_residual"))
    scalars.update(fy)

    scalars["energy_balance_residual"] = float(max(residuals))
    thesis_key = f"{_mpa(sweep[0])}MPa"
    scalars["plastic_dissipation"] = scalars[f"plastic_dissipation_{thesis_key}"]
    scalars["friction_dissipation"] = 0.0  # frictionless platens
    for ek in energies.values():
        ek.pop("_curve", None)
    return make_record(
        "hertz_plastic", params_record(p, yield_stresses=sweep, effective_modulus_sweep=e_sweep, effective_modulus=e_star,
                                       energy_unit="J per contact (octant x 4)"),
        scalars["anchor_max_rel_error_vs_jackson_green"], time.perf_counter() - t0, series, scalars,
        energies=energies, solver=solver_report)


def first_yield(p: HertzPlasticParams, mbm, comm: MPI.Comm, progress: bool = True,
                out_dir: str | Path | None = None, zone_cells: int = 8) -> dict:
    """Locate the first yielded quadrature points of an elastic-perfectly plastic sphere.

    The yield stress is :func:`first_yield_stress` for ``a = first_yield_a_over_h * h_contact``;
    the platen advances smoothly to 1.3 times the theoretical first-yield approach over the
    usual loading time. At the first record where some cell has ``alpha > 0`` the cells that
    have yielded are taken, and their centroid depths below the platen (deformed positions) are
    divided by the Hertz ``a = sqrt(R delta)`` of that approach. The run goes on until at least
    ``zone_cells`` cells have yielded, and the alpha-weighted centroid depth of that early plastic
    zone is reported as well (less sensitive to where one cell's centroid happens to lie).

    Returns
    -------
    dict
        ``first_yield_depth_over_a`` (alpha-weighted mean over the first yielded cells),
        ``first_yield_depth_min_over_a``, ``first_yield_depth_max_over_a``,
        ``first_yield_radius_over_a`` (largest distance from the axis), ``first_yield_cells``,
        ``first_yield_depth_theory_over_a``, ``first_yield_approach`` and
        ``first_yield_approach_theory`` (m), ``first_yield_sigma_y`` (Pa),
        ``first_yield_h_over_a`` (element size over a at first yield),
        ``early_zone_depth_over_a``, ``early_zone_cells``, ``early_zone_approach`` (m),
        ``hertz_vm_within_3pct_depth_min_over_a`` and ``..._max_over_a`` (the depth range, over
        a, where the Hertz von Mises stress on the axis is within 3 % of its maximum),
        ``energy_balance_residual``.
    """
    from fem_grains import theory
    from fem_grains.analysis.energy import energy_summary
    from fem_grains.solver.materials.hardening import elastic_perfectly_plastic
    from fem_grains.solver.materials import J2Plastic
    from fem_grains.solver.boundaries import smooth_ramp

    sy = first_yield_stress(p.first_yield_a_over_h, p.h_contact, p.R, p.E, p.nu)
    d_y = float(theory.hertz_first_yield_approach(sy, p.R, p.E, p.nu))
    mat = J2Plastic(p.E, p.nu, p.rho, elastic_perfectly_plastic(sy), name="sphere_first_yield")
    t_load = p.load_periods * 2.0 * p.R / mat.wave_speed
    found: dict = {}

    def yielded(solver, rec) -> dict | None:
        (index, st), = solver.material_states()
        hit = np.flatnonzero(st.alpha > 0.0)
        if comm.allreduce(int(hit.size)) == 0:
            return None
        m = solver.model
        x = (m.x0 + solver.u.array).reshape(-1, 3)
        c = x[m.cells[index[hit]]].mean(axis=1)
        depth = (p.R - rec["top_disp"]) - c[:, 2]  # below the platen
        parts = comm.allgather((depth, np.hypot(c[:, 0], c[:, 1]), st.alpha[hit]))
        a = math.sqrt(p.R * rec["top_disp"])
        return {"depth": np.concatenate([q[0] for q in parts]) / a,
                "radius": np.concatenate([q[1] for q in parts]) / a,
                "w": np.concatenate([q[2] for q in parts]), "delta": rec["top_disp"], "a": a}

    def on_record(solver, rec):
        if "zone" in found:
            return
        y = yielded(solver, rec)
        if y is None:
            return
        found.setdefault("first", y)
        if y["depth"].size >= zone_cells:
            found["zone"] = y

    n_chunks = 40

    def phases(solver):
        # advance in chunks and stop once the early plastic zone is captured
        for k in range(1, n_chunks + 1):
            solver.run(t_load * k / n_chunks, n_records=max(2, p.n_records // 10), on_record=on_record,
                       out_dir=out_dir, progress=False)
            if "zone" in found:
                break
        return solver.history

    run = run_sphere(mbm, mat, smooth_ramp((0.0, 0.0, -1.0), 1.3 * d_y, t_load), t_load, 1.3 * d_y, p.R,
                     p.penalty_scale, p.n_records, comm, progress=progress, label="hertz_plastic first yield",
                     out_dir=out_dir, solver_hook=lambda solver: phases)
    theory_depth = float(theory.hertz_max_subsurface_stress(p.nu)["depth_over_a"])
    # the Hertz von Mises maximum on the axis is flat: the depths where it is within 3 % of its
    # peak (the scatter of one-point P1 stresses) all compete to yield first
    z = np.linspace(0.01, 2.0, 4000)
    vm = theory.hertz_axis_stresses(z, 1.0, 1.0, p.nu)["von_mises"]
    band = z[vm >= 0.97 * vm.max()]
    summ = energy_summary(run.history, run.factor)
    nan = float("nan")
    out = {"first_yield_depth_theory_over_a": theory_depth, "first_yield_approach_theory": d_y,
           "first_yield_sigma_y": sy, "energy_balance_residual": summ["energy_balance_residual"],
           "wall_s_first_yield": run.wall_s, "first_yield_depth_over_a": nan, "first_yield_depth_min_over_a": nan,
           "first_yield_depth_max_over_a": nan, "first_yield_radius_over_a": nan, "first_yield_cells": 0,
           "first_yield_approach": nan, "first_yield_h_over_a": nan, "early_zone_depth_over_a": nan,
           "early_zone_cells": 0, "early_zone_approach": nan,
           "hertz_vm_within_3pct_depth_min_over_a": float(band.min()),
           "hertz_vm_within_3pct_depth_max_over_a": float(band.max())}
    if "first" in found:
        f = found["first"]
        out.update(
            first_yield_depth_over_a=float(np.sum(f["w"] * f["depth"]) / np.sum(f["w"])),
            first_yield_depth_min_over_a=float(f["depth"].min()),
            first_yield_depth_max_over_a=float(f["depth"].max()),
            first_yield_radius_over_a=float(f["radius"].max()),
            first_yield_cells=int(f["depth"].size),
            first_yield_approach=float(f["delta"]),
            first_yield_h_over_a=p.h_contact / f["a"],
        )
    if "zone" in found:
        z = found["zone"]
        out.update(early_zone_depth_over_a=float(np.sum(z["w"] * z["depth"]) / np.sum(z["w"])),
                   early_zone_cells=int(z["depth"].size), early_zone_approach=float(z["delta"]))
    return out


def plot(record: dict, path: str | Path) -> Path:
    """Fig. 3-8 (force-approach per yield stress), the anchor against Jackson-Green, and energies.

    Also writes ``<stem>_energy.png`` next to ``path``: the energy chart of every run
    (:func:`fem_grains.analysis.energy.plot_energies`).
    """
    plt = pyplot()

    s, sc, pr = record["series"], record["scalars"], record["params"]
    d = np.asarray(s["delta"]) * 1e6

    def arr(k):
        return np.array([np.nan if v is None else v for v in s[k]], dtype=float)

    sweep = [f"{_mpa(y)}MPa" for y in pr["yield_stresses"]]

    def colors(i):
        return plt.cm.plasma(0.85 * i / max(len(sweep) - 1, 1))

    fig, axs = plt.subplots(1, 3, figsize=(16, 4.6))
    ax = axs[0]
    ax.plot(d, arr("force_hertz_sweep"), "k--", lw=1, label="elastic, Hertz Eq. 4-2")
    for i, k in enumerate(sweep):
        ax.plot(d, arr(f"force_{k}"), "-o", ms=2.5, color=colors(i),
                label=f"yield {k.replace('MPa', ' MPa')}")
    ax.set_ylim(0, 1.15 * np.nanmax([np.nanmax(arr(f"force_{k}")) for k in sweep]))
    ax.set_xlabel("approach per contact, delta (um)")
    ax.set_ylabel("normal force F_N (N)")
    ax.set_title(f"Fig. 3-8: E = {pr['sweep_E'] / 1e9:g} GPa, nu = {pr['sweep_nu']}, {pr['sweep_hardening']}")
    ax.legend(fontsize=8)
    ax = axs[1]
    ka = f"force_{_mpa(pr['anchor_yield'])}MPa_epp"
    ax.plot(d, arr("force_hertz_anchor"), "k--", lw=1, label="Hertz (elastic)")
    ax.plot(d, arr("force_jackson_green"), "b-", label="Jackson & Green 2005")
    ax.plot(d, arr("force_thornton"), "g:", label="Thornton 1997 (p_y = first-yield p0)")
    ax.plot(d, arr(ka), "ro", ms=3, label=f"uFE, perfectly plastic {pr['anchor_yield'] / 1e6:g} MPa")
    ax.set_ylim(0, 2.2 * np.nanmax(arr("force_jackson_green")))
    ax.axvline(pr["delta_min"] * 1e6, color="gray", lw=0.5)
    ax.set_xlabel("approach per contact, delta (um)")
    ax.set_ylabel("normal force F_N (N)")
    ax.set_title(f"anchor: max |uFE/JG - 1| = {100 * sc['anchor_max_rel_error_vs_jackson_green']:.1f} % "
                 f"(limit {100 * pr['tolerance']:.0f} %)")
    ax.legend(fontsize=8)
    ax = axs[2]
    en = record.get("energies", {})
    for i, k in enumerate(sweep):
        if k in en:
            ff, wp = np.asarray(en[k]["top_force"]), 4.0 * np.asarray(en[k]["plastic"])
            ax.plot(ff, 1e6 * wp, "-", color=colors(i), label=f"yield {k.replace('MPa', ' MPa')}")
    if "common_force" in sc:
        ax.axvline(sc["common_force"], color="gray", lw=0.6, ls=":", label="common force")
    ax.set_xlabel("normal force F_N (N)")
    ax.set_ylabel("plastic dissipation per contact (uJ)")
    ax.set_title(f"sweep: W_p at equal force; first yield at {sc['first_yield_depth_over_a']:.3f} a "
                 f"(Hertz {sc['first_yield_depth_theory_over_a']:.3f} a)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_with_energies(fig, path, record, "hertz_plastic: energies per contact (uFE octant x 4)", scale=4.0,
                              dpi=120)


def summary_line(record: dict) -> str:
    """One line with the headline numbers of a record."""
    sc, pr = record["scalars"], record["params"]
    sweep = [f"{_mpa(y)}MPa" for y in pr["yield_stresses"]]
    forces = ", ".join(f"{k} {sc[f'peak_force_{k}']:.1f} N" for k in sweep)
    return (f"hertz_plastic: forces at {pr['delta_max'] * 1e6:g} um: {forces}; anchor "
            f"{sc['anchor_force_at_delta_max']:.1f} N vs Jackson-Green {sc['jackson_green_force_at_delta_max']:.1f} N "
            f"(max error {100 * record['max_rel_error']:.1f} %); first yield at {sc['first_yield_depth_over_a']:.3f} a "
            f"(Hertz {sc['first_yield_depth_theory_over_a']:.3f} a); energy balance residual "
            f"{100 * sc['energy_balance_residual']:.2f} %; wall {record['wall_s']:.0f} s")


CASE = Case(
    "hertz_plastic", HertzPlasticParams, run_hertz_plastic,
    options=("E", "nu", "rho", "R", "sweep_E", "sweep_nu", "yield_stresses", "sweep_hardening", "anchor_yield", "mr",
             "h_contact", "refine_radius", "delta_max", "delta_min", "penalty_scale", "load_periods", "n_records",
             "first_yield_a_over_h"),
    plot=plot, summary=summary_line,
    help="elastic-plastic spheres: yield sweep (Fig. 3-8), Jackson-Green, first yield",
    description=__doc__, raw_description=True)
