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

import argparse
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.analysis.plots import save_figure
from fem_grains.errors import InputError
from fem_grains.validation.torsion import TorsionParams, half_sphere_arrays, twist_setup


@dataclass
class TorsionAppBParams(TorsionParams):
    """App. B inputs (SI units): ``delta_n`` the normal displacement, ``beta_end`` the twist."""

    nu: float = 0.3
    delta_n: float = 10e-6
    beta_end: float = 0.04
    Fn: float = 95.0  # only used for the mesh size (Hertz contact radius); the force is measured

    def validate(self) -> None:
        super().validate()
        if not (0 < self.delta_n < 0.1 * self.R):
            raise InputError(f"delta_n must be in (0, 0.1 R), got {self.delta_n}")
        if not self.beta_end > 0:
            raise InputError(f"beta_end must be > 0, got {self.beta_end}")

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
    from fem_grains.validation.contact_common import ke_ratio, rms_rel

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
    scale = p.mu * Fn * a
    m_lub = theory.lubkin_moment_from_twist(beta, Fn, a, p.mu, G)["moment"]  # Eqs. B-1/B-2
    m_der = theory.deresiewicz_moment(beta, Fn, a, p.mu, G)  # Eq. B-3 inverted
    win = m_lub / scale <= 0.6
    rms_l = rms_rel(moment[win], m_lub[win], scale)
    beta_d = 3.0 * p.mu * Fn / (8.0 * G * a * a)
    win_d = beta <= beta_d
    rms_d = rms_rel(moment[win_d], m_der[win_d], scale)
    en = solver.energies
    record = {
        "case": "torsion_appB",
        "params": asdict(p) | {"h_contact": p.contact_size, "r_core": p.core, "G": G, "Fn_measured": Fn,
                               "contact_radius": a},
        "max_rel_error": rms_l,
        "wall_s": time.perf_counter() - t0,
        "series": {
            "twist_angle": beta.tolist(),
            "twisting_moment": moment.tolist(),
            "moment_lubkin": m_lub.tolist(),
            "moment_deresiewicz": m_der.tolist(),
            "normal_force": fn_all.tolist(),
        },
        "scalars": {
            "normal_force": Fn,
            "normal_force_hertz": float(theory.hertz_force(dn, p.R, p.E, p.nu)),
            "moment_at_end": float(moment[-1]),
            "full_slip_moment": float(theory.full_slip_moment(Fn, a, p.mu)),
            "rms_vs_lubkin": rms_l,
            "rms_vs_deresiewicz": rms_d,
            "contact_radius": a,
            "frictional_dissipation": en.friction,
            "max_kinetic_to_internal": ke_ratio(hist, t >= t_app),
            "energy_balance_residual": abs(en.residual()) / en.scale(),
        },
        "solver": solver.report(),
    }
    return record


def plot(record: dict, path) -> Path:
    """Moment-twist chart like Fig. B-5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, sc = record["series"], record["scalars"]
    b = np.asarray(s["twist_angle"])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(b, np.asarray(s["moment_lubkin"]) * 1e3, "k-", label="Lubkin (Eqs. B-1/B-2)")
    ax.plot(b, np.asarray(s["moment_deresiewicz"]) * 1e3, "b--", label="Deresiewicz, Eq. B-3")
    ax.plot(b, np.asarray(s["twisting_moment"]) * 1e3, "r.", ms=3, label=f"uFE, MR = {record['params']['mr']}")
    ax.axhline(sc["full_slip_moment"] * 1e3, color="0.5", lw=0.6, ls=":", label="full slip (3 pi/16) mu F_N a")
    ax.set_xlabel("twist angle beta (rad)")
    ax.set_ylabel("twisting moment M_T (N mm)")
    ax.set_title(f"App. B elastic case: F_N = {sc['normal_force']:.1f} N, RMS vs Lubkin "
                 f"{100 * sc['rms_vs_lubkin']:.2f} %", fontsize=9)
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


def summary_line(record: dict) -> str:
    sc = record["scalars"]
    return (f"torsion_appB: F_N {sc['normal_force']:.1f} N (Hertz {sc['normal_force_hertz']:.1f} N), end moment "
            f"{sc['moment_at_end']:.4e} N m, RMS vs Lubkin {100 * sc['rms_vs_lubkin']:.2f} %, vs Deresiewicz "
            f"{100 * sc['rms_vs_deresiewicz']:.2f} %, wall {record['wall_s']:.1f} s")


def add_parser(cases) -> argparse.ArgumentParser:
    """The ``validate torsion_appB`` options."""
    from fem_grains.validation.cli import common_arguments, length, mesh_arguments

    d = TorsionAppBParams()
    p = cases.add_parser("torsion_appB", help="App. B elastic torsion: 10 um approach then 0.04 rad twist (Fig. B-5)",
                         description=__doc__)
    mesh_arguments(p, d)
    p.add_argument("--delta-n", type=length, default=d.delta_n, help="normal displacement (m)")
    p.add_argument("--beta-end", type=float, default=d.beta_end, help="final twist (rad)")
    p.add_argument("--r-core", type=length, default=None, help="rigid core radius (m); default R/4")
    common_arguments(p)
    p.set_defaults(case_func=_from_args)
    return p


def _from_args(args, comm) -> dict:
    params = TorsionAppBParams(mr=args.mr, h_contact=args.h_contact, delta_n=args.delta_n, beta_end=args.beta_end,
                               r_core=args.r_core)
    return run_torsion_appb(params, comm, out_dir=args.out, progress=not args.quiet)
