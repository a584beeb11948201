"""Scene type ``fcc_triaxial``: an FCC array of spheres under triaxial compression (thesis ch. 4.3).

The schema is declared once, one frozen dataclass of typed settings per table (``[sample]``,
``[mesh]``, ``[material]``, ``[contact]``, ``[loading]``, ``[numerics]``, ``[output]``; the keys
and their meaning: ``docs/thornton.md``); :func:`read_scene` validates the whole scene in one
pass into an :class:`FccTriaxialScene`, whose :meth:`~FccTriaxialScene.params` are the
:class:`~fem_grains.workflow.fcc_array.FccTriaxialParams` of the test that :func:`run_scene` runs
(:class:`~fem_grains.workflow.fcc_array.FccTriaxialRun`: the sample, its walls or mirror planes,
the servo, the loading stages and the failure detection, shared with the validation case
``thornton``).

Outputs: ``checkpoint.h5``, the record ``thornton.json`` and chart ``thornton.png`` (Fig. 4-7a),
``scene.json`` (the resolved scene with its hash) and ``summary.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fem_grains.errors import InputError
from fem_grains.scene import SceneSettings, open_run_folder, read_scene_tables, setting, table
from fem_grains.workflow.fcc_array import BOUNDARIES, FccTriaxialParams

__all__ = ["FccTriaxialScene", "read_scene", "run_scene", "OUTPUTS"]

#: Files a run writes into its folder (deleted by ``--overwrite``).
OUTPUTS = ("thornton.json", "thornton.png", "scene.json", "checkpoint.h5.tmp", "last_good_state.h5")

_D = FccTriaxialParams()
_POS = dict(lo=0.0, open_lo=True)


@dataclass(frozen=True)
class Sample:
    """``[sample]``: the array and its boundaries."""

    boundary: str = setting("str", _D.boundary, choices=BOUNDARIES,
                            doc="unit cell of the infinite array (moving mirror planes) or rigid frictionless walls")
    cells: list[int] = setting("ints", [2, 2, 2], lo=1, size=3, doc="rigid walls: FCC cells along x, y, z (>= 2)")
    R: float = setting("length", _D.R, **_POS, doc="sphere radius")


@dataclass(frozen=True)
class Mesh:
    """``[mesh]``: the hybrid sphere meshes, refined at the contact points."""

    mr: float = setting("float", _D.mr, 0.0, 1.0, open_lo=True, open_hi=True, doc="surface MR = s/2R (Eq. 4-1)")
    core_mr: float = setting("float", _D.core_mr, 0.0, 1.0, open_lo=True, open_hi=True, doc="core MR (hybrid mesh)")
    h_contact: float = setting("length", _D.h_contact, **_POS, doc="element size at the contact points")
    contact_radius: float | None = setting("length", None, **_POS,
                                           doc="radius of the refined patches (default 4 h_contact)")
    grading: float = setting("float", _D.grading, **_POS, doc="size growth beyond the patches (m/m)")


@dataclass(frozen=True)
class Material:
    """``[material]``: the spheres' material."""

    E: float = setting("pressure", _D.E, **_POS, doc="Young's modulus")
    nu: float = setting("float", _D.nu, -1.0, 0.5, open_lo=True, open_hi=True, doc="Poisson's ratio")
    rho: float = setting("float", _D.rho, **_POS, doc="density, kg/m^3")
    yield_stress: float | None = setting("pressure", None, **_POS,
                                         doc="J2 yield stress (ch. 3.3.1 hardening); absent: elastic")


@dataclass(frozen=True)
class Contact:
    """``[contact]``: frictional contact between the spheres (and the walls' penalty)."""

    mu: float = setting("float", _D.mu, 0.0, 1.0, open_hi=True, doc="interparticle friction")
    penalty_scale: float = setting("float", _D.penalty_scale, **_POS, doc="penalty scale of contacts and walls")


@dataclass(frozen=True)
class Loading:
    """``[loading]``: isotropic compression, hold, then axial compression (ch. 4.3.1), times in T_c."""

    sigma3: float = setting("pressure", _D.sigma3, **_POS, doc="confining stress (servo target, > 0)")
    iso_periods: float = setting("float", _D.iso_periods, **_POS, doc="isotropic ramp / T_c")
    hold_periods: float = setting("float", _D.hold_periods, **_POS, doc="hold at sigma3 / T_c")
    accel_periods: float = setting("float", _D.accel_periods, **_POS, doc="smooth start of the axial strain rate / T_c")
    shear_periods: float = setting("float", _D.shear_periods, **_POS, doc="shear stage / T_c")
    axial_strain_max: float = setting("float", _D.axial_strain_max, **_POS, doc="axial strain at the end of shearing")
    stop_after: float = setting("float", _D.stop_after, lo=1.0, doc="stop at this multiple of the failure strain")
    servo_tau_periods: float = setting("float", _D.servo_tau_periods, **_POS, doc="servo time constant / T_c (walls)")


@dataclass(frozen=True)
class Numerics:
    """``[numerics]``: selective mass scaling and records."""

    mass_scaling_dt: Any = setting("any", "auto", doc="selective mass scaling step (s), 'auto' or false")
    n_records: int = setting("int", _D.n_records, lo=10, doc="history records")


@dataclass(frozen=True)
class Output:
    """``[output]``: checkpoints."""

    checkpoint_every: int = setting("int", 0, lo=0, doc="checkpoint interval, steps (0: only at --max-steps/SIGTERM)")


@dataclass(frozen=True)
class FccTriaxialScene(SceneSettings):
    """A resolved ``fcc_triaxial`` scene."""

    sample: Sample = table(Sample)
    mesh: Mesh = table(Mesh)
    material: Material = table(Material)
    contact: Contact = table(Contact)
    loading: Loading = table(Loading)
    numerics: Numerics = table(Numerics)
    output: Output = table(Output)

    def params(self) -> FccTriaxialParams:
        """The parameters of the triaxial test this scene runs."""
        ms = self.numerics.mass_scaling_dt
        ld = self.loading
        return FccTriaxialParams(
            mu=self.contact.mu, sigma3=ld.sigma3, E=self.material.E, nu=self.material.nu, rho=self.material.rho,
            R=self.sample.R, boundary=self.sample.boundary, cells=tuple(self.sample.cells), mr=self.mesh.mr,
            core_mr=self.mesh.core_mr, h_contact=self.mesh.h_contact, contact_radius=self.mesh.contact_radius,
            grading=self.mesh.grading, yield_stress=self.material.yield_stress,
            penalty_scale=self.contact.penalty_scale, iso_periods=ld.iso_periods, hold_periods=ld.hold_periods,
            accel_periods=ld.accel_periods, shear_periods=ld.shear_periods, axial_strain_max=ld.axial_strain_max,
            stop_after=ld.stop_after, servo_tau_periods=ld.servo_tau_periods,
            mass_scaling_dt=None if ms is False else ms, n_records=self.numerics.n_records)


def read_scene(scene: dict) -> tuple[FccTriaxialScene, list[str]]:
    """An ``fcc_triaxial`` scene validated in one pass into its typed settings (nothing is run or
    meshed); returns the settings and every problem found (empty when valid)."""
    s, problems = read_scene_tables(FccTriaxialScene, scene)
    if s.sample.boundary in ("rigid", "rigid_full") and any(n < 2 for n in s.sample.cells or [2]):
        problems.append(f"sample.cells = {s.sample.cells}: a rigid-wall FCC sample needs at least 2 cells per side "
                        "to have interior spheres")
    if problems:
        return s, problems
    ms = s.numerics.mass_scaling_dt
    if not (ms == "auto" or ms is False or (isinstance(ms, (int, float)) and not isinstance(ms, bool) and ms > 0)):
        problems.append(f"numerics.mass_scaling_dt: expected a time in s (> 0), 'auto' or false, got {ms!r}")
        return s, problems
    try:
        s.params().validate()
    except InputError as e:
        problems.append(str(e))
    return s, problems


def run_scene(settings: FccTriaxialScene, out_dir: Path, comm=None, resume: bool = False,
              max_steps: int | None = None, progress: bool = True) -> dict:
    """Run a resolved ``fcc_triaxial`` scene into ``out_dir`` (checkpoint ``checkpoint.h5``,
    record ``thornton.json`` and chart ``thornton.png``, ``summary.json``); returns the summary.

    ``max_steps`` stops after that many steps with a checkpoint (the summary then says
    ``stopped_early``; no summary.json is written); ``resume`` continues from the checkpoint
    (refused if it belongs to another scene).
    """
    from mpi4py import MPI

    from fem_grains.workflow.fcc_array import FccTriaxialRun, plot

    if not isinstance(settings, FccTriaxialScene):
        raise TypeError(f"run_scene needs the resolved scene (fem_grains.scene.resolve_scene), "
                        f"got {type(settings).__name__}")
    comm = MPI.COMM_WORLD if comm is None else comm
    out, h, ckpt = open_run_folder(settings, out_dir, comm, resume)
    t0 = time.perf_counter()
    run = FccTriaxialRun(settings.params(), comm).build()
    meta = {"scene_hash": h}
    if resume:
        run.solver.load_checkpoint(ckpt, meta)
    every = settings.output.checkpoint_every or None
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

