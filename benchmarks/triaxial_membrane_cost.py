"""The membrane's share of the explicit step in the ``triaxial`` scene (issue 14, item 5).

Builds the shipped ``triaxial`` scene (or one with ``--set`` overrides), runs ``--warm`` steps
so that the membrane presses on the grains, then times ``--steps`` more steps and, inside them,
every part of the membrane's ``apply`` hook (its force kernel, its central-difference update,
the close of the step's work, its contact with the grains, the rest: gathers, rims, checks)
against the grains' own parts (internal forces, grain-grain contact, platens). Times are CPU
seconds of this process (``time.process_time``: robust to other jobs on a shared machine, which
still share caches and memory bandwidth) and wall seconds beside them.

Writes ``benchmarks/results/triaxial_membrane_cost.json``.

Usage: ``python benchmarks/triaxial_membrane_cost.py [--warm 4000] [--steps 300] [--set key=value ...]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene
from fem_grains.workflow import triaxial

OUT = Path(__file__).parent / "results"


class _Timer:
    """Wraps a bound method; accumulates CPU and wall time of its calls."""

    def __init__(self, obj, name: str):
        self.cpu = self.wall = 0.0
        self.calls = 0
        inner = getattr(obj, name)

        def timed(*a, **k):
            c, w = time.process_time(), time.perf_counter()
            try:
                return inner(*a, **k)
            finally:
                self.cpu += time.process_time() - c
                self.wall += time.perf_counter() - w
                self.calls += 1

        setattr(obj, name, timed)

    def reset(self):
        self.cpu = self.wall = 0.0
        self.calls = 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--warm", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--out", default=str(OUT / "triaxial_membrane_cost.json"))
    args = ap.parse_args()
    s, problems = triaxial.read_scene(apply_overrides(load_scene("triaxial"), args.sets))
    if problems:
        raise SystemExit("; ".join(problems))
    b = triaxial._build(s, MPI.COMM_WORLD, lambda m: None)
    sol, mi, bc = b["solver"], b["membrane"], b["contact"]
    sol.prepare()
    mem = mi.membrane
    timers = {"membrane_apply": _Timer(mi, "apply"), "membrane_forces": _Timer(mem, "compute_forces"),
              "membrane_advance": _Timer(mem, "advance"), "membrane_close": _Timer(mem, "close_step"),
              "membrane_contact": _Timer(mi.contact, "step"), "grain_contact": _Timer(bc, "apply")}
    for w in b["walls"]:
        timers[f"platen_{w.name}"] = _Timer(w, "apply")
    sol.run(b["t_end"], max_steps=args.warm, progress=False)
    for t in timers.values():
        t.reset()
    c0, w0 = time.process_time(), time.perf_counter()
    sol.run(b["t_end"], max_steps=args.steps, progress=False)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    n = args.steps
    parts = {k: {"cpu_us_per_step": 1e6 * t.cpu / n, "wall_us_per_step": 1e6 * t.wall / n, "calls": t.calls}
             for k, t in timers.items()}
    m = parts["membrane_apply"]["cpu_us_per_step"]
    inner = sum(parts[k]["cpu_us_per_step"] for k in ("membrane_forces", "membrane_advance", "membrane_close",
                                                       "membrane_contact"))
    parts["membrane_glue"] = {"cpu_us_per_step": m - inner}
    rec = {
        "benchmark": "triaxial_membrane_cost", "scene_sets": args.sets, "warm_steps": args.warm, "steps": n,
        "n_cells": b["n_cells"], "membrane_nodes": mem.n, "membrane_triangles": int(len(mem.tri)),
        "membrane_contact_slaves": int(len(mi._slaves)), "membrane_active_contacts": mi.n_active(),
        "grain_contact_active": bc.n_active(),
        "step_cpu_us": 1e6 * cpu / n, "step_wall_us": 1e6 * wall / n,
        "membrane_fraction_cpu": m / (1e6 * cpu / n), "parts": parts,
        "load_average": os.getloadavg(), "machine": platform.processor() or platform.machine(),
        "note": "CPU time of this process; the machine was shared (load_average), so caches and memory "
                "bandwidth were too: read the fractions, not the absolute times",
    }
    Path(args.out).write_text(json.dumps(rec, indent=1))
    print(json.dumps({k: rec[k] for k in ("step_cpu_us", "membrane_fraction_cpu", "load_average")}, indent=1))
    for k, v in parts.items():
        print(f"{k:18s} {v['cpu_us_per_step']:9.0f} us CPU / step")


if __name__ == "__main__":
    main()
