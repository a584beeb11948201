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

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.validation.contact_common import ContactSphereParams, validate_core, validate_friction
from fem_grains.validation.framework import (Case, Curve, curve_chart, energy_residual, make_record, override,
                                             param, params_record, validate_fields)


@dataclass
class TorsionParams(ContactSphereParams):
    """Inputs (SI units): those of :class:`ContactSphereParams` (Table 4-1 material; F_N 40 N, ch. 4.2.4) and

    Attributes
    ----------
    r_core
        Radius of the rigid core (m); default R / 4.
    twist_ratio
        Final twist in units of Deresiewicz's full-slip twist 3 mu F_N / (8 G a^2).
    penalty_scale, tangential_scale
        Platen penalty scale and k_t / k_n (the stick springs must be much stiffer than the
        contact's torsional stiffness 16 G a^3 / 3).
    twist_periods
        The twist phase in wave transit times 2R/c_d.
    """

    case_name = "torsion"  # named in error messages (a class attribute, not a field)
    Fn: float = override(ContactSphereParams, "Fn", 40.0)
    r_core: float | None = param(None, "rigid core radius (m); default R/4", unit="length")
    twist_ratio: float = param(4.0, "final twist / (3 mu F_N / (8 G a^2))", check="positive")
    twist_periods: float = param(24.0, "twist phase / (2R/c_d)", check="positive")
    n_records: int = 120

    def validate(self) -> None:
        validate_fields(self, self.case_name)
        validate_friction(self.mu, "no twisting moment")
        validate_core(self.r_core, self.R)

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
    from fem_grains.analysis.energy import max_kinetic_to_internal
    from fem_grains.validation.contact_common import build_mesh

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
    m_slip = float(theory.full_slip_moment(p.Fn, a, p.mu))
    cmp = twist_comparison(beta, moment, fn, p.Fn, a, p.mu, G)
    m_end = float(moment[-1])
    slip_err = abs(m_end / m_slip - 1.0)
    en = solver.energies
    return make_record(
        "torsion", params_record(p, h_contact=p.contact_size, r_core=p.core, contact_radius=a, delta_n=dn,
                                 beta_deresiewicz_slip=beta_d, G=G),
        float(max(slip_err, cmp["rms_vs_lubkin"])), time.perf_counter() - t0,
        series=cmp["series"],
        scalars={
            "full_slip_moment": m_end,
            "full_slip_moment_theory": m_slip,
            "full_slip_rel_error": slip_err,
            "lubkin_moment_at_end": float(cmp["series"]["moment_lubkin"][-1]),
            "rms_vs_lubkin": cmp["rms_vs_lubkin"],
            "rms_vs_deresiewicz": cmp["rms_vs_deresiewicz"],
            "contact_radius": a,
            "normal_force_rel_dev_max": float(np.max(np.abs(fn / p.Fn - 1.0))),
            "frictional_dissipation": en.friction,
            "max_kinetic_to_internal": max_kinetic_to_internal(hist, t >= t_app),
            "energy_balance_residual": energy_residual(en),
        },
        solver=solver.report(),
    )


def twist_comparison(beta, moment, normal_force, Fn: float, a: float, mu: float, G: float) -> dict:
    """The moment-twist curve against Lubkin and Deresiewicz (ch. 4.2.4, App. B).

    ``Fn`` and ``a`` are the normal force and contact radius of the theories (N, m). Returns the
    record's ``series`` (``twist_angle``, ``twisting_moment``, ``moment_lubkin``,
    ``moment_deresiewicz``, ``normal_force``) and the RMS of (M - M_theory) / (mu F_N a): against
    Lubkin where M_Lubkin / (mu F_N a) <= 0.6, against Deresiewicz up to its full-slip twist
    3 mu F_N / (8 G a^2) (Eq. 4-4).
    """
    from fem_grains import theory
    from fem_grains.validation.contact_common import rms_rel

    scale = mu * Fn * a
    m_lub = theory.lubkin_moment_from_twist(beta, Fn, a, mu, G)["moment"]  # Eqs. B-1/B-2
    m_der = theory.deresiewicz_moment(beta, Fn, a, mu, G)  # Eq. 4-4 (= Eq. B-3) inverted
    win = m_lub / scale <= 0.6
    win_d = beta <= 3.0 * mu * Fn / (8.0 * G * a * a)
    return {
        "series": {"twist_angle": beta.tolist(), "twisting_moment": moment.tolist(), "moment_lubkin": m_lub.tolist(),
                   "moment_deresiewicz": m_der.tolist(), "normal_force": np.asarray(normal_force).tolist()},
        "rms_vs_lubkin": rms_rel(moment[win], m_lub[win], scale),
        "rms_vs_deresiewicz": rms_rel(moment[win_d], m_der[win_d], scale),
    }


def twist_chart(record: dict, path, Fn: float, a: float, scale: float, ylabel: str, title: str) -> Path:
    """Moment-twist chart (Fig. 4-5, Fig. B-5): the moments divided by ``scale``, and their
    difference from Lubkin's exact solution in units of mu F_N a (``Fn`` in N, ``a`` in m)."""
    s, sc, mu = record["series"], record["scalars"], record["params"]["mu"]
    b = np.asarray(s["twist_angle"])
    m, m_lub = np.asarray(s["twisting_moment"]), np.asarray(s["moment_lubkin"])
    return curve_chart(
        path, b,
        [Curve(m_lub / scale, "k-", "Lubkin (exact, Eqs. B-1/B-2)"),
         Curve(np.asarray(s["moment_deresiewicz"]) / scale, "b--", "Deresiewicz, Eq. 4-4 = Eq. B-3"),
         Curve(m / scale, "r.", f"uFE, MR = {record['params']['mr']}", {"ms": 3})],
        [Curve((m - m_lub) / (mu * Fn * a), "r-", "uFE - Lubkin")],
        hlines=[(3 * np.pi / 16 * mu * Fn * a / scale, "full slip (3 pi / 16) mu F_N a")],
        xlabel="twist angle beta (rad)", ylabel=ylabel, title=title, error_ylabel="(M_T - M_Lubkin) / (mu F_N a) (%)",
        error_title=f"RMS vs Lubkin {100 * sc['rms_vs_lubkin']:.2f} %, vs Deresiewicz "
                    f"{100 * sc['rms_vs_deresiewicz']:.2f} %")


def plot(record: dict, path) -> Path:
    """Moment-twist chart like Fig. 4-5 (normalised by mu F_N a)."""
    sc, pr = record["scalars"], record["params"]
    return twist_chart(record, path, pr["Fn"], pr["contact_radius"], pr["mu"] * pr["Fn"] * pr["contact_radius"],
                       "M_T / (mu F_N a)", f"F_N = {pr['Fn']} N: full-slip error {100 * sc['full_slip_rel_error']:.2f} %")


CASE = Case(
    "torsion", TorsionParams, run_torsion,
    options=("E", "nu", "R", "mu", "Fn", "mr", "h_contact", "r_core", "twist_ratio", "twist_periods"),
    plot=plot, help="twisting at constant F_N vs Deresiewicz and Lubkin (Fig. 4-5)",
    summary="torsion: end moment {full_slip_moment:.4e} N m vs full slip {full_slip_moment_theory:.4e} ({full_slip_rel_error:.2f %}), "
            "RMS vs Lubkin {rms_vs_lubkin:.2f %}, vs Deresiewicz {rms_vs_deresiewicz:.2f %}, KE/IE "
            "{max_kinetic_to_internal:.2f %}, wall {wall_s:.1f} s",
    description=__doc__)
