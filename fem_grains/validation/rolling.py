"""Validation case ``rolling``: rolling moment-angle at constant normal force (ch. 4.2.5, Fig. 4-6).

An elastic sphere, held by a fixed rigid core (App. B, Fig. B-3), is pressed by a rigid
frictional platen to F_N = 70 N (approach, then a servo) and the platen is then rolled over
it: in the sphere's frame a flat rolling on a sphere is a plane that turns by the roll angle
theta about an axis through the sphere's centre, its material turning about the current
contact point (pure rolling), :class:`~fem_grains.solver.boundaries.rolling.RollingPlane`. Rolling the
sphere itself (rotating the core) would spin the whole sphere at finite angle, which the
small-strain solver cannot do and whose inertia would load the contact dynamically; holding the
sphere and rolling the massless platen is the same contact problem (as in ``torsion``).

What is compared with Johnson's creep model (Eqs. 4-5/4-6): in his theory rolling without creep
transmits no traction, so a rolling moment needs creep. The platen's material is moved, in addition to the
rolling, by ``xi R theta`` along the rolling direction (a constant creep ratio xi, the relative
surface speed of Johnson's steady rolling). Starting from rest the traction Q grows as the
contact rolls and reaches the steady value of Johnson's theory once the contact has rolled over
about its diameter 2a. The rolling moment about the sphere's centre is M_R = Q (R - delta_n)
(plus the small moment of an off-centre pressure). The case runs several creep ratios and
compares, against the roll angle, M_R with Johnson's steady moment (R - delta_n) Q_J(xi),
Q_J from Eq. 4-5 inverted (:func:`fem_grains.theory.johnson_creep_force`), where the contact
has rolled at least ``steady_contacts`` a.

Johnson's Eq. 4-5 as printed in the thesis, eps0 = 3 mu F_N (4 - 3 nu) / (16 G a^2), is for
two identical elastic bodies (both surfaces strain). One elastic sphere on a rigid platen has
half that creep at the same traction: eps0 = 3 mu F_N (4 - 3 nu) / (32 G a^2), i.e. Eq. 4-5
with 2 G, which is what is compared (a is the same for the sphere pair and the sphere on a
plate at equal F_N, Eq. 6-1 with R_eff = R/2 and E* halved). The theory ignores the
normal-tangential coupling of an elastic sphere on a rigid flat (Dundurs beta = 0.36 at
nu = 0.22), which the FE includes (cf. the ``mindlin`` case), and terms of order delta_n / R
(the contact travels over a curved surface); both are of the order of eps0 here (see
docs/contact_cases.md). ``free_rolling_creep`` reports the creep at which the FE's steady
traction changes sign (0 in Johnson's theory).

Model: the half sphere z >= 0 (z = 0 a symmetry plane containing the rolling direction), the
contact starts at (R, 0, 0), the platen rolls about the z axis; the track of the contact is
refined to ``h_contact``. Errors: RMS of (M_R - M_J) / (mu F_N R) over the steady windows of all
creep ratios (``max_rel_error``); the steady traction of each ratio against mu F_N.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.contact_common import ContactSphereParams, validate_core, validate_friction
from fem_grains.validation.framework import (Case, energy_residual, make_record, override, param, params_record, pyplot,
                                             validate_fields)


@dataclass
class RollingParams(ContactSphereParams):
    """Inputs (SI units): those of :class:`ContactSphereParams` (Table 4-1 material; F_N 70 N, ch. 4.2.5) and

    Attributes
    ----------
    r_core
        Radius of the rigid core (m); default R / 2 (with R / 4, as in ``torsion``, the sphere
        rocks on its core with a period of about 10 transit times, which the roll excites:
        kinetic energy 100 times larger and the traction oscillating by +-40 %; the shell under
        the contact is still 5.8 a thick at 70 N).
    creep_ratios
        Creep ratios xi in units of the single-body full-slip creep
        eps0 = 3 mu F_N (4 - 3 nu) / (32 G a^2) (one run each).
    roll_contacts
        Rolling distance R theta_end in units of a.
    steady_contacts
        Rolling distance (in a) beyond which the traction is compared with the steady theory.
    roll_periods
        The rolling phase in wave transit times 2R/c_d.
    """

    Fn: float = override(ContactSphereParams, "Fn", 70.0)
    r_core: float | None = param(None, "rigid core radius (m); default R/2", unit="length")
    creep_ratios: tuple[float, ...] = param((0.1, 0.25, 0.5), "creep ratios / (3 mu F_N (4 - 3 nu) / (32 G a^2)), "
                                            "one roll each", check="positive")
    roll_contacts: float = param(3.5, "rolling distance / a", check="positive")
    steady_contacts: float = param(2.5, check="positive")
    roll_periods: float = param(40.0, "roll phase / (2R/c_d)", check="positive")
    n_records: int = 100

    def validate(self) -> None:
        validate_fields(self, "rolling")
        validate_friction(self.mu, "no traction")
        validate_core(self.r_core, self.R)
        xi = np.asarray(self.creep_ratios, dtype=float)
        if xi.ndim != 1 or xi.size == 0 or not np.all(np.isfinite(xi)) or np.any(xi <= 0):
            raise InputError(f"creep_ratios must be a non-empty list of numbers > 0, got {self.creep_ratios}")
        if not (0 < self.steady_contacts < self.roll_contacts):
            raise InputError(f"need 0 < steady_contacts < roll_contacts, got {self.steady_contacts}, {self.roll_contacts}")
        a = self.hertz()[0]
        if self.roll_contacts * a / self.R > 1.0:
            raise InputError(f"roll_contacts = {self.roll_contacts} rolls the contact over more than 1 rad")

    @property
    def core(self) -> float:
        return self.r_core if self.r_core is not None else 0.5 * self.R

    @property
    def shear_modulus(self) -> float:
        return self.E / (2.0 * (1.0 + self.nu))

    def creep_scale(self) -> float:
        """Single-body full-slip creep eps0 = 3 mu F_N (4 - 3 nu) / (32 G a^2) (Eq. 4-5 with 2 G)."""
        a = self.hertz()[0]
        return 3.0 * self.mu * self.Fn * (4.0 - 3.0 * self.nu) / (32.0 * self.shear_modulus * a * a)  # Eq. 4-5


def track_sphere_arrays(R: float, mr: float, h_contact: float, a: float, phi_end: float):
    """Half sphere z >= 0 refined along the equator arc from angle -2a/R to phi_end + 2a/R."""
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres

    phi = np.arange(-2.0 * a / R, phi_end + 2.0 * a / R + 1e-12, 0.5 * a / R)
    pts = tuple((R * math.cos(f), R * math.sin(f), 0.0) for f in phi)
    refine = Refinement(pts, h_contact, 1.5 * a)
    x, cells, _ = mesh_spheres([SphereSpec(R, mr, part="half", refine=refine)])
    return x, cells, np.ones(len(cells), np.int32)


def free_rolling_creep(creep: np.ndarray, traction: np.ndarray) -> float | None:
    """Creep ratio at which the steady traction changes sign (linear interpolation), or None.

    Johnson's theory has Q = 0 at zero creep; a model with normal-tangential coupling or
    curvature effects rolls freely at a non-zero creep, and this is that offset.

    Parameters
    ----------
    creep, traction
        Creep ratios (-) and steady tractions (N) of the runs, same length.
    """
    c, q = np.asarray(creep, dtype=float), np.asarray(traction, dtype=float)
    order = np.argsort(c)
    c, q = c[order], q[order]
    k = np.nonzero(np.sign(q[:-1]) * np.sign(q[1:]) < 0)[0]
    if k.size == 0:
        return None
    i = int(k[0])
    return float(c[i] - q[i] * (c[i + 1] - c[i]) / (q[i + 1] - q[i]))


def _one_roll(p: RollingParams, mbm, xi: float, a: float, dn: float, progress: bool, out_dir) -> dict:
    """One run at creep ratio ``xi`` (absolute): its series and energies."""
    from fem_grains.solver.boundaries import RigidCore, RollingPlane
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver import build_model
    from fem_grains.analysis.energy import max_kinetic_to_internal
    from fem_grains.validation.contact_common import smooth

    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    model = build_model(mbm, {1: mat})
    T = 2.0 * p.R / mat.wave_speed
    t_app, t1 = p.approach_periods * T, (p.approach_periods + p.hold_periods) * T
    t_end = t1 + p.roll_periods * T
    theta_end = p.roll_contacts * a / p.R

    def roll(t: float) -> float:
        return theta_end * smooth(t, t1, t_end)

    def creep(t: float) -> float:
        return xi * p.R * roll(t)

    top = RollingPlane("top", (p.R, 0.0, 0.0), (-1.0, 0.0, 0.0), approach=dn, t_approach=t_app,
                       normal_force=p.Fn, k_servo=1.5 * p.Fn / dn, tau=2.0 * T, center=(0.0, 0.0, 0.0),
                       axis=(0.0, 0.0, 1.0), roll=roll, creep=creep, penalty_scale=p.penalty_scale,
                       reach=p.R * (1.0 - math.cos(theta_end + 3.0 * a / p.R)) + 3.0 * dn,
                       mu=p.mu, tangential_scale=p.tangential_scale)
    core = RigidCore("core", (0.0, 0.0, 0.0), r_core=p.core)
    solver = ExplicitSolver(model, [top, core], [Symmetry(2)], Settings(), travel=2 * dn)
    solver.prepare()
    hist = solver.run(t_end, n_records=p.n_records, out_dir=out_dir, progress=progress, label=f"rolling xi={xi:.3g}")
    t = hist.array("t")
    sel = t >= t1
    en = solver.energies
    return {
        "theta": hist.array("top_roll")[sel],
        "moment": -hist.array("top_moment")[sel],  # moment of the platen on the sphere about its centre
        "moment_contact": -hist.array("top_moment_contact")[sel],
        "Q": -hist.array("top_tforce")[sel],  # traction on the sphere along the rolling direction
        "fn": hist.array("top_force")[sel],
        "dn": hist.array("top_disp")[sel],
        "friction": en.friction,
        "ke": max_kinetic_to_internal(hist, t >= t_app),
        "residual": energy_residual(en),
        "report": solver.report(),
    }


def run_rolling(p: RollingParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True) -> dict:
    """Run the case (one roll per creep ratio) and return the validation record."""
    from fem_grains import theory
    from fem_grains.validation.contact_common import build_mesh, rms_rel

    p.validate()
    t0 = time.perf_counter()
    a, dn = p.hertz()
    G = p.shear_modulus
    eps0 = p.creep_scale()
    theta_end = p.roll_contacts * a / p.R
    mbm = build_mesh(comm, lambda: track_sphere_arrays(p.R, p.mr, p.contact_size, a, theta_end))
    scale_m = p.mu * p.Fn * p.R
    series: dict[str, list] = {k: [] for k in ("roll_angle", "rolling_moment", "rolling_moment_johnson",
                                               "rolling_moment_contact", "tangential_force",
                                               "tangential_force_johnson", "creep_ratio", "normal_force")}
    steady_q, steady_qj, per_rms, ke, res, fric, reports = [], [], [], [], [], [], []
    err_all, fn_dev = [], 0.0
    for xi_rel in p.creep_ratios:
        xi = float(xi_rel) * eps0
        r = _one_roll(p, mbm, xi, a, dn, progress, out_dir)
        # Eq. 4-5 inverted, one elastic body on a rigid flat (2 G in the pair formula)
        qj = abs(float(theory.johnson_creep_force(xi, p.Fn, a, p.mu, 2.0 * G, p.nu, "x")))
        arm = p.R - r["dn"]  # lever of the traction about the centre
        mj = qj * arm
        win = p.R * r["theta"] >= p.steady_contacts * a
        err_all.append((r["moment"][win] - mj[win]) / scale_m)
        per_rms.append(rms_rel(r["moment"][win], mj[win], scale_m))
        steady_q.append(float(np.mean(r["Q"][win])))
        steady_qj.append(qj)
        fn_dev = max(fn_dev, float(np.max(np.abs(r["fn"] / p.Fn - 1.0))))
        ke.append(r["ke"])
        res.append(r["residual"])
        fric.append(r["friction"])
        reports.append(r["report"])
        n = len(r["theta"])
        series["roll_angle"] += r["theta"].tolist()
        series["rolling_moment"] += r["moment"].tolist()
        series["rolling_moment_johnson"] += mj.tolist()
        series["rolling_moment_contact"] += r["moment_contact"].tolist()
        series["tangential_force"] += r["Q"].tolist()
        series["tangential_force_johnson"] += [qj] * n
        series["creep_ratio"] += [xi] * n
        series["normal_force"] += r["fn"].tolist()
    e = np.concatenate(err_all)
    rms = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
    q_err = [(q - qj) / (p.mu * p.Fn) for q, qj in zip(steady_q, steady_qj)]
    return make_record(
        "rolling",
        params_record(p, creep_ratios=list(p.creep_ratios), h_contact=p.contact_size, r_core=p.core,
                      contact_radius=a, delta_n=dn, G=G, creep_full_slip=eps0, creep_full_slip_pair_eq_4_5=2.0 * eps0,
                      theta_end=theta_end,
                      compared="rolling moment about the sphere centre M_R(theta) at constant creep ratio xi vs "
                               "Johnson's steady M_J = (R - delta_n) Q_J(xi), Eq. 4-5 inverted with 2G (one elastic "
                               "body on a rigid flat), where R theta >= steady_contacts * a"),
        rms, time.perf_counter() - t0, series=series,
        scalars={
            "rms_moment_vs_johnson": rms,
            "rms_moment_vs_johnson_per_creep": per_rms,
            "creep_ratio": [float(x) * eps0 for x in p.creep_ratios],
            "steady_tangential_force": steady_q,
            "steady_tangential_force_johnson": steady_qj,
            "steady_tangential_force_rel_error": q_err,
            "free_rolling_creep": free_rolling_creep(np.asarray(p.creep_ratios) * eps0, steady_q),
            "full_slip_moment": p.mu * p.Fn * (p.R - dn),
            "contact_radius": a,
            "normal_force_rel_dev_max": fn_dev,
            "frictional_dissipation": fric,
            "max_kinetic_to_internal": float(max(ke)),
            "energy_balance_residual": float(max(res)),
        },
        solver=reports[0],
    )


def plot(record: dict, path) -> Path:
    """Rolling moment-angle chart like Fig. 4-6 (normalised by mu F_N R), and Q vs creep."""
    plt = pyplot()

    from fem_grains import theory
    from fem_grains.analysis.plots import save_figure

    s, sc, pr = record["series"], record["scalars"], record["params"]
    scale = pr["mu"] * pr["Fn"] * pr["R"]
    th = np.asarray(s["roll_angle"])
    xi = np.asarray(s["creep_ratio"])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, x in enumerate(sc["creep_ratio"]):
        m = np.isclose(xi, x)
        c = f"C{k}"
        ax.plot(th[m], np.asarray(s["rolling_moment"])[m] / scale, ".", color=c, ms=3,
                label=f"uFE, xi = {x:.2e}")
        ax.plot(th[m], np.asarray(s["rolling_moment_johnson"])[m] / scale, "-", color=c, lw=0.8)
    ax.axvline(pr["steady_contacts"] * pr["contact_radius"] / pr["R"], color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("roll angle theta (rad)")
    ax.set_ylabel("M_R / (mu F_N R)")
    ax.set_title(f"F_N = {pr['Fn']} N, MR = {pr['mr']}: lines Johnson steady (Eq. 4-5), "
                 f"RMS {100 * sc['rms_moment_vs_johnson']:.2f} %", fontsize=9)
    ax.legend(fontsize=8)
    eps0 = pr["creep_full_slip"]
    e = np.linspace(0.0, 1.2 * eps0, 200)
    q = theory.johnson_creep_force(e, pr["Fn"], pr["contact_radius"], pr["mu"], 2.0 * pr["G"], pr["nu"], "x")
    qp = theory.johnson_creep_force(e, pr["Fn"], pr["contact_radius"], pr["mu"], pr["G"], pr["nu"], "x")
    muf = pr["mu"] * pr["Fn"]
    bx.plot(e, np.abs(q) / muf, "k-", label="Johnson, one elastic body (Eq. 4-5, 2G)")
    bx.plot(e, np.abs(qp) / muf, "k--", lw=0.8, label="Eq. 4-5 as printed (two identical spheres)")
    bx.plot(sc["creep_ratio"], np.asarray(sc["steady_tangential_force"]) / muf, "ro", label="uFE steady")
    bx.set_xlabel("creep ratio xi")
    bx.set_ylabel("Q / (mu F_N)")
    bx.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


def summary_line(record: dict) -> str:
    sc = record["scalars"]
    q = ", ".join(f"{100 * e:+.1f}" for e in sc["steady_tangential_force_rel_error"])
    return (f"rolling: RMS (M_R - M_Johnson)/(mu F_N R) {100 * sc['rms_moment_vs_johnson']:.2f} %, steady Q - Q_J "
            f"[{q}] % of mu F_N, F_N dev {100 * sc['normal_force_rel_dev_max']:.2f} %, KE/IE "
            f"{100 * sc['max_kinetic_to_internal']:.2f} %, wall {record['wall_s']:.1f} s")


CASE = Case(
    "rolling", RollingParams, run_rolling,
    options=("E", "nu", "R", "mu", "Fn", "mr", "h_contact", "r_core", "creep_ratios", "roll_contacts",
             "roll_periods"),
    plot=plot, summary=summary_line, help="rolling with creep at constant F_N vs Johnson (Fig. 4-6)",
    description=__doc__)
