"""An FCC array of spheres under triaxial compression (thesis ch. 4.3), as one test object:
the scene type ``fcc_triaxial`` (:mod:`fem_grains.workflow.fcc_triaxial`) runs it and the
validation case ``thornton`` (:mod:`fem_grains.validation.thornton`) compares its failure
stress ratio with Thornton's upper bound ``2 (1 + mu) / (1 - mu)`` (Eq. 4-7).

* :class:`FccTriaxialParams`: the test's inputs (SI; Table 4-1 defaults), checked by ``validate``.
* :func:`build_sample`: the mesh of the sample for the ``boundary`` treatment: the unit cell of
  the infinite array between mirror planes (:func:`~fem_grains.meshing.packings.fcc_unit_cell`),
  the eighth of an ``n x n x n`` cell sample cut by its mid-planes
  (:func:`~fem_grains.meshing.packings.fcc_octant_sample`), or the whole sample
  (:func:`~fem_grains.meshing.packings.fcc_assembly`).
* :class:`FccTriaxialRun`: the boundaries (fixed symmetry planes at x, y, z = 0; at the far faces
  :class:`~fem_grains.solver.boundaries.MovingMirrorPlane` plates loaded by sigma_3 times their
  area, or :class:`~fem_grains.solver.boundaries.ServoWall` s whose gain comes from the Hertz
  stiffness of the sample, :func:`~fem_grains.theory.fcc_face_stiffness`), the loading stages
  (sigma_3 ramped by a smoothstep over ``iso_periods``, held for ``hold_periods``, then axial
  compression at a constant strain rate reached smoothly over ``accel_periods``, the lateral
  stress held; times in units of the contact period :func:`contact_period` times the number of
  cells), the :class:`PairForces` monitor and the JSON record.
* :func:`detect_failure`: failure as the loss of the contacts normal to sigma_1 (their normal
  force below ``gap_fraction`` of its value after the isotropic stage), the stress ratio being
  the mean of the sliding plateau that follows; :func:`failure_scalars` against Eq. 4-7.
* :func:`plot`: Fig. 4-7a (and 4-7b for a friction sweep).

Quasi-static checks: kinetic / internal energy in the shear stage and the energy balance are
recorded; selective mass scaling of the refined contact elements is reported as added mass.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.plotting import pyplot, save_figure
from fem_grains.errors import InputError
from fem_grains.params import make_record, param, params_record, validate_fields
from fem_grains.solver import Interaction
from fem_grains.solver.boundaries import smoothstep

__all__ = ["BOUNDARIES", "FccTriaxialParams", "FccTriaxialRun", "PairForces", "contact_period", "build_sample",
           "sphere_material", "detect_failure", "failure_scalars", "plot"]

BOUNDARIES = ("symmetric", "rigid", "rigid_full")


@dataclass
class FccTriaxialParams:
    """Inputs of ``thornton`` (SI units; Table 4-1 defaults).

    Attributes
    ----------
    mu, sigma3
        Interparticle friction and confining stress (Pa).
    E, nu, rho, R
        Grain constants (Pa, -, kg/m^3, m).
    boundary
        ``"symmetric"`` (unit cell of the infinite array), ``"rigid"`` (walls, eighth model) or
        ``"rigid_full"`` (walls, whole sample).
    cells
        Rigid walls: cubic cells per side of the sample, one number or three (>= 2, so that it
        has interior spheres).
    mr, core_mr
        Surface and core meshing ratios of the hybrid mesh (Eq. 4-1, ch. 4.3.1; the thesis's
        surface MR 0.045 changes nothing here but the cost: Eq. 4-7 depends on the contact
        geometry, refined by ``h_contact``).
    h_contact, contact_radius, grading
        Refinement at the contact points (m, m, -): element size, patch radius (default
        4 h_contact), growth rate beyond.
    yield_stress
        J2 plasticity with the ch. 3.3.1 isotropic hardening (Y to Y + 100 MPa at eps_p = 0.05);
        None: elastic.
    penalty_scale
        Contact penalty scale (BodyContact; the walls use the same).
    iso_periods, hold_periods, accel_periods, shear_periods
        Stage durations in units of T_c (module docstring).
    axial_strain_max
        Axial strain at the end of the shear stage.
    stop_after
        Stop the shear stage once failure is detected and the axial strain exceeds
        ``stop_after`` times the failure strain (None: run to ``axial_strain_max``).
    servo_tau_periods
        Servo time constant in units of T_c.
    mass_scaling_dt
        Selective mass scaling toward this step (s); "auto": the stable step of elements of
        size ``2 R MR`` (the surface elements away from the contacts).
    gap_fraction
        Loss of contact threshold (fraction of the horizontal contact force after isotropic
        compression).
    n_records
        History records over the whole run.
    """

    mu: float = param(0.22, "interparticle friction", check="nonneg")
    sigma3: float = param(50e3, "confining stress (Pa, or e.g. '50kPa')", unit="pressure", check="positive")
    E: float = param(63e9, "Young's modulus (Pa, or e.g. '63GPa')", unit="pressure", check="positive")
    nu: float = param(0.22, "Poisson's ratio", check=(-1.0, 0.5))
    rho: float = param(2500.0, "density (kg/m^3)", check="positive")
    R: float = param(1.1e-3, "sphere radius (m, or e.g. '1.1mm')", unit="length", check="positive")
    boundary: str = param("symmetric", "unit cell of the infinite array (moving mirror planes) or rigid frictionless "
                          "walls", choices=BOUNDARIES)
    cells: int | tuple[int, int, int] = param(2, "cells per side of the rigid-wall sample (>= 2)", kind=int)
    mr: float = param(0.2, "surface meshing ratio MR = s/2R (Eq. 4-1)", check=(0.0, 1.0))
    core_mr: float = param(0.3, "core meshing ratio of the hybrid mesh", check=(0.0, 1.0))
    h_contact: float | None = param(8e-6, "element size at the contact points", unit="length", check="positive")
    contact_radius: float | None = param(24e-6, "radius of the refined patches", unit="length", check="positive")
    grading: float = param(1.0, "element size growth beyond the patches (m/m)", check="positive")
    yield_stress: float | None = param(None, "J2 plasticity (e.g. '100MPa'); default elastic", unit="pressure",
                                       check="positive")
    penalty_scale: float = param(1.0, check="positive")
    iso_periods: float = param(8.0, check="positive")
    hold_periods: float = param(3.0, check="positive")
    accel_periods: float = param(3.0, check="positive")
    shear_periods: float = param(60.0, "shear stage duration / T_c", check="positive")
    axial_strain_max: float = param(6e-4, "axial strain at the end", check="positive")
    stop_after: float | None = param(1.3, "stop at this multiple of the failure strain (the plateau averaged for "
                                     "sigma_1)", kind=float, check="positive")
    servo_tau_periods: float = param(0.5, "time constant of the rigid walls' servo / T_c", check="positive")
    mass_scaling_dt: float | str | None = "auto"
    gap_fraction: float = param(0.01, check="positive")
    n_records: int = 300

    def validate(self) -> None:
        validate_fields(self, "fcc triaxial test")
        if not (self.mu < 1.0):
            raise InputError(f"Eq. 4-7 needs mu < 1, got {self.mu}")
        if self.boundary != "symmetric" and any(int(c) != c or c < 2 for c in self.cell_counts):
            raise InputError(f"an FCC sample of {self.cells} cell(s) has no interior sphere (every sphere "
                             "touches a wall); use at least 2 cells per side (or boundary = 'symmetric', "
                             "the infinite array)")
        if isinstance(self.mass_scaling_dt, str) and self.mass_scaling_dt != "auto":
            raise InputError(f"mass_scaling_dt must be a time (s), 'auto' or None, got {self.mass_scaling_dt!r}")

    @property
    def cell_counts(self) -> tuple[int, int, int]:
        """Cells along x, y, z of a rigid-wall sample (``cells`` is one number or three)."""
        c = self.cells
        return tuple(c) if isinstance(c, (list, tuple)) else (c, c, c)

    @property
    def sigma1_theory(self) -> float:
        """Eq. 4-7 with sigma_2 = sigma_3."""
        from fem_grains import theory

        return float(theory.thornton_fcc_sigma1(self.sigma3, self.mu))  # Eq. 4-7


def contact_period(p: FccTriaxialParams) -> float:
    """T_c = 2 pi sqrt(m_s / (8 k_c)) (s): a sphere on 8 Hertz contacts at sigma_3."""
    from fem_grains import theory
    from fem_grains.theory import fcc_contact_force

    n = fcc_contact_force(p.sigma3, p.R)
    k_c = 1.5 * n / float(theory.hertz_approach(n, p.R, p.E, p.nu, p.E, p.nu, R2=p.R))
    m_s = p.rho * 4.0 / 3.0 * math.pi * p.R**3
    return 2.0 * math.pi * math.sqrt(m_s / (8.0 * k_c))


def build_sample(p: FccTriaxialParams):
    """The mesh arrays of the sample (:class:`~fem_grains.meshing.packings.FccMesh`)."""
    from fem_grains.meshing.packings import fcc_assembly, fcc_octant_sample, fcc_unit_cell

    kw = dict(R=p.R, mr=p.mr, core_mr=p.core_mr, h_contact=p.h_contact, contact_radius=p.contact_radius,
              grading=p.grading)
    if p.boundary == "symmetric":
        return fcc_unit_cell(**kw)
    if p.boundary == "rigid":
        return fcc_octant_sample(*p.cell_counts, **kw)
    return fcc_assembly(*p.cell_counts, **kw)


def sphere_material(p: FccTriaxialParams):
    """The spheres' material: elastic, or J2 with the ch. 3.3.1 hardening shifted to start at
    ``yield_stress`` (:func:`fem_grains.theory.thesis_hardening_curve`)."""
    from fem_grains.solver.materials import J2Plastic, LinearElastic
    from fem_grains.theory import thesis_hardening_curve

    if p.yield_stress is None:
        return LinearElastic(p.E, p.nu, p.rho, name="sphere")
    return J2Plastic(p.E, p.nu, p.rho, thesis_hardening_curve(p.yield_stress), name="sphere_plastic")


def _auto_mass_scaling_dt(p: FccTriaxialParams, mat) -> float:
    """Stable step of a regular tet of edge 2 R MR (the surface elements): ~ 0.3 h / c_d."""
    return 0.3 * 2.0 * p.R * p.mr / mat.wave_speed


class PairForces(Interaction):
    """A monitor (no force): normal force carried by the initially touching sphere pairs.

    History columns ``pairs_horizontal_force`` (N, total normal force of the contacts between
    spheres whose centres lie in one plane normal to sigma_1), ``pairs_inclined_force`` (N, the
    others) and ``pairs_open`` (number of initially touching pairs that carry no force). Being
    history columns they are checkpointed with the history.
    """

    name = "pairs"
    hooks = ("record",)

    def __init__(self, contact, pairs: np.ndarray, horizontal: np.ndarray, n_bodies: int):
        super().__init__()
        self.contact, self._nb = contact, int(n_bodies) + 1
        self.pair_keys = pairs[:, 0] * self._nb + pairs[:, 1]
        self.h_keys = self.pair_keys[horizontal]

    def attach(self, view) -> None:
        self._node_body = view.node_body
        self._slave_nodes = self.contact.nodes  # BodyContact's slaves: st.slave indexes them

    def record(self, comm) -> dict[str, float]:
        st = self.contact.last
        fh = fi = 0.0
        carried = np.zeros(0, np.int64)
        if st is not None and st.n_active:
            b_s = self._node_body[self._slave_nodes[st.slave]].astype(np.int64)
            b_m = np.asarray(st.master_body, np.int64)
            key = np.minimum(b_s, b_m) * self._nb + np.maximum(b_s, b_m)
            h = np.isin(key, self.h_keys)
            fh, fi = float(st.fn[h].sum()), float(st.fn[~h].sum())
            carried = np.unique(key)
        carried = np.unique(np.concatenate(comm.allgather(carried)))
        return {"pairs_horizontal_force": comm.allreduce(fh), "pairs_inclined_force": comm.allreduce(fi),
                "pairs_open": float(np.count_nonzero(~np.isin(self.pair_keys, carried)))}


class FccTriaxialRun:
    """One triaxial test set up for the explicit solver: sample, boundaries, loading, monitors.

    Build with :meth:`build` (collective), advance with :meth:`run`, read the record with
    :meth:`record`.
    """

    def __init__(self, p: FccTriaxialParams, comm: MPI.Comm):
        p.validate()
        self.p, self.comm = p, comm

    # ------------------------------------------------------------------ set-up
    def build(self) -> "FccTriaxialRun":
        from fem_grains.meshing import assembly
        from fem_grains.meshing.packings import touching_pairs
        from fem_grains.solver.contact import BodyContact
        from fem_grains.solver.time import ExplicitSolver, Settings
        from fem_grains.solver.boundaries import Symmetry
        from fem_grains.solver import build_model
        from fem_grains.solver.boundaries import MovingMirrorPlane, ServoControl, ServoWall
        from fem_grains.theory import fcc_face_stiffness

        p, comm = self.p, self.comm
        t0 = time.perf_counter()
        holder = {}

        def make():
            fm = build_sample(p)
            holder["fm"] = fm
            return fm.x, fm.cells, fm.cell_body

        mbm = assembly.from_arrays(comm, *(make() if comm.rank == 0 else (None, None, None)))
        fm = comm.bcast(holder.get("fm") and _meta(holder["fm"]), root=0)
        self.meta = fm
        self.t_mesh = time.perf_counter() - t0
        mat = sphere_material(p)
        self.material = mat
        model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
        self.model = model
        n_c = 1 if p.boundary == "symmetric" else max(p.cell_counts)
        self.T_c = contact_period(p) * n_c
        T = self.T_c
        self.t_iso = p.iso_periods * T
        self.t_shear0 = self.t_iso + p.hold_periods * T
        self.t_acc = p.accel_periods * T
        self.t_end = self.t_shear0 + p.shear_periods * T
        lo, hi = np.asarray(fm["box"][0]), np.asarray(fm["box"][1])
        self.L0 = hi - lo
        # axial strain rate so that axial_strain_max is reached at t_end (smooth start)
        self.rate = p.axial_strain_max / (p.shear_periods * T - 0.5 * p.accel_periods * T)
        L_ax = self.L0[2]

        def axial(t: float) -> float:
            s = t - self.t_shear0
            if s <= 0:
                return 0.0
            ta = self.t_acc
            if s < ta:  # velocity ramps up with smoothstep: integral of 3x^2 - 2x^3
                x = s / ta
                return self.rate * L_ax * ta * (x**3 - 0.5 * x**4)
            return self.rate * L_ax * (0.5 * ta + (s - ta))

        self.axial = axial

        def stress(t: float) -> float:
            return p.sigma3 * smoothstep(t / self.t_iso)

        tau = p.servo_tau_periods * T
        faces = {}

        # the eighth model of a rigid-wall sample: each length is twice the eighth's
        mirror = 2.0 if p.boundary == "rigid" else 1.0

        def area(axis: int):
            o = [k for k in range(3) if k != axis]
            return lambda: float(np.prod([mirror * (self.L0[k] - faces[k].advance) for k in o]))

        v_max = 20.0 * self.rate * L_ax
        inter = []
        sym = [] if p.boundary == "rigid_full" else [Symmetry(0, 0.0), Symmetry(1, 0.0), Symmetry(2, 0.0)]
        for axis in range(3):
            switch = self.t_shear0 if axis == 2 else None
            name = "xyz"[axis] + "_face"
            if p.boundary == "symmetric":
                faces[axis] = MovingMirrorPlane(name, axis, float(hi[axis]), +1, stress=stress, area=area(axis),
                                                displacement=axial if axis == 2 else None, switch_time=switch,
                                                t_check=self.t_iso)
                sym.append(Symmetry(axis, float(hi[axis])))
            else:
                side = float(np.sqrt(np.prod([mirror * self.L0[k] for k in range(3) if k != axis])))
                k_servo = fcc_face_stiffness(p.sigma3, p.R, p.E, p.nu, side)
                ctl = ServoControl(stress, area(axis), k_servo, tau, max_speed=v_max, switch_time=switch,
                                   t_check=self.t_iso)
                normal = np.zeros(3)
                normal[axis] = -1.0
                faces[axis] = ServoWall(name, hi, normal, servo=ctl, displacement=axial if axis == 2 else None,
                                        penalty_scale=p.penalty_scale)
        self.faces = faces
        if p.boundary == "rigid_full":
            for axis in range(3):
                from fem_grains.solver.boundaries import RigidPlane

                normal = np.zeros(3)
                normal[axis] = 1.0
                inter.append(RigidPlane("xyz"[axis] + "_base", lo, normal, penalty_scale=p.penalty_scale))
        contact = BodyContact("contact", mu=p.mu, penalty_scale=p.penalty_scale)
        self.contact = contact
        # initially touching pairs, and those in the planes normal to sigma_1 (horizontal)
        centres = np.asarray(fm["centres"])
        ids = np.asarray(fm["body_ids"])
        pairs = touching_pairs(centres, p.R, ids)
        if len(pairs) == 0:
            raise InputError("thornton: the sample has no touching spheres")
        c_of = dict(zip(ids.tolist(), centres))
        dz = np.array([abs(c_of[int(i)][2] - c_of[int(j)][2]) for i, j in pairs])
        monitor = PairForces(contact, pairs, dz < 1e-6 * p.R, int(ids.max()))
        inter = [contact] + inter + [faces[0], faces[1], faces[2], monitor]
        ms_dt = _auto_mass_scaling_dt(p, mat) if p.mass_scaling_dt == "auto" else p.mass_scaling_dt
        settings = Settings(mass_scaling_dt=ms_dt)
        self.solver = ExplicitSolver(model, inter, sym, settings, travel=2 * p.axial_strain_max * float(self.L0.max()))
        self.solver.prepare()
        self.t_build = time.perf_counter() - t0
        return self

    # ------------------------------------------------------------------ running
    def run(self, progress: bool = True, out_dir=None, checkpoint=None, max_steps=None, checkpoint_meta=None,
            checkpoint_every=None) -> bool:
        """Isotropic stage, then the shear stage in chunks until failure (+ margin) or the end.

        Returns True when the test is complete, False when it stopped early (``max_steps``; a
        checkpoint was written if ``checkpoint`` is given; call again after
        ``solver.load_checkpoint`` to continue).
        """
        p, sol = self.p, self.solver
        rec_per_s = max(int(p.n_records), 20) / self.t_end
        kw = dict(out_dir=out_dir, progress=progress, label="thornton")
        if checkpoint is not None:
            kw.update(checkpoint=checkpoint, checkpoint_meta=checkpoint_meta, checkpoint_every=checkpoint_every)
        steps_left = max_steps

        def advance(t_to: float) -> bool:
            nonlocal steps_left
            n = max(2, int(round((t_to - sol.t) * rec_per_s)))
            extra = {} if steps_left is None else {"max_steps": steps_left}
            s0 = sol.step_count
            sol.run(t_to, n_records=n, **kw, **extra)
            if steps_left is not None:
                steps_left -= sol.step_count - s0
                if getattr(sol, "stopped_early", False) or steps_left <= 0:
                    return sol.t >= t_to - 0.5 * sol.dt and steps_left > 0
            return True

        if sol.t < self.t_shear0 - 0.5 * sol.dt and not advance(self.t_shear0):
            return False
        chunk = (self.t_end - self.t_shear0) / 20.0
        while not self.finished():
            if not advance(min(sol.t + chunk, self.t_end)):
                return self.finished()
        return True

    def finished(self) -> bool:
        """The end time is reached, or failure was detected and the strain passed ``stop_after``
        times the failure strain."""
        sol, p = self.solver, self.p
        if sol.t >= self.t_end - 0.5 * sol.dt:
            return True
        if p.stop_after is None or not len(sol.history.array("t")):
            return False
        fail = self.failure()
        return fail["gap_index"] is not None and self.axial_strain()[-1] >= p.stop_after * fail["axial_strain"]

    # ------------------------------------------------------------------ results
    def stresses(self) -> dict[str, np.ndarray]:
        h = self.solver.history
        return {ax: h.array(f"{ax}_face_stress") for ax in "xyz"}

    def axial_strain(self, total: bool = False) -> np.ndarray:
        """Axial strain of the records (compression > 0): from the start of shearing (Fig. 4-7a),
        or from the start of the run with ``total``."""
        d = self.solver.history.array("z_face_disp")
        d0 = self.faces[2]._switch_advance
        if not total:
            d = d - (0.0 if math.isnan(d0) else d0)
        return d / self.L0[2]

    def failure(self) -> dict:
        """:func:`detect_failure` on the history so far."""
        h = self.solver.history
        st = self.stresses()
        return detect_failure(h.array("t"), self.axial_strain(), st["z"], st["x"], st["y"],
                              h.array("pairs_horizontal_force"), self.t_shear0, self.p.gap_fraction)

    def record(self, wall_s: float) -> dict:
        from fem_grains.analysis.energy import balance_residual, max_kinetic_to_internal

        p, sol = self.p, self.solver
        h = sol.history
        t = h.array("t")
        s = self.stresses()
        eps = self.axial_strain()
        s23 = 0.5 * (s["x"] + s["y"])
        en = sol.energies
        shear = t >= self.t_shear0
        iso_end = np.flatnonzero(~shear)[-1] if np.any(~shear) else 0
        rep = sol.report()
        mass_added = rep.get("added_mass_fraction", 0.0) + rep.get("contact_added_mass_fraction", 0.0)
        cols = {k: h.array(k).tolist() for k in ("t", "kinetic", "internal", "recoverable", "plastic", "friction",
                                                 "penalty", "damping", "external", "balance_residual")}
        rec = make_record(
            "thornton",
            params_record(p) | {
                "sample_size": (f"unit cell (infinite array), {len(self.meta['body_ids'])} pieces = 4 spheres"
                                if p.boundary == "symmetric" else "x".join(map(str, p.cell_counts))
                                + f" cells, {_n_spheres(self.meta)} spheres, rigid walls"
                                + (" (eighth model)" if p.boundary == "rigid" else "")),
                "n_spheres": 4 if p.boundary == "symmetric" else _n_spheres(self.meta),
                "contact_period": self.T_c, "t_iso": self.t_iso, "t_shear_start": self.t_shear0,
                "axial_strain_rate": self.rate, "material": "elastic" if p.yield_stress is None else "J2 plastic"},
            None, wall_s,
            series={
                "t": t.tolist(),
                "axial_strain": eps.tolist(),
                "axial_strain_total": self.axial_strain(total=True).tolist(),
                "sigma1": s["z"].tolist(),
                "sigma2": s["x"].tolist(),
                "sigma3": s["y"].tolist(),
                "stress_ratio": (s["z"] / np.where(s23 > 0, s23, np.nan)).tolist(),
                "horizontal_contact_force": h.array("pairs_horizontal_force").tolist(),
                "inclined_contact_force": h.array("pairs_inclined_force").tolist(),
                "n_open_pairs": h.array("pairs_open").tolist(),
                "energies": cols,
            },
            scalars=failure_scalars(self.failure(), p) | {
                "sigma3_after_isotropic": float(s23[iso_end]),
                "sigma1_after_isotropic": float(s["z"][iso_end]),
                "servo_sigma3_max_rel_dev": float(np.max(np.abs(s23[shear] / p.sigma3 - 1.0))) if np.any(shear) else None,
                "max_kinetic_to_internal_shear": max_kinetic_to_internal(h, shear),
                "energy_balance_residual": balance_residual(cols)["relative"],
                "external_work": en.external,
                "frictional_dissipation": en.friction,
                "plastic_dissipation": en.plastic,
                "added_mass_fraction": mass_added,
                "k_servo_lateral": self.faces[0].servo.k_servo if p.boundary != "symmetric" else None,
                "servo_tau": self.faces[0].servo.tau if p.boundary != "symmetric" else None,
                "face_plate_mass": self.faces[0].mass() if p.boundary == "symmetric" else None,
                "n_cells": self.model.n_global_cells(),
                "n_nodes": int(self.comm.allreduce(self.model.n_owned)),
                "mesh_s": self.t_mesh,
                "build_s": self.t_build,
            },
            solver=rep,
        )
        rec["max_rel_error"] = abs(rec["scalars"]["rel_error"])
        return rec


def detect_failure(t, eps, sigma1, sigma2, sigma3, f_horizontal, t_shear0: float, gap_fraction: float = 0.01) -> dict:
    """Failure of the FCC array from the recorded series (ch. 4.3.2).

    Failure is the loss of contact between the initially touching spheres in the planes normal
    to sigma_1: the first shearing record whose horizontal contact force is below
    ``gap_fraction`` of its value at the end of the isotropic stage. Once they are open and the
    inclined contacts slide, the array deforms at the limit state of Eq. 4-7: the stress at failure
    is the mean over the records from the gap to the end (the sliding plateau; the dynamic ripple,
    a few per cent, averages out there, where a peak would pick its maximum). Without a gap the
    peak of sigma_1 smoothed over 5 records stands in (``gap_index`` None).

    Returns
    -------
    dict
        ``gap_index``, ``peak_index``, ``sigma1``, ``sigma23`` (mean of sigma_2 and sigma_3) and
        ``ratio`` (sigma_1 / sigma23) at failure, ``ratio_std`` (their scatter over the plateau),
        ``sigma1_peak``, ``axial_strain`` (at the gap, or at the peak), ``axial_strain_peak``.
    """
    t, eps = np.asarray(t, float), np.asarray(eps, float)
    s1, s23 = np.asarray(sigma1, float), 0.5 * (np.asarray(sigma2, float) + np.asarray(sigma3, float))
    fh = np.asarray(f_horizontal, float)
    shear = t >= t_shear0
    out = {"gap_index": None, "peak_index": None, "sigma1": float("nan"), "sigma23": float("nan"),
           "ratio": float("nan"), "ratio_std": float("nan"), "sigma1_peak": float("nan"), "axial_strain": None,
           "axial_strain_peak": None}
    if not np.any(shear):
        return out
    i_iso = int(np.flatnonzero(~shear)[-1]) if np.any(~shear) else 0
    lost = np.flatnonzero(shear & (fh <= gap_fraction * max(fh[i_iso], 1e-300)))
    sm = _moving_average(s1, 5)
    idx = np.flatnonzero(shear)
    ip = int(idx[np.argmax(sm[idx])])
    out.update(peak_index=ip, sigma1_peak=float(sm[ip]), axial_strain_peak=float(eps[ip]))
    if len(lost):
        ig = int(lost[0])
        w = slice(ig, None)
        ratio = s1[w] / s23[w]
        out.update(gap_index=ig, sigma1=float(s1[w].mean()), sigma23=float(s23[w].mean()),
                   ratio=float(ratio.mean()), ratio_std=float(ratio.std()), axial_strain=float(eps[ig]))
    else:
        w = slice(max(ip - 2, 0), ip + 3)
        out.update(sigma1=float(sm[ip]), sigma23=float(s23[w].mean()), ratio=float(sm[ip] / s23[w].mean()),
                   axial_strain=float(eps[ip]))
    return out


def failure_scalars(fail: dict, p: FccTriaxialParams) -> dict:
    """The failure scalars of the JSON record: sigma_1 and the stress ratio at failure against
    Eq. 4-7 (``rel_error`` compares the stress ratios, so that the residual ripple of the servo-held
    sigma_2, sigma_3 does not count)."""
    ratio_th = 2 * (1 + p.mu) / (1 - p.mu)  # Eq. 4-7 with sigma_2 = sigma_3
    return {
        "sigma1_failure": fail["sigma1"],
        "sigma23_at_failure": fail["sigma23"],
        "stress_ratio_failure": fail["ratio"],
        "stress_ratio_scatter": fail["ratio_std"],
        "axial_strain_failure": fail["axial_strain"],
        "axial_strain_peak": fail["axial_strain_peak"],
        "sigma1_peak": fail["sigma1_peak"],
        "gap_detected": fail["gap_index"] is not None,
        "sigma1_theory": p.sigma1_theory,
        "stress_ratio_theory": ratio_th,
        "rel_error": fail["ratio"] / ratio_th - 1.0,
        "rel_error_sigma1": fail["sigma1"] / p.sigma1_theory - 1.0,
        "rel_error_peak": fail["sigma1_peak"] / p.sigma1_theory - 1.0,
    }


def _n_spheres(meta: dict) -> int:
    """Spheres of the whole sample a model stands for (each piece counted as its pieces of the
    whole: an eighth model's half, quarter and octant pieces are 2, 4 and 8 pieces of it)."""
    per = {"full": 8, "half": 4, "quarter": 2, "octant": 1}
    return int(round(sum(per[q] for q in meta["parts"])))


def _meta(fm) -> dict:
    return {"centres": fm.centres.tolist(), "body_ids": fm.body_ids.tolist(), "box": fm.box.tolist(),
            "parts": fm.parts}


def _moving_average(y: np.ndarray, n: int) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if len(y) < n:
        return y.copy()
    k = np.ones(n) / n
    pad = np.concatenate([np.full(n // 2, y[0]), y, np.full(n - 1 - n // 2, y[-1])])
    return np.convolve(pad, k, mode="valid")


# ---------------------------------------------------------------------------------------------
# charts
# ---------------------------------------------------------------------------------------------
def plot(record: dict, path) -> Path:
    """Fig. 4-7a (stress ratio against axial strain) or, for a sweep, Fig. 4-7a and 4-7b."""
    plt = pyplot()

    runs = record.get("runs", [record])
    fig, axs = plt.subplots(1, 2 if "runs" in record else 2, figsize=(11.5, 4.3))
    ax = axs[0]
    for r in runs:
        s = r["series"]
        sh = np.asarray(s["t"]) >= r["params"]["t_shear_start"]
        eps = np.asarray(s["axial_strain"])[sh] * 100
        line, = ax.plot(eps, np.asarray(s["stress_ratio"])[sh], lw=1.2, label=f"uFE mu = {r['params']['mu']}")
        ax.axhline(r["scalars"]["stress_ratio_theory"], color=line.get_color(), ls="--", lw=0.8)
        sc = r["scalars"]
        if sc["axial_strain_failure"] is not None and math.isfinite(sc["stress_ratio_failure"]):
            ax.plot(100 * sc["axial_strain_failure"], sc["stress_ratio_failure"], "o", color=line.get_color())
    ax.set_xlabel("axial strain from the start of shearing (%)")
    ax.set_ylabel("stress ratio sigma_1 / sigma_3")
    ax.set_title(f"Fig. 4-7a: {runs[0]['params']['sample_size']}; dashed: Eq. 4-7", fontsize=9)
    ax.legend(fontsize=7)
    ax2 = axs[1]
    if "runs" in record:
        mu = np.linspace(0.0, 0.7, 71)
        ax2.plot(mu, 2 * (1 + mu) / (1 - mu), "k-", label="Thornton, Eq. 4-7")
        ax2.plot(record["series"]["mu"], record["series"]["stress_ratio_failure"], "ro", label="uFE")
        ax2.set_xlabel("interparticle friction mu")
        ax2.set_ylabel("stress ratio at failure sigma_1 / sigma_3")
        ax2.set_title(f"Fig. 4-7b: max |error| {100 * record['max_rel_error']:.2f} %", fontsize=9)
    else:
        s = record["series"]
        eps = np.asarray(s["axial_strain_total"]) * 100
        f0 = max(max(s["horizontal_contact_force"]), 1e-300)
        ax2.plot(eps, np.asarray(s["sigma1"]) / 1e3, "r-", label="sigma_1")
        ax2.plot(eps, np.asarray(s["sigma2"]) / 1e3, "b-", lw=0.8, label="sigma_2")
        ax2.plot(eps, np.asarray(s["sigma3"]) / 1e3, "c--", lw=0.8, label="sigma_3")
        ax2.axhline(record["scalars"]["sigma1_theory"] / 1e3, color="k", ls="--", lw=0.8, label="Eq. 4-7")
        ax3 = ax2.twinx()
        ax3.plot(eps, np.asarray(s["horizontal_contact_force"]) / f0, "g:", label="horizontal contact force (rel.)")
        ax3.set_ylabel("horizontal contact force / max")
        ax3.set_ylim(-0.05, 1.3)
        ax2.set_xlabel("axial strain from the start of the run (%)")
        ax2.set_ylabel("stress (kPa)")
        sc = record["scalars"]
        ax2.set_title(f"sigma_1 at failure {sc['sigma1_failure'] / 1e3:.1f} kPa (Eq. 4-7: "
                      f"{sc['sigma1_theory'] / 1e3:.1f}), error {100 * sc['rel_error']:+.2f} %", fontsize=9)
        ax3.legend(fontsize=7, loc="lower right")
    ax2.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)
