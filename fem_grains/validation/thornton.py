"""Validation case ``thornton``: an FCC array of spheres under triaxial compression (thesis ch. 4.3).

Thornton (1979): an FCC array of uniform rigid spheres loaded along its cube axes fails when
the contacts in the planes normal to sigma_1 open and the inclined contacts slide, at
``2 sigma_1 / (sigma_2 + sigma_3) = 2 (1 + mu) / (1 - mu)`` (Eq. 4-7; 156.4 kPa at mu = 0.22 and
sigma_2 = sigma_3 = 50 kPa). For any static state of the array (horizontal contact force N_h >= 0,
inclined contacts with |T| <= mu N) the same equilibrium gives
``sigma_1 / sigma_3 = 2 (N + T) / (N - T + N_h) <= 2 (1 + mu) / (1 - mu)``: the theory is the
upper bound that the elastic array reaches at failure.

Three boundary treatments (``boundary``):

* ``"symmetric"`` (default): the unit cell of the INFINITE array, 8 octant spheres at the corners
  and 6 half spheres at the face centres of a cube of side ``a = 2 sqrt(2) R``
  (:func:`fem_grains.meshing.packings.fcc_unit_cell`). The cube faces are mirror planes of the
  array; the three at x, y, z = 0 are fixed symmetry planes, the three at ``a`` are
  :class:`~fem_grains.solver.boundaries.servo.MovingMirrorPlane` s: rigid plates loaded by sigma_3
  times their current area (the top one during the isotropic stage only, then
  strain-controlled). The stresses are the plates' forces over their areas: no wall effect.
* ``"rigid"``: ``n x n x n`` cells of whole spheres between six frictionless rigid walls (the
  thesis's boundaries), as the eighth of the sample cut by its mid-planes (lattice planes, hence
  mirror planes: :func:`~fem_grains.meshing.packings.fcc_octant_sample`); the three outer walls
  are :class:`~fem_grains.solver.boundaries.servo.ServoWall` s held at sigma_3 (the top one then
  strain-controlled), gain from the Hertz stiffness of the sample
  (:func:`~fem_grains.theory.fcc_face_stiffness`).
* ``"rigid_full"``: the same sample in full (walls at x, y, z = -R fixed), as the thesis ran it.

Loading (ch. 4.3.1): isotropic compression to sigma_3 (the servo targets follow a smoothstep
ramp over ``iso_periods``, then ``hold_periods`` at constant stress), then axial compression at a
constant strain rate (smooth start over ``accel_periods``) with the lateral stress held. Times
are in units of ``T_c = 2 pi sqrt(m_s / (8 k_c))`` (m_s sphere mass, k_c Hertz contact stiffness
at sigma_3; the period of a face-centre sphere on its 8 contacts) times the number of cells.
Quasi-static checks: kinetic / internal energy and the energy balance are reported; selective
mass scaling of the refined contact elements (``mass_scaling_dt``) is reported as added mass.

Failure is detected automatically: the peak of sigma_1 and the loss of contact between the
initially touching spheres in the planes normal to sigma_1 (their total normal force falls below
``gap_fraction`` of its value at the end of the isotropic stage).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.analysis.plots import save_figure
from fem_grains.errors import InputError
from fem_grains.solver import Interaction

SWEEP_MU = (0.22, 0.3, 0.4, 0.5, 0.6)
BOUNDARIES = ("symmetric", "rigid", "rigid_full")


@dataclass
class ThorntonParams:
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

    mu: float = 0.22
    sigma3: float = 50e3
    E: float = 63e9
    nu: float = 0.22
    rho: float = 2500.0
    R: float = 1.1e-3
    boundary: str = "symmetric"
    cells: int | tuple[int, int, int] = 2
    mr: float = 0.2
    core_mr: float = 0.3
    h_contact: float | None = 8e-6
    contact_radius: float | None = 24e-6
    grading: float = 1.0
    yield_stress: float | None = None
    penalty_scale: float = 1.0
    iso_periods: float = 8.0
    hold_periods: float = 3.0
    accel_periods: float = 3.0
    shear_periods: float = 60.0
    axial_strain_max: float = 6e-4
    stop_after: float | None = 1.3
    servo_tau_periods: float = 0.5
    mass_scaling_dt: float | str | None = "auto"
    gap_fraction: float = 0.01
    n_records: int = 300

    def validate(self) -> None:
        from fem_grains.validation.contact_common import check_common

        check_common(self.E, self.nu, self.R, self.mr, self.mu)
        if not (self.mu < 1.0):
            raise InputError(f"Eq. 4-7 needs mu < 1, got {self.mu}")
        if not (math.isfinite(self.sigma3) and self.sigma3 > 0):
            raise InputError(f"servo target sigma3 must be > 0 (compressive), got {self.sigma3} Pa")
        if self.boundary not in BOUNDARIES:
            raise InputError(f"boundary must be one of {', '.join(BOUNDARIES)}, got {self.boundary!r}")
        if self.boundary != "symmetric" and any(int(c) != c or c < 2 for c in self.cell_counts):
            raise InputError(f"an FCC sample of {self.cells} cell(s) has no interior sphere (every sphere "
                             "touches a wall); use at least 2 cells per side (or boundary = 'symmetric', "
                             "the infinite array)")
        for name in ("iso_periods", "hold_periods", "accel_periods", "shear_periods", "axial_strain_max",
                     "servo_tau_periods", "gap_fraction", "rho", "penalty_scale"):
            if not (getattr(self, name) > 0):
                raise InputError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.yield_stress is not None and not (self.yield_stress > 0):
            raise InputError(f"yield stress must be > 0, got {self.yield_stress}")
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


def contact_period(p: ThorntonParams) -> float:
    """T_c = 2 pi sqrt(m_s / (8 k_c)) (s): a sphere on 8 Hertz contacts at sigma_3."""
    from fem_grains import theory
    from fem_grains.theory import fcc_contact_force

    n = fcc_contact_force(p.sigma3, p.R)
    k_c = 1.5 * n / float(theory.hertz_approach(n, p.R, p.E, p.nu, p.E, p.nu, R2=p.R))
    m_s = p.rho * 4.0 / 3.0 * math.pi * p.R**3
    return 2.0 * math.pi * math.sqrt(m_s / (8.0 * k_c))


def build_sample(p: ThorntonParams):
    """The mesh arrays of the sample (:class:`~fem_grains.meshing.packings.FccMesh`)."""
    from fem_grains.meshing.packings import fcc_assembly, fcc_octant_sample, fcc_unit_cell

    kw = dict(R=p.R, mr=p.mr, core_mr=p.core_mr, h_contact=p.h_contact, contact_radius=p.contact_radius,
              grading=p.grading)
    if p.boundary == "symmetric":
        return fcc_unit_cell(**kw)
    if p.boundary == "rigid":
        return fcc_octant_sample(*p.cell_counts, **kw)
    return fcc_assembly(*p.cell_counts, **kw)


def _material(p: ThorntonParams):
    from fem_grains.solver.materials import J2Plastic, LinearElastic
    from fem_grains.validation.hertz_plastic import sweep_hardening_curve

    if p.yield_stress is None:
        return LinearElastic(p.E, p.nu, p.rho, name="sphere")
    return J2Plastic(p.E, p.nu, p.rho, sweep_hardening_curve(p.yield_stress), name="sphere_plastic")


def _auto_mass_scaling_dt(p: ThorntonParams, mat) -> float:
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


class ThorntonRun:
    """One triaxial test set up for the explicit solver: sample, boundaries, loading, monitors.

    Build with :meth:`build` (collective), advance with :meth:`run`, read the record with
    :meth:`record`.
    """

    def __init__(self, p: ThorntonParams, comm: MPI.Comm):
        p.validate()
        self.p, self.comm = p, comm

    # ------------------------------------------------------------------ set-up
    def build(self) -> "ThorntonRun":
        from fem_grains.meshing.packings import touching_pairs
        from fem_grains.solver.contact import BodyContact
        from fem_grains.solver.time import ExplicitSolver, Settings
        from fem_grains.solver.boundaries import Symmetry
        from fem_grains.solver import build_model
        from fem_grains.solver.boundaries import MovingMirrorPlane, ServoControl, ServoWall
        from fem_grains.theory import fcc_face_stiffness
        from fem_grains.validation.contact_common import build_mesh, smooth

        p, comm = self.p, self.comm
        t0 = time.perf_counter()
        holder = {}

        def make():
            fm = build_sample(p)
            holder["fm"] = fm
            return fm.x, fm.cells, fm.cell_body

        mbm = build_mesh(comm, make)
        fm = comm.bcast(holder.get("fm") and _meta(holder["fm"]), root=0)
        self.meta = fm
        self.t_mesh = time.perf_counter() - t0
        mat = _material(p)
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
            return p.sigma3 * smooth(t, 0.0, self.t_iso)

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
        from fem_grains.analysis.energy import balance_residual
        from fem_grains.validation.contact_common import ke_ratio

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
        rec = {
            "case": "thornton",
            "params": {k: v for k, v in asdict(p).items()} | {
                "sample_size": (f"unit cell (infinite array), {len(self.meta['body_ids'])} pieces = 4 spheres"
                                if p.boundary == "symmetric" else "x".join(map(str, p.cell_counts))
                                + f" cells, {_n_spheres(self.meta)} spheres, rigid walls"
                                + (" (eighth model)" if p.boundary == "rigid" else "")),
                "n_spheres": 4 if p.boundary == "symmetric" else _n_spheres(self.meta),
                "contact_period": self.T_c, "t_iso": self.t_iso, "t_shear_start": self.t_shear0,
                "axial_strain_rate": self.rate, "material": "elastic" if p.yield_stress is None else "J2 plastic"},
            "max_rel_error": None,
            "wall_s": wall_s,
            "series": {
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
            "scalars": failure_scalars(self.failure(), p) | {
                "sigma3_after_isotropic": float(s23[iso_end]),
                "sigma1_after_isotropic": float(s["z"][iso_end]),
                "servo_sigma3_max_rel_dev": float(np.max(np.abs(s23[shear] / p.sigma3 - 1.0))) if np.any(shear) else None,
                "max_kinetic_to_internal_shear": ke_ratio(h, shear),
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
            "solver": rep,
        }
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


def failure_scalars(fail: dict, p: ThorntonParams) -> dict:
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


def rescore(record: dict) -> dict:
    """Recompute the failure scalars of a stored record from its series (same definitions)."""
    p = ThorntonParams(**{f.name: record["params"][f.name] for f in fields(ThorntonParams)
                          if f.name in record["params"]})
    s = record["series"]
    fail = detect_failure(s["t"], s["axial_strain"], s["sigma1"], s["sigma2"], s["sigma3"],
                          s["horizontal_contact_force"], record["params"]["t_shear_start"], p.gap_fraction)
    from fem_grains.analysis.energy import balance_residual

    record["scalars"].update(failure_scalars(fail, p))
    record["scalars"]["energy_balance_residual"] = balance_residual(s["energies"])["relative"]
    record["max_rel_error"] = abs(record["scalars"]["rel_error"])
    return record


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


def run_thornton(p: ThorntonParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True) -> dict:
    """Run one triaxial test and return its JSON record."""
    t0 = time.perf_counter()
    run = ThorntonRun(p, comm).build()
    run.run(progress=progress, out_dir=out_dir)
    return run.record(time.perf_counter() - t0)


def run_sweep(p: ThorntonParams, mus=SWEEP_MU, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None,
              progress: bool = True) -> dict:
    """Fig. 4-7b: the case at every mu; one record with per-mu scalars and the runs."""
    t0 = time.perf_counter()
    runs = []
    for mu in mus:
        q = ThorntonParams(**(asdict(p) | {"mu": float(mu)}))
        runs.append(run_thornton(q, comm, out_dir, progress))
    rel = [r["scalars"]["rel_error"] for r in runs]
    return {
        "case": "thornton",
        "params": asdict(p) | {"sweep_mu": list(mus), "sample_size": runs[0]["params"]["sample_size"]},
        "max_rel_error": float(np.max(np.abs(rel))),
        "wall_s": time.perf_counter() - t0,
        "series": {"mu": list(mus),
                   "sigma1_failure": [r["scalars"]["sigma1_failure"] for r in runs],
                   "sigma1_theory": [r["scalars"]["sigma1_theory"] for r in runs],
                   "stress_ratio_failure": [r["scalars"]["stress_ratio_failure"] for r in runs],
                   "stress_ratio_theory": [r["scalars"]["stress_ratio_theory"] for r in runs],
                   "rel_error": rel},
        "scalars": {"max_abs_rel_error": float(np.max(np.abs(rel))),
                    "energy_balance_residual": float(max(r["scalars"]["energy_balance_residual"] for r in runs))},
        "runs": runs,
    }


# ---------------------------------------------------------------------------------------------
# charts
# ---------------------------------------------------------------------------------------------
def plot(record: dict, path) -> Path:
    """Fig. 4-7a (stress ratio against axial strain) or, for a sweep, Fig. 4-7a and 4-7b."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def plot_energy_comparison(records: dict, prefix) -> list[Path]:
    """Elastic against elastic-plastic runs (ch. 4.3.3): Figs. 4-8, 4-9 and 4-11.

    ``records`` maps a label (e.g. "elastic", "elastic-plastic") to a ``thornton`` record.
    Writes ``<prefix>_work.png`` (external work against time, Fig. 4-8; internal against
    recoverable strain energy, Fig. 4-9a; plastic against frictional dissipation, Fig. 4-9b, the
    shearing start and failure marked) and ``<prefix>_energy.png`` (every energy and the
    dissipated-energy indices, Fig. 4-11, :func:`fem_grains.analysis.energy.plot_energies`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fem_grains.analysis.energy import energy_series, plot_energies

    prefix = Path(prefix)
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
    for (label, rec), color in zip(records.items(), ("tab:blue", "tab:red", "tab:green", "tab:purple")):
        e = energy_series(rec["series"]["energies"])
        t = e["t"] * 1e6
        axs[0].plot(t, e["external"] * 1e9, color=color, label=label)
        axs[1].plot(t, e["internal"] * 1e9, color=color, label=f"{label}: internal")
        axs[1].plot(t, e["recoverable"] * 1e9, color=color, ls="--", label=f"{label}: recoverable")
        axs[2].plot(t, e["plastic"] * 1e9, color=color, label=f"{label}: plastic")
        axs[2].plot(t, e["friction"] * 1e9, color=color, ls=":", label=f"{label}: friction")
        sc = rec["scalars"]
        ig = None if sc["axial_strain_failure"] is None else int(np.argmin(np.abs(
            np.asarray(rec["series"]["axial_strain"]) - sc["axial_strain_failure"])))
        for ax in axs:
            ax.axvline(rec["params"]["t_shear_start"] * 1e6, color="0.6", lw=0.6)
            if ig is not None:
                ax.axvline(t[ig], color=color, lw=0.6, ls="-.")
    titles = ("Fig. 4-8: external work", "Fig. 4-9a: internal vs recoverable strain energy",
              "Fig. 4-9b: plastic vs frictional dissipation")
    for ax, title in zip(axs, titles):
        ax.set_xlabel("time (us); grey: start of shearing, dash-dot: failure")
        ax.set_ylabel("energy (nJ)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = [save_figure(fig, prefix.with_name(prefix.name + "_work.png"), dpi=130)]
    out.append(plot_energies({k: r["series"]["energies"] for k, r in records.items()},
                             prefix.with_name(prefix.name + "_energy.png"),
                             title="FCC unit cell under triaxial compression (ch. 4.3.3)"))
    return out


def plot_size_trend(records: list[dict], reference: dict | None, path) -> Path:
    """Stress ratio error at failure against the sample size for rigid-wall samples, with the
    unit cell of the infinite array (``reference``, same mesh) as the limit 1/n -> 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    n = [max(r["params"]["cells"]) if isinstance(r["params"]["cells"], list) else r["params"]["cells"] for r in records]
    err = [100 * r["scalars"]["rel_error"] for r in records]
    ax.plot([1.0 / k for k in n], err, "o-", label="rigid frictionless walls (n x n x n cells)")
    for k, e, r in zip(n, err, records):
        ax.annotate(f"n = {k}, {r['params']['n_spheres']} spheres" + ("" if r["scalars"]["gap_detected"] else ", no gap"),
                    (1.0 / k, e), textcoords="offset points", xytext=(5, 5), fontsize=7)
    if reference is not None:
        ax.plot([0.0], [100 * reference["scalars"]["rel_error"]], "r*", ms=12, label="unit cell, mirror planes (infinite array)")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.axhspan(-4, 4, color="0.9", label="+-4 % target")
    ax.set_xlabel("1 / n (cells per side)")
    ax.set_ylabel("sigma_1/sigma_3 at failure vs Eq. 4-7 (%)")
    ax.set_title(f"boundary effect, mu = {records[0]['params']['mu']}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


def summary_line(record: dict) -> str:
    if "runs" in record:
        parts = ", ".join(f"mu {m}: {100 * e:+.2f} %" for m, e in zip(record["series"]["mu"], record["series"]["rel_error"]))
        return f"thornton sweep: stress ratio at failure vs Eq. 4-7: {parts}; wall {record['wall_s']:.0f} s"
    sc = record["scalars"]
    return (f"thornton ({record['params']['sample_size']}, mu = {record['params']['mu']}): sigma_1 at failure "
            f"{sc['sigma1_failure'] / 1e3:.2f} kPa vs Eq. 4-7 {sc['sigma1_theory'] / 1e3:.2f} kPa "
            f"(stress ratio error {100 * sc['rel_error']:+.2f} %), gap {'found' if sc['gap_detected'] else 'NOT found'}, "
            f"energy residual {100 * sc['energy_balance_residual']:.2f} %, KE/IE {100 * sc['max_kinetic_to_internal_shear']:.2f} %, "
            f"wall {record['wall_s']:.0f} s")


def add_parser(cases) -> argparse.ArgumentParser:
    """The ``validate thornton`` options."""
    from fem_grains.validation.cli import common_arguments, length, material_arguments, pressure

    d = ThorntonParams()
    p = cases.add_parser("thornton", help="FCC array under triaxial compression vs Thornton, Eq. 4-7 (Fig. 4-7)",
                         description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mu", type=float, default=d.mu, help="interparticle friction")
    p.add_argument("--sweep", action="store_true", help=f"run every mu of Fig. 4-7b {SWEEP_MU}")
    p.add_argument("--sigma3", type=pressure, default=d.sigma3, help="confining stress (Pa, or e.g. '50kPa')")
    material_arguments(p, d)
    p.add_argument("--boundary", choices=BOUNDARIES, default=d.boundary,
                   help="unit cell of the infinite array (moving mirror planes) or rigid frictionless walls")
    p.add_argument("--cells", type=int, default=d.cells, help="cells per side of the rigid-wall sample (>= 2)")
    p.add_argument("--mr", type=float, default=d.mr, help="surface meshing ratio MR = s/2R (Eq. 4-1)")
    p.add_argument("--core-mr", type=float, default=d.core_mr, help="core meshing ratio of the hybrid mesh")
    p.add_argument("--h-contact", type=length, default=d.h_contact, help="element size at the contact points")
    p.add_argument("--stop-after", type=float, default=d.stop_after,
                   help="stop at this multiple of the failure strain (the plateau averaged for sigma_1)")
    p.add_argument("--servo-tau-periods", type=float, default=d.servo_tau_periods,
                   help="time constant of the rigid walls' servo / T_c")
    p.add_argument("--contact-radius", type=length, default=d.contact_radius, help="radius of the refined patches")
    p.add_argument("--grading", type=float, default=d.grading, help="element size growth beyond the patches (m/m)")
    p.add_argument("--no-refine", action="store_true", help="no refinement at the contact points (coarse checks)")
    p.add_argument("--no-mass-scaling", action="store_true", help="no selective mass scaling")
    p.add_argument("--yield-stress", type=pressure, default=None, help="J2 plasticity (e.g. '100MPa'); default elastic")
    p.add_argument("--shear-periods", type=float, default=d.shear_periods, help="shear stage duration / T_c")
    p.add_argument("--axial-strain-max", type=float, default=d.axial_strain_max, help="axial strain at the end")
    common_arguments(p)
    p.set_defaults(case_func=_from_args)
    return p


def _from_args(args, comm) -> dict:
    p = ThorntonParams(mu=args.mu, sigma3=args.sigma3, E=args.E, nu=args.nu, rho=args.rho, R=args.R,
                       boundary=args.boundary, cells=args.cells, mr=args.mr, core_mr=args.core_mr,
                       h_contact=None if args.no_refine else args.h_contact, contact_radius=args.contact_radius,
                       grading=args.grading, yield_stress=args.yield_stress, servo_tau_periods=args.servo_tau_periods,
                       stop_after=args.stop_after,
                       shear_periods=args.shear_periods, axial_strain_max=args.axial_strain_max,
                       mass_scaling_dt=None if args.no_mass_scaling else "auto")
    if args.sweep:
        return run_sweep(p, SWEEP_MU, comm, out_dir=args.out, progress=not args.quiet)
    return run_thornton(p, comm, out_dir=args.out, progress=not args.quiet)


# ---------------------------------------------------------------------------------------------
# scenes (type = "fcc_triaxial", fem_grains/scene.py)
# ---------------------------------------------------------------------------------------------
def _scene_schema() -> dict:
    from fem_grains.scene import REQUIRED, Key

    d = ThorntonParams()
    pos = dict(lo=0.0, open_lo=True)
    return {
        "type": Key("str", REQUIRED, choices=("fcc_triaxial",), doc="scene type"),
        "title": Key("str", "", doc="one line shown by fem-grains scene list"),
        "sample": {
            "boundary": Key("str", d.boundary, choices=BOUNDARIES,
                            doc="unit cell of the infinite array (moving mirror planes) or rigid frictionless walls"),
            "cells": Key("ints", [2, 2, 2], lo=1, size=3, doc="rigid walls: FCC cells along x, y, z (>= 2)"),
            "R": Key("length", d.R, **pos, doc="sphere radius"),
        },
        "mesh": {
            "mr": Key("float", d.mr, 0.0, 1.0, open_lo=True, open_hi=True, doc="surface MR = s/2R (Eq. 4-1)"),
            "core_mr": Key("float", d.core_mr, 0.0, 1.0, open_lo=True, open_hi=True, doc="core MR (hybrid mesh)"),
            "h_contact": Key("length", d.h_contact, **pos, doc="element size at the contact points"),
            "contact_radius": Key("length", None, **pos, doc="radius of the refined patches (default 4 h_contact)"),
            "grading": Key("float", d.grading, **pos, doc="size growth beyond the patches (m/m)"),
        },
        "material": {
            "E": Key("pressure", d.E, **pos, doc="Young's modulus"),
            "nu": Key("float", d.nu, -1.0, 0.5, open_lo=True, open_hi=True, doc="Poisson's ratio"),
            "rho": Key("float", d.rho, **pos, doc="density, kg/m^3"),
            "yield_stress": Key("pressure", None, **pos, doc="J2 yield stress (ch. 3.3.1 hardening); absent: elastic"),
        },
        "contact": {
            "mu": Key("float", d.mu, 0.0, 1.0, open_hi=True, doc="interparticle friction"),
            "penalty_scale": Key("float", d.penalty_scale, **pos, doc="penalty scale of contacts and walls"),
        },
        "loading": {
            "sigma3": Key("pressure", d.sigma3, **pos, doc="confining stress (servo target, > 0)"),
            "iso_periods": Key("float", d.iso_periods, **pos, doc="isotropic ramp / T_c"),
            "hold_periods": Key("float", d.hold_periods, **pos, doc="hold at sigma3 / T_c"),
            "accel_periods": Key("float", d.accel_periods, **pos, doc="smooth start of the axial strain rate / T_c"),
            "shear_periods": Key("float", d.shear_periods, **pos, doc="shear stage / T_c"),
            "axial_strain_max": Key("float", d.axial_strain_max, **pos, doc="axial strain at the end of shearing"),
            "stop_after": Key("float", d.stop_after, lo=1.0, doc="stop at this multiple of the failure strain"),
            "servo_tau_periods": Key("float", d.servo_tau_periods, **pos, doc="servo time constant / T_c (walls)"),
        },
        "numerics": {
            "mass_scaling_dt": Key("any", "auto", doc="selective mass scaling step (s), 'auto' or false"),
            "n_records": Key("int", d.n_records, lo=10, doc="history records"),
        },
        "output": {
            "checkpoint_every": Key("int", 0, lo=0, doc="checkpoint interval, steps (0: only at --max-steps/SIGTERM)"),
        },
    }


def _params_from_scene(c: dict) -> ThorntonParams:
    ms = c["numerics"]["mass_scaling_dt"]
    return ThorntonParams(
        mu=c["contact"]["mu"], sigma3=c["loading"]["sigma3"], E=c["material"]["E"], nu=c["material"]["nu"],
        rho=c["material"]["rho"], R=c["sample"]["R"], boundary=c["sample"]["boundary"],
        cells=tuple(c["sample"]["cells"]), mr=c["mesh"]["mr"], core_mr=c["mesh"]["core_mr"],
        h_contact=c["mesh"]["h_contact"], contact_radius=c["mesh"]["contact_radius"], grading=c["mesh"]["grading"],
        yield_stress=c["material"]["yield_stress"], penalty_scale=c["contact"]["penalty_scale"],
        iso_periods=c["loading"]["iso_periods"], hold_periods=c["loading"]["hold_periods"],
        accel_periods=c["loading"]["accel_periods"], shear_periods=c["loading"]["shear_periods"],
        axial_strain_max=c["loading"]["axial_strain_max"], stop_after=c["loading"]["stop_after"],
        servo_tau_periods=c["loading"]["servo_tau_periods"], mass_scaling_dt=None if ms is False else ms,
        n_records=c["numerics"]["n_records"])


def _normalise(scene: dict, problems: list[str]) -> tuple[dict, ThorntonParams | None]:
    from fem_grains.scene import check_table

    c = check_table(scene, _scene_schema(), "", problems)
    smp = c.get("sample", {})
    if smp.get("boundary") in ("rigid", "rigid_full") and any(n < 2 for n in smp.get("cells") or [2]):
        problems.append(f"sample.cells = {smp['cells']}: a rigid-wall FCC sample needs at least 2 cells per side "
                        "to have interior spheres")
    if problems:
        return c, None
    ms = c["numerics"]["mass_scaling_dt"]
    if not (ms == "auto" or ms is False or (isinstance(ms, (int, float)) and not isinstance(ms, bool) and ms > 0)):
        problems.append(f"numerics.mass_scaling_dt: expected a time in s (> 0), 'auto' or false, got {ms!r}")
        return c, None
    try:
        p = _params_from_scene(c)
        p.validate()
    except InputError as e:
        problems.append(str(e))
        return c, None
    return c, p


def check_scene(scene: dict) -> list[str]:
    """Every problem of an ``fcc_triaxial`` scene (empty when valid); nothing is run or meshed."""
    problems: list[str] = []
    _normalise(scene, problems)
    return problems


def run_scene(scene: dict, out_dir: Path, comm=None, resume: bool = False, max_steps: int | None = None,
              progress: bool = True) -> dict:
    """Run an ``fcc_triaxial`` scene into ``out_dir`` (checkpoint ``checkpoint.h5``, record
    ``thornton.json`` and chart ``thornton.png``, ``summary.json``); returns the summary.

    ``max_steps`` stops after that many steps with a checkpoint (the summary then says
    ``stopped_early``; no summary.json is written); ``resume`` continues from the checkpoint
    (refused if it belongs to another scene).
    """
    from fem_grains.scene import prepare_output_dir, scene_hash

    comm = MPI.COMM_WORLD if comm is None else comm
    problems: list[str] = []
    cfg, p = _normalise(scene, problems)
    if problems:
        raise InputError(f"{len(problems)} problem(s) in the fcc_triaxial scene:\n  " + "\n  ".join(problems))
    out = Path(out_dir)
    h = scene_hash(cfg)
    ckpt = out / "checkpoint.h5"
    err = None
    if comm.rank == 0:
        try:
            prepare_output_dir(out, resume=resume)
            if resume and not ckpt.exists():
                raise InputError(f"--resume: {out} holds no checkpoint.h5 to continue from")
            if not resume:
                (out / "scene.json").write_text(json.dumps(dict(cfg, scene_hash=h), indent=1, default=str))
        except InputError as e:
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    t0 = time.perf_counter()
    run = ThorntonRun(p, comm).build()
    meta = {"scene_hash": h}
    if resume:
        run.solver.load_checkpoint(ckpt, meta)
    every = cfg["output"]["checkpoint_every"] or None
    run.run(progress=progress, out_dir=out, checkpoint=ckpt, max_steps=max_steps, checkpoint_meta=meta,
            checkpoint_every=every)
    sol = run.solver
    if sol.t < run.t_end - 0.5 * sol.dt and not run.finished():
        return {"stopped_early": True, "steps": sol.step_count, "t": sol.t, "checkpoint": str(ckpt), "scene_hash": h}
    record = run.record(time.perf_counter() - t0)
    summary = {"type": "fcc_triaxial", "scene_hash": h, "steps": sol.step_count, "t": sol.t,
               "wall_s": record["wall_s"], "params": record["params"], "scalars": record["scalars"],
               "solver": record["solver"]}
    if comm.rank == 0:
        (out / "thornton.json").write_text(json.dumps(record, indent=1, default=str))
        plot(record, out / "thornton.png")
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary
