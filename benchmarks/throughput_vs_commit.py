"""Throughput of the explicit step, this tree against an earlier commit, measured side by side.

A code change that restructures the time loop (issue 12: materials and interactions as plug-ins,
``ExplicitSolver.step()``) must not slow it down: this script measures the headline figure of
``benchmarks/throughput.py`` (cell-steps per second of :meth:`ExplicitSolver.run` on the
platen-loaded elastic cube, best of three chunks) for the working tree and for ``--base`` (a
temporary ``git worktree`` of that commit, each tree running its own benchmark worker with its
own package on ``PYTHONPATH``), alternating old and new in every round so that a change of the
machine's load hits both alike. Per (cells, ranks) it keeps the best round of each and their
ratio; the load average before each worker is recorded (figures from a loaded machine are noisy
upwards in time, i.e. downwards in rate).

Usage::

    python benchmarks/throughput_vs_commit.py [--base 6f29cf8] [--cells 1e4 1e5 1e6] [--ranks 1 2]
                                              [--rounds 3] [--out benchmarks/results/throughput_vs_commit.json]

writes the JSON and a PNG next to it (rate of both trees against cells, and their ratio).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
TARGET_RATIO = 0.95  # issue 12, item 8: throughput within 5 % of the old commit


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _steps_for(cells: int) -> int:
    """Steps per chunk: about 2e8 cell-steps per worker (a few seconds), at least 50."""
    return max(50, min(2000, int(6e7 / cells)))


def _worker(tree: Path, cells: int, ranks: int, tmp: Path, tag: str, timeout: float) -> dict:
    """One run-only worker of ``tree``'s own benchmarks/throughput.py with its own package."""
    out = tmp / f"{tag}_{cells}_{ranks}.json"
    py = Path(sys.executable)
    cmd = [str(py), str(tree / "benchmarks" / "throughput.py"), "--worker", "--run-only",
           "--cells", str(cells), "--steps", str(_steps_for(cells)), "--out", str(out)]
    if ranks > 1:
        cmd = [str(py.parent / "mpirun"), "-n", str(ranks)] + cmd
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1",
               NUMBA_CACHE_DIR=str(tmp / f"numba_{tag}"))
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(["timeout", str(int(timeout))] + cmd, capture_output=True, text=True, env=env, cwd=tree)
    if proc.returncode != 0 or not out.is_file():
        raise RuntimeError(f"{tag} worker ({cells} cells, {ranks} ranks) failed (exit {proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    rec = json.loads(out.read_text())
    return {"cell_steps_per_s": rec["run"]["cell_steps_per_s_best"], "cells": rec["cells"],
            "loadavg_before": load, "worker_wall_s": time.perf_counter() - t0}


def measure(base: str, cells: list[int], ranks: list[int], rounds: int, timeout: float) -> dict:
    points = []
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        old_tree = tmp / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(old_tree), base],
                       check=True, capture_output=True)
        try:
            rev = subprocess.run(["git", "-C", str(old_tree), "rev-parse", "HEAD"], capture_output=True,
                                 text=True, check=True).stdout.strip()
            # compile both trees' kernels once before timing (numba caches per tree)
            for tree, tag in ((old_tree, "old"), (ROOT, "new")):
                _worker(tree, 1000, 1, tmp, tag, timeout)
            for c in cells:
                for r in ranks:
                    runs = {"old": [], "new": []}
                    for k in range(rounds):
                        order = (("old", old_tree), ("new", ROOT)) if k % 2 == 0 else (("new", ROOT), ("old", old_tree))
                        for tag, tree in order:
                            runs[tag].append(_worker(tree, c, r, tmp, tag, timeout))
                    best = {t: max(x["cell_steps_per_s"] for x in v) for t, v in runs.items()}
                    p = {"cells": runs["new"][0]["cells"], "ranks": r, "old_cell_steps_per_s": best["old"],
                         "new_cell_steps_per_s": best["new"], "ratio_new_over_old": best["new"] / best["old"],
                         "rounds": runs}
                    points.append(p)
                    _progress(f"{p['cells']} cells, {r} rank(s): old {best['old'] / 1e6:.1f} M/s, new "
                              f"{best['new'] / 1e6:.1f} M/s, ratio {p['ratio_new_over_old']:.3f}")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old_tree)],
                           capture_output=True)
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True).stdout.strip())
    return {"benchmark": "throughput_vs_commit",
            "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "base_commit": rev, "new_commit": head, "new_tree_dirty": dirty,
            "machine": {"cpu_count": os.cpu_count(), "uname": " ".join(os.uname())},
            "what": "ExplicitSolver.run on the platen-loaded elastic cube of benchmarks/throughput.py, "
                    "best of 3 chunks per worker, best worker of the rounds; old and new alternate",
            "target_ratio": TARGET_RATIO,
            "min_ratio": min(p["ratio_new_over_old"] for p in points),
            "meets_target": all(p["ratio_new_over_old"] >= TARGET_RATIO for p in points),
            "points": points}


def plot(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for r, ls in ((1, "-"), (2, "--")):
        pts = sorted((p for p in doc["points"] if p["ranks"] == r), key=lambda p: p["cells"])
        if not pts:
            continue
        c = [p["cells"] for p in pts]
        ax.plot(c, [p["old_cell_steps_per_s"] for p in pts], "s" + ls, color="0.5", label=f"{doc['base_commit'][:7]}, {r} rank(s)")
        ax.plot(c, [p["new_cell_steps_per_s"] for p in pts], "o" + ls, color="C0", label=f"{doc['new_commit'][:7]}, {r} rank(s)")
        bx.plot(c, [p["ratio_new_over_old"] for p in pts], "o" + ls, color="C0", label=f"{r} rank(s)")
    ax.set_xscale("log")
    ax.set_xlabel("tetrahedra")
    ax.set_ylabel("cell-steps / s (all ranks)")
    ax.set_title("ExplicitSolver.run, side by side")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    bx.axhline(doc["target_ratio"], color="k", ls=":", lw=0.8, label="target 0.95")
    bx.axhline(1.0, color="0.6", lw=0.8)
    bx.set_xscale("log")
    bx.set_xlabel("tetrahedra")
    bx.set_ylabel("new / old")
    bx.set_title("Throughput ratio")
    bx.grid(True, which="both", alpha=0.3)
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default="6f29cf8", help="commit to compare with (default: before issue 12)")
    ap.add_argument("--cells", type=float, nargs="+", default=[1e4, 1e5, 1e6])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per worker")
    ap.add_argument("--out", type=Path, default=RESULTS / "throughput_vs_commit.json")
    args = ap.parse_args(argv)
    if args.rounds < 1 or any(c < 1 for c in args.cells) or any(r < 1 for r in args.ranks):
        ap.error("--rounds, --cells and --ranks must be >= 1")
    doc = measure(args.base, [int(c) for c in args.cells], args.ranks, args.rounds, args.timeout)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1))
    plot(doc, args.out.with_suffix(".png"))
    _progress(f"wrote {args.out} and {args.out.with_suffix('.png')}; min ratio {doc['min_ratio']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
