"""Peak resident memory per rank against the number of cells, phase by phase (issue 19 item 4).

Measured quantity: the peak resident set (VmHWM of ``/proc/self/status``) of every rank in each
phase of building and starting a run, the high-water mark reset at the start of each phase
(``echo 5 > /proc/self/clear_refs``), so that a phase's figure is its own peak, not the
process's. Phases, in order:

* ``imports``: Python, numpy, dolfinx, PETSc, numba loaded (the fixed cost of a rank);
* ``mesh_arrays``: the assembly's node, cell and body arrays (the oedometer benchmark's
  assembly: translated copies of ``meshes/cluster10.msh``, 813 tetrahedra per grain; gmsh reads
  the block once);
* ``create_mesh``: ``dolfinx.mesh.create_mesh`` (partition, distribution, topology);
* ``cell_tags``, ``surface_tags``: the body id of every cell and the exterior facets;
* ``function_space``, ``model_arrays``: the vector P1 space, reference gradients, lumped mass;
* ``solver_init`` (with ``walls``, ``contact_surfaces``: the interactions' ``attach``),
  ``stable_step`` (``prepare``: power iteration and contact mass scaling) and ``first_steps``.

Two paths build the same mesh (``--path``):

* ``root``: every array on rank 0, handed to :func:`fem_grains.meshing.assembly.from_arrays`
  (the only path before this benchmark; dolfinx partitions and distributes from rank 0);
* ``distributed``: each rank builds the grains it owns
  (:func:`fem_grains.meshing.assembly.from_local_bodies`), so no rank ever holds the whole
  mesh.

A third path, ``before``, runs the ``root`` worker on the package as it was at
``--before-commit`` (exported with ``git archive``; default 6e680f0, main before the int32
contact arrays and the removed copies), in the same run, for the side-by-side figures.

Beside the resident set, each phase records the C heap's live bytes at its end
(``end_heap_in_use_bytes``, glibc ``mallinfo2``), and each rank an inventory of the numpy
arrays reachable from the solver by structure (``array_bytes_per_owned_cell``:
:func:`array_inventory`), dolfinx's topology and geometry arrays among them.

The quantity the issue targets is bytes per cell per rank: the peak RSS of a rank over all
phases divided by the cells it owns (``peak_bytes_per_owned_cell``); beside it the same less
the rank's fixed import cost (``above_imports_bytes_per_owned_cell``).

Usage::

    python benchmarks/memory.py [--cells 1e5 3e5 1e6] [--ranks 2] [--paths root distributed]
                                [--steps 3] [--out benchmarks/results/memory.json]
    mpirun -n 2 python benchmarks/memory.py --worker --cells 1e5 --path root

The first form runs one worker per (cells, path) under ``mpirun -n RANKS`` (the launcher next to
the Python executable), one after the other, and writes the JSON and ``memory.png`` beside it.
Memory is not disturbed by other jobs on the machine; wall times are, and are reported with the
load average. Two switches of the worker's environment, for profiling: ``FEM_GRAINS_MEMORY_DETAIL=1``
meters the pieces of the contact set-up (phases ``c_*``), ``FEM_GRAINS_MEMORY_TRIM=1`` calls glibc's
``malloc_trim(0)`` at the end of every phase, so that a phase's end figure is the live set rather
than what the allocator kept.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
GRAINS_PER_BLOCK = 10
CELLS_PER_BLOCK = 8130  # meshes/cluster10.msh


# ============================================================================ metering
def _status_kib(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{key} not in /proc/self/status")


def _heap_in_use() -> int | None:
    """Bytes the C heap holds for live allocations (glibc ``mallinfo2().uordblks`` + mmapped
    blocks), None where glibc is absent: the live set of numpy, PETSc and dolfinx arrays, which
    the resident set exceeds by what the allocator keeps after frees."""
    import ctypes

    class _Info(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in
                    "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost".split()]

    try:
        fn = ctypes.CDLL("libc.so.6").mallinfo2
    except (OSError, AttributeError):
        return None
    fn.restype = _Info
    m = fn()
    return int(m.uordblks + m.hblkhd)


def _reset_peak() -> None:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


class PhaseMeter:
    """Peak and final RSS (bytes) of named phases; nested phases count in their parent's peak."""

    def __init__(self):
        self.phases: dict[str, dict] = {}
        self._stack: list[list] = []  # [name, running peak, t0]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def phase(self, name: str):
        meter = self

        class _Ctx:
            def __enter__(self):
                if meter._stack:
                    meter._stack[-1][1] = max(meter._stack[-1][1], _status_kib("VmHWM"))
                _reset_peak()
                meter._stack.append([name, 0, time.perf_counter()])

            def __exit__(self, *exc):
                nm, peak, t0 = meter._stack.pop()
                peak = max(peak, _status_kib("VmHWM"))
                if os.environ.get("FEM_GRAINS_MEMORY_TRIM"):  # glibc: hand freed pages back (live set)
                    import ctypes
                    ctypes.CDLL("libc.so.6").malloc_trim(0)
                rec = meter.phases.setdefault(nm, {"peak_bytes": 0, "end_bytes": 0, "wall_s": 0.0})
                rec["peak_bytes"] = max(rec["peak_bytes"], 1024 * peak)
                rec["end_bytes"] = 1024 * _status_kib("VmRSS")
                rec["end_heap_in_use_bytes"] = _heap_in_use()
                rec["wall_s"] += time.perf_counter() - t0
                if meter._stack:
                    meter._stack[-1][1] = max(meter._stack[-1][1], peak)
                _reset_peak()
                return False

        return _Ctx()

    def wrap(self, owner, attr: str, name: str) -> None:
        """Meter every call of ``owner.attr`` as phase ``name``."""
        fn = getattr(owner, attr)

        def metered(*args, **kwargs):
            with self.phase(name):
                return fn(*args, **kwargs)

        setattr(owner, attr, metered)


# ============================================================================ worker
def array_inventory(solver) -> dict[str, int]:
    """Bytes of the numpy arrays reachable from ``solver`` (attributes, lists, dicts; each
    buffer once), by structure: ``model`` (gradients, volumes, coordinates, mass, maps),
    ``material_state`` (the cell groups: J2 state, indices), ``contact`` (BodyContact: surface
    rows, triangles, halo, candidate lists), ``walls`` (the other interactions), ``solver`` (the
    rest: vectors, inverse mass); a suffix ``(dolfinx)`` marks views of memory dolfinx holds
    (vectors, the dofmap), and ``topology``/``geometry`` are dolfinx's own mesh arrays."""
    import numpy as np

    from fem_grains.solver.contact import BodyContact

    seen: set[int] = set()
    out: dict[str, int] = {}

    def owner(a):
        while isinstance(a.base, np.ndarray):
            a = a.base
        return a

    def add(group, a):
        o = owner(a)
        if id(o) in seen:
            return
        seen.add(id(o))
        key = group if o.base is None else f"{group} (dolfinx)"
        out[key] = out.get(key, 0) + int(o.nbytes)

    def walk(obj, group, depth):
        if isinstance(obj, np.ndarray):
            add(group, obj)
            return
        if depth > 6 or isinstance(obj, (str, bytes, int, float, bool, type(None), type)) or id(obj) in seen:
            return
        seen.add(id(obj))
        if isinstance(obj, dict):
            items = list(obj.values())
        elif isinstance(obj, (list, tuple)):
            items = list(obj)
        else:
            items = list(getattr(obj, "__dict__", {}).values())
            if type(obj).__module__.startswith("dolfinx") and hasattr(obj, "array"):
                try:
                    items.append(obj.array)
                except Exception:  # noqa: BLE001 - a dolfinx object without a usable array
                    pass
        for v in items:
            walk(v, group, depth + 1)

    model = solver.model
    topo = model.mbm.mesh.topology
    for d0 in range(4):  # dolfinx's connectivities that exist
        for d1 in range(4):
            try:
                c = topo.connectivity(d0, d1)
            except RuntimeError:
                c = None
            if c is not None:
                out["topology"] = out.get("topology", 0) + int(c.array.nbytes + c.offsets.nbytes)
    geo = model.mbm.mesh.geometry
    out["geometry"] = int(geo.x.nbytes + geo.dofmaps[0].nbytes)
    seen.update(id(owner(a)) for a in (geo.x,))
    walk(model, "model", 0)
    walk(solver._groups, "material_state", 0)
    for p in solver.interactions:
        walk(p, "contact" if isinstance(p, BodyContact) else "walls", 0)
    walk(solver, "solver", 0)
    return out


def local_assembly_arrays(comm, n_grains: int):
    """This rank's share of the oedometer benchmark's assembly (``oedometer.assembly_arrays``):
    the copies of the 10-grain block in contiguous blocks of slots, body ids as there."""
    import numpy as np

    import oedometer as oed
    from fem_grains.meshing.primitives import translate_copies

    x, cells, body = oed.block_arrays()
    blocks = n_grains // GRAINS_PER_BLOCK
    lo, hi = x.min(axis=0), x.max(axis=0)
    pitch = (hi - lo) * (1.0 + oed.GAP_FRACTION)
    nx, ny, nz = oed.grid_shape(blocks)
    slots = np.array([(i, j, k) for k in range(nz) for j in range(ny) for i in range(nx)])[:blocks]
    mine = np.array_split(np.arange(blocks), comm.size)[comm.rank]
    xa, ca, copy = translate_copies(x - lo, cells, slots[mine] * pitch)
    ids = mine[copy - 1] * GRAINS_PER_BLOCK + np.tile(body, len(mine))
    return xa, ca, ids.astype(np.int32)


def n_blocks(cells: float) -> int:
    return max(1, round(cells / CELLS_PER_BLOCK))


def worker(cells: float, path: str, steps: int) -> dict:
    meter = PhaseMeter()
    t_start = time.perf_counter()
    with meter.phase("imports"):
        import fem_grains  # noqa: F401  (MPI before dolfinx)
        import dolfinx
        import dolfinx.fem
        import numpy as np
        from mpi4py import MPI

        sys.path.insert(0, str(HERE))
        import oedometer as oed
        from fem_grains.meshing import assembly
        from fem_grains.solver import build_model
        from fem_grains.solver.boundaries import RigidPlane
        from fem_grains.solver.contact import BodyContact
        from fem_grains.solver.materials import J2Plastic
        from fem_grains.solver.time import ExplicitSolver, Settings
        import fem_grains.solver.model as model_mod

    comm = MPI.COMM_WORLD
    n_grains = GRAINS_PER_BLOCK * n_blocks(cells)
    meter.wrap(dolfinx.mesh, "create_mesh", "create_mesh")
    meter.wrap(assembly, "_surface_tags", "surface_tags")
    meter.wrap(model_mod.dolfinx.fem, "functionspace", "function_space")
    meter.wrap(RigidPlane, "attach", "walls")
    meter.wrap(BodyContact, "attach", "contact_surfaces")
    if os.environ.get("FEM_GRAINS_MEMORY_DETAIL"):  # the pieces of the contact set-up
        import fem_grains.solver.contact.body_contact as bcm
        from fem_grains.solver.contact import halo, node_to_surface

        meter.wrap(bcm, "oriented_surface_triangles", "c_oriented_triangles")
        meter.wrap(bcm, "SurfaceHalo", "c_halo_init")
        meter.wrap(BodyContact, "_rebuild", "c_rebuild")
        meter.wrap(bcm, "SurfaceContact", "c_surface_contact")
        meter.wrap(bcm, "penalty_stiffness", "c_penalty")
        meter.wrap(halo.SurfaceHalo, "_exchange_triangles", "c_exchange")
        meter.wrap(node_to_surface.SurfaceContact, "check_initial_penetration", "c_check_penetration")
        meter.wrap(model_mod.DiscreteModel, "surface_triangles", "c_surface_triangles")

    comm.barrier()
    t0 = time.perf_counter()
    if path == "root":
        with meter.phase("mesh_arrays"):
            arrays = oed.assembly_arrays(n_grains) if comm.rank == 0 else (None, None, None)
        with meter.phase("from_arrays"):
            mbm = assembly.from_arrays(comm, *arrays)
        del arrays
    elif path == "distributed":
        with meter.phase("mesh_arrays"):
            arrays = local_assembly_arrays(comm, n_grains)
        with meter.phase("from_local_bodies"):
            mbm = assembly.from_local_bodies(comm, *arrays)
        del arrays
    else:
        raise SystemExit(f"unknown path {path!r}")
    with meter.phase("build_model"):
        mat = J2Plastic(oed.MATERIAL["E"], oed.MATERIAL["nu"], oed.MATERIAL["rho"], oed.HARDENING, name="grain")
        model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
    with meter.phase("solver_init"):
        walls, travel, reach = oed.box_walls(model, 1.66e-4)
        # the power iteration's count does not change its memory: a few suffice here
        solver = ExplicitSolver(model, walls + [BodyContact("contact", mu=oed.MU)], travel=travel,
                                settings=Settings(power_iterations=20))
    with meter.phase("stable_step"):
        solver.prepare()
    setup_s = time.perf_counter() - t0
    with meter.phase("first_steps"):
        solver.run(solver.t + steps * solver.dt, n_records=1, progress=False)
    comm.barrier()

    # results that must not depend on the path or the rank count
    n_cells = model.n_global_cells()
    u = solver.u.array[: 3 * model.n_owned]
    gid = model.V.dofmap.index_map.local_to_global(np.arange(model.n_owned, dtype=np.int32))
    check = {
        "cells": n_cells,
        "nodes": int(model.V.dofmap.index_map.size_global),
        "dt": solver.dt,
        "mass_total": comm.allreduce(float(solver.mass[: 3 * model.n_owned].sum())) / 3.0,
        "volume": comm.allreduce(float(model.vol.sum())),
        "u_norm": float(np.sqrt(comm.allreduce(float(u @ u)))),
        "x_dot_u": comm.allreduce(float(model.x0[: 3 * model.n_owned] @ u)),
        "surface_nodes": comm.allreduce(len(next(p for p in solver.interactions
                                                 if isinstance(p, BodyContact)).nodes)),
    }
    del gid
    owned = len(model.cells)
    inventory = array_inventory(solver)
    phases = meter.phases
    peak = max(p["peak_bytes"] for p in phases.values())
    base = phases["imports"]["end_bytes"]
    rank = {
        "owned_cells": owned,
        "phases": phases,
        "peak_bytes": peak,
        "imports_bytes": base,
        "dominant_phase": max((k for k in phases if k not in ("imports",)), key=lambda k: phases[k]["peak_bytes"]),
        "peak_bytes_per_owned_cell": peak / owned,
        "above_imports_bytes_per_owned_cell": (peak - base) / owned,
        "array_bytes_per_owned_cell": {k: v / owned for k, v in sorted(inventory.items(), key=lambda kv: -kv[1])},
    }
    ranks = comm.gather(rank, root=0)
    wall = comm.allreduce(time.perf_counter() - t_start, op=MPI.MAX)
    setup_s = comm.allreduce(setup_s, op=MPI.MAX)
    if comm.rank:
        return {}
    return {"path": path, "ranks": comm.size, "target_cells": cells, "grains": n_grains, "steps": steps,
            "check": check, "per_rank": ranks, "setup_s": setup_s, "wall_s": wall,
            "max_peak_bytes_per_owned_cell": max(r["peak_bytes_per_owned_cell"] for r in ranks),
            "max_peak_bytes": max(r["peak_bytes"] for r in ranks)}


# ============================================================================ driver
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--worker", action="store_true", help="run one measurement (under mpirun)")
    p.add_argument("--cells", type=float, nargs="+", default=[1e5, 3e5, 1e6])
    p.add_argument("--path", default="distributed")
    p.add_argument("--paths", nargs="+", default=["before", "root", "distributed"], choices=list(PATH_LABELS))
    p.add_argument("--before-commit", default="6e680f0", help="commit of the 'before' path (git archive)")
    p.add_argument("--warmup", action=argparse.BooleanOptionalAction, default=True,
                   help="one small discarded run per source tree first (numba compilation)")
    p.add_argument("--ranks", type=int, default=2)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--out", type=Path, default=RESULTS / "memory.json")
    p.add_argument("--record", type=Path, default=None, help="(worker) write the record here")
    p.add_argument("--replot", action="store_true", help="recompute the summary and chart of --out")
    a = p.parse_args(argv)
    if a.replot:
        write(json.loads(a.out.read_text()), a.out)
        return 0
    if a.worker:
        rec = worker(a.cells[0], a.path, a.steps)
        if rec:
            text = json.dumps(rec, indent=1)
            if a.record:
                a.record.write_text(text)
            else:
                print(text)
        return 0
    return drive(a)


PATH_LABELS = {"before": "before ({commit}): its package, root arrays",
               "root": "root arrays, scattered before create_mesh",
               "distributed": "each rank builds its own grains"}


def _before_tree(commit: str) -> Path:
    """The package as it was at ``commit``, exported (``git archive``) to a temporary folder."""
    import tempfile

    out = Path(tempfile.mkdtemp(prefix="memory-before-"))
    archive = subprocess.run(["git", "-C", str(HERE.parent), "archive", commit, "fem_grains"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out


def _run_worker(ranks: int, cells: float, path: str, steps: int, tree: Path) -> dict:
    import tempfile

    mpirun = Path(sys.executable).parent / "mpirun"
    with tempfile.NamedTemporaryFile(suffix=".json") as rec:
        cmd = ([str(mpirun), "-n", str(ranks)] if ranks > 1 else []) + [
            sys.executable, str(Path(__file__).resolve()), "--worker", "--cells", str(cells),
            "--path", "root" if path == "before" else path, "--steps", str(steps), "--record", rec.name]
        env = dict(os.environ, PYTHONPATH=str(tree))
        print(f"memory: {path} {cells:.0e} cells on {ranks} rank(s) ...", file=sys.stderr, flush=True)
        subprocess.run(cmd, check=True, env=env)
        out = json.loads(Path(rec.name).read_text())
    out["path"] = path
    return out


def drive(a) -> int:
    load0 = os.getloadavg()
    trees = {p: HERE.parent for p in a.paths}
    if "before" in a.paths:
        trees["before"] = _before_tree(a.before_commit)
    if a.warmup:  # numba's cache is per source file: compile each tree's kernels outside the figures
        for p in dict.fromkeys(trees[q] for q in a.paths):
            _run_worker(a.ranks, CELLS_PER_BLOCK, next(q for q in a.paths if trees[q] == p), 1, p)
    runs = [_run_worker(a.ranks, c, p, a.steps, trees[p]) for c in a.cells for p in a.paths]
    doc = {
        "benchmark": "memory",
        "description": ("peak resident memory (VmHWM) of every rank, per phase of building and starting the "
                        "oedometer benchmark's assembly (copies of meshes/cluster10.msh, J2 grains, contact, "
                        "rigid box), against the number of cells; issue 19 item 4 target: <= 1 kB per cell per "
                        "rank at 1e6 cells on 2 ranks (peak_bytes_per_owned_cell)"),
        "updated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"node": platform.node(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "cpu_count": os.cpu_count(),
                    "load_average_start": load0, "load_average_end": os.getloadavg()},
        "before_commit": a.before_commit if "before" in a.paths else None,
        "paths": {p: PATH_LABELS[p].format(commit=a.before_commit) for p in a.paths},
        "ranks": a.ranks,
        "steps": a.steps,
        "target_bytes_per_owned_cell": 1000.0,
        "runs": runs,
    }
    write(doc, a.out)
    return 0


TOP_PHASES = ["imports", "mesh_arrays", "from_arrays", "from_local_bodies", "build_model", "solver_init",
              "stable_step", "first_steps"]


def summarise(doc: dict) -> list[dict]:
    """One row per run: the largest rank's peak, per owned cell and above the imports, and per
    rank the phase that raised the resident set most (its peak less the previous phase's end:
    the phases run in order and the set only grows, so the last phase always holds the peak)."""
    rows = []
    for r in doc["runs"]:
        growth = []
        for q in r["per_rank"]:
            ph = q["phases"]
            top = [n for n in TOP_PHASES if n in ph]
            g = {n: ph[n]["peak_bytes"] - ph[m]["end_bytes"] for m, n in zip(top, top[1:])}
            growth.append(g)
        rows.append({"path": r["path"], "cells": r["check"]["cells"], "max_peak_bytes": r["max_peak_bytes"],
                     "max_peak_bytes_per_owned_cell": r["max_peak_bytes_per_owned_cell"],
                     "max_above_imports_bytes_per_owned_cell": max(q["above_imports_bytes_per_owned_cell"]
                                                                   for q in r["per_rank"]),
                     "phase_growth_bytes_per_rank": growth,
                     "largest_growth_phase_per_rank": [max(g, key=g.get) for g in growth],
                     "setup_s": r["setup_s"]})
    return rows


def write(doc: dict, out: Path) -> None:
    doc["summary"] = summarise(doc)
    doc = {k: doc[k] for k in [k for k in doc if k != "runs"] + ["runs"]}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1))
    plot(doc, out.with_suffix(".png"))
    for row in doc["summary"]:
        print(f"{row['path']:12s} {row['cells']:>9d} cells: peak {row['max_peak_bytes'] / 1e6:7.1f} MB/rank, "
              f"{row['max_peak_bytes_per_owned_cell']:7.0f} B per owned cell "
              f"({row['max_above_imports_bytes_per_owned_cell']:5.0f} above the imports), largest growth in "
              f"{row['largest_growth_phase_per_rank']}")


PHASE_ORDER = ["imports", "mesh_arrays", "create_mesh", "surface_tags", "function_space", "build_model", "walls",
               "contact_surfaces", "solver_init", "stable_step", "first_steps"]


def plot(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (ax, bx, cx) = plt.subplots(1, 3, figsize=(19, 5), gridspec_kw={"width_ratios": [1.1, 1.1, 0.8]})
    colours = {"before": "tab:red", "root": "tab:blue", "distributed": "tab:green"}
    ranks = doc["ranks"]
    for p in doc["paths"]:
        rs = sorted((r for r in doc["runs"] if r["path"] == p), key=lambda r: r["check"]["cells"])
        c = np.array([r["check"]["cells"] for r in rs])
        ax.plot(c, [r["max_peak_bytes_per_owned_cell"] for r in rs], "o-", color=colours.get(p), label=doc["paths"][p])
        ax.plot(c, [max(q["above_imports_bytes_per_owned_cell"] for q in r["per_rank"]) for r in rs], "s:",
                color=colours.get(p), label=f"{p}: less the imports (~160 MB per rank)")
    ax.axhline(doc["target_bytes_per_owned_cell"], color="k", ls="--", lw=1, label="target 1 kB per cell per rank")
    ax.set_xscale("log")
    ax.set_xlabel("cells (global)")
    ax.set_ylabel(f"peak RSS of the largest rank / its cells (bytes), {ranks} ranks")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    ax.set_title("peak resident memory per owned cell")
    big = max(r["check"]["cells"] for r in doc["runs"])
    width = 0.8 / len(doc["paths"])
    for k, p in enumerate(doc["paths"]):
        r = next((r for r in doc["runs"] if r["path"] == p and r["check"]["cells"] == big), None)
        if r is None:
            continue
        names = [n for n in PHASE_ORDER if n in r["per_rank"][0]["phases"]]
        peak = [max(q["phases"][n]["peak_bytes"] for q in r["per_rank"] if n in q["phases"]) / 1e6 for n in names]
        bx.bar(np.array([PHASE_ORDER.index(n) for n in names]) + (k - 0.5 * (len(doc["paths"]) - 1)) * width, peak, width,
               color=colours.get(p), label=p)
    bx.set_xticks(np.arange(len(PHASE_ORDER)))
    bx.set_xticklabels(PHASE_ORDER, rotation=40, ha="right", fontsize=8)
    bx.set_ylabel("peak RSS within the phase, largest rank (MB)")
    bx.set_title(f"phase by phase at {big:,} cells on {ranks} ranks")
    bx.legend(fontsize=8)
    # the arrays that stay (array_inventory), by structure, largest rank, largest size
    groups: list[str] = []
    inv = {}
    for p in doc["paths"]:
        r = next((r for r in doc["runs"] if r["path"] == p and r["check"]["cells"] == big), None)
        if r is None or "array_bytes_per_owned_cell" not in r["per_rank"][0]:
            continue
        q = max(r["per_rank"], key=lambda q: q["peak_bytes"])
        inv[p] = q["array_bytes_per_owned_cell"]
        groups += [g for g in inv[p] if g not in groups]
    cmap = plt.get_cmap("tab20")
    for k, p in enumerate(inv):
        bottom = 0.0
        for j, g in enumerate(groups):
            h = inv[p].get(g, 0.0)
            cx.bar(k, h, 0.6, bottom=bottom, color=cmap(j % 20), label=g if k == 0 else None)
            bottom += h
        cx.text(k, bottom, f"{bottom:.0f}", ha="center", va="bottom", fontsize=8)
    cx.set_xticks(range(len(inv)))
    cx.set_xticklabels(list(inv), fontsize=8)
    cx.set_ylabel("live numpy + dolfinx mesh arrays per owned cell (bytes)")
    cx.set_title("what stays: arrays by structure, largest rank")
    if inv:
        cx.set_ylim(0, 1.5 * max(sum(v.values()) for v in inv.values()))
    cx.legend(fontsize=7, loc="upper center", ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
