"""Validation case ``membrane``: a closed membrane cylinder under internal pressure against the
thin-cylinder closed form (the membrane of the triaxial test, thesis ch. 7.2).

A membrane cylinder of radius R, length L and wall thickness t
(:class:`~fem_grains.solver.boundaries.membrane.Membrane`: Green-strain constant-strain
triangles, follower pressure) stands between two rigid frictionless platens held at a fixed
distance; its ends slide radially on them (``ends="sliding"``). The internal pressure p rises
smoothly (smoothstep) over ``load_periods`` periods of the breathing mode and is then held while
the membrane's damping (``damping_ratio`` of the breathing mode) settles the oscillation. The
platens hold the axial length: eps_z = 0, so sigma_z = nu sigma_theta and

    hoop strain  eps_theta = (1 - nu^2) p R / (E t),     u_r = (1 - nu^2) p R^2 / (E t)

(the closed form). ``max_rel_error`` = |u_r / u_r,theory - 1|, u_r the mean radial displacement
of all nodes at the end. The membrane's Green-strain law has its own exact solution of this
problem, E_theta = (lambda + lambda^2 / 2) = (1 - nu^2) p R / (E t) for lambda = u_r / R (the
hoop force of the deformed wall carries the pressure on the deformed radius), so the model
differs from the small-strain closed form by about -eps_theta / 2: reported as
``radial_displacement_green`` and ``rel_error_vs_green``. A uniform strain is exact on the
triangles, so what remains is the dynamics not settled and round-off.

The second record, ``work``, checks that the pressure does the work it should: the work of the
nodal pressure forces along the nodal displacements (trapezoidal rule, step by step) against the
integral of p dV, V the enclosed volume from the divergence theorem over the membrane and the
platens, within 1 %; and the energy balance: strain + kinetic + damping = pressure work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from fem_grains.errors import InputError
from fem_grains.validation.framework import Curve, Case, curve_chart, make_record, param, params_record, validate_fields


@dataclass
class MembraneParams:
    """Inputs of the ``membrane`` case (SI units)."""

    pressure: float = param(100e3, "internal pressure", unit="pressure", check="positive")
    radius: float = param(5.5e-3, "cylinder radius (thesis specimen: 11 mm diameter)", unit="length",
                          check="positive")
    length: float = param(11e-3, "cylinder length between the platens", unit="length", check="positive")
    thickness: float = param(0.3e-3, "membrane thickness", unit="length", check="positive")
    E: float = param(125e6, "membrane Young's modulus (thesis: 125 MPa)", unit="pressure", check="positive")
    nu: float = param(0.49, "membrane Poisson's ratio (thesis: 0.49)", check=(-1.0, 0.5))
    rho: float = param(930.0, "membrane density (latex), kg/m^3", check="positive")
    element_size: float | None = param(None, "membrane element size (default radius / 8)", unit="length",
                                       check="positive", kind=float)
    load_periods: float = param(12.0, "pressure rise time / breathing-mode period", check="positive")
    hold_periods: float = param(8.0, "hold time / breathing-mode period", check="positive")
    damping_ratio: float = param(0.5, "damping / critical of the breathing mode", check="positive")
    dt_safety: float = param(0.9, "fraction of the critical step", check=(0.0, 1.0 + 1e-12))
    n_records: int = 80
    extra: dict = field(default_factory=dict)

    def validate(self) -> None:
        validate_fields(self, "membrane")
        h = self.radius / 8.0 if self.element_size is None else self.element_size
        if h > self.radius:
            raise InputError(f"membrane: --element-size {h:.3g} m is larger than the radius {self.radius:.3g} m")
        if self.length < h:
            raise InputError(f"membrane: --length {self.length:.3g} m is shorter than one element ({h:.3g} m)")
        strain = (1.0 - self.nu ** 2) * self.pressure * self.radius / (self.E * self.thickness)
        if strain > 0.1:
            raise InputError(f"membrane: the hoop strain (1 - nu^2) p R / (E t) = {strain:.3g} is beyond the "
                             "small-strain range of the membrane (<= 0.1): lower --pressure or raise --thickness/--E")


def closed_form(p: MembraneParams) -> tuple[float, float]:
    """(u_r of the small-strain closed form, u_r of the Green-strain membrane), m."""
    eps = (1.0 - p.nu ** 2) * p.pressure * p.radius / (p.E * p.thickness)
    return eps * p.radius, p.radius * (math.sqrt(1.0 + 2.0 * eps) - 1.0)


def run_membrane(p: MembraneParams, comm=None, out_dir=None, progress: bool = True) -> dict:
    """Inflate the membrane cylinder and compare (module docstring); returns the record."""
    import sys

    from fem_grains.meshing.membrane import cylinder_surface
    from fem_grains.solver.boundaries.platens import smoothstep
    from fem_grains.solver.boundaries.membrane import Membrane

    p.validate()
    t0 = time.perf_counter()
    h = p.radius / 8.0 if p.element_size is None else p.element_size
    surf = cylinder_surface(p.radius, p.length, h)
    c_plate = math.sqrt(p.E / (p.rho * (1.0 - p.nu ** 2)))
    omega_b = c_plate / p.radius  # breathing mode of the ring (axial strain held)
    period = 2.0 * math.pi / omega_b
    mem = Membrane(surf, p.thickness, p.E, p.nu, p.rho, ends="sliding", damping=2.0 * p.damping_ratio * omega_b)
    dt_crit = mem.stable_time_step()
    dt = p.dt_safety * dt_crit
    t_load, t_end = p.load_periods * period, (p.load_periods + p.hold_periods) * period
    n_steps = int(math.ceil(t_end / dt))
    every = max(1, n_steps // p.n_records)

    def pressure(t: float) -> float:
        return -p.pressure * smoothstep(t / t_load)  # inside: a negative outer pressure

    zero = np.zeros(3)
    mem.compute_forces(pressure(0.0))
    mem.close_step()
    v0 = mem.volume
    int_pdv, v_prev, p_prev = 0.0, v0, -pressure(0.0)
    ts, ur, pr, vol, wp, ipdv = [], [], [], [], [], []
    t = 0.0
    for i in range(1, n_steps + 1):
        mem.advance(dt, zero, zero)
        t = i * dt
        mem.compute_forces(pressure(t))
        mem.close_step()
        p_int = -pressure(t)
        int_pdv += 0.5 * (p_int + p_prev) * (mem.volume - v_prev)
        v_prev, p_prev = mem.volume, p_int
        if i % every == 0 or i == n_steps:
            x = mem.x
            ts.append(t)
            ur.append(float(np.mean(np.hypot(x[:, 0], x[:, 1]) - p.radius)))
            pr.append(p_int)
            vol.append(mem.volume)
            wp.append(mem.pressure_work)
            ipdv.append(int_pdv)
            if progress and comm is not None and getattr(comm, "rank", 0) == 0 and i % (20 * every) == 0:
                sys.stderr.write(f"\rmembrane: step {i}/{n_steps}")
                sys.stderr.flush()
    if progress:
        sys.stderr.write("\r" + " " * 40 + "\r")
    x = mem.x
    r = np.hypot(x[:, 0], x[:, 1])
    u_r = float(np.mean(r - p.radius))
    u_lin, u_green = closed_form(p)
    err = u_r / u_lin - 1.0
    e = mem.ledger()
    balance = (e["strain"] + e["kinetic"] + e["damping"] - e["pressure_work"]) / e["pressure_work"]
    work_err = mem.pressure_work / int_pdv - 1.0
    work = {"external_work": mem.pressure_work, "integral_p_dV": int_pdv, "rel_error": work_err,
            "strain_energy": e["strain"], "kinetic_energy": e["kinetic"], "damping_work": e["damping"],
            "energy_balance_residual": balance, "target": 0.01}
    return make_record(
        "membrane", params_record(p, element_size_used=surf.element_size, n_nodes=mem.n, n_triangles=len(mem.tri)),
        abs(err), time.perf_counter() - t0,
        series={"t": ts, "radial_displacement": ur, "pressure": pr, "volume": vol, "external_work": wp,
                "integral_p_dV": ipdv},
        scalars={"radial_displacement": u_r, "radial_displacement_theory": u_lin,
                 "radial_displacement_green": u_green, "rel_error_vs_green": u_r / u_green - 1.0,
                 "radial_displacement_spread": float(np.ptp(r)),
                 "hoop_strain_theory": u_lin / p.radius, "volume_change": mem.volume - v0,
                 "axial_strain": 0.0, "work_rel_error": work_err, "energy_balance_residual": balance,
                 "kinetic_to_strain": e["kinetic"] / max(e["strain"], 1e-300)},
        solver={"dt": dt, "dt_critical": dt_crit, "steps": n_steps, "damping": mem.damping,
                "breathing_period": period, "t_load": t_load, "t_end": t_end},
        work=work)


def plot(record: dict, path) -> object:
    """Radial displacement and the two works against the pressure."""
    s, sc = record["series"], record["scalars"]
    pr = np.asarray(s["pressure"]) / 1e3
    p_end = record["params"]["pressure"]
    u_theory = np.asarray(s["pressure"]) / p_end * sc["radial_displacement_theory"]
    w, ipdv = np.asarray(s["external_work"]), np.asarray(s["integral_p_dV"])
    with np.errstate(invalid="ignore", divide="ignore"):
        rel_w = np.where(np.abs(ipdv) > 1e-3 * np.abs(ipdv).max(), w / ipdv - 1.0, np.nan)
    return curve_chart(
        path, np.asarray(s["t"]) * 1e6,
        [Curve(np.asarray(s["radial_displacement"]) * 1e6, "b-", "membrane: mean u_r (um)"),
         Curve(u_theory * 1e6, "k--", "closed form (1-nu^2) p R^2/(E t) at p(t)"),
         Curve(pr, "g:", "pressure (kPa)")],
        [Curve(rel_w, "r-", "pressure work / integral p dV - 1")],
        xlabel="time (us)", ylabel="u_r (um), p (kPa)",
        title=(f"membrane cylinder, R = {record['params']['radius'] * 1e3:.2f} mm, t = "
               f"{record['params']['thickness'] * 1e3:.2f} mm: u_r error {100 * record['max_rel_error']:.2f} %\n"
               f"(against its Green-strain solution {100 * sc['rel_error_vs_green']:+.3f} %)"),
        error_title=f"work check {100 * sc['work_rel_error']:+.3f} % (target 1 %)")


CASE = Case(
    "membrane", MembraneParams, run_membrane,
    options=("pressure", "radius", "length", "thickness", "E", "nu", "rho", "element_size", "load_periods",
             "hold_periods", "damping_ratio"),
    plot=plot, help="membrane cylinder under internal pressure vs the thin-cylinder closed form (ch. 7.2)",
    summary="membrane: u_r {radial_displacement:.3f um} vs closed form {radial_displacement_theory:.3f um} "
            "(error {max_rel_error:.3f %}; vs Green-strain solution {rel_error_vs_green:.3f %}); "
            "work vs integral p dV {work_rel_error:.3f %}; wall {wall_s:.1f} s",
    description=__doc__)
