"""Scene files: one TOML file says everything a run needs (``fem-grains run SCENE --out DIR``).

A scene is a TOML table whose top-level key ``type`` picks the module that reads and runs it
(:data:`SCENE_TYPES`). Each scene type declares its schema ONCE, as frozen dataclasses of typed
settings, one per table (``docs/scenes.md``): a field made with :func:`setting` is a key (its
:class:`Key`: kind, default, range, one line of documentation), a field made with :func:`table`
a sub-table, :func:`derived` a value the type resolves itself (e.g. which input source was
given), :func:`custom` a key the type reads itself. A scene type module provides

* ``read_scene(scene) -> (settings, problems)``: the whole scene validated in one pass into its
  typed settings (:func:`read_settings` for the tables, then the checks across tables), every
  problem found listed, nothing read from disk but the existence of input files;
* ``run_scene(settings, out_dir, comm=None, resume=False, max_steps=None, progress=True) ->
  dict``: the pipeline, handed the typed settings (never the raw scene again);
* ``OUTPUTS``: the files a run writes (deleted by ``--overwrite``).

This module holds what every type shares:

* :func:`load_scene`: a TOML file, or the name of a scene shipped with the package
  (``fem_grains/scenes/NAME.toml``, package data, so an installed CLI finds it);
* :func:`apply_overrides`: ``--set key.sub=value`` edits, before validation;
* :func:`read_settings` (with :class:`Key` and :func:`check_table` for plain tables): a table
  checked against its dataclass, which reports every problem at once (an unknown key with a
  did-you-mean suggestion, a wrong unit, a value out of range or NaN), units parsed only through
  :func:`fem_grains.units.to_si`;
* :func:`resolve_scene`: the scene's type read it, one InputError listing every problem;
* :func:`settings_dict` and :func:`scene_hash`: the resolved scene as plain JSON (``scene.json``)
  and the sha256 of its hashed part (SI values, defaults filled), stored in checkpoints so that
  ``--resume`` refuses a checkpoint of another scene;
* :func:`prepare_output_dir`: the output folder of a finished or checkpointed run is never
  silently overwritten.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import importlib
import json
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from fem_grains._mpi import on_rank0
from fem_grains.errors import InputError
from fem_grains.units import to_si

__all__ = [
    "SCENE_TYPES",
    "Key",
    "REQUIRED",
    "load_scene",
    "list_scenes",
    "scene_text",
    "apply_overrides",
    "check_table",
    "setting",
    "table",
    "derived",
    "custom",
    "read_settings",
    "settings_dict",
    "suggest",
    "scene_module",
    "resolve_scene",
    "raise_problems",
    "base_dir",
    "check_scene",
    "scene_hash",
    "SceneSettings",
    "open_run_folder",
    "read_scene_tables",
    "prepare_output_dir",
    "RUN_MARKERS",
]

#: Scene ``type`` -> module providing ``read_scene``, ``run_scene`` and ``OUTPUTS``.
SCENE_TYPES = {
    "grains": "fem_grains.workflow.grains",  # image -> mesh -> oedometer / box tests (ch. 3)
    "fcc_triaxial": "fem_grains.workflow.fcc_triaxial",  # FCC sphere array (ch. 4.3)
    "grain_compression": "fem_grains.workflow.grain_compression",  # one grain between platens (ch. 5.3)
    "triaxial": "fem_grains.workflow.triaxial",  # membrane triaxial (ch. 7)
    "thermal_cycling": "fem_grains.workflow.thermal_cycling",  # pouring and thermal cycles (App. A)
}

#: Files whose presence marks an output folder as holding a previous run.
RUN_MARKERS = ("summary.json", "checkpoint.h5")

#: Key under which :func:`load_scene` records the file a scene came from (relative paths in
#: the scene are relative to its folder); ignored by the schema and by :func:`scene_hash`.
SOURCE_KEY = "_source"


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Marks a :class:`Key` without a default.
REQUIRED = _Required()


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------
def _package_scenes() -> Path:
    return Path(str(resources.files("fem_grains.scenes")))


def list_scenes() -> list[str]:
    """Names of the scenes shipped with the package (``fem-grains scene list``)."""
    return sorted(p.stem for p in _package_scenes().glob("*.toml"))


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists() or len(path.parts) > 1:
        if not path.is_file():
            raise InputError(f"scene file not found: {path}")
        return path.resolve()
    shipped = _package_scenes() / f"{path.name}.toml"
    if shipped.is_file():
        return shipped
    names = list_scenes()
    raise InputError(f"no scene file {str(path)!r} and no shipped scene of that name{suggest(str(path), names)}; "
                     f"shipped scenes: {', '.join(names)}")


def scene_text(name_or_path: str | Path) -> str:
    """The TOML text of a scene file or shipped scene (``fem-grains scene show NAME``)."""
    return _resolve(name_or_path).read_text()


def load_scene(name_or_path: str | Path) -> dict:
    """Read a scene: a TOML file, or the name of a shipped scene (``fem_grains/scenes/NAME.toml``).

    Parameters
    ----------
    name_or_path
        A path (anything ending in ``.toml``, existing, or with a folder part) or a bare name.

    Returns
    -------
    dict
        The parsed TOML; the key ``"_source"`` holds the absolute path of the file (paths in
        the scene are relative to its folder).

    Raises
    ------
    InputError
        No such file or shipped scene (with the closest shipped names), or invalid TOML (with
        the line and column).
    """
    path = _resolve(name_or_path)
    try:
        text = path.read_text()
        scene = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: invalid TOML: {err}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    if not text.strip():
        raise InputError(f"scene {path}: the file is empty")
    scene[SOURCE_KEY] = str(path)
    return scene


def base_dir(scene: Mapping[str, Any]) -> Path:
    """Folder against which the scene's relative file names are resolved (the scene file's
    folder; the working directory for a scene built in memory)."""
    src = scene.get(SOURCE_KEY)
    return Path(src).parent if src else Path.cwd()


# --------------------------------------------------------------------------------------------
# overrides
# --------------------------------------------------------------------------------------------
def _override_value(text: str) -> Any:
    """A TOML value (``0.05``, ``true``, ``[1, 2]``, ``"5um"``); anything else is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(scene: Mapping[str, Any], settings: Iterable[str]) -> dict:
    """Apply ``key.sub=value`` edits (``fem-grains run --set``) to a copy of ``scene``.

    ``value`` is read as a TOML value when it is one (``0.05``, ``true``, ``[0, 0.5, 1]``,
    ``{value = 5, unit = "um"}``) and as a string otherwise (``5um``). Missing tables are
    created; whether the key exists is checked with the rest of the scene afterwards.
    """
    out = json.loads(json.dumps(scene))
    for item in settings:
        key, sep, text = str(item).partition("=")
        parts = [p.strip() for p in key.strip().split(".")]
        if not sep or not all(parts):
            raise InputError(f"--set {item!r}: expected KEY.SUB=VALUE, e.g. loading.vertical_strain=0.05")
        table = out
        for depth, p in enumerate(parts[:-1]):
            nxt = table.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise InputError(f"--set {item!r}: {'.'.join(parts[:depth + 1])} is a value, not a table")
            table = nxt
        table[parts[-1]] = _override_value(text.strip())
    return out


# --------------------------------------------------------------------------------------------
# schema
# --------------------------------------------------------------------------------------------
def suggest(word: str, candidates: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest candidate, or ``""``."""
    close = difflib.get_close_matches(str(word), list(candidates), n=1, cutoff=0.6)
    if not close:
        close = [c for c in candidates if c.lower() == str(word).lower()]
    return f"; did you mean {close[0]!r}?" if close else ""


@dataclass(frozen=True)
class Key:
    """One scene key: its kind, default and allowed range.

    Attributes
    ----------
    kind
        ``"float"``, ``"int"``, ``"bool"``, ``"str"``, ``"length"``, ``"pressure"`` or ``"time"`` (a number
        in SI or a string with a unit, through :func:`~fem_grains.units.to_si`), ``"floats"``,
        ``"ints"``, ``"lengths"``, ``"pressures"`` (lists), ``"points"`` (a list of
        ``[x, y, z]`` lengths) or ``"any"`` (checked by the scene type itself).
    default
        Value when absent (:data:`REQUIRED`: must be given; ``None``: optional, no default).
    lo, hi
        Allowed range (inclusive unless ``open_lo`` / ``open_hi``).
    choices
        Allowed values of a ``"str"`` key.
    size
        Required length of a list.
    doc
        One line for the documentation.
    """

    kind: str
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    open_hi: bool = False
    choices: tuple = ()
    size: int | None = None
    doc: str = ""


_LIST_OF = {"floats": "float", "ints": "int", "lengths": "length", "pressures": "pressure"}


def _scalar(value: Any, kind: str, name: str) -> Any:
    """Convert one value of a scalar kind; raises InputError with the reason."""
    if kind in ("length", "pressure", "time"):
        if isinstance(value, bool):
            example = {"length": "5um", "pressure": "10MPa", "time": "20us"}[kind]
            raise InputError(f"{name}: expected a {kind} (e.g. {example}), got {value!r}")
        return to_si(value, kind, name)
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{name}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise InputError(f"{name}: {value!r} is not finite")
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{name}: expected an integer, got {value!r}")
        return int(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise InputError(f"{name}: expected true or false, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise InputError(f"{name}: expected a string, got {value!r}")
        return value
    raise ValueError(f"unknown key kind {kind!r}")


def _in_range(v: float, key: Key, name: str) -> None:
    bad_lo = key.lo is not None and (v <= key.lo if key.open_lo else v < key.lo)
    bad_hi = key.hi is not None and (v >= key.hi if key.open_hi else v > key.hi)
    if bad_lo or bad_hi:
        lo = "-inf" if key.lo is None else f"{key.lo:g}"
        hi = "inf" if key.hi is None else f"{key.hi:g}"
        interval = f"{'(' if key.open_lo else '['}{lo}, {hi}{')' if key.open_hi else ']'}"
        raise InputError(f"{name} = {v:g} is outside {interval}")


def _convert(value: Any, key: Key, name: str) -> Any:
    if key.kind == "any":
        return value
    if key.kind in _LIST_OF or key.kind == "points":
        if not isinstance(value, list):
            raise InputError(f"{name}: expected a list, got {value!r}")
        if key.size is not None and len(value) != key.size:
            raise InputError(f"{name}: expected {key.size} values, got {len(value)}")
        if key.kind == "points":
            out = []
            for i, p in enumerate(value):
                if not isinstance(p, list) or len(p) != 3:
                    raise InputError(f"{name}[{i}]: expected [x, y, z], got {p!r}")
                out.append([_scalar(c, "length", f"{name}[{i}]") for c in p])
            return out
        out = [_scalar(v, _LIST_OF[key.kind], f"{name}[{i}]") for i, v in enumerate(value)]
        for i, v in enumerate(out):
            _in_range(v, key, f"{name}[{i}]")
        return out
    out = _scalar(value, key.kind, name)
    if key.kind == "str" and key.choices and out not in key.choices:
        raise InputError(f"{name} = {out!r}: use one of {', '.join(map(repr, key.choices))}{suggest(out, key.choices)}")
    if key.kind in ("float", "int", "length", "pressure"):
        _in_range(out, key, name)
    return out


def _known_keys_of(table: Any, known: Sequence[str], where: str, problems: list[str]) -> dict:
    """The entries of a scene table whose keys are known; a table that is not one, and every
    unknown key (with the closest known one), are problems. At the top level (``where`` empty)
    keys starting with ``_`` (``_source``) are skipped silently."""
    if table is None:
        return {}
    if not isinstance(table, dict):
        problems.append(f"{where or 'scene'}: expected a table, got {table!r}")
        return {}
    prefix = f"{where}." if where else ""
    out = {}
    for k, v in table.items():
        if str(k).startswith("_") and not where:
            continue
        if k not in known:
            problems.append(f"{prefix}{k}: unknown key{suggest(k, known)} (known: {', '.join(known)})")
            continue
        out[k] = v
    return out


def check_table(
    table: Any, schema: Mapping[str, Key | Mapping], where: str, problems: list[str], fill: bool = True
) -> dict:
    """Check a scene table against a schema and return it normalised (SI, defaults filled).

    Parameters
    ----------
    table
        The table read from TOML (a dict; anything else is a problem).
    schema
        Key name -> :class:`Key`, or -> a nested schema (a sub-table).
    where
        Dotted name of the table, for the messages (``""`` at the top level).
    problems
        Every problem found is appended here (nothing is raised), each naming its key.
    fill
        Fill defaults of absent keys (the result then holds every key of the schema).

    Returns
    -------
    dict
        The normalised table; keys with a problem are left out.
    """
    prefix = f"{where}." if where else ""
    table = _known_keys_of(table, list(schema), where, problems)
    out: dict[str, Any] = {}
    for k, v in table.items():
        spec = schema[k]
        if isinstance(spec, Mapping):
            out[k] = check_table(v, spec, f"{prefix}{k}", problems, fill)
            continue
        try:
            out[k] = _convert(v, spec, f"{prefix}{k}")
        except InputError as err:
            problems.append(str(err))
    if fill:
        for k, spec in schema.items():
            if k in table:
                continue
            if isinstance(spec, Mapping):
                out[k] = check_table({}, spec, f"{prefix}{k}", problems, fill)
            elif spec.default is REQUIRED:
                problems.append(f"{prefix}{k}: missing (required)")
            else:
                out[k] = spec.default
    return out


# --------------------------------------------------------------------------------------------
# typed settings: a scene type's schema, declared once as dataclasses
# --------------------------------------------------------------------------------------------
def setting(kind: str, default: Any = None, lo: float | None = None, hi: float | None = None, *,
            open_lo: bool = False, open_hi: bool = False, choices: tuple = (), size: int | None = None,
            doc: str = "", hashed: bool = True) -> Any:
    """A dataclass field that is one scene key (its :class:`Key`; arguments as there).

    ``hashed=False``: the key does not change the physics (e.g. how often to checkpoint): it is
    left out of :func:`scene_hash`, so a resumed run may change it.
    """
    key = Key(kind, default, lo, hi, open_lo, open_hi, choices, size, doc)
    meta = {"key": key, "hashed": hashed}
    value = None if default is REQUIRED else default
    if isinstance(value, (list, dict)):
        return dataclasses.field(default_factory=lambda v=value: copy.deepcopy(v), metadata=meta)
    return dataclasses.field(default=value, metadata=meta)


def table(cls: type, *, hashed: bool = True, doc: str = "") -> Any:
    """A dataclass field that is a sub-table read into the settings dataclass ``cls``."""
    return dataclasses.field(default_factory=cls, metadata={"table": cls, "hashed": hashed, "doc": doc})


def derived(default: Any = None, *, hashed: bool = True, doc: str = "") -> Any:
    """A dataclass field that the scene type resolves itself (not a key of the file)."""
    return dataclasses.field(default=default, metadata={"derived": True, "hashed": hashed, "doc": doc})


def custom(default: Any = None, *, doc: str = "") -> Any:
    """A dataclass field that is a key of the file with a structure of its own, read by the scene
    type (e.g. ``materials.grain.N``): :func:`read_settings` leaves it to the type."""
    factory = (lambda v=default: copy.deepcopy(v)) if isinstance(default, (list, dict)) else (lambda v=default: v)
    return dataclasses.field(default_factory=factory, metadata={"custom": True, "hashed": True, "doc": doc})


def _file_keys(cls: type) -> list[str]:
    """Keys a table of ``cls`` may hold: its settings, sub-tables and custom keys."""
    return [f.name for f in dataclasses.fields(cls) if not f.metadata.get("derived")]


@dataclasses.dataclass(frozen=True)
class SceneSettings:
    """The keys every scene type's settings start with (a scene type's dataclass derives from it):
    ``type`` (the module that runs it, :data:`SCENE_TYPES`, checked by :func:`scene_module`) and
    ``title`` (one line shown by ``fem-grains scene list``)."""

    type: str = setting("str", REQUIRED, doc="scene type")
    title: str = setting("str", "", doc="one line shown by fem-grains scene list")


def read_scene_tables(cls: type, scene: Mapping[str, Any]) -> tuple[Any, list[str]]:
    """The first pass of a scene type's ``read_scene``: the settings dataclass ``cls`` read from
    the whole scene (:func:`read_settings`) and the list of every problem found in it."""
    problems: list[str] = []
    return read_settings(cls, scene, "", problems), problems


def read_settings(cls: type, raw: Any, where: str, problems: list[str]) -> Any:
    """Read a scene table into the settings dataclass ``cls`` (SI values, defaults filled).

    Parameters
    ----------
    cls
        A dataclass whose fields are made with :func:`setting`, :func:`table`, :func:`derived`
        or :func:`custom`.
    raw
        The table read from TOML (a dict; anything else is a problem).
    where
        Dotted name of the table, for the messages (``""`` at the top level, where keys
        starting with ``_`` such as ``_source`` are ignored).
    problems
        Every problem found is appended here (nothing is raised), each naming its key.

    Returns
    -------
    cls
        The settings; a key with a problem keeps its default (None when required), so that the
        reading goes on and every problem is reported. Custom keys hold their raw value.
    """
    prefix = f"{where}." if where else ""
    raw = _known_keys_of(raw, _file_keys(cls), where, problems)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        meta = f.metadata
        name = f"{prefix}{f.name}"
        if "table" in meta:
            values[f.name] = read_settings(meta["table"], raw.get(f.name), name, problems)
        elif meta.get("custom"):
            if f.name in raw:
                values[f.name] = raw[f.name]
        elif "key" in meta:
            key = meta["key"]
            if f.name not in raw:
                if key.default is REQUIRED:
                    problems.append(f"{name}: missing (required)")
                continue
            try:
                values[f.name] = _convert(raw[f.name], key, name)
            except InputError as err:
                problems.append(str(err))
    return cls(**values)


def settings_dict(settings: Any, hashed_only: bool = False) -> Any:
    """The settings as plain JSON-ready values (``scene.json``); ``hashed_only``: without the
    fields made with ``hashed=False`` (what :func:`scene_hash` hashes)."""
    if dataclasses.is_dataclass(settings) and not isinstance(settings, type):
        return {f.name: settings_dict(getattr(settings, f.name), hashed_only)
                for f in dataclasses.fields(settings) if f.metadata.get("hashed", True) or not hashed_only}
    if isinstance(settings, Mapping):
        return {str(k): settings_dict(v, hashed_only) for k, v in settings.items()}
    if isinstance(settings, (list, tuple)):
        return [settings_dict(v, hashed_only) for v in settings]
    return settings


# --------------------------------------------------------------------------------------------
# dispatch, hash, output folder
# --------------------------------------------------------------------------------------------
def scene_module(scene: Mapping[str, Any]):
    """The module that checks and runs a scene of this ``type`` (:data:`SCENE_TYPES`)."""
    kind = scene.get("type")
    where = f"scene {scene[SOURCE_KEY]}: " if scene.get(SOURCE_KEY) else ""
    if kind is None:
        raise InputError(f"{where}scene has no 'type' (one of {', '.join(SCENE_TYPES)})")
    if not isinstance(kind, str) or kind not in SCENE_TYPES:
        raise InputError(f"{where}type = {kind!r}: unknown scene type{suggest(str(kind), list(SCENE_TYPES))}; "
                         f"use one of {', '.join(SCENE_TYPES)}")
    return importlib.import_module(SCENE_TYPES[kind])


def raise_problems(problems: Sequence[str], scene: Mapping[str, Any]) -> None:
    """One InputError listing every problem (nothing when there is none)."""
    if problems:
        src = scene.get(SOURCE_KEY)
        head = f"{len(problems)} problem(s) in the scene" + (f" {src}" if src else "")
        raise InputError(head + ":\n  " + "\n  ".join(problems))


def resolve_scene(scene: Mapping[str, Any]) -> Any:
    """The scene read by its type's ``read_scene`` into its typed settings.

    Raises
    ------
    InputError
        One error listing every problem of the scene (unknown type, unknown keys with a
        suggestion, units, ranges, missing files, keys that contradict each other).
    """
    settings, problems = scene_module(scene).read_scene(scene)
    raise_problems(problems, scene)
    return settings


def check_scene(scene: Mapping[str, Any]) -> None:
    """Validate a scene (:func:`resolve_scene`); raise one InputError listing every problem."""
    resolve_scene(scene)


def _canonical(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _canonical(x) for k, x in v.items() if not str(k).startswith("_")}
    if isinstance(v, (list, tuple)):
        return [_canonical(x) for x in v]
    if isinstance(v, float):
        return float(f"{v:.12g}")  # "20um" and "0.02mm" differ in the last bit of their SI value
    return v


def scene_hash(settings: Any) -> str:
    """sha256 (hex) of a resolved scene: canonical JSON (sorted keys, SI floats to 12 digits) of
    its typed settings without the fields made with ``hashed=False`` (or of a plain mapping)."""
    text = json.dumps(_canonical(settings_dict(settings, hashed_only=True)), sort_keys=True, separators=(",", ":"),
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def open_run_folder(settings: Any, out_dir: str | Path, comm, resume: bool = False) -> tuple[Path, str, Path]:
    """The run folder of a scene type's ``run_scene`` (collective): rank 0 prepares it
    (:func:`prepare_output_dir`), refuses ``resume`` without a ``checkpoint.h5`` and, for a new
    run, writes ``scene.json`` (the resolved settings and their hash); an InputError on rank 0
    is raised on every rank. Returns ``(folder, scene hash, checkpoint path)``."""
    out = Path(out_dir)
    h = scene_hash(settings)
    ckpt = out / "checkpoint.h5"
    def prepare() -> None:
        prepare_output_dir(out, resume=resume)
        if resume and not ckpt.exists():
            raise InputError(f"--resume: {out} holds no checkpoint.h5 to continue from")
        if not resume:
            (out / "scene.json").write_text(json.dumps(dict(settings_dict(settings), scene_hash=h), indent=1,
                                                       default=str))

    on_rank0(comm, prepare)
    return out, h, ckpt


def prepare_output_dir(out_dir: str | Path, resume: bool = False, overwrite: bool = False,
                       outputs: Sequence[str] = ()) -> Path:
    """Create ``out_dir``, refusing to clobber a previous run.

    A folder holding ``summary.json`` or ``checkpoint.h5`` (:data:`RUN_MARKERS`) is a previous
    run: without ``resume`` or ``overwrite`` that is an InputError. With ``overwrite`` the run
    markers and the files named in ``outputs`` (relative names or glob patterns) are deleted
    first, nothing else; with ``resume`` the folder is kept as it is.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    found = [m for m in RUN_MARKERS if (out / m).exists()]
    if found and resume and overwrite:
        raise InputError("give --resume or --overwrite, not both")
    if found and not (resume or overwrite):
        raise InputError(f"{out} holds a previous run ({', '.join(found)}): give --resume to continue it or "
                         "--overwrite to replace it, or choose another --out")
    if overwrite:
        for pattern in tuple(RUN_MARKERS) + tuple(outputs):
            for p in out.glob(pattern):
                if p.is_file():
                    p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    return out
