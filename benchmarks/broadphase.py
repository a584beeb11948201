"""Broad-phase and per-step contact cost against the number of surface nodes.

A cubic lattice of triangulated unit spheres (subdivided octahedra, 258 nodes and 512
triangles each) at spacing 2R - overlap, so every sphere touches its six neighbours.  For each
size it times

* ``build+query``: :func:`fem_grains.solver.contact.broad_phase.candidate_pairs` from scratch
  (body boxes, spatial hash of the triangles, query of every surface node);
* ``step``: one :meth:`fem_grains.solver.contact.SurfaceContact.step` with the candidate list
  already built (narrow phase, penalty and friction law, force scatter): the per-time-step
  cost when the skin list is reused.

Writes ``benchmarks/results/broadphase.json`` and ``broadphase.png``.  Timings are CPU seconds
of this process (``*_s``; wall-clock in ``*_wall_s``), best of a few repeats, one thread, on a
shared machine (other jobs were running, so memory bandwidth and caches were shared too): read
the slope, not the absolute numbers.

Usage: ``python benchmarks/broadphase.py [--max-nodes 1e6] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from fem_grains.geometry import octahedral_sphere
from fem_grains.solver.contact import SurfaceContact, candidate_pairs

OUT = Path(__file__).parent / "results"


def lattice(n_bodies: int, overlap: float = 0.01, n_sub: int = 3):
    """n_bodies unit spheres on a cubic lattice (first n of a k^3 lattice)."""
    xs, ts = octahedral_sphere(n_sub)
    k = int(np.ceil(n_bodies ** (1 / 3)))
    g = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n_bodies]
    centres = g * (2.0 - overlap)
    x = (xs[None] + centres[:, None]).reshape(-1, 3)
    tri = (ts[None] + (np.arange(n_bodies) * len(xs))[:, None, None]).reshape(-1, 3)
    node_body = np.repeat(np.arange(n_bodies), len(xs))
    tri_body = np.repeat(np.arange(n_bodies), len(ts))
    return x, tri, node_body, tri_body


def best_of(fn, repeats: int, clock=time.process_time) -> float:
    """Best of ``repeats`` runs of ``fn`` on ``clock`` (CPU time of this process by default:
    on a shared, overloaded machine wall time also counts the time other jobs held the core)."""
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-nodes", type=float, default=1e6)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    nodes_per = len(octahedral_sphere(3)[0])
    sizes = [n for n in (1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6) if n <= args.max_nodes]
    # warm-up (numba compile or cache load) on a small case
    x, tri, nb, tb = lattice(4)
    candidate_pairs(x, nb, (x, tri), tb, 0.05)
    SurfaceContact(x, np.arange(len(x)), tri, nb, tb, 1e4, mu=0.3).step(x, np.zeros_like(x), np.zeros_like(x))
    rows = []
    for target in sizes:
        nbod = max(2, int(round(target / nodes_per)))
        x, tri, nb, tb = lattice(nbod)
        ns = len(x)
        radius = 0.05
        rep = args.repeats if ns < 3e5 else 2
        t_bq = best_of(lambda: candidate_pairs(x, nb, (x, tri), tb, radius), rep)
        t_bq_wall = best_of(lambda: candidate_pairs(x, nb, (x, tri), tb, radius), rep, time.perf_counter)
        pp, _ = candidate_pairs(x, nb, (x, tri), tb, radius)
        sc = SurfaceContact(x, np.arange(ns), tri, nb, tb, 1e4, mu=0.3, search_radius=0.03, skin=0.02)
        f = np.zeros_like(x)
        du = np.zeros_like(x)
        t0 = time.perf_counter()
        res = sc.step(x, du, f)   # builds the list
        t_first = time.perf_counter() - t0
        t_step = best_of(lambda: sc.step(x, du, f), max(rep, 5))
        t_step_wall = best_of(lambda: sc.step(x, du, f), max(rep, 5), time.perf_counter)
        rows.append(dict(surface_nodes=ns, triangles=len(tri), bodies=nbod, candidates=int(pp.size),
                         active_contacts=int(res.n_active), build_query_s=t_bq,
                         build_query_wall_s=t_bq_wall, first_step_wall_s=t_first, step_s=t_step,
                         step_wall_s=t_step_wall))
        print(f"{ns:>8d} nodes  {len(tri):>8d} tris  build+query {t_bq:8.4f} s  "
              f"step {t_step:8.4f} s  candidates {pp.size}  active {res.n_active}", file=sys.stderr)
    # a sphere pair in contact (the hertz2 / mindlin set-up): per-step contact cost with the list
    # reused, and the rebuild cost; MR = s / 2R with s the mean surface edge (Eq. 4-1)
    pair_rows = []
    for n_sub in (4, 5, 6):
        xs, ts = octahedral_sphere(n_sub)
        x = np.vstack([xs, xs + [2.0 - 0.002, 0, 0]])
        tri = np.vstack([ts, ts + len(xs)])
        nb = np.repeat([0, 1], len(xs))
        tb = np.repeat([0, 1], len(ts))
        edge = float(np.mean(np.linalg.norm(xs[ts[:, 1]] - xs[ts[:, 0]], axis=1)))
        sc = SurfaceContact(x, np.arange(len(x)), tri, nb, tb, 1e4, mu=0.22,
                            search_radius=0.3 * edge, skin=0.3 * edge)
        f = np.zeros_like(x)
        du = np.zeros_like(x)
        res = sc.step(x, du, f)
        t_step = best_of(lambda: sc.step(x, du, f), 50)
        t_build = best_of(lambda: candidate_pairs(x, nb, (x, tri), tb, 0.6 * edge), args.repeats)
        pair_rows.append(dict(surface_nodes=len(x), mr=edge / 2.0, active_contacts=int(res.n_active),
                              step_s=t_step, rebuild_s=t_build))
        print(f"sphere pair MR {edge / 2:.4f}: {len(x)} surface nodes, step {t_step * 1e3:.3f} ms, "
              f"rebuild {t_build * 1e3:.2f} ms, active {res.n_active}", file=sys.stderr)
    n = np.array([r["surface_nodes"] for r in rows], float)
    tb_ = np.array([r["build_query_s"] for r in rows])
    ts_ = np.array([r["step_s"] for r in rows])
    big = n >= 1e4
    slope_b = float(np.polyfit(np.log(n[big]), np.log(tb_[big]), 1)[0]) if big.sum() >= 2 else None
    slope_s = float(np.polyfit(np.log(n[big]), np.log(ts_[big]), 1)[0]) if big.sum() >= 2 else None
    out = dict(
        benchmark="broadphase",
        description="candidate_pairs (body boxes + spatial hash) build+query and SurfaceContact.step "
                    "(list reused) on a cubic lattice of touching triangulated spheres",
        machine=dict(platform=platform.platform(), python=platform.python_version(),
                     note="shared machine, 2 cores shared with other jobs, one thread; best of repeats"),
        loglog_slope_build_query=slope_b, loglog_slope_step=slope_s,
        rows=rows,
        sphere_pair=pair_rows,
    )
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "broadphase.json").write_text(json.dumps(out, indent=2))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.5))
    lab_b = f"broad phase build+query (slope {slope_b:.2f})" if slope_b else "build+query"
    ax.loglog(n, tb_, "o-", label=lab_b)
    ax.loglog(n, ts_, "s-", label=f"contact step, list reused (slope {slope_s:.2f})" if slope_s else "step")
    ref = tb_[-1] * (n / n[-1])
    ax.loglog(n, ref, "k:", label="O(n)")
    ax.loglog(n, ref * np.log(n) / np.log(n[-1]), "k--", lw=0.8, label="O(n log n)")
    ax.set_xlabel("surface nodes")
    ax.set_ylabel("CPU time [s]")
    ax.set_title("Contact search cost (shared machine, 1 thread)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "broadphase.png", dpi=120)
    print(json.dumps({"slope_build_query": slope_b, "slope_step": slope_s}), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
