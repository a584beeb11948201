"""Validation case ``torsion``: twisting moment-angle at constant normal force (ch. 4.2.4, Fig. 4-5).

An elastic sphere is pressed by a rigid frictional platen to F_N = 40 N (prescribed approach,
then a servo, :class:`~fem_grains.solver.boundaries.servo.ServoPlane`); the sphere is held by a rigid
core tied to the nodes within ``r_core`` of its centre (App. B, Fig. B-3;
:class:`~fem_grains.solver.boundaries.rigid_core.RigidCore`) while the platen is twisted about the contact
normal (twisting the core instead would spin the whole sphere: its rotational inertia, I alpha
~ 40 times the contact moment at the default twist rate, loads the contact dynamically). The
twisting moment on the platen is compared with

* Deresiewicz's approximation, Eq. 4-4 (= Eq. B-3), defined up to M_T = 2/3 mu F_N a, and
* Lubkin's exact solution (Eqs. B-1/B-2 evaluated with complete elliptic integrals,
  :func:`fem_grains.theory.lubkin_moment_from_twist`; Eq. B-2 as printed in the thesis is wrong,
  see docs/theory.md), whose full-slip moment is (3 pi / 16) mu F_N a (reached only at infinite
  twist).

Model: the half sphere z >= 0; the equator z = 0 is a symmetry plane (u_z = 0: the same twist is
applied at the other contact of the full sphere, which makes the equator a mirror plane of the
twisted sphere); the core is the half ball |X| <= r_core, held fixed. The twist angle is the
platen's rotation relative to the core (linearised, consistent with the small-strain solver).

Errors: the largest moment (at the largest twist) against (3 pi/16) mu F_N a, relative (the
full-slip check: within 3 %); the RMS of (M - M_Lubkin) / (mu F_N a) where M_T/(mu F_N a) <= 0.6
(within 5 %). ``max_rel_error`` is the larger of the two.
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
from fem_grains.validation.contact_common import HertzContactMixin


@dataclass
class TorsionParams(HertzContactMixin):
    """Inputs (SI units; Table 4-1 material).

    Attributes
    ----------
    E, nu, rho, R, mu
        Material, radius, friction coefficient.
    Fn
        Constant normal force, N (ch. 4.2.4: 40 N).
    mr
        Meshing ratio MR = s/2R (Eq. 4-1) away from the contact.
    h_contact
        Element size at the contact (m); default a / 8.
    r_core
        Radius of the rigid core (m); default R / 4.
    twist_ratio
        Final twist in units of Deresiewicz's full-slip twist 3 mu F_N / (8 G a^2).
    penalty_scale, tangential_scale
        Platen penalty scale and k_t / k_n (the stick springs must be much stiffer than the
        contact's torsional stiffness 16 G a^3 / 3).
    approach_periods, hold_periods, twist_periods
        Phase durations in wave transit times 2R/c_d.
    """

    E: float = 63e9
    nu: float = 0.22
    rho: float = 2500.0
    R: float = 1.1e-3
    mu: float = 0.22
    Fn: float = 40.0
    mr: float = 0.09
    h_contact: float | None = None
    r_core: float | None = None
    twist_ratio: float = 4.0
    penalty_scale: float = 4.0
    tangential_scale: float = 4.0
    approach_periods: float = 12.0
    hold_periods: float = 6.0
    twist_periods: float = 24.0
    n_records: int = 120

    def validate(self) -> None:
        from fem_grains.validation.contact_common import check_common

        check_common(self.E, self.nu, self.R, self.mr, self.mu, Fn=self.Fn,
                     needs_friction="no twisting moment", r_core=self.r_core)
        if not self.twist_ratio > 0:
            raise InputError(f"twist_ratio must be > 0, got {self.twist_ratio}")

    @property
    def core(self) -> float:
        return self.r_core if self.r_core is not None else 0.25 * self.R


def half_sphere_arrays(R: float, mr: float, h_contact: float, a: float):
    """Half sphere z >= 0 refined at the pole (0, 0, R)."""
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres

    refine = Refinement(((0.0, 0.0, R),), h_contact, 1.5 * a)
    x, cells, _ = mesh_spheres([SphereSpec(R, mr, part="half", refine=refine)])
    return x, cells, np.ones(len(cells), np.int32)


def twist_setup(p, t_start: float, t_twist: float, beta_end: float, approach: float, t_app: float,
                T: float, normal_force: float | None):
    """Platen (servo at ``normal_force``, or held after the approach when None) twisted by
    ``beta_end`` over [t_start, t_start + t_twist], and the fixed core."""
    from fem_grains.solver.boundaries import RigidCore, ServoPlane
    from fem_grains.solver.boundaries import RigidPlane, smooth_ramp
    from fem_grains.validation.contact_common import smooth

    def spin(t: float) -> float:
        return beta_end * smooth(t, t_start, t_start + t_twist)

    if normal_force is None:
        top = RigidPlane("top", (0.0, 0.0, p.R), (0.0, 0.0, -1.0),
                         motion=smooth_ramp((0.0, 0.0, -1.0), approach, t_app), spin=spin,
                         penalty_scale=p.penalty_scale, mu=p.mu, tangential_scale=p.tangential_scale)
    else:
        top = ServoPlane("top", (0.0, 0.0, p.R), (0.0, 0.0, -1.0), approach=approach, t_approach=t_app,
                         normal_force=normal_force, k_servo=1.5 * normal_force / approach, tau=2.0 * T, spin=spin,
                         penalty_scale=p.penalty_scale, mu=p.mu, tangential_scale=p.tangential_scale)
    core = RigidCore("core", (0.0, 0.0, 0.0), r_core=p.core)
    return top, core


def run_torsion(p: TorsionParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True) -> dict:
    """Run the case and return the validation record."""
    from fem_grains import theory
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver import build_model
    from fem_grains.validation.contact_common import build_mesh, ke_ratio, rms_rel

    p.validate()
    t0 = time.perf_counter()
    a, dn = p.hertz()
    G = p.E / (2.0 * (1.0 + p.nu))
    beta_d = 3.0 * p.mu * p.Fn / (8.0 * G * a * a)  # Eq. 4-4 at M_T = 2/3 mu F_N a
    mbm = build_mesh(comm, lambda: half_sphere_arrays(p.R, p.mr, p.contact_size, a))
    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    model = build_model(mbm, {1: mat})
    T = 2.0 * p.R / mat.wave_speed
    t_app, t1 = p.approach_periods * T, (p.approach_periods + p.hold_periods) * T
    t_tw = p.twist_periods * T
    top, core = twist_setup(p, t1, t_tw, p.twist_ratio * beta_d, dn, t_app, T, p.Fn)
    solver = ExplicitSolver(model, [top, core], [Symmetry(2)], Settings(), travel=2 * dn)
    solver.prepare()
    hist = solver.run(t1 + t_tw, n_records=p.n_records, out_dir=out_dir, progress=progress, label="torsion")
    t = hist.array("t")
    sel = t >= t1
    beta = hist.array("top_spin")[sel]
    moment = hist.array("top_moment_z")[sel]  # moment of the sphere on the platen about its axis
    fn = hist.array("top_force")[sel]
    scale = p.mu * p.Fn * a
    m_slip = float(theory.full_slip_moment(p.Fn, a, p.mu))
    m_lub = theory.lubkin_moment_from_twist(beta, p.Fn, a, p.mu, G)["moment"]  # Eqs. B-1/B-2
    m_der = theory.deresiewicz_moment(beta, p.Fn, a, p.mu, G)  # Eq. 4-4 inverted
    m_end = float(moment[-1])
    slip_err = abs(m_end / m_slip - 1.0)
    win = m_lub / scale <= 0.6
    rms_l = rms_rel(moment[win], m_lub[win], scale)
    win_d = beta <= beta_d
    rms_d = rms_rel(moment[win_d], m_der[win_d], scale)
    en = solver.energies
    record = {
        "case": "torsion",
        "params": asdict(p) | {"h_contact": p.contact_size, "r_core": p.core, "contact_radius": a, "delta_n": dn,
                               "beta_deresiewicz_slip": beta_d, "G": G},
        "max_rel_error": float(max(slip_err, rms_l)),
        "wall_s": time.perf_counter() - t0,
        "series": {
            "twist_angle": beta.tolist(),
            "twisting_moment": moment.tolist(),
            "moment_lubkin": m_lub.tolist(),
            "moment_deresiewicz": m_der.tolist(),
            "normal_force": fn.tolist(),
        },
        "scalars": {
            "full_slip_moment": m_end,
            "full_slip_moment_theory": m_slip,
            "full_slip_rel_error": slip_err,
            "lubkin_moment_at_end": float(m_lub[-1]),
            "rms_vs_lubkin": rms_l,
            "rms_vs_deresiewicz": rms_d,
            "contact_radius": a,
            "normal_force_rel_dev_max": float(np.max(np.abs(fn / p.Fn - 1.0))),
            "frictional_dissipation": en.friction,
            "max_kinetic_to_internal": ke_ratio(hist, t >= t_app),
            "energy_balance_residual": abs(en.residual()) / en.scale(),
        },
        "solver": solver.report(),
    }
    return record


def plot(record: dict, path) -> Path:
    """Moment-twist chart like Fig. 4-5 (normalised by mu F_N a)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, sc, pr = record["series"], record["scalars"], record["params"]
    scale = pr["mu"] * pr["Fn"] * pr["contact_radius"]
    b = np.asarray(s["twist_angle"])
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(b, np.asarray(s["moment_lubkin"]) / scale, "k-", label="Lubkin (exact, Eqs. B-1/B-2)")
    ax.plot(b, np.asarray(s["moment_deresiewicz"]) / scale, "b--", label="Deresiewicz, Eq. 4-4")
    ax.axhline(3 * np.pi / 16, color="0.5", lw=0.6, ls=":", label="full slip 3 pi / 16")
    ax.plot(b, np.asarray(s["twisting_moment"]) / scale, "r.", ms=3, label=f"uFE, MR = {pr['mr']}")
    ax.set_xlabel("twist angle beta (rad)")
    ax.set_ylabel("M_T / (mu F_N a)")
    ax.set_title(f"F_N = {pr['Fn']} N: full-slip error {100 * sc['full_slip_rel_error']:.2f} %, "
                 f"RMS vs Lubkin {100 * sc['rms_vs_lubkin']:.2f} %", fontsize=9)
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


def summary_line(record: dict) -> str:
    sc = record["scalars"]
    return (f"torsion: end moment {sc['full_slip_moment']:.4e} N m vs full slip {sc['full_slip_moment_theory']:.4e} "
            f"({100 * sc['full_slip_rel_error']:.2f} %), RMS vs Lubkin {100 * sc['rms_vs_lubkin']:.2f} %, vs "
            f"Deresiewicz {100 * sc['rms_vs_deresiewicz']:.2f} %, KE/IE {100 * sc['max_kinetic_to_internal']:.2f} %, "
            f"wall {record['wall_s']:.1f} s")


def add_parser(cases) -> argparse.ArgumentParser:
    """The ``validate torsion`` options."""
    from fem_grains.validation.cli import common_arguments, length, material_arguments, mesh_arguments, pressure

    d = TorsionParams()
    p = cases.add_parser("torsion", help="twisting at constant F_N vs Deresiewicz and Lubkin (Fig. 4-5)",
                         description=__doc__)
    material_arguments(p, d, rho=False)
    p.add_argument("--mu", type=float, default=d.mu, help="friction coefficient")
    p.add_argument("--Fn", type=float, default=d.Fn, help="normal force (N)")
    mesh_arguments(p, d)
    p.add_argument("--r-core", type=length, default=None, help="rigid core radius (m); default R/4")
    p.add_argument("--twist-ratio", type=float, default=d.twist_ratio,
                   help="final twist / (3 mu F_N / (8 G a^2))")
    p.add_argument("--twist-periods", type=float, default=d.twist_periods, help="twist phase / (2R/c_d)")
    common_arguments(p)
    p.set_defaults(case_func=_from_args)
    return p


def _from_args(args, comm) -> dict:
    params = TorsionParams(E=args.E, nu=args.nu, R=args.R, mu=args.mu, Fn=args.Fn, mr=args.mr,
                           h_contact=args.h_contact, r_core=args.r_core, twist_ratio=args.twist_ratio,
                           twist_periods=args.twist_periods)
    return run_torsion(params, comm, out_dir=args.out, progress=not args.quiet)
