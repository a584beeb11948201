"""Validation case ``torsion_appB_plastic``: App. B.3, torsion of an elastic-plastic sphere (Figs. B-7 to B-9).

The App. B sphere (D = 2.2 mm, E = 63 GPa, nu = 0.3, mu = 0.22, rigid core of radius R/4, Fig.
B-3) is given J2 plasticity with isotropic linear hardening (Table B-2: yield 100 MPa, hardening
modulus E_t = 20 GPa). A servo (:class:`~fem_grains.solver.boundaries.servo.ServoPlane`) holds the normal
force of the rigid frictional platen at 95 N (the thesis found its 47 um approach by trial and
error), then the platen is twisted by 0.04 rad. The same run is made with the elastic sphere at
the same servo force, each on a mesh refined for its own contact radius (the model and the
run are :func:`fem_grains.validation.torsion_appB.simulate_appb`).

Reported: the contact radii (thesis: 149 um elastic, 319 um plastic, "nearly doubled"; Hertz
gives 104 um for the elastic sphere at 95 N), the twisting moments (thesis: plastic about 2.5 times
elastic), and the normalised moment M_T / (mu F_N a) against the normalised twist
G a^2 beta / (mu F_N) with Deresiewicz's Eq. B-3 (Fig. B-9), a being the measured contact radius.

Table B-2's "hardening modulus" is read, by default, as the elastic-plastic tangent E_t (slope
of stress against total strain after yield, ``bilinear_hardening``: plastic modulus H = E E_t /
(E - E_t) = 29.3 GPa); ``hardening_reading="plastic"`` reads it as H = 20 GPa instead.

The contact radius is measured from the platen's active nodes: the midpoint between the outermost
node carrying a contact force and the nearest surface node beyond it without one (error below
half the element size at the contact). ``max_rel_error`` is the RMS of the plastic run's
(M - M_Deresiewicz) / (mu F_N a) over Eq. B-3's range (M_T <= 2/3 mu F_N a).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.framework import (Case, energy_residual, make_record, override, param, params_record, pyplot,
                                             save_with_energies)
from fem_grains.validation.torsion_appB import TorsionAppBParams, simulate_appb

@dataclass
class TorsionAppBPlasticParams(TorsionAppBParams):
    """App. B.3 inputs (SI units).

    Attributes
    ----------
    Fn
        Servo target normal force, N (95 N).
    yield_stress, hardening_modulus
        Table B-2: 100 MPa, 20 GPa.
    hardening_reading
        ``"tangent"``: ``hardening_modulus`` is the elastic-plastic tangent E_t; ``"plastic"``:
        it is the plastic modulus H = d sigma_y / d eps_p.
    plastic_radius_factor
        Expected plastic contact radius in units of the Hertz one (mesh refinement only).
    h_contact_plastic
        Element size at the plastic contact (m); default a_est / 8.

    Both runs first advance the platen by the Hertz approach at ``Fn`` (a lower bound for the
    plastic sphere, which is softer in loading), then the servo (stiffness 1.5 F_N / delta_Hertz,
    time constant 2 transit times) brings the force to ``Fn`` during the hold.
    """

    case_name = "torsion_appB_plastic"  # named in error messages (a class attribute, not a field)
    Fn: float = override(TorsionAppBParams, "Fn", 95.0, "servo normal force (N)")
    yield_stress: float = param(100e6, "initial yield stress", unit="pressure", check="positive")
    hardening_modulus: float = param(20e9, "Table B-2 E_t", unit="pressure", check="nonneg")
    hardening_reading: str = param("tangent", "E_t as the elastic-plastic tangent (default) or as the plastic modulus",
                                   choices=("tangent", "plastic"))
    plastic_radius_factor: float = 1.5
    hold_periods: float = override(TorsionAppBParams, "hold_periods", 24.0)
    h_contact_plastic: float | None = param(None, "element size at the plastic contact (m)", unit="length",
                                            check="positive")

    def validate(self) -> None:
        super().validate()
        if not (self.hardening_modulus < self.E):
            raise InputError(f"hardening_modulus must be in [0, E), got {self.hardening_modulus}")
        if not (1.0 <= self.plastic_radius_factor < 10.0):
            raise InputError(f"plastic_radius_factor must be in [1, 10), got {self.plastic_radius_factor}")

    def elastic_hertz(self) -> tuple[float, float]:
        """Hertz contact radius and approach at ``Fn`` (m)."""
        from fem_grains import theory

        a = float(theory.hertz_contact_radius(self.Fn, self.R, self.E, self.nu))
        return a, a * a / self.R

    def plastic_estimate(self) -> float:
        """Expected plastic contact radius (m), for the mesh refinement."""
        return self.plastic_radius_factor * self.elastic_hertz()[0]

    @property
    def plastic_contact_size(self) -> float:
        return self.h_contact_plastic if self.h_contact_plastic is not None else self.plastic_estimate() / 8.0

    @property
    def elastic_contact_size(self) -> float:
        return self.h_contact if self.h_contact is not None else self.elastic_hertz()[0] / 8.0

    def material(self):
        """The J2 sphere of Table B-2."""
        from fem_grains.solver.materials.hardening import bilinear_hardening, linear_hardening
        from fem_grains.solver.materials import J2Plastic

        if self.hardening_reading == "tangent":
            curve = bilinear_hardening(self.yield_stress, self.E, self.hardening_modulus, name="sphere")
        else:
            curve = linear_hardening(self.yield_stress, self.hardening_modulus, name="sphere")
        return J2Plastic(self.E, self.nu, self.rho, curve, name="sphere")


def measured_contact_radius(solver, platen) -> float:
    """Contact radius (m) about the platen axis from its active nodes (module docstring)."""
    x = solver.model.x0.reshape(-1, 3)[platen.nodes] + solver.u.array.reshape(-1, 3)[platen.nodes]
    d = x - platen.position(solver.t)
    r = np.linalg.norm(d - np.outer(d @ platen.normal, platen.normal), axis=1)
    active = platen.pressure_area > 0
    comm = solver.comm
    r_in = comm.allreduce(float(r[active].max()) if np.any(active) else 0.0, op=MPI.MAX)
    beyond = r[~active & (r > r_in)]
    r_out = comm.allreduce(float(beyond.min()) if beyond.size else np.inf, op=MPI.MIN)
    return r_in if not np.isfinite(r_out) else 0.5 * (r_in + r_out)


def _one_run(p: TorsionAppBPlasticParams, material, a_mesh, h, approach, comm, out_dir, progress, label) -> dict:
    from fem_grains.analysis.energy import max_kinetic_to_internal

    solver, hist, t_app, t1 = simulate_appb(p, material, a_mesh, h, approach, p.Fn, comm, out_dir, progress, label)
    t = hist.array("t")
    sel = t >= t1
    en = solver.energies
    return {
        "twist_angle": hist.array("top_spin")[sel],
        "moment": hist.array("top_moment_z")[sel],
        "normal_force": hist.array("top_force")[sel],
        "approach": float(hist.array("top_disp")[sel][0]),
        "contact_radius": measured_contact_radius(solver, solver.interactions[0]),
        "plastic": en.plastic, "friction": en.friction,
        "residual": energy_residual(en),
        "ke": max_kinetic_to_internal(hist, t >= t_app), "history": {k: list(v) for k, v in hist.columns.items()},
        "solver": solver.report(),
    }


def run_torsion_appb_plastic(p: TorsionAppBPlasticParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None,
                             progress: bool = True) -> dict:
    """Run the elastic and the elastic-plastic sphere at the servo force and return the record.

    Returns
    -------
    dict
        ``{"case", "params", "max_rel_error", "wall_s", "series", "scalars", "energies", "solver"}``;
        series and scalars as in the module docstring and docs/plasticity_cases.md.
    """
    from fem_grains import theory
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.validation.contact_common import rms_rel

    p.validate()
    t0 = time.perf_counter()
    G = p.E / (2.0 * (1.0 + p.nu))
    a_h, dn_h = p.elastic_hertz()
    a_pe = p.plastic_estimate()
    out_el = None if out_dir is None else Path(out_dir) / "elastic"
    out_pl = None if out_dir is None else Path(out_dir) / "plastic"
    el = _one_run(p, LinearElastic(p.E, p.nu, p.rho, name="sphere"), a_h, p.elastic_contact_size, dn_h, comm,
                  out_el, progress, "appB_elastic")
    pl = _one_run(p, p.material(), a_pe, p.plastic_contact_size, dn_h, comm, out_pl,
                  progress, "appB_plastic")
    beta = pl["twist_angle"]
    # the elastic run records at the same times (same transit time, phases, n_records)
    m_el = np.interp(beta, el["twist_angle"], el["moment"])
    norm = {}
    for key, r in (("elastic", el), ("plastic", pl)):
        Fn, a = float(np.mean(r["normal_force"])), r["contact_radius"]
        m = r["moment"] / (p.mu * Fn * a)
        x = G * a * a * r["twist_angle"] / (p.mu * Fn)  # normalised twist of Eq. B-3
        m_der = theory.deresiewicz_moment(r["twist_angle"], Fn, a, p.mu, G) / (p.mu * Fn * a)  # Eq. B-3 inverted
        win = x <= 3.0 / 8.0  # Eq. B-3 holds up to M_T = 2/3 mu F_N a, i.e. G a^2 beta / (mu F_N) = 3/8
        norm[key] = {"Fn": Fn, "a": a, "m": m, "x": x, "m_der": m_der,
                     "rms": rms_rel(m[win], m_der[win], 1.0) if np.any(win) else float("nan")}
    m_end_el, m_end_pl = float(el["moment"][-1]), float(pl["moment"][-1])
    return make_record(
        "torsion_appB_plastic",
        params_record(p, G=G, h_contact_elastic=p.elastic_contact_size, h_contact_plastic=p.plastic_contact_size,
                      r_core=p.core, contact_radius_hertz=a_h, contact_radius_plastic_estimate=a_pe,
                      approach_phase1=dn_h, plastic_modulus=float(p.material().hardening.slopes[0])),
        norm["plastic"]["rms"], time.perf_counter() - t0,
        series={
            "twist_angle": beta.tolist(),
            "twisting_moment_elastic": m_el.tolist(),
            "twisting_moment_plastic": pl["moment"].tolist(),
            "normal_force_elastic": np.interp(beta, el["twist_angle"], el["normal_force"]).tolist(),
            "normal_force_plastic": pl["normal_force"].tolist(),
            "normalised_twist_elastic": norm["elastic"]["x"].tolist(),
            "normalised_moment_elastic": norm["elastic"]["m"].tolist(),
            "normalised_twist_plastic": norm["plastic"]["x"].tolist(),
            "normalised_moment_plastic": norm["plastic"]["m"].tolist(),
        },
        scalars={
            "normal_force": norm["plastic"]["Fn"],
            "normal_force_elastic": norm["elastic"]["Fn"],
            "normal_force_rel_dev_max": float(max(np.max(np.abs(r["normal_force"] / p.Fn - 1.0)) for r in (el, pl))),
            "contact_radius_elastic": el["contact_radius"],
            "contact_radius_plastic": pl["contact_radius"],
            "contact_radius_hertz": a_h,
            "contact_radius_ratio": pl["contact_radius"] / el["contact_radius"],
            "approach_elastic": el["approach"],
            "approach_plastic": pl["approach"],
            "moment_at_end_elastic": m_end_el,
            "moment_at_end_plastic": m_end_pl,
            "moment_ratio": m_end_pl / m_end_el,
            "full_slip_moment_hertz_elastic": float(theory.full_slip_moment(norm["elastic"]["Fn"], el["contact_radius"], p.mu)),
            "full_slip_moment_uniform_plastic": 2.0 / 3.0 * p.mu * norm["plastic"]["Fn"] * pl["contact_radius"],
            "rms_vs_deresiewicz_elastic": norm["elastic"]["rms"],
            "rms_vs_deresiewicz_plastic": norm["plastic"]["rms"],
            "energy_balance_residual": pl["residual"],
            "energy_balance_residual_elastic": el["residual"],
            "plastic_dissipation": pl["plastic"],
            "friction_dissipation": pl["friction"],
            "friction_dissipation_elastic": el["friction"],
            "max_kinetic_to_internal": max(el["ke"], pl["ke"]),
        },
        energies={"elastic": el["history"], "plastic": pl["history"]},
        solver={"elastic": el["solver"], "plastic": pl["solver"]},
    )


def plot(record: dict, path) -> Path:
    """Figs. B-7 (moment-twist), B-8 (normalised moment) and B-9 (against Eq. B-3), and the energy chart."""
    plt = pyplot()

    s, sc = record["series"], record["scalars"]
    b = np.asarray(s["twist_angle"])
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
    ax = axs[0]
    ax.plot(b, np.asarray(s["twisting_moment_elastic"]) * 1e3, "b.-", ms=3, label="elastic")
    ax.plot(b, np.asarray(s["twisting_moment_plastic"]) * 1e3, "r.-", ms=3, label="elastic-plastic")
    ax.set_xlabel("twist angle beta (rad)")
    ax.set_ylabel("twisting moment M_T (N mm)")
    ax.set_title(f"Fig. B-7: F_N = {sc['normal_force']:.1f} N, M_pl / M_el = {sc['moment_ratio']:.2f} "
                 "(thesis 2.5)", fontsize=9)
    ax.legend()
    ax = axs[1]
    G, mu = record["params"]["G"], record["params"]["mu"]
    for key, c in (("elastic", "b"), ("plastic", "r")):
        a, fn = sc[f"contact_radius_{key}"], sc["normal_force" if key == "plastic" else "normal_force_elastic"]
        # each run's own twist: the normalised twist G a^2 beta / (mu F_N) of Eq. B-3 undone
        beta = np.asarray(s[f"normalised_twist_{key}"]) * mu * fn / (G * a * a)
        ax.plot(beta, np.asarray(s[f"normalised_moment_{key}"]), c + ".-", ms=3, label=f"{key}, a = {a * 1e6:.0f} um")
    ax.set_xlabel("twist angle beta (rad)")
    ax.set_ylabel("M_T / (mu F_N a)")
    ax.set_title(f"Fig. B-8: a_pl / a_el = {sc['contact_radius_ratio']:.2f} (thesis 319/149 = 2.14)", fontsize=9)
    ax.legend()
    ax = axs[2]
    m = np.linspace(0.0, 2.0 / 3.0, 200)
    root = np.sqrt(1.0 - 1.5 * m)
    ax.plot((1.0 - root) * (3.0 - root) / 8.0, m, "k-", label="Deresiewicz, Eq. B-3")
    for key, c in (("elastic", "b"), ("plastic", "r")):
        ax.plot(s[f"normalised_twist_{key}"], s[f"normalised_moment_{key}"], c + ".", ms=3,
                label=f"{key} (RMS {100 * sc[f'rms_vs_deresiewicz_{key}']:.1f} %)")
    ax.set_xlim(0.0, 1.2)
    ax.set_xlabel("G a^2 beta / (mu F_N)")
    ax.set_ylabel("M_T / (mu F_N a)")
    ax.set_title("Fig. B-9", fontsize=9)
    ax.legend()
    fig.tight_layout()
    return save_with_energies(fig, path, record, "torsion_appB_plastic: energies of the half sphere (one contact)")


CASE = Case(
    "torsion_appB_plastic", TorsionAppBPlasticParams, run_torsion_appb_plastic,
    options=("mr", "h_contact", "h_contact_plastic", "Fn", "yield_stress", "hardening_modulus", "hardening_reading",
             "beta_end", "r_core"),
    plot=plot, help="App. B.3: elastic vs elastic-plastic sphere twisted at 95 N (Figs. B-7 to B-9)",
    summary="torsion_appB_plastic: F_N {normal_force:.1f} N, a {contact_radius_elastic:.0f um} -> {contact_radius_plastic:.0f um} "
            "(x{contact_radius_ratio:.2f}), end moment {moment_at_end_elastic:.3e} -> {moment_at_end_plastic:.3e} N m "
            "(x{moment_ratio:.2f}), RMS vs Eq. B-3 {rms_vs_deresiewicz_elastic:.1f %} / {rms_vs_deresiewicz_plastic:.1f %}, "
            "energy residual {energy_balance_residual:.2e}, wall {wall_s:.1f} s",
    description=__doc__)
