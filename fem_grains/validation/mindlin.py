"""Validation case ``mindlin``: tangential loading at constant normal force (ch. 4.2.3, Fig. 4-4).

An elastic sphere is pressed against a flat to F_N = 5 N (mu = 0.22; first by a prescribed
approach, then held by a servo, :class:`~fem_grains.solver.boundaries.servo.ServoPlane`), then the flat
is moved tangentially (x) by a smooth ramp to ``slide_ratio`` times the sliding displacement
delta_t,max of Eq. 4-3. The tangential force-displacement curve is compared with Mindlin &
Deresiewicz, Eq. 4-3.

Two flats (``flat``):

* ``"deformable"`` (default): a block of the sphere's own material, the set-up of the thesis
  (two identical bodies, ch. 4.2): the Dundurs constant beta is then exactly 0, i.e. the normal
  and tangential problems uncouple as Mindlin-Deresiewicz assume. The block (``block_factor``
  contact radii wide each side of the contact, deep and, in y, wide) is refined like the sphere
  at the contact and graded away from it; sphere and block touch through
  :class:`~fem_grains.solver.contact.body_contact.BodyContact` (node-to-surface both ways, Coulomb
  friction). The block's far face is tied in x to a rigid plate (RigidCore, plane mode) that
  carries the tangential motion and pressed in z by a frictionless servo platen that holds F_N.
  Hertz and Eq. 4-3 for two identical bodies: a from ``E* = E / (2 (1 - nu^2))`` and R* = R,
  delta_n = a^2 / R the mutual approach, and delta_t,max = 0.5 mu delta_n (2 - nu)/(1 - nu)
  with that delta_n (the same expression as for a rigid flat: it equals Mindlin's
  3 mu F_N (2 - nu) / (8 G a), twice one body's compliance).
* ``"rigid"``: a rigid frictional platen (the earlier model). An elastic sphere on a rigid flat
  has beta = (1 - 2 nu) / (2 (1 - nu)) = 0.36 at nu = 0.22, a coupling that Eq. 4-3 leaves out
  (the FE stick branch is about 7 % of mu F_N softer; see docs/contact_cases.md). Runs on
  several MPI ranks.

Model: a quarter sphere (y >= 0, z >= 0; the loading is symmetric about y = 0): symmetry plane
y = 0 (the block's too), the equator z = 0 a symmetry plane in z (as in ``hertz``) and tied in x
to a rigid base (:class:`~fem_grains.solver.boundaries.rigid_core.RigidCore`, plane mode) that carries the
tangential reaction.

Tangential displacement. Eq. 4-3's delta_t is the relative displacement of points far from the
contact of the two half-spaces. The displacement of the flat relative to the equator also holds
the bending/shear compliance of the finite hemisphere (about 15 % of delta_t here: about
1 / (G R)) and, for the block, its own finite-size compliance. So the case measures each body's
distant-point displacement as the mean displacement u_x of its nodes on a shell of radius
``shell_factor * a`` about the contact point, less Cerruti's half-space displacement (Johnson
1985, Eq. 2.19) for the force that body receives from the contact (Q on the sphere, -Q on the
block) at those nodes: delta_t = (u_block + Q g_block) - (u_sphere - Q g_sphere), up to
O(shell / R) and O(shell / block size). For the rigid flat the platen's displacement replaces
the block's term. The raw curve (flat's imposed displacement vs the equator) is recorded too
(``tangential_displacement_raw``).

Errors: the sliding plateau (mean tangential force where delta_t >= 1.5 delta_t,max) against
mu F_N, relative; the stick branch (delta_t <= delta_t,max) RMS of (F - F_M&D) / (mu F_N).
``max_rel_error`` is the larger of the two.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.contact_common import ContactSphereParams, validate_friction
from fem_grains.validation.framework import (Case, Curve, curve_chart, energy_residual, make_record, override, param,
                                             params_record, validate_fields)


@dataclass
class MindlinParams(ContactSphereParams):
    """Inputs (SI units): those of :class:`ContactSphereParams` (Table 4-1 material; F_N 5 N, ch. 4.2.3) and

    Attributes
    ----------
    slide_ratio
        Final tangential displacement / delta_t,max.
    shell_factor
        Radius of the reference shell in contact radii (see the module docstring).
    flat
        ``"deformable"`` (a block of the sphere's material; default) or ``"rigid"`` (a platen).
    block_factor
        Deformable flat: the block reaches ``block_factor * a`` from the contact point in x (both
        sides), y and depth.
    penalty_scale, tangential_scale
        Penalty scale of the rigid platen and k_t / k_n. The sphere-block contact uses
        ``penalty_scale / 2`` (both passes of the node-to-surface contact act in parallel, so the
        interface gets the platen's penalty stiffness).
    approach_periods, hold_periods, shear_periods
        Durations of the phases in wave transit times 2R/c_d.
    n_records
        Points of the recorded curve.
    """

    mr: float = override(ContactSphereParams, "mr", 0.045)
    slide_ratio: float = param(2.0, "final delta_t / delta_t,max", check="positive")
    penalty_scale: float = override(ContactSphereParams, "penalty_scale", 4.0,
                                    "platen penalty scale (sphere-block contact: half of it)")
    tangential_scale: float = override(ContactSphereParams, "tangential_scale", 1.0)
    shear_periods: float = param(24.0, "shear phase / (2R/c_d)", check="positive")
    # the servo sits on the deformable block's far face: the contact force settles through the
    # block in about 5 servo time constants (tau = 2 T): measured at MR 0.2, F_N off by 1.6 % at
    # the start of shearing after a hold of 6 T, 0.59 % after 10 T, 0.51 % after 12 T
    hold_periods: float = override(ContactSphereParams, "hold_periods", 10.0)
    n_records: int = 120
    shell_factor: float = param(4.0, check="positive")
    flat: str = param("deformable", "a block of the sphere's material (beta = 0, the thesis's identical bodies) or "
                      "a rigid platen", choices=("deformable", "rigid"))
    block_factor: float = param(10.0, "deformable flat: block size from the contact point, in contact radii",
                                check="positive")

    def validate(self) -> None:
        validate_fields(self, "mindlin")
        validate_friction(self.mu, "no tangential force")
        if not (self.slide_ratio > 1):
            raise InputError(f"slide_ratio must be > 1 to reach sliding, got {self.slide_ratio}")
        if self.flat == "deformable" and not (self.block_factor >= 1.5 * self.shell_factor):
            raise InputError(f"block_factor ({self.block_factor}) must be >= 1.5 shell_factor "
                             f"({self.shell_factor}): the block's reference shell must lie inside the block")

    def hertz(self) -> tuple[float, float]:
        """(contact radius a, mutual approach delta_n) of Hertz at Fn (Eq. 4-2): sphere on a flat
        of the same material (``flat="deformable"``, E* = E / (2 (1 - nu^2))) or on a rigid one."""
        from fem_grains import theory

        second = (self.E, self.nu) if self.flat == "deformable" else (None, None)
        a = float(theory.hertz_contact_radius(self.Fn, self.R, self.E, self.nu, *second))
        return a, a * a / self.R


def quarter_sphere_arrays(R: float, mr: float, h_contact: float, a: float):
    """Quarter sphere y >= 0, z >= 0 (an octant joined with its x-mirror), refined at the pole."""
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres
    from fem_grains.meshing.primitives import mirror_merge

    refine = Refinement(((0.0, 0.0, R),), h_contact, 1.5 * a)
    x, cells, _ = mesh_spheres([SphereSpec(R, mr, part="octant", refine=refine)])
    xq, cq = mirror_merge(x, cells, 0, 1e-9 * R)
    return xq, cq, np.ones(len(cq), np.int32)


def sphere_block_arrays(R: float, mr: float, h_contact: float, a: float, block_factor: float):
    """Quarter sphere (body 1, pole at (0, 0, R)) under a block y >= 0 (body 2) touching it at
    the pole: |x| <= L, 0 <= y <= L, R <= z <= R + L with L = block_factor * a, refined at the
    pole like the sphere and graded to the sphere's MR size."""
    from fem_grains.meshing.primitives import Refinement, mesh_block

    xs, cs, bs = quarter_sphere_arrays(R, mr, h_contact, a)
    L = block_factor * a
    refine = Refinement(((0.0, 0.0, R),), h_contact, 1.5 * a)
    xb, cb = mesh_block((-L, 0.0, R), (L, L, R + L), 2.0 * R * mr, refine)  # Eq. 4-1 size far away
    x = np.concatenate([xs, xb])
    cells = np.concatenate([cs, cb + len(xs)])
    return x, cells, np.concatenate([bs, np.full(len(cb), 2, np.int32)])


def run_mindlin(p: MindlinParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True) -> dict:
    """Run the case and return the validation record."""
    from fem_grains import theory
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.boundaries import RigidCore, ServoPlane
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver import build_model
    from fem_grains.validation.contact_common import build_mesh, rms_rel, smooth
    from fem_grains.validation.hertz2 import ke_deformation_ratio

    p.validate()
    t0 = time.perf_counter()
    a, dn = p.hertz()
    # Eq. 4-3's delta_t,max; for two identical bodies dn is the mutual approach (module docstring)
    dt_max = float(theory.mindlin_delta_t_max(dn, p.mu, p.nu))
    deformable = p.flat == "deformable"
    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    if deformable:
        mbm = build_mesh(comm, lambda: sphere_block_arrays(p.R, p.mr, p.contact_size, a, p.block_factor))
        model = build_model(mbm, {1: mat, 2: LinearElastic(p.E, p.nu, p.rho, name="flat")})
    else:
        mbm = build_mesh(comm, lambda: quarter_sphere_arrays(p.R, p.mr, p.contact_size, a))
        model = build_model(mbm, {1: mat})
    T = 2.0 * p.R / mat.wave_speed
    t_app, t_hold, t_shear = p.approach_periods * T, p.hold_periods * T, p.shear_periods * T
    t1 = t_app + t_hold
    d_end = p.slide_ratio * dt_max

    def shear(t: float) -> np.ndarray:
        return np.array([d_end * smooth(t, t1, t1 + t_shear), 0.0, 0.0])

    base = RigidCore("base", (0.0, 0.0, 0.0), plane=(2, 0.0), components=(0,),
                     force_factor=2.0)
    if deformable:
        z_top = p.R + p.block_factor * a
        # frictionless servo platen on the block's far face (F_N), a rigid plate tied to it in x
        # (the tangential motion); the sphere-block contact is Coulomb's
        top = ServoPlane("top", (0.0, 0.0, z_top), (0.0, 0.0, -1.0), approach=dn, t_approach=t_app,
                         normal_force=p.Fn, k_servo=1.5 * p.Fn / dn, tau=2.0 * T, bodies=[2],
                         penalty_scale=p.penalty_scale)
        grip = RigidCore("grip", (0.0, 0.0, z_top), plane=(2, z_top), body=2, components=(0,),
                         translation=shear, force_factor=2.0)
        # contact_force: the x force that the block exerts on the sphere, full model (the base's
        # reaction also holds the hemisphere's rocking, +-8 % at MR 0.2)
        contact = BodyContact("contact", mu=p.mu, pairs=[(1, 2)], penalty_scale=0.5 * p.penalty_scale,
                              tangential_scale=p.tangential_scale, force_axis=(1.0, 0.0, 0.0), force_factor=2.0)
        interactions = [top, grip, contact, base]
    else:
        top = ServoPlane("top", (0.0, 0.0, p.R), (0.0, 0.0, -1.0), approach=dn, t_approach=t_app,
                         normal_force=p.Fn, k_servo=1.5 * p.Fn / dn, tau=2.0 * T, tangential=shear,
                         penalty_scale=p.penalty_scale, mu=p.mu, tangential_scale=p.tangential_scale)
        interactions = [top, base]
    solver = ExplicitSolver(model, interactions, [Symmetry(1), Symmetry(2)], Settings(), travel=2 * dn)
    solver.prepare()
    G = p.E / (2 * (1 + p.nu))
    c = np.array([0.0, 0.0, p.R])
    shells = [_reference_shell(model, c, p.shell_factor * a, G, p.nu, body=1, inward_z=-1.0)]
    if deformable:
        shells.append(_reference_shell(model, c, p.shell_factor * a, G, p.nu, body=2, inward_z=1.0))
    n_shell = [comm.allreduce(len(nodes)) for nodes, _ in shells]
    if min(n_shell) == 0:
        raise InputError("no mesh node on a reference shell: raise shell_factor or refine the mesh")
    g_mean = [comm.allreduce(float(g.sum())) / n for (_, g), n in zip(shells, n_shell)]
    ux_shell, ke_rigid, fn_contact = [], [], []
    flat_nodes = np.flatnonzero(model.node_body[: model.n_owned] == 2)
    m_flat = model.mass.reshape(-1, 3)[flat_nodes, 0]
    m_flat_total = comm.allreduce(float(m_flat.sum()))

    def on_record(sol, rec):
        u3 = sol.u.array.reshape(-1, 3)
        ux_shell.append([comm.allreduce(float(u3[nodes, 0].sum())) / n for (nodes, _), n in zip(shells, n_shell)])
        # kinetic energy of the block's rigid translation (it follows the grip; not a dynamic load)
        mom = comm.allreduce(m_flat @ sol.v.array.reshape(-1, 3)[flat_nodes])
        ke_rigid.append(0.5 * float(mom @ mom) / m_flat_total if m_flat_total > 0 else 0.0)
        if deformable:
            # compressive normal force on the sphere from the contact itself, full model: the servo
            # platen's own force rings with the block's undamped waves (+-30 % at MR 0.2), the
            # same mean
            st = contact.last  # this rank's active contacts; st.slave indexes contact.nodes
            f_z = 0.0
            if st is not None and st.n_active:
                on_sphere = model.node_body[contact.nodes[st.slave]] == 1
                f_z = float(st.force[on_sphere, 2].sum() - st.force[st.master_body == 1, 2].sum())
            fn_contact.append(-2.0 * comm.allreduce(f_z))

    hist = solver.run(t1 + t_shear, n_records=p.n_records, on_record=on_record, out_dir=out_dir,
                      progress=progress, label="mindlin")
    t = hist.array("t")
    if deformable:
        dtan = hist.array("grip_disp_x")
        ft = hist.array("contact_force")
        fn = np.asarray(fn_contact)
    else:
        dtan = hist.array("top_tdisp_x")
        ft = -hist.array("top_tforce_x") * 2.0  # force of the platen on the sphere, full model (y-mirror)
        fn = hist.array("top_force")
    sheared = t >= t1
    dtan_raw, ft, fnn = dtan[sheared], ft[sheared], fn[sheared]
    ux = np.asarray(ux_shell)[sheared]
    # distant points: each body's shell displacement less Cerruti's for the force it receives
    far_sphere = ux[:, 0] - ft * g_mean[0]
    far_flat = ux[:, 1] + ft * g_mean[1] if deformable else dtan_raw
    dtan = far_flat - far_sphere
    mfn = p.mu * p.Fn
    f_md = theory.mindlin_deresiewicz_force(dtan, p.Fn, dn, p.mu, p.nu)  # Eq. 4-3
    stick = dtan <= dt_max
    slide = dtan >= 1.5 * dt_max
    plateau = float(np.mean(ft[slide])) if np.any(slide) else float("nan")
    plateau_err = abs(plateau / mfn - 1.0)
    stick_rms = rms_rel(ft[stick], f_md[stick], mfn)
    en = solver.energies
    loaded = t >= t_app
    return make_record(
        "mindlin", params_record(p, h_contact=p.contact_size, contact_radius=a, delta_n=dn, delta_t_max=dt_max,
                                 wave_transit_s=T),
        float(max(plateau_err, stick_rms)), time.perf_counter() - t0,
        series={
            "tangential_displacement": dtan.tolist(),
            "tangential_force": ft.tolist(),
            "tangential_displacement_raw": dtan_raw.tolist(),
            "tangential_force_theory": f_md.tolist(),
            "normal_force": fnn.tolist(),
        },
        scalars={
            "sliding_force": plateau,
            "sliding_force_theory": mfn,
            "sliding_force_rel_error": plateau_err,
            "stick_rms_rel": stick_rms,
            "stick_rms_rel_raw": rms_rel(ft[dtan_raw <= dt_max],
                                         theory.mindlin_deresiewicz_force(dtan_raw[dtan_raw <= dt_max], p.Fn, dn,
                                                                          p.mu, p.nu), mfn),
            "normal_force_rel_dev_max": float(np.max(np.abs(fnn / p.Fn - 1.0))),
            "contact_radius": a,
            # normal-tangential coupling: 0 for identical bodies (the case of Eq. 4-3), that of an
            # elastic sphere on a rigid flat otherwise; see docs/contact_cases.md
            "dundurs_beta": 0.0 if deformable else (1 - 2 * p.nu) / (2 * (1 - p.nu)),
            "frictional_dissipation": en.friction,
            "max_kinetic_to_internal": ke_deformation_ratio(hist, np.asarray(ke_rigid), loaded),
            "energy_balance_residual": energy_residual(en),
        },
        solver=solver.report(),
    )


def cerruti_ux(x: np.ndarray, contact: np.ndarray, G: float, nu: float, inward_z: float = -1.0) -> np.ndarray:
    """u_x per unit tangential force Q_x at ``contact`` on a half-space (m/N), Johnson Eq. 2.19.

    ``inward_z`` is the sign of z inside the half-space: -1 when it lies below the contact (the
    sphere, depth z' = contact_z - z >= 0), +1 when above (the deformable flat).
    """
    d = x - contact
    dx, zp = d[:, 0], inward_z * d[:, 2]
    rho = np.linalg.norm(d, axis=1)
    return (1.0 + dx**2 / rho**2 + (1 - 2 * nu) * (rho / (rho + zp) - dx**2 / (rho + zp) ** 2)) / (4 * np.pi * G * rho)


def _reference_shell(model, contact: np.ndarray, rho: float, G: float, nu: float, body: int, inward_z: float):
    """Owned nodes of ``body`` within 15 % of ``rho`` from the contact point, and their Cerruti
    u_x per unit force (:func:`cerruti_ux`)."""
    own = np.arange(model.n_owned)
    own = own[model.node_body[own] == body]
    x = model.x0.reshape(-1, 3)[own]
    r = np.linalg.norm(x - contact, axis=1)
    sel = np.abs(r - rho) <= 0.15 * rho
    return own[sel], cerruti_ux(x[sel], contact, G, nu, inward_z)


def plot(record: dict, path) -> Path:
    """Tangential force-displacement chart like Fig. 4-4, with the difference from Eq. 4-3."""
    s, sc, pr = record["series"], record["scalars"], record["params"]
    d = np.asarray(s["tangential_displacement"]) * 1e6
    ft, f_md = np.asarray(s["tangential_force"]), np.asarray(s["tangential_force_theory"])
    flat = pr.get("flat", "rigid")
    curves = [Curve(f_md, "k-", "Mindlin & Deresiewicz, Eq. 4-3"),
              Curve(ft, "r.", f"uFE, MR = {pr['mr']}, {flat} flat (distant points)", {"ms": 3})]
    if "tangential_displacement_raw" in s:
        far = "far face of the block" if flat == "deformable" else "platen"
        curves.append(Curve(ft, "c-", f"uFE, {far} vs equator (finite-body compliance included)",
                            {"lw": 0.8}, x=np.asarray(s["tangential_displacement_raw"]) * 1e6))
    return curve_chart(
        path, d, curves, [Curve((ft - f_md) / (pr["mu"] * pr["Fn"]), "r-", "uFE - Eq. 4-3")],
        vlines=[pr["delta_t_max"] * 1e6], xlabel="tangential displacement delta_t (um)",
        ylabel="tangential force F_T (N)", legend={"loc": "lower right", "fontsize": 8},
        title=f"F_N = {pr['Fn']} N, mu = {pr['mu']}, {flat} flat: plateau error "
              f"{100 * sc['sliding_force_rel_error']:.2f} %", error_ylabel="(F_T - F_M&D) / (mu F_N) (%)",
        error_title=f"stick RMS {100 * sc['stick_rms_rel']:.2f} %")


CASE = Case(
    "mindlin", MindlinParams, run_mindlin,
    options=("E", "nu", "R", "mu", "Fn", "mr", "h_contact", "slide_ratio", "flat", "block_factor", "penalty_scale",
             "tangential_scale", "shear_periods"),
    plot=plot, help="tangential loading at constant F_N vs Mindlin-Deresiewicz (Fig. 4-4)",
    summary="mindlin ({flat} flat): sliding plateau {sliding_force:.4f} N vs mu F_N {sliding_force_theory:.4f} N "
            "({sliding_force_rel_error:.2f %}), stick RMS {stick_rms_rel:.2f %} of mu F_N, KE/IE {max_kinetic_to_internal:.2f %}, "
            "energy residual {energy_balance_residual:.2f %}, wall {wall_s:.1f} s",
    description=__doc__)
