"""Validation case ``torsion_appB``: App. B's elastic torsion case (Figs. B-3, B-5).

A sphere of D = 2.2 mm (E = 63 GPa, nu = 0.3, mu = 0.22) held by a rigid core (Fig. B-3) is
pressed by a rigid frictional platen through a 10 um normal displacement (about 95 N, Hertz),
the platen is then held in place (displacement control, no servo) and twisted by 0.04 rad. The
moment-twist curve (Fig. B-5) is compared with Lubkin's exact solution (Eqs. B-1/B-2, evaluated
with complete elliptic integrals; Eq. B-2 as printed in the thesis is wrong, see docs/theory.md)
and Deresiewicz's approximation (Eq. B-3 = Eq. 4-4), with F_N the measured normal force and a
its Hertz contact radius. The model is that of ``torsion`` (half sphere, equator symmetry plane).

``max_rel_error`` is the RMS of (M - M_Lubkin) / (mu F_N a) where M_T / (mu F_N a) <= 0.6.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.framework import Case, energy_residual, make_record, override, param, params_record
from fem_grains.validation.torsion import (TorsionParams, half_sphere_arrays, twist_chart, twist_comparison,
                                           twist_setup)


@dataclass
class TorsionAppBParams(TorsionParams):
    """App. B inputs (SI units): ``delta_n`` the normal displacement, ``beta_end`` the twist."""

    case_name = "torsion_appB"  # named in error messages (a class attribute, not a field)
    nu: float = override(TorsionParams, "nu", 0.3)
    delta_n: float = param(10e-6, "normal displacement (m)", unit="length", check="positive")
    beta_end: float = param(0.04, "final twist (rad)", check="positive")
    # only used for the mesh size (Hertz contact radius); the force is measured
    Fn: float = override(TorsionParams, "Fn", 95.0)

    def validate(self) -> None:
        super().validate()
        if not (self.delta_n < 0.1 * self.R):
            raise InputError(f"delta_n must be in (0, 0.1 R), got {self.delta_n}")

    def hertz(self) -> tuple[float, float]:
        a = float(np.sqrt(self.R * self.delta_n))
        return a, self.delta_n


def simulate_appb(p: TorsionAppBParams, material, a_mesh: float, h_contact: float, approach: float,
                  normal_force: float | None, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True,
                  label: str = "torsion_appB"):
    """Press the App. B half sphere (rigid core, equator symmetry plane) and twist the platen.

    Parameters
    ----------
    p
        Case inputs (geometry, friction, phase durations in wave transit times, ``beta_end``).
    material
        ``LinearElastic`` or ``J2Plastic`` of the sphere.
    a_mesh
        Expected contact radius (m): the mesh is refined within 1.5 ``a_mesh`` of the pole.
    h_contact
        Element size at the contact (m).
    approach
        Prescribed platen advance of the approach phase (m).
    normal_force
        None: the platen is held after the approach (displacement control, Sec. B.2); a force
        (N): a servo holds it after the approach (:class:`~fem_grains.solver.boundaries.servo.ServoPlane`).

    Returns
    -------
    solver, history, t_approach, t_twist_start
        The run solver (its ``interactions[0]`` is the platen), its ``History``, the end of the
        approach and the start of the twist (s).
    """
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver import build_model
    from fem_grains.validation.contact_common import build_mesh

    mbm = build_mesh(comm, lambda: half_sphere_arrays(p.R, p.mr, h_contact, a_mesh))
    model = build_model(mbm, {1: material})
    T = 2.0 * p.R / material.wave_speed
    t_app, t1 = p.approach_periods * T, (p.approach_periods + p.hold_periods) * T
    t_tw = p.twist_periods * T
    top, core = twist_setup(p, t1, t_tw, p.beta_end, approach, t_app, T, normal_force)
    solver = ExplicitSolver(model, [top, core], [Symmetry(2)], Settings(), travel=2 * approach)
    solver.prepare()
    hist = solver.run(t1 + t_tw, n_records=p.n_records, out_dir=out_dir, progress=progress, label=label)
    return solver, hist, t_app, t1


def run_torsion_appb(p: TorsionAppBParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None,
                     progress: bool = True) -> dict:
    """Run App. B's elastic case and return the validation record."""
    from fem_grains import theory
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.analysis.energy import max_kinetic_to_internal

    p.validate()
    t0 = time.perf_counter()
    a0, dn = p.hertz()
    G = p.E / (2.0 * (1.0 + p.nu))
    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    solver, hist, t_app, t1 = simulate_appb(p, mat, a0, p.contact_size, dn, None, comm, out_dir, progress,
                                            "torsion_appB")
    t = hist.array("t")
    sel = t >= t1
    beta = hist.array("top_spin")[sel]
    moment = hist.array("top_moment_z")[sel]
    fn_all = hist.array("top_force")[sel]
    Fn = float(np.mean(fn_all))
    a = float(theory.hertz_contact_radius(Fn, p.R, p.E, p.nu))
    cmp = twist_comparison(beta, moment, fn_all, Fn, a, p.mu, G)
    en = solver.energies
    return make_record(
        "torsion_appB", params_record(p, h_contact=p.contact_size, r_core=p.core, G=G, Fn_measured=Fn, contact_radius=a),
        cmp["rms_vs_lubkin"], time.perf_counter() - t0,
        series=cmp["series"],
        scalars={
            "normal_force": Fn,
            "normal_force_hertz": float(theory.hertz_force(dn, p.R, p.E, p.nu)),
            "moment_at_end": float(moment[-1]),
            "full_slip_moment": float(theory.full_slip_moment(Fn, a, p.mu)),
            "rms_vs_lubkin": cmp["rms_vs_lubkin"],
            "rms_vs_deresiewicz": cmp["rms_vs_deresiewicz"],
            "contact_radius": a,
            "frictional_dissipation": en.friction,
            "max_kinetic_to_internal": max_kinetic_to_internal(hist, t >= t_app),
            "energy_balance_residual": energy_residual(en),
        },
        solver=solver.report(),
    )


def plot(record: dict, path) -> Path:
    """Moment-twist chart like Fig. B-5."""
    sc = record["scalars"]
    return twist_chart(record, path, sc["normal_force"], sc["contact_radius"], 1e-3, "twisting moment M_T (N mm)",
                       f"App. B elastic case: F_N = {sc['normal_force']:.1f} N")


CASE = Case(
    "torsion_appB", TorsionAppBParams, run_torsion_appb,
    options=("mr", "h_contact", "delta_n", "beta_end", "r_core"),
    plot=plot, help="App. B elastic torsion: 10 um approach then 0.04 rad twist (Fig. B-5)",
    summary="torsion_appB: F_N {normal_force:.1f} N (Hertz {normal_force_hertz:.1f} N), end moment {moment_at_end:.4e} N m, "
            "RMS vs Lubkin {rms_vs_lubkin:.2f %}, vs Deresiewicz {rms_vs_deresiewicz:.2f %}, wall {wall_s:.1f} s",
    description=__doc__)
