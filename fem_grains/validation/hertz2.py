"""Validation case ``hertz2``: two identical elastic spheres pressed together (thesis Fig. 4-1).

By symmetry the contact plane of two identical spheres stays flat and frictionless, so each
sphere behaves like one sphere on a rigid plate with half the approach: the two-sphere force
at total approach 2 delta equals the ``hertz`` (sphere-on-plate) force at delta, and Hertz's
two-sphere formula (Eq. 4-2 with R* = R/2, E* = E / (2 (1 - nu^2))) gives the same number.

Model: one octant (x, y >= 0) of each sphere, meeting at the origin; the lower sphere's equator
z = -R is a symmetry plane (fixed u_z), the upper sphere's equator z = +R is tied to a rigid
plate (:class:`~fem_grains.solver.boundaries.rigid_core.RigidCore` in plane mode, u_z only) that moves down by
2 delta at constant speed. The spheres start a small gap g0 apart; the plate accelerates the upper
sphere smoothly to that speed while the gap closes (a smooth ramp through the contact would
accelerate the whole upper sphere as a rigid body during loading: its inertia force, about 20 %
of the final contact force at the default load time, would load the contact dynamically).
The kinetic energy ratio reported excludes the upper sphere's rigid translation. The spheres touch through
:class:`~fem_grains.solver.contact.body_contact.BodyContact` (node-to-surface both ways, mu = 0).

``max_rel_error`` is the largest |F_two-sphere(2 delta) / F_hertz(delta) - 1| over
[delta_min, delta_max], against the ``hertz`` case run on the same octant mesh (the acceptance
test of issue 3: within 2 %); ``--no-plate`` compares with Hertz's formula instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.validation.contact_common import H_CONTACT_HELP
from fem_grains.validation.framework import Case, Switch, energy_residual, make_record, override, param, params_record
from fem_grains.validation.hertz import HertzParams, force_chart


@dataclass
class Hertz2Params(HertzParams):
    """Inputs of ``hertz2`` (SI units); as :class:`HertzParams`, ``delta_*`` per contact.

    Attributes
    ----------
    contact_penalty_scale
        Penalty scale of the sphere-sphere contact (default: the platen's / 4, which gives the
        interface the same penalty compliance per contact as the platen of ``hertz``: two
        passes in parallel, shared by two contacts).
    mr
        Default 0.08 (quick); the ``hertz`` comparison uses the same mesh.
    """

    case_name = "hertz2"
    mr: float = override(HertzParams, "mr", 0.08)
    h_contact: float | None = override(HertzParams, "h_contact", None, H_CONTACT_HELP)
    penalty_scale: float = override(HertzParams, "penalty_scale", 4.0, "platen penalty scale (hertz run)")
    contact_penalty_scale: float | None = param(None, "sphere-sphere penalty scale", kind=float, check="positive")
    load_periods: float = override(HertzParams, "load_periods", 16.0, "loading time / (2R/c_d)")
    n_records: int = 60


def sphere_pair_arrays(p: HertzParams, gap: float = 0.0):
    """Mesh arrays of the two octants: lower sphere (body 2, centre (0, 0, -R)) and its mirror
    image, the upper sphere (body 1, centre (0, 0, R)); they touch at the origin."""
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres
    from fem_grains.validation.contact_common import mirror_z

    a_max = math.sqrt(p.R * p.delta_max)
    refine = Refinement(((0.0, 0.0, 0.0),), p.contact_size, 1.3 * a_max) if p.refine else None
    x, cells, _ = mesh_spheres([SphereSpec(p.R, p.mr, center=(0.0, 0.0, -p.R), part="octant", refine=refine)])
    xa, ca = mirror_z(x, cells, 0.5 * gap)
    x_all = np.concatenate([xa, x])
    cells_all = np.concatenate([ca, cells + len(xa)])
    body = np.concatenate([np.full(len(ca), 1, np.int32), np.full(len(cells), 2, np.int32)])
    return x_all, cells_all, body


def run_hertz2(p: Hertz2Params, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True,
               plate: bool = True, partition: str = "graph") -> dict:
    """Run the two-sphere case (and the ``hertz`` case on the same mesh); return the record.

    ``partition="body"`` puts each sphere on its own rank (under MPI: the contact crosses the
    rank boundary); see :func:`fem_grains.meshing.assembly.from_arrays`."""
    from fem_grains import theory
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.boundaries import RigidCore
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver import build_model
    from fem_grains.validation.contact_common import build_mesh

    p.validate()
    t0 = time.perf_counter()
    g0 = 0.5 * p.delta_max
    mbm = build_mesh(comm, lambda: sphere_pair_arrays(p, g0), partition=partition)
    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    model = build_model(mbm, {1: mat, 2: LinearElastic(p.E, p.nu, p.rho, name="sphere 2")})
    t_load = p.load_periods * 2.0 * p.R / mat.wave_speed
    d_tot = 2.0 * p.delta_max
    kc = p.contact_penalty_scale if p.contact_penalty_scale is not None else p.penalty_scale / 4.0
    contact = BodyContact("contact", mu=0.0, pairs=[(1, 2)], penalty_scale=kc,
                          force_axis=(0.0, 0.0, 1.0), force_factor=4.0)
    v0 = d_tot / t_load
    t_acc = 2.0 * g0 / v0

    def grip_motion(t: float) -> np.ndarray:
        # velocity v0 * smoothstep(t / t_acc) while the gap g0 closes, then constant
        s = min(t / t_acc, 1.0)
        z = v0 * t_acc * (s**3 - 0.5 * s**4) + v0 * max(t - t_acc, 0.0)
        return np.array([0.0, 0.0, -z])

    grip = RigidCore("grip", (0.0, 0.0, p.R + g0), plane=(2, p.R + g0), body=1, components=(2,),
                     translation=grip_motion, force_factor=4.0)
    settings = Settings(dt=p.dt, mass_scaling_dt=p.mass_scaling_dt)
    solver = ExplicitSolver(model, [contact, grip], [Symmetry(0), Symmetry(1), Symmetry(2, -p.R)], settings,
                            travel=d_tot)
    solver.prepare()
    up = np.flatnonzero(model.node_body[: model.n_owned] == 1)
    m_up = model.mass.reshape(-1, 3)[up, 0]
    ke_rigid = []

    def on_record(sol, rec):
        mom = comm.allreduce(m_up @ sol.v.array.reshape(-1, 3)[up])
        ke_rigid.append(0.5 * float(mom @ mom) / comm.allreduce(float(m_up.sum())))

    hist = solver.run(t_load + t_acc, n_records=p.n_records, on_record=on_record, out_dir=out_dir,
                      progress=progress, label="hertz2")
    wall2 = time.perf_counter() - t0
    # approach: the plate's prescribed motion less the mean stretch of its tie springs
    grip_f = -hist.array("grip_force_z")
    delta_tot = -hist.array("grip_disp_z") - g0
    nodes_k = comm.allreduce(float(np.sum(grip.k)))
    delta_tot = delta_tot - grip_f / 4.0 / max(nodes_k, 1e-300)
    delta = 0.5 * delta_tot
    force = hist.array("contact_force")
    f_two = theory.hertz_force(np.maximum(delta_tot, 0.0), p.R, p.E, p.nu, p.E, p.nu, R2=p.R)  # Eq. 4-2, two spheres
    in_range = (delta >= p.delta_min * (1 - 1e-9)) & (delta <= p.delta_max * (1 + 1e-9))
    rec_plate = None
    if plate:
        from fem_grains.validation.hertz import run_hertz

        rec_plate = run_hertz(HertzParams(**{k: v for k, v in asdict(p).items()
                                             if k in HertzParams.__dataclass_fields__}),
                              comm, out_dir=out_dir, progress=progress, reference=False)
        dp = np.asarray(rec_plate["series"]["delta"])
        fp = np.asarray(rec_plate["series"]["force"])
        f_cmp = np.interp(delta, dp, fp)
    else:
        f_cmp = f_two
    err = np.abs(force[in_range] / f_cmp[in_range] - 1.0)
    en = solver.energies
    a = theory.hertz_contact_radius(force[-1], p.R, p.E, p.nu, p.E, p.nu, R2=p.R) if force[-1] > 0 else 0.0
    return make_record(
        "hertz2", params_record(p, h_contact=p.contact_size, load_time=t_load, initial_gap=g0,
                                contact_penalty_scale=kc, Fn=float(force[-1])),
        float(err.max()) if err.size else float("nan"), time.perf_counter() - t0,
        series={
            "delta": delta.tolist(),
            "delta_total": delta_tot.tolist(),
            "force": force.tolist(),
            "force_plate": f_cmp.tolist() if plate else None,
            "force_theory": f_two.tolist(),
            "plate_force": grip_f.tolist(),
        },
        scalars={
            "max_rel_error_vs_hertz_formula": float(np.max(np.abs(force[in_range] / f_two[in_range] - 1.0))),
            "max_rel_error_plate_vs_hertz_formula": (float(rec_plate["scalars"]["max_rel_error_vs_hertz"])
                                                     if rec_plate else None),
            "contact_radius": float(a),
            "max_penetration_fraction": float(np.max(-hist.array("contact_min_gap")[in_range] / delta_tot[in_range]))
            if np.any(in_range) else 0.0,
            "max_kinetic_to_internal": ke_deformation_ratio(hist, np.asarray(ke_rigid), in_range),
            "energy_balance_residual": energy_residual(en),
            "wall_two_spheres_s": wall2,
            "wall_plate_s": rec_plate["wall_s"] if rec_plate else None,
        },
        solver=solver.report(),
    )


def ke_deformation_ratio(hist, ke_rigid, mask) -> float:
    """Largest (kinetic - rigid translation of the upper sphere) / internal over the range."""
    ke, ie = hist.array("kinetic") - ke_rigid, hist.array("internal")
    m = mask & (ie > 0)
    return float(np.max(ke[m] / ie[m])) if np.any(m) else 0.0


def plot(record: dict, path) -> Path:
    """Force-approach chart (cf. Fig. 4-3b with the two-sphere model of Fig. 4-1)."""
    s = record["series"]
    d = np.asarray(s["delta"]) * 1e6
    keep = d >= 0.0  # records while the initial gap closes are not drawn
    f, ft = np.asarray(s["force"])[keep], np.asarray(s["force_theory"])[keep]
    fp = np.full_like(f, np.nan) if s.get("force_plate") is None else np.asarray(s["force_plate"])[keep]
    return force_chart(
        record, path, d[keep], f,
        {"Hertz, Eq. 4-2 (two spheres)": (ft, "k-"), "uFE sphere on rigid plate (hertz), same mesh": (fp, "b--")},
        [("two spheres vs Hertz formula", f, ft, "k-"), ("two spheres vs sphere on plate", f, fp, "r-")],
        "uFE two spheres", xlabel="approach per contact = half the centre approach (um)",
        title="Two deformable spheres (Fig. 4-1)",
        error_title=f"max error {100 * record['max_rel_error']:.2f} %, wall {record['wall_s']:.0f} s")


CASE = Case(
    "hertz2", Hertz2Params, run_hertz2,
    options=("E", "nu", "rho", "R", "mr", "h_contact", "delta_max", "delta_min", "penalty_scale",
             "contact_penalty_scale", "load_periods",
             Switch("--no-plate", "compare with Hertz's formula only (no hertz run)", "plate", invert=True)),
    plot=plot, help="two deformable spheres vs sphere-on-plate and Hertz (Fig. 4-1)",
    summary="hertz2: max error vs sphere-on-plate {max_rel_error:.2f %} (vs Hertz formula {max_rel_error_vs_hertz_formula:.2f %}), "
            "KE/IE {max_kinetic_to_internal:.2f %}, energy residual {energy_balance_residual:.2f %}, wall {wall_s:.1f} s",
    description=__doc__)
