"""The membrane's share of the explicit step in the default ``triaxial`` scene (issue 14, item 5),
before and after a change, measured in one run.

The code before (``--before``, a commit) is exported with ``git archive`` into a temporary folder;
the scene is then built and stepped alternately by that code and by this checkout (``--repeats``
times each, the same scene and steps), each in a child process of its own: ``--warm`` steps so
that the membrane presses on the grains, then ``--steps`` timed steps. Inside them every part of
the membrane's cost is timed in CPU seconds of the child (``time.process_time``: robust to other
jobs on a shared machine, which still share its caches and memory bandwidth): its ``apply`` hook
(central-difference update, force kernel, close of the step's work, its contact with the grains,
the rest: gathers, rims, checks) and the servo platens' calls of ``Membrane.end_areas`` (the
servo's area: the membrane's, booked to it), against the whole step. The membrane's share is
(apply + end areas) / step. The runs' end states (grains' and membrane's displacements,
platen forces, energies) are compared: the change must give the same results to round-off.

Writes ``benchmarks/results/membrane_cost.json`` and ``.png``.

``speedup_membrane_vs_rest`` is the robust figure on a shared machine: the membrane's CPU time over
that of the rest of the same step (unchanged code) in each child, before over after.

Each child also reports what the membrane's step works on (``counts``: hinges, triangles,
contact rows, candidate and live pairs, list builds and refreshes over the run, hinges whose
angle took atan2) and ``alone_cpu_us``: one force evaluation (triangles and hinges) and the
hinges alone, on the end state with warm caches (``--alone-calls`` calls, best of 5).

Usage: ``python benchmarks/membrane_cost.py [--before COMMIT] [--warm 4000] [--steps 300] [--repeats 2]
[--set KEY=VALUE] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"
PARTS = ("membrane_apply", "membrane_forces", "membrane_advance", "membrane_close", "membrane_contact",
         "membrane_end_areas", "grain_contact", "platen_bottom", "platen_top", "internal_force")


class _Timer:
    """Wraps a bound method; accumulates the CPU time of its calls."""

    def __init__(self, obj, name: str):
        self.cpu = 0.0
        self.calls = 0
        inner = getattr(obj, name)

        def timed(*a, **k):
            c = time.process_time()
            try:
                return inner(*a, **k)
            finally:
                self.cpu += time.process_time() - c
                self.calls += 1

        setattr(obj, name, timed)

    def reset(self):
        self.cpu = 0.0
        self.calls = 0


def child(args) -> None:
    """One measurement with the code on sys.path; prints one JSON line."""
    from mpi4py import MPI

    from fem_grains.scene import apply_overrides, load_scene
    from fem_grains.workflow import triaxial

    s, problems = triaxial.read_scene(apply_overrides(load_scene("triaxial"), args.sets))
    if problems:
        raise SystemExit("; ".join(problems))
    b = triaxial._build(s, MPI.COMM_WORLD, lambda m: None)
    sol, mi, bc = b["solver"], b["membrane"], b["contact"]
    sol.prepare()
    mem = mi.membrane
    timers = {"membrane_apply": _Timer(mi, "apply"), "membrane_forces": _Timer(mem, "compute_forces"),
              "membrane_advance": _Timer(mem, "advance"), "membrane_close": _Timer(mem, "close_step"),
              # the contact's entry point: the lean step where the code has it (its full step inside)
              "membrane_contact": _Timer(mi.contact, "step_lean" if hasattr(mi.contact, "step_lean") else "step"),
              "membrane_end_areas": _Timer(mem, "end_areas"),
              "grain_contact": _Timer(bc, "apply")}
    for w in b["walls"]:
        timers[f"platen_{w.name}"] = _Timer(w, "apply")
    timers["internal_force"] = _Timer(sol._groups[0], "internal_force")
    sol.run(b["t_end"], max_steps=args.warm, progress=False)
    for t in timers.values():
        t.reset()
    c0, w0 = time.process_time(), time.perf_counter()
    sol.run(b["t_end"], max_steps=args.steps, progress=False)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    n = args.steps
    parts = {k: 1e6 * t.cpu / n for k, t in timers.items()}
    inner = sum(parts[k] for k in ("membrane_forces", "membrane_advance", "membrane_close", "membrane_contact"))
    parts["membrane_glue"] = parts["membrane_apply"] - inner
    step = 1e6 * cpu / n
    membrane = parts["membrane_apply"] + parts["membrane_end_areas"]
    en = sol.energies
    state = {"u_grains": sol.u.array[: 3 * sol.model.n_owned].tolist(), "u_membrane": mem.u.ravel().tolist(),
             "forces": [w.record(MPI.COMM_WORLD)[f"{w.name}_force"] for w in b["walls"]],
             "energies": [en.kinetic, en.internal, en.penalty, en.friction, en.damping, en.external]}
    counts = _counts(mem, mi)
    alone = _alone(mem, args.alone_calls) if args.alone_calls else {}
    print(json.dumps({"step_cpu_us": step, "step_wall_us": 1e6 * wall / n, "membrane_cpu_us": membrane,
                      "membrane_fraction": membrane / step, "parts_cpu_us": parts,
                      "end_areas_calls_per_step": timers["membrane_end_areas"].calls / n,
                      "membrane_nodes": mem.n, "membrane_triangles": int(len(mem.tri)),
                      "membrane_contact_slaves": int(len(mi._slaves)), "membrane_active_contacts": mi.n_active(),
                      "membrane_candidates": int(mi.contact._pp.shape[0]), "grain_contact_active": bc.n_active(),
                      "n_cells": b["n_cells"], "n_grains": b.get("n_grains"), "steps_total": sol.step_count,
                      "load_average": os.getloadavg(), "counts": counts, "alone_cpu_us": alone, "state": state}))


def _counts(mem, mi) -> dict:
    """What the membrane's step works on (the code of either side: attributes it may lack are None)."""
    c = mi.contact
    bend = mem.bending
    live = getattr(c, "_live", None)
    return {"hinges": None if bend is None else int(bend.n_hinges), "triangles": int(len(mem.tri)),
            "membrane_nodes": int(mem.n), "contact_rows": int(mi._xc.shape[0]), "slaves": int(len(mi._slaves)),
            "candidate_pairs": int(c._pp.shape[0]), "live_pairs": None if live is None else int(live[0].shape[0]),
            "active_contacts": int(mi.n_active()), "list_builds": int(c.tracker.n_builds),
            "live_refreshes": getattr(c, "n_refresh", None), "exact_checks": getattr(c, "n_exact_checks", None),
            "full_steps": getattr(c, "n_full_steps", None), "contact_steps": int(c.n_steps),
            "hinges_on_atan2_last_step": getattr(bend, "n_atan2", None)}


def _alone(mem, calls: int) -> dict:
    """CPU us of one call of the membrane's force evaluation (triangles and hinges) and of the
    hinges alone, each repeated ``calls`` times on the end state (warm caches: the kernels' own
    cost, against their share inside the step)."""
    out = {}
    p = mem.pressure
    f = np.zeros_like(mem.f)
    x = mem.x0 + mem.u
    for name, fn in (("forces", lambda: mem.compute_forces(p)),
                     ("hinges", (lambda: mem.bending.add_forces(x, f)) if mem.bending is not None else None)):
        if fn is None:
            continue
        fn()
        best = np.inf
        for _ in range(5):
            c = time.process_time()
            for _ in range(calls):
                fn()
            best = min(best, (time.process_time() - c) / calls)
        out[name] = 1e6 * best
    return out


def _measure(path: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(path), OMP_NUM_THREADS="1", NUMBA_CACHE_DIR=str(path / ".numba_cache"))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--warm", str(args.warm), "--steps",
           str(args.steps), "--alone-calls", str(args.alone_calls)] + [f"--set={x}" for x in args.sets]
    out = subprocess.run(cmd, env=env, cwd=path, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _rel(a, b) -> float:
    import numpy as np

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(a))), 1e-300))


def _plot(rec: dict, path: Path) -> None:
    import numpy as np

    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    keys = ("membrane_forces", "membrane_contact", "membrane_advance", "membrane_close", "membrane_glue",
            "membrane_end_areas")
    labels = ("before", "after")
    bottom = np.zeros(2)
    for k in keys:
        vals = np.array([rec[s]["parts_cpu_us"][k] for s in labels])
        ax[0].bar(labels, vals, bottom=bottom, label=k.replace("membrane_", ""))
        bottom += vals
    rest = np.array([rec[s]["step_cpu_us"] for s in labels]) - bottom
    ax[0].bar(labels, rest, bottom=bottom, color="lightgrey", label="rest of the step")
    ax[0].set_ylabel("CPU us per step (median of the repeats)")
    ax[0].legend(fontsize=7)
    sets = ", ".join(rec.get("scene_sets") or []) or "default"
    ax[0].set_title(f"triaxial scene ({sets}), {rec['steps']} steps after {rec['warm_steps']}", fontsize=9)
    share = [100 * rec[s]["membrane_fraction"] for s in labels]
    ax[1].bar(labels, share, color=["tab:red", "tab:green"])
    ax[1].axhline(15, color="k", ls="--", lw=1, label="target 15 %")
    for i, v in enumerate(share):
        ax[1].text(i, v + 0.5, f"{v:.1f} %", ha="center")
    ax[1].set_ylabel("membrane's share of the step (%)")
    ax[1].legend(fontsize=8)
    ax[1].set_title(f"load average {rec['load_average_start'][0]:.1f}-{rec['load_average_end'][0]:.1f} "
                    "(2 cores, shared)", fontsize=9)
    fig.suptitle(f"membrane cost: apply hook + its end areas (servo), {rec['before_commit']} / "
                 f"{rec['after_commit']}; against the rest of its step {rec['speedup_membrane_vs_rest']:.2f}x "
                 "cheaper", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default="78d9d2a")
    ap.add_argument("--warm", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--child", action="store_true")
    ap.add_argument("--alone-calls", type=int, default=200, dest="alone_calls",
                    help="calls of the force kernels alone on the end state (0: not timed)")
    ap.add_argument("--out", default=str(OUT / "membrane_cost.json"))
    args = ap.parse_args()
    if args.child:
        child(args)
        return
    import numpy as np

    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "fem_grains"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip())
    load0 = os.getloadavg()
    uptime0 = _uptime()
    runs = {"before": [], "after": []}
    with tempfile.TemporaryDirectory(prefix="membrane_cost_") as tmp:
        old = Path(tmp)
        subprocess.run(f"git archive {args.before} | tar -x -C {old}", shell=True, cwd=ROOT, check=True)
        for _ in range(args.repeats):  # alternate, so that both meet the same load
            runs["before"].append(_measure(old, args))
            runs["after"].append(_measure(ROOT, args))
    rec = {"benchmark": "membrane_cost", "scene": "triaxial", "scene_sets": args.sets, "warm_steps": args.warm,
           "steps": args.steps, "repeats": args.repeats, "before_commit": args.before,
           "after_commit": head + (" + uncommitted changes" if dirty else ""),
           "load_average_start": load0, "load_average_end": os.getloadavg(),
           "uptime_start": uptime0, "uptime_end": _uptime(),
           "machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count()}
    for side, rs in runs.items():
        med = {k: float(np.median([r[k] for r in rs])) for k in ("step_cpu_us", "step_wall_us", "membrane_cpu_us")}
        med["membrane_fraction"] = med["membrane_cpu_us"] / med["step_cpu_us"]
        # the membrane against the rest of the same step, in the same child: robust to the
        # machine giving one child more or less of a core than another (a shared machine)
        med["membrane_to_rest"] = float(np.median([r["membrane_cpu_us"] / (r["step_cpu_us"] - r["membrane_cpu_us"])
                                                   for r in rs]))
        med["parts_cpu_us"] = {k: float(np.median([r["parts_cpu_us"][k] for r in rs])) for k in rs[0]["parts_cpu_us"]}
        med["membrane_fraction_each"] = [r["membrane_fraction"] for r in rs]
        med["load_average_each"] = [r["load_average"] for r in rs]
        med.update({k: rs[0][k] for k in ("end_areas_calls_per_step", "membrane_nodes", "membrane_triangles",
                                          "membrane_contact_slaves", "membrane_active_contacts",
                                          "membrane_candidates", "grain_contact_active", "n_cells", "steps_total")})
        med.update({k: rs[0].get(k) for k in ("n_grains", "counts")})
        med["alone_cpu_us"] = {k: float(np.median([r["alone_cpu_us"][k] for r in rs]))
                               for k in rs[0].get("alone_cpu_us", {})}
        rec[side] = med
    a, b = runs["before"][0]["state"], runs["after"][0]["state"]
    rec["agreement"] = {"max_rel_u_grains": _rel(a["u_grains"], b["u_grains"]),
                        "max_rel_u_membrane": _rel(a["u_membrane"], b["u_membrane"]),
                        "platen_forces_before": a["forces"], "platen_forces_after": b["forces"],
                        "energies_before": a["energies"], "energies_after": b["energies"],
                        "max_rel_energies": _rel(a["energies"], b["energies"]),
                        "repeat_after_max_rel_u_grains": _rel(b["u_grains"], runs["after"][-1]["state"]["u_grains"])}
    rec["speedup_membrane"] = rec["before"]["membrane_cpu_us"] / rec["after"]["membrane_cpu_us"]
    rec["speedup_step"] = rec["before"]["step_cpu_us"] / rec["after"]["step_cpu_us"]
    # the membrane's speed-up measured against the unchanged rest of the step of each child
    rec["speedup_membrane_vs_rest"] = rec["before"]["membrane_to_rest"] / rec["after"]["membrane_to_rest"]
    rec["note"] = ("CPU time of each child process (time.process_time), medians of the repeats; the machine was "
                   "shared (load_average), so caches and memory bandwidth were too: read the ratios and the "
                   "shares, not the absolute times (speedup_membrane_vs_rest: membrane / rest of the step within "
                   "each child, before over after; speedup_membrane and speedup_step compare CPU times of "
                   "different children, which a shared core can slow by tens of per cent)")
    out = Path(args.out)
    out.write_text(json.dumps(rec, indent=1))
    _plot(rec, out.with_suffix(".png"))
    print(json.dumps({k: rec[k] for k in ("speedup_membrane", "speedup_membrane_vs_rest", "speedup_step",
                                          "agreement")}, indent=1))
    for side in ("before", "after"):
        r = rec[side]
        print(f"{side}: step {r['step_cpu_us']:.0f} us, membrane {r['membrane_cpu_us']:.0f} us "
              f"({100 * r['membrane_fraction']:.1f} %)", {k: round(v) for k, v in r["parts_cpu_us"].items()},
              "alone:", {k: round(v) for k, v in r["alone_cpu_us"].items()}, r["counts"])


if __name__ == "__main__":
    main()
