"""Scene type ``grains``: from a micro-CT image to the stress in every grain (thesis ch. 3.2, 3.3).

Pipeline of :func:`run_scene` (every key is in ``docs/scenes.md``):

1. **grains**: a grey image (segmented by :func:`fem_grains.imaging.segment.segment`, the
   thesis's threshold + distance map + watershed, ch. 3.2.1), a labelled volume, ready meshes
   (``.msh`` / ``.xdmf``), or a synthetic sand-like sample
   (:func:`fem_grains.imaging.synthetic.irregular_packing`, rendered as a grey image and
   segmented like a scan);
2. **meshes** (ch. 3.2.2): :func:`fem_grains.meshing.from_labels.mesh_labels` and
   :func:`~fem_grains.meshing.from_labels.write_outputs` (as ``fem-grains mesh``), read back as
   one :class:`~fem_grains.meshing.assembly.MultiBodyMesh` (cell tag = grain label);
3. **model**: a material per grain (a default and per-label overrides, elastic or J2 with a
   hardening table), frictional contact between the grains
   (:class:`~fem_grains.solver.contact.body_contact.BodyContact`), an oedometer of six rigid walls
   (:class:`~fem_grains.solver.boundaries.platens.RigidPlane`; ch. 3.3.1, Fig. 3-6): five fixed, the top
   platen under vertical displacement control to a vertical strain (smooth or linear ramp,
   optional unloading), each wall with its own friction;
4. **run**: the explicit solver (Eqs. 3-1 to 3-5) with checkpoints (``--resume``,
   ``--max-steps``, SIGTERM) and material-point probes;
5. **outputs**: ``history.h5`` / ``history.csv``, ``fields.xdmf``, ``grains.csv``, the charts
   of Figs. 3-7 and 3-9 to 3-12 and 3-15, and ``summary.json``.

A ``[sweep]`` table (``yield_stress = ["10MPa", "20MPa", ...]``, ch. 3.3.3) runs one sub-run per
value into ``DIR/yield_10MPa/`` ... and draws the comparison charts into ``DIR``.

Collective under MPI: rank 0 makes the grains and meshes and writes every file, all ranks run
the solver and the per-grain reductions.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from fem_grains.errors import InputError
from fem_grains.scene import REQUIRED, Key, base_dir, check_table, prepare_output_dir, scene_hash, suggest

__all__ = ["SCHEMA", "check_scene", "normalise", "run_scene", "OUTPUTS"]

#: Files and patterns a run writes into its folder (deleted by ``--overwrite``).
OUTPUTS = ("history.h5", "history.csv", "grains.csv", "fields*.xdmf", "fields*.h5", "*.png", "scene.json",
           "scene.toml", "labels.tif", "mesh/*", "last_good_state.h5", "checkpoint.h5.tmp",
           "yield_*/*", "yield_*/mesh/*")  # the sub-runs of a [sweep]

#: Quasi-static check of ch. 3.3.2: largest kinetic / internal energy accepted as quasi-static.
QUASI_STATIC_LIMIT = 0.01

_MATERIAL = {
    "model": Key("str", choices=("elastic", "j2"), doc="constitutive model (default elastic)"),
    "E": Key("pressure", lo=0.0, open_lo=True, doc="Young's modulus"),
    "nu": Key("float", lo=-1.0, hi=0.5, open_lo=True, open_hi=True, doc="Poisson's ratio"),
    "rho": Key("float", lo=0.0, open_lo=True, doc="density, kg/m^3"),
    "yield_stress": Key("pressure", lo=0.0, open_lo=True, doc="initial yield stress (j2)"),
    "tangent_modulus": Key("pressure", lo=0.0, doc="elastic-plastic tangent E_t of the uniaxial curve (j2)"),
    "plastic_modulus": Key("pressure", lo=0.0, doc="slope of yield stress against plastic strain (j2)"),
    "eps_p_max": Key("float", lo=0.0, open_lo=True, doc="end of the linear hardening (j2)"),
    "hardening": {"eps_p": Key("floats", REQUIRED, lo=0.0, doc="equivalent plastic strain points"),
                  "sigma_y": Key("pressures", REQUIRED, lo=0.0, open_lo=True, doc="yield stress at those points")},
}
_PLASTIC_KEYS = ("yield_stress", "tangent_modulus", "plastic_modulus", "eps_p_max", "hardening")

#: The schema of a ``grains`` scene (materials, walls.friction and sweep are checked apart).
SCHEMA: dict[str, Any] = {
    "type": Key("str", REQUIRED, choices=("grains",)),
    "title": Key("str", ""),
    "input": {
        "image": Key("str", doc="grey image to segment: .tif, .npy, .h5 (or a folder of .tif slices)"),
        "labels": Key("str", doc="labelled volume: .npy, .tif, .h5 (0 void, k grain k)"),
        "mesh": Key("str", doc="meshes of the grains: .msh (one physical volume per grain) or .xdmf"),
        "synthetic": Key("any", doc="table: a generated sample (see input.synthetic)"),
        "voxel_size": Key("length", lo=0.0, open_lo=True, doc="voxel edge (default: stored in the file)"),
        "dataset": Key("str", doc="HDF5 dataset of image/labels"),
        "labels_only": Key("ints", lo=1, doc="keep only these grains"),
    },
    "segmentation": {
        "T": Key("float", 0.04, 0.0, 1.0, open_hi=True, doc="watershed threshold, fraction of Dmax"),
        "level": Key("float", 0.2, 0.0, 1.0, open_hi=True, doc="watershed level, fraction of Dmax"),
        "threshold": Key("str", "gaussian", choices=("gaussian", "otsu"), doc="solid-phase threshold"),
        "dark_solid": Key("bool", False, doc="solid darker than void"),
        "min_size_voxels": Key("int", 27, 0, doc="specks and pores below this size are flipped"),
        "connectivity": Key("int", 26, choices=(), doc="watershed neighbourhood, 6 or 26"),
    },
    "meshing": {
        "size": Key("any", "5vox", doc="largest element edge: voxels ('5vox', 5) or a length ('25um')"),
        "size_min": Key("any", "1.5vox", doc="smallest element edge"),
        "chord_tol": Key("float", 0.15, doc="largest surface deviation, voxels"),
        "min_angle": Key("float", 5.0, doc="minimum dihedral angle aimed for, degrees"),
        "sigma": Key("float", 0.8, doc="Gaussian smoothing of the indicator, voxels"),
        "contact_shrink": Key("float", 0.5, doc="surfaces recede ~1.25 sigma s/(1+s) voxels at contacts"),
        "min_voxels": Key("int", 64, doc="drop grains with fewer voxels"),
        "jobs": Key("int", 2, 1, doc="meshing worker processes"),
    },
    "materials": Key("any", REQUIRED, doc="[materials.default] and [materials.grain.N] tables"),
    "contact": {
        "mu": Key("float", 0.23, 0.0, doc="Coulomb friction between grains (ch. 3.3.1: 0.23)"),
        "penalty_scale": Key("float", 1.0, 0.0, open_lo=True, doc="s of the penalty k = s E A^2 / V"),
        "tangential_scale": Key("float", 1.0, 0.0, open_lo=True, doc="stick spring k_t / k_n"),
    },
    "walls": {
        "vertical_axis": Key("int", 2, 0, 2, doc="mesh axis of the moving top platen"),
        "box": Key("str", "auto", choices=("auto", "image", "mesh"), doc="box of the walls"),
        "lo": Key("lengths", size=3, doc="lower corner of the box (overrides box)"),
        "hi": Key("lengths", size=3, doc="upper corner of the box (overrides box)"),
        "mu": Key("float", 0.0, 0.0, doc="friction of every wall"),
        "friction": Key("any", doc="per-wall friction {top_platen = 0.1, ...}"),
        "penalty_scale": Key("float", 1.0, 0.0, open_lo=True, doc="wall penalty scale"),
        "platen_on_sample": Key("bool", True, doc="the top platen starts on the highest grain, not at the box top"),
    },
    "loading": {
        "vertical_strain": Key("float", REQUIRED, 0.0, 0.5, open_lo=True, doc="compressive vertical strain target"),
        "ramp": Key("str", "smooth", choices=("smooth", "linear"), doc="platen motion in time"),
        "transit_times": Key("float", lo=0.0, open_lo=True, doc="loading time / (H / c_d)"),
        "time": Key("time", lo=0.0, open_lo=True, doc="loading time (e.g. '50us')"),
        "unload_to_strain": Key("float", lo=0.0, doc="unload the platen back to this vertical strain"),
        "unload_transit_times": Key("float", lo=0.0, open_lo=True, doc="unloading time / (H / c_d)"),
        "unload_time": Key("time", lo=0.0, open_lo=True, doc="unloading time (e.g. '20us')"),
    },
    "numerics": {
        "dt_safety": Key("float", 0.9, 0.0, 1.0, open_lo=True, doc="fraction of the critical step"),
        "mass_scaling_dt": Key("time", lo=0.0, open_lo=True, doc="selective mass scaling toward this step (e.g. '2ns')"),
        "damping": Key("float", lo=0.0, doc="mass-proportional damping alpha, 1/s"),
        "damping_per_load_time": Key("float", lo=0.0, doc="alpha times the loading time"),
        "contact_mass_ratio": Key("float", 0.25, 0.0, doc="beta of the contact mass scaling (0: off)"),
        "n_records": Key("int", 200, 2, doc="history records"),
    },
    "output": {
        "field_times": Key("floats", [0.0, 0.5, 1.0], 0.0, 1.0, doc="fractions of the run for fields.xdmf"),
        "fields": Key("bool", True, doc="write fields.xdmf"),
        "probes": Key("points", [], doc="material points [x, y, z] for stress/displacement histories"),
        "probe_grains": Key("ints", [], lo=1, doc="grains probed at a point near their centre"),
        "checkpoint_every": Key("int", 0, 0, doc="checkpoint interval, steps (0: only at --max-steps/SIGTERM)"),
        "plots": Key("bool", True, doc="write the PNG charts"),
        "progress_every": Key("float", 10.0, 0.0, doc="seconds between progress lines"),
    },
    "sweep": {
        "yield_stress": Key("pressures", lo=0.0, open_lo=True, doc="one sub-run per initial yield stress"),
    },
}

_SYNTHETIC = {
    "generator": Key("str", "irregular", choices=("irregular",)),
    "n_grains": Key("int", lo=1, doc="about this many grains: sets the box from diameter and solid fraction"),
    "shape": Key("ints", size=3, lo=8, doc="image shape in voxels (instead of n_grains)"),
    "aspect": Key("floats", [1.0, 1.0, 1.0], 0.0, size=3, open_lo=True, doc="box proportions with n_grains"),
    "diameter_vox": Key("float", 15.0, 4.0, doc="mean grain diameter, voxels"),
    "roughness": Key("float", 0.15, 0.0, 0.4),
    "dents": Key("int", 2, 0),
    "solid_fraction": Key("float", 0.55, 0.05, 0.9,
                          doc="of the sphere packing the grains sit on (the grains fill ~0.8 of it)"),
    "voxel_size": Key("length", REQUIRED, 0.0, open_lo=True),
    "seed": Key("int", 0, 0),
    "noise": Key("float", 0.125, 0.0),
    "blur_sigma": Key("float", 0.8, 0.0),
    "segment": Key("bool", True, doc="segment the rendered grey image (false: use the true labels)"),
}

#: Keys that do not change the physics (left out of the scene hash, so a resume may change them).
_NOT_HASHED = {"output": ("checkpoint_every", "plots", "progress_every"), "meshing": ("jobs",)}


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
def _wall_names(vertical_axis: int) -> list[str]:
    from fem_grains.meshing.from_labels import sample_walls

    return [w["name"] for w in sample_walls((1, 1, 1), 1.0, vertical_axis)]


def _check_file(cfg_in: dict, key: str, base: Path, problems: list[str], suffixes: tuple[str, ...]) -> None:
    path = Path(cfg_in[key])
    if not path.is_absolute():
        path = base / path
    if not path.exists():
        problems.append(f"input.{key}: file not found: {path}")
        return
    if path.is_file() and path.suffix.lower() not in suffixes:
        problems.append(f"input.{key}: {path.name}: unknown format {path.suffix!r}; use one of {', '.join(suffixes)}")
    cfg_in[key] = str(path.resolve())


def _material(spec: dict, name: str, problems: list[str], given: set) -> dict | None:
    """Check one merged material table (SI; ``given``: the keys the scene wrote, whose own
    problems are already reported); returns it or None."""
    from fem_grains.solver.materials import material_from_mapping

    missing = [k for k in ("E", "nu", "rho") if spec.get(k) is None]
    if missing:
        unseen = [k for k in missing if k not in given]
        if unseen:
            problems.append(f"{name}: missing {', '.join(unseen)}")
        return None
    spec = {k: v for k, v in spec.items() if v is not None}
    spec.setdefault("model", "elastic")
    if spec["model"] == "elastic":
        extra = [k for k in _PLASTIC_KEYS if k in spec]
        if extra:
            problems.append(f"{name}: {', '.join(extra)}: only for model = \"j2\"")
            return None
    try:
        material_from_mapping(spec, name=name)
    except InputError as err:
        problems.append(f"{name}: {err}")
        return None
    return spec


def _materials(raw: Any, problems: list[str]) -> dict:
    if not isinstance(raw, dict):
        problems.append("materials: expected tables [materials.default] and [materials.grain.N]")
        return {}
    for k in raw:
        if k not in ("default", "grain"):
            problems.append(f"materials.{k}: unknown key{suggest(k, ['default', 'grain'])} (known: default, grain)")
    if "default" not in raw:
        problems.append("materials.default: missing (required)")
    default = check_table(raw.get("default", {}), _MATERIAL, "materials.default", problems, fill=False)
    given = set(raw.get("default") or {}) if isinstance(raw.get("default"), dict) else set()
    out = {"default": _material(dict(default), "materials.default", problems, given) if "default" in raw else None,
           "grain": {}}
    grains = raw.get("grain", {})
    if not isinstance(grains, dict):
        problems.append("materials.grain: expected tables [materials.grain.N] (N a grain label)")
        return out
    for label, spec in grains.items():
        name = f"materials.grain.{label}"
        if not str(label).isdigit() or int(label) < 1:
            problems.append(f"{name}: the key must be a grain label (an integer >= 1)")
            continue
        own = check_table(spec, _MATERIAL, name, problems, fill=False)
        merged = dict(default)
        if "hardening" in own or "yield_stress" in own:
            for k in _PLASTIC_KEYS:
                merged.pop(k, None)
        if own.get("model") == "elastic":
            for k in _PLASTIC_KEYS:
                merged.pop(k, None)
        merged.update(own)
        m = _material(merged, name, problems, given | set(spec if isinstance(spec, dict) else ()))
        if m is not None:
            out["grain"][str(int(label))] = m
    return out


def _input(cfg: dict, base: Path, problems: list[str]) -> None:
    inp = cfg["input"]
    sources = [k for k in ("image", "labels", "mesh", "synthetic") if inp.get(k) is not None]
    if len(sources) != 1:
        problems.append("input: give exactly one of image, labels, mesh or synthetic"
                        + (f" (got {', '.join(sources)})" if sources else ""))
    for key, suffixes in (("image", (".tif", ".tiff", ".npy", ".h5", ".hdf5", ".raw", ".bin")),
                          ("labels", (".tif", ".tiff", ".npy", ".h5", ".hdf5")),
                          ("mesh", (".msh", ".xdmf"))):
        if inp.get(key) is not None:
            _check_file(inp, key, base, problems, suffixes)
    inp["source"] = sources[0] if len(sources) == 1 else None
    if inp.get("synthetic") is not None:
        syn = check_table(inp["synthetic"], _SYNTHETIC, "input.synthetic", problems)
        if (syn.get("n_grains") is None) == (syn.get("shape") is None):
            problems.append("input.synthetic: give exactly one of n_grains and shape")
        inp["synthetic"] = syn
    if inp["source"] == "mesh" and cfg["walls"].get("box") == "image":
        problems.append("walls.box = \"image\" needs an image, labels or synthetic input (use \"mesh\")")


def _loading(cfg: dict, problems: list[str]) -> None:
    ld = cfg["loading"]
    if ld.get("transit_times") is not None and ld.get("time") is not None:
        problems.append("loading: give transit_times or time, not both")
    if ld.get("transit_times") is None and ld.get("time") is None:
        ld["transit_times"] = 400.0
    unload = ld.get("unload_to_strain")
    if unload is None:
        for k in ("unload_transit_times", "unload_time"):
            if ld.get(k) is not None:
                problems.append(f"loading.{k}: needs loading.unload_to_strain")
    else:
        if ld.get("vertical_strain") is not None and unload >= ld["vertical_strain"]:
            problems.append(f"loading.unload_to_strain = {unload:g} must be below vertical_strain "
                            f"= {ld['vertical_strain']:g}")
        if ld.get("unload_transit_times") is not None and ld.get("unload_time") is not None:
            problems.append("loading: give unload_transit_times or unload_time, not both")


def _walls(cfg: dict, problems: list[str]) -> None:
    w = cfg["walls"]
    if (w.get("lo") is None) != (w.get("hi") is None):
        problems.append("walls: give both lo and hi, or neither")
    elif w.get("lo") is not None and not all(a < b for a, b in zip(w["lo"], w["hi"])):
        problems.append(f"walls: lo {w['lo']} must be below hi {w['hi']} on every axis")
    names = _wall_names(w.get("vertical_axis", 2) if w.get("vertical_axis") in (0, 1, 2) else 2)
    fr = w.get("friction") or {}
    if not isinstance(fr, dict):
        problems.append("walls.friction: expected a table {wall = mu, ...}")
        fr = {}
    clean = {}
    for name, mu in fr.items():
        if name not in names:
            problems.append(f"walls.friction.{name}: unknown wall{suggest(name, names)} (walls: {', '.join(names)})")
            continue
        if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not math.isfinite(mu) or mu < 0:
            problems.append(f"walls.friction.{name} = {mu!r}: expected a friction coefficient >= 0")
            continue
        clean[name] = float(mu)
    w["friction"] = {n: clean.get(n, w.get("mu", 0.0)) for n in names}


def _normalise(scene: dict, problems: list[str]) -> dict:
    cfg = check_table(scene, SCHEMA, "", problems)
    if cfg.get("type") != "grains":
        return cfg
    base = base_dir(scene)
    cfg["materials"] = _materials(scene.get("materials"), problems)
    _walls(cfg, problems)
    _input(cfg, base, problems)
    _loading(cfg, problems)
    if cfg["segmentation"].get("connectivity") not in (None, 6, 26):
        problems.append(f"segmentation.connectivity = {cfg['segmentation']['connectivity']}: use 6 or 26")
    num = cfg["numerics"]
    if num.get("damping") is not None and num.get("damping_per_load_time") is not None:
        problems.append("numerics: give damping or damping_per_load_time, not both")
    sw = cfg["sweep"]
    if sw.get("yield_stress") is not None:
        mats = [cfg["materials"].get("default")] + list(cfg["materials"].get("grain", {}).values())
        if not any(m is not None and m.get("model") == "j2" for m in mats):
            problems.append("sweep.yield_stress: needs a material with model = \"j2\"")
        if len(sw["yield_stress"]) == 0:
            problems.append("sweep.yield_stress: empty list")
    _check_mesh_params(cfg, problems)
    return cfg


def _voxel(cfg: dict) -> float | None:
    inp = cfg["input"]
    if inp.get("synthetic"):
        return inp["synthetic"].get("voxel_size")
    return inp.get("voxel_size")


def _mesh_params(cfg: dict, voxel: float):
    """The :class:`~fem_grains.meshing.from_labels.MeshParams` of the scene (sizes in voxels),
    read as ``fem-grains mesh`` reads its options."""
    from fem_grains.meshing.cli import _length_or_voxels
    from fem_grains.meshing.from_labels import MeshParams

    m = cfg["meshing"]
    return MeshParams(
        size_max=_length_or_voxels(m["size"], voxel, 5.0, "meshing.size"),
        size_min=_length_or_voxels(m["size_min"], voxel, 1.5, "meshing.size_min"),
        chord_tol=m["chord_tol"], min_angle=m["min_angle"], sigma=m["sigma"],
        contact_shrink=m["contact_shrink"], min_voxels=m["min_voxels"],
    ).validate()


def _check_mesh_params(cfg: dict, problems: list[str]) -> None:
    if cfg["input"].get("source") in (None, "mesh"):
        return
    try:
        _mesh_params(cfg, _voxel(cfg) or 1.0)  # lengths need the voxel: checked again at run time
    except InputError as err:
        if _voxel(cfg) is not None or "outside" not in str(err):
            problems.append(f"meshing: {err}")


def check_scene(scene: dict) -> list[str]:
    """Every problem of a ``grains`` scene (empty when it is valid); reads no image or mesh."""
    problems: list[str] = []
    _normalise(scene, problems)
    return problems


def normalise(scene: dict) -> dict:
    """The scene checked and normalised: SI values, defaults filled, absolute file names.

    Raises
    ------
    InputError
        Listing every problem at once.
    """
    problems: list[str] = []
    cfg = _normalise(scene, problems)
    if problems:
        src = scene.get("_source")
        raise InputError(f"{len(problems)} problem(s) in the scene{' ' + src if src else ''}:\n  "
                         + "\n  ".join(problems))
    cfg["_source"] = scene.get("_source")
    return cfg


def _hash(cfg: dict) -> str:
    c = copy.deepcopy({k: v for k, v in cfg.items() if k != "sweep"})
    for table, keys in _NOT_HASHED.items():
        for k in keys:
            c[table].pop(k, None)
    return scene_hash(c)


# --------------------------------------------------------------------------------------------
# grains and meshes (rank 0)
# --------------------------------------------------------------------------------------------
def _synthetic_shape(syn: dict) -> tuple[int, int, int]:
    """Image shape holding about ``n_grains`` grains of ``diameter_vox`` at ``solid_fraction``."""
    if syn.get("shape") is not None:
        return tuple(int(s) for s in syn["shape"])
    volume = syn["n_grains"] * math.pi / 6.0 * syn["diameter_vox"] ** 3 / syn["solid_fraction"]
    a = np.asarray(syn["aspect"], dtype=np.float64)
    scale = (volume / np.prod(a)) ** (1.0 / 3.0)
    return tuple(max(8, int(round(x))) for x in a * scale)


def _labels(cfg: dict, log) -> tuple[np.ndarray, float, dict]:
    """The labelled volume of the scene, its voxel size and what was done (rank 0)."""
    from fem_grains.imaging.segment import segment
    from fem_grains.meshing.from_labels import check_labels

    inp, seg = cfg["input"], cfg["segmentation"]
    info: dict[str, Any] = {"source": inp["source"]}
    grey = None
    if inp["source"] == "synthetic":
        from fem_grains.imaging.synthetic import irregular_packing

        syn = inp["synthetic"]
        shape = _synthetic_shape(syn)
        sample = irregular_packing(shape=shape, diameter_vox=syn["diameter_vox"], roughness=syn["roughness"],
                                   dents=syn["dents"], solid_fraction=syn["solid_fraction"],
                                   voxel_size=syn["voxel_size"], blur_sigma=syn["blur_sigma"],
                                   noise=syn["noise"], seed=syn["seed"])
        voxel = sample.voxel_size
        info.update(shape=list(shape), generated_grains=sample.n_grains)
        log(f"synthetic sample: {sample.n_grains} irregular grains in a {shape} image of {voxel * 1e6:g} um voxels")
        if syn["segment"]:
            grey = sample.image
        else:
            labels = sample.labels
    elif inp["source"] == "image":
        from fem_grains.imaging.io import read_volume

        vol = read_volume(inp["image"], inp.get("voxel_size"), dataset=inp.get("dataset"))
        if vol.voxel_size is None:
            raise InputError(f"input.image {inp['image']}: the file stores no voxel size; give input.voxel_size")
        grey, voxel = vol.data, float(vol.voxel_size)
    else:
        from fem_grains.meshing.cli import read_labels

        labels, file_voxel = read_labels(inp["labels"])
        voxel = inp.get("voxel_size") or (None if file_voxel is None else float(file_voxel))
        if voxel is None:
            raise InputError(f"input.labels {inp['labels']}: the file stores no voxel size; give input.voxel_size")
    if grey is not None:
        labels, th = segment(grey, voxel, T=seg["T"], level=seg["level"], method=seg["threshold"],
                             bright_solid=not seg["dark_solid"], min_size_voxels=seg["min_size_voxels"],
                             connectivity=seg["connectivity"])
        info.update(threshold=th.used, segmented_grains=int(labels.max()))
        log(f"segmented: {int(labels.max())} grains (threshold {th.used:.3g}, T = {seg['T']}, level = {seg['level']})")
    labels = check_labels(labels, voxel)
    info["shape"] = list(labels.shape)
    return labels, voxel, info


def _grain_ids_problems(cfg: dict, present: set[int], what: str) -> list[str]:
    """Grain labels the scene names that are absent from the image or mesh."""
    problems = []
    named = {"input.labels_only": cfg["input"].get("labels_only") or [],
             "output.probe_grains": cfg["output"]["probe_grains"],
             "materials.grain": [int(k) for k in cfg["materials"]["grain"]]}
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


def _wall_box(cfg: dict, kind: str, shape_box: tuple | None, mesh_box: tuple | None) -> tuple[np.ndarray, np.ndarray]:
    w = cfg["walls"]
    if w.get("lo") is not None:
        return np.asarray(w["lo"]), np.asarray(w["hi"])
    box = w["box"]
    if box == "auto":
        box = "mesh" if kind == "mesh" else "image"
    return shape_box if box == "image" else mesh_box


def _make_mesh(cfg: dict, out: Path, log) -> dict:
    """Rank 0: labels -> meshes in ``out/mesh/grains.msh`` (or the scene's mesh file); the image
    checks (grain ids, walls) happen before meshing. Returns what the other ranks need."""
    from fem_grains.meshing.from_labels import mesh_labels, write_outputs
    from fem_grains.imaging.io import write_labels

    inp = cfg["input"]
    if inp["source"] == "mesh":
        return {"mesh_file": inp["mesh"], "info": {"source": "mesh"}, "image_box": None}
    labels, voxel, info = _labels(cfg, log)
    present = set(np.unique(labels[labels > 0]).tolist())
    problems = _grain_ids_problems(cfg, present, "image")
    select = inp.get("labels_only")
    keep = labels > 0 if not select else np.isin(labels, select)
    idx = np.argwhere(keep)
    lo_s, hi_s = idx.min(axis=0) * voxel, (idx.max(axis=0) + 1) * voxel
    image_box = (np.zeros(3), np.asarray(labels.shape, dtype=np.float64) * voxel)
    lo, hi = _wall_box(cfg, inp["source"], image_box, (lo_s, hi_s))
    problems += _enclosure_problems(lo_s, hi_s, _box_walls(lo, hi, cfg["walls"]["vertical_axis"]), "the image's grains")
    if problems:
        raise InputError("; ".join(problems))
    write_labels(out / "labels.tif", labels, voxel)
    params = _mesh_params(cfg, voxel)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dropped / failed grains are reported below and in quality.json
        result = mesh_labels(labels, voxel, params, select=select, jobs=cfg["meshing"]["jobs"], progress=False)
        report = write_outputs(result, out / "mesh", labels=None, xdmf=False,
                               vertical_axis=cfg["walls"]["vertical_axis"])
    for lab, why in result.failed.items():
        log(f"grain {lab}: meshing FAILED ({why}); left out")
    if result.dropped:
        log(f"{len(result.dropped)} grain(s) below {params.min_voxels} voxels dropped: {result.dropped}")
    tot = report["totals"]
    log(f"meshed {tot['n_grains']} grains: {tot['n_cells']} tetrahedra, {tot['n_nodes']} nodes "
        f"({time.perf_counter() - t0:.1f} s, {cfg['meshing']['jobs']} jobs)")
    info.update(voxel_size=voxel, meshed_grains=tot["n_grains"], failed=sorted(result.failed),
                dropped=result.dropped, border_grains=len(result.border), mesh_wall_s=time.perf_counter() - t0)
    return {"mesh_file": str(out / "mesh" / "grains.msh"), "info": info, "image_box": [lo.tolist(), hi.tolist()]}


def _rank0(comm, fn, *args):
    """Run ``fn`` on rank 0 and broadcast its result; an InputError there is raised on every rank."""
    res, err = None, None
    if comm.rank == 0:
        try:
            res = fn(*args)
        except InputError as e:
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    return comm.bcast(res, root=0)


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------
def _build_materials(cfg: dict, body_ids) -> dict:
    from fem_grains.solver.materials import material_from_mapping

    mats = cfg["materials"]
    default = material_from_mapping(mats["default"], name="default")
    out = {}
    for b in body_ids:
        spec = mats["grain"].get(str(int(b)))
        out[int(b)] = default if spec is None else material_from_mapping(spec, name=f"grain {int(b)}")
    return out


def _motion(cfg: dict, normal: np.ndarray, height: float, wave_speed: float):
    """Top platen motion (m) against time and the run's times (t_load, t_end)."""
    from fem_grains.solver.boundaries import linear_ramp, smooth_ramp

    ld = cfg["loading"]
    transit = height / wave_speed
    t_load = ld["time"] if ld.get("time") is not None else ld["transit_times"] * transit
    ramp = smooth_ramp if ld["ramp"] == "smooth" else linear_ramp
    down = ramp(normal, ld["vertical_strain"] * height, t_load)
    if ld.get("unload_to_strain") is None:
        return down, t_load, t_load, transit
    if ld.get("unload_time") is not None:
        t_un = ld["unload_time"]
    else:
        t_un = (ld.get("unload_transit_times") or ld["transit_times"] or t_load / transit) * transit
    up = ramp(-normal, (ld["vertical_strain"] - ld["unload_to_strain"]) * height, t_un)
    return (lambda t: down(t) + up(t - t_load)), t_load, t_load + t_un, transit


def _probe_points(model, cfg: dict) -> tuple[np.ndarray, list[str]]:
    """Scene probe points plus, for each probed grain, the centroid of its cell nearest to the
    grain's centre of volume (inside the grain even when it is concave). Collective."""
    pts = [np.asarray(p) for p in cfg["output"]["probes"]]
    names = [f"probe{k}" for k in range(len(pts))]
    comm = model.comm
    x = model.x0.reshape(-1, 3)
    cent = x[model.cells].mean(axis=1)
    for lab in cfg["output"]["probe_grains"]:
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

    def __init__(self, solver, probe, probe_names, height: float, t_end: float, every: float, enabled: bool):
        self.solver, self.probe, self.names = solver, probe, probe_names
        self.height, self.t_end, self.every = height, t_end, every
        self.enabled = enabled and solver.comm.rank == 0
        self.t0 = time.perf_counter()
        self.step0 = solver.step_count
        self.last = self.t0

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
        strain = rec["top_platen_disp"] / self.height
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < self.every and rec["t"] < self.t_end * (1 - 1e-12):
            return
        self.last = now
        frac = rec["t"] / self.t_end
        done = sol.step_count - self.step0
        total = int(math.ceil(self.t_end / sol.dt))
        eta = (now - self.t0) * (total - sol.step_count) / max(done, 1)
        print(f"step {sol.step_count}/{total} ({100 * frac:5.1f} %)  vertical strain {strain:.5f}  "
              f"platen force {rec['top_platen_force']:.4g} N  wall {now - self.t0:.0f} s  ETA {eta:.0f} s",
              file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------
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


def run_scene(scene: dict, out_dir: Path, comm=None, resume: bool = False, max_steps: int | None = None,
              progress: bool = True) -> dict:
    """Run a ``grains`` scene into ``out_dir`` (collective).

    Parameters
    ----------
    scene
        The scene as :func:`fem_grains.scene.load_scene` returns it.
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

    comm = comm or MPI.COMM_WORLD
    cfg = normalise(scene)
    out = Path(out_dir)
    if cfg["sweep"].get("yield_stress") is not None:
        return _run_sweep(cfg, out, comm, resume, max_steps, progress)
    return _run_one(cfg, out, comm, resume, max_steps, progress)


def _with_yield(cfg: dict, sy: float) -> dict:
    """The scene with the initial yield stress of every J2 material set to ``sy``; a hardening
    table is shifted by the change (its hardening modulus is kept, ch. 3.3.3)."""
    c = copy.deepcopy(cfg)
    c["sweep"] = {"yield_stress": None}
    mats = [c["materials"]["default"]] + list(c["materials"]["grain"].values())
    for m in mats:
        if m.get("model") != "j2":
            continue
        if "hardening" in m:
            shift = sy - m["hardening"]["sigma_y"][0]
            m["hardening"]["sigma_y"] = [s + shift for s in m["hardening"]["sigma_y"]]
        else:
            m["yield_stress"] = sy
    return c


def _yield_label(sy: float) -> str:
    return f"yield_{sy / 1e6:g}MPa"


def _run_sweep(cfg: dict, out: Path, comm, resume: bool, max_steps, progress: bool) -> dict:
    log = _log(comm, progress)
    _rank0(comm, lambda: prepare_output_dir(out, resume=resume))
    runs = {}
    for sy in cfg["sweep"]["yield_stress"]:
        sub = out / _yield_label(sy)
        sub_resume = resume and any((sub / m).exists() for m in ("summary.json", "checkpoint.h5"))
        log(f"--- sweep: yield stress {sy / 1e6:g} MPa -> {sub}")
        res = _run_one(_with_yield(cfg, sy), sub, comm, sub_resume, max_steps, progress)
        if res.get("stopped_early"):
            return dict(res, sweep_stopped_in=str(sub))
        runs[_yield_label(sy)] = res
    summary = {"sweep": {"yield_stress_Pa": cfg["sweep"]["yield_stress"]}, "runs": runs,
               "title": cfg["title"]}
    if comm.rank == 0:
        from fem_grains.workflow.plots import plot_sweep, read_history

        if cfg["output"]["plots"]:
            series = {f"{sy / 1e6:g} MPa": read_history(out / _yield_label(sy) / "history.h5")
                      for sy in cfg["sweep"]["yield_stress"]}
            summary["plots"] = [p.name for p in plot_sweep(series, out, runs)]
        (out / "summary.json").write_text(json.dumps(_finite(summary), indent=1))
    return summary


def _run_one(cfg: dict, out: Path, comm, resume: bool, max_steps, progress: bool) -> dict:
    from fem_grains.meshing import assembly
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidPlane

    t_start, cpu_start = time.perf_counter(), time.process_time()
    log = _log(comm, progress)
    h = _hash(cfg)
    ckpt = out / "checkpoint.h5"

    def status_of() -> tuple:
        prepare_output_dir(out, resume=resume)
        return _resume_status(out, ckpt, h, resume)

    status = _rank0(comm, status_of)
    if status[0] == "finished":
        log(f"{out}: the run had finished; nothing to resume (summary.json kept)")
        return status[1]
    if comm.rank == 0 and not resume:
        (out / "scene.json").write_text(json.dumps(dict(cfg, scene_hash=h), indent=1, default=str))
        if cfg.get("_source"):
            (out / "scene.toml").write_text(Path(cfg["_source"]).read_text())

    # ---- grains and meshes (rank 0), reused on resume
    def make():
        if resume and (out / "mesh" / "grains.msh").exists() and cfg["input"]["source"] != "mesh":
            return json.loads((out / "mesh" / "made.json").read_text())
        made = _make_mesh(cfg, out, log)
        (out / "mesh").mkdir(exist_ok=True)
        (out / "mesh" / "made.json").write_text(json.dumps(made, default=float))
        return made

    t0 = time.perf_counter()
    made = _rank0(comm, make)
    t_mesh = time.perf_counter() - t0
    reader = assembly.read_xdmf if made["mesh_file"].endswith(".xdmf") else assembly.read_msh
    mbm = reader(made["mesh_file"], comm)
    body_ids = [int(b) for b in mbm.body_ids]
    if cfg["input"]["source"] == "mesh":
        problems = _grain_ids_problems(cfg, set(body_ids), "mesh")
        if problems:
            raise InputError("; ".join(problems))
    else:
        gone = sorted({int(k) for k in cfg["materials"]["grain"]} | set(cfg["output"]["probe_grains"]))
        gone = [b for b in gone if b not in body_ids]
        if gone:
            raise InputError(f"grain(s) {gone} named by the scene were not meshed (dropped or failed; see "
                             f"{out / 'mesh' / 'quality.json'})")
    model = build_model(mbm, _build_materials(cfg, body_ids))
    lo_m, hi_m = model.bounding_box()
    if made["image_box"] is not None:
        lo, hi = (np.asarray(v) for v in made["image_box"])
    else:
        lo, hi = _wall_box(cfg, "mesh", None, (lo_m, hi_m))
    va = cfg["walls"]["vertical_axis"]
    if cfg["walls"]["platen_on_sample"]:
        hi = hi.copy()
        hi[va] = min(hi[va], hi_m[va])  # the platen touches the highest node at t = 0
    walls = _box_walls(lo, hi, va)
    problems = _enclosure_problems(lo_m, hi_m, walls, "the mesh")
    if problems:
        raise InputError("; ".join(problems))
    height = float(hi[va] - lo[va])
    area = float(np.prod(np.delete(hi - lo, va)))
    top = next(w for w in walls if w["name"] == "top_platen")
    default_mat = model.materials[0]
    motion, t_load, t_end, transit = _motion(cfg, np.asarray(top["normal"]), height, default_mat.wave_speed)
    ld = cfg["loading"]
    travel = ld["vertical_strain"] * height
    acts = []
    if len(body_ids) > 1:
        c = cfg["contact"]
        acts.append(BodyContact("contact", mu=c["mu"], penalty_scale=c["penalty_scale"],
                                tangential_scale=c["tangential_scale"], force_axis=np.abs(top["normal"])))
    for w in walls:
        acts.append(RigidPlane(w["name"], w["point"], w["normal"], motion=motion if w is top else None,
                               mu=cfg["walls"]["friction"][w["name"]], penalty_scale=cfg["walls"]["penalty_scale"]))
    num = cfg["numerics"]
    damping = num["damping"] if num.get("damping") is not None else (num.get("damping_per_load_time") or 0.0) / t_load
    settings = Settings(dt_safety=num["dt_safety"], mass_scaling_dt=num.get("mass_scaling_dt"), damping=damping,
                        contact_mass_ratio=num["contact_mass_ratio"] or None)
    solver = ExplicitSolver(model, acts, settings=settings, travel=travel)
    meta = {"scene_hash": h}
    if status[0] == "resume":
        solver.load_checkpoint(ckpt, meta)
        log(f"resumed from {ckpt} at step {solver.step_count} (t = {solver.t:.4e} s)")
    else:
        st = solver.prepare()
        log(f"{model.n_global_cells()} cells, {len(body_ids)} grains; {st.describe()}; dt = {solver.dt:.4g} s; "
            f"loading time {t_load:.4g} s = {t_load / transit:.0f} transit times H/c_d; "
            f"{int(math.ceil(t_end / solver.dt))} steps")
    pts, names = _probe_points(model, cfg)
    probe = None
    if len(pts):
        from fem_grains.analysis.grains import MaterialPointProbe

        probe = MaterialPointProbe(solver, pts)
    fields = None
    field_times = [f * t_end for f in cfg["output"]["field_times"]]
    if cfg["output"]["fields"]:
        from fem_grains.solver.io import FieldWriter

        # a resumed run appends its remaining field times to the interrupted run's file
        append = status[0] == "resume" and (out / "fields.xdmf").is_file()
        fields = FieldWriter(out / "fields.xdmf", model, append=append)
    monitor = _Monitor(solver, probe, names, height, t_end, cfg["output"]["progress_every"], progress)
    t_solve0 = time.perf_counter()
    try:
        solver.run(t_end, n_records=num["n_records"], on_record=monitor, out_dir=out, progress=False,
                   label="grains", fields=fields, field_times=field_times, checkpoint=ckpt,
                   checkpoint_every=cfg["output"]["checkpoint_every"] or None, max_steps=max_steps,
                   checkpoint_meta=meta)
    finally:
        if fields is not None:
            fields.close()
    t_solve = time.perf_counter() - t_solve0
    if solver.stopped_early:
        log(f"stopped after {solver.step_count} steps (--max-steps {max_steps}); checkpoint {ckpt}: "
            "continue with --resume")
        return {"stopped_early": True, "steps": solver.step_count, "t": solver.t, "checkpoint": str(ckpt)}
    run = dict(height=height, area=area, t_load=t_load, t_end=t_end, transit=transit, damping=damping,
               t_mesh=t_mesh, t_solve=t_solve, t_start=t_start, cpu_start=cpu_start, scene_hash=h,
               probe_names=names, probe_labels=None if probe is None else probe.labels.tolist(),
               probe_points=pts.tolist())
    return _finish(cfg, out, solver, acts, made, run)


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


def _finish(cfg: dict, out: Path, solver, acts, made: dict, run: dict) -> dict:
    """Per-grain table, histories, charts and ``summary.json`` (collective; rank 0 writes)."""
    from fem_grains.analysis.energy import energy_summary
    from fem_grains.analysis.grains import grain_statistics, write_grains_csv
    from fem_grains.solver.io import write_history

    comm = solver.comm
    model = solver.model
    active = _active_nodes(acts)
    stats = grain_statistics(solver, active, np.ones(len(active)))
    contact = next((p for p in acts if p.name == "contact"), None)
    n_contact_nodes = comm.allreduce(int(np.count_nonzero(contact.pressure > 0))) if contact is not None else 0
    cols = {k: list(v) for k, v in solver.history.columns.items()}
    cols["vertical_strain"] = (np.asarray(cols["top_platen_disp"]) / run["height"]).tolist()
    cols["vertical_stress"] = (np.asarray(cols["top_platen_force"]) / run["area"]).tolist()
    en = energy_summary(cols)
    rep = solver.report()
    summary = {
        "title": cfg["title"],
        "scene_hash": run["scene_hash"],
        "n_grains": int(len(model.mbm.body_ids)),
        "n_cells": int(model.n_global_cells()),
        "n_nodes": int(model.V.dofmap.index_map.size_global),
        "steps": int(solver.step_count),
        "wall_s": None,
        "mpi_ranks": comm.size,
        "final_vertical_strain": cols["vertical_strain"][-1],
        "energy_balance_residual": en["energy_balance_residual"],
        "max_kinetic_to_internal": en["max_kinetic_to_internal"],
        "max_kinetic_to_internal_loaded": _ke_ie_loaded(cols),
        "quasi_static": bool(en["max_kinetic_to_internal"] <= QUASI_STATIC_LIMIT),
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
        "loading_time_s": run["t_load"],
        "run_time_s": run["t_end"],
        "transit_time_s": run["transit"],
        "damping_per_s": run["damping"],
        "energies": en,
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
        if cfg["output"]["plots"]:
            from fem_grains.workflow.plots import plot_run

            files += [p.name for p in plot_run(cols, out, summary)]
        if cfg["output"]["fields"]:
            files.append("fields.xdmf")
        summary["files"] = files
        summary["wall_s"] = time.perf_counter() - run["t_start"]
        # CPU time of rank 0's process (meshing workers not included): wall time on a shared machine
        # overstates the cost, this does not
        summary["timings_s"]["cpu_rank0"] = time.process_time() - run["cpu_start"]
        summary = _finite(summary)
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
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


def _write_csv(path: Path, cols: dict) -> None:
    n = max(len(v) for v in cols.values())
    keys = [k for k, v in cols.items() if len(v) == n]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        w.writerows(zip(*[cols[k] for k in keys]))
