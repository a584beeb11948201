"""Speed of the oedometer case (thesis ch. 3.3.1) and the projected time to solution.

Measured quantity: cell-steps per second = (global number of tetrahedra) x (time steps) / wall s
of :meth:`ExplicitSolver.run` (energy checks every 10 steps included, one history record), for
grain assemblies of 50, 200 and 630 grains on 1 and 2 ranks, and the share of each part of the
step in it.

Assemblies: translated copies of ``meshes/cluster10.msh`` (10 irregular grains in a 0.3 mm cube,
813 tetrahedra per grain on average) on a grid with gaps of 1 % of the block between copies
(``fem_grains.meshing.primitives.translate_copies``), inside a box of rigid planes
(:class:`~fem_grains.solver.boundaries.platens.RigidPlane`: four fixed frictionless lateral walls, a fixed
base, whose candidate nodes lie within 5 % of the sample's width, and a top platen moving down at
the loading rate of the projection with the default reach), Coulomb contact between
all grains (:class:`~fem_grains.solver.contact.body_contact.BodyContact`, mu = 0.23), and the grain
material of ch. 3.3.1: J2 plasticity, E = 100 GPa, nu = 0.15, yield 10 MPa hardening to 110 MPa
at 0.05 plastic strain, then perfectly plastic; rho = 2650 kg/m^3 (quartz; the thesis gives no
density). Time step: the solver's own (0.9 of the power-iteration critical step with the
contact penalty, contact mass ratio 0.25). The contact mass (1.6 % of the total, on surface
nodes) also lifts the mesh's own critical step from 3.3e-10 to 7.4e-10 s on these meshes, whose
limiting elements lie at the grain surfaces; the penalty then lowers it to 4.8e-10 s.

State measured: the start of loading. The grains of cluster10 are 3 to 6 um apart and the copies
1 % of the block, so the contacts are open (candidates within the search distance and skin, few
or no active pairs) and the candidate list is not rebuilt within the measurement (the skin rule
rebuilds it when a node has moved a quarter of the finest surface edges, which at the assumed
loading rate takes thousands of steps): ``contact_forces`` is the per-step cost of tracking the
candidates, a lower bound of that part under load, where every active node adds the contact law,
friction and the history update.

Per (size, ranks) the worker measures, after a warm-up of ``--warmup`` steps (numba compilation
or cache loading excluded):

* the rate over ``--steps`` steps (the slowest rank's wall time between two barriers), in 3
  chunks: the total and the best chunk (less disturbed by other jobs on a shared machine);
* the time in each part, with ``time.perf_counter`` around the solver's pieces (a profiling
  subclass and wrapped methods; the solver itself is not changed): ``contact_search`` (the
  broad phase of BodyContact: candidate list rebuilds by the skin rule and the nearest-triangle
  search), ``contact_forces`` (the rest of BodyContact.apply: contact law, friction, forces),
  ``walls`` (the RigidPlane contacts), ``ghost_exchange`` (reverse scatter of f, forward scatter
  of u), ``internal_force`` (the rest of compute_forces: the J2 kernel and zeroing f),
  ``update_and_checks`` (the rest of the step: central-difference update, energy checks);
* ``io``: one field output (XDMF: u, v, stress, von Mises), one per-grain table
  (:func:`~fem_grains.analysis.grains.grain_statistics` + CSV) and one probe sample, each timed
  once; the projection charges them at an assumed output schedule.

Projection to the thesis's run (630 grains, ~690,000 nodes, ~1.9 million tetrahedra, 0.1
vertical strain; 13.5 h in Abaqus/Explicit on a workstation; goal < 2 h on 2 cores):

* stable step: the measured step times h_thesis / h_here, h the edge of the regular tetrahedron
  of the mean cell volume (Eq. 3-5: dt ~ h / c at the same mesh quality). The thesis's grains
  (d50 = 300 um, 3,080 tetrahedra each) give h_thesis = (6 sqrt 2 V_grain / 3080)^(1/3);
* loading time T_load (``--loading-time``, default 0.5 ms, i.e. a strain rate of 200 /s, a platen
  speed of 0.3 mm/ms on a 1.5 mm sample): the inertial number I = rate d50 sqrt(rho / p) is
  then 1e-3 at p = 10 MPa (the yield stress, the stress scale of the run), the usual bound of
  quasi-static granular flow; the steps are T_load / dt, and the time scales linearly with
  T_load;
* time = steps x 1.9e6 cells / (rate of the largest assembly measured on that number of ranks)
  + the output schedule (21 field frames and grain tables, 200 probe samples) at the measured
  per-cell I/O cost. Per-cell cost taken as size-independent (the thesis's grains have 3.8x
  more cells each, hence fewer surface nodes per cell: the contact share is overestimated here).

Usage::

    python benchmarks/oedometer.py [--sizes 50 200 630] [--ranks 1 2] [--steps 300]
    mpirun -n 2 python benchmarks/oedometer.py --ranks-run [--sizes 50 200 630] [--steps 300]

The first form launches one worker per rank count (``--ranks-run``, under ``mpirun -n r`` for
r > 1, the launcher next to the Python executable); the second is such a worker. Each worker
merges its entries into ``benchmarks/results/oedometer.json`` (other entries are kept) and
redraws ``oedometer.png``. Timings taken on a shared machine are inflated by the other jobs: the
JSON records CPU time / wall time of each rank.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
from mpi4py import MPI

from fem_grains.solver.contact import BodyContact
from fem_grains.solver.time import ExplicitSolver
from fem_grains.solver.boundaries import RigidPlane, linear_ramp

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
MESH = HERE.parent / "meshes" / "cluster10.msh"
GRAINS_PER_BLOCK = 10
GAP_FRACTION = 0.01  # gap between copies, fraction of the block size
# candidate nodes of the fixed walls: within this fraction of the smallest sample extent (the
# grains move little toward fixed walls under oedometric loading; RigidPlane's default reach,
# travel + 0.1 size, would make every wall track the surface nodes of a fifth of the sample)
WALL_REACH = 0.05

# ch. 3.3.1
MATERIAL = dict(E=100e9, nu=0.15, rho=2650.0)
HARDENING = ([0.0, 0.05], [10e6, 110e6])
MU = 0.23
STRAIN = 0.1
THESIS = dict(grains=630, nodes=690_000, cells=1_900_000, cells_per_grain=3080, d50=300e-6,
              abaqus_hours=13.5, goal_hours_2_cores=2.0)
# output schedule charged to the projected run (Fig. 3-13: fields at chosen times; Fig. 3-15:
# probe histories): 21 field frames with a grain table each, 200 probe samples
FIELD_FRAMES, PROBE_SAMPLES = 21, 200
CHUNKS = 3  # the measured steps run in this many chunks (best chunk reported beside the total)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ============================================================================ assembly
def block_arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes (m), positively oriented tetrahedra and body ids (1..10) of ``cluster10.msh``."""
    from fem_grains.meshing.assembly import read_msh
    from fem_grains.meshing.primitives import orient_positive

    mbm = read_msh(MESH, MPI.COMM_SELF)
    x = np.array(mbm.mesh.geometry.x, dtype=np.float64)
    cells = mbm.mesh.geometry.dofmaps[0].astype(np.int64)
    n = mbm.mesh.topology.index_map(3).size_local
    return x, orient_positive(x, cells[:n]), mbm.cell_body()[:n].astype(np.int32)


def grid_shape(blocks: int) -> tuple[int, int, int]:
    """(nx, ny, nz) slots for ``blocks`` copies: about cubic, square in plan, filled from below."""
    nz = max(1, round(blocks ** (1.0 / 3.0)))
    nx = math.ceil(math.sqrt(blocks / nz))
    ny = math.ceil(blocks / (nx * nz))
    return nx, ny, nz


def assembly_arrays(n_grains: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Copies of the 10-grain block on a grid; body id = 10 (copy - 1) + grain label (1..n_grains)."""
    from fem_grains.meshing.primitives import translate_copies

    x, cells, body = block_arrays()
    blocks = n_grains // GRAINS_PER_BLOCK
    lo, hi = x.min(axis=0), x.max(axis=0)
    pitch = (hi - lo) * (1.0 + GAP_FRACTION)
    nx, ny, nz = grid_shape(blocks)
    slots = np.array([(i, j, k) for k in range(nz) for j in range(ny) for i in range(nx)])[:blocks]
    xa, ca, copy = translate_copies(x - lo, cells, slots * pitch)
    ids = (copy - 1) * GRAINS_PER_BLOCK + np.tile(body, blocks)
    return xa, ca, ids.astype(np.int32)


def box_walls(model, loading_time: float):
    """The oedometer's rigid box around ``model``: five fixed walls and the top platen driven to
    :data:`STRAIN` of the height in ``loading_time`` s (a linear ramp). Returns (walls, travel
    (m), wall reach (m)); the memory and ranks benchmarks build the same box."""
    lo, hi = model.bounding_box()
    travel = STRAIN * (hi[2] - lo[2])
    reach = WALL_REACH * float((hi - lo).min())
    walls = [RigidPlane("bottom", lo, (0, 0, 1), reach=reach),
             RigidPlane("x_lo", lo, (1, 0, 0), reach=reach), RigidPlane("x_hi", hi, (-1, 0, 0), reach=reach),
             RigidPlane("y_lo", lo, (0, 1, 0), reach=reach), RigidPlane("y_hi", hi, (0, -1, 0), reach=reach),
             RigidPlane("top", hi, (0, 0, -1), motion=linear_ramp((0, 0, -1), travel, loading_time))]
    return walls, travel, reach


def build_solver(comm, n_grains: int, loading_time: float, partition: str = "grains"):
    """The oedometer of ``n_grains`` grains: model, walls, contact, solver (time step fixed);
    ``partition``: how the cells go to ranks (:func:`fem_grains.meshing.assembly.from_arrays`)."""
    from fem_grains.meshing.assembly import from_arrays
    from fem_grains.solver.materials import J2Plastic
    from fem_grains.solver import build_model

    arrays = assembly_arrays(n_grains) if comm.rank == 0 else (None, None, None)
    # probe points: centroids of 8 cells spread over the assembly
    probes = None if comm.rank else arrays[0][arrays[1][:: max(1, len(arrays[1]) // 8)][:8]].mean(axis=1)
    mbm = from_arrays(comm, *arrays, partition=partition)
    mat = J2Plastic(MATERIAL["E"], MATERIAL["nu"], MATERIAL["rho"], HARDENING, name="grain")
    model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
    lo, hi = model.bounding_box()
    height = hi[2] - lo[2]
    walls, travel, reach = box_walls(model, loading_time)
    contact = BodyContact("contact", mu=MU)
    solver = ProfiledSolver(model, walls + [contact], travel=travel)
    solver.prepare()
    return solver, dict(height=height, extent=(hi - lo).tolist(), wall_reach=reach, probes=comm.bcast(probes, root=0))


# ============================================================================ profiling
def _timed(fn, timers: dict, key: str, counter: str | None = None):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        timers[key] += time.perf_counter() - t0
        if counter is not None and isinstance(out, tuple) and len(out) == 2 and out[1]:
            timers[counter] += 1  # the broad phase returns (n, rebuilt)
        return out

    return wrapper


class ProfiledSolver(ExplicitSolver):
    """ExplicitSolver with wall-clock timers around its pieces (the step itself is unchanged)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.timers = defaultdict(float)
        for p in self.interactions:
            key = "contact" if isinstance(p, BodyContact) else "walls"
            p.apply = _timed(p.apply, self.timers, key)
            broad = getattr(getattr(p, "contact", None), "_broad_phase", None)
            if broad is not None:
                p.contact._broad_phase = _timed(broad, self.timers, "contact_search", "rebuilds")
        self.f.scatter_reverse = _timed(self.f.scatter_reverse, self.timers, "scatter_reverse")
        self.u.scatter_forward = _timed(self.u.scatter_forward, self.timers, "scatter_forward")

    def compute_forces(self, t: float) -> float:
        t0 = time.perf_counter()
        e = super().compute_forces(t)
        self.timers["compute_forces"] += time.perf_counter() - t0
        return e


def split_timers(timers: dict, total: float) -> dict[str, float]:
    """Seconds per part (they add up to ``total``) from the raw timers."""
    t = defaultdict(float, timers)
    search = t["contact_search"]
    parts = {
        "internal_force": t["compute_forces"] - t["contact"] - t["walls"] - t["scatter_reverse"],
        "contact_search": search,
        "contact_forces": t["contact"] - search,
        "walls": t["walls"],
        "ghost_exchange": t["scatter_reverse"] + t["scatter_forward"],
    }
    parts["update_and_checks"] = total - sum(parts.values())
    return parts


# ============================================================================ worker
def measure(comm, n_grains: int, steps: int, warmup: int, loading_time: float, partition: str = "grains") -> dict:
    """Rate, part shares and I/O cost of one assembly on ``comm`` (collective)."""
    from fem_grains.analysis.grains import MaterialPointProbe, grain_statistics, write_grains_csv
    from fem_grains.solver.io import FieldWriter

    t0 = time.perf_counter()
    solver, geo = build_solver(comm, n_grains, loading_time, partition)
    setup_s = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    model = solver.model
    n_cells = model.n_global_cells()
    n_nodes = model.V.dofmap.index_map.size_global
    dt = solver.dt
    solver.run(solver.t + warmup * dt, n_records=1, progress=False)
    solver.timers.clear()
    chunk_steps = [steps // CHUNKS + (1 if k < steps % CHUNKS else 0) for k in range(CHUNKS)]
    chunk_rates = []
    wall, cpu = 0.0, 0.0
    for n in chunk_steps:
        comm.barrier()
        cpu0, w0 = time.process_time(), time.perf_counter()
        solver.run(solver.t + n * dt, n_records=1, progress=False)
        w = time.perf_counter() - w0
        cpu += time.process_time() - cpu0
        wall += w
        chunk_rates.append(n_cells * n / comm.allreduce(w, op=MPI.MAX))
    comm.barrier()
    wall_all = comm.allgather(wall)
    cpu_all = comm.allgather(cpu)
    slow = int(np.argmax(wall_all))
    parts = split_timers(dict(solver.timers), wall)
    parts_slow = comm.bcast(parts, root=slow) if comm.size > 1 else parts
    rebuilds = comm.allreduce(int(solver.timers.get("rebuilds", 0)), op=MPI.MAX)
    contact = next(p for p in solver.interactions if isinstance(p, BodyContact))
    last = contact.last
    n_cand = comm.allreduce(int(getattr(last, "n_candidates", 0)) if last is not None else 0)

    # ---- output costs, each timed once (collective)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = comm.bcast(tmp, root=0)
        io = {}
        comm.barrier()
        a = time.perf_counter()
        fw = FieldWriter(Path(tmp) / f"fields_{comm.rank if comm.size == 1 else 'mpi'}.xdmf", model)
        fw.write(solver.t, solver.u.array, solver.v.array, solver.cell_stress())
        fw.close()
        comm.barrier()
        io["field_frame_s"] = time.perf_counter() - a
        a = time.perf_counter()
        st = grain_statistics(solver, contact.nodes, contact.pressure)
        write_grains_csv(Path(tmp) / "grains.csv", st)
        comm.barrier()
        io["grain_table_s"] = time.perf_counter() - a
        probe = MaterialPointProbe(solver, geo["probes"])
        a = time.perf_counter()
        probe.sample()
        comm.barrier()
        io["probe_sample_s"] = time.perf_counter() - a
        n_active = int(st["n_active_contacts"].sum()) if st is not None else 0
        n_active = comm.bcast(n_active, root=0)

    stable = solver.stable
    vol = comm.allreduce(float(model.vol.sum()))
    rec = {
        "grains": n_grains,
        "ranks": comm.size,
        "active_contacts_at_end": comm.allreduce(int(contact.n_active())),
        "cells": n_cells,
        "nodes": n_nodes,
        "steps": steps,
        "warmup_steps": warmup,
        "wall_s": max(wall_all),
        "cpu_over_wall_per_rank": [c / w for c, w in zip(cpu_all, wall_all)],
        "cell_steps_per_s": n_cells * steps / max(wall_all),
        "cell_steps_per_s_best_chunk": max(chunk_rates),
        # per CPU second of the busiest rank and core (MPI waits poll, so they count as CPU time)
        "cell_steps_per_cpu_s": n_cells * steps / max(cpu_all) / comm.size,
        "chunk_steps": chunk_steps,
        "seconds_per_step": max(wall_all) / steps,
        "parts_s_per_step": {k: v / steps for k, v in parts_slow.items()},
        "shares": {k: v / wall_all[slow] for k, v in parts_slow.items()},
        "setup_s": setup_s,
        "dt": dt,
        "dt_critical_mesh": stable.dt_mesh,
        "dt_critical_contact": stable.dt_contact,
        "contact_added_mass_fraction": solver.contact_added_mass,
        "mean_cell_volume": vol / n_cells,
        "h_mean": (6.0 * math.sqrt(2.0) * vol / n_cells) ** (1.0 / 3.0),
        "sample_extent": geo["extent"],
        "wall_reach_m": geo["wall_reach"],
        "candidate_rebuilds": rebuilds,
        "contact_candidates": n_cand,
        "active_contact_nodes": n_active,
        "io": io,
        "io_per_cell_s": {k: v / n_cells for k, v in io.items()},
    }
    return rec


# ============================================================================ projection
def projection(runs: dict, loading_time: float) -> dict:
    """Projected time to solution of the thesis's run from the measured entries."""
    d50, cpg = THESIS["d50"], THESIS["cells_per_grain"]
    v_cell = math.pi / 6.0 * d50**3 / cpg
    h_thesis = (6.0 * math.sqrt(2.0) * v_cell) ** (1.0 / 3.0)
    rate_strain = STRAIN / loading_time
    p_ref = 10e6
    inertial = rate_strain * d50 * math.sqrt(MATERIAL["rho"] / p_ref)
    out = {
        "assumptions": {
            "loading_time_s": loading_time,
            "strain_rate_per_s": rate_strain,
            "inertial_number_at_10MPa": inertial,
            "h_thesis_m": h_thesis,
            "thesis_cells": THESIS["cells"],
            "thesis_nodes": THESIS["nodes"],
            "output_schedule": {"field_frames_with_grain_table": FIELD_FRAMES, "probe_samples": PROBE_SAMPLES},
            "note": ("dt scaled from the measured run by h_thesis / h_here (same mesh quality); steps = "
                     "T_load / dt; the time scales linearly with T_load; per-cell cost taken as "
                     "size-independent"),
        },
        "abaqus_hours": THESIS["abaqus_hours"],
        "goal_hours_2_cores": THESIS["goal_hours_2_cores"],
        "by_ranks": {},
    }
    for ranks in sorted({r["ranks"] for r in runs.values()}):
        mine = [r for r in runs.values() if r["ranks"] == ranks]
        ref = max(mine, key=lambda r: r["grains"])
        dt = ref["dt"] * h_thesis / ref["h_mean"]
        steps = loading_time / dt
        step_s = steps * THESIS["cells"] / ref["cell_steps_per_s"]
        io_cell = ref["io_per_cell_s"]
        io_s = THESIS["cells"] * (FIELD_FRAMES * (io_cell["field_frame_s"] + io_cell["grain_table_s"])
                                  + PROBE_SAMPLES * io_cell["probe_sample_s"])
        total = step_s + io_s
        goal_s = THESIS["goal_hours_2_cores"] * 3600.0 - io_s
        shares = {k: v * step_s / total for k, v in ref["shares"].items()}
        shares["io"] = io_s / total
        out["by_ranks"][str(ranks)] = {
            "from_grains": ref["grains"],
            "rate_cell_steps_per_s": ref["cell_steps_per_s"],
            "dt_projected_s": dt,
            "steps": steps,
            "hours": total / 3600.0,
            "hours_stepping": step_s / 3600.0,
            "hours_io": io_s / 3600.0,
            "shares": shares,
            "dominant": max(shares, key=shares.get),
            # the time is linear in T_load: 0.08 ms is 10 fundamental periods 4 H / c of a 1.5 mm
            # column with the wave speed of a sand skeleton of 1 GPa constrained modulus
            # (c = 770 m/s), the usual explicit quasi-static rule of thumb
            "hours_by_loading_time_s": {f"{tl:g}": (step_s * tl / loading_time + io_s) / 3600.0
                                        for tl in sorted({8e-5, 2e-4, loading_time})},
            "hours_at_cpu_rate": (steps * THESIS["cells"] / (ref["cell_steps_per_cpu_s"] * ranks) + io_s) / 3600.0,
            "hours_at_best_chunk_rate": (steps * THESIS["cells"] / ref["cell_steps_per_s_best_chunk"] + io_s) / 3600.0,
            "rate_needed_for_goal": steps * THESIS["cells"] / (THESIS["goal_hours_2_cores"] * 3600.0),
            # what would meet the goal at this rate: a shorter loading (steps ~ T_load), or
            # mass scaling by f (dt ~ sqrt(f), so f = (time / goal)^2 with T_load kept)
            "loading_time_for_goal_s": loading_time * goal_s / step_s,
            "mass_scaling_factor_for_goal": (step_s / goal_s) ** 2,
        }
    return out


# ============================================================================ results
def _key(rec: dict) -> str:
    return f"grains={rec['grains']},ranks={rec['ranks']}"


def merge_results(path: Path, new: list[dict], loading_time: float) -> dict:
    doc = json.loads(path.read_text()) if path.is_file() else {}
    runs = doc.get("runs", {})
    for rec in new:
        runs[_key(rec)] = rec
    runs = dict(sorted(runs.items(), key=lambda kv: (kv[1]["ranks"], kv[1]["grains"])))
    doc = {
        "benchmark": "oedometer",
        "description": ("cell-steps per second of the ch. 3.3.1 oedometer (J2 grains, mu = 0.23 contact, "
                        "rigid box) on copies of meshes/cluster10.msh; part shares; projected time to "
                        "solution of the thesis's 630-grain run"),
        "updated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"node": platform.node(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(), "cpu_count": os.cpu_count()},
        "material": dict(MATERIAL, hardening_eps_p=HARDENING[0], hardening_sigma_y=HARDENING[1], mu=MU),
        "runs": runs,
        "projection": projection(runs, loading_time),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return doc


def plot(doc: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fem_grains.plotting import save_figure

    runs = list(doc["runs"].values())
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    for ranks, style in ((1, "o-"), (2, "s--")):
        mine = sorted((r for r in runs if r["ranks"] == ranks), key=lambda r: r["grains"])
        if mine:
            n = [r["grains"] for r in mine]
            name = f"{ranks} rank{'s' if ranks > 1 else ''}"
            line, = ax[0].plot(n, [r["cell_steps_per_s"] / 1e6 for r in mine], style, label=f"{name}, wall time")
            ax[0].plot(n, [r["cell_steps_per_cpu_s"] * ranks / 1e6 for r in mine], ":", color=line.get_color(),
                       label=f"{name}, per CPU second")
    ax[0].set_xscale("log")
    sizes = sorted({r["grains"] for r in runs})
    ax[0].set_xticks(sizes, [str(n) for n in sizes])
    ax[0].minorticks_off()
    ax[0].set_xlabel("grains")
    ax[0].set_ylabel("M cell-steps / s")
    ax[0].set_ylim(bottom=0)
    ax[0].set_title("throughput")
    ax[0].legend(fontsize=8)
    order = ["internal_force", "contact_search", "contact_forces", "walls", "ghost_exchange", "update_and_checks"]
    labels = [f"{r['grains']}g/{r['ranks']}r" for r in runs]
    bottom = np.zeros(len(runs))
    for k in order:
        vals = np.array([r["shares"].get(k, 0.0) for r in runs])
        ax[1].bar(labels, vals, bottom=bottom, label=k.replace("_", " "))
        bottom += vals
    ax[1].set_ylabel("share of step time")
    ax[1].set_ylim(0, 1.3)
    ax[1].set_title("where the time goes")
    ax[1].legend(fontsize=7, loc="upper center", ncol=3)
    proj = doc["projection"]
    names, hours = ["Abaqus (thesis)"], [proj["abaqus_hours"]]
    for ranks, p in proj["by_ranks"].items():
        names.append(f"{ranks} rank{'s' if int(ranks) > 1 else ''}\n(from {p['from_grains']} g)")
        hours.append(p["hours"])
    ax[2].bar(names, hours, color=["0.6"] + ["C0"] * (len(names) - 1))
    ax[2].axhline(proj["goal_hours_2_cores"], color="C3", ls="--", label="goal, 2 cores")
    ax[2].set_yscale("log")
    ax[2].set_ylim(bottom=1.0)
    ax[2].set_ylabel("hours")
    ax[2].set_title(f"projected 630-grain run, T_load = {proj['assumptions']['loading_time_s'] * 1e3:g} ms")
    ax[2].legend()
    fig.tight_layout()
    return save_figure(fig, path)


# ============================================================================ main
def run_worker(args) -> int:
    """Measure every size on this MPI world and merge into the results (rank 0 writes)."""
    comm = MPI.COMM_WORLD
    recs = []
    for n in args.sizes:
        if comm.rank == 0:
            _log(f"oedometer: {n} grains on {comm.size} rank(s), {args.steps} steps ...")
        rec = measure(comm, n, args.steps, args.warmup, args.loading_time, args.partition)
        rec["partition"] = args.partition
        rec["measured"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        rec["note"] = args.note
        if comm.rank == 0:
            _log(f"  {rec['cells']} cells: {rec['cell_steps_per_s'] / 1e6:.2f} M cell-steps/s, "
                 f"shares " + ", ".join(f"{k} {v:.2f}" for k, v in rec["shares"].items()))
        recs.append(rec)
    if comm.rank == 0:
        doc = merge_results(args.out, recs, args.loading_time)
        plot(doc, args.out.with_suffix(".png"))
        for r, p in doc["projection"]["by_ranks"].items():
            _log(f"projection ({r} rank(s), from {p['from_grains']} grains): {p['steps']:.3g} steps, "
                 f"{p['hours']:.2f} h, dominated by {p['dominant']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 630], help="grain counts (multiples of 10)")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2], help="rank counts (launcher mode)")
    ap.add_argument("--steps", type=int, default=300, help="measured steps per assembly")
    ap.add_argument("--warmup", type=int, default=20, help="steps before the measurement")
    ap.add_argument("--loading-time", type=float, default=5e-4, help="T_load of the projected run, s")
    ap.add_argument("--out", type=Path, default=RESULTS / "oedometer.json")
    ap.add_argument("--partition", default="grains", choices=["grains", "graph"],
                    help="cells to ranks: whole grains by step cost (the grains scenes' default) or dolfinx's graph")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per worker (launcher mode)")
    ap.add_argument("--note", default="shared machine: other jobs were running (see cpu_over_wall_per_rank)",
                    help="stored with each measured entry (e.g. 'idle machine')")
    ap.add_argument("--ranks-run", action="store_true", help="measure on this MPI world (worker mode)")
    ap.add_argument("--replot", action="store_true",
                    help="recompute the projection (e.g. for another --loading-time) and redraw the chart")
    args = ap.parse_args(argv)
    bad = [n for n in args.sizes if n <= 0 or n % GRAINS_PER_BLOCK]
    if bad:
        ap.error(f"--sizes must be positive multiples of {GRAINS_PER_BLOCK} (copies of the 10-grain block), got {bad}")
    if args.steps <= 0 or args.warmup < 0 or not args.loading_time > 0:
        ap.error("--steps and --loading-time must be positive, --warmup >= 0")
    if args.replot:
        if not args.out.is_file():
            ap.error(f"--replot: no results file {args.out}")
        plot(merge_results(args.out, [], args.loading_time), args.out.with_suffix(".png"))
        return 0
    if args.ranks_run:
        return run_worker(args)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    for ranks in args.ranks:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--ranks-run", "--sizes", *map(str, args.sizes),
               "--steps", str(args.steps), "--warmup", str(args.warmup), "--loading-time", str(args.loading_time),
               "--out", str(args.out), "--note", args.note, "--partition", args.partition]
        if ranks > 1:
            cmd = [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)] + cmd
        _log(" ".join(cmd))
        proc = subprocess.run(cmd, env=env, timeout=args.timeout)
        if proc.returncode:
            _log(f"oedometer: the {ranks}-rank worker failed (exit {proc.returncode}); other entries are kept")
    return 0


if __name__ == "__main__":
    sys.exit(main())
