"""Scene type ``triaxial``: grains in a flexible membrane between rigid platens, isotropic then
axial compression under constant confinement (thesis ch. 7).

Pipeline of :func:`run_scene`:

1. **grains**: a packing of spheres filling a cylinder (``sample.packing``: ``random``, relaxed
   without contacts, :func:`fem_grains.meshing.packings.cylinder_dense_sites`; ``fcc``, the
   lattice clipped to the cylinder, :func:`~fem_grains.meshing.packings.cylinder_fcc_sites`;
   ``jammed``, random and contact-rich, deposited by drop and roll with every contact exact,
   :func:`fem_grains.meshing.deposition.cylinder_deposited_sites`; fcc and jammed seated
   strain-free on their contacts, platens and membrane, :mod:`fem_grains.meshing.seat_packing`;
   ``solid_fraction`` is the random packing's only), each meshed by gmsh at the
   meshing ratio MR (:func:`fem_grains.meshing.primitives.mesh_spheres`). (Grains from an
   image, labels or meshes, as the ``grains`` scene type reads them, are not wired in yet.)
2. **membrane** (:class:`~fem_grains.solver.boundaries.membrane.MembraneInteraction`): a
   triangulated cylinder just outside the packing (the facets' inscribed radius touches the
   cylinder the spheres fill), its own element size (smaller than the grains' elements, as the
   thesis's), thickness and material from ``[membrane]``, follower confining pressure on its
   outer side, rims tied to the platens' rims (``membrane.ends``: ``fixed`` in every component,
   or ``sliding``: axially only, free to slide radially on the frictionless platens), contact with
   the grains both ways with the grains' friction (or ``membrane.mu``); stress-free as made
   (``membrane.reference = "cylinder"``) or on the sample at the end of the isotropic ramp
   (``"fitted"``, :mod:`~fem_grains.solver.boundaries.membrane_fit`; measured worse, docs/triaxial.md);
   a thin shell with the hinge bending stiffness of
   :mod:`~fem_grains.solver.boundaries.membrane_bending` (``membrane.bending``, default true).
3. **platens**: two frictionless rigid platens (:class:`~fem_grains.solver.boundaries.ServoWall`,
   the one servo law :class:`~fem_grains.solver.boundaries.ServoControl`); during the isotropic
   stage the top one is servo-controlled to the confining pressure, the bottom one fixed (the
   lab's pedestal; ``loading.servo_platens = "both"``: both servo-controlled, the former
   default), while the pressure rises by a smoothstep over ``iso_periods`` transit times
   T = H / c of the sample and is then held (below, "End of the isotropic stage"); then the
   top platen moves down at a constant axial strain rate (smooth start) to
   ``loading.axial_strain`` over ``shear_periods``, the bottom one held, the membrane pressure
   kept.
4. **outputs** (``summary.json``, ``triaxial.csv``, ``triaxial.png``, ``roses.png``, ``chains.png``:
   the force and stress chains at the latest snapshot, Fig. 7-8; ``force_balance.png``). Two axial
   strains: ``axial_strain``, the platens' travel since the start over the initial height (the
   isotropic stage's compaction included: 1.1 % on the deposited default), and
   ``axial_strain_shear``, the lab's, since the start of the axial loading over the height then;
   the snapshots' ``output.strains`` are the latter.
   deviatoric stress q = sigma_a - sigma_r and q / p' (p' = (sigma_a + 2 sigma_r) / 3) against
   the axial strain; the volumetric strain from the volume enclosed by the membrane and the
   platens (divergence theorem); the barrelling profile (membrane radius against height) at the
   ``output.strains``; the volume-averaged grain stress (1/V) sum_grains int sigma dV (V the
   enclosed volume) against the boundary stress (-sigma_r, -sigma_r, -sigma_a, 0, 0, 0; sigma_a =
   sigma_r + (F_platen - sigma_r A_end) / (V / H), :func:`axial_stress`: the Love form of the
   applied loads, the lab's cell pressure on the cap plus the deviator load over the corrected
   area; A_end the area inside the membrane's rims, also the servo's area, so that the isotropic
   stage has sigma_a = sigma_r; tension positive as the solver's stress; Voigt [xx, yy, zz, yz, xz, xy]) at the end of the
   isotropic stage and at every record; the contact normals (directions of the nodal contact
   forces of the active grain-grain contact nodes) as rose diagrams in the XY, XZ and YZ planes
   with their fabric tensor at the ``output.strains``; the force balance between consecutive
   ``output.strains`` (ch. 7.3.4, Fig. 7-7; ``force_balance.png``, ``summary.json``
   ``force_balance``): for the grain-grain contact nodes active at both levels, Delta F_n,
   Delta F_t against Delta U (:mod:`fem_grains.analysis.force_balance`), the nodes of every
   snapshot (input node index, F_n, tangential force, displacement; gathered to rank 0) kept in
   ``force_balance_nodes.npz``.

End of the isotropic stage
--------------------------
``loading.hold_end = "rest"`` (the default): after the ramp and ``hold_periods`` the hold goes
on in chunks of ``hold_chunk_periods`` until, at every record of a whole chunk, the grains'
kinetic energy is at most ``rest_ratio`` (1e-2) of their strain energy and the applied axial
stress is within ``hold_band`` (2 %) of sigma_3 (:func:`isotropic_rest`, the seating's test of
``workflow.seating`` with the triaxial's bounds), or until the hold reaches ``hold_max_periods``
(the cap: the axial stage starts then, and ``summary.json`` ``isotropic_stage_end`` says the
criterion was not met); ``"fixed"``: exactly ``hold_periods`` (the same test reported). The
damping keeps the planned schedule's alpha = ``damping_per_load_time`` / (ramp + hold_periods +
shear_periods).

Why the bottom platen is fixed (measured, docs/triaxial.md): with both platens servo-controlled
the whole sample has a free rigid drift along z (each servo holds its own force, nothing holds
the sample's position). Their integral terms wind up in opposite senses while the sample
settles, and then carry the drift as a steady speed: in the shipped 17 MPa run 99.7 % of the
grains' kinetic energy at 455 T was the sample moving up at 5.93 mm/s with both platens, decaying
by about 2 % per 9 T (the mass damping is balanced through the integrals), so the isotropic
stage ended at E_K / E_U = 5.5 % whatever its length. A fixed pedestal removes the mode.

Checkpoints: ``checkpoint.h5`` every ``output.checkpoint_every`` steps, at ``--max-steps`` and on
SIGTERM; the records and snapshots are kept beside it (``records.json``, ``snapshots.json``, the
snapshots' contact nodes in ``force_balance_nodes.npz``), so
``--resume`` continues the run bitwise with every record before the checkpoint (the membrane's
state and the friction history of its contacts are in the checkpoint).

Where the confining pressure goes (``membrane_share`` of ``isotropic_stage``, the
``membrane_*_stress`` columns): the membrane's nodal forces in the Love form (1/V) sum f (x) x,
split into the pressure (-p in xx, yy), its own in-plane tension (``internal``) and the platens'
reactions on its rims (``rim``); the grains receive the sum (module docstring of
:meth:`~fem_grains.solver.boundaries.membrane.MembraneInteraction.force_moments`).

MPI: the membrane is replicated on every rank, its contact with the grains split by slave
(:class:`~fem_grains.solver.boundaries.membrane.MembraneInteraction`, "Ranks"); the records
reduce over the ranks (grains' average stress, contact normals).

Not done here (issue 14): grains from images.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError, InstabilityError
from fem_grains.scene import SceneSettings, open_run_folder, read_scene_tables, setting, table

__all__ = ["TriaxialScene", "read_scene", "run_scene", "OUTPUTS", "fabric_tensor", "axial_stress", "isotropic_rest"]

OUTPUTS = ("summary.json", "triaxial.csv", "triaxial.png", "roses.png", "chains.png", "scene.json", "last_good_state.h5",
           "checkpoint.h5.tmp", "records.json", "snapshots.json", "force_balance.png", "force_balance_nodes.npz",
           "force_balance_nodes.npz.tmp")

_POS = dict(lo=0.0, open_lo=True)
#: Records of a hold chunk (``hold_end = "rest"``) at least: the rest test looks at each of them.
RECORDS_PER_CHUNK = 5


@dataclass(frozen=True)
class Sample:
    """``[sample]``: the synthetic packing that fills the cylinder."""

    packing: str = setting("str", "random", choices=("random", "fcc", "jammed"),
                           doc="random (relaxed, loose), fcc (lattice clipped to the cylinder: jammed) or jammed "
                           "(random, deposited by drop and roll: meshing.deposition, every contact exact)")
    n_grains: int = setting("int", 40, lo=2, doc="number of spherical grains (fcc: at least this many)")
    grain_radius: float = setting("length", 0.25e-3, **_POS, doc="grain radius")
    solid_fraction: float = setting("float", 0.45, 0.05, 0.6, doc="solid fraction of the cylinder")
    aspect: float = setting("float", 2.0, **_POS, doc="height / diameter of the specimen (thesis 22 / 11 mm)")
    gap: float = setting("length", 1e-6, lo=0.0, doc="smallest gap between grains and to the membrane")
    seed: int = setting("int", 1, doc="packing seed")
    seat: bool = setting("bool", True, doc="fcc, jammed: seat the meshes strain-free on their contacts, the platens and "
                         "the membrane (meshing.seat_packing)")


@dataclass(frozen=True)
class Mesh:
    """``[mesh]``: element sizes."""

    mr: float = setting("float", 0.35, 0.0, 1.0, open_lo=True, open_hi=True, doc="grain MR = s/2R (Eq. 4-1)")
    membrane_element_size: float | None = setting("length", None, **_POS,
                                                  doc="membrane element size (default 0.7 x the grain element)")


@dataclass(frozen=True)
class Material:
    """``[material]``: the grains (thesis ch. 7: E = 70 GPa, nu = 0.3, rho = 2500)."""

    E: float = setting("pressure", 70e9, **_POS, doc="Young's modulus")
    nu: float = setting("float", 0.3, -1.0, 0.5, open_lo=True, open_hi=True, doc="Poisson's ratio")
    rho: float = setting("float", 2500.0, **_POS, doc="density, kg/m^3")


@dataclass(frozen=True)
class MembraneSettings:
    """``[membrane]``: the latex membrane (thesis: E = 125 MPa, nu = 0.49; thickness ours)."""

    thickness: float = setting("length", 0.3e-3, **_POS, doc="wall thickness (> 0)")
    E: float = setting("pressure", 125e6, **_POS, doc="Young's modulus")
    nu: float = setting("float", 0.49, -1.0, 0.5, open_lo=True, open_hi=True, doc="Poisson's ratio (< 0.5)")
    rho: float = setting("float", 930.0, **_POS, doc="density, kg/m^3 (natural latex)")
    penalty_scale: float = setting("float", 10.0, **_POS, doc="penalty scale of grain-membrane contact")
    damping_ratio: float = setting("float", 0.5, lo=0.0, doc="membrane damping / critical of its breathing mode")
    wrinkling: bool = setting("bool", False, doc="carries no compression (tension-only energy; solver.boundaries.membrane)")
    bending: bool = setting("bool", True, doc="a thin shell: hinge bending stiffness D = E t^3 / (12 (1 - nu^2)) "
                            "(solver.boundaries.membrane_bending); false: a membrane alone, which folds")
    ends: str = setting("str", "fixed", choices=("fixed", "sliding"),
                        doc="rims tied to the platens' rims in every component (fixed) or axially only, free "
                        "to slide radially on the frictionless platens (sliding)")
    mu: float | None = setting("float", None, 0.0, 1.0, open_hi=True,
                               doc="grain-membrane friction coefficient (default: contact.mu, the grains')")
    reference: str = setting("str", "cylinder", choices=("cylinder", "fitted"),
                             doc="stress-free shape: the cylinder it is made as (cylinder), or its shape on the "
                             "sample at the end of the isotropic ramp (fitted: solver.boundaries.membrane_fit)")


@dataclass(frozen=True)
class Contact:
    """``[contact]``: grain-grain (and grain-membrane) friction and penalty."""

    mu: float = setting("float", 0.28, 0.0, 1.0, open_hi=True, doc="friction coefficient (thesis 0.28)")
    penalty_scale: float = setting("float", 1.0, **_POS, doc="penalty scale of grain contacts and platens")


@dataclass(frozen=True)
class Loading:
    """``[loading]``: isotropic compression to the confining pressure, then axial compression."""

    confining_pressure: float = setting("pressure", 100e3, **_POS, doc="confining pressure (> 0)")
    axial_strain: float = setting("float", 0.10, 0.0, 0.25, open_lo=True, doc="target axial strain")
    iso_periods: float = setting("float", 150.0, **_POS, doc="isotropic ramp / T (T = H / c)")
    hold_periods: float = setting("float", 50.0, lo=0.0, doc="hold at the confining pressure / T")
    shear_periods: float = setting("float", 600.0, **_POS, doc="axial stage / T (when inertial_number is not set)")
    inertial_number: float = setting(
        "float", 0.0, lo=0.0, doc="axial stage at this inertial number I = eps_dot d sqrt(rho / sigma_3) (GDR MiDi "
        "2004): its length from the rate, independent of the grains' stiffness and the sample's size; "
        "0: the length is shear_periods")
    servo_tau_periods: float = setting("float", 20.0, **_POS, doc="servo time constant / T")
    servo_platens: str = setting("str", "top", choices=("top", "both"),
                                 doc="servo-controlled in the isotropic stage: the top platen, the bottom one fixed "
                                 "(top: the lab's pedestal), or both (both: the sample has a free rigid drift "
                                 "between them, module docstring 'End of the isotropic stage')")
    hold_end: str = setting("str", "rest", choices=("rest", "fixed"),
                            doc="end of the hold: at rest (rest: after hold_periods, chunks until the criterion "
                            "holds over a whole chunk, at most hold_max_periods) or after hold_periods (fixed)")
    hold_max_periods: float = setting("float", 1000.0, lo=0.0, doc="hold_end = rest: longest hold / T (the cap)")
    hold_chunk_periods: float = setting("float", 25.0, **_POS, doc="hold_end = rest: length of a checked chunk / T")
    rest_ratio: float = setting("float", 1e-2, **_POS, doc="at rest: E_K <= rest_ratio E_U at every record of a chunk")
    hold_band: float = setting("float", 0.02, **_POS,
                               doc="at rest: the applied axial stress within this fraction of sigma_3 at every "
                               "record of a chunk (the servo's band)")


@dataclass(frozen=True)
class Numerics:
    """``[numerics]``: damping, records."""

    damping_per_load_time: float = setting("float", 4.0, lo=0.0, doc="alpha x total loading time")
    dt_safety: float = setting("float", 0.9, 0.0, 1.0, open_lo=True, doc="fraction of the critical step")
    n_records: int = setting("int", 100, lo=10, doc="history records")


@dataclass(frozen=True)
class Output:
    """``[output]``: snapshots."""

    strains: list[float] = setting("floats", [0.025, 0.055, 0.075, 0.095], lo=0.0,
                                   doc="axial strains of the rose diagrams and barrelling profiles")
    checkpoint_every: int = setting("int", 20000, lo=0, hashed=False,
                                    doc="checkpoint interval, steps (0: only at --max-steps / SIGTERM)")


@dataclass(frozen=True)
class TriaxialScene(SceneSettings):
    """A resolved ``triaxial`` scene."""

    sample: Sample = table(Sample)
    mesh: Mesh = table(Mesh)
    material: Material = table(Material)
    membrane: MembraneSettings = table(MembraneSettings)
    contact: Contact = table(Contact)
    loading: Loading = table(Loading)
    numerics: Numerics = table(Numerics)
    output: Output = table(Output)


def read_scene(scene: dict) -> tuple[TriaxialScene, list[str]]:
    """The scene validated in one pass (every problem listed)."""
    s, problems = read_scene_tables(TriaxialScene, scene)
    if problems:
        return s, problems
    # the platens must be able to reach the target: the top one travels eps_a H, which must
    # leave the sample more than a grain's diameter
    h = 2.0 * s.sample.aspect * _cylinder_radius(s)
    if s.loading.hold_end == "rest" and s.loading.hold_max_periods < s.loading.hold_periods:
        problems.append(f"loading.hold_max_periods = {s.loading.hold_max_periods:g} is below loading.hold_periods = "
                        f"{s.loading.hold_periods:g}: the cap of the hold must be at least its minimum")
    if s.loading.axial_strain * h >= h - 2.0 * s.sample.grain_radius:
        problems.append(f"loading.axial_strain = {s.loading.axial_strain}: the platens cannot travel "
                        f"{s.loading.axial_strain * h:.3g} m in a sample {h:.3g} m high")
    return s, problems


def _mean_section(membrane, h0: float, walls) -> float:
    """The sample's mean cross-section V / H (m^2): the volume enclosed by the membrane and the
    platens over the platens' distance."""
    bottom, top = walls
    return membrane.volume / (h0 - bottom.advance - top.advance)


def _end_area(membrane) -> float:
    """The mean of the areas enclosed by the membrane's two rims (m^2): the discs that close its
    surface on the platens (the lab's cap area A_end)."""
    return 0.5 * sum(membrane.end_areas())


def axial_stress(force: float, sigma_r: float, end_area: float, mean_section: float) -> float:
    """Axial stress of a sample in a membrane (Pa, compression +) from the platen force F on the
    grains (N), the confining pressure sigma_r on the membrane, the area inside the rims A_end and
    the mean cross-section A_c = V / H (m^2): sigma_a = sigma_r + (F - sigma_r A_end) / A_c.

    This is the Love form of the applied loads, exactly: the pressure acts on the membrane's
    current surface S, which the two platen discs (areas A_end at z_b, z_t) close, so
    int_S n (x) x dA = V I - (z_t A_t - z_b A_b) e_z (x) e_z and the zz moment of the pressure
    plus the platens is -p V - H (F - p A_end); over V it is -sigma_a above. It is also the lab's
    reduction sigma_a = sigma_3 + q, q = (deviator load on the cap) / (corrected area), the cell
    pressure acting on the cap area. F / A_c alone (the area correction without the cap term)
    equals it only for a right cylinder (A_end = A_c); a membrane pressed into the boundary voids
    of a few-grain sample has A_c < A_end (measured: A_end H / V = 1.34 at 100 kPa) and there
    F / A_c over-states the axial load by sigma_r (A_end / A_c - 1)."""
    return sigma_r + (force - sigma_r * end_area) / mean_section


def isotropic_rest(rows: list[dict], rest_ratio: float, band: float) -> dict:
    """The end-of-hold test of the isotropic stage over one chunk's records (module docstring,
    "End of the isotropic stage"): at rest when at every record E_K <= ``rest_ratio`` E_U (the
    grains' kinetic and strain energy, the solver's ledger) and the applied axial stress is within
    ``band`` of the confining pressure, |sigma_a / sigma_r - 1| <= band (the servo in its band).

    Returns ``met`` (False without a record or a confining pressure), ``records`` and the chunk's
    worst ``max_kinetic_to_internal`` and ``max_axial_stress_deviation``."""
    ratio = [r["kinetic"] / r["internal"] if r["internal"] > 0 else math.inf for r in rows]
    dev = [abs(r["sigma_a"] / r["sigma_r"] - 1.0) if r["sigma_r"] > 0 else math.inf for r in rows]
    worst_ratio, worst_dev = max(ratio, default=math.nan), max(dev, default=math.nan)
    met = bool(rows) and bool(worst_ratio <= rest_ratio) and bool(worst_dev <= band)
    return {"met": met, "records": len(rows), "max_kinetic_to_internal": worst_ratio,
            "max_axial_stress_deviation": worst_dev}


@dataclass
class _Stage:
    """When the axial stage starts (s): planned (``hold_end = "fixed"``) or set when the sample
    is at rest (``"rest"``, :meth:`switch`); read by the top platen's axial motion. ``walls``: the
    servo-controlled ones, switched to displacement control together."""

    t_shear0: float
    walls: list
    switched: bool = False
    step: int | None = None
    criterion: dict | None = None

    def switch(self, t: float, step: int, criterion: dict | None) -> None:
        self.t_shear0, self.switched, self.step, self.criterion = float(t), True, int(step), criterion
        for w in self.walls:
            w.servo.switch_time = float(t)

    def state(self) -> dict:
        return {"t_shear0": self.t_shear0, "switched": self.switched, "step": self.step, "criterion": self.criterion}


def _cylinder_radius(s: TriaxialScene) -> float:
    v = s.sample.n_grains * 4.0 / 3.0 * math.pi * s.sample.grain_radius ** 3 / s.sample.solid_fraction
    return (v / (2.0 * math.pi * s.sample.aspect)) ** (1.0 / 3.0)


def fabric_tensor(normals: np.ndarray) -> np.ndarray:
    """Fabric tensor <n (x) n> of unit vectors (3 x 3; trace 1); zeros without any."""
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    if len(n) == 0:
        return np.zeros((3, 3))
    return np.einsum("ki,kj->ij", n, n) / len(n)


def _voigt(m: np.ndarray) -> np.ndarray:
    """Voigt [xx, yy, zz, yz, xz, xy] of a symmetric 3 x 3."""
    return np.array([m[0, 0], m[1, 1], m[2, 2], m[1, 2], m[0, 2], m[0, 1]])


def _voigt_diag_error(avg: np.ndarray, bnd: np.ndarray) -> list[float]:
    return [float(avg[i] / bnd[i] - 1.0) if bnd[i] != 0 else math.nan for i in range(3)]


def _platen_velocity(wall, t: float, dt: float) -> float:
    """A platen's axial velocity (m/s, positive up) in the step that ended at t: the servo's
    speed while it drives the platen, else the prescribed displacement's last step."""
    if wall.servo is not None and (wall.servo.switch_time is None or t - dt < wall.servo.switch_time):
        rate = wall.servo.speed
    else:
        rate = (float(wall.displacement(t)) - float(wall.displacement(t - dt))) / dt
    return rate * float(wall.normal[2])


class _Recorder:
    """History of the test and the snapshots at the chosen strains (on_record of the solver)."""

    def __init__(self, s: TriaxialScene, solver, walls, membrane, contact, h0: float, v0: float, a_platen: float,
                 stage: _Stage):
        self.s, self.solver, self.walls, self.mem, self.contact = s, solver, walls, membrane, contact
        self.h0, self.v0, self.a_platen, self.stage = h0, v0, a_platen, stage
        self.rows: list[dict] = []
        self.snapshots: list[dict] = []
        self.pending = sorted(s.output.strains)
        self.iso: dict | None = None
        self.out: Path | None = None
        #: rank 0: the active contact nodes of each snapshot (analysis.force_balance.NodalForces,
        #: force_balance_nodes.npz); None on the other ranks
        self.nodal: list = []

    def save(self, snapshots: bool = False) -> None:
        """Rank 0 keeps the records (``records.json``) and, when one was added, the snapshots
        (``snapshots.json``) in the run folder, so that a resumed run has every record before
        its checkpoint."""
        if self.out is None or self.solver.model.comm.rank != 0:
            return
        (self.out / "records.json").write_text(json.dumps({"rows": self.rows, "isotropic_stage": self.iso,
                                                           "stage": self.stage.state()}, default=float))
        if snapshots:
            (self.out / "snapshots.json").write_text(json.dumps(self.snapshots, default=float))
            _save_nodal(self.out / NODAL_FILE, self.snapshots, self.nodal)

    def restore(self, out: Path, step: int) -> None:
        """The records and snapshots of the run that wrote the checkpoint at ``step``
        (collective: rank 0 reads, all get them); those after ``step`` are dropped (the resumed
        run takes them again)."""
        comm = self.solver.model.comm
        data = None
        if comm.rank == 0:
            rec = json.loads((out / "records.json").read_text()) if (out / "records.json").exists() else {}
            snaps = json.loads((out / "snapshots.json").read_text()) if (out / "snapshots.json").exists() else []
            data = (rec, snaps)
        rec, snaps = comm.bcast(data, root=0)
        self.rows = [r for r in rec.get("rows", []) if r["step"] <= step]
        iso = rec.get("isotropic_stage")
        self.iso = iso if iso is not None and iso.get("step", math.inf) <= step else None
        st = rec.get("stage")
        if st and st.get("switched") and st.get("step") is not None and st["step"] <= step:
            # the isotropic stage had ended at rest before the checkpoint: the axial stage from there
            self.stage.switch(st["t_shear0"], st["step"], st.get("criterion"))
        self.snapshots = [sn for sn in snaps if sn.get("step", math.inf) <= step]
        self.nodal = _load_nodal(out / NODAL_FILE, self.snapshots) if comm.rank == 0 else [None] * len(self.snapshots)
        done = {sn["target_strain"] for sn in self.snapshots}
        self.pending = [e for e in sorted(self.s.output.strains) if e not in done]

    def __call__(self, sol, rec: dict) -> None:
        bottom, top = self.walls
        m = self.mem.membrane
        eps_a = (top.advance + bottom.advance) / self.h0
        f_top = rec[f"{top.name}_force"]
        # axial stress: the lab's sigma_3 + (F - sigma_3 A_end) / (V / H) (axial_stress: the Love
        # form of the pressure on the membrane and the platens' force); the membrane wraps into
        # the boundary voids of a few-grain sample, so V / H falls well below A_end
        sig_r = m.pressure
        a_c = _mean_section(m, self.h0, walls=self.walls)
        a_end = _end_area(m)
        sig_a = axial_stress(f_top, sig_r, a_end, a_c)
        vol = m.volume
        sigma = sol.cell_stress()
        avg = sol.model.comm.allreduce((sigma * sol.model.vol[:, None]).sum(axis=0)) / vol  # every rank's cells
        bnd = np.array([-sig_r, -sig_r, -sig_a, 0.0, 0.0, 0.0])
        # the boundary tractions the grains actually receive: membrane contact forces and the
        # platens' reactions, (1/V) sym(sum f (x) x) (equal to the grains' average at equilibrium)
        mom = self.mem.grain_force_moment()
        mom[2, 2] += -rec[f"{top.name}_force"] * top.position(sol.t)[2] + rec[f"{bottom.name}_force"] * \
            bottom.position(sol.t)[2]
        mom = 0.5 * (mom + mom.T) / vol
        bnd_c = _voigt(mom)
        # where the confining pressure goes (membrane's moments over V): what the grains
        # receive from the membrane = pressure + membrane internal + rim reactions
        split = {k: _voigt(0.5 * (m_ + m_.T) / vol) for k, m_ in self.mem.force_moments().items()}
        p = (sig_a + 2.0 * sig_r) / 3.0
        q = sig_a - sig_r
        row = {"t": sol.t, "step": sol.step_count, "axial_strain": eps_a, "axial_strain_shear": self.shear_strain(sol),
               "volumetric_strain": (self.v0 - vol) / self.v0, "sigma_a": sig_a, "sigma_r": sig_r, "q": q,
               "p": p, "q_over_p": q / p if p > 0 else math.nan, "volume": vol,
               "sigma_a_mean_section": f_top / a_c, "end_area": a_end, "mean_section": a_c,
               "kinetic": rec["kinetic"], "internal": rec["internal"], "balance_residual": rec["balance_residual"],
               "n_contact": rec["n_contact"], "membrane_kinetic": rec.get(f"{self.mem.name}_kinetic", math.nan),
               "membrane_strain_energy": rec.get(f"{self.mem.name}_strain_energy", math.nan)}
        row.update({f"average_grain_stress_{c}": float(v) for c, v in zip(("xx", "yy", "zz", "yz", "xz", "xy"), avg)})
        row.update({f"boundary_stress_{c}": float(v) for c, v in zip(("xx", "yy", "zz", "yz", "xz", "xy"), bnd)})
        row.update({f"boundary_traction_stress_{c}": float(v)
                    for c, v in zip(("xx", "yy", "zz", "yz", "xz", "xy"), bnd_c)})
        for k in ("pressure", "internal", "rim"):
            row.update({f"membrane_{k}_stress_{c}": float(v) for c, v in zip(("xx", "yy", "zz"), split[k][:3])})
        row.update(self.affine_motion(sol, row["p"]))
        self.rows.append(row)
        if not self.stage.switched or sol.t <= self.stage.t_shear0 + 0.5 * sol.dt:
            # the last record of the isotropic stage (before the axial loading starts)
            self.iso = {"t": sol.t, "step": sol.step_count, "average_grain_stress": avg.tolist(),
                        "boundary_stress": bnd.tolist(),
                        "boundary_traction_stress": bnd_c.tolist(),
                        "rel_error_diagonal_vs_tractions": _voigt_diag_error(avg, bnd_c),
                        "difference": (avg - bnd).tolist(), "rel_error_diagonal": _voigt_diag_error(avg, bnd),
                        "kinetic_to_internal": rec["kinetic"] / max(rec["internal"], 1e-300),
                        "end_area": a_end, "mean_section": a_c, "sigma_a_mean_section": f_top / a_c,
                        "membrane_profile": dict(zip(("z", "r"), (a.tolist() for a in m.radius_profile()))),
                        "membrane_share": {f"{k}_stress": split[k].tolist() for k in ("pressure", "internal", "rim")}}
        n_snap = len(self.snapshots)
        while self.pending and row["axial_strain_shear"] >= self.pending[0]:
            self.snapshots.append(self.snapshot(self.pending.pop(0), eps_a, row["axial_strain_shear"]))
            # the active contact nodes (force balance, ch. 7.3.4): gathered to rank 0 (collective)
            from fem_grains.analysis.force_balance import gather_nodal_forces

            self.nodal.append(gather_nodal_forces(sol.model, [self.contact], sol.u.array))
        self.save(snapshots=len(self.snapshots) > n_snap)

    def affine_motion(self, sol, p: float) -> dict:
        """The grains' kinetic energy relative to the platens' affine field (summed over the
        ranks' owned nodes), the axial strain rate and the inertial number at this record
        (:mod:`fem_grains.analysis.affine_motion`)."""
        from fem_grains.analysis.affine_motion import fluctuating_kinetic_energy, inertial_number

        bottom, top = self.walls
        z = [w.position(sol.t)[2] for w in (bottom, top)]
        vz = [_platen_velocity(w, sol.t, sol.dt) for w in (bottom, top)]
        own = slice(0, 3 * sol.model.n_owned)
        e = fluctuating_kinetic_energy(sol.mass[own], sol.v.array[own], sol.model.x0[own] + sol.u.array[own],
                                       z[0], z[1], vz[0], vz[1])
        rate = (vz[0] - vz[1]) / (z[1] - z[0])  # compressive positive (1/s)
        return {"fluctuating_kinetic": sol.model.comm.allreduce(e), "axial_strain_rate": rate,
                "inertial_number": inertial_number(rate, 2.0 * self.s.sample.grain_radius, self.s.material.rho, p)}

    def shear_strain(self, sol) -> float:
        """The axial strain of the axial stage (the lab's: from the start of the axial loading,
        over the height then): 0 before it; the snapshots' ``output.strains`` are these."""
        if not self.stage.switched or sol.t < self.stage.t_shear0:
            return 0.0
        adv = sum(w.advance for w in self.walls)
        adv0 = sum(w.switch_advance if math.isfinite(w.switch_advance) else w.advance for w in self.walls)
        return (adv - adv0) / (self.h0 - adv0)

    def snapshot(self, target: float, eps_a: float, eps_shear: float) -> dict:
        z, r = self.mem.membrane.radius_profile()
        st = self.contact.last
        normals = np.zeros((0, 3))
        if st is not None and st.n_active:
            f = st.force[st.fn > 0]
            normals = f / np.linalg.norm(f, axis=1)[:, None]
        comm = self.solver.model.comm
        if comm.size > 1:  # every rank's contacts (collective)
            normals = np.concatenate(comm.allgather(normals)).reshape(-1, 3)
        return {"target_strain": target, "axial_strain": eps_a, "axial_strain_shear": eps_shear,
                "step": self.solver.step_count, "profile_z": z.tolist(), "profile_r": r.tolist(),
                "n_active_nodes": int(len(normals)), "normals": normals.tolist(),
                "fabric_tensor": fabric_tensor(normals).tolist(), "chains": self.chains(eps_shear)}

    def chains(self, eps_shear: float = math.nan) -> dict | None:
        """Force chains against stress chains at this strain (ch. 7.3.5, Fig. 7-8; collective;
        ``chains.png``: the picture of both sets at the latest snapshot, :func:`plot_chains`).

        :func:`fem_grains.analysis.chains.chain_summary` of the grain-grain contacts (a pair's
        force is the sum of its nodal contact forces, both ways; membrane and platen contacts
        are not grain pairs) against each grain's volume-mean von Mises stress, and beside it
        the grains of the highest volume-mean major principal stress (the most compressive
        principal value, compression counted positive). None on ranks other than 0.
        """
        from fem_grains.analysis.chains import (chain_summary, gather_nodal_contacts, grain_centroids,
                                                pair_contact_forces, plot_chains)
        from fem_grains.solver.materials import von_mises

        model = self.solver.model
        sigma = self.solver.cell_stress()
        labels = np.asarray(model.mbm.body_ids, dtype=np.int64)
        g = np.searchsorted(labels, model.cell_body)
        full = sigma[:, [0, 5, 4, 5, 1, 3, 4, 3, 2]].reshape(-1, 3, 3)  # Voigt [xx, yy, zz, yz, xz, xy]
        major = -np.linalg.eigvalsh(full)[:, 0] if len(full) else np.zeros(0)
        n = len(labels)
        local = np.column_stack([np.bincount(g, model.vol, minlength=n),
                                 np.bincount(g, model.vol * von_mises(sigma), minlength=n),
                                 np.bincount(g, model.vol * major, minlength=n)])
        glob = np.empty_like(local)
        model.comm.Allreduce(np.ascontiguousarray(local), glob, op=MPI.SUM)
        contacts = gather_nodal_contacts(model, [self.contact])
        centroids = grain_centroids(model, self.solver.u.array, labels)  # collective
        if model.comm.rank != 0:
            return None
        vol = np.maximum(glob[:, 0], 1e-300)
        pf = pair_contact_forces(*contacts)
        summary = chain_summary(pf, labels, glob[:, 1] / vol, extra_measures={"major_principal_stress": glob[:, 2] / vol})
        if self.out is not None:  # chains.png: both sets at the latest output strain (Fig. 7-8)
            plot_chains(centroids, labels, pf, glob[:, 1] / vol, summary, self.out / "chains.png",
                        title=f"force chains against stress chains, {len(labels)} grains, axial strain "
                              f"{100 * eps_shear:.2f} % of the axial stage (cf. Fig. 7-8)")
        return summary


def axial_stage_periods(loading: Loading, diameter: float, density: float, transit_time: float) -> float:
    """Length of the axial stage in transit times T = H / c: ``loading.shear_periods``, or, when
    ``loading.inertial_number`` I is set (> 0), the length at which the constant axial strain rate
    (after the smooth start, which costs 5 % of the stage) is eps_dot = I / (d sqrt(rho /
    sigma_3)) (GDR MiDi 2004, :func:`fem_grains.analysis.affine_motion.inertial_number` with p' =
    sigma_3): axial_strain / (0.95 eps_dot T). The inertial number fixes the rate in physical
    time, so that it does not change with the grains' stiffness (T ~ sqrt(rho / E)) or with the
    sample's height, as a length in T does."""
    if not loading.inertial_number:
        return float(loading.shear_periods)
    rate = loading.inertial_number / (diameter * math.sqrt(density / loading.confining_pressure))
    return loading.axial_strain / (0.95 * rate * transit_time)


def _build(s: TriaxialScene, comm, log):
    from fem_grains.meshing import assembly
    from fem_grains.meshing.membrane import cylinder_surface
    from fem_grains.meshing.deposition import cylinder_deposited_sites
    from fem_grains.meshing.packings import cylinder_dense_sites, cylinder_fcc_sites
    from fem_grains.meshing.primitives import SphereSpec, mesh_spheres, translate_copies
    from fem_grains.meshing.seat_packing import seat_sphere_packing
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import ServoControl, ServoWall
    from fem_grains.solver.boundaries.membrane import Membrane, MembraneInteraction
    from fem_grains.solver.boundaries.platens import smoothstep
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.theory import fcc_face_stiffness

    sm, ld = s.sample, s.loading
    R = sm.grain_radius
    x = cells = body = None
    dims = None
    packing_report = None
    if comm.rank == 0:
        if sm.packing == "fcc":
            centres, rc, hc = cylinder_fcc_sites(sm.n_grains, R, sm.aspect, sm.gap)
        elif sm.packing == "jammed":
            t_dep = time.perf_counter()
            dep = cylinder_deposited_sites(sm.n_grains, R, sm.aspect, sm.gap, sm.seed)
            centres, rc, hc = dep.centres, dep.cylinder_radius, dep.height
            packing_report = dict(dep.report, build_s=time.perf_counter() - t_dep)
            log(f"deposition: {packing_report}")
        else:
            centres, rc, hc = cylinder_dense_sites(sm.n_grains, R, sm.solid_fraction, sm.aspect, sm.gap, sm.seed)
        log(f"packing ({sm.packing}): {len(centres)} grains in a cylinder of radius {rc:.4g} m, height {hc:.4g} m")
        t_mesh = time.perf_counter()
        if sm.packing == "jammed":
            # one gmsh sphere copied to every site: the same chord sag (seating tolerance) and
            # stable step for every grain, not the worst of hundreds of meshes (measured at 400
            # grains: one mesh's sag 44 um against the median 21 um, and the step's limiting element)
            x1, c1, _ = mesh_spheres([SphereSpec(R, s.mesh.mr)])
            x, cells, body = translate_copies(x1, c1, centres)
        else:
            x, cells, body = mesh_spheres([SphereSpec(R, s.mesh.mr, center=tuple(c)) for c in centres])
        log(f"meshing: {len(cells)} cells in {time.perf_counter() - t_mesh:.1f} s")
        if sm.packing != "jammed":
            # the membrane rests on the outermost grains (their mesh nodes lie on the spheres)
            rc = float(np.max(np.hypot(x[:, 0], x[:, 1]))) + sm.gap
        # jammed: the deposition's cylinder and top (the wall spheres at r_c - R - gap, the
        # highest sphere R + gap below the top platen), on which the seating puts their nodes
        if sm.packing in ("fcc", "jammed") and sm.seat:
            # the packing's contacts, the platens and the membrane closed at the facets (strain free)
            if sm.packing == "fcc":
                hc = float(np.max(x[:, 2])) + sm.gap
            x, seat_report = seat_sphere_packing(x, cells, body, centres, R, sm.gap, z_lo=0.0, z_hi=hc, r_wall=rc)
            log(f"seating: {seat_report}")
        dims = (rc, hc, len(centres), packing_report)
    rc, hc, n_made, packing_report = comm.bcast(dims, root=0)
    mbm = assembly.from_arrays(comm, x, cells, body)
    mat = LinearElastic(s.material.E, s.material.nu, s.material.rho, name="grain")
    model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
    c = mat.wave_speed
    T = hc / c
    t_iso = ld.iso_periods * T
    t_shear0 = t_iso + ld.hold_periods * T  # the planned start of the axial stage (hold_end = "rest": the earliest)
    shear_periods = axial_stage_periods(ld, 2.0 * R, s.material.rho, T)
    t_end = t_shear0 + shear_periods * T
    rest = ld.hold_end == "rest"
    ms = s.membrane
    h_grain = 2.0 * R * s.mesh.mr
    h_m = s.mesh.membrane_element_size or 0.7 * h_grain
    n_theta = max(8, math.ceil(2 * math.pi * rc / h_m))
    rm = rc / math.cos(math.pi / n_theta) * (1.0 + 1e-4)
    surf = cylinder_surface(rm, hc, h_m)
    omega_b = math.sqrt(ms.E / (ms.rho * (1 - ms.nu ** 2))) / rm
    membrane = Membrane(surf, ms.thickness, ms.E, ms.nu, ms.rho, ends=ms.ends,
                        damping=2.0 * ms.damping_ratio * omega_b, wrinkling=ms.wrinkling, bending=ms.bending)
    sigma3 = ld.confining_pressure

    def stress(t: float) -> float:
        return sigma3 * smoothstep(t / t_iso)

    a_platen = 0.5 * surf.n_theta * rm ** 2 * math.sin(2 * math.pi / surf.n_theta)
    rate = ld.axial_strain / (0.95 * shear_periods * T)  # the smooth start (t_acc) costs half of t_acc
    t_acc = 0.1 * shear_periods * T

    stage = _Stage(t_shear0, [], switched=not rest)

    def axial(t: float) -> float:
        # constant strain rate reached smoothly over t_acc (zero at the switch)
        u = max(t - stage.t_shear0, 0.0)
        return rate * hc * ((u ** 2 / (2 * t_acc)) if u < t_acc else (u - 0.5 * t_acc))

    # servo gain: the sample's axial stiffness, bounded by a secant modulus of 2000 sigma_3 (a
    # dense sand's order at 100 kPa): the FCC-face Hertz estimate alone (k ~ 1e6 N/m) lets the
    # control plate creep at F* / (k tau) before the grains' facets touch the platen
    # The secant modulus scales with the grains' stiffness as Hertzian contacts' E^(2/3)
    # (effective-medium theory: M ~ (E* / (1 - nu^2))^(2/3) p^(1/3), Walton 1987): the 70 GPa
    # bound on 700 MPa grains made a servo 21 x too slow (a deposited 200-grain sample: sigma_a
    # 75 kPa against 100 at the end of the ramp, then creeping past 107 kPa in the hold)
    k_servo = min(fcc_face_stiffness(sigma3, R, s.material.E, s.material.nu, math.sqrt(a_platen)),
                  2000.0 * sigma3 * (s.material.E / 70e9) ** (2.0 / 3.0) * a_platen / hc)
    tau = ld.servo_tau_periods * T
    v_max = 20.0 * rate * hc + hc * 1e-3 / T
    walls = []

    def section() -> float:
        # the servo's area: the area inside the rims, so that sigma_a = sigma_3 + (F - sigma_3
        # A_end) / A_c (axial_stress) is sigma_3 in the isotropic stage: F = sigma_3 A_end
        return _end_area(membrane)

    for name, z, normal, disp in (("bottom", 0.0, (0, 0, 1.0), lambda t: 0.0), ("top", hc, (0, 0, -1.0), axial)):
        ctl = None
        if name == "top" or ld.servo_platens == "both":
            # hold_end = "rest": the servo until the stage switches it (_Stage.switch)
            ctl = ServoControl(stress, section, k_servo, tau, max_speed=v_max, switch_time=None if rest else t_shear0,
                               t_check=t_iso)
        walls.append(ServoWall(name, (0.0, 0.0, z), normal, servo=ctl, displacement=disp,
                               penalty_scale=s.contact.penalty_scale))
    bottom, top = walls
    stage.walls = [w for w in walls if w.servo is not None]

    def rims(t: float):
        return bottom.position(t) - bottom.point, top.position(t) - top.point

    contact = BodyContact("contact", mu=s.contact.mu, penalty_scale=s.contact.penalty_scale)
    mu_m = s.contact.mu if ms.mu is None else ms.mu
    mem = MembraneInteraction(membrane, stress, rims, mu=mu_m, penalty_scale=ms.penalty_scale)
    settings = Settings(dt_safety=s.numerics.dt_safety, damping=s.numerics.damping_per_load_time / t_end)
    acts = [bottom, top, contact, mem]
    fit = None
    if ms.reference == "fitted":
        # made stress-free on the sample once the confining pressure is on (before the
        # membrane's own interaction: module docstring of solver.boundaries.membrane_fit)
        from fem_grains.solver.boundaries.membrane_fit import MembraneFit

        fit = MembraneFit(membrane, t_iso)
        acts.insert(3, fit)
    solver = ExplicitSolver(model, acts, settings=settings, travel=ld.axial_strain * hc)
    return dict(solver=solver, walls=walls, membrane=mem, contact=contact, hc=hc, rc=rc, rm=rm, a_platen=a_platen,
                t_iso=t_iso, t_shear0=t_shear0, t_end=t_end, T=T, shear_periods=shear_periods, stage=stage,
                n_cells=model.n_global_cells(), n_grains=n_made, fit=fit, packing=packing_report)


def run_scene(settings: TriaxialScene, out_dir: Path, comm=None, resume: bool = False,
              max_steps: int | None = None, progress: bool = True) -> dict:
    """Run a resolved ``triaxial`` scene into ``out_dir``; returns the summary (module docstring)."""
    import sys

    from mpi4py import MPI

    if not isinstance(settings, TriaxialScene):
        raise TypeError(f"run_scene needs the resolved scene, got {type(settings).__name__}")
    comm = MPI.COMM_WORLD if comm is None else comm
    s = settings
    out, h, ckpt = open_run_folder(s, out_dir, comm, resume)
    if resume:
        done = None
        if comm.rank == 0 and (out / "summary.json").exists():
            prev = json.loads((out / "summary.json").read_text())
            done = prev if not prev.get("stopped_early", True) else None
        done = comm.bcast(done, root=0)
        if done is not None:
            if progress and comm.rank == 0:
                sys.stderr.write(f"{out}: the run had finished; nothing to resume (summary.json kept)\n")
            return done

    def log(msg: str) -> None:
        if progress and comm.rank == 0:
            sys.stderr.write(msg + "\n")

    t0 = time.perf_counter()
    b = _build(s, comm, log)
    solver, mem = b["solver"], b["membrane"]
    meta = {"scene_hash": h}
    v0 = mem.membrane.enclosed_volume(mem.membrane.x0)
    recorder = _Recorder(s, solver, b["walls"], mem, b["contact"], b["hc"], v0, b["a_platen"], b["stage"])
    recorder.out = out
    if resume:
        solver.load_checkpoint(ckpt, meta)
        recorder.restore(out, solver.step_count)
        log(f"triaxial: resumed at t = {solver.t:.4e} s (step {solver.step_count}), {len(recorder.rows)} records "
            f"and {len(recorder.snapshots)} snapshots kept")
    else:
        solver.prepare()
    log(f"triaxial: {b['n_cells']} cells, membrane {mem.membrane.n} nodes; {solver.stable.describe()}; "
        f"dt {solver.dt:.3g} s")
    t_setup = time.perf_counter() - t0
    n_steps_total = int(math.ceil(b["t_end"] / solver.dt))
    t1 = time.perf_counter()
    try:
        _run_stages(s, b, recorder, max_steps, dict(out_dir=out, progress=progress, label="triaxial", checkpoint=ckpt,
                                                    checkpoint_meta=meta,
                                                    checkpoint_every=s.output.checkpoint_every or None))
    except InstabilityError as e:
        if e.last_good is not None:
            raise
        # the membrane's own stops (a folded triangle, a grain through it) come from inside its
        # hook: the last state that passed the solver's checks is written here
        raise InstabilityError(str(e), solver.write_last_good_state(out)) from None
    wall = time.perf_counter() - t1
    if not recorder.rows or recorder.rows[-1]["step"] != solver.step_count:
        # a run stopped before its next record (--max-steps): record the state it stopped at
        en = solver.energies
        rec = {"kinetic": en.kinetic, "internal": en.internal, "balance_residual": en.residual(),
               "n_contact": solver._n_contact}
        for wl in b["walls"]:
            rec.update(wl.record(comm))
        recorder.out = None  # off the record schedule: in this summary, not in the resumable records
        recorder(solver, rec)
    rows = recorder.rows
    summary: dict[str, Any] = {
        "type": "triaxial", "scene_hash": h, "steps": solver.step_count, "steps_planned": n_steps_total,
        "t": solver.t, "stopped_early": bool(solver.stopped_early), "wall_s": wall, "setup_s": t_setup,
        "n_grains": b["n_grains"], "n_cells": b["n_cells"], "membrane_nodes": mem.membrane.n,
        "sample_radius": b["rc"], "sample_height": b["hc"], "membrane_radius": b["rm"],
        "transit_time": b["T"], "t_isotropic_end": b["t_shear0"], "axial_stage_transit_times": b["shear_periods"],
        "solver": solver.report(),
        "membrane_time_s": mem.time_s, "membrane_time_fraction": mem.time_s / max(wall, 1e-300),
    }
    if b["packing"] is not None:  # sample.packing = "jammed": the deposition's report (meshing.deposition)
        summary["packing"] = b["packing"]
    if mem.membrane.bending is not None:  # membrane.bending: the shell's hinge energy at the end, J
        summary["membrane_bending_energy"] = mem.membrane.bending.energy(mem.membrane.x)
        summary["membrane_strain_energy"] = mem.membrane.strain_energy
    if b["fit"] is not None:  # membrane.reference = "fitted"
        summary["membrane_fit"] = {"fitted_at": b["fit"].fitted_at, "fit_time": b["fit"].fit_time,
                                   "released_energy": b["fit"].released}
    if rows:
        last = rows[-1]
        summary.update(
            axial_strain=last["axial_strain"], axial_strain_shear=last["axial_strain_shear"],
            volumetric_strain=last["volumetric_strain"], q=last["q"],
            q_over_p=last["q_over_p"],
            average_grain_stress=[last[f"average_grain_stress_{c}"] for c in ("xx", "yy", "zz", "yz", "xz", "xy")],
            boundary_stress=[last[f"boundary_stress_{c}"] for c in ("xx", "yy", "zz", "yz", "xz", "xy")],
            boundary_traction_stress=[last[f"boundary_traction_stress_{c}"] for c in ("xx", "yy", "zz", "yz", "xz", "xy")],
            max_kinetic_to_internal_after_isotropic=max(
                (r["kinetic"] / max(r["internal"], 1e-300) for r in rows if r["t"] >= b["t_shear0"]), default=None),
        )
        after = [r for r in rows if r["t"] >= b["stage"].t_shear0]
        summary.update(  # the axial stage's motion relative to the platens' affine field (affine_motion)
            max_fluctuating_kinetic_to_internal_after_isotropic=max(
                (r["fluctuating_kinetic"] / max(r["internal"], 1e-300) for r in after), default=None),
            inertial_number=last["inertial_number"], axial_strain_rate=last["axial_strain_rate"],
            max_inertial_number_after_isotropic=max((r["inertial_number"] for r in after), default=None))
    summary["isotropic_stage"] = recorder.iso
    summary["isotropic_stage_end"] = _stage_end_summary(s, b)
    summary["snapshots"] = [{k: v for k, v in snap.items() if k != "normals"} for snap in recorder.snapshots]
    summary["force_chains_vs_stress_chains"] = [
        {"target_strain": snap["target_strain"], "axial_strain": snap["axial_strain"],
         "axial_strain_shear": snap.get("axial_strain_shear"), **(snap["chains"] or {})}
        for snap in recorder.snapshots]
    balance = _force_balance(recorder.snapshots, recorder.nodal) if comm.rank == 0 else None
    summary["force_balance"] = comm.bcast(None if balance is None else balance[1], root=0)
    if comm.rank == 0:
        if rows:
            with open(out / "triaxial.csv", "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
            _plot(rows, recorder.snapshots, out / "triaxial.png", b["rc"])
        if recorder.snapshots:
            _roses(recorder.snapshots, out / "roses.png")
            from fem_grains.analysis.force_balance import plot_force_balance

            plot_force_balance(balance[0], out / "force_balance.png",
                               title=f"force balance between the output strains, {b['n_grains']} grains (cf. Fig. 7-7)")
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


def _run_stages(s: TriaxialScene, b: dict, recorder: _Recorder, max_steps: int | None, run_kw: dict) -> None:
    """The isotropic ramp and hold, then the axial stage (collective; module docstring, "End of
    the isotropic stage"), in consecutive calls of the solver's ``run`` that share one
    ``max_steps`` budget and the record interval of the planned schedule. ``hold_end = "rest"``:
    after the ramp and ``hold_periods``, chunks of ``hold_chunk_periods`` on a fixed grid (so that
    a resumed run checks at the same times) until :func:`isotropic_rest` holds over the chunk
    just run, or the hold reaches ``hold_max_periods``; then the stage switches (:class:`_Stage`)."""
    solver, stage, ld, T = b["solver"], b["stage"], s.loading, b["T"]
    every = b["t_end"] / max(10, s.numerics.n_records)
    left = [max_steps]

    def advance(t_to: float, n_min: int = 1) -> bool:
        if left[0] is not None and left[0] <= 0:  # spent at the end of the previous call
            solver.write_checkpoint(run_kw["checkpoint"], run_kw["checkpoint_meta"])
            solver.stopped_early = True
            return False
        s0 = solver.step_count
        extra = {} if left[0] is None else {"max_steps": left[0]}
        solver.run(t_to, n_records=max(n_min, round((t_to - solver.t) / every)), on_record=recorder, **run_kw, **extra)
        if left[0] is not None:
            left[0] -= solver.step_count - s0
        return not solver.stopped_early

    def window(chunk: float) -> dict:
        dt = solver.dt
        return isotropic_rest([r for r in recorder.rows if solver.t - chunk + 0.5 * dt < r["t"] <= solver.t + 0.5 * dt],
                              ld.rest_ratio, ld.hold_band)

    t_min, chunk = b["t_shear0"], ld.hold_chunk_periods * T
    if not stage.switched:  # hold_end = "rest"
        t_cap = b["t_iso"] + ld.hold_max_periods * T
        if solver.t < t_min - 0.5 * solver.dt and not advance(t_min):
            return
        while not stage.switched:
            k = math.floor((solver.t - t_min) / chunk + 1e-6)
            capped = solver.t >= t_cap - 0.5 * solver.dt
            if capped or solver.t - (t_min + k * chunk) < solver.dt:  # on the chunks' grid: check
                crit = window(chunk)
                if crit["met"] or capped:
                    stage.switch(solver.t, solver.step_count, crit)
                    recorder.save()  # a checkpoint after this step resumes in the axial stage
                    break
            if not advance(min(t_min + (k + 1) * chunk, t_cap), n_min=RECORDS_PER_CHUNK):
                return
    elif stage.step is None:  # hold_end = "fixed": the same test reported, not acted on
        if solver.t < t_min - 0.5 * solver.dt and not advance(t_min):
            return
        stage.step, stage.criterion = solver.step_count, window(chunk)
        recorder.save()
    b["t_shear0"] = stage.t_shear0  # from here on the actual start of the axial stage (the summary's)
    advance(stage.t_shear0 + b["shear_periods"] * T)


#: The active contact nodes of every snapshot (rank 0; beside snapshots.json, kept by --resume).
NODAL_FILE = "force_balance_nodes.npz"


def _save_nodal(path: Path, snaps: list[dict], nodal: list) -> None:
    """``force_balance_nodes.npz``: for snapshot k the arrays ``k_node``, ``k_normal_force``,
    ``k_tangential_force``, ``k_displacement`` (:class:`~fem_grains.analysis.force_balance.NodalForces`)
    and, per snapshot, ``target_strain``, ``axial_strain``, ``step`` (written whole, then renamed)."""
    import os

    arrays = {"target_strain": np.array([sn["target_strain"] for sn in snaps], dtype=float),
              "axial_strain": np.array([sn["axial_strain"] for sn in snaps], dtype=float),
              "step": np.array([sn["step"] for sn in snaps], dtype=np.int64)}
    for k, rec in enumerate(nodal):
        if rec is not None:
            arrays.update({f"{k}_{name}": a for name, a in rec.arrays().items()})
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)


def _load_nodal(path: Path, snaps: list[dict]) -> list:
    """The nodal records of the kept snapshots from ``force_balance_nodes.npz`` (matched by step
    and target strain; None where the file has none: a run folder from before it existed)."""
    from fem_grains.analysis.force_balance import NodalForces

    out: list = [None] * len(snaps)
    if not path.exists():
        return out
    with np.load(path) as z:
        index = {(int(st), float(e)): k for k, (st, e) in enumerate(zip(z["step"], z["target_strain"]))}
        for i, sn in enumerate(snaps):
            k = index.get((int(sn["step"]), float(sn["target_strain"])))
            if k is not None and f"{k}_node" in z:
                out[i] = NodalForces(*(np.array(z[f"{k}_{name}"]) for name in
                                       ("node", "normal_force", "tangential_force", "displacement")))
    return out


def _force_balance(snaps: list[dict], nodal: list) -> tuple[list, list[dict]]:
    """Force balance of each interval between consecutive snapshots (ch. 7.3.4; rank 0):
    ``(force_balance, summary)`` pairs for the picture and the summaries for ``summary.json``
    ``force_balance`` (with the interval's target strains and measured axial strains)."""
    from fem_grains.analysis.force_balance import force_balance, force_balance_summary

    pairs = []
    for k in range(len(snaps) - 1):
        a, b = nodal[k], nodal[k + 1]
        if a is None or b is None:
            continue
        fb = force_balance(a, b)
        sm = force_balance_summary(fb, (snaps[k]["axial_strain"], snaps[k + 1]["axial_strain"]))
        sm = {"interval": f"i{k + 1}", "target_strains": [snaps[k]["target_strain"], snaps[k + 1]["target_strain"]],
              "steps": [snaps[k]["step"], snaps[k + 1]["step"]], **sm}
        pairs.append((fb, sm))
    return pairs, [sm for _, sm in pairs]


def _stage_end_summary(s: TriaxialScene, b: dict) -> dict:
    """``summary.json``'s ``isotropic_stage_end``: how the isotropic stage ended (the criterion,
    whether it was met, at which step and time, the hold's length)."""
    ld, st, T = s.loading, b["stage"], b["T"]
    crit = st.criterion or {}
    ended = st.step is not None
    return {"hold_end": ld.hold_end, "criterion": f"E_K <= {ld.rest_ratio:g} E_U (grains' kinetic and strain energy) "
            f"and |sigma_a / sigma_r - 1| <= {ld.hold_band:g} at every record of the last "
            f"{ld.hold_chunk_periods:g} T", "ended": ended, "met": crit.get("met") if ended else None,
            "step": st.step, "t": st.t_shear0 if ended else None,
            "hold_transit_times": (st.t_shear0 - b["t_iso"]) / T if ended else None,
            "min_hold_transit_times": ld.hold_periods,
            "max_hold_transit_times": ld.hold_max_periods if ld.hold_end == "rest" else ld.hold_periods,
            "capped": bool(ended and ld.hold_end == "rest" and not crit.get("met")),
            "rest_ratio": ld.rest_ratio, "band": ld.hold_band, "chunk_transit_times": ld.hold_chunk_periods,
            "records_in_chunk": crit.get("records"), "max_kinetic_to_internal": crit.get("max_kinetic_to_internal"),
            "max_axial_stress_deviation": crit.get("max_axial_stress_deviation"), "servo_platens": ld.servo_platens}


def _plot(rows: list[dict], snaps: list[dict], path: Path, r0: float) -> Path:
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    col = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    ea = 100 * col["axial_strain"]
    fig, ax = plt.subplots(2, 2, figsize=(10, 7.5))
    ax[0, 0].plot(ea, col["q"] / 1e3, "b-")
    ax[0, 0].set_ylabel("q = sigma_a - sigma_r (kPa)")
    ax[0, 1].plot(ea, col["q_over_p"], "r-")
    ax[0, 1].set_ylabel("q / p'")
    ax[1, 0].plot(ea, 100 * col["volumetric_strain"], "g-")
    ax[1, 0].set_ylabel("volumetric strain (%, compression +)")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xlabel("axial strain (%)")
    for sn in snaps:
        ax[1, 1].plot(1e3 * (np.asarray(sn["profile_r"]) - r0), 1e3 * np.asarray(sn["profile_z"]),
                      label=f"{100 * sn['axial_strain']:.1f} %")
    ax[1, 1].set_xlabel("membrane radius - sample radius (mm)")
    ax[1, 1].set_ylabel("height (mm)")
    ax[1, 1].set_title("barrelling profile (cf. Fig. 7-2)", fontsize=9)
    if snaps:
        ax[1, 1].legend(fontsize=8)
    fig.suptitle("triaxial compression with a flexible membrane (cf. Fig. 7-3)")
    fig.tight_layout()
    return save_figure(fig, path)


def _roses(snaps: list[dict], path: Path) -> Path:
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    planes = (("XY", 0, 1), ("XZ", 0, 2), ("YZ", 1, 2))
    fig = plt.figure(figsize=(3.2 * 3, 3.0 * len(snaps)))
    for i, sn in enumerate(snaps):
        n = np.asarray(sn["normals"]).reshape(-1, 3)
        for j, (name, a, b) in enumerate(planes):
            ax = fig.add_subplot(len(snaps), 3, 3 * i + j + 1, projection="polar")
            ang = np.arctan2(n[:, b], n[:, a]) % np.pi  # a normal and its opposite are one direction
            hist, edges = np.histogram(np.concatenate([ang, ang + np.pi]), bins=36, range=(0, 2 * np.pi))
            ax.bar(edges[:-1], hist, width=2 * np.pi / 36, align="edge", alpha=0.7)
            ax.set_yticklabels([])
            ax.set_title(f"{name}, eps_a {100 * sn['axial_strain']:.1f} %, {sn['n_active_nodes']} nodes", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
