"""Validation case ``hertz_cycle``: a load-unload cycle of a sphere on a rigid flat (ch. 4.3.3, Fig. 4-10).

The sphere octant of the ``hertz`` case is pressed by a frictionless rigid platen to the
approach ``delta_max`` per contact, unloaded at the same rate until the platen has moved back
``retract`` beyond its start (so the sphere is free), and left to rest while a light
mass-proportional damping removes the elastic waves. The damping work is part of the energy
balance. The cycle is run twice, once for an elastic-plastic sphere and once for an elastic one
(Table 4-1 constants, yield 100 MPa elastic-perfectly plastic by default as in ch. 4.3.3 and ch. 5).

Energy split of the contact (Fig. 4-10, after Amini et al. 2015), per contact (octant x 4):

* ``E_total`` = int F d(delta) while loading: the work done on the contact up to the peak;
* ``E_e`` = the work given back to the platen while unloading (the elastic, recovered part);
* ``E_p`` = ``E_total - E_e``, the area of the force-approach loop (the part not recovered),
  compared with the solver's plastic dissipation ``W_p`` (int w_plastic dV). The two differ by
  the elastic energy locked in the residual stresses, the kinetic energy left at separation and
  the damping work.

The plastic dissipated-energy index is ``E_p / (E_e + E_p)`` (ch. 4.3.3).

**Residual indentation.** After the rest, the permanent approach is ``delta_r = -u_z`` of the
pole node (the node on the loading axis at the contact). The z = 0 symmetry plane holds the
sphere, so ``u_z`` of the pole is the compression of the half sphere. It should be positive for
the plastic sphere and, for the elastic one, below 1e-3 of the peak approach. The approach at
which the unloading force first vanishes, ``delta_separation``, is reported as well.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError, check_positive
from fem_grains.validation.contact_common import H_CONTACT_HELP, MR_HELP, REFINE_RADIUS_HELP, SphereParams
from fem_grains.validation.framework import (Case, make_record, param, params_record, pyplot, save_with_energies,
                                             validate_fields)


def load_unload_motion(
    direction: npt.ArrayLike, distance: float, t_load: float, t_unload: float, retract: float = 0.0
) -> Callable[[float], np.ndarray]:
    """Platen motion down to ``distance`` and back to ``-retract``, zero velocity at the ends of each leg.

    Smoothstep ``3s^2 - 2s^3`` on each leg (like :func:`fem_grains.solver.boundaries.platens.smooth_ramp`):
    ``distance * S(t / t_load)`` for ``t <= t_load``, then
    ``distance - (distance + retract) * S((t - t_load) / t_unload)``, then ``-retract``.

    Parameters
    ----------
    direction
        Direction of the loading leg (normalised here).
    distance
        Travel of the loading leg (m, > 0).
    t_load, t_unload
        Durations of the two legs (s, > 0).
    retract
        How far (m, >= 0) the unloading leg goes back beyond the start.
    """
    d = np.asarray(direction, dtype=np.float64)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise InputError(f"load_unload_motion: direction must be a non-zero 3-vector, got {direction!r}")
    for name, v in (("distance", distance), ("t_load", t_load), ("t_unload", t_unload)):
        check_positive(v, name, "load_unload_motion")
    check_positive(retract, "retract", "load_unload_motion", allow_zero=True)
    from fem_grains.solver.boundaries import smoothstep

    d = d / np.linalg.norm(d)

    def motion(t: float) -> np.ndarray:
        if t <= t_load:
            return d * distance * smoothstep(t / t_load)
        return d * (distance - (distance + retract) * smoothstep((t - t_load) / t_unload))

    return motion


@dataclass
class HertzCycleParams(SphereParams):
    """Inputs of the ``hertz_cycle`` case (SI units).

    Attributes
    ----------
    E, nu, rho, R
        Sphere constants (Table 4-1) and radius (m).
    yield_stress
        Initial yield stress of the plastic sphere (Pa); 100 MPa (ch. 4.3.3, ch. 5).
    plastic_modulus
        Linear hardening modulus H = d sigma_y / d eps_p (Pa); 0 = elastic-perfectly plastic.
    mr, h_contact
        Meshing ratio MR = s/2R (Eq. 4-1) and element size at the contact (m).
    refine_radius
        Radius of the refined zone at the pole (m); default 1.3 sqrt(2.5 R delta_max).
    delta_max
        Peak approach per contact (m).
    retract
        Unloading travel beyond the start, as a fraction of ``delta_max``.
    penalty_scale
        Platen penalty scale s.
    load_periods, hold_periods
        Duration of each leg, and of the rest, in transit times 2R/c_d.
    hold_damping
        Mass-proportional damping of the rest, in units of c_d / R (1/s).
    n_records
        History records per leg.
    """

    yield_stress: float = param(100e6, "initial yield stress (Pa or '100MPa')", unit="pressure", check="positive")
    plastic_modulus: float = param(0.0, "linear hardening modulus d sigma_y/d eps_p (0 = perfectly plastic)",
                                   unit="pressure", check="nonneg")
    mr: float = param(0.09, MR_HELP, check=(0.0, 1.0))
    h_contact: float = param(10e-6, H_CONTACT_HELP, unit="length", check="positive")
    refine_radius: float | None = param(None, REFINE_RADIUS_HELP, unit="length", check="positive")
    delta_max: float = param(10e-6, "peak approach per contact", unit="length", check="positive")
    retract: float = param(0.1, "unloading travel past the start (fraction of delta_max)", check="nonneg")
    penalty_scale: float = param(4.0, "platen penalty scale s", check="positive")
    load_periods: float = param(24.0, "duration of each leg in transit times 2R/c_d", check="positive")
    hold_periods: float = param(8.0, "duration of the damped rest in transit times", check="positive")
    hold_damping: float = param(2.0, "rest damping in units of c_d/R", check="positive")
    n_records: int = param(120, "history records per leg")
    extra: dict = field(default_factory=dict)

    def validate(self) -> None:
        """Raise :class:`InputError` for out-of-range inputs (before any meshing)."""
        validate_fields(self, "hertz_cycle")
        if not (self.retract <= 1):
            raise InputError(f"hertz_cycle: retract must be in [0, 1] (fraction of delta_max), got {self.retract!r}")
        if not (self.delta_max < 0.2 * self.R):
            raise InputError(f"hertz_cycle: delta_max must be below 0.2 R = {0.2 * self.R:.3g} m, got {self.delta_max}")
        if not (self.h_contact < 0.5 * self.R):
            raise InputError(f"hertz_cycle: h_contact must be below R/2, got {self.h_contact}")
        if self.refine_radius is not None and not (self.refine_radius < self.R):
            raise InputError(f"hertz_cycle: refine_radius must be in (0, R), got {self.refine_radius}")
        if self.n_records < 10:
            raise InputError("hertz_cycle: n_records must be >= 10")


def _separation_approach(d: np.ndarray, f: np.ndarray, i_peak: int) -> float:
    """Platen approach at which the unloading force first falls to zero (linear interpolation)."""
    du, fu = d[i_peak:], f[i_peak:]
    zero = np.flatnonzero(fu <= 0.0)
    if zero.size == 0:
        return float("nan")
    j = int(zero[0])
    if j == 0:
        return float(du[0])
    w = fu[j - 1] / (fu[j - 1] - fu[j])
    return float(du[j - 1] + w * (du[j] - du[j - 1]))


def run_cycle(p: HertzCycleParams, material, mbm, comm: MPI.Comm, progress: bool = True,
              out_dir: str | Path | None = None, label: str = "hertz_cycle") -> dict:
    """One load-unload-rest cycle of ``material``; returns its scalars, curve and energy history.

    Returns
    -------
    dict
        ``scalars`` (see the module docstring: ``residual_indentation``,
        ``residual_indentation_over_peak``, ``delta_separation``, ``peak_force``, ``E_total``,
        ``E_elastic``, ``E_plastic_loop``, ``plastic_dissipation``, ``locked_elastic_energy``,
        ``plastic_index``, ``energy_balance_residual``, ...), ``curve`` (``t``, ``delta``,
        ``force`` arrays of the legs) and ``history`` (the solver's columns).
    """
    from fem_grains.analysis.energy import balance_residual, energy_summary
    from fem_grains.validation.hertz_plastic import pole_node, run_sphere

    t_leg = p.load_periods * 2.0 * p.R / material.wave_speed
    t_hold = p.hold_periods * 2.0 * p.R / material.wave_speed
    alpha = p.hold_damping * material.wave_speed / p.R
    motion = load_unload_motion((0.0, 0.0, -1.0), p.delta_max, t_leg, t_leg, p.retract * p.delta_max)
    t_cycle = 2.0 * t_leg
    marks: dict = {}

    def phases(solver):
        solver.run(t_leg, n_records=p.n_records, out_dir=out_dir, progress=progress, label=f"{label} load")
        marks["n_load"] = len(solver.history.array("t"))
        solver.run(t_cycle, n_records=p.n_records, out_dir=out_dir, progress=progress, label=f"{label} unload")
        marks["n_cycle"] = len(solver.history.array("t"))
        solver.settings.damping = alpha  # the rest: damped, the damping work enters the balance
        solver.run(t_cycle + t_hold, n_records=max(10, p.n_records // 3), out_dir=out_dir, progress=progress,
                   label=f"{label} rest")
        return solver.history

    run = run_sphere(mbm, material, motion, t_cycle + t_hold, p.delta_max, p.R, p.penalty_scale,
                     p.n_records, comm, progress=progress, label=label, out_dir=out_dir,
                     solver_hook=lambda solver: phases)
    solver, h, k = run.solver, run.history, run.factor
    pole = pole_node(solver.model)
    uz = float(solver.u.array[3 * pole + 2]) if pole >= 0 else 0.0
    uz = comm.allreduce(uz)  # one rank holds the pole
    t, d, f = h.array("t"), h.array("top_disp"), h.array("top_force")
    ext = k * h.array("external")
    n_load, n_cycle = marks["n_load"], marks["n_cycle"]
    i_peak = n_load - 1
    e_total = float(ext[i_peak])
    e_after = float(ext[n_cycle - 1])  # the platen has left the sphere: the loop's net work
    summ = energy_summary(h, k)
    pl = k * h.array("plastic")
    rec = k * h.array("recoverable")
    sc = {
        "peak_approach": float(d[i_peak]),
        "peak_force": float(f[i_peak]),
        "residual_indentation": -uz,
        "residual_indentation_over_peak": -uz / p.delta_max,
        "delta_separation": _separation_approach(d, f, i_peak),
        "E_total": e_total,
        "E_elastic": e_total - e_after,
        "E_plastic_loop": e_after,
        "plastic_dissipation": float(pl[-1]),
        "plastic_dissipation_at_peak": float(pl[i_peak]),
        "recoverable_at_peak": float(rec[i_peak]),
        "locked_elastic_energy": float(rec[-1]),
        "kinetic_at_separation": float(k * h.array("kinetic")[n_cycle - 1]),
        "damping_work": summ["damping"],
        "plastic_index": e_after / e_total if e_total > 0 else 0.0,
        "plastic_index_solver_at_peak": float(pl[i_peak] / max(pl[i_peak] + rec[i_peak], 1e-300)),
        "energy_balance_residual": balance_residual(h)["relative"],
        "max_kinetic_to_internal": summ["max_kinetic_to_internal"],
        "hold_damping_per_s": alpha,
        "wall_s": run.wall_s,
    }
    return {"scalars": sc, "curve": {"t": t.tolist(), "delta": d.tolist(), "force": f.tolist(),
                                     "n_load": n_load, "n_cycle": n_cycle},
            "history": {c: list(v) for c, v in h.columns.items()}, "solver": solver.report()}


def run_hertz_cycle(p: HertzCycleParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir: str | Path | None = None,
                    progress: bool = True) -> dict:
    """Run the cycle for the elastic-plastic and the elastic sphere; return the validation record.

    Returns
    -------
    dict
        The record (:func:`~fem_grains.validation.framework.make_record`), with the energy
        histories of both runs as ``energies``. ``series``: ``t_plastic``, ``delta_plastic``, ``force_plastic`` and the same
        with ``_elastic`` (the records of the three phases). ``scalars``: every cycle scalar with a
        ``_plastic`` / ``_elastic`` suffix, plus ``energy_balance_residual`` (the larger of the two),
        ``plastic_dissipation`` (plastic sphere), ``friction_dissipation`` (0, frictionless).
        ``max_rel_error`` is the elastic residual indentation over the peak approach (the
        quantity whose target is 1e-3).
    """
    from fem_grains.solver.materials.hardening import elastic_perfectly_plastic, linear_hardening
    from fem_grains.solver.materials import J2Plastic, LinearElastic
    from fem_grains.validation.hertz_plastic import HertzPlasticParams, sphere_mesh

    p.validate()
    t0 = time.perf_counter()
    mbm = sphere_mesh(HertzPlasticParams(E=p.E, nu=p.nu, rho=p.rho, R=p.R, mr=p.mr, h_contact=p.h_contact,
                                   refine_radius=p.refine_radius, delta_max=p.delta_max,
                                   delta_min=0.5 * p.delta_max), comm)
    hard = (elastic_perfectly_plastic(p.yield_stress) if p.plastic_modulus == 0
            else linear_hardening(p.yield_stress, p.plastic_modulus))
    runs = {
        "plastic": run_cycle(p, J2Plastic(p.E, p.nu, p.rho, hard, name="sphere_plastic"), mbm, comm,
                             progress, out_dir, "hertz_cycle plastic"),
        "elastic": run_cycle(p, LinearElastic(p.E, p.nu, p.rho, name="sphere_elastic"), mbm, comm,
                             progress, out_dir, "hertz_cycle elastic"),
    }
    series, scalars = {}, {}
    for name, r in runs.items():
        for key in ("t", "delta", "force"):
            series[f"{key}_{name}"] = r["curve"][key]
        series[f"n_load_{name}"] = r["curve"]["n_load"]
        series[f"n_cycle_{name}"] = r["curve"]["n_cycle"]
        scalars.update({f"{k}_{name}": v for k, v in r["scalars"].items()})
    scalars["energy_balance_residual"] = max(runs["plastic"]["scalars"]["energy_balance_residual"],
                                             runs["elastic"]["scalars"]["energy_balance_residual"])
    scalars["plastic_dissipation"] = runs["plastic"]["scalars"]["plastic_dissipation"]
    scalars["friction_dissipation"] = 0.0  # frictionless platen
    return make_record(
        "hertz_cycle", params_record(p, energy_unit="J per contact (octant x 4)"),
        abs(scalars["residual_indentation_over_peak_elastic"]), time.perf_counter() - t0, series, scalars,
        energies={name: r["history"] for name, r in runs.items()}, solver=runs["plastic"]["solver"])


def plot(record: dict, path: str | Path) -> Path:
    """Force-approach loops (Fig. 4-10) with the energy split; also ``<stem>_energy.png``."""
    plt = pyplot()

    s, sc = record["series"], record["scalars"]
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.6))
    for ax, name, color in ((axs[0], "plastic", "r"), (axs[1], "elastic", "b")):
        d = np.asarray(s[f"delta_{name}"]) * 1e6
        f = np.asarray(s[f"force_{name}"])
        nl, nc = s[f"n_load_{name}"], s[f"n_cycle_{name}"]
        ax.fill_between(d[nl - 1:nc], 0, f[nl - 1:nc], color=color, alpha=0.15,
                        label=f"E_e = {1e6 * sc[f'E_elastic_{name}']:.1f} uJ (recovered)")
        ax.fill_between(d[:nl], 0, f[:nl], color="gray", alpha=0.15,
                        label=f"E_p = {1e6 * sc[f'E_plastic_loop_{name}']:.1f} uJ (loop; W_p = "
                              f"{1e6 * sc[f'plastic_dissipation_{name}']:.1f} uJ)")
        ax.plot(d[:nl], f[:nl], "-", color=color, label="loading")
        ax.plot(d[nl - 1:nc], f[nl - 1:nc], "--", color=color, label="unloading")
        ax.axvline(1e6 * sc[f"residual_indentation_{name}"], color="k", lw=0.8, ls=":",
                   label=f"residual indentation {1e6 * sc[f'residual_indentation_{name}']:.3g} um "
                         f"({sc[f'residual_indentation_over_peak_{name}']:.2e} of the peak)")
        ax.set_xlim(left=min(0.0, float(np.min(d[:nc]))))
        ax.set_ylim(bottom=0)
        ax.set_xlabel("approach per contact, delta (um)")
        ax.set_ylabel("normal force F_N (N)")
        ax.set_title(f"{name} sphere: plastic index E_p/(E_e+E_p) = {sc[f'plastic_index_{name}']:.3f}")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Load-unload cycle of a sphere on a rigid flat (cf. Fig. 4-10)")
    fig.tight_layout()
    return save_with_energies(fig, path, record, "hertz_cycle: energies per contact (uFE octant x 4); rest phase damped",
                              scale=4.0, dpi=120)


CASE = Case(
    "hertz_cycle", HertzCycleParams, run_hertz_cycle,
    options=("E", "nu", "rho", "R", "yield_stress", "plastic_modulus", "mr", "h_contact", "refine_radius", "delta_max",
             "retract", "penalty_scale", "load_periods", "hold_periods", "hold_damping", "n_records"),
    plot=plot, help="load-unload cycle: elastic/plastic energy split, residual indentation (Fig. 4-10)",
    summary="hertz_cycle: residual indentation plastic {residual_indentation_plastic:.3f um} ({residual_indentation_over_peak_"
            "plastic:.3f} of the peak), elastic {residual_indentation_over_peak_elastic:.1e} of the peak; plastic sphere E_e "
            "{E_elastic_plastic:.1f uJ}, E_p {E_plastic_loop_plastic:.1f uJ} (W_p {plastic_dissipation_plastic:.1f uJ}), index "
            "{plastic_index_plastic:.3f}; energy balance residual {energy_balance_residual:.2f %}; wall {wall_s:.0f} s",
    description=__doc__, raw_description=True)
