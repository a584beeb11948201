"""Throughput of the full explicit step (internal force + rigid-platen contact + ghost exchange +
central-difference update, thesis Eqs. 3-2 to 3-4), against a dolfinx-assembly step.

Measured quantity: cell-steps per second = (global number of tetrahedra) x (time steps) / wall s.

Scene: a cube of side 1 mm meshed by ``dolfinx.mesh.create_box`` (6 n^3 tetrahedra, built
partitioned, so the 1e6-cell mesh is cheap on 2 ranks), one linear-elastic body (E = 63 GPa,
nu = 0.22, rho = 2500 kg/m^3, the Hertz sphere's glass), between a fixed rigid platen under its
bottom face and a rigid platen pressing its top face (linear ramp, contact active from the first
step), with a fixed time step (``Settings(dt=...)``; the power iteration is cut to a few products
since its result is not used).

Per (size, ranks) one worker process (so that its peak RSS is its own) measures:

1. ``run``: :meth:`ExplicitSolver.run` end to end (with its energy checks every 10 steps and
   history records), best and total of a few chunks of steps; this is the headline figure.
   ``run_check_cost``: the same in A/B/C form in one process (as is; numpy's OpenBLAS set to one
   thread; energy check only at the end), which isolates the cost of the periodic check.
2. ``breakdown``: :meth:`ExplicitSolver.step` itself in a loop, with ``time.perf_counter``
   wrapped around its parts (forward scatter of u, the force pass, each interaction's
   ``apply``, reverse scatter of f; ``update`` and ``internal_force`` are the remainders, the
   latter including the zeroing of f, so ``zero_f`` is 0); per-part seconds per step of the
   fastest of 3 chunks, slowest rank. On 2 ranks a second, shorter loop puts a barrier before
   each scatter, separating load-imbalance waiting from the communication itself.
3. ``dolfinx``: the same ``step()`` with the internal force from ``dolfinx.fem.assemble_vector``
   of the UFL form ``-inner(sigma(u), eps(v)) dx`` (on the solver's displacement vector;
   coefficients re-packed every step, since u changes; constants packed once) in place of the
   material kernels, and the same contact, scatters and nodal update. Before timing, the two
   internal forces are compared on a random displacement (relative difference recorded).
4. Memory: peak RSS of the process (summed over ranks) per cell, with and without the RSS the
   imports already held, and the bytes of the solver's own arrays per cell.
5. At 1 rank and >= 5e4 cells, a cProfile of ``run`` (top functions by own time).

Usage::

    python benchmarks/throughput.py [--cells 1e3 1e4 1e5 3e5 1e6] [--ranks 1 2] [--timeout 900]

writes ``benchmarks/results/throughput.json`` and ``throughput.png``. The 2-rank points launch
the worker under ``.venv/bin/mpirun -n 2`` (the launcher next to the Python executable). Each
worker is bounded by ``timeout``. Timings taken on a shared machine (other jobs running) are
noisy upwards: the best chunk is reported beside the total, and CPU time / wall time of each
rank shows how much of a core the run actually got.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mpi4py import MPI

    from fem_grains.solver.time import ExplicitSolver
    from fem_grains.solver import DiscreteModel

RESULTS = Path(__file__).resolve().parent / "results"
# The Hertz validation's glass sphere (thesis ch. 4.2).
MATERIAL = dict(E=63e9, nu=0.22, rho=2500.0)
SIDE = 1e-3  # m, cube side
TARGETS = {
    "cell_steps_per_s_per_core_at_1e6": 30e6,
    "speedup_over_dolfinx_assembly": 4.0,
    "speedup_2_ranks_at_1e6": 1.5,
    "ghost_exchange_share_2_ranks_at_1e6": 0.05,
}


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ============================================================================ worker (MPI side)
def _rss_kib(field: str) -> int:
    """Current (``VmRSS``) or peak (``VmHWM``) resident set of this process, KiB (Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def box_model(comm: "MPI.Comm", n_target: float) -> tuple["DiscreteModel", int]:
    """A cube of ~``n_target`` tetrahedra (6 n^3) as one body, built partitioned by dolfinx.

    Parameters
    ----------
    comm
        MPI communicator.
    n_target
        Wanted number of cells (global).

    Returns
    -------
    (DiscreteModel, n) with n the number of hexahedra per side.
    """
    import dolfinx.mesh

    from fem_grains.meshing.assembly import MultiBodyMesh
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver import build_model

    n = max(1, int(round((n_target / 6.0) ** (1.0 / 3.0))))
    mesh = dolfinx.mesh.create_box(comm, [[0.0, 0.0, 0.0], [SIDE, SIDE, SIDE]], [n, n, n],
                                   dolfinx.mesh.CellType.tetrahedron)
    n_loc = mesh.topology.index_map(3).size_local
    cell_tags = dolfinx.mesh.meshtags(mesh, 3, np.arange(n_loc, dtype=np.int32), np.ones(n_loc, np.int32))
    mesh.topology.create_connectivity(2, 3)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology).astype(np.int32)
    facet_tags = dolfinx.mesh.meshtags(mesh, 2, facets, np.ones(len(facets), np.int32))
    mbm = MultiBodyMesh(mesh, cell_tags, facet_tags, np.array([1], np.int32))
    return build_model(mbm, {1: LinearElastic(**MATERIAL)}), n


def _solver(model: "DiscreteModel", n: int, total_steps: int) -> "ExplicitSolver":
    """Explicit solver with a fixed bottom platen and a top platen pressing down."""
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import RigidPlane, linear_ramp

    E, nu, rho = MATERIAL["E"], MATERIAL["nu"], MATERIAL["rho"]
    c = np.sqrt(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)) / rho)  # dilatational wave speed
    dt = 0.1 * (SIDE / n) / c  # well inside the stable step of the Kuhn tetrahedra (Eq. 3-5)
    travel = 1e-3 * SIDE
    duration = total_steps * dt
    platens = [
        RigidPlane("bottom", [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        RigidPlane("top", [0.0, 0.0, SIDE], [0.0, 0.0, -1.0], motion=linear_ramp([0, 0, -1], travel, duration)),
    ]
    settings = Settings(dt=dt, contact_mass_ratio=None, power_iterations=10)
    solver = ExplicitSolver(model, platens, [], settings, travel=travel)  # platens are its interactions
    solver.prepare()
    return solver


def _timed_loop(solver, internal_force, steps: int, barrier: bool, chunks: int = 3) -> dict:
    """``ExplicitSolver.step`` itself with a timer around each part, in ``chunks`` chunks of
    ``steps // chunks`` steps; returns the fastest chunk (slowest rank) and all chunks' step
    times (a shared machine slows chunks at random).

    ``internal_force``: None (the solver's own material kernels) or ``internal_force(u, f)``
    adding -F_int to ``f`` in their place (the dolfinx assembly). The solver's energy checks and
    records are left out (their cost is the difference to ``run``).
    """
    n = max(steps // chunks, 1)
    res = [_timed_chunk(solver, internal_force, n, barrier) for _ in range(chunks)]
    best = min(res, key=lambda r: r["step"])
    best["chunk_step_s"] = [r["step"] for r in res]
    best["chunks"] = chunks
    return best


class _Timers:
    """Timers wrapped around the parts of ``solver.step()`` as instance attributes (the step's
    own code runs unchanged): the ghost scatters (optionally after a barrier, separating
    load-imbalance waiting from the communication), the force pass (``compute_forces``) and every
    interaction's ``apply``."""

    def __init__(self, solver, internal_force, barrier: bool):
        import dolfinx.la

        self.solver, self.parts = solver, dict(compute_forces=0.0, ghost_forward=0.0, contact=0.0,
                                               ghost_reverse=0.0, wait_forward=0.0, wait_reverse=0.0)
        pc, comm = time.perf_counter, solver.comm
        self._wrapped = []

        def wrap(obj, name, key, with_barrier=False):
            inner = getattr(obj, name)

            def timed(*args):
                if barrier and with_barrier:
                    a = pc()
                    comm.Barrier()
                    self.parts["wait_forward"] += pc() - a
                a = pc()
                out = inner(*args)
                self.parts[key] += pc() - a
                return out

            setattr(obj, name, timed)
            self._wrapped.append((obj, name))

        if internal_force is not None:
            def compute_forces(t):  # the material kernels replaced, the interactions' part unchanged
                f = solver.f.array
                f[:] = 0.0
                internal_force(solver.u.array, f)
                solver._interaction_forces(t)
                return 0.0

            solver.compute_forces = compute_forces
            self._wrapped.append((solver, "compute_forces"))
        wrap(solver.u, "scatter_forward", "ghost_forward", with_barrier=True)
        wrap(solver, "compute_forces", "compute_forces")
        for p in solver.interactions:
            wrap(p, "apply", "contact")
        f_vec = solver.f

        def reverse(mode=dolfinx.la.InsertMode.add, _inner=f_vec.scatter_reverse):
            if barrier:
                a = pc()
                comm.Barrier()
                self.parts["wait_reverse"] += pc() - a
            a = pc()
            _inner(mode)
            self.parts["ghost_reverse"] += pc() - a

        f_vec.scatter_reverse = reverse
        self._wrapped.append((f_vec, "scatter_reverse"))

    def remove(self) -> None:
        for obj, name in self._wrapped:
            if name in vars(obj):
                delattr(obj, name)


def _timed_chunk(solver, internal_force, steps: int, barrier: bool) -> dict:
    """One chunk of :func:`_timed_loop`: per-part seconds per step (slowest rank).

    ``internal_force`` = the force pass less the interactions and the reverse scatter (it
    includes zeroing f, so ``zero_f`` is reported as 0); ``update`` = the step less the force
    pass and the forward scatter (prescribed motion, the central-difference update, the clock).
    """
    from mpi4py import MPI

    comm = solver.comm
    timers = _Timers(solver, internal_force, barrier)
    pc = time.perf_counter
    comm.Barrier()
    w0, c0 = pc(), time.process_time()
    try:
        for _ in range(steps):
            solver.step()
    finally:
        timers.remove()
    wall, cpu = pc() - w0, time.process_time() - c0
    t = timers.parts
    # wall = update + wait_forward + ghost_forward + compute_forces; the force pass holds the
    # contact, the reverse scatter and its barrier
    parts = dict(update=wall - t["compute_forces"] - t["ghost_forward"] - t["wait_forward"],
                 ghost_forward=t["ghost_forward"], zero_f=0.0,
                 internal_force=t["compute_forces"] - t["contact"] - t["ghost_reverse"] - t["wait_reverse"],
                 contact=t["contact"], ghost_reverse=t["ghost_reverse"],
                 imbalance_wait=t["wait_forward"] + t["wait_reverse"])
    comm.Barrier()
    out = {k: comm.allreduce(v / steps, op=MPI.MAX) for k, v in parts.items()}
    out["step"] = comm.allreduce(wall / steps, op=MPI.MAX)
    # share of each rank's own step spent in the two scatters (includes waiting for the other rank)
    ghost = (parts["ghost_forward"] + parts["ghost_reverse"]) / wall
    out["ghost_share_per_rank"] = comm.allgather(ghost)
    out["per_rank"] = {k: comm.allgather(v / steps) for k, v in parts.items()}
    out["per_rank"]["step"] = comm.allgather(wall / steps)
    out["imbalance_wait_share_per_rank"] = comm.allgather(parts["imbalance_wait"] / wall)
    out["cpu_over_wall_min_rank"] = comm.allreduce(cpu / wall, op=MPI.MIN)
    out["steps"] = steps
    return out


def _dolfinx_force(model, u_vec=None):
    """``internal_force(u, f)`` by dolfinx assembly of -inner(sigma(u), eps(v)) dx, and its u
    Function (on the vector ``u_vec`` if given, e.g. the solver's displacement)."""
    import dolfinx.fem
    import ufl

    V = model.V
    mat = model.materials[0]
    lam_v = mat.E * mat.nu / ((1 + mat.nu) * (1 - 2 * mat.nu))
    mu_v = mat.E / (2 * (1 + mat.nu))
    uf = dolfinx.fem.Function(V) if u_vec is None else dolfinx.fem.Function(V, x=u_vec)
    v = ufl.TestFunction(V)
    lam = dolfinx.fem.Constant(model.mbm.mesh, lam_v)
    mu = dolfinx.fem.Constant(model.mbm.mesh, mu_v)

    def eps(w):
        return ufl.sym(ufl.grad(w))

    def sigma(w):
        return lam * ufl.tr(eps(w)) * ufl.Identity(3) + 2 * mu * eps(w)

    form = dolfinx.fem.form(-ufl.inner(sigma(uf), eps(v)) * ufl.dx)
    consts = dolfinx.fem.pack_constants(form)

    def internal_force(u, f):
        # u is uf.x.array (the caller steps it); coefficients re-packed since u changed
        dolfinx.fem.assemble_vector(f, form, consts, dolfinx.fem.pack_coefficients(form))

    return internal_force, uf


def _blas_threads(n: int | None) -> int | None:
    """Set OpenBLAS's thread count (numpy's bundled scipy-openblas) and return the previous one;
    ``None`` (nothing done) where that library or its symbols are not found."""
    import ctypes
    import glob

    libs = glob.glob(str(Path(np.__file__).parent.parent / "numpy.libs" / "libscipy_openblas*.so*"))
    if not libs:
        return None
    try:
        lib = ctypes.CDLL(libs[0])
        get, put = lib.scipy_openblas_get_num_threads64_, lib.scipy_openblas_set_num_threads64_
    except (OSError, AttributeError):
        return None
    get.restype = ctypes.c_int
    old = int(get())
    if n is not None:
        put(ctypes.c_int(int(n)))
    return old


def _check_cost(solver, steps: int, repeats: int = 2) -> dict:
    """A/B/C of ``ExplicitSolver.run`` in this process: as is, with one OpenBLAS thread, and with
    the energy check only at the end of each call; best of ``repeats`` (s per step, slowest rank)."""
    from mpi4py import MPI

    comm = solver.comm
    every = solver.settings.check_every
    default = _blas_threads(None)
    best: dict = {}
    for _ in range(repeats):
        for variant in ("as_is", "openblas_1_thread", "check_only_at_end"):
            _blas_threads(1 if variant == "openblas_1_thread" else default)
            solver.settings.check_every = 10**9 if variant == "check_only_at_end" else every
            comm.Barrier()
            w = time.perf_counter()
            solver.run(solver.t + steps * solver.dt, n_records=1, progress=False)
            w = comm.allreduce(time.perf_counter() - w, op=MPI.MAX) / steps
            best[variant] = min(best.get(variant, np.inf), w)
    solver.settings.check_every = every
    _blas_threads(default)
    best["openblas_threads_default"] = default
    best["steps"] = steps
    best["slowdown_as_is_over_openblas_1_thread"] = best["as_is"] / best["openblas_1_thread"]
    return best


def _solver_bytes(solver) -> int:
    """Bytes of the arrays the solver keeps per run (model, state vectors, contact)."""
    m = solver.model
    arrays = [m.cells, m.gv, m.vol, m.cell_body, m.mat, m.x0, m.mass, m.node_body, m.v2n,
              solver._inv_vol, solver._inv_m, solver.free, solver.u.array, solver.v.array, solver.f.array]
    for p in solver.interactions:
        arrays += [getattr(p, name, None) for name in ("nodes", "k", "gap", "pressure_area")]
    return int(sum(a.nbytes for a in arrays if a is not None))


def _cprofile(solver, steps: int, top: int = 12) -> list[dict]:
    import cProfile
    import pstats

    prof = cProfile.Profile()
    t_end = solver.t + steps * solver.dt
    prof.enable()
    solver.run(t_end, n_records=max(1, steps // 50), progress=False)
    prof.disable()
    st = pstats.Stats(prof)
    rows = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    total = sum(v[2] for v in st.stats.values())
    return [{"function": f"{Path(k[0]).name}:{k[1]}({k[2]})", "calls": int(v[1]),
             "own_s_per_step": v[2] / steps, "own_share": v[2] / total,
             "cumulative_s_per_step": v[3] / steps} for k, v in rows]


def worker(cells: int, steps: int, out: Path, chunks: int = 3, run_only: bool = False) -> None:
    """One measurement (size, ranks) on COMM_WORLD; rank 0 writes ``out`` (JSON).

    ``run_only``: measure ``ExplicitSolver.run`` and memory only (for the BLAS-threads variant).
    """
    import fem_grains  # noqa: F401  (before dolfinx, by project rule)
    import dolfinx
    import dolfinx.la
    from mpi4py import MPI

    from fem_grains.solver.materials import group_cells

    comm = MPI.COMM_WORLD
    rss_imports = comm.allreduce(_rss_kib("VmRSS"))
    src = Path(fem_grains.__file__).parent / "solver"
    solver_sha1 = hashlib.sha1(b"".join(f.read_bytes() for f in sorted(src.glob("*.py")))).hexdigest()
    t0 = time.perf_counter()
    model, n = box_model(comm, cells)
    n_cells = model.n_global_cells()
    warm = 20
    total_steps = warm + chunks * steps + 7 * steps
    solver = _solver(model, n, 4 * total_steps)
    t_setup = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    own = slice(0, 3 * model.n_owned)
    rec: dict = {"cells": n_cells, "hex_per_side": n, "solver_sources_sha1": solver_sha1, "ranks": comm.size, "dt": solver.dt, "setup_s": t_setup,
                 "owned_cells_per_rank": comm.allgather(len(model.cells)),
                 "ghost_nodes_per_rank": comm.allgather(len(model.x0) // 3 - model.n_owned),
                 "contact_candidates": comm.allreduce(sum(len(p.penalty_nodes()[0]) for p in solver.interactions))}

    # 1. ExplicitSolver.run end to end (after a warm-up that compiles/loads the numba kernels)
    solver.run(solver.t + warm * solver.dt, n_records=1, progress=False)
    chunk_wall, chunk_cpu = [], []
    for _ in range(chunks):
        comm.Barrier()
        w, c = time.perf_counter(), time.process_time()
        solver.run(solver.t + steps * solver.dt, n_records=max(1, steps // 50), progress=False)
        w, c = time.perf_counter() - w, time.process_time() - c
        chunk_wall.append(comm.allreduce(w, op=MPI.MAX))
        chunk_cpu.append(comm.allreduce(c / w, op=MPI.MIN))
    n_contact = int(solver.history.array("n_contact")[-1])
    rec["n_contact_last"] = n_contact
    rec["run"] = {"steps_per_chunk": steps, "chunk_wall_s": chunk_wall, "cpu_over_wall_min_rank": chunk_cpu,
                  "best_step_s": min(chunk_wall) / steps, "mean_step_s": sum(chunk_wall) / (chunks * steps),
                  "cell_steps_per_s_best": n_cells * steps / min(chunk_wall),
                  "cell_steps_per_s_mean": n_cells * steps * chunks / sum(chunk_wall)}
    rec["memory"] = {"peak_rss_per_cell_B": comm.allreduce(_rss_kib("VmHWM")) * 1024 / n_cells,
                     "peak_rss_above_imports_per_cell_B": (comm.allreduce(_rss_kib("VmHWM")) - rss_imports)
                     * 1024 / n_cells,
                     "solver_arrays_per_cell_B": comm.allreduce(_solver_bytes(solver)) / n_cells,
                     "rss_after_imports_MiB_sum_ranks": rss_imports / 1024}

    rec["env_OPENBLAS_NUM_THREADS"] = os.environ.get("OPENBLAS_NUM_THREADS")
    if _blas_threads(None) is not None:
        rec["run_check_cost"] = _check_cost(solver, max(steps // 2, 20))
    if run_only:
        if comm.rank == 0:
            out.write_text(json.dumps(rec, indent=1))
        return
    if comm.size == 1 and n_cells >= 5e4:  # before the mirror loops, which leave run()'s energy ledger behind
        rec["cprofile_run"] = _cprofile(solver, max(steps // 2, 20))

    # 2. per-part breakdown of ExplicitSolver.step (the solver's own kernels and vectors); the
    # material kernels' force, grouped as the solver groups the cells, for the dolfinx check below
    groups = group_cells(model.materials, model.mat, model.cells, model.gv, 1.0 / model.vol, model.vol)

    def numba_force(u, f):
        for g in groups:
            g.internal_force(u, f)

    rec["breakdown"] = _timed_loop(solver, None, 2 * steps, barrier=False)
    if comm.size > 1:
        rec["breakdown_barriers"] = _timed_loop(solver, None, max(steps // 2, 20), barrier=True)

    # 3. dolfinx assembly baseline: the same step() with the internal force assembled by dolfinx
    assemble_force, uf = _dolfinx_force(model)
    rng = np.random.default_rng(comm.rank)
    uf.x.array[own] = rng.standard_normal(3 * model.n_owned) * 1e-9
    uf.x.scatter_forward()
    f_nb, f_dx = model.new_vector(), model.new_vector()
    numba_force(uf.x.array, f_nb.array)
    assemble_force(uf.x.array, f_dx.array)
    for vec in (f_nb, f_dx):
        vec.scatter_reverse(dolfinx.la.InsertMode.add)
    diff = comm.allreduce(float(np.abs(f_nb.array[own] - f_dx.array[own]).max()), op=MPI.MAX)
    scale = comm.allreduce(float(np.abs(f_nb.array[own]).max()), op=MPI.MAX)
    rec["force_check_max_rel_diff"] = diff / scale
    uf_solver = _dolfinx_force(model, solver.u)  # the form on the solver's own displacement vector
    fb = model.new_vector()
    uf_solver[0](solver.u.array, fb.array)  # FFCx form and pack paths warmed
    rec["dolfinx"] = _timed_loop(solver, uf_solver[0], max(steps, 30), barrier=False)
    rec["memory"]["peak_rss_with_dolfinx_form_per_cell_B"] = comm.allreduce(_rss_kib("VmHWM")) * 1024 / n_cells
    for key in ("breakdown", "dolfinx"):
        rec[key]["cell_steps_per_s"] = n_cells / rec[key]["step"]
    rec["speedup_over_dolfinx_step"] = rec["dolfinx"]["step"] / rec["breakdown"]["step"]
    rec["speedup_over_dolfinx_internal_force"] = (rec["dolfinx"]["internal_force"]
                                                   / rec["breakdown"]["internal_force"])
    rec["ghost_share"] = max(rec["breakdown"]["ghost_share_per_rank"])
    if "breakdown_barriers" in rec:
        rec["ghost_share_after_barrier"] = max(rec["breakdown_barriers"]["ghost_share_per_rank"])
    if comm.rank == 0:
        out.write_text(json.dumps(rec, indent=1))


# ============================================================================ driver
def machine_info() -> dict:
    """Machine, library versions and load (the machine is shared with other jobs)."""
    import importlib.metadata as md

    cpu = platform.processor()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemTotal"):
                mem = int(line.split()[1]) / 2**20
    except OSError:
        pass
    vers = {}
    for pkg in ("numba", "numpy", "fenics-dolfinx", "dolfinx-solver-real", "petsc4py", "mpi4py"):
        try:
            vers[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    import fem_grains  # noqa: F401  (before dolfinx)
    import dolfinx
    from mpi4py import MPI

    vers["dolfinx"] = dolfinx.__version__
    vers["mpi_library"] = MPI.Get_library_version().splitlines()[0].strip()
    return {"platform": platform.platform(), "python": platform.python_version(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "mem_total_GiB": mem, "versions": vers,
            "shared": True,
            "note": ("measured on a shared 2-core machine with several other jobs running (load average "
                     "recorded per point): timings are noisy upwards and the 2-rank points compete with "
                     "other jobs for the second core")}


def _steps_for(cells: float) -> int:
    return int(np.clip(1e8 / cells, 100, 400))


def _run_point(cells: int, ranks: int, timeout: float, tmp: Path, blas1: bool = False) -> dict:
    """Run one worker under ``timeout`` (and ``mpirun -n ranks``); ``blas1``: run-only variant with
    ``OPENBLAS_NUM_THREADS=1``."""
    out = tmp / f"tp_{cells}_{ranks}_{int(blas1)}.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--cells", str(cells),
           "--steps", str(_steps_for(cells)), "--out", str(out)] + (["--run-only"] if blas1 else [])
    env = dict(os.environ)
    if blas1:
        env["OPENBLAS_NUM_THREADS"] = "1"
    if ranks > 1:
        cmd = [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)] + cmd
    cmd = ["timeout", str(int(timeout))] + cmd
    load0 = os.getloadavg()
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    if proc.returncode != 0 or not out.is_file():
        why = "timed out" if proc.returncode == 124 else f"exit {proc.returncode}"
        _progress(f"  {cells} cells, {ranks} rank(s): {why}\n{proc.stderr[-2000:]}")
        return {"cells_requested": cells, "ranks": ranks, "blas1": blas1, "failed": why,
                "stderr_tail": proc.stderr[-2000:]}
    rec = json.loads(out.read_text())
    rec["worker_wall_s"] = wall
    rec["loadavg_before"] = load0
    rec["loadavg_after"] = os.getloadavg()
    return rec


def summarise(points: list[dict], blas1: list[dict] = ()) -> dict:
    """Targets against the measured points (largest size that ran on 1 and 2 ranks)."""
    ok = [p for p in points if "failed" not in p]
    b1 = {(p["cells"], p["ranks"]): p for p in blas1 if "failed" not in p}
    one = {p["cells"]: p for p in ok if p["ranks"] == 1}
    two = {p["cells"]: p for p in ok if p["ranks"] == 2}
    out: dict = {"targets": TARGETS}
    # One row per point; "per_cpu_s" divides by the CPU time the slowest rank actually got
    # (cell-steps per CPU second, a rough estimate of the unshared machine's rate on 1 rank; on 2
    # ranks MPI's busy polling also counts as CPU time, so it means little there).
    table = []
    for p in sorted(ok, key=lambda p: (p["ranks"], p["cells"])):
        row = {"cells": p["cells"], "ranks": p["ranks"], "steps_per_chunk": p["run"]["steps_per_chunk"],
               "run_M_per_s": p["run"]["cell_steps_per_s_best"] / 1e6,
               "mirror_M_per_s": p["breakdown"]["cell_steps_per_s"] / 1e6,
               "dolfinx_M_per_s": p["dolfinx"]["cell_steps_per_s"] / 1e6,
               "speedup_over_dolfinx_step": p["speedup_over_dolfinx_step"],
               "internal_force_M_per_s": p["cells"] / p["breakdown"]["internal_force"] / 1e6,
               "ghost_share": p["ghost_share"],
               "cpu_over_wall_mirror": p["breakdown"]["cpu_over_wall_min_rank"],
               "mirror_M_per_cpu_s": p["breakdown"]["cell_steps_per_s"] / 1e6
               / max(p["breakdown"]["cpu_over_wall_min_rank"], 1e-9),
               "peak_rss_per_cell_B": p["memory"]["peak_rss_per_cell_B"],
               "solver_arrays_per_cell_B": p["memory"]["solver_arrays_per_cell_B"]}
        if "run_check_cost" in p:
            c = p["run_check_cost"]
            row["run_ab_as_is_M_per_s"] = p["cells"] / c["as_is"] / 1e6
            row["run_ab_openblas_1_thread_M_per_s"] = p["cells"] / c["openblas_1_thread"] / 1e6
            row["run_ab_check_only_at_end_M_per_s"] = p["cells"] / c["check_only_at_end"] / 1e6
        if (p["cells"], p["ranks"]) in b1:
            row["run_openblas_1_thread_M_per_s"] = b1[(p["cells"], p["ranks"])]["run"]["cell_steps_per_s_best"] / 1e6
        table.append(row)
    out["table"] = table
    if one:
        big = max(one)
        p = one[big]
        out["largest_1_rank"] = {
            "cells": big,
            "cell_steps_per_s_run_best": p["run"]["cell_steps_per_s_best"],
            "cell_steps_per_s_breakdown": p["breakdown"]["cell_steps_per_s"],
            "cell_steps_per_s_dolfinx": p["dolfinx"]["cell_steps_per_s"],
            "speedup_over_dolfinx_step": p["speedup_over_dolfinx_step"],
            "speedup_over_dolfinx_internal_force": p["speedup_over_dolfinx_internal_force"],
            "meets_30M": p["run"]["cell_steps_per_s_best"] >= TARGETS["cell_steps_per_s_per_core_at_1e6"],
            "meets_4x": p["speedup_over_dolfinx_step"] >= TARGETS["speedup_over_dolfinx_assembly"],
        }
        if "run_check_cost" in p:
            q = p["cells"] / p["run_check_cost"]["openblas_1_thread"]
            out["largest_1_rank"]["cell_steps_per_s_run_openblas_1_thread_ab"] = q
            out["largest_1_rank"]["meets_30M_openblas_1_thread_ab"] = q >= TARGETS["cell_steps_per_s_per_core_at_1e6"]
        if (big, 1) in b1:
            q = b1[(big, 1)]["run"]["cell_steps_per_s_best"]
            out["largest_1_rank"]["cell_steps_per_s_run_best_openblas_1_thread"] = q
            out["largest_1_rank"]["meets_30M_openblas_1_thread"] = q >= TARGETS["cell_steps_per_s_per_core_at_1e6"]
        small = min(one)
        out["python_overhead_per_step_s"] = {"cells": small, "run_step_s": one[small]["run"]["best_step_s"],
                                             "mirror_loop_step_s": one[small]["breakdown"]["step"]}
    common = sorted(set(one) & set(two))
    if common:
        big = common[-1]
        p1, p2 = one[big], two[big]
        out["largest_2_ranks"] = {
            "cells": big,
            "speedup_2_ranks_run_best": p1["run"]["best_step_s"] / p2["run"]["best_step_s"],
            "speedup_2_ranks_breakdown": p1["breakdown"]["step"] / p2["breakdown"]["step"],
            "ghost_share": p2["ghost_share"],
            "ghost_share_after_barrier": p2.get("ghost_share_after_barrier"),
            "speedup_over_dolfinx_step": p2["speedup_over_dolfinx_step"],
        }
        if "run_check_cost" in p1 and "run_check_cost" in p2:
            out["largest_2_ranks"]["speedup_2_ranks_run_openblas_1_thread_ab"] = (
                p1["run_check_cost"]["openblas_1_thread"] / p2["run_check_cost"]["openblas_1_thread"])
        if (big, 1) in b1 and (big, 2) in b1:
            out["largest_2_ranks"]["speedup_2_ranks_run_best_openblas_1_thread"] = (
                b1[(big, 1)]["run"]["best_step_s"] / b1[(big, 2)]["run"]["best_step_s"])
    return out


def plot(points: list[dict], blas1: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [p for p in points if "failed" not in p]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 6.0))
    styles = {1: "-", 2: "--"}
    for r in sorted({p["ranks"] for p in ok}):
        pts = sorted((p for p in ok if p["ranks"] == r), key=lambda p: p["cells"])
        c = [p["cells"] for p in pts]
        ax.plot(c, [p["run"]["cell_steps_per_s_best"] for p in pts], "o" + styles.get(r, ":"), color="C0",
                label=f"fem-grains step (numba), {r} rank(s)")
        ax.plot(c, [p["dolfinx"]["cell_steps_per_s"] for p in pts], "s" + styles.get(r, ":"), color="C3",
                label=f"dolfinx assemble_vector step, {r} rank(s)")
        ab = [p for p in pts if "run_check_cost" in p]
        if ab:
            ax.plot([p["cells"] for p in ab], [p["cells"] / p["run_check_cost"]["openblas_1_thread"] for p in ab],
                    "^" + styles.get(r, ":"), color="C2", ms=5,
                    label=f"fem-grains step, 1 OpenBLAS thread, {r} rank(s)")
    for r in sorted({p["ranks"] for p in blas1 if "failed" not in p}):
        pts = sorted((p for p in blas1 if "failed" not in p and p["ranks"] == r), key=lambda p: p["cells"])
        ax.plot([p["cells"] for p in pts], [p["run"]["cell_steps_per_s_best"] for p in pts], "^" + styles.get(r, ":"),
                color="C2", label=f"fem-grains step, OPENBLAS_NUM_THREADS=1, {r} rank(s)")
    ax.axhline(TARGETS["cell_steps_per_s_per_core_at_1e6"], color="k", lw=0.8, ls=":", label="target 30 M /s per core")
    ax.axhline(2 * TARGETS["cell_steps_per_s_per_core_at_1e6"], color="0.5", lw=0.8, ls=":", label="2 cores x 30 M /s")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tetrahedra")
    ax.set_ylabel("cell-steps / s (all ranks)")
    ax.set_title("Full explicit step incl. contact (shared 2-core machine)")
    ax.set_ylim(1e6, 1e8)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    parts = ["internal_force", "contact", "update", "zero_f", "ghost_forward", "ghost_reverse"]
    bars = sorted(ok, key=lambda p: (p["ranks"], p["cells"]))
    labels = [f"{p['cells']:.0e}\n{p['ranks']}r" for p in bars]
    bottom = np.zeros(len(bars))
    for k, part in enumerate(parts):
        # rank 0's parts over rank 0's step (per-part maxima over ranks would not add up)
        share = np.array([p["breakdown"]["per_rank"][part][0] / p["breakdown"]["per_rank"]["step"][0] for p in bars])
        bx.bar(range(len(bars)), share, bottom=bottom, color=f"C{k}", label=part)
        bottom += share
    bx.bar(range(len(bars)), np.maximum(1 - bottom, 0.0), bottom=bottom, color="0.8", label="python/other")
    bx.set_xticks(range(len(bars)))
    bx.set_xticklabels(labels, fontsize=7)
    bx.set_ylabel("share of the step (rank 0; mirror loop, no checks)")
    bx.set_title("Where the numba step goes")
    bx.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=float, nargs="+", default=[1e3, 1e4, 1e5, 3e5, 1e6])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per worker (size, ranks)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=200, help=argparse.SUPPRESS)
    ap.add_argument("--run-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--replot", action="store_true",
                    help="recompute the summary and redraw the PNG from an existing JSON (no runs)")
    ap.add_argument("--blas1-points", action="store_true",
                    help="also run separate run-only workers with OPENBLAS_NUM_THREADS=1")
    args = ap.parse_args(argv)
    from fem_grains.errors import InputError

    if any(not (c >= 1 and np.isfinite(c)) for c in args.cells):
        raise InputError(f"--cells must be >= 1, got {args.cells}")
    if any(r < 1 for r in args.ranks):
        raise InputError(f"--ranks must be >= 1, got {args.ranks}")
    if args.steps < 1 or not args.timeout > 0:
        raise InputError("--steps and --timeout must be positive")
    if args.worker:
        worker(int(args.cells[0]), args.steps, args.out, run_only=args.run_only)
        return 0
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = args.out or RESULTS / "throughput.json"
    if args.replot:
        if not out.is_file():
            raise InputError(f"--replot: no results file {out}")
        doc = json.loads(out.read_text())
        doc["summary"] = summarise(doc["points"], doc.get("points_openblas_1_thread", []))
        # versions added since the run are filled in from this environment (existing ones kept)
        for k, v in machine_info()["versions"].items():
            doc["machine"]["versions"].setdefault(k, v)
        out.write_text(json.dumps(doc, indent=1))
        plot(doc["points"], doc.get("points_openblas_1_thread", []), out.with_suffix(".png"))
        return 0
    info = machine_info()
    date = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    points, blas1 = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for cells in sorted(int(c) for c in args.cells):
            for r in args.ranks:
                _progress(f"throughput: {cells} cells on {r} rank(s) ...")
                rec = _run_point(cells, r, args.timeout, Path(tmp))
                points.append(rec)
                if "failed" not in rec:
                    _progress(f"  {rec['cells']} cells: run {rec['run']['cell_steps_per_s_best'] / 1e6:.1f} M/s, "
                              f"mirror {rec['breakdown']['cell_steps_per_s'] / 1e6:.1f} M/s, dolfinx "
                              f"{rec['dolfinx']['cell_steps_per_s'] / 1e6:.1f} M/s, ghost share "
                              f"{100 * rec['ghost_share']:.1f} %")
                if args.blas1_points and cells >= 5000:
                    rec = _run_point(cells, r, args.timeout, Path(tmp), blas1=True)
                    blas1.append(rec)
                    if "failed" not in rec:
                        _progress(f"  OPENBLAS_NUM_THREADS=1: run {rec['run']['cell_steps_per_s_best'] / 1e6:.1f} M/s")
    doc = {"benchmark": "throughput", "date_utc": date, "machine": info,
           "scene": {"body": "cube", "side_m": SIDE, "material": MATERIAL,
                     "platens": "fixed bottom + top pressing (linear ramp, 1e-3 side), frictionless penalty",
                     "mesh": "dolfinx.mesh.create_box, 6 n^3 tetrahedra, partitioned by dolfinx"},
           "units": {"cell_steps_per_s": "global cells x steps / wall s", "*_s": "s per step (slowest rank)",
                     "*_per_cell_B": "bytes per cell (summed over ranks)"},
           "summary": summarise(points, blas1), "points": points,
           "points_openblas_1_thread": blas1}
    out.write_text(json.dumps(doc, indent=1))
    plot(points, blas1, out.with_suffix(".png"))
    _progress(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
