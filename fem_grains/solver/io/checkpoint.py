"""Checkpoint files of the explicit solver: HDF5, written atomically by rank 0.

Layout (see docs/checkpoint.md)::

    /                 attributes: format, version, n_ranks, n_cells, n_nodes, mesh_hash, step,
                      t, dt, ... (the header; dicts and lists as JSON strings, named in
                      ``json_keys``)
    /history/NNN      one dataset per history column, its name in the attribute ``name``
    /rank_R/...       what rank R holds: u, v, f, mass (local dofs, owned then ghosts), material
                      states, interaction states (``interactions/NNN``, attribute ``name``)

Per-rank data are gathered to rank 0 with mpi4py and written there (no parallel HDF5), so a
checkpoint can only be resumed on the same number of ranks with the same partition; the mesh is
identified by its global cell and node counts and a hash of its input node coordinates
(independent of the partition).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.model import DiscreteModel

__all__ = ["FORMAT", "VERSION", "mesh_fingerprint", "partition_hash", "write_checkpoint", "read_checkpoint",
           "compare_header", "check_array"]

FORMAT = "fem-grains checkpoint"
VERSION = 1


def mesh_fingerprint(model: DiscreteModel) -> dict[str, Any]:
    """Global cell and node counts and the SHA-256 of the mesh's input node coordinates in input
    order (``geometry.input_global_indices``; exact, unlike the P1 dof coordinates, which carry
    partition-dependent round-off): identical on every rank and for any number of ranks
    (collective)."""
    geo = model.mbm.mesh.geometry
    n_own = geo.index_map().size_local
    parts = model.comm.gather((geo.input_global_indices[:n_own], geo.x[:n_own]), root=0)
    digest = None
    if model.comm.rank == 0:
        idx = np.concatenate([p[0] for p in parts])
        x = np.concatenate([p[1] for p in parts])[np.argsort(idx, kind="stable")]
        digest = hashlib.sha256(np.ascontiguousarray(x, dtype=np.float64).tobytes()).hexdigest()
    return {"n_cells": model.n_global_cells(), "n_nodes": int(geo.index_map().size_global),
            "mesh_hash": model.comm.bcast(digest, root=0)}


def partition_hash(model: DiscreteModel) -> str:
    """SHA-256 of this rank's local coordinates and cells (same mesh, same partition: same hash)."""
    h = hashlib.sha256(np.ascontiguousarray(model.x0).tobytes())
    h.update(np.ascontiguousarray(model.cells).tobytes())
    return h.hexdigest()


def _read_tree(group: h5py.Group) -> dict[str, Any]:
    out = {}
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            out[key] = _read_tree(item)
            if "name" in item.attrs:
                out[key]["__name__"] = _decode(item.attrs["name"])
        else:
            val = item[()]
            out[key] = _decode(val.item() if isinstance(val, np.ndarray) and val.shape == () else val)
    return out


def _decode(val: Any) -> Any:
    if isinstance(val, bytes):
        return val.decode()
    return val.item() if isinstance(val, np.generic) else val


def write_checkpoint(
    path: str | Path,
    comm: MPI.Comm,
    header: Mapping[str, Any],
    history: Mapping[str, list[float]],
    rank_state: Mapping[str, Any],
) -> Path:
    """Write a checkpoint (collective): gather ``rank_state`` to rank 0, write ``PATH.tmp`` there,
    then rename it onto ``path`` (a reader sees the old file or the new one, never half of one).

    Parameters
    ----------
    header
        Global values (numbers, strings; dicts and lists are stored as JSON); ``n_ranks`` is added.
    history
        Column name -> recorded values.
    rank_state
        This rank's nested dict of arrays and numbers; a sub-dict with a ``"__name__"`` entry is
        stored as a group with that ``name`` attribute.

    Raises
    ------
    InputError
        On every rank, when rank 0 cannot write the file (missing permission, full disk, a
        value h5py cannot store).
    """
    path = Path(path)
    parts = comm.gather(rank_state, root=0)
    err = None
    if comm.rank == 0:
        tmp = path.with_name(path.name + ".tmp")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with h5py.File(tmp, "w") as h:
                head = dict(header, format=FORMAT, version=VERSION, n_ranks=comm.size)
                json_keys = [k for k, v in head.items() if isinstance(v, (dict, list, tuple))]
                for k, v in head.items():
                    h.attrs[k] = json.dumps(v) if k in json_keys else ("" if v is None else v)
                h.attrs["json_keys"] = json.dumps(json_keys)
                h.attrs["none_keys"] = json.dumps([k for k, v in head.items() if v is None])
                g = h.create_group("history")
                for i, (name, values) in enumerate(history.items()):
                    d = g.create_dataset(f"{i:03d}", data=np.asarray(values, dtype=np.float64))
                    d.attrs["name"] = name
                for r, part in enumerate(parts):
                    _write_named_tree(h.create_group(f"rank_{r}"), part)
            os.replace(tmp, path)
        except (OSError, TypeError, ValueError) as e:  # reported on every rank, not a hang
            if tmp.is_file():
                tmp.unlink()
            err = f"cannot write checkpoint {path}: {type(e).__name__}: {e}"
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    return path


def _write_named_tree(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    for key, val in tree.items():
        if isinstance(val, Mapping):
            sub = group.create_group(key)
            if "__name__" in val:
                sub.attrs["name"] = val["__name__"]
            _write_named_tree(sub, {k: v for k, v in val.items() if k != "__name__"})
        else:
            group.create_dataset(key, data=val)


def read_checkpoint(path: str | Path, comm: MPI.Comm) -> tuple[dict[str, Any], dict[str, list[float]], dict | None]:
    """Read a checkpoint (collective): rank 0 reads, broadcasts the header and history and
    scatters the per-rank states.

    Returns
    -------
    header, history, rank_state
        ``rank_state`` is this rank's tree, or None when the file was written on another number
        of ranks (compare the header with :func:`compare_header` first).

    Raises
    ------
    InputError
        On every rank: the file is missing, truncated, corrupt or not a fem-grains checkpoint.
    """
    path = Path(path)
    err, header, history, parts = None, None, None, None
    if comm.rank == 0:
        try:
            header, history, parts = _read_file(path, comm.size)
        except InputError as e:
            err = str(e)
        except (OSError, KeyError, ValueError, TypeError, json.JSONDecodeError) as e:
            err = (f"cannot read checkpoint {path}: the file is truncated, corrupt or not a fem-grains "
                   f"checkpoint ({type(e).__name__}: {e})")
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    header, history = comm.bcast((header, history), root=0)
    if header["n_ranks"] != comm.size:
        return header, history, None
    return header, history, comm.scatter(parts, root=0)


def _read_file(path: Path, n_ranks: int) -> tuple[dict, dict, list | None]:
    if not path.is_file():
        raise InputError(f"checkpoint {path} does not exist")
    with h5py.File(path, "r") as h:
        if _decode(h.attrs.get("format", b"")) != FORMAT:
            raise InputError(f"{path} is not a fem-grains checkpoint (no '{FORMAT}' format attribute)")
        version = _decode(h.attrs["version"])
        if version != VERSION:
            raise InputError(f"checkpoint {path} has format version {version}, this fem-grains reads {VERSION}")
        json_keys = json.loads(_decode(h.attrs["json_keys"]))
        none_keys = json.loads(_decode(h.attrs["none_keys"]))
        header = {}
        for k, v in h.attrs.items():
            if k in ("json_keys", "none_keys"):
                continue
            v = _decode(v)
            header[k] = None if k in none_keys else (json.loads(v) if k in json_keys else v)
        g = h["history"]
        history = {_decode(g[k].attrs["name"]): g[k][()].tolist() for k in sorted(g)}
        # another rank count: the caller reports it, the per-rank data are of no use
        parts = [_read_tree(h[f"rank_{r}"]) for r in range(n_ranks)] if header["n_ranks"] == n_ranks else None
    return header, history, parts


def compare_header(header: Mapping[str, Any], expected: Mapping[str, Any], path: str | Path) -> None:
    """Raise an InputError naming every difference between a checkpoint and this run.

    ``expected`` holds this run's ``n_cells``, ``n_nodes``, ``mesh_hash``, ``n_ranks``, and the
    scene items (``interactions``, ``symmetry``, ``settings``, ``meta``; ``meta`` None: not
    compared).
    """
    problems = []
    mesh = [f"{k}: {header.get(k)} in the file, {expected[k]} in this run"
            for k in ("n_cells", "n_nodes") if header.get(k) != expected[k]]
    if header.get("mesh_hash") != expected["mesh_hash"]:
        mesh.append("node coordinates differ")
    if mesh:
        problems.append(f"checkpoint is from a different mesh ({'; '.join(mesh)})")
    if header.get("n_ranks") != expected["n_ranks"]:
        problems.append(f"checkpoint was written on {header.get('n_ranks')} ranks, this run has {expected['n_ranks']}"
                        " (resume on the same number of ranks)")
    scene = []
    for key in ("interactions", "symmetry"):
        if header.get(key) != expected[key]:
            scene.append(f"{key}: {header.get(key)} in the file, {expected[key]} in this run")
    for group in ("settings", "meta"):
        if group == "meta" and expected["meta"] is None:
            continue
        have, want = header.get(group) or {}, expected[group] or {}
        for k in sorted(set(have) | set(want)):
            if have.get(k) != want.get(k):
                scene.append(f"{k}: {have.get(k)!r} in the file, {want.get(k)!r} in this run")
    if scene:
        problems.append(f"checkpoint is from a different scene ({'; '.join(scene)})")
    if problems:
        raise InputError(f"cannot resume from {path}: " + "; ".join(problems))


def check_array(name: str, got: npt.ArrayLike, like: npt.NDArray) -> npt.NDArray:
    """``got`` as a fresh array of ``like``'s dtype, or an InputError when the shapes differ."""
    arr = np.asarray(got)
    if arr.shape != like.shape:
        raise InputError(f"checkpoint array {name!r} has shape {arr.shape}, this run has {like.shape}")
    return arr.astype(like.dtype, copy=True)
