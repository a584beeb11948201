"""Scene type ``grain_compression``: one grain compressed between two rigid platens (thesis ch. 5.3).

``fem-grains run SCENE --out DIR``. The grain comes from ``fem-grains virtualise`` (its folder's
``grain.msh``), a mesh file, a labelled volume (meshed through
:func:`fem_grains.meshing.from_labels.mesh_labels`), or is a sphere (the set-up check of ch. 5.3.1,
meshed with refined patches at both poles). The pipeline:

1. **Resting position** (``[seating] method = "hull_face"``): the face of the grain's convex hull
   it rolls onto when put down on the lower platen in its given orientation
   (:func:`fem_grains.workflow.resting_position.resting_face`: the face the centroid's vertical
   falls in, reached by tipping downhill from the lowest vertex). That is the quasi-static end of
   gravity settling with damping, found without the ~10^6 explicit steps a sub-mm grain needs to
   settle under g; ``"as_given"`` keeps the orientation (the loading axis is z; for a sphere,
   whose every orientation is neutral). The mesh is not turned: the platens are, their normal
   along the resting face's normal (the reported ``loading_axis``, grain frame).
2. **Compression** under displacement control: two :class:`~fem_grains.solver.boundaries.RigidPlane`
   platens touching the grain (lower at the resting face, upper at the highest node), penalty
   contact k_i = s E A_i^2 / V_i (:func:`~fem_grains.solver.contact.penalty.penalty_stiffness`,
   "hard contact" with ``penalty_scale``), Coulomb friction ``platens.mu``; the platens close by
   ``loading.travel`` along a smoothstep ramp (``moving = "both"``: each by half, so the grain's
   centre stays nearly at rest and its inertia does not enter the platen forces; ``"top"``: the
   Instron's moving cross-head). Materials: ``elastic`` (E = 100 GPa, nu = 0.22, Table 5-1) or
   ``elastic_plastic`` (J2, perfectly plastic at ``yield_stress`` = 100 MPa, ch. 5.3.2).
   :meth:`~fem_grains.solver.time.ExplicitSolver.run` advances it; what the scene measures is
   taken in its ``on_record`` callback (no branch in the time loop).
3. **Measurements**: force against platen displacement (``force_displacement.csv`` / ``.png``;
   the force is the mean of the two platen forces, their difference, the grain's inertia, is
   reported), the approach at which the force first exceeds ``output.seating_force`` (2 N: the
   end of the pre-Hertzian stretch delta_i, Fig. 5-13), the grain's rigid rotation (the rotation
   of the best-fit rigid motion of its nodes, Kabsch, mass-weighted) at delta_i and at the end,
   the contact area on each platen (the tributary surface areas of the nodes in contact), the
   von Mises field (``fields.xdmf``) and a vertical section through the centroid at delta_i and
   at the end (``section.png``, cf. Fig. 5-14), ``summary.json``.

For a sphere the force is compared with Hertz (Eq. 5-1 = Eq. 4-2) for two contacts in series:
each contact takes half the platen travel, F = 4/3 E* sqrt(R) (travel/2)^(3/2), E* = E/(1 - nu^2),
and with the converged finite-sphere reference
(:func:`fem_grains.analysis.reference_sphere.sphere_between_plates_force`), which is stiffer
than the half-space theory by a relative amount growing like sqrt(delta/R): +3.9 % at 2.5 um and
+12 % at 15 um per contact for D = 0.815 mm (Table 5-1), +2.1 % and +6.5 % for the glass bead of
D = 2.15 mm (Table 5-2). A correct model of the finite sphere therefore cannot follow Hertz to 3 %
up to 30 um of platen travel (the thesis's "good agreement below 30 um", Fig. 5-10a, is a coarse
mesh's softness offsetting this); ``hertz`` in the summary gives both errors
(docs/grain_compression.md). SI units throughout.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fem_grains.errors import InputError
from fem_grains.scene import (SceneSettings, base_dir, derived, open_run_folder, read_scene_tables, setting,
                              table)

__all__ = ["GrainCompressionScene", "read_scene", "run_scene", "OUTPUTS", "seating_approach", "rigid_rotation"]

#: Files a run writes into its folder (deleted by ``--overwrite``).
OUTPUTS = ("scene.json", "force_displacement.csv", "force_displacement.png", "section.png", "fields.xdmf",
           "fields.h5", "history.h5", "grain.msh", "grain.xdmf", "grain.h5", "quality.json", "last_good_state.h5")

_POS = dict(lo=0.0, open_lo=True)


@dataclass(frozen=True)
class Sphere:
    """``[input.sphere]``: a sphere instead of a grain (the set-up check against Hertz)."""

    diameter: float | None = setting("length", None, **_POS, doc="sphere diameter (Table 5-1: 0.815 mm)")
    mr: float = setting("float", 0.1, 0.0, 1.0, open_lo=True, open_hi=True, doc="MR = s/2R away from the poles (Eq. 4-1)")
    h_contact: float | None = setting("length", None, **_POS,
                                      doc="element size at the poles (default: a(travel/10)/6, a = sqrt(R delta))")


@dataclass(frozen=True)
class SyntheticGrain:
    """``[input.synthetic]``: photographs of an irregular grain made at run time, then virtualised.

    The grain is :func:`fem_grains.imaging.synthetic_photographs.irregular_grain` (a tilted
    ellipsoid with ``n_bumps`` smaller ones, about ``length`` long), photographed orthographically
    ``n_photographs`` times over 180 degrees (partial pixels, noise, 8-bit grey levels: the
    convention ``fem-grains virtualise`` reads) into ``OUT/photos`` and reconstructed by
    :func:`fem_grains.workflow.virtualise.virtualise` into ``OUT/virtualise``, so that a fresh
    checkout runs the chapter's test without files of its own.
    """

    length: float | None = setting("length", None, **_POS, doc="longest dimension of the grain (0.8 mm: LBS1-sized)")
    n_bumps: int = setting("int", 4, 0, 20, doc="smaller ellipsoids on the main one (irregularity)")
    seed: int = setting("int", 3, 0, doc="random seed of the bumps")
    n_photographs: int = setting("int", 25, 2, 360, doc="photographs over 180 degrees (thesis: 25, 7.2 degrees apart)")
    pixel_size: float = setting("length", 8e-6, **_POS, doc="pixel edge of the photographs (thesis: 4-5 um)")


@dataclass(frozen=True)
class Input:
    """``[input]``: exactly one grain source."""

    virtualise: str | None = setting("str", None, doc="folder written by fem-grains virtualise (its grain.msh)")
    mesh: str | None = setting("str", None, doc="a .msh (or .xdmf) mesh of one grain, m")
    labels: str | None = setting("str", None, doc="a labelled volume (.tif, .npy, .h5)")
    voxel_size: float | None = setting("length", None, **_POS, doc="labels: voxel edge (default: the file's)")
    label: int | None = setting("int", None, lo=1, doc="labels: the grain's label (default: the largest)")
    mesh_size: float | None = setting("length", None, **_POS,
                                      doc="labels: largest element edge (default the equivalent diameter / 12)")
    sphere: Sphere = table(Sphere)
    synthetic: SyntheticGrain = table(SyntheticGrain)
    source: str = derived("", doc="which source was given")


@dataclass(frozen=True)
class Material:
    """``[material]``: the grain's material (ch. 5.3.2)."""

    model: str = setting("str", "elastic", choices=("elastic", "elastic_plastic"), doc="elastic or J2 perfectly plastic")
    E: float = setting("pressure", 100e9, **_POS, doc="Young's modulus (Table 5-1)")
    nu: float = setting("float", 0.22, -1.0, 0.5, open_lo=True, open_hi=True, doc="Poisson's ratio")
    rho: float = setting("float", 2650.0, **_POS, doc="density, kg/m^3 (quartz)")
    yield_stress: float = setting("pressure", 100e6, **_POS, doc="elastic_plastic: yield stress, perfectly plastic")


@dataclass(frozen=True)
class Seating:
    """``[seating]``: the resting position on the lower platen."""

    method: str = setting("str", "hull_face", choices=("hull_face", "as_given"),
                          doc="convex hull's stable face reached by rolling downhill, or the given orientation")
    down: list[float] = setting("floats", [0.0, 0.0, -1.0], size=3, doc="gravity in the grain's frame as given")


@dataclass(frozen=True)
class Platens:
    """``[platens]``: the two rigid platens."""

    mu: float = setting("float", 0.2, 0.0, 2.0, doc="Coulomb friction coefficient grain-platen")
    penalty_scale: float = setting("float", 4.0, **_POS, doc="penalty scale s (k_i = s E A_i^2 / V_i), hard contact")


@dataclass(frozen=True)
class Loading:
    """``[loading]``: displacement control."""

    travel: float = setting("length", 30e-6, **_POS, doc="total platen travel (the approach of the two platens)")
    moving: str = setting("str", "both", choices=("both", "top"), doc="both platens move half the travel, or the top one")
    load_periods: float = setting("float", 30.0, **_POS,
                                  doc="loading time in wave transit times (grain height / c_d): quasi-static")


@dataclass(frozen=True)
class Numerics:
    """``[numerics]``: explicit step and records."""

    dt_safety: float = setting("float", 0.9, 0.0, 1.0, open_lo=True, doc="fraction of the critical step")
    mass_scaling_dt: float | None = setting("time", None, **_POS, doc="selective mass scaling toward this step")
    n_records: int = setting("int", 150, lo=10, doc="history records", hashed=False)


@dataclass(frozen=True)
class Output:
    """``[output]``: what is measured and written."""

    seating_force: float = setting("float", 2.0, **_POS, doc="force ending the pre-Hertzian stretch, N (Fig. 5-13)")
    field_times: list[float] = setting("floats", [0.25, 0.5, 0.75, 1.0], lo=0.0, hi=1.0,
                                       doc="von Mises fields at these fractions of the loading", hashed=False)
    hertz_from: float = setting("float", 0.2, 0.0, 1.0, open_lo=True, open_hi=True,
                                doc="sphere: the Hertz error range starts at this fraction of the travel")


@dataclass(frozen=True)
class GrainCompressionScene(SceneSettings):
    """A resolved ``grain_compression`` scene."""

    input: Input = table(Input)
    material: Material = table(Material)
    seating: Seating = table(Seating)
    platens: Platens = table(Platens)
    loading: Loading = table(Loading)
    numerics: Numerics = table(Numerics)
    output: Output = table(Output)


_SOURCES = ("virtualise", "mesh", "labels", "sphere", "synthetic")
_TABLE_SOURCES = {"sphere": "diameter", "synthetic": "length"}  # a subtable given by its size


def read_scene(scene: dict) -> tuple[GrainCompressionScene, list[str]]:
    """A ``grain_compression`` scene validated in one pass (files only checked to exist); returns
    the settings (input paths made absolute, ``input.source`` resolved) and every problem found."""
    import dataclasses

    s, problems = read_scene_tables(GrainCompressionScene, scene)
    inp = s.input
    given = [k for k in _SOURCES
             if (getattr(getattr(inp, k), _TABLE_SOURCES[k]) if k in _TABLE_SOURCES else getattr(inp, k)) is not None]
    if len(given) != 1:
        problems.append(f"input: give exactly one of input.virtualise, input.mesh, input.labels, "
                        f"input.sphere.diameter, input.synthetic.length; got {', '.join(given) if given else 'none'}")
        return s, problems
    src = given[0]
    root = base_dir(scene)
    paths = {}
    if src in ("virtualise", "mesh", "labels"):
        p = Path(getattr(inp, src))
        if not p.is_absolute():  # relative to the scene's folder, else to the working folder (--set)
            p = next((q for q in (root / p, Path.cwd() / p) if q.exists()), root / p)
        if src == "virtualise":
            if not (p / "grain.msh").is_file():
                problems.append(f"input.virtualise = {getattr(inp, src)!r}: {p / 'grain.msh'} not found (run "
                                "fem-grains virtualise PHOTOS --out DIR without --no-mesh)")
        elif not p.exists():
            problems.append(f"input.{src} = {getattr(inp, src)!r}: no such file ({p})")
        elif src == "mesh" and p.suffix.lower() not in (".msh", ".xdmf"):
            problems.append(f"input.mesh = {getattr(inp, src)!r}: use a .msh or .xdmf mesh")
        paths[src] = str(p.resolve())
    if src != "labels" and (inp.voxel_size is not None or inp.label is not None or inp.mesh_size is not None):
        problems.append("input.voxel_size, input.label and input.mesh_size belong to input.labels")
    if src == "sphere":
        R = 0.5 * inp.sphere.diameter
        if not s.loading.travel < 0.1 * R:
            problems.append(f"loading.travel = {s.loading.travel:g} m: at most 0.1 R = {0.1 * R:g} m per sphere "
                            "(two contacts of travel/2 each; small-strain contact: delta/R <= 0.05)")
        if inp.sphere.h_contact is not None and not inp.sphere.h_contact < 0.2 * R:
            problems.append(f"input.sphere.h_contact = {inp.sphere.h_contact:g} m: must be below 0.2 R")
    if s.material.model == "elastic_plastic" and not s.material.yield_stress < 3.0 * s.material.E / (2 * (1 + s.material.nu)):
        problems.append("material.yield_stress must be below 3 G")
    if not s.platens.mu >= 0:
        problems.append("platens.mu must be >= 0")
    inp = dataclasses.replace(inp, source=src, **paths)
    return dataclasses.replace(s, input=inp), problems


# --------------------------------------------------------------------------------------------
# the grain
# --------------------------------------------------------------------------------------------
def _sphere_h_contact(s: GrainCompressionScene) -> float:
    sp = s.input.sphere
    R = 0.5 * sp.diameter
    return sp.h_contact if sp.h_contact is not None else math.sqrt(R * 0.05 * s.loading.travel) / 6.0


def _synthetic_grain(g: SyntheticGrain, out: Path, comm, log) -> dict:
    """Photograph the synthetic irregular grain into ``out/photos`` and virtualise it into
    ``out/virtualise`` (rank 0); returns what was made (true and hull volumes, counts)."""
    import imageio.v3 as iio

    from fem_grains.imaging.synthetic_photographs import irregular_grain, render_union_photographs, union_volume
    from fem_grains.workflow.virtualise import virtualise

    made = None
    if comm.rank == 0:
        parts = irregular_grain(g.length, n_bumps=g.n_bumps, seed=g.seed)
        px = g.pixel_size
        shape = (int(math.ceil(1.4 * g.length / px)), int(math.ceil(1.6 * g.length / px)))
        photos = out / "photos"
        photos.mkdir(parents=True, exist_ok=True)
        angles = np.arange(g.n_photographs) * np.pi / g.n_photographs
        for i, im in enumerate(render_union_photographs(parts, angles, px, shape, seed=g.seed)):
            iio.imwrite(photos / f"grain_{i:03d}.png", im.astype(np.uint8))
        v = virtualise(photos, px, out / "virtualise", progress=False)
        v_true = union_volume(parts, px / 2.0)
        made = {"n_photographs": g.n_photographs, "pixel_size": px, "volume_true": v_true,
                "volume_hull": v["volume_hull"], "volume_mesh": v["volume_mesh"],
                "hull_over_true": v["volume_hull"] / v_true}
        log(f"synthetic grain: {g.n_photographs} photographs in {photos}, visual hull {v['volume_hull'] * 1e9:.4f} mm^3 "
            f"= {made['hull_over_true']:.3f} x the true volume (concavities), mesh in {out / 'virtualise'}")
    return comm.bcast(made, root=0)


def _grain_mesh(s: GrainCompressionScene, out: Path, comm, log) -> tuple[Any, dict]:
    """The grain's multi-body mesh (one body) and what was done to make it."""
    from fem_grains.meshing import assembly

    inp = s.input
    info: dict[str, Any] = {"source": inp.source}
    if inp.source == "sphere":
        from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres

        R = 0.5 * inp.sphere.diameter
        h = _sphere_h_contact(s)
        a_max = math.sqrt(R * 0.5 * s.loading.travel)
        refine = Refinement(((0.0, 0.0, R), (0.0, 0.0, -R)), h, 1.3 * a_max)
        arrays = mesh_spheres([SphereSpec(R, inp.sphere.mr, part="full", refine=refine)]) if comm.rank == 0 \
            else (None, None, None)
        info.update(R=R, h_contact=h, mr=inp.sphere.mr)
        return assembly.from_arrays(comm, *arrays), info
    if inp.source == "synthetic":
        info.update(_synthetic_grain(inp.synthetic, out, comm, log))
        path = out / "virtualise" / "grain.msh"
        info["mesh_file"] = str(path)
        return assembly.read_msh(path, comm), info
    if inp.source in ("virtualise", "mesh"):
        path = Path(inp.virtualise) / "grain.msh" if inp.source == "virtualise" else Path(inp.mesh)
        info["mesh_file"] = str(path)
        mbm = assembly.read_xdmf(path, comm) if path.suffix.lower() == ".xdmf" else assembly.read_msh(path, comm)
        return mbm, info
    # a labelled volume: one label meshed through the labels-to-mesh path
    from fem_grains.imaging.io import read_volume
    from fem_grains.meshing.from_labels import MeshParams, mesh_labels, write_outputs

    err = None
    if comm.rank == 0:
        try:
            vol = read_volume(inp.labels, voxel_size=inp.voxel_size)
            if vol.voxel_size is None:
                raise InputError(f"input.labels {inp.labels}: the file has no voxel size; give input.voxel_size")
            lab = np.asarray(vol.data)
            if not np.issubdtype(lab.dtype, np.integer):
                raise InputError(f"input.labels {inp.labels}: expected integer labels, got {lab.dtype}")
            ids, counts = np.unique(lab[lab > 0], return_counts=True)
            if len(ids) == 0:
                raise InputError(f"input.labels {inp.labels}: no grain (all labels are 0)")
            label = int(ids[np.argmax(counts)]) if inp.label is None else int(inp.label)
            if label not in ids:
                raise InputError(f"input.label = {label}: not in {inp.labels} (labels {ids[:10].tolist()}...)")
            px = float(vol.voxel_size)
            n_vox = int(np.count_nonzero(lab == label))
            d_vox = (6.0 * n_vox / math.pi) ** (1.0 / 3.0)
            size = max(2.0, d_vox / 12.0) if inp.mesh_size is None else inp.mesh_size / px
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = mesh_labels((lab == label).astype(np.int32), px,
                                  MeshParams(size_max=size, size_min=min(size, max(1.5, size / 4.0))))
            if not res.grains:
                raise InputError(f"input.labels: label {label} could not be meshed ({'; '.join(res.failed.values())})")
            write_outputs(res, out, stem="grain")
            info.update(label=label, voxel_size=px, mesh_size=size * px)
        except InputError as e:
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    info = comm.bcast(info, root=0)
    return assembly.read_msh(out / "grain.msh", comm), info


def _material(m: Material):
    from fem_grains.solver.materials import J2Plastic, LinearElastic

    if m.model == "elastic":
        return LinearElastic(m.E, m.nu, m.rho, name="grain")
    return J2Plastic(m.E, m.nu, m.rho, ([0.0], [m.yield_stress]), name="grain")


def _owned(model):
    n = int(model.n_owned)
    x = model.x0.reshape(-1, 3)[:n]
    m = model.mass.reshape(-1, 3)[:n, 0]
    return x, m


def _centroid(model) -> np.ndarray:
    """Centre of mass: for P1 lumped mass sum m_i x_i equals sum m_e x_e (exact)."""
    x, m = _owned(model)
    acc = model.comm.allreduce(np.concatenate([m @ x, [m.sum()]]))
    return acc[:3] / acc[3]


def _basis(up: np.ndarray) -> np.ndarray:
    """Rows e1, e2, e3 = up: an orthonormal frame with the loading axis last."""
    e3 = up / np.linalg.norm(up)
    a = np.eye(3)[int(np.argmin(abs(e3)))]
    e1 = np.cross(a, e3)
    e1 /= np.linalg.norm(e1)
    return np.array([e1, np.cross(e3, e1), e3])


def rigid_rotation(x0: np.ndarray, u: np.ndarray, m: np.ndarray, comm) -> float:
    """Angle (degrees) of the best-fit rigid rotation of the nodes ``x0`` displaced by ``u``
    (mass-weighted Kabsch: SVD of the cross-covariance about the two centres; collective)."""
    x = x0 + u
    s = comm.allreduce(np.concatenate([[m.sum()], m @ x0, m @ x]))
    c0, c1 = s[1:4] / s[0], s[4:7] / s[0]
    H = comm.allreduce(((x0 - c0) * m[:, None]).T @ (x - c1))
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return math.degrees(math.acos(float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def seating_approach(approach: np.ndarray, force: np.ndarray, threshold: float) -> float | None:
    """The approach at which ``force`` first exceeds ``threshold`` (linear between records), the
    end of the pre-Hertzian stretch delta_i (Fig. 5-13); None if it never does."""
    above = np.flatnonzero(np.asarray(force) > threshold)
    if len(above) == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(approach[0])
    f0, f1 = force[i - 1], force[i]
    return float(approach[i - 1] + (threshold - f0) / (f1 - f0) * (approach[i] - approach[i - 1]))


class _Measure:
    """``on_record``: the rigid rotation, contact areas, and a snapshot of the section state when
    the force first passes the seating force."""

    def __init__(self, solver, platens, areas, basis, centroid, threshold, t_end, progress):
        self.sol, self.platens, self.areas = solver, platens, areas
        self.basis, self.c0, self.threshold = basis, centroid, threshold
        x, m = _owned(solver.model)
        self.x0, self.m = x, m
        self.snap = None
        self._snapped = False
        self.t_end, self.progress = t_end, progress and solver.comm.rank == 0
        self.t0 = self.last = time.perf_counter()

    def __call__(self, sol, rec: dict) -> None:
        cols = sol.history.columns
        n = int(sol.model.n_owned)
        u = sol.u.array.reshape(-1, 3)[:n]
        cols.setdefault("rotation_deg", []).append(rigid_rotation(self.x0, u, self.m, sol.comm))
        for pl, area in zip(self.platens, self.areas):
            a = float(area[pl.gap < 0].sum()) if len(pl.gap) else 0.0
            cols.setdefault(f"{pl.name}_contact_area", []).append(sol.comm.allreduce(a))
        f = 0.5 * (rec["top_force"] + rec["bottom_force"])
        if not self._snapped and f > self.threshold:  # a collective: the same record on every rank
            self._snapped = True  # (not ``snap is None``: it stays None off rank 0)
            self.snap = _section_data(sol, self.basis, self.c0)
            if self.snap is not None:
                self.snap["label"] = f"F = {f:.2f} N, approach {1e6 * (rec['top_disp'] + rec['bottom_disp']):.1f} um"
        now = time.perf_counter()
        if self.progress and now - self.last > 10.0:
            self.last = now
            print(f"grain_compression: t {rec['t'] / self.t_end:5.1%}  approach "
                  f"{1e6 * (rec['top_disp'] + rec['bottom_disp']):.2f} um  force {f:.4g} N  wall {now - self.t0:.0f} s",
                  file=sys.stderr, flush=True)


def _section_data(sol, basis: np.ndarray, c0: np.ndarray) -> dict | None:
    """Cells whose centroid lies within a slab about the vertical plane (e1, e3) through the
    grain's centroid: their in-plane coordinates (deformed) and von Mises stress (rank 0)."""
    from fem_grains.solver.materials.invariants import von_mises

    model = sol.model
    x = model.x0.reshape(-1, 3) + sol.u.array.reshape(-1, 3)
    xc = x[model.cells].mean(axis=1) - c0
    h = np.cbrt(model.vol)
    y = xc @ basis[1]
    keep = np.abs(y) <= 0.75 * h
    data = (np.column_stack([xc[keep] @ basis[0], xc[keep] @ basis[2]]), von_mises(sol.cell_stress()[keep]), h[keep])
    parts = sol.comm.gather(data, root=0)
    if sol.comm.rank != 0:
        return None
    pts = np.concatenate([p[0] for p in parts])
    return {"xz": pts, "vm": np.concatenate([p[1] for p in parts]), "h": np.concatenate([p[2] for p in parts])}


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------
def run_scene(settings: GrainCompressionScene, out_dir: Path, comm=None, resume: bool = False,
              max_steps: int | None = None, progress: bool = True) -> dict:
    """Run a resolved ``grain_compression`` scene into ``out_dir``; returns the summary.

    ``resume`` and ``max_steps`` are refused (a run is minutes; run it again instead).
    """
    from mpi4py import MPI

    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidPlane, smooth_ramp
    from fem_grains.solver.io import FieldWriter, write_history
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.workflow.resting_position import resting_face

    if not isinstance(settings, GrainCompressionScene):
        raise TypeError(f"run_scene needs the resolved scene (fem_grains.scene.resolve_scene), "
                        f"got {type(settings).__name__}")
    if resume or max_steps is not None:
        raise InputError("grain_compression runs in one go: --resume and --max-steps are not supported")
    s = settings
    comm = MPI.COMM_WORLD if comm is None else comm
    out, h, _ = open_run_folder(s, out_dir, comm)

    def log(msg: str) -> None:
        if progress and comm.rank == 0:
            print(f"grain_compression: {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    mbm, mesh_info = _grain_mesh(s, out, comm, log)
    if len(mbm.body_ids) != 1:
        raise InputError(f"grain_compression takes one grain; the mesh holds {len(mbm.body_ids)} bodies")
    material = _material(s.material)
    model = build_model(mbm, {int(mbm.body_ids[0]): material})
    n_cells = model.n_global_cells()
    log(f"{mesh_info['source']}: {n_cells} tetrahedra ({time.perf_counter() - t0:.1f} s)")

    # resting position: on rank 0 from the surface nodes, then shared
    c0 = _centroid(model)
    xs = model.x0.reshape(-1, 3)[model.surface_nodes()]
    gathered = comm.gather(xs, root=0)
    face = None
    err = None
    if comm.rank == 0:
        pts = np.concatenate(gathered)
        try:
            if s.seating.method == "hull_face":
                face = resting_face(pts, c0, s.seating.down)
            else:
                g = np.asarray(s.seating.down, dtype=np.float64)
                if not np.linalg.norm(g) > 0:
                    raise InputError("seating.down must be a non-zero vector")
                g = g / np.linalg.norm(g)
                face = {"up": -g, "rotation_deg": 0.0, "rolls": 0, "heights": [], "stable_margin": None}
        except InputError as e:
            err = str(e)
        if face is not None and not isinstance(face, dict):
            face = {"up": face.up, "rotation_deg": face.rotation_deg, "rolls": face.rolls, "heights": face.heights,
                    "stable_margin": face.stable_margin}
        if face is not None:
            hts = pts @ face["up"]
            face["low"], face["high"] = float(hts.min()), float(hts.max())
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    face = comm.bcast(face, root=0)
    basis = _basis(np.asarray(face["up"]))
    up = basis[2]
    height = face["high"] - face["low"]
    c_up = float(c0 @ up)
    lo_point = c0 + (face["low"] - c_up) * up
    hi_point = c0 + (face["high"] - c_up) * up
    travel = s.loading.travel
    if not travel < 0.5 * height:
        raise InputError(f"loading.travel = {travel:g} m is more than half the grain's height {height:g} m")
    t_load = s.loading.load_periods * height / material.wave_speed
    share = 0.5 if s.loading.moving == "both" else 1.0
    pl = s.platens
    top = RigidPlane("top", hi_point, -up, motion=smooth_ramp(-up, share * travel, t_load),
                     penalty_scale=pl.penalty_scale, mu=pl.mu)
    bottom = RigidPlane("bottom", lo_point, up,
                        motion=smooth_ramp(up, (1.0 - share) * travel, t_load) if share < 1.0 else None,
                        penalty_scale=pl.penalty_scale, mu=pl.mu)
    num = s.numerics
    solver = ExplicitSolver(model, [bottom, top], [], Settings(dt_safety=num.dt_safety,
                                                               mass_scaling_dt=num.mass_scaling_dt), travel=travel)
    solver.prepare()
    areas = [solver.view.penalty_geometry(p.nodes)[1] for p in (bottom, top)]
    measure = _Measure(solver, (bottom, top), areas, basis, c0, s.output.seating_force, t_load, progress)
    t_setup = time.perf_counter() - t0
    log((f"rests on its hull face {face['rotation_deg']:.1f} deg from the given orientation ({face['rolls']} rolls); "
         if s.seating.method == "hull_face" else "in the given orientation; ") +
        f"height {height * 1e6:.1f} um; dt {solver.dt:.3g} s, {int(math.ceil(t_load / solver.dt))} steps")
    fields = FieldWriter(out / "fields.xdmf", model)
    try:
        hist = solver.run(t_load, n_records=num.n_records, on_record=measure, out_dir=out, progress=False,
                          label="grain_compression", fields=fields,
                          field_times=[t_load * f for f in s.output.field_times])
    finally:
        fields.close()
    final = _section_data(solver, basis, c0)
    wall = time.perf_counter() - t0
    write_history(out / "history.h5", hist.columns, solver.report(), comm)

    cols = hist.columns
    approach = np.asarray(cols["top_disp"]) + np.asarray(cols["bottom_disp"])
    f_top, f_bot = np.asarray(cols["top_force"]), np.asarray(cols["bottom_force"])
    force = 0.5 * (f_top + f_bot)
    rot = np.asarray(cols["rotation_deg"])
    d_i = seating_approach(approach, force, s.output.seating_force)
    rot_i = float(np.interp(d_i, approach, rot)) if d_i is not None else None
    loaded = force > 0.1 * max(force.max(), 1e-300)
    ke, ie = np.asarray(cols["kinetic"]), np.asarray(cols["internal"])
    summary = {
        "type": "grain_compression", "scene_hash": h, "title": s.title, "source": mesh_info,
        "material": s.material.model, "n_cells": n_cells, "n_nodes": int(model.comm.allreduce(int(model.n_owned))),
        "steps": solver.step_count, "dt": solver.dt, "load_time": t_load,
        "loading_axis": up.tolist(), "centroid": c0.tolist(), "height": height,
        "seating": {"method": s.seating.method, "rotation_deg": face["rotation_deg"], "rolls": face["rolls"],
                    "centroid_heights": face["heights"], "stable_margin": face["stable_margin"]},
        "travel": travel, "force_max": float(force.max()),
        "seating_force": s.output.seating_force,
        "delta_i": d_i,  # approach at which the force first exceeds seating_force (pre-Hertzian stretch)
        "rotation_at_delta_i_deg": rot_i,
        "rotation_max_deg": float(rot.max()), "rotation_end_deg": float(rot[-1]),
        "contact_area_end": {"bottom": cols["bottom_contact_area"][-1], "top": cols["top_contact_area"][-1]},
        "platen_force_difference_max": float(np.max(np.abs(f_top - f_bot)[loaded]) / force.max()) if loaded.any() else None,
        "max_kinetic_to_internal": float(np.max(ke[loaded] / np.maximum(ie[loaded], 1e-300))) if loaded.any() else None,
        "plastic_dissipation_end": cols["plastic"][-1],
        "wall_s": {"setup": t_setup, "total": wall},
        "solver": solver.report(),
    }
    if s.input.source == "sphere":
        summary["hertz"] = _hertz_check(s, approach, force, cols)
    if comm.rank == 0:
        _write_csv(out / "force_displacement.csv", approach, force, f_top, f_bot, rot, cols)
        plot_force_displacement(summary, approach, force, rot, out / "force_displacement.png")
        plot_sections(summary, measure.snap, final, out / "section.png")
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=_json))
    log(f"done in {wall:.1f} s: force {force.max():.4g} N at {travel * 1e6:.1f} um; delta_i "
        f"{'none' if d_i is None else f'{d_i * 1e6:.2f} um'}")
    return summary


def _json(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _hertz_check(s: GrainCompressionScene, approach: np.ndarray, force: np.ndarray, cols: dict) -> dict:
    """Hertz for two contacts in series (each travel/2) and the finite-sphere reference, on 12
    approaches spread geometrically over the error range (the FE curve interpolated there)."""
    from fem_grains import theory
    from fem_grains.analysis.reference_sphere import sphere_between_plates_force

    R = 0.5 * s.input.sphere.diameter
    E, nu = s.material.E, s.material.nu
    travel = s.loading.travel
    grid = np.geomspace(s.output.hertz_from * travel, travel, 12)
    order = np.argsort(approach, kind="stable")
    f_fe = np.interp(grid, approach[order], force[order])
    per_contact = 0.5 * grid
    f_h = theory.hertz_force(per_contact, R, E, nu)  # Eq. 5-1 = Eq. 4-2, per contact
    f_ref = sphere_between_plates_force(per_contact, R, E, nu)["force"]
    area = 0.5 * (np.asarray(cols["top_contact_area"]) + np.asarray(cols["bottom_contact_area"]))
    return {
        "R": R, "range": [float(grid[0]), float(grid[-1])],
        "max_rel_error_vs_hertz": float(np.max(np.abs(f_fe / f_h - 1.0))),
        "max_rel_error_vs_reference": float(np.max(np.abs(f_fe / f_ref - 1.0))),
        "reference_minus_hertz_max": float(np.max(f_ref / f_h - 1.0)),
        "force_end": float(f_fe[-1]), "force_hertz_end": float(f_h[-1]), "force_reference_end": float(f_ref[-1]),
        "contact_area_end": float(area[-1]), "contact_area_hertz_end": float(math.pi * R * per_contact[-1]),
        "series": {"approach": grid.tolist(), "force": f_fe.tolist(), "force_hertz": f_h.tolist(),
                   "force_reference": np.asarray(f_ref).tolist(),
                   "error_vs_hertz": (f_fe / f_h - 1.0).tolist(), "error_vs_reference": (f_fe / f_ref - 1.0).tolist()},
    }


def _write_csv(path: Path, approach, force, f_top, f_bot, rot, cols) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "approach_m", "force_N", "top_force_N", "bottom_force_N", "rotation_deg",
                    "top_contact_area_m2", "bottom_contact_area_m2", "kinetic_J", "internal_J", "plastic_J"])
        for i in range(len(approach)):
            w.writerow([f"{cols['t'][i]:.9g}", f"{approach[i]:.9g}", f"{force[i]:.9g}", f"{f_top[i]:.9g}",
                        f"{f_bot[i]:.9g}", f"{rot[i]:.6g}", f"{cols['top_contact_area'][i]:.6g}",
                        f"{cols['bottom_contact_area'][i]:.6g}", f"{cols['kinetic'][i]:.6g}",
                        f"{cols['internal'][i]:.6g}", f"{cols['plastic'][i]:.6g}"])


def plot_force_displacement(summary: dict, approach, force, rot, path: Path) -> Path:
    """Force against platen displacement (Fig. 5-13), the 2 N line and delta_i; the rotation."""
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.plot(approach * 1e6, force, "r-", label=f"FE, {summary['material'].replace('_', '-')}")
    if "hertz" in summary:
        hz = summary["hertz"]["series"]
        d = np.asarray(hz["approach"]) * 1e6
        ax.plot(d, hz["force_hertz"], "k--", label="Hertz, two contacts in series (Eq. 5-1)")
        ax.plot(d, hz["force_reference"], "bo", ms=4, mfc="none", label="finite sphere (static reference)")
    fs = summary["seating_force"]
    ax.axhline(fs, color="0.6", lw=0.8)
    if summary["delta_i"] is not None:
        ax.axvline(summary["delta_i"] * 1e6, color="g", lw=0.8)
        ax.annotate(f"delta_i = {summary['delta_i'] * 1e6:.1f} um (F = {fs:g} N)", (summary["delta_i"] * 1e6, fs),
                    xytext=(5, 12), textcoords="offset points", fontsize=8, color="g")
    ax.set_xlabel("platen displacement (um)")
    ax.set_ylabel("normal force (N)")
    ax.set_title("force against platen displacement (cf. Figs. 5-10a, 5-13)", fontsize=9)
    ax.legend(fontsize=8)
    ax2.plot(approach * 1e6, rot, "k-")
    ax2.set_xlabel("platen displacement (um)")
    ax2.set_ylabel("rigid rotation of the grain (deg)")
    seat = summary["seating"]
    ax2.set_title("rotation while loading; " + (f"seating on the hull face turned it {seat['rotation_deg']:.1f} deg"
                                                if seat["method"] == "hull_face" else "given orientation (not seated)"),
                  fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_sections(summary: dict, snap: dict | None, final: dict | None, path: Path) -> Path:
    """Von Mises stress on the vertical section through the centroid (cells within a slab), at
    the end of the pre-Hertzian stretch and at the end of the loading (cf. Fig. 5-14)."""
    import matplotlib.tri as mtri

    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    panels = [(snap, f"force first above {summary['seating_force']:g} N" + (f"\n{snap['label']}" if snap else ""))]
    panels.append((final, f"end: approach {summary['travel'] * 1e6:.1f} um, F = {summary['force_max']:.3g} N"))
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, (d, title) in zip(axs, panels):
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        if d is None or len(d["vm"]) < 3:
            ax.text(0.5, 0.5, "not reached", ha="center", transform=ax.transAxes)
            ax.set_axis_off()
            continue
        p = d["xz"] * 1e6
        tri = mtri.Triangulation(p[:, 0], p[:, 1])
        e = p[tri.triangles]
        longest = np.max(np.linalg.norm(e - np.roll(e, 1, axis=1), axis=2), axis=1)
        tri.set_mask(longest > 2.5 * d["h"][tri.triangles].max(axis=1) * 1e6)  # bridges across the outline
        vmax = max(float(np.percentile(d["vm"], 99.5)), 1.0)  # each stage on its own scale
        im = ax.tripcolor(tri, d["vm"] / 1e6, shading="gouraud", cmap="inferno", vmin=0.0, vmax=vmax / 1e6)
        fig.colorbar(im, ax=ax, label="von Mises stress (MPa)", shrink=0.8)
        ax.set_xlabel("along the section (um)")
        ax.set_ylabel("height above the centroid (um)")
    fig.suptitle("vertical section through the centroid, loading axis up (cf. Fig. 5-14)", fontsize=10)
    return save_figure(fig, path)
