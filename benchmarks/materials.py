"""Cost of the constitutive update: elastic against J2 plasticity.

Two measurements, one core, numba-compiled:

1. ``stress()``: the array API of :mod:`fem_grains.solver.materials` on ``--n`` points, for an
   elastic body, a J2 body whose points all stay elastic, and J2 bodies whose points all yield
   in the call (linear hardening, the thesis's grain curve crossing its kink, perfectly
   plastic). Each plastic repeat starts from a fresh copy of the state (the copy is not timed).
2. The solver's internal force: ``CellGroup.internal_force`` as
   :meth:`ExplicitSolver.compute_forces <fem_grains.solver.time.ExplicitSolver.compute_forces>`
   calls it every step (the material plug-in kernels
   :func:`~fem_grains.solver.materials.elastic.internal_force_elastic` and
   :func:`~fem_grains.solver.materials.j2.internal_force_j2`: gather u, strain, point law,
   scatter f; Eqs. 3-2 to 3-4 around it) on the mesh of the oedometer benchmark
   (``benchmarks/oedometer.py``: ``--grains`` copies of ``meshes/cluster10.msh``, built and
   grouped as the solver does), the ch. 3.3.1 grains elastic and J2-plastic on the SAME mesh in
   the same run, with a fraction of the cells yielding in every step (``--fractions``; the
   oedometer benchmark measures the start of loading, where no cell yields). Reported:
   cell-steps/s of each and the ratio J2 / elastic. Issue 19's target: >= 0.60.

Also reported: bytes of material state per quadrature point.

Usage::

    python benchmarks/materials.py [--n 1000000] [--grains 50] [--fractions 0,0.1,1]
                                   [--steps 40] [--repeat 7]

writes ``benchmarks/results/materials.json`` and ``materials.png``. Timings taken on a shared
machine (other jobs running) are noisy: the best of ``--repeat`` runs is reported beside the
median, and the load average at the start and the end of the run is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import fem_grains  # noqa: F401  (before any dolfinx import, by project rule)
from fem_grains.solver.materials.hardening import bilinear_hardening, elastic_perfectly_plastic
from fem_grains.solver.materials import J2Plastic, LinearElastic

RESULTS = Path(__file__).resolve().parent / "results"

# Thesis grains (ch. 3.3.1) and App. B.3 sphere.
GRAIN = dict(E=100e9, nu=0.15, rho=2650.0)
SPHERE = dict(E=63e9, nu=0.3, rho=2500.0)


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --- 1. the array API -----------------------------------------------------------------------
def time_stress(material, eps, state, repeat: int, fresh: bool) -> dict:
    """Best and median ns per point of ``material.stress(eps, state, out)``."""
    out = np.empty_like(eps)
    material.stress(eps[:4].copy(), None if state is None else material.new_state(4), out=out[:4])
    times = []
    n_plastic = 0
    for _ in range(repeat):
        st = state.copy() if (fresh and state is not None) else state
        t0 = time.perf_counter()
        material.stress(eps, st, out=out)
        times.append(time.perf_counter() - t0)
        n_plastic = getattr(material, "last_n_plastic", 0)
    n = eps.shape[0]
    return {"best_ns": min(times) / n * 1e9, "median_ns": float(np.median(times)) / n * 1e9,
            "fraction_yielding": n_plastic / n}


def bench_stress(n: int, repeat: int) -> dict:
    rng = np.random.default_rng(0)
    el = LinearElastic(**GRAIN)
    grains = J2Plastic(**GRAIN, hardening=([0.0, 0.05], [10e6, 110e6]))
    sphere = J2Plastic(**SPHERE, hardening=bilinear_hardening(100e6, SPHERE["E"], 20e9))
    perfect = J2Plastic(**SPHERE, hardening=elastic_perfectly_plastic(100e6))
    ey = 10e6 / (2 * grains.mu)  # yield strain of the grains in shear-like terms
    small = rng.standard_normal((n, 6)) * 0.2 * ey  # well inside the yield surface
    big = rng.standard_normal((n, 6)) * 2e-2  # von Mises ~ 3e-2: past the 0.05 kink for many
    medium = rng.standard_normal((n, 6)) * 3e-3
    res = {}
    _progress("stress(): elastic")
    res["elastic"] = time_stress(el, small, None, repeat, fresh=False)
    _progress("stress(): J2, all points elastic")
    res["j2_elastic_state"] = time_stress(grains, small, grains.new_state(n), repeat, fresh=False)
    _progress("stress(): J2 plastic loading")
    res["j2_plastic_linear_appB"] = time_stress(sphere, medium, sphere.new_state(n), repeat, True)
    res["j2_plastic_thesis_curve"] = time_stress(grains, big, grains.new_state(n), repeat, True)
    res["j2_plastic_perfect"] = time_stress(perfect, medium, perfect.new_state(n), repeat, True)
    return res


# --- 2. the solver's internal force on a grain-assembly mesh --------------------------------
def assembly_groups(n_grains: int):
    """The oedometer benchmark's assembly of ``n_grains`` grains (``benchmarks/oedometer.py``:
    copies of ``meshes/cluster10.msh``), as :func:`~fem_grains.solver.build_model` makes it on
    one rank, and its owned cells grouped twice by
    :func:`~fem_grains.solver.materials.base.group_cells` (what :class:`ExplicitSolver` does):
    once with the ch. 3.3.1 grains elastic, once J2-plastic. Returns (model, elastic group,
    J2 material, a function making a fresh J2 group)."""
    from mpi4py import MPI

    from fem_grains.meshing.assembly import from_arrays
    from fem_grains.solver import build_model
    from fem_grains.solver.materials.base import group_cells

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import oedometer  # the benchmark whose mesh and material this measures

    mbm = from_arrays(MPI.COMM_SELF, *oedometer.assembly_arrays(n_grains))
    j2 = J2Plastic(**oedometer.MATERIAL, hardening=oedometer.HARDENING, name="grain")
    el = LinearElastic(**oedometer.MATERIAL, name="grain")
    model = build_model(mbm, {int(b): j2 for b in mbm.body_ids})
    inv_vol = 1.0 / model.vol  # as ExplicitSolver.__init__

    def groups(material, kernel=None):
        mats = [material] * len(model.materials)
        (g,) = group_cells(mats, model.mat, model.cells, model.gv, inv_vol, model.vol)
        if kernel is not None:  # another checkout's J2 kernel on this group (same arguments)
            st = g.state
            g.internal_force = lambda u, f: kernel(g.cells, g.gv, g.inv_vol, g.vol, st.eps_p, st.alpha,
                                                   st.w_plastic, *g.params, u, f)
        return g

    return model, groups(el), j2, lambda kernel=None: groups(j2, kernel)


def baseline_kernel(root: Path):
    """``internal_force_j2`` as the checkout at ``root`` has it, compiled here (its source only:
    the helpers it inlines are this checkout's; ``git diff`` shows whether they differ)."""
    from numba import njit  # noqa: F401  (the source's decorator)

    from fem_grains.solver.kernels import subtract_divergence, volume_strain  # noqa: F401
    from fem_grains.solver.materials.return_mapping import j2_point  # noqa: F401

    src = (root / "fem_grains" / "solver" / "materials" / "j2.py").read_text()
    start = src.rfind("@njit", 0, src.find("def internal_force_j2("))
    end = src.find("\n\n\nclass ", start)
    if start < 0 or end < 0:
        raise SystemExit(f"materials.py: no internal_force_j2 in {root}")
    code = src[start:end].replace("cache=True", "cache=False")
    if "_KERNEL_FASTMATH" in code:  # the licence set is a module constant
        code = src[src.index("_KERNEL_FASTMATH = "):].split("\n", 1)[0] + "\n" + code
    ns = dict(globals(), **locals())
    exec(compile(code, "baseline_j2", "exec"), ns)
    return ns["internal_force_j2"]


def bench_internal_force(n_grains: int, steps: int, repeat: int, fractions, baseline: Path | None = None) -> dict:
    """Cell-steps/s of ``CellGroup.internal_force`` (the call of ``ExplicitSolver.compute_forces``)
    for the elastic and the J2 grains on the same mesh, interleaved, ``repeat`` times each.

    Motion: u = eps_xx(t) x, a uniaxial strain 2e-3 (ten times the grains' yield strain) growing
    by a fifth of the yield strain over a timed run, so every cell has the same strain. For a J2
    case with yielding fraction f, one untimed call first puts every cell on the yield surface;
    then the cells after the first f of the group's order (a compact set in dolfinx's cell order,
    as a contact zone is) get eps_p = dev(eps): their trial stress is hydrostatic and they stay
    elastic, while the first f yield again in every step. Only the ``internal_force`` calls are
    timed (the update of u and the zeroing of f between them are not), each on its own; a run's
    rate is the cells over its fastest call (on a loaded machine most calls are preempted).

    ``baseline``: the J2 kernel of another checkout (a folder holding ``fem_grains``), timed in
    the same rounds on a group of its own (cases ``baseline_j2_yielding_<f>``).
    """
    model, g_el, j2, new_j2_group = assembly_groups(n_grains)
    nc = g_el.n
    x = model.x0[0::3]
    u = np.zeros_like(model.x0)
    f = np.zeros_like(model.x0)
    e0 = 2e-3
    de = 0.2 * (j2.initial_yield / (2.0 * j2.mu)) / steps

    def run(group, prepare=None) -> tuple[float, float]:
        u[0::3] = e0 * x
        if prepare is not None:
            prepare(group)
        alpha0 = group.state.alpha.copy() if group.state.fields else None
        t = np.empty(steps)
        for k in range(steps):
            u[0::3] = (e0 + (k + 1) * de) * x
            f[:] = 0.0
            t0 = time.perf_counter()
            group.internal_force(u, f)
            t[k] = time.perf_counter() - t0
        yielded = 0.0 if alpha0 is None else float(np.mean(group.state.alpha > alpha0))
        # the fastest call: at a load of ~10 per core most calls of a few ms are preempted
        return float(t.min()), yielded

    def yielding(fy):
        def prepare(group):
            group.internal_force(u, f)  # every cell onto the yield surface
            keep = int(round(fy * group.n))
            ep = group.state.eps_p
            ep[keep:] = 0.0
            ep[keep:, 0] = 2.0 * e0 / 3.0  # dev of (e0, 0, 0)
            ep[keep:, 1:3] = -e0 / 3.0
        return prepare

    cases = [("elastic", None, g_el.internal_force)]
    cases += [(f"j2_yielding_{fy:g}", fy, None) for fy in fractions]
    if baseline is not None:
        cases += [(f"baseline_j2_yielding_{fy:g}", fy, baseline_kernel(baseline)) for fy in fractions]
    names = [c[0] for c in cases]
    rates: dict[str, list[float]] = {k: [] for k in names}
    frac: dict[str, float] = {}
    for r in range(repeat + 1):  # round 0 compiles / loads the cache and warms up
        for name, fy, kernel in cases:
            if fy is None:
                t, _ = run(g_el)
            else:
                t, frac[name] = run(new_j2_group(kernel), yielding(fy))
            if r > 0:
                rates[name].append(nc / t)
        _progress(f"internal force: round {r}/{repeat} done")
    out = {}
    for name in names:
        out[name] = {"best_cell_steps_per_s": max(rates[name]),
                     "median_cell_steps_per_s": float(np.median(rates[name])),
                     "all_cell_steps_per_s": rates[name]}
        if name != "elastic":
            out[name]["fraction_yielding"] = frac[name]
            out[name]["code"] = f"baseline {baseline}" if name.startswith("baseline") else "this checkout"
            out[name]["ratio_to_elastic_best"] = out[name]["best_cell_steps_per_s"] / out["elastic"]["best_cell_steps_per_s"]
            out[name]["ratio_to_elastic_median"] = (out[name]["median_cell_steps_per_s"]
                                                    / out["elastic"]["median_cell_steps_per_s"])
    return {"mesh": f"benchmarks/oedometer.py assembly of {n_grains} grains (copies of meshes/cluster10.msh)",
            "n_grains": n_grains, "n_cells": int(nc), "n_nodes": int(len(x)), "steps_per_run": steps,
            "cases": out}


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.2), gridspec_kw={"width_ratios": [1, 1.5]})
    s = res["stress_ns_per_point"]
    names = list(s)
    axes[0].barh(names, [s[k]["best_ns"] for k in names], color="tab:blue")
    axes[0].set_xlabel("ns per point (best)")
    axes[0].set_title(f"stress() array API, {res['n_points']:.0e} points", fontsize=9)
    axes[0].invert_yaxis()
    axes[0].tick_params(axis="y", labelsize=7)
    ax = axes[1]
    fs = res["internal_force"]
    c = fs["cases"]
    names = list(c)
    best = [c[k]["best_cell_steps_per_s"] / 1e6 for k in names]
    med = [c[k]["median_cell_steps_per_s"] / 1e6 for k in names]
    colors = ["tab:gray" if k == "elastic" else "tab:orange" if k.startswith("baseline") else "tab:blue"
              for k in names]
    ax.bar(range(len(names)), best, color=colors, label="best run (blue: this code, orange: baseline)")
    ax.plot(range(len(names)), med, "k_", ms=18, mew=2, ls="none", label="median")
    for i, k in enumerate(names[1:], 1):
        ax.text(i, best[i], f"{c[k]['ratio_to_elastic_best']:.2f}x", ha="center", va="bottom", fontsize=8)
    ax.axhline(res["target"]["min_ratio_j2_to_elastic"] * best[0], color="k", ls="--", lw=1,
               label=f"{res['target']['min_ratio_j2_to_elastic']:.2f} x elastic (target)")
    ax.set_xticks(range(len(names)), ["elastic"] + [
        f"J2{' before' if k.startswith('baseline') else ''}\n{100 * c[k]['fraction_yielding']:.0f}% yield"
        for k in names[1:]], fontsize=7)
    ax.set_ylabel("M cell-steps/s")
    ax.set_title(f"solver internal force (CellGroup.internal_force), oedometer assembly\n"
                 f"{fs['n_grains']} grains, {fs['n_cells']} cells (J2: % of cells yielding per step)",
                 fontsize=9)
    ax.set_ylim(0, 1.35 * max(best))
    ax.legend(fontsize=7, loc="upper right", ncol=3)
    load = res["machine"]["load_average_1min"]
    fig.suptitle(f"Constitutive cost, one core; shared machine, load average {load[0]:.0f} to "
                 f"{load[1]:.0f} on {res['machine']['cpu_count']} cores (noisy)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="points for the stress() timing")
    ap.add_argument("--grains", type=int, default=50,
                    help="grains of the oedometer benchmark's assembly (a multiple of 10)")
    ap.add_argument("--fractions", default="0,0.1,1",
                    help="fractions of the cells yielding in every step, comma-separated")
    ap.add_argument("--steps", type=int, default=40, help="internal-force calls per timed run")
    ap.add_argument("--repeat", type=int, default=7, help="timed runs (best and median kept)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a checkout whose J2 kernel runs in the same rounds (before/after), "
                         "e.g. from `git worktree add /tmp/base_j2 c4af4c6`")
    ap.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    args = ap.parse_args(argv)
    fractions = [float(v) for v in args.fractions.split(",")]
    if args.grains < 10 or args.grains % 10 or any(not 0.0 <= v <= 1.0 for v in fractions):
        raise SystemExit("materials.py: --grains must be a positive multiple of 10 and "
                         "--fractions lie in [0, 1]")
    import numba

    load0 = os.getloadavg()[0]
    res = {
        "benchmark": "materials",
        "note": "one core, numba-compiled; shared machine with other jobs running, so timings "
                "are noisy (best of repeats and median reported, load average noted)",
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "numba": numba.__version__, "numpy": np.__version__},
        "n_points": args.n,
        "stress_ns_per_point": bench_stress(args.n, args.repeat),
        "internal_force": bench_internal_force(args.grains, args.steps, args.repeat, fractions, args.baseline),
        "memory_bytes_per_point": {
            "state_elastic": 0,
            "state_j2": 6 * 8 + 8 + 8,  # eps_p (6), alpha, w_plastic, float64
            "array_api_strain_and_stress": 2 * 6 * 8,  # eps and sigma arrays of stress()
            "cell_group_mesh_data": 4 * 4 + 12 * 8 + 8 + 8,  # cells (int32), gv, inv_vol, vol
        },
        "target": {"min_ratio_j2_to_elastic": 0.60},
    }
    res["machine"]["load_average_1min"] = [load0, os.getloadavg()[0]]  # at start, at end
    c = res["internal_force"]["cases"]
    for name, case in c.items():
        if name.startswith("j2"):
            res["target"][name] = {"ratio_best": case["ratio_to_elastic_best"],
                                   "ratio_median": case["ratio_to_elastic_median"],
                                   "met": bool(case["ratio_to_elastic_best"] >= 0.60)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "materials.json").write_text(json.dumps(res, indent=2) + "\n")
    plot(res, args.out / "materials.png")
    print(json.dumps({"target": res["target"], "machine": res["machine"]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
