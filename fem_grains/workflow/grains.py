"""Scene type ``grains``: from a micro-CT image to the stress in every grain (thesis ch. 3.2, 3.3).

The scene is validated once, in one pass, into a
:class:`~fem_grains.workflow.grains_settings.GrainsScene` (its schema, every key in
``docs/scenes.md``); :func:`run_scene` is handed those typed settings and each stage below takes
the tables it needs (image -> labels -> meshes -> model -> solver -> analysis -> outputs),
never the raw scene. What only the data can tell (a grain the scene names that the image lacks,
walls that cut into the grains) is checked as soon as the data is read, before any meshing or
stepping.

Pipeline of :func:`run_scene`:

1. **grains**: a grey image (segmented by :func:`fem_grains.imaging.segment.segment`, the
   thesis's threshold + distance map + watershed, ch. 3.2.1), a labelled volume, ready meshes
   (``.msh`` / ``.xdmf``), or a synthetic sand-like sample
   (:func:`fem_grains.imaging.synthetic.irregular_packing`, rendered as a grey image and
   segmented like a scan);
2. **meshes** (ch. 3.2.2): :func:`fem_grains.meshing.from_labels.mesh_labels` and
   :func:`~fem_grains.meshing.from_labels.write_outputs` (as ``fem-grains mesh``), read back as
   one :class:`~fem_grains.meshing.assembly.MultiBodyMesh` (cell tag = grain label); before
   writing, the strain-free initial adjustment onto the image's contact list
   (:func:`fem_grains.meshing.adjust.seat_image_contacts`, ``meshing.adjust_tolerance``);
3. **model**: a material per grain (a default and per-label overrides, elastic or J2 with a
   hardening table), frictional contact between the grains
   (:class:`~fem_grains.solver.contact.body_contact.BodyContact`), an oedometer of six rigid walls
   (:class:`~fem_grains.solver.boundaries.platens.RigidPlane`; ch. 3.3.1, Fig. 3-6): five fixed, the top
   platen under vertical displacement control to a vertical strain (smooth or linear ramp,
   optional unloading), each wall with its own friction;
4. **run**: the explicit solver (Eqs. 3-1 to 3-5) with checkpoints (``--resume``,
   ``--max-steps``, SIGTERM) and material-point probes; with ``loading.seating_stress`` the top
   platen first seats the sample under force control until it is at rest
   (:mod:`fem_grains.workflow.seating`), and the strain, the quasi-static check and the charts
   count from the seated state (``ramp = "quasi_static"``: an exponential start from there);
5. **outputs**: ``history.h5`` / ``history.csv``, ``fields.xdmf``, ``grains.csv``, the charts
   of Figs. 3-7 and 3-9 to 3-12 and 3-15, and ``summary.json``.

A ``[sweep]`` table (``yield_stress = ["10MPa", "20MPa", ...]``, ch. 3.3.3) runs one sub-run per
value into ``DIR/yield_10MPa/`` ... and draws the comparison charts into ``DIR``.

Collective under MPI: rank 0 makes the grains and meshes and writes every file, all ranks run
the solver and the per-grain reductions.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from fem_grains._mpi import idle_wait, on_rank0
from fem_grains.errors import InputError
from fem_grains.scene import prepare_output_dir, scene_hash, settings_dict
from fem_grains.workflow.grains_settings import (
    GrainsScene,
    Input,
    Loading,
    Output,
    Segmentation,
    Walls,
    read_scene,
)

__all__ = ["GrainsScene", "read_scene", "resolve", "run_scene", "OUTPUTS", "QUASI_STATIC_LIMIT"]

#: Files and patterns a run writes into its folder (deleted by ``--overwrite``).
OUTPUTS = ("history.h5", "history.csv", "grains.csv", "fields*.xdmf", "fields*.h5", "*.png", "scene.json",
           "scene.toml", "labels.tif", "mesh/*", "last_good_state.h5", "checkpoint.h5.tmp",
           "yield_*/*", "yield_*/mesh/*",  # the sub-runs of a [sweep]
           "report.html", "sections.npz")

#: Quasi-static check of ch. 3.3.2: largest kinetic / internal energy accepted as quasi-static.
QUASI_STATIC_LIMIT = 0.01


def resolve(scene: dict) -> GrainsScene:
    """The scene validated into its typed settings (:func:`~fem_grains.workflow.grains_settings.read_scene`).

    Raises
    ------
    InputError
        Listing every problem at once.
    """
    from fem_grains.scene import raise_problems

    settings, problems = read_scene(scene)
    raise_problems(problems, scene)
    return settings

# --------------------------------------------------------------------------------------------
# grains and meshes (rank 0)
# --------------------------------------------------------------------------------------------
def _labels(inp: Input, seg: Segmentation, log) -> tuple[np.ndarray, float, dict]:
    """The labelled volume of the scene, its voxel size and what was done (rank 0)."""
    from fem_grains.imaging.segment import segment
    from fem_grains.meshing.from_labels import check_labels

    info: dict[str, Any] = {"source": inp.source}
    grey = None
    if inp.source == "synthetic":
        from fem_grains.imaging.synthetic import irregular_packing

        syn = inp.synthetic
        shape = syn.image_shape()
        sample = irregular_packing(shape=shape, diameter_vox=syn.diameter_vox, roughness=syn.roughness,
                                   dents=syn.dents, solid_fraction=syn.solid_fraction,
                                   voxel_size=syn.voxel_size, blur_sigma=syn.blur_sigma,
                                   noise=syn.noise, seed=syn.seed)
        voxel = sample.voxel_size
        info.update(shape=list(shape), generated_grains=sample.n_grains)
        log(f"synthetic sample: {sample.n_grains} irregular grains in a {shape} image of {voxel * 1e6:g} um voxels")
        if syn.segment:
            grey = sample.image
        else:
            labels = sample.labels
    else:
        from fem_grains.imaging.io import read_volume

        what = inp.source  # "image" or "labels"
        vol = read_volume(getattr(inp, what), inp.voxel_size, dataset=inp.dataset)
        if vol.voxel_size is None:
            raise InputError(f"input.{what} {getattr(inp, what)}: the file stores no voxel size; give input.voxel_size")
        voxel = float(vol.voxel_size)
        if what == "image":
            grey = vol.data
        else:
            labels = np.asarray(vol.data)
    if grey is not None:
        labels, th = segment(grey, voxel, T=seg.T, level=seg.level, method=seg.threshold,
                             bright_solid=not seg.dark_solid, min_size_voxels=seg.min_size_voxels,
                             connectivity=seg.connectivity)
        info.update(threshold=th.used, segmented_grains=int(labels.max()))
        log(f"segmented: {int(labels.max())} grains (threshold {th.used:.3g}, T = {seg.T}, level = {seg.level})")
    labels = check_labels(labels, voxel)
    info["shape"] = list(labels.shape)
    return labels, voxel, info


def _grain_ids_problems(s: GrainsScene, present: set[int], what: str) -> list[str]:
    """Grain labels the scene names that are absent from the image or mesh."""
    problems = []
    named = {"input.labels_only": s.input.labels_only or [],
             "output.probe_grains": s.output.probe_grains,
             "materials.grain": [int(k) for k in s.materials.grain]}
    for key, ids in named.items():
        missing = sorted(set(ids) - present)
        if missing:
            problems.append(f"{key}: grain(s) {missing} absent from the {what} (it holds {len(present)} grains, "
                            f"labels {min(present)}..{max(present)})")
    return problems


def _enclosure_problems(lo_s: np.ndarray, hi_s: np.ndarray, walls: list[dict], what: str) -> list[str]:
    """Walls that cut into the sample's extent [lo_s, hi_s]."""
    tol = 1e-9 * float(np.max(hi_s - lo_s))
    problems = []
    for w in walls:
        n, p = np.asarray(w["normal"]), np.asarray(w["point"])
        a = int(np.argmax(np.abs(n)))
        depth = (p[a] - lo_s[a]) if n[a] > 0 else (hi_s[a] - p[a])
        if depth > tol:
            problems.append(f"wall {w['name']} at {'xyz'[a]} = {p[a]:.6g} m cuts {depth:.3g} m into the sample "
                            f"({what} spans {'xyz'[a]} = {lo_s[a]:.6g}..{hi_s[a]:.6g} m): the walls must enclose it")
    return problems


def _box_walls(lo: np.ndarray, hi: np.ndarray, vertical_axis: int) -> list[dict]:
    """The oedometer's six walls on the box [lo, hi] (:func:`~fem_grains.meshing.from_labels.sample_walls`)."""
    from fem_grains.meshing.from_labels import sample_walls

    walls = sample_walls(tuple(hi - lo), 1.0, vertical_axis)
    for w in walls:
        w["point"] = (np.asarray(w["point"]) + lo).tolist()
    return walls


def _wall_box(w: Walls, kind: str, shape_box: tuple | None, mesh_box: tuple | None) -> tuple[np.ndarray, np.ndarray]:
    if w.lo is not None:
        return np.asarray(w.lo), np.asarray(w.hi)
    box = w.box
    if box == "auto":
        box = "mesh" if kind == "mesh" else "image"
    return shape_box if box == "image" else mesh_box


def _oedometer(w: Walls, model, image_box) -> tuple[list[dict], float, float]:
    """The six walls around the meshed sample (the image's box, the scene's, or the mesh's), the
    sample height and cross-section (m, m^2); walls that cut into the mesh are an InputError."""
    lo_m, hi_m = model.bounding_box()
    if image_box is not None:
        lo, hi = (np.asarray(v) for v in image_box)
    else:
        lo, hi = _wall_box(w, "mesh", None, (lo_m, hi_m))
    va = w.vertical_axis
    if w.platen_on_sample:
        hi = hi.copy()
        hi[va] = min(hi[va], hi_m[va])  # the platen touches the highest node at t = 0
    walls = _box_walls(lo, hi, va)
    problems = _enclosure_problems(lo_m, hi_m, walls, "the mesh")
    if problems:
        raise InputError("; ".join(problems))
    return walls, float(hi[va] - lo[va]), float(np.prod(np.delete(hi - lo, va)))


def _make_mesh(s: GrainsScene, out: Path, log) -> dict:
    """Rank 0: labels -> meshes in ``out/mesh/grains.msh`` (or the scene's mesh file); the image
    checks (grain ids, walls) happen before meshing. Returns what the other ranks need."""
    from fem_grains.meshing.from_labels import mesh_labels, write_outputs
    from fem_grains.imaging.io import write_labels

    inp = s.input
    if inp.source == "mesh":
        return {"mesh_file": inp.mesh, "info": {"source": "mesh"}, "image_box": None}
    labels, voxel, info = _labels(inp, s.segmentation, log)
    present = set(np.unique(labels[labels > 0]).tolist())
    problems = _grain_ids_problems(s, present, "image")
    select = inp.labels_only
    keep = labels > 0 if not select else np.isin(labels, select)
    idx = np.argwhere(keep)
    lo_s, hi_s = idx.min(axis=0) * voxel, (idx.max(axis=0) + 1) * voxel
    image_box = (np.zeros(3), np.asarray(labels.shape, dtype=np.float64) * voxel)
    lo, hi = _wall_box(s.walls, inp.source, image_box, (lo_s, hi_s))
    problems += _enclosure_problems(lo_s, hi_s, _box_walls(lo, hi, s.walls.vertical_axis), "the image's grains")
    if problems:
        raise InputError("; ".join(problems))
    write_labels(out / "labels.tif", labels, voxel)
    params = s.meshing.params(voxel)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dropped / failed grains are reported below and in quality.json
        result = mesh_labels(labels, voxel, params, select=select, jobs=s.meshing.jobs, progress=False)
        adjustment, image_pairs = _adjust(result, labels, voxel, s.meshing, log)
        report = write_outputs(result, out / "mesh", labels=None, xdmf=False,
                               vertical_axis=s.walls.vertical_axis)
    for lab, why in result.failed.items():
        log(f"grain {lab}: meshing FAILED ({why}); left out")
    if result.dropped:
        log(f"{len(result.dropped)} grain(s) below {params.min_voxels} voxels dropped: {result.dropped}")
    tot = report["totals"]
    log(f"meshed {tot['n_grains']} grains: {tot['n_cells']} tetrahedra, {tot['n_nodes']} nodes "
        f"({time.perf_counter() - t0:.1f} s, {s.meshing.jobs} jobs)")
    info.update(voxel_size=voxel, meshed_grains=tot["n_grains"], failed=sorted(result.failed),
                dropped=result.dropped, border_grains=len(result.border), mesh_wall_s=time.perf_counter() - t0)
    return {"mesh_file": str(out / "mesh" / "grains.msh"), "info": info, "image_box": [lo.tolist(), hi.tolist()],
            "initial_adjustment": adjustment, "image_pairs": image_pairs}


def _adjust(result, labels: np.ndarray, voxel: float, m, log) -> tuple[dict | None, list]:
    """The image's contact list (:func:`~fem_grains.imaging.contacts.find_contacts`, 26-connectivity,
    its default filter: what ``image analyze`` writes) and the strain-free initial adjustment of
    the meshes onto it (:func:`~fem_grains.meshing.adjust.seat_image_contacts`; rank 0). Returns
    the adjustment's report (None when ``meshing.adjust_tolerance`` is 0) and the meshed image
    contact pairs."""
    from fem_grains.imaging.contacts import find_contacts
    from fem_grains.meshing.adjust import adjustment_change, seat_image_contacts, seat_on_walls

    meshed = np.array([g.label for g in result.grains], dtype=np.int64)
    con = find_contacts(labels, voxel, 26)
    con = con.select(np.isin(con.a, meshed) & np.isin(con.b, meshed))
    if len(con) == 0:
        raise InputError(f"the image's {len(meshed)} meshed grains have no contacts between them: nothing holds the "
                         "sample together (check the segmentation or the image)")
    pairs = con.pairs.tolist()
    log(f"image contacts: {len(con)} between {len(pairs)} grain pairs (mean coordination {2 * len(pairs) / len(meshed):.2f})")
    if m.adjust_tolerance == 0:
        return None, pairs
    meshed_grains = list(result.grains)
    walls = None
    if m.adjust_walls:  # the walls first: a grain contact's move then keeps its nodes inside the box
        grains, walls = seat_on_walls(result.grains, labels, voxel, m.adjust_tolerance, m.chord_tol, m.adjust_relative)
        result.grains[:] = grains
        log(f"initial adjustment on the walls (strain-free, tolerance {m.adjust_tolerance:g} voxel): "
            f"{walls['nodes_moved']} surface nodes of {walls['wall_contacts_adjusted']}/{walls['image_wall_contacts']} "
            f"grain-wall contacts of the image moved onto the wall, largest move {walls['max_move_voxels']:.3f} voxel")
    grains, rep = seat_image_contacts(result.grains, con, voxel, m.adjust_tolerance, m.chord_tol, m.adjust_relative)
    result.grains[:] = grains
    log(f"initial adjustment (strain-free, tolerance {m.adjust_tolerance:g} voxel): {rep['nodes_moved']} surface nodes "
        f"of {rep['contacts_adjusted']}/{rep['n_image_contacts']} image contacts moved onto the neighbouring grain, "
        f"largest move {rep['max_move_voxels']:.3f} voxel, largest grain volume change "
        f"{100 * rep['max_grain_volume_change']:.3f} % (meshing tolerance {100 * rep['volume_tolerance']:.2f} %)")
    if walls is not None:  # the summary's figures are of both moves together, from the meshed position
        rep = dict(rep, **adjustment_change(meshed_grains, result.grains, voxel), walls=walls)
        log(f"initial adjustment, grain contacts and walls: {rep['nodes_moved']} nodes moved, largest move "
            f"{rep['max_move_voxels']:.3f} voxel, largest grain volume change {100 * rep['max_grain_volume_change']:.3f} %")
    return rep, pairs




# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------
def _motion(ld: Loading, normal: np.ndarray, height: float, wave_speed: float, qs: dict | None = None):
    """Top platen motion (m) against time and the run's times (t_load, t_end); ``qs``: the
    seated state's ``d0`` and ``tau`` of the quasi-static ramp
    (:func:`~fem_grains.workflow.seating.quasi_static_ramp`), which is then filled with its figures."""
    from fem_grains.solver.boundaries import linear_ramp, smooth_ramp
    from fem_grains.workflow.seating import quasi_static_ramp

    transit = height / wave_speed
    t_load = ld.time if ld.time is not None else ld.transit_times * transit
    if ld.ramp == "quasi_static" and qs is not None:
        down, info = quasi_static_ramp(normal, ld.vertical_strain * height, t_load, qs["d0"], qs["tau"])
        qs.update(info)
    else:
        ramp = linear_ramp if ld.ramp == "linear" else smooth_ramp
        down = ramp(normal, ld.vertical_strain * height, t_load)
    ramp = linear_ramp if ld.ramp == "linear" else smooth_ramp  # the unloading
    if ld.unload_to_strain is None:
        return down, t_load, t_load, transit
    if ld.unload_time is not None:
        t_un = ld.unload_time
    else:
        t_un = (ld.unload_transit_times or ld.transit_times or t_load / transit) * transit
    up = ramp(-normal, (ld.vertical_strain - ld.unload_to_strain) * height, t_un)
    return (lambda t: down(t) + up(t - t_load)), t_load, t_load + t_un, transit


def _probe_points(model, out: Output) -> tuple[np.ndarray, list[str]]:
    """Scene probe points plus, for each probed grain, the centroid of its cell nearest to the
    grain's centre of volume (inside the grain even when it is concave). Collective."""
    pts = [np.asarray(p) for p in out.probes]
    names = [f"probe{k}" for k in range(len(pts))]
    comm = model.comm
    x = model.x0.reshape(-1, 3)
    cent = x[model.cells].mean(axis=1)
    for lab in out.probe_grains:
        sel = model.cell_body == lab
        vol = comm.allreduce(float(model.vol[sel].sum()))
        c = np.asarray(comm.allreduce((model.vol[sel, None] * cent[sel]).sum(axis=0))) / vol
        d = np.linalg.norm(cent[sel] - c, axis=1)
        best = (float(d.min()), cent[sel][int(np.argmin(d))].tolist()) if sel.any() else (math.inf, None)
        pts.append(np.asarray(min(comm.allgather(best), key=lambda b: b[0])[1]))
        names.append(f"grain{lab}")
    return (np.array(pts) if pts else np.zeros((0, 3))), names


class _Monitor:
    """``on_record`` of the run: probe histories and a progress line (the solver itself stops on an
    inverted element, naming the step, the grain and the element)."""

    def __init__(self, solver, probe, probe_names, height: float, t_end: float, every: float, enabled: bool,
                 stage: str = "loading", t0: float = 0.0, strain0: float = 0.0, height0: float | None = None):
        self.solver, self.probe, self.names = solver, probe, probe_names
        self.height, self.t_end, self.every = height, t_end, every
        self.stage, self.t_start, self.d0, self.h0 = stage, t0, strain0, height0 or height
        self.enabled = enabled and solver.comm.rank == 0
        self.t0 = time.perf_counter()
        self.step0 = solver.step_count
        self.last = self.t0
        #: False while the loading's end time is not known yet (the kinetic-bound ramp before its
        #: plan): the line then gives the strain reached of ``strain_target``, without an ETA;
        #: ``motion`` (with ``planned`` and ``t_end``, s from ``t0``) says when it becomes known
        self.end_known, self.strain_target, self.motion = True, math.nan, None

    def __call__(self, sol, rec: dict) -> None:
        cols = sol.history.columns
        if self.probe is not None:
            s = sol.comm.bcast(self.probe.sample(), root=0)
            for k, name in enumerate(self.names):
                for c, ax in enumerate("xyz"):
                    cols.setdefault(f"{name}_u{ax}", []).append(float(s["displacement"][k, c]))
                cols.setdefault(f"{name}_von_mises", []).append(float(s["von_mises"][k]))
                for c, comp in enumerate(("xx", "yy", "zz", "yz", "xz", "xy")):
                    cols.setdefault(f"{name}_s{comp}", []).append(float(s["stress"][k, c]))
        strain = (rec["top_platen_disp"] - self.d0) / self.h0
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < self.every and rec["t"] < self.t_end * (1 - 1e-12):
            return
        self.last = now
        if not self.end_known and self.motion is not None and self.motion.planned:
            self.end_known, self.t_end = True, self.t_start + self.motion.t_end
        frac = (rec["t"] - self.t_start) / (self.t_end - self.t_start)
        done = sol.step_count - self.step0
        total = int(math.ceil(self.t_end / sol.dt))
        # (a kinetic-bound loading's last chunk may run a few records past its planned end, the
        # platen held there: the line then says 100 % and ETA 0)
        frac = min(frac, 1.0)
        eta = max((now - self.t0) * (total - sol.step_count) / max(done, 1), 0.0)
        what = (f"vertical strain {strain:.5f}" if self.stage == "loading" else
                f"platen travel {rec['top_platen_disp'] * 1e6:.3f} um  E_K/E_U {rec['kinetic'] / max(rec['internal'], 1e-300):.2e}")
        if not self.end_known:  # the end is an outcome of the loading: no step total, no ETA yet
            print(f"step {sol.step_count} {self.stage} (strain {strain:.5f} of {self.strain_target:.4g}, speed "
                  f"still set by the work done)  platen force {rec['top_platen_force']:.4g} N  "
                  f"wall {now - self.t0:.0f} s", file=sys.stderr, flush=True)
            return
        print(f"step {sol.step_count}/{total} {self.stage} ({100 * frac:5.1f} %)  {what}  "
              f"platen force {rec['top_platen_force']:.4g} N  wall {now - self.t0:.0f} s  ETA {eta:.0f} s",
              file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------
def _checkpoint_damping(path: Path) -> float | None:
    """The damping alpha stored in a checkpoint's solver settings (rank 0; None if absent)."""
    import h5py

    with h5py.File(path, "r") as h:
        st = h.attrs.get("settings")
        if st is None:
            return None
        st = json.loads(st.decode() if isinstance(st, bytes) else str(st) or "null")
    return None if not isinstance(st, dict) else st.get("damping")


def _checkpoint_hash(path: Path) -> str | None:
    """The scene hash stored in a checkpoint's ``meta`` attribute (rank 0; None if absent)."""
    import h5py

    from fem_grains.errors import check_input_file, reading

    check_input_file(path, "checkpoint")
    with reading(path, "checkpoint"), h5py.File(path, "r") as h:
        if "format" not in h.attrs:
            raise InputError(f"checkpoint {path}: not a fem-grains checkpoint (no 'format' attribute)")
        meta = h.attrs.get("meta")
        if meta is None:
            return None
        meta = json.loads(meta.decode() if isinstance(meta, bytes) else str(meta) or "null")
    return None if not meta else meta.get("scene_hash")


def _log(comm, progress: bool):
    def log(msg: str) -> None:
        if progress and comm.rank == 0:
            print(msg, file=sys.stderr, flush=True)

    return log


def run_scene(settings: GrainsScene, out_dir: Path, comm=None, resume: bool = False, max_steps: int | None = None,
              progress: bool = True) -> dict:
    """Run a ``grains`` scene into ``out_dir`` (collective).

    Parameters
    ----------
    settings
        The resolved scene (:func:`resolve` or :func:`fem_grains.scene.resolve_scene` of what
        :func:`fem_grains.scene.load_scene` returns).
    out_dir
        Output folder; one holding a previous run (``summary.json`` or ``checkpoint.h5``) is
        refused unless ``resume``.
    comm
        MPI communicator (default ``COMM_WORLD``).
    resume
        Continue from ``out_dir/checkpoint.h5`` (refused if it belongs to another scene).
    max_steps
        Stop after this many steps with a checkpoint (the summary then says ``stopped_early``
        and no ``summary.json`` is written).
    progress
        Rank 0 prints stage messages and a progress line on stderr.

    Returns
    -------
    dict
        The summary (also written to ``summary.json``), or for a sweep the sweep summary.
    """
    from mpi4py import MPI

    if not isinstance(settings, GrainsScene):
        raise TypeError(f"run_scene needs the resolved scene (workflow.grains.resolve), got {type(settings).__name__}")
    comm = comm or MPI.COMM_WORLD
    out = Path(out_dir)
    if settings.sweep.yield_stress is not None:
        return _run_sweep(settings, out, comm, resume, max_steps, progress)
    return _run_one(settings, out, comm, resume, max_steps, progress)


def _yield_label(sy: float) -> str:
    return f"yield_{sy / 1e6:g}MPa"


def _run_sweep(s: GrainsScene, out: Path, comm, resume: bool, max_steps, progress: bool) -> dict:
    log = _log(comm, progress)
    on_rank0(comm, lambda: prepare_output_dir(out, resume=resume))
    runs = {}
    for sy in s.sweep.yield_stress:
        sub = out / _yield_label(sy)
        sub_resume = resume and any((sub / m).exists() for m in ("summary.json", "checkpoint.h5"))
        log(f"--- sweep: yield stress {sy / 1e6:g} MPa -> {sub}")
        res = _run_one(s.with_yield(sy), sub, comm, sub_resume, max_steps, progress)
        if res.get("stopped_early"):
            return dict(res, sweep_stopped_in=str(sub))
        runs[_yield_label(sy)] = res
    summary = {"sweep": {"yield_stress_Pa": s.sweep.yield_stress}, "runs": runs, "title": s.title}
    if comm.rank == 0:
        from fem_grains.workflow.plots import plot_sweep, read_history

        if s.output.plots:
            series = {f"{sy / 1e6:g} MPa": read_history(out / _yield_label(sy) / "history.h5")
                      for sy in s.sweep.yield_stress}
            summary["plots"] = [p.name for p in plot_sweep(series, out, runs)]
        (out / "summary.json").write_text(json.dumps(_finite(summary), indent=1))
    return summary


def _run_one(s: GrainsScene, out: Path, comm, resume: bool, max_steps, progress: bool) -> dict:
    from fem_grains.meshing import assembly
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import BodyForce, RigidPlane
    from fem_grains.workflow.seating import ContactFabric, Seating

    t_start, cpu_start = time.perf_counter(), time.process_time()
    log = _log(comm, progress)
    h = scene_hash(s)
    ckpt = out / "checkpoint.h5"

    def status_of() -> tuple:
        prepare_output_dir(out, resume=resume)
        return _resume_status(out, ckpt, h, resume)

    status = on_rank0(comm, status_of)
    if status[0] == "finished":
        log(f"{out}: the run had finished; nothing to resume (summary.json kept)")
        return status[1]
    if comm.rank == 0 and not resume:
        (out / "scene.json").write_text(json.dumps(dict(settings_dict(s), scene_hash=h), indent=1, default=str))
        if s.source_file:
            (out / "scene.toml").write_text(Path(s.source_file).read_text())

    # ---- grains and meshes (rank 0), reused on resume
    def make():
        if resume and (out / "mesh" / "grains.msh").exists() and s.input.source != "mesh":
            return json.loads((out / "mesh" / "made.json").read_text())
        made = _make_mesh(s, out, log)
        (out / "mesh").mkdir(exist_ok=True)
        (out / "mesh" / "made.json").write_text(json.dumps(made, default=float))
        return made

    t0 = time.perf_counter()
    made = on_rank0(comm, make)
    t_mesh = time.perf_counter() - t0
    if made["mesh_file"].endswith(".xdmf"):
        mbm = assembly.read_xdmf(made["mesh_file"], comm)
    else:  # whole grains to ranks by step cost (meshing.partition), or dolfinx's graph partition
        mbm = assembly.read_msh(made["mesh_file"], comm, partition=s.numerics.partition)
    body_ids = [int(b) for b in mbm.body_ids]
    if s.input.source == "mesh":
        problems = _grain_ids_problems(s, set(body_ids), "mesh")
        if problems:
            raise InputError("; ".join(problems))
    else:
        gone = sorted({int(k) for k in s.materials.grain} | set(s.output.probe_grains))
        gone = [b for b in gone if b not in body_ids]
        if gone:
            raise InputError(f"grain(s) {gone} named by the scene were not meshed (dropped or failed; see "
                             f"{out / 'mesh' / 'quality.json'})")
    # ---- the model: materials, the oedometer's walls, the loading path, the interactions
    model = build_model(mbm, s.materials.for_bodies(body_ids))
    walls, height, area = _oedometer(s.walls, model, made["image_box"])
    top = next(w for w in walls if w["name"] == "top_platen")
    ld = s.loading
    mat0 = model.materials[0]
    transit = height / mat0.wave_speed
    seat = Seating(ld, height, area, transit, mat0, walls) if ld.seating_stress > 0 else None
    motion, t_load, t_end, _ = _motion(ld, np.asarray(top["normal"]), height, mat0.wave_speed)
    travel = ld.vertical_strain * height + (ld.seating_travel * height if seat else 0.0)
    acts = []
    hold = _hold(ld, motion, t_end, transit, len(body_ids)) if ld.hold else None
    if len(body_ids) > 1:
        c = s.contact
        acts.append(BodyContact("contact", mu=c.mu, penalty_scale=c.penalty_scale,
                                tangential_scale=c.tangential_scale, force_axis=np.abs(top["normal"])))
        acts.append(ContactFabric(acts[0], len(body_ids), made.get("image_pairs")))
    for w in walls:
        mu = s.walls.friction[w["name"]]
        if w is top and seat is not None:
            platen = seat.platen(w, mu, s.walls.penalty_scale, ld)
        elif seat is not None and seat.lateral_ratio > 0 and w["name"] != "bottom":  # a lateral seating
            platen = seat.side_wall(w, mu, s.walls.penalty_scale)
        else:
            top_motion = hold.motion if hold is not None else motion
            platen = RigidPlane(w["name"], w["point"], w["normal"], motion=top_motion if w is top else None,
                                mu=mu, penalty_scale=s.walls.penalty_scale)
        acts.append(platen)
    if any(s.loading.gravity):
        acts.append(BodyForce("gravity", s.loading.gravity))
    if _erodible(model):  # grains that can break: broken grains, fragments, eroded mass at every record
        from fem_grains.analysis.fragments import FragmentRecord

        acts.append(FragmentRecord(np.array([m.rho for m in model.materials])[model.mat]))
    if hold is not None:  # the platen holds while the sample is not at rest (breakage events)
        acts.append(hold)

    # ---- the solver
    num = s.numerics
    damping = num.damping_for(t_load)
    start_damping = seat.damping if seat is not None else damping
    if status[0] == "resume" and seat is not None and start_damping != damping:
        # a checkpoint written after the seating has the loading's damping in its settings
        if on_rank0(comm, _checkpoint_damping, ckpt) == damping:
            start_damping = damping
    settings = Settings(dt_safety=num.dt_safety, mass_scaling_dt=num.mass_scaling_dt,
                        damping=start_damping,
                        contact_mass_ratio=num.contact_mass_ratio or None,
                        added_mass_limit=num.added_mass_limit or None)
    solver = ExplicitSolver(model, acts, settings=settings, travel=travel)
    meta = {"scene_hash": h}
    if status[0] == "resume":
        solver.load_checkpoint(ckpt, meta)
        log(f"resumed from {ckpt} at step {solver.step_count} (t = {solver.t:.4e} s)")
    else:
        st = solver.prepare()
        log(f"{model.n_global_cells()} cells, {len(body_ids)} grains; {st.describe()}; dt = {solver.dt:.4g} s; "
            f"loading time {t_load:.4g} s = {t_load / transit:.0f} transit times H/c_d; "
            f"{int(math.ceil(t_load / solver.dt))} loading steps"
            + (f"; seating at {ld.seating_stress / 1e3:g} kPa first (at most {ld.seating_transit_times:g} transit "
               "times)" if seat else ""))
    pts, names = _probe_points(model, s.output)
    probe = None
    if len(pts):
        from fem_grains.analysis.grains import MaterialPointProbe

        probe = MaterialPointProbe(solver, pts)
    runner = _Runner(solver, out, ckpt, meta, s.output.checkpoint_every or None, max_steps)
    t_solve0 = time.perf_counter()
    seated = None
    if seat is not None:
        monitor = _Monitor(solver, probe, names, height, seat.t_max, s.output.progress_every, progress, "seating")
        seated = seat.run(runner, monitor, num.n_records, log)
        if seated is None:  # --max-steps reached during the seating
            return _stopped(solver, ckpt, max_steps, log)
        qs = {"d0": seated["deflection_m"], "tau": ld.ramp_tau_transits * transit}
        motion, t_load, t_end_load, _ = _motion(ld, np.asarray(top["normal"]), seated["height_m"], mat0.wave_speed,
                                                qs)
        if ld.ramp == "kinetic_bound":
            motion = _kinetic_ramp(ld, model, solver, seat.platen_, seated, t_load, transit)
            t_load = t_end_load = math.nan  # an outcome of the loading (motion.t_end once planned)
            log(f"kinetic-bound ramp: m v^2 / 6 <= {ld.kinetic_ratio:g} of the work done (sample mass "
                f"{motion.m:.4g} kg, seated internal energy {motion.W0:.3g} J), top speed {motion.v_c:.3g} m/s "
                f"({ld.transit_times:g} transit times at that speed)")
        elif ld.ramp == "quasi_static":
            seated["ramp"] = {k: qs[k] for k in ("tau_s", "d0_m", "switch_m", "switch_s", "speed_m_per_s",
                                                 "deceleration_s")}
            log(f"quasi-static ramp: exponential (tau = {ld.ramp_tau_transits:g} transit times, from the seating "
                f"deflection {qs['d0_m']:.3g} m) for {qs['switch_s'] / transit:.0f} transit times, then "
                f"{qs['speed_m_per_s']:.3g} m/s")
        if hold is not None:
            hold.set_base(motion, t_end_load)
            log(f"loading hold: the platen holds while E_K / E_U > {ld.hold_limit:g} until it is below "
                f"{ld.hold_rest_ratio:g} (at most {ld.hold_max_transits:g} transit times a hold)")
        seat.load(hold.motion if hold is not None else motion)
        solver.settings = dataclasses.replace(solver.settings, damping=damping)  # the loading's damping
        t_end = seated["t_s"] + t_end_load
    t0_load = seated["t_s"] if seated else 0.0
    fields = None
    field_times = [t0_load + f * (t_end - t0_load) for f in s.output.field_times]
    kinetic = seated is not None and ld.ramp == "kinetic_bound"
    if kinetic:  # the end is not known yet: the start's field now, the others once it is (_run_kinetic)
        field_times = [t0_load] if 0.0 in s.output.field_times else []
        t_end = t0_load + ld.transit_times * transit  # for the progress line until the motion is planned
    if s.output.fields:
        from fem_grains.solver.io import FieldWriter

        # a resumed run appends its remaining field times to the interrupted run's file
        append = status[0] == "resume" and (out / "fields.xdmf").is_file()
        fields = FieldWriter(out / "fields.xdmf", model, append=append)
    if s.output.plots:  # the stress on two sections at the field times, for sections.png
        from fem_grains.workflow.report import SectionRecorder

        fields = SectionRecorder(solver, fields, out, t_end, resume=status[0] == "resume", t0=t0_load)
    monitor = _Monitor(solver, probe, names, height, t_end, s.output.progress_every, progress, "loading",
                       t0=t0_load, strain0=seated["platen_travel_m"] if seated else 0.0,
                       height0=seated["height_m"] if seated else height)
    if kinetic:
        monitor.end_known, monitor.strain_target, monitor.motion = False, ld.vertical_strain, motion
    try:
        if kinetic:
            t_end = _run_kinetic(runner, motion, monitor, fields, field_times, s.output.field_times, t0_load,
                                 ld.transit_times * transit, num.n_records, transit, log)
            if t_end is not None:
                t_load = t_end - t0_load
                seated["ramp"] = dict(motion.info(), **{
                    k + "_transit_times": motion.info()[k + "_s"] / transit for k in ("switch", "end", "deceleration")})
        elif hold is not None:
            t_end = _run_held(runner, hold, monitor, fields, s.output.field_times, t0_load, t_end - t0_load,
                              num.n_records, transit)
            if t_end is not None:
                t_load = t_end - t0_load
        else:
            runner.run(t_end, num.n_records, monitor, fields=fields, field_times=field_times)
    finally:
        if fields is not None:
            fields.close()
    t_solve = time.perf_counter() - t_solve0
    if solver.stopped_early:
        return _stopped(solver, ckpt, max_steps, log)
    if seated is not None:  # the loading's cross-section: the seated one (side walls held where seated)
        area = seated["area_m2"]
    run = dict(height=height, area=area, t_load=t_load, t_end=t_end, transit=transit, damping=damping, hold=hold,
               t_mesh=t_mesh, t_solve=t_solve, t_start=t_start, cpu_start=cpu_start, scene_hash=h,
               probe_names=names, probe_labels=None if probe is None else probe.labels.tolist(),
               probe_points=pts.tolist(), seated=seated)
    return _finish(s, out, solver, acts, made, run)


#: Chunk of the kinetic-bound loading before its end is known, transit times H / c_d.
LOADING_CHUNK_TRANSITS = 20.0
#: Chunk of a loading under ``loading.hold`` (its end is known only once the clock reaches it),
#: transit times H / c_d.
HOLD_CHUNK_TRANSITS = 5.0
#: Longest kinetic-bound loading, in units of the scene's loading time at the top speed.
KINETIC_MAX_LOADING = 10.0


def _kinetic_ramp(ld: Loading, model, solver, platen, seated: dict, t_cap: float, transit: float):
    """The :class:`~fem_grains.workflow.kinetic_ramp.KineticBoundRamp` from the seated state: the
    sample's mass, its seated internal energy, the platen's measured force; top speed
    ``strain * H_s / t_cap``; the start over ``ramp_tau_transits`` and the deceleration over
    ``2 ramp_tau_transits`` transit times."""
    from fem_grains.workflow.kinetic_ramp import KineticBoundRamp

    rho = np.array([m.rho for m in model.materials])[model.mat]
    mass = solver.comm.allreduce(float(np.sum(model.vol * rho)))
    hist = solver.history.columns  # the seated record (a resumed run's history goes on past it)
    i_seat = int(np.argmin(np.abs(np.asarray(hist["t"]) - seated["t_s"])))
    w0 = max(float(hist["internal"][i_seat]), 1e-300)
    distance = ld.vertical_strain * seated["height_m"]
    return KineticBoundRamp(platen.normal, distance, distance / t_cap, ld.kinetic_ratio, mass, w0,
                            lambda: platen._last_force, t_dec=2.0 * ld.ramp_tau_transits * transit,
                            t_max=KINETIC_MAX_LOADING * t_cap, t_start=ld.ramp_tau_transits * transit)


def _run_kinetic(runner, motion, monitor, fields, field_times, fractions, t0: float, t_cap: float, n_records: int,
                 transit: float, log) -> float | None:
    """The kinetic-bound loading (collective): chunks of :data:`LOADING_CHUNK_TRANSITS` on a fixed
    grid from ``t0`` until the motion's end is known (a field of a fraction of the strain the
    chunk passed is written at its end), then one call to that end (the remaining fields at the
    times the planned motion reaches their strain). Records every ``t_cap / n_records`` s.
    Returns the end time, or None when the step budget ran out."""
    sol = runner.solver
    every = t_cap / n_records
    chunk = LOADING_CHUNK_TRANSITS * transit
    per_chunk = max(1, round(chunk / every))
    inner = sorted(f for f in fractions if 0.0 < f < 1.0)

    def travel_at(t: float) -> float:  # the platen's loading travel at a recorded time (history)
        h = sol.history.columns
        return float(np.interp(t, h["t"], h["top_platen_disp"])) - monitor.d0

    while not motion.planned:
        k = math.floor((sol.t - t0) / chunk + 1e-6) + 1
        if not runner.run(t0 + k * chunk, per_chunk, monitor, fields=fields, field_times=field_times):
            return None
        d_prev, d_now = travel_at(t0 + (k - 1) * chunk) if k > 1 else 0.0, motion.advance_to(sol.t - t0)
        for f in inner:
            if fields is not None and d_prev < f * motion.D <= d_now:
                fields.write(sol.t, sol.u.array, sol.v.array, sol.cell_stress())
    t_end = t0 + motion.t_end
    monitor.t_end, monitor.end_known = t_end, True
    if fields is not None and hasattr(fields, "t_end"):
        fields.t_end = t_end
    log(f"kinetic-bound ramp: top speed {motion.v_switch:.3g} m/s from {(motion.t_switch) / transit:.0f} transit times "
        f"(strain {motion.d_switch / monitor.h0:.4f}); loading ends at "
        f"{motion.t_end / transit:.0f} transit times")
    d_start = motion.advance_to(sol.t - t0)
    times = []
    for f in inner + ([1.0] if 1.0 in fractions else []):
        if f * motion.D > d_start or f == 1.0:
            lo, hi = sol.t - t0, motion.t_end
            for _ in range(100):  # the planned motion is monotone: bisection for its time at f * D
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if motion.advance_to(mid) < f * motion.D * (1 - 1e-12) else (lo, mid)
            times.append(t0 + (motion.t_end if f == 1.0 else hi))
    n = max(1, round((t_end - sol.t) / every))
    if t_end > sol.t and not runner.run(t_end, n, monitor, fields=fields, field_times=times):
        return None
    return t_end


def _hold(ld: Loading, motion, t_end: float, transit: float, n_bodies: int):
    """The :class:`~fem_grains.solver.boundaries.QuasiStaticHold` of ``loading.hold`` around the
    top platen's motion (its base is replaced by the seated one after a seating)."""
    from fem_grains.solver.boundaries import QuasiStaticHold

    alpha = 1.0 / (ld.hold_damping_transits * transit) if ld.hold_damping_transits > 0 else 0.0
    return QuasiStaticHold(motion, t_end, limit=ld.hold_limit, rest_ratio=ld.hold_rest_ratio,
                           max_hold=ld.hold_max_transits * transit, resume_time=ld.hold_resume_transits * transit,
                           damping=alpha, n_bodies=n_bodies)


def _run_held(runner, hold, monitor, fields, fractions, t0: float, t_base: float, n_records: int,
              transit: float) -> float | None:
    """The loading under :class:`~fem_grains.solver.boundaries.QuasiStaticHold` (collective): it
    lasts until the hold's clock reaches the base motion's end ``t_base`` (s), which takes longer
    than ``t_base`` by the time held. Chunks of :data:`HOLD_CHUNK_TRANSITS` (the last one ends up
    to that much after the clock's end, the platen at rest at the final strain), records
    every ``t_base / n_records`` s; a field at every fraction of the base's travel the clock
    passed in a chunk, written at its end. Returns the end time, or None when the step budget
    ran out."""
    sol = runner.solver
    every = t_base / n_records
    chunk = HOLD_CHUNK_TRANSITS * transit
    per_chunk = max(1, round(chunk / every))
    d_end = float(np.linalg.norm(hold.base(t_base))) or 1.0
    todo = sorted(f for f in fractions if 0.0 < f < 1.0) + ([1.0] if 1.0 in fractions else [])
    if fields is not None and 0.0 in fractions and sol.t <= t0 + 0.5 * sol.dt:
        fields.write(sol.t, sol.u.array, sol.v.array, sol.cell_stress())
    while not hold.done:  # chunks on a fixed grid from t0 (a resumed run keeps them)
        k = math.floor((sol.t - t0) / chunk + 1e-6) + 1
        if not runner.run(t0 + k * chunk, per_chunk, monitor):
            return None
        frac = float(np.linalg.norm(hold.base(hold.clock))) / d_end
        while fields is not None and todo and (frac >= todo[0] * (1 - 1e-9) or hold.done):
            todo.pop(0)
            fields.write(sol.t, sol.u.array, sol.v.array, sol.cell_stress())
    monitor.t_end = sol.t
    if fields is not None and hasattr(fields, "t_end"):
        fields.t_end = sol.t
    return sol.t


def _hold_summary(hold, cols: dict, h0: float, transit: float) -> dict:
    """``summary.json``'s ``quasi_static_hold``: every hold (strain, step, grains, energy released
    and where it went, time to rest) and E_K / E_U (E_U the strain energy held now) over the
    loading's records, all of them and those with the platen moving."""
    ke, rec = np.asarray(cols["kinetic"]), np.asarray(cols["recoverable"])
    ratio = np.divide(ke, rec, out=np.full(len(ke), np.inf), where=rec > 0)
    held = np.asarray(cols[f"{hold.name}_held"]) > 0.5
    events = []
    for e in hold.event_table():
        dur = e["s_end"] - e["s_start"] if e["finished"] else math.nan
        events.append({"strain": e["travel_m"] / h0, "step": int(e["step_start"]),
                       "time_from_loading_start_s": e["s_start"], "ratio_at_start": e["ratio_start"],
                       "ratio_max": e["ratio_max"], "relaxation_s": dur, "relaxation_transit_times": dur / transit,
                       "rested": bool(e["rested"] > 0.5) if e["finished"] else False, "finished": e["finished"],
                       "released_J": e["released_J"], "strain_energy_before_J": e["recoverable_before_J"],
                       "to_damage_J": e["damage_J"], "to_damping_J": e["damping_J"],
                       "to_friction_J": e["friction_J"] - e["relaxation_J"], "to_relaxation_damping_J": e["relaxation_J"],
                       "kinetic_change_J": e["kinetic_change_J"], "eroded_cells_per_grain": e["eroded_cells"],
                       "broken_grains_after": e["broken_grains"]})
    breaking = [e for e in events if e["eroded_cells_per_grain"]]
    t_held = float(np.nansum([e["relaxation_s"] for e in events]))
    return {"limit": hold.limit, "rest_ratio": hold.rest_ratio, "max_hold_s": hold.max_hold,
            "relaxation_damping_per_s": hold.damping,
            "n_holds": len(events), "n_breakage_events": len(breaking), "holds_not_at_rest": sum(not e["rested"] for e in events),
            "events_stored": len(events), "events_counted": int(hold.n_events),
            "time_held_s": t_held, "time_held_transit_times": t_held / transit,
            "records": int(len(ratio)), "records_held": int(held.sum()),
            "max_kinetic_to_strain_energy_all_records": float(np.max(ratio)) if len(ratio) else math.nan,
            "max_kinetic_to_strain_energy_platen_moving": float(np.max(ratio[~held])) if (~held).any() else math.nan,
            "events": events}


def _stopped(solver, ckpt: Path, max_steps, log) -> dict:
    log(f"stopped after {solver.step_count} steps (--max-steps {max_steps}); checkpoint {ckpt}: "
        "continue with --resume")
    return {"stopped_early": True, "steps": solver.step_count, "t": solver.t, "checkpoint": str(ckpt)}


class _Runner:
    """The solver's ``run`` in consecutive calls (seating chunks, then the loading) sharing one
    ``--max-steps`` budget and the checkpoint settings."""

    def __init__(self, solver, out: Path, ckpt: Path, meta: dict, every, max_steps):
        self.solver, self.out, self.ckpt, self.meta, self.every = solver, out, ckpt, meta, every
        self.steps_left = max_steps

    def run(self, t_to: float, n_records: int, on_record, **kw) -> bool:
        """Advance to ``t_to``; False when the step budget ran out first (a checkpoint is written)."""
        sol = self.solver
        if self.steps_left is not None and self.steps_left <= 0:  # spent at the end of the previous call
            sol.write_checkpoint(self.ckpt, self.meta)
            sol.stopped_early = True
            return False
        s0 = sol.step_count
        extra = {} if self.steps_left is None else {"max_steps": self.steps_left}
        sol.run(t_to, n_records=n_records, on_record=on_record, out_dir=self.out, progress=False, label="grains",
                checkpoint=self.ckpt, checkpoint_every=self.every, checkpoint_meta=self.meta, **extra, **kw)
        if self.steps_left is not None:
            self.steps_left -= sol.step_count - s0
        return not sol.stopped_early


def _resume_status(out: Path, ckpt: Path, h: str, resume: bool) -> tuple:
    """("fresh",), ("resume",), ("finished", summary) or an InputError (rank 0)."""
    if not resume:
        return ("fresh",)
    if ckpt.exists():
        have = _checkpoint_hash(ckpt)
        if have != h:
            raise InputError(f"--resume: {ckpt} belongs to another scene (scene hash {str(have)[:12]}..., this "
                             f"scene {h[:12]}...): the scene changed since the checkpoint was written; restore "
                             "it, or run into another folder (or with --overwrite)")
        if (out / "summary.json").exists():
            summary = json.loads((out / "summary.json").read_text())
            if summary.get("steps") is not None and summary.get("scene_hash") == h:
                return ("finished", summary)
        return ("resume",)
    if (out / "summary.json").exists():
        summary = json.loads((out / "summary.json").read_text())
        if summary.get("scene_hash") != h:
            raise InputError(f"--resume: the finished run in {out} belongs to another scene (scene hash "
                             f"{str(summary.get('scene_hash'))[:12]}..., this scene {h[:12]}...)")
        return ("finished", summary)
    raise InputError(f"--resume: {out} holds no checkpoint.h5 to continue from")


def _active_nodes(acts) -> np.ndarray:
    """Owned nodes with a contact pressure > 0 against another grain or a wall (ch. 3.3.4)."""
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.boundaries import RigidPlane

    parts = [np.zeros(0, np.int64)]
    for p in acts:
        if isinstance(p, BodyContact):
            parts.append(np.asarray(p.nodes)[np.asarray(p.pressure) > 0])
        elif isinstance(p, RigidPlane):
            parts.append(np.asarray(p.nodes)[np.asarray(p.pressure_area) > 0])
    return np.unique(np.concatenate(parts)).astype(np.int64)


def _erodible(model) -> bool:
    """Whether a material of the model can take cells out of it (erosion of ``damage`` grains)."""
    from fem_grains.solver.materials.base import Material

    return any(type(m).inactive_cells is not Material.inactive_cells for m in model.materials)


def _breakage_summary(model, stats: dict | None) -> dict | None:
    """The per-grain fragment columns added to ``stats`` (rank 0) and the summary's totals
    (collective; None when no grain can break)."""
    from fem_grains.analysis.fragments import FRAGMENT_COLUMNS, MIN_FRAGMENT_FRACTION, grain_fragments

    if not _erodible(model):
        return None
    frag = grain_fragments(model)
    if frag is None:
        return None
    if stats is not None:
        for k in FRAGMENT_COLUMNS:
            stats[k] = frag[k]
    broken = frag["n_fragments"] > 1
    lost = float(frag["mass_lost"].sum())
    return {"broken_grains": int(broken.sum()), "fragments_of_broken_grains": int(frag["n_fragments"][broken].sum()),
            "grains_with_eroded_cells": int(np.count_nonzero(frag["n_eroded_cells"])),
            "chips": int(frag["n_chips"].sum()), "min_fragment_fraction": MIN_FRAGMENT_FRACTION,
            "eroded_cells": int(frag["n_eroded_cells"].sum()), "mass_lost_kg": lost,
            "mass_lost_fraction": lost / float(frag["mass_initial"].sum()),
            "fragment_masses_kg": {str(int(b)): m for b, m, k in zip(frag["label"], frag["fragment_masses"], broken)
                                   if k}}


def _rebuild_spring_energy(acts, comm) -> dict:
    """What the surface rebuilds after erosion booked in the ledger (J, all interactions with a
    ``"surface"`` hook, summed over ranks): the spring energy of contacts whose faces or nodes
    left the model (released: dissipated) and that of new faces that started inside a
    neighbour or behind a platen (created: negative dissipation)."""
    rel = sum(getattr(p, "rebuild_released", 0.0) for p in acts)
    cre = sum(getattr(p, "rebuild_created", 0.0) for p in acts)
    return {"rebuild_spring_energy_released_J": float(comm.allreduce(rel)),
            "rebuild_spring_energy_created_J": float(comm.allreduce(cre))}


def _seated_lateral_stress(cols: dict, acts, i: int, seated: dict, per_wall: bool = False):
    """The mean compressive stress on the four side walls at record ``i`` (Pa): the servo's measured
    stress of a lateral seating, else each fixed wall's force over its area (its width times the
    seated height); with ``per_wall`` also ``{wall: stress}``."""
    if seated.get("lateral"):
        lat = seated["lateral"]
        return (lat["stress_Pa"], {n: w["stress_Pa"] for n, w in lat["walls"].items()}) if per_wall else lat["stress_Pa"]
    names = [p.name for p in acts if p.name in ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")]
    boxes = {p.name: p for p in acts if p.name in names}
    if len(names) != 4:
        return (None, {}) if per_wall else None
    h = seated["height_m"]
    axes = {n: int(np.argmax(np.abs(boxes[n].normal))) for n in names}
    width = {}
    for a in set(axes.values()):
        lo, hi = sorted((boxes[n] for n in names if axes[n] == a), key=lambda p: -p.normal[a])
        width[a] = float(hi.point[a] - lo.point[a])
    out = {}
    for n in names:
        other = next(a for a in width if a != axes[n])
        out[n] = float(cols[f"{n}_force"][i] / (width[other] * h))
    mean = float(np.mean(list(out.values())))
    return (mean, out) if per_wall else mean


def _finish(s: GrainsScene, out: Path, solver, acts, made: dict, run: dict) -> dict:
    """Per-grain table, histories, charts and ``summary.json`` (collective; rank 0 writes)."""
    from fem_grains.analysis.energy import energy_summary, max_kinetic_to_internal
    from fem_grains.analysis.grains import grain_statistics, write_grains_csv
    from fem_grains.solver.io import write_history

    comm = solver.comm
    model = solver.model
    active = _active_nodes(acts)
    stats = grain_statistics(solver, active, np.ones(len(active)))
    breakage = _breakage_summary(model, stats)
    if breakage is not None:
        breakage.update(_rebuild_spring_energy(acts, comm))
    contact = next((p for p in acts if p.name == "contact"), None)
    n_contact_nodes = comm.allreduce(int(np.count_nonzero(contact.pressure > 0))) if contact is not None else 0
    cols = {k: list(v) for k, v in solver.history.columns.items()}
    seated = run["seated"]
    d0, h0 = (seated["platen_travel_m"], seated["height_m"]) if seated else (0.0, run["height"])
    t_seat = seated["t_s"] if seated else 0.0
    t = np.asarray(cols["t"])
    loading = t >= t_seat - 0.5 * solver.dt  # the seated record and the loading stage
    # vertical strain from the seated state (the seating's records: <= 0)
    cols["vertical_strain"] = ((np.asarray(cols["top_platen_disp"]) - d0) / h0).tolist()
    cols["vertical_stress"] = (np.asarray(cols["top_platen_force"]) / run["area"]).tolist()
    cols["stage"] = loading.astype(np.float64).tolist()  # 0 seating, 1 loading
    en = energy_summary(cols)
    ke_ie = max_kinetic_to_internal(cols, loading)
    ke_ie_seat = max_kinetic_to_internal(cols, ~loading) if seated else None
    load_cols = {k: (np.asarray(v)[loading].tolist() if len(v) == len(t) else v) for k, v in cols.items()}
    i_seat = int(np.argmax(loading))
    v_grains = comm.allreduce(float(model.vol.sum()))
    fabric = {k: cols[f"fabric_{k}"] for k in ("coordination", "image_active") if f"fabric_{k}" in cols}
    seating = None
    if seated:
        seating = {"stress_Pa": s.loading.seating_stress, "stress_reached_Pa": cols["vertical_stress"][i_seat],
                   "platen_travel_m": d0, "platen_travel_voxels": d0 / made["info"]["voxel_size"]
                   if made["info"].get("voxel_size") else None,
                   "steps": seated["steps"], "wall_s": seated["wall_s"], "time_s": t_seat,
                   "transit_times": t_seat / run["transit"], "kinetic_to_internal": cols["kinetic"][i_seat] /
                   max(cols["internal"][i_seat], 1e-300), "height_m": h0,
                   "solid_fraction": v_grains / (run["area"] * h0),
                   "mean_coordination_number": fabric["coordination"][i_seat] if "coordination" in fabric else 0.0,
                   "secant_stiffness_N_per_m": seated.get("secant_stiffness_N_per_m"),
                   "loading_ramp": seated.get("ramp"),
                   # the side walls: servo-controlled to lateral_ratio x stress_Pa while seating, then
                   # held where seated (0: fixed throughout; lateral_stress_Pa then what they carry)
                   "lateral_ratio": s.loading.seating_lateral_ratio,
                   "lateral_stress_Pa": _seated_lateral_stress(cols, acts, i_seat, seated),
                   "lateral": seated.get("lateral")}
    rep = solver.report()
    summary = {
        "title": s.title,
        "scene_hash": run["scene_hash"],
        "n_grains": int(len(model.mbm.body_ids)),
        "n_cells": int(model.n_global_cells()),
        "n_nodes": int(model.V.dofmap.index_map.size_global),
        "steps": int(solver.step_count),
        "wall_s": None,
        "mpi_ranks": comm.size,
        "final_vertical_strain": cols["vertical_strain"][-1],
        "energy_balance_residual": en["energy_balance_residual"],
        "max_kinetic_to_internal": ke_ie,
        "max_kinetic_to_internal_seating": ke_ie_seat,
        "max_kinetic_to_internal_loaded": _ke_ie_loaded(load_cols),
        "max_kinetic_to_strain_energy": _ke_strain(load_cols),
        "quasi_static": bool(ke_ie <= QUASI_STATIC_LIMIT),
        "quasi_static_limit": QUASI_STATIC_LIMIT,
        "n_active_contacts": n_contact_nodes,
        "n_active_nodes_with_walls": int(comm.allreduce(len(active))),
        "top_platen_force": cols["top_platen_force"][-1],
        "vertical_stress": cols["vertical_stress"][-1],
        "max_vertical_stress": float(np.max(cols["vertical_stress"])),
        "wall_forces": {p.name: cols[f"{p.name}_force"][-1] for p in acts if f"{p.name}_force" in cols
                        and p.name != "contact"},
        "sample_height_m": run["height"],
        "sample_area_m2": run["area"],
        "seating": seating,
        "initial_adjustment": made.get("initial_adjustment"),
        "image_contacts_active_fraction": fabric["image_active"][i_seat] if "image_active" in fabric else None,
        "image_contacts_active_fraction_end": fabric["image_active"][-1] if "image_active" in fabric else None,
        "n_image_contact_pairs": len(made["image_pairs"]) if made.get("image_pairs") is not None else None,
        "mean_coordination_number_end": fabric["coordination"][-1] if "coordination" in fabric else None,
        "loading_time_s": run["t_load"],
        "loading_transit_times": run["t_load"] / run["transit"],
        "run_time_s": run["t_end"],
        "transit_time_s": run["transit"],
        "damping_per_s": run["damping"],
        "energies": en,
        "breakage": breakage,
        "quasi_static_hold": (_hold_summary(run["hold"], load_cols, h0, run["transit"]) if run.get("hold") is not None
                              else None),
        "solver": rep,
        "input": made["info"],
        "timings_s": {"grains_and_meshes": run["t_mesh"], "solve": run["t_solve"]},
        "probes": {"names": run["probe_names"], "grains": run["probe_labels"], "points_m": run["probe_points"]},
    }
    files = []
    if comm.rank == 0:
        write_history(out / "history.h5", cols, attrs={"scene_hash": run["scene_hash"]})
        _write_csv(out / "history.csv", cols)
        write_grains_csv(out / "grains.csv", stats)
        summary["per_grain"] = {k: np.asarray(v).tolist() for k, v in stats.items()}
        files = ["history.h5", "history.csv", "grains.csv"]
        if s.output.plots:
            from fem_grains.workflow.plots import plot_run

            files += [p.name for p in plot_run(load_cols, out, summary)]
        if s.output.fields:
            files.append("fields.xdmf")
        summary["files"] = files
        summary["wall_s"] = time.perf_counter() - run["t_start"]
        # CPU time of rank 0's process (meshing workers not included): wall time on a shared machine
        # overstates the cost, this does not
        summary["timings_s"]["cpu_rank0"] = time.process_time() - run["cpu_start"]
        summary = _finite(summary)
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if s.output.plots:  # sections.png, chains.png, grains3d.png, report.html; summary["chains"]
        from fem_grains.workflow.report import write_pictures

        summary = write_pictures(out, solver, acts, stats, summary)
    idle_wait(comm)  # rank 0 writes and plots: the others wait without spinning
    return comm.bcast(summary, root=0)


def _finite(v: Any) -> Any:
    """JSON-ready copy: numpy scalars to Python, NaN and inf to None (e.g. no external work yet)."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _ke_ie_loaded(cols: dict) -> float:
    """Largest E_K / E_U once the platen carries half its peak stress: the quasi-static check of
    the loaded sample, apart from the rearrangement of grains before they carry load."""
    st, ke, ie = (np.asarray(cols[k]) for k in ("vertical_stress", "kinetic", "internal"))
    m = (st >= 0.5 * st.max()) & (ie > 0) if st.max() > 0 else np.zeros(len(st), bool)
    return float(np.max(ke[m] / ie[m])) if m.any() else float("nan")


def _ke_strain(cols: dict) -> float:
    """Largest E_K / (the strain energy held now, the ledger's ``recoverable``) over the loading's
    records: stricter than E_K / E_U once damage has dissipated part of E_U."""
    ke, rec = np.asarray(cols["kinetic"]), np.asarray(cols["recoverable"])
    m = rec > 0
    return float(np.max(ke[m] / rec[m])) if m.any() else float("nan")


def _write_csv(path: Path, cols: dict) -> None:
    n = max(len(v) for v in cols.values())
    keys = [k for k, v in cols.items() if len(v) == n]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        w.writerows(zip(*[cols[k] for k in keys]))
