"""Weak-scaling projection of the thesis's ch. 7 triaxial (3,158 grains, 10.1 M tetrahedra) on 16,
64 and 256 ranks, from measured per-rank rates and the measured communication volume (issue 19
item 6, second half).

**Measured here (2 ranks).** ``oedometer.py``'s assembly (copies of ``meshes/cluster10.msh``,
813 tetrahedra per grain, J2 grains, the rigid box of :func:`oedometer.box_walls`, Coulomb
contact; built by ``ranks.py``'s :func:`assembly_solver`: whole grains to ranks by the
``grains`` partition, step fixed at 4.33e-10 s) at ``--sizes`` grains, so that the cells per
rank span ~30k-110k. After ``--warmup`` steps, ``--steps`` steps of ``ExplicitSolver.run`` (checks
every 10 steps included) are profiled with :class:`~fem_grains.solver.time.profiling.StepProfile`
and :class:`~fem_grains.solver.time.profiling.CountingComm`; a byte counter inside the
counting proxy reads the buffer specifications of every ``Alltoallv`` / ``Ialltoallv`` made inside
a step. Per rank and per step: the compute CPU time (thread CPU outside MPI calls) of the
internal force, the contact (search and forces), the walls and the update; the bytes and
messages (destinations with a non-zero count) of the halo exchange; its neighbour ranks; every
MPI call. On rank 0 the same assembly's geometry: the grain pairs whose surfaces come within
one mean edge (the contact's reach), and those that cross the rank cut.

**Fit.** Halo bytes per rank per step (the larger of sent and received: a full-duplex link)
against cells per rank, ``B = a n^b`` by least squares in log-log; for compact blocks of whole
grains the surface/volume law gives b = 2/3. The exponent and the residual go in the JSON.

**Per-core rate anchor.** ``benchmarks/results/oedometer_630_now.json`` (idle machine, 630
grains, 512k cells): 1 rank 8.87 M, 2 ranks 13.07 M cell-steps/s. The anchor is the 2-rank rate
per core (6.5 M cell-steps/s), whose cores share memory bandwidth as the cores of a full cluster
node do and whose contact includes the halo's packing; the 1-rank rate is reported beside it.
Ch. 7's grains are elastic, not J2: the internal-force share of the anchor's step is scaled by
the J2 / elastic internal-force ratio measured on the same assembly
(``benchmarks/results/materials.json``, ``j2_yielding_0``, median). The per-cell compute CPU
of the three sizes measured here (loaded machine) checks that the per-cell cost does not
depend on the cells per rank.

**The ch. 7 run.** 10,105,720 tetrahedra, 3,503,151 nodes, 3,158 grains (3,200 cells a grain),
E = 70 GPa, nu = 0.3, rho = 2,500 kg/m^3, an 11 mm x 22 mm specimen, isotropic compression to
100 kPa, then 10 % axial strain (thesis 7.3.1-7.3.2).

* element size: the edge of the regular tetrahedron of the mean cell volume (Eq. 3-5: dt ~ h / c
  at equal mesh quality, as ``oedometer.py``), h = (6 sqrt 2 V_grain / 3,200)^(1/3) with V_grain
  the sphere of the thesis's "typical grain with 1.2 mm diameter" (h = 134 um). That diameter is
  not the mean grain: 3,158 such spheres (2,858 mm^3) exceed the specimen's volume (2,091
  mm^3); the void ratio 0.56 at the onset of the axial loading gives a mean solid volume of
  0.424 mm^3 a grain, a volume-equivalent diameter of 0.93 mm (and 70 voxels of 15.5 um are
  1.09 mm). The 0.93 mm variant (h = 104 um, 1.29 x the steps) is reported beside;
* time step: our ``triaxial`` scene's measured step (``triaxial_default_summary.json``: 7.53e-9
  s, the same E, nu and rho; its h from its 41 spheres of 0.25 mm and 4,330 cells) times
  h_thesis / h_scene;
* loading time: the stages of our ``triaxial`` scene in transit times T = H / c_d (c_d the
  dilatational wave speed, H the specimen height, 22 mm: T = 3.58 us): isotropic ramp 150 T,
  hold 500 T, axial stage 600 T (1,250 T; the scene whose isotropic end was measured
  quasi-static, KE/IE 0.77 %); ``triaxial_3158``'s stages (hold 50 T: 800 T) beside. The
  inertial number of the axial stage, rate d sqrt(rho / p') at 100 kPa, is reported; steps =
  loading time / dt.

**Per rank at N ranks** (one rank a core, cells per rank 10.1 M / N):

* balance: ``fem_grains.meshing.partition``'s cost model (cells + 1.0 surface + 5.0 candidate
  nodes, recursive coordinate bisection of the grain centroids) on a synthetic sample: 3,158
  grain centres of an FCC lattice filling an 11 x 22 mm cylinder (jittered), log-normal
  volume-equivalent diameters (sigma_ln d = ``--sigma-ln-d``), cells a grain proportional to its
  volume (10.1 M in all), surface nodes k cells^(2/3) and candidate nodes a fraction f of them,
  k and f measured on the assembly above. Reported: the most loaded rank's cost over the mean,
  whether :func:`~fem_grains.meshing.partition.grain_partition` would accept it (1.10) or fall
  back to the graph partition (grains cut), grain pairs across rank boundaries and neighbour
  ranks;
* compute = cells of the most loaded rank / per-core rate x (c0 / n + c1) / (c0 / n_a + c1): the
  per-rank compute CPU measured here (walls left out) is c0 + c1 n, a fixed per-step cost c0
  (the Python and array bookkeeping of a step) plus c1 a cell, so that small ranks cost more a
  cell than the anchor's 256k cells a rank;
* halo = messages x latency + bytes / bandwidth. Bytes: the measured bytes per unit area of the
  rank cut (the largest assembly's; the cut of the bisection spans the box's other two extents)
  x the areal density ratio (d h)_here / (d h)_thesis (the surface nodes within a slab ~h of the
  cut: grain surface per volume ~ 1/d, nodes per area ~ 1/h^2) x the most loaded rank's
  interface area (the 2-rank cut, the cylinder's mid-height disk, times the synthetic sample's
  ratio of that rank's cross-rank grain pairs to the 2-rank cut's). The cells^b fit gives a
  second, pessimistic estimate (the fit at the thesis's 2-rank cells x (813 / 3,200)^(1/3) x the
  same pair ratio): its exponent comes from three box shapes that are not self-similar (2x2x2,
  3x2x3, 3x3x3 blocks of 10 grains) and from the smallest one's cut falling between block copies,
  so extrapolating it 45x in cells is not trusted. Messages:
  as built, the position exchange (``SurfaceHalo.start_update``) is one ``Ialltoallv`` that
  carries every rank's rebuild flag to *every* rank (N - 1 messages) plus the force return to
  the neighbours; a neighbourhood exchange (2 messages a neighbour, the flag in one reduction)
  is reported beside;
* reductions = the measured reductions per step x log2 N x latency (plus, in the isotropic
  stage, the servo's one reduction per step);
* membrane: the thesis's membrane (triangles of 0.7 x the grains' element size, as our scene)
  at the per-node cost measured in the same run as the grains (``triaxial_membrane_cost.json``,
  in grain cell-steps per membrane node-step). As built, the membrane is replicated on every
  rank and refuses more than one rank; the projection charges it divided over the ranks (the
  design a cluster run needs) and reports the replicated cost beside;
* networks: HDR InfiniBand (1.5 us, 12 GB/s a link) and 10 GbE (25 us, 1.1 GB/s), the link
  shared by ``--ranks-per-node`` ranks (all halo traffic taken as off-node: pessimistic where
  neighbours share a node);
* memory per rank: ``benchmarks/results/memory.json``'s per-rank peak against owned cells
  (``distributed`` path), a linear fit a + b n.

Output: ``benchmarks/results/weak_scaling.json`` and ``.png``: the measurements, the fit, the
assumptions and, per network and N, hours to solution, parallel efficiency against 2 ranks and
what dominates the step.

Usage::

    python benchmarks/weak_scaling.py [--sizes 80 180 270] [--steps 150] [--warmup 10]
    python benchmarks/weak_scaling.py --project-only     # recompute the projection from the JSON

Timings on a shared machine are upper bounds: read the counts (bytes, messages, calls) and the
per-cell compute CPU ratios; the absolute rate is the idle anchor's.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time
import tomllib
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TREE = HERE.parent
RESULTS = HERE / "results"

# thesis ch. 7.3.1-7.3.2 (specimen, mesh, material); ch. 3.3.1 and 4.3.1 (the wall times it gives)
CH7 = dict(cells=10_105_720, nodes=3_503_151, grains=3158, E=70e9, nu=0.3, rho=2500.0, diameter=11e-3,
           height=22e-3, axial_strain=0.10, confining_pressure=100e3, void_ratio=0.56, d_typical=1.2e-3,
           voxel=15.5e-6, voxels_across=70)
THESIS_WALL_TIMES = {
    "ch3_oedometer": {"cells": 1_900_000, "grains": 630, "hours": 13.5, "machine": "Dell Precision T7610",
                      "quote": "The analysis took 13.5hrs (running on DELL Precision T7610). For a full size "
                               "sample ... the simulation is expected to take approximately 6 days."},
    "ch3_full_size_estimate": {"hours": 6 * 24.0},
    "ch4_fcc_triaxial": {"cells": 16_197_200, "nodes": 4_099_372, "grains": 2000, "hours": 24.0,
                         "machine": "Dell Precision T7610",
                         "quote": "The full simulation took approximately 24 hrs running on DELL Precision T7610."},
    "ch7_triaxial": {"hours": None, "note": "no wall time given for ch. 7"},
}
RANKS = (2, 16, 64, 256)
NETWORKS = {"hdr_infiniband": {"latency_s": 1.5e-6, "bandwidth_B_per_s": 12e9},
            "10GbE": {"latency_s": 25e-6, "bandwidth_B_per_s": 1.1e9}}
MEMBRANE_ELEMENT_RATIO = 0.7  # membrane element size / grain element size (workflow/triaxial.py default)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ============================================================================ worker (MPI)
class ByteCounter:
    """Sits inside a :class:`CountingComm` (as its communicator) and reads the buffer
    specifications ``[buf, counts]`` of every ``Alltoallv`` / ``Ialltoallv`` made while the proxy
    books a step phase: bytes sent and received (other ranks only), messages (destinations with a
    non-zero count) and payload messages (more than the one rebuild-flag double)."""

    def __init__(self, counting):
        self._inner = counting._comm
        self._counting = counting
        counting._comm = self
        self.reset()

    def reset(self) -> None:
        self.sent = defaultdict(int)
        self.received = defaultdict(int)
        self.messages = defaultdict(int)
        self.payload_messages = defaultdict(int)
        self.calls = defaultdict(int)
        self.destinations: set[int] = set()

    def _book(self, name: str, send, recv) -> None:
        if self._counting.phase == "outside_step":
            return
        me = self._inner.rank
        sc, rc = np.asarray(send[1], np.int64), np.asarray(recv[1], np.int64)
        other = np.arange(len(sc)) != me
        isz = np.asarray(send[0]).dtype.itemsize
        self.sent[name] += int(sc[other].sum()) * isz
        self.received[name] += int(rc[other].sum()) * isz
        self.messages[name] += int(np.count_nonzero(sc[other]))
        self.payload_messages[name] += int(np.count_nonzero(sc[other] > 1))
        self.calls[name] += 1
        self.destinations.update(int(q) for q in np.flatnonzero((sc > 1) & other))

    def Alltoallv(self, send, recv, *a, **k):
        self._book("Alltoallv", send, recv)
        return self._inner.Alltoallv(send, recv, *a, **k)

    def Ialltoallv(self, send, recv, *a, **k):
        self._book("Ialltoallv", send, recv)
        return self._inner.Ialltoallv(send, recv, *a, **k)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def assembly_geometry(n_grains: int, n_parts: int) -> dict:
    """Rank 0: the assembly's per-grain costs (partition's model), its grain pairs within one mean
    edge and those crossing the ``grains`` partition's cut."""
    from scipy.spatial import cKDTree

    import oedometer as oe
    from fem_grains.meshing.partition import body_costs, exterior_nodes, grain_partition

    x, cells, body = oe.assembly_arrays(n_grains)
    dest = grain_partition(x, cells, body, n_parts)
    bc = body_costs(x, cells, body)
    ids, first = np.unique(body, return_index=True)
    part = dest[first] if dest is not None else np.zeros(len(ids), np.int32)
    reach = float(np.linalg.norm(x[cells[:, 1]] - x[cells[:, 0]], axis=1).mean())  # body_costs' default
    node_body = np.full(len(x), -1, np.int64)
    node_body[cells.ravel()] = np.repeat(np.searchsorted(ids, body), 4)
    surf = exterior_nodes(cells)
    pairs = cKDTree(x[surf]).query_pairs(reach, output_type="ndarray")
    b = node_body[surf][pairs]
    b = np.sort(b[b[:, 0] != b[:, 1]], axis=1)
    gp = np.unique(b, axis=0) if len(b) else np.zeros((0, 2), np.int64)
    cross = part[gp[:, 0]] != part[gp[:, 1]]
    # the bisection's first cut: normal to the longest extent of the grain centroids; its plane
    # spans the box's other two extents
    axis = int(np.argmax(bc.centroid.max(axis=0) - bc.centroid.min(axis=0)))
    ext = x.max(axis=0) - x.min(axis=0)
    p = x[cells]
    vol = float(np.abs(np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])).sum()
                / 6.0)
    return {"cut_axis": axis, "cut_area_m2": float(np.prod(np.delete(ext, axis))),
            "volume_m3": vol, "h_mean_m": h_regular(vol / len(cells)),
            "grain_diameter_m": (6.0 * vol / len(ids) / math.pi) ** (1.0 / 3.0),
            "grains": int(len(ids)), "cells": int(len(cells)), "reach_m": reach,
            "cells_per_grain": float(len(cells) / len(ids)),
            "grain_pairs": int(len(gp)), "cross_rank_grain_pairs": int(cross.sum()),
            "grains_on_cut": int(len(np.unique(gp[cross]))),
            "pairs_per_grain": float(2 * len(gp) / len(ids)),
            "surface_nodes": int(bc.surface.sum()), "candidate_nodes": int(bc.candidates.sum()),
            # surface nodes ~ k cells^(2/3) per grain; candidates a fraction of the surface
            "surface_k": float(np.median(bc.surface / bc.cells ** (2.0 / 3.0))),
            "candidate_fraction": float(bc.candidates.sum() / max(bc.surface.sum(), 1)),
            "cells_per_part": np.bincount(part, bc.cells, minlength=n_parts).tolist(),
            "extent_m": (x.max(axis=0) - x.min(axis=0)).tolist()}


def worker(args) -> None:
    import fem_grains  # noqa: F401
    from mpi4py import MPI

    sys.path.insert(0, str(HERE))
    import ranks as rk
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.time import profiling as prof

    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    solver, counter, t_read, n_grains = rk.assembly_solver(comm, args.grains, "grains")
    # ranks.py fixes the step at 4.33e-10 s without the contact mass, above the mesh's own critical
    # step (3.3e-10 s): stable for its 10 steps, not for these. The solver's own step instead (the
    # oedometer benchmark's: contact mass ratio 0.25, 0.9 of the critical step with the penalty).
    solver.settings = dataclasses.replace(solver.settings, contact_mass_ratio=0.25)
    solver.prepare()
    setup_s = time.perf_counter() - t0
    counted = ByteCounter(counter)
    profile = prof.StepProfile(solver, counter)
    solver.run(args.warmup * solver.dt * 0.999, n_records=1, progress=False)
    counted.reset()
    c0 = time.process_time()
    st = rk._measure(comm, prof, solver, profile, "loading (open contacts, oedometer.py's assembly)", args.steps)
    cpu_s = time.process_time() - c0
    steps = profile.steps
    contact = next(p for p in solver.interactions if isinstance(p, BodyContact))
    halo = contact.halo
    mine = {"bytes_sent_per_step": {k: v / steps for k, v in counted.sent.items()},
            "bytes_received_per_step": {k: v / steps for k, v in counted.received.items()},
            "messages_per_step": {k: v / steps for k, v in counted.messages.items()},
            "payload_messages_per_step": {k: v / steps for k, v in counted.payload_messages.items()},
            "exchange_calls_per_step": {k: v / steps for k, v in counted.calls.items()},
            "neighbour_ranks": sorted(counted.destinations),
            "halo_nodes_served": int(halo._send_counts.sum()), "halo_nodes_received": int(halo._recv_counts.sum()),
            "process_cpu_s": cpu_s, "setup_s": setup_s}
    n_cells = solver.model.n_global_cells()  # collective
    per_rank = comm.gather(mine, root=0)
    if comm.rank:
        return
    for r, extra in zip(st["per_rank"], per_rank):
        r.update(extra)
    out = {"grains": n_grains, "ranks": comm.size, "cells": n_cells, "dt": solver.dt,
           "steps": steps, "warmup_steps": args.warmup, "mesh_read_s": t_read, "stage": st,
           "dt_critical_mesh": solver.stable.dt_mesh, "dt_critical_contact": solver.stable.dt_contact,
           "contact_added_mass_fraction": solver.contact_added_mass,
           "geometry": assembly_geometry(args.grains, comm.size)}
    Path(args.part).write_text(json.dumps(out, indent=1, default=float))


def run_size(args, n_grains: int) -> dict:
    import ranks as rk

    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(TREE))
    cmd = [sys.executable, __file__, "--worker", "--grains", str(n_grains), "--steps", str(args.steps),
           "--warmup", str(args.warmup)]
    return rk.launch_worker(cmd, env, args.ranks)


# ============================================================================ measured summary
def summarise(run: dict) -> dict:
    """Per rank of one measured size: cells, compute CPU split, halo bytes / messages, calls."""
    rows = []
    for r in run["stage"]["per_rank"]:
        ph = r["phases"]
        cpu = "compute_cpu_s_per_step"
        contact = ph.get("apply:contact", {}).get(cpu, 0.0)
        walls = sum(v[cpu] for k, v in ph.items() if k.startswith(("apply:", "prescribe:")) and k != "apply:contact")
        split = {"internal_force": ph.get("internal_force", {}).get(cpu, 0.0), "contact": contact, "walls": walls,
                 "update_and_rest": ph.get("update_and_rest", {}).get(cpu, 0.0)}
        sent = sum(r["bytes_sent_per_step"].values())
        recv = sum(r["bytes_received_per_step"].values())
        calls = r["mpi_calls_per_step"]
        reductions = sum(v for k, v in calls.items() if k.lower().endswith("allreduce") or k.lower() == "reduce")
        rows.append({"cells": r["work"]["cells"], "compute_cpu_s_per_step": r[cpu], "compute_cpu_split_s_per_step": split,
                     "compute_cpu_ns_per_cell_step": 1e9 * r[cpu] / r["work"]["cells"],
                     "halo_bytes_sent_per_step": sent, "halo_bytes_received_per_step": recv,
                     "halo_bytes_per_step": max(sent, recv),
                     "halo_messages_per_step": sum(r["messages_per_step"].values()),
                     "halo_payload_messages_per_step": sum(r["payload_messages_per_step"].values()),
                     "neighbour_ranks": len(r["neighbour_ranks"]),
                     "halo_nodes_served": r["halo_nodes_served"], "halo_nodes_received": r["halo_nodes_received"],
                     "reductions_per_step": reductions, "mpi_calls_per_step": calls,
                     "wall_s_per_step": r["step_s"], "cpu_over_wall": r["process_cpu_s"] / max(r["wall_s"], 1e-300),
                     "work": r["work"]})
    g = run["geometry"]
    top = max(r["halo_bytes_per_step"] for r in rows)
    return {"grains": run["grains"], "cells": run["cells"], "steps": run["steps"], "load_before": run["load_before"],
            "load_after": run["load_after"], "per_rank": rows, "geometry": g,
            "halo_bytes_per_cut_area_max_rank": top / g["cut_area_m2"],
            "halo_bytes_per_cross_pair_max_rank": top / max(g["cross_rank_grain_pairs"], 1)}


def fit_power(n, y) -> dict:
    """y = a n^b by least squares in log-log; residual as rms and max of |log(y / fit)|."""
    ln, ly = np.log(np.asarray(n, float)), np.log(np.asarray(y, float))
    b, la = np.polyfit(ln, ly, 1)
    res = ly - (la + b * ln)
    return {"a": float(math.exp(la)), "b": float(b), "rms_log_residual": float(np.sqrt(np.mean(res ** 2))),
            "max_rel_residual": float(np.max(np.abs(np.expm1(res)))), "points": len(ln)}


# ============================================================================ synthetic ch. 7 sample
def synthetic_sample(geo: dict, sigma_ln_d: float, seed: int = 1) -> dict:
    """3,158 grains in the 11 x 22 mm cylinder: centres of a jittered FCC lattice, log-normal
    volume-equivalent diameters, per-grain cells / surface / candidate nodes (module docstring)."""
    from fem_grains.meshing.packings import cylinder_fcc_sites

    n = CH7["grains"]
    pos, rc, hc = cylinder_fcc_sites(n, 1.0, aspect=CH7["height"] / CH7["diameter"])
    rng = np.random.default_rng(seed)
    pos = pos[np.sort(rng.choice(len(pos), n, replace=False))]
    scale = 0.5 * CH7["diameter"] / rc
    spacing = 2.0 * scale  # nearest-neighbour distance of the lattice (unit spheres scaled)
    pos = pos * scale + rng.normal(0.0, 0.05 * spacing, pos.shape)
    d = np.exp(rng.normal(0.0, sigma_ln_d, n))
    cells = CH7["cells"] * d ** 3 / np.sum(d ** 3)
    surface = geo["surface_k"] * cells ** (2.0 / 3.0)
    cand = geo["candidate_fraction"] * surface
    from scipy.spatial import cKDTree

    pairs = cKDTree(pos).query_pairs(1.2 * spacing, output_type="ndarray")
    return {"centroid": pos, "cells": cells, "surface": surface, "candidates": cand, "pairs": pairs,
            "pairs_per_grain": 2 * len(pairs) / n}


def partition_sample(sample: dict, n_parts: int) -> dict:
    """The ``grains`` partition's bisection of the synthetic sample into ``n_parts`` ranks."""
    from fem_grains.meshing import partition as pt

    cost = sample["cells"] + pt.SURFACE_WEIGHT * sample["surface"] + pt.CANDIDATE_WEIGHT * sample["candidates"]
    part = np.zeros(len(cost), np.int32)
    pt._bisect(np.arange(len(cost)), sample["centroid"], cost, n_parts, 0, part)
    load = np.bincount(part, cost, minlength=n_parts)
    cells = np.bincount(part, sample["cells"], minlength=n_parts)
    p = sample["pairs"]
    a, b = part[p[:, 0]], part[p[:, 1]]
    cross = a != b
    cross_per_rank = np.bincount(a[cross], minlength=n_parts) + np.bincount(b[cross], minlength=n_parts)
    nb = [set() for _ in range(n_parts)]
    for i, j in zip(a[cross], b[cross]):
        nb[i].add(int(j))
        nb[j].add(int(i))
    n_nb = np.array([len(s) for s in nb])
    worst = int(np.argmax(load))
    grains = np.bincount(part, minlength=n_parts)
    return {"ranks": n_parts, "grains_per_rank_mean": float(len(cost) / n_parts),
            "grains_per_rank_min_max": [int(grains.min()), int(grains.max())],
            "cost_imbalance": float(load.max() / load.mean()), "cells_imbalance": float(cells.max() / cells.mean()),
            "accepted_by_grain_partition": bool(load.max() <= pt.MAX_IMBALANCE * load.mean()),
            "cells_on_most_loaded_rank": float(cells[worst]), "cells_max": float(cells.max()),
            "cross_pairs_per_rank_max": int(cross_per_rank.max()), "cross_pairs_per_rank_mean": float(cross_per_rank.mean()),
            "cross_pairs_of_most_loaded_rank": int(cross_per_rank[worst]),
            "neighbour_ranks_max": int(n_nb.max()), "neighbour_ranks_mean": float(n_nb.mean())}


# ============================================================================ projection
def _scene(name: str) -> dict:
    return tomllib.loads((TREE / "fem_grains" / "scenes" / f"{name}.toml").read_text())


def _json(name: str) -> dict:
    return json.loads((RESULTS / name).read_text())


def wave_speed(E: float, nu: float, rho: float) -> float:
    """Dilatational wave speed sqrt((lambda + 2 mu) / rho), m/s (Eq. 3-5)."""
    return math.sqrt(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)) / rho)


def h_regular(v_cell: float) -> float:
    """Edge of the regular tetrahedron of volume ``v_cell`` (m)."""
    return (6.0 * math.sqrt(2.0) * v_cell) ** (1.0 / 3.0)


def time_step_and_loading() -> dict:
    """The thesis's element size, step, transit time and loading time (module docstring)."""
    from fem_grains.units import to_si

    tri = _json("triaxial_default_summary.json")
    sc = _scene("triaxial")
    R = to_si(sc["sample"]["grain_radius"])
    h_scene = h_regular(tri["n_grains"] * 4.0 / 3.0 * math.pi * R ** 3 / tri["n_cells"])
    cpg = CH7["cells"] / CH7["grains"]
    v_spec = math.pi * (CH7["diameter"] / 2) ** 2 * CH7["height"]
    v_grain_typ = math.pi / 6.0 * CH7["d_typical"] ** 3
    v_grain_e = v_spec / (1.0 + CH7["void_ratio"]) / CH7["grains"]
    d_e = (6.0 * v_grain_e / math.pi) ** (1.0 / 3.0)
    c = wave_speed(CH7["E"], CH7["nu"], CH7["rho"])
    T = CH7["height"] / c
    out = {"scene": {"dt_s": tri["solver"]["dt"], "n_cells": tri["n_cells"], "n_grains": tri["n_grains"],
                     "grain_radius_m": R, "h_m": h_scene, "dt_over_h_over_c": tri["solver"]["dt"] / (h_scene / c),
                     "limits": {k: tri["solver"][k] for k in ("dt_critical_mesh", "dt_critical_contact",
                                                             "contact_mass_ratio")}},
           "wave_speed_m_per_s": c, "transit_time_s": T, "cells_per_grain": cpg,
           "grain_volume_check": {"specimen_volume_m3": v_spec,
                                  "volume_of_3158_spheres_of_1.2mm_m3": CH7["grains"] * v_grain_typ,
                                  "mean_solid_volume_per_grain_from_void_ratio_m3": v_grain_e,
                                  "volume_equivalent_diameter_m": d_e,
                                  "70_voxels_m": CH7["voxels_across"] * CH7["voxel"]},
           "variants": {}}
    for name, d in (("d_1.2mm", CH7["d_typical"]), ("d_from_void_ratio", d_e)):
        h = h_regular(math.pi / 6.0 * d ** 3 / cpg)
        out["variants"][name] = {"d_m": d, "h_m": h, "dt_s": tri["solver"]["dt"] * h / h_scene}
    out["dt_s"] = out["variants"]["d_1.2mm"]["dt_s"]
    out["h_m"] = out["variants"]["d_1.2mm"]["h_m"]
    stages = {}
    for name in ("triaxial", "triaxial_3158"):
        ld = _scene(name)["loading"]
        stages[name] = {k: float(ld[k]) for k in ("iso_periods", "hold_periods", "shear_periods")}
        stages[name]["total_periods"] = sum(stages[name].values())
    out["stages_in_transit_times"] = stages
    per = stages["triaxial"]
    out["loading_periods"] = per["total_periods"]
    out["loading_time_s"] = per["total_periods"] * T
    out["isotropic_fraction_of_steps"] = (per["iso_periods"] + per["hold_periods"]) / per["total_periods"]
    rate = CH7["axial_strain"] / (per["shear_periods"] * T)
    out["axial_strain_rate_per_s"] = rate
    out["inertial_number_axial_stage"] = rate * CH7["d_typical"] * math.sqrt(CH7["rho"] / CH7["confining_pressure"])
    out["steps"] = out["loading_time_s"] / out["dt_s"]
    out["steps_variants"] = {
        "triaxial_3158_stages": stages["triaxial_3158"]["total_periods"] * T / out["dt_s"],
        "d_from_void_ratio": out["loading_time_s"] / out["variants"]["d_from_void_ratio"]["dt_s"]}
    return out


def rate_anchor() -> dict:
    """Per-core cell-step rate of the idle 630-grain runs, J2 and scaled to elastic grains."""
    oed = _json("oedometer_630_now.json")["runs"]
    one, two = oed["grains=630,ranks=1"], oed["grains=630,ranks=2"]
    mat = _json("materials.json")["internal_force"]["cases"]["j2_yielding_0"]
    ratio = mat["ratio_to_elastic_median"]  # J2 rate / elastic rate, same mesh, same run
    share = two["shares"]["internal_force"]
    per_core_j2 = two["cell_steps_per_s"] / 2
    per_core_el = per_core_j2 / (1.0 - share + share * ratio)
    return {"source": "benchmarks/results/oedometer_630_now.json (idle machine), materials.json",
            "rate_1_rank": one["cell_steps_per_s"], "rate_2_ranks": two["cell_steps_per_s"],
            "per_core_rate_j2": per_core_j2, "internal_force_share_2_ranks": share,
            "j2_over_elastic_internal_force_rate": ratio, "per_core_rate_elastic": per_core_el,
            "used": "per_core_rate_elastic (2-rank rate per core, internal force scaled to elastic grains)"}


def memory_model() -> dict:
    mem = _json("memory.json")
    n, peak = [], []
    for r in mem["runs"]:
        if r["path"] == "distributed":
            for p in r["per_rank"]:
                n.append(p["owned_cells"])
                peak.append(p["peak_bytes"])
    b, a = np.polyfit(np.asarray(n, float), np.asarray(peak, float), 1)
    return {"source": "benchmarks/results/memory.json (path distributed)", "fixed_bytes": float(a),
            "bytes_per_cell": float(b), "points": len(n)}


def membrane_model(h_grain: float) -> dict:
    """The thesis's membrane (nodes from its area and element size) and its per-node cost, in grain
    cell-steps, from the same-run CPU split of ``triaxial_membrane_cost.json``."""
    mc = _json("triaxial_membrane_cost.json")["after"]
    mem = mc["parts"]["membrane_apply"]["cpu_us_per_step"]
    rest = mc["step_cpu_us"] - mem
    cells_per_node = mem / rest * mc["n_cells"] / mc["membrane_nodes"]
    h_m = MEMBRANE_ELEMENT_RATIO * h_grain
    area = math.pi * CH7["diameter"] * CH7["height"]
    nodes = area / (math.sqrt(3.0) / 2.0 * h_m ** 2)
    return {"source": "benchmarks/results/triaxial_membrane_cost.json (after)", "element_size_m": h_m,
            "nodes": nodes, "cell_steps_per_node_step": cells_per_node,
            "equivalent_cells": nodes * cells_per_node}


def project(measured: list[dict], ranks_per_node: int, sigma_ln_d: float) -> dict:
    ts = time_step_and_loading()
    anchor = rate_anchor()
    rate = anchor["per_core_rate_elastic"]
    memm = memory_model()
    geo = measured[-1]["geometry"]
    cpg_here = np.mean([m["geometry"]["cells_per_grain"] for m in measured])
    # halo bytes per unit of cut area: the surface nodes within a slab ~h of the cut, whose areal
    # density is (grain surface per volume ~ 1/d) x h / h^2 ~ 1/(d h)
    per_area = [m["halo_bytes_per_cut_area_max_rank"] for m in measured]
    b_area = float(per_area[int(np.argmax([m["cells"] for m in measured]))])  # the largest assembly's
    fit_area = fit_power([m["geometry"]["cut_area_m2"] for m in measured],
                         [max(r["halo_bytes_per_step"] for r in m["per_rank"]) for m in measured])
    # per-rank compute CPU per step (walls left out: the oedometer box's) = c0 + c1 cells: the
    # fixed per-step cost c0 raises the per-cell cost of small ranks; it scales the anchor's rate
    cn = [r["cells"] for m in measured for r in m["per_rank"]]
    cc = [r["compute_cpu_s_per_step"] - r["compute_cpu_split_s_per_step"]["walls"] for m in measured for r in m["per_rank"]]
    c1, c0 = (float(v) for v in np.polyfit(np.asarray(cn, float), np.asarray(cc, float), 1))
    n_anchor = _json("oedometer_630_now.json")["runs"]["grains=630,ranks=2"]["cells"] / 2

    def size_factor(n: float) -> float:
        """Per-cell cost at n cells per rank over that at the anchor's cells per rank."""
        return (c0 / n + c1) / (c0 / n_anchor + c1)
    dh_here = float(np.mean([m["geometry"]["grain_diameter_m"] * m["geometry"]["h_mean_m"] for m in measured]))
    density_scale = dh_here / (CH7["d_typical"] * ts["h_m"])
    area_2 = math.pi * (CH7["diameter"] / 2) ** 2  # the first bisection of a 2:1 cylinder: its mid-height disk
    pts = [(r["cells"], r["halo_bytes_per_step"]) for m in measured for r in m["per_rank"]]
    fit = fit_power(*zip(*pts))
    fit_max = fit_power([m["cells"] / 2 for m in measured], [max(r["halo_bytes_per_step"] for r in m["per_rank"])
                                                             for m in measured])
    red = float(np.mean([max(r["reductions_per_step"] for r in m["per_rank"]) for m in measured]))
    sample = synthetic_sample(geo, sigma_ln_d)
    parts = {n: partition_sample(sample, n) for n in RANKS}
    memb = membrane_model(ts["h_m"])
    out = {"assumptions": {"ranks_per_node": ranks_per_node, "networks": NETWORKS, "sigma_ln_d": sigma_ln_d,
                           "halo_bytes_per_cut_area_measured_B_per_m2": per_area,
                           "halo_bytes_per_cut_area_used_B_per_m2": b_area,
                           "halo_density_scale_d_h": density_scale, "cut_area_2_ranks_m2": area_2,
                           "reductions_per_step_measured": red,
                           "servo_reductions_per_step_isotropic": 1.0,
                           "note": ("per rank: compute = cells of the most loaded rank / per-core rate; halo = "
                                    "messages x latency + bytes / (link bandwidth / ranks per node); reductions = "
                                    "count x log2 N x latency; membrane divided over the ranks (as built it is "
                                    "replicated and refuses > 1 rank); all halo traffic taken as off-node")},
           "time_step_and_loading": ts, "rate_anchor": anchor, "memory_model": memm, "membrane": memb,
           "halo_fit_all_ranks": fit, "halo_fit_max_rank": fit_max, "halo_fit_vs_cut_area": fit_area,
           "compute_cpu_model": {"fixed_s_per_step": c0, "s_per_cell_step": c1, "anchor_cells_per_rank": n_anchor,
                                 "note": "per-rank compute CPU (walls out) = c0 + c1 cells, 6 rank-points, loaded "
                                         "machine; the anchor's rate times (c0/n + c1)/(c0/n_anchor + c1)"},
           "synthetic_sample": {"grains": CH7["grains"], "pairs_per_grain": sample["pairs_per_grain"],
                                "first_cut_axis": int(np.argmax(np.ptp(sample["centroid"], axis=0)))},
           "partition": {str(n): parts[n] for n in RANKS}, "by_network": {}}
    steps = ts["steps"]
    iso = ts["isotropic_fraction_of_steps"]
    cross2 = parts[2]["cross_pairs_of_most_loaded_rank"]
    for net, nw in NETWORKS.items():
        lat, bw = nw["latency_s"], nw["bandwidth_B_per_s"] / ranks_per_node
        rows = {}
        for n in RANKS:
            p = parts[n]
            f_size = size_factor(p["cells_on_most_loaded_rank"])
            compute = p["cells_on_most_loaded_rank"] / rate * f_size
            # the most loaded rank's interface area: the 2-rank disk x its cross-rank grain pairs over
            # the 2-rank cut's (synthetic sample: pairs per unit of cut area uniform)
            area_n = area_2 * p["cross_pairs_of_most_loaded_rank"] / max(cross2, 1)
            nbytes = b_area * density_scale * area_n
            nbytes_fit = fit_max["a"] * (CH7["cells"] / 2) ** fit_max["b"] * (cpg_here / ts["cells_per_grain"]) ** (
                1.0 / 3.0) * p["cross_pairs_of_most_loaded_rank"] / max(cross2, 1)
            nb = p["neighbour_ranks_max"]
            msgs_built, msgs_nbhd = (n - 1) + nb, 2 * nb
            log2n = math.log2(n)
            reductions = (red + iso * 1.0) * log2n * lat
            membrane = memb["equivalent_cells"] / n / rate
            membrane_replicated = memb["equivalent_cells"] / rate
            parts_s = {"compute": compute, "membrane": membrane, "halo_latency": msgs_built * lat,
                       "halo_bandwidth": nbytes / bw, "reductions": reductions}
            step = sum(parts_s.values())
            step_nbhd = step - msgs_built * lat + msgs_nbhd * lat + log2n * lat
            step_repl = step - membrane + membrane_replicated + 2 * (3 * 8 * memb["nodes"]) / bw
            mem_rank = memm["fixed_bytes"] + memm["bytes_per_cell"] * p["cells_max"]
            rows[str(n)] = {"cells_per_rank_mean": CH7["cells"] / n, "grains_per_rank_mean": CH7["grains"] / n,
                            "per_cell_cost_factor_vs_anchor": f_size,
                            "hours_without_fixed_step_cost": steps * (step - compute + compute / f_size) / 3600.0,
                            "s_per_step": parts_s, "step_s": step, "hours": steps * step / 3600.0,
                            "dominant": max(parts_s, key=parts_s.get),
                            "largest_besides_compute": max((k for k in parts_s if k != "compute"), key=parts_s.get),
                            "shares": {k: v / step for k, v in parts_s.items()},
                            "interface_area_m2": area_n,
                            "halo_bytes_per_step": nbytes, "halo_bytes_per_step_from_fit": nbytes_fit,
                            "hours_with_halo_from_fit": steps * (step - nbytes / bw + nbytes_fit / bw) / 3600.0,
                            "halo_messages_per_step_as_built": msgs_built, "halo_messages_per_step_neighbourhood": msgs_nbhd,
                            "hours_neighbourhood_exchange": steps * step_nbhd / 3600.0,
                            "hours_membrane_replicated": steps * step_repl / 3600.0,
                            "hours_triaxial_3158_stages": ts["steps_variants"]["triaxial_3158_stages"] * step / 3600.0,
                            "hours_d_from_void_ratio": ts["steps_variants"]["d_from_void_ratio"] * step / 3600.0,
                            "memory_per_rank_bytes": mem_rank, "memory_per_node_bytes": mem_rank * min(n, ranks_per_node)}
        t2 = rows["2"]["step_s"]
        for n in RANKS:
            rows[str(n)]["efficiency_vs_2"] = 2 * t2 / (n * rows[str(n)]["step_s"])
        out["by_network"][net] = rows
    return out


# ============================================================================ chart
def plot(data: dict, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meas, pr = data["measured"], data["projection"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    ax = axes[0]
    n = np.array([r["cells"] for m in meas for r in m["per_rank"]], float)
    y = np.array([r["halo_bytes_per_step"] for m in meas for r in m["per_rank"]], float)
    ax.loglog(n, y, "o", label="measured, each rank (2 ranks)")
    f = pr["halo_fit_all_ranks"]
    nn = np.geomspace(n.min() * 0.8, n.max() * 1.25, 50)
    ax.loglog(nn, f["a"] * nn ** f["b"], "-", label=f"fit a n^{f['b']:.2f} (rms log res {f['rms_log_residual']:.2f})")
    ax.loglog(nn, f["a"] * nn[0] ** f["b"] * (nn / nn[0]) ** (2 / 3), ":", color="gray", label="n^(2/3)")
    ax.set_xlabel("cells per rank")
    ax.set_ylabel("halo bytes per step (max of sent, received)")
    ax.set_title("measured halo volume against cells per rank")
    ax.legend(fontsize=8)
    ax = axes[1]
    colors = {"compute": "#4477aa", "membrane": "#228833", "halo_latency": "#ee6677", "halo_bandwidth": "#ccbb44",
              "reductions": "#aa3377"}
    labels, x = [], 0.0
    for net, rows in pr["by_network"].items():
        for nr, row in rows.items():
            bottom = 0.0
            for k, v in row["shares"].items():
                ax.bar(x, 100 * v, bottom=100 * bottom, color=colors[k], width=0.8,
                       label=k if x == 0 else None)
                bottom += v
            ax.text(x, 101, f"{1e3 * row['step_s']:.3g}\nms", ha="center", va="bottom", fontsize=6)
            labels.append((x, f"{nr}\n{net.split('_')[0][:5]}"))
            x += 1
        x += 0.6
    ax.set_ylim(0, 118)
    ax.set_xticks([p for p, _ in labels], [t for _, t in labels], fontsize=7)
    ax.set_ylabel("% of the step (most loaded rank); step time above")
    ax.set_title("projected step of the ch. 7 run, by part (ranks, network)")
    ax.legend(fontsize=7, loc="lower left")
    ax = axes[2]
    for net, rows in pr["by_network"].items():
        ks = [int(k) for k in rows]
        ax.loglog(ks, [rows[str(k)]["hours"] for k in ks], "o-", label=f"{net}")
        ax.loglog(ks, [rows[str(k)]["hours_neighbourhood_exchange"] for k in ks], "x--",
                  label=f"{net}, neighbourhood exchange")
    ax.axhline(24.0, color="k", ls=":", lw=0.8)
    ax.text(2.1, 26, "thesis ch. 4.3: 16.2 M elements, 24 h (T7610)", fontsize=7)
    ax.axhline(144.0, color="k", ls="--", lw=0.8)
    ax.text(2.1, 155, "thesis ch. 3: 'full size sample' ~6 days (estimate)", fontsize=7)
    ax.set_xlabel("ranks (one a core)")
    ax.set_ylabel("hours to solution")
    ax.set_title(f"ch. 7 triaxial, {pr['time_step_and_loading']['steps']:.3g} steps")
    ax.legend(fontsize=7)
    fig.suptitle(f"weak scaling of the ch. 7 triaxial (10.1 M tets, 3,158 grains) from 2-rank measurements "
                 f"(load {data['load_average'][0]:.0f}-{data['load_average'][1]:.0f})", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--part")
    ap.add_argument("--grains", type=int, default=80)
    ap.add_argument("--sizes", nargs="+", type=int, default=[80, 180, 270],
                    help="assemblies (grains; multiples of 10 filling oedometer.py's block grid)")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--ranks-per-node", type=int, default=16)
    ap.add_argument("--sigma-ln-d", type=float, default=0.25, help="log-normal spread of the synthetic grain sizes")
    ap.add_argument("--project-only", action="store_true", help="reuse the measurements in --out")
    ap.add_argument("--out", default=str(RESULTS / "weak_scaling.json"))
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    sys.path.insert(0, str(TREE))
    sys.path.insert(0, str(HERE))
    out = Path(args.out)
    if args.project_only:
        data = json.loads(out.read_text())
    else:
        load0 = os.getloadavg()
        runs = []
        for g in args.sizes:
            _log(f"--- {g} grains on {args.ranks} ranks")
            runs.append(run_size(args, g))
        data = {"benchmark": "weak_scaling", "description": __doc__.split("\n\n")[0],
                "updated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "machine": {"node": platform.node(), "processor": platform.processor(), "cpu_count": os.cpu_count()},
                "load_average": [load0[0], os.getloadavg()[0]], "steps": args.steps, "warmup": args.warmup,
                "raw": runs, "measured": [summarise(r) for r in runs]}
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(data, indent=1, default=float))  # the measurements, before projecting
    data["projection"] = project(data["measured"], args.ranks_per_node, args.sigma_ln_d)
    data["thesis_wall_times"] = THESIS_WALL_TIMES
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1, default=float))
    plot(data, out.with_suffix(".png"))
    for net, rows in data["projection"]["by_network"].items():
        for n, row in rows.items():
            print(f"{net:15s} N={n:>3s}: {row['hours']:8.2f} h  eff {row['efficiency_vs_2']:.2f}  "
                  f"dominant {row['dominant']}  mem/rank {row['memory_per_rank_bytes'] / 1e9:.2f} GB")


if __name__ == "__main__":
    main()
