"""Cost of the constitutive update: elastic against J2 plasticity, per quadrature point.

Two measurements, one core, numba-compiled:

1. ``stress()``: the array API of :mod:`fem_grains.solver.materials` on ``--n`` points, for an
   elastic body, a J2 body whose points all stay elastic, and J2 bodies whose points all yield
   in the call (linear hardening, the thesis's grain curve crossing its kink, perfectly
   plastic). Each plastic repeat starts from a fresh copy of the state (the copy is not timed).
2. A fused explicit step, as the solver does it: for every P1 tetrahedron gather the nodal
   displacements, form the strain from precomputed shape-function gradients, call the point
   function (:func:`~fem_grains.solver.materials.return_mapping.elastic_point` or
   :func:`~fem_grains.solver.materials.return_mapping.j2_point`), scatter the internal force; then the
   central-difference nodal update (Eqs. 3-2 to 3-4). Structured Kuhn mesh of ``6 nx^3``
   tetrahedra. Cases: elastic; J2 with every cell elastic; J2 with every cell loading
   plastically in every step (a homogeneous velocity gradient keeps straining the block).
   Issue 7's target: plasticity adds no more than 40 % to the cost of an elastic step.

Also reported: bytes of material state per quadrature point.

Usage::

    python benchmarks/materials.py [--n 1000000] [--nx 40] [--steps 10] [--repeat 5]

writes ``benchmarks/results/materials.json`` and ``materials.png``. Timings taken on a shared
machine (other jobs running) are noisy upwards: the best of ``--repeat`` runs is reported
beside the median.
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
from fem_grains.solver.materials.return_mapping import elastic_point, j2_point
from numba import njit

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


# --- 2. a fused explicit step ---------------------------------------------------------------
def kuhn_mesh(nx: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Cube [0, nx h]^3 cut into nx^3 cubes of 6 tetrahedra (Kuhn); returns (x, cells)."""
    g = np.arange(nx + 1) * h
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    i, j, k = (a.ravel() for a in np.meshgrid(*(np.arange(nx),) * 3, indexing="ij"))
    nid = lambda a, b, c: ((a * (nx + 1)) + b) * (nx + 1) + c  # noqa: E731
    v = [nid(i + (d >> 2 & 1), j + (d >> 1 & 1), k + (d & 1)) for d in range(8)]
    # The 6 tetrahedra along the main diagonal v0 -> v7 (each a monotone lattice path).
    paths = [(4, 6), (4, 5), (2, 6), (2, 3), (1, 5), (1, 3)]
    cells = np.concatenate([np.stack([v[0], v[a], v[b], v[7]], axis=1) for a, b in paths])
    # Cell order by cube (locality, as a renumbered solver mesh would have).
    order = np.argsort(np.tile(np.arange(nx**3), 6), kind="stable")
    return x, cells[order].astype(np.int64)


def p1_gradients(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shape-function gradients (nc, 4, 3) and volumes (nc,) of P1 tetrahedra."""
    xc = x[cells]
    J = (xc[:, 1:] - xc[:, :1]).transpose(0, 2, 1)  # columns x_a - x_0
    Jinv = np.linalg.inv(J)
    g = np.empty((cells.shape[0], 4, 3))
    g[:, 1:] = Jinv
    g[:, 0] = -Jinv.sum(axis=1)
    vol = np.abs(np.linalg.det(J)) / 6.0
    return np.ascontiguousarray(g), vol


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _strain(c, cells, grad, u):
    e0 = e1 = e2 = e3 = e4 = e5 = 0.0
    for a in range(4):
        nd = cells[c, a]
        gx, gy, gz = grad[c, a, 0], grad[c, a, 1], grad[c, a, 2]
        ux, uy, uz = u[nd, 0], u[nd, 1], u[nd, 2]
        e0 += ux * gx
        e1 += uy * gy
        e2 += uz * gz
        e3 += 0.5 * (uy * gz + uz * gy)
        e4 += 0.5 * (ux * gz + uz * gx)
        e5 += 0.5 * (ux * gy + uy * gx)
    return e0, e1, e2, e3, e4, e5


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _scatter(c, cells, grad, vol, f, s0, s1, s2, s3, s4, s5):
    w = vol[c]
    for a in range(4):
        nd = cells[c, a]
        gx, gy, gz = grad[c, a, 0], grad[c, a, 1], grad[c, a, 2]
        f[nd, 0] -= w * (s0 * gx + s5 * gy + s4 * gz)
        f[nd, 1] -= w * (s5 * gx + s1 * gy + s3 * gz)
        f[nd, 2] -= w * (s4 * gx + s3 * gy + s2 * gz)


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _nodal_update(u, v, f, minv, dt):
    # Central difference, Eqs. 3-2 to 3-4 (constant step): v += dt M^-1 F; u += dt v.
    for nd in range(u.shape[0]):
        for d in range(3):
            v[nd, d] += dt * minv[nd] * f[nd, d]
            u[nd, d] += dt * v[nd, d]
            f[nd, d] = 0.0


@njit(cache=True, fastmath=False, error_model="numpy")
def steps_elastic(nsteps, cells, grad, vol, u, v, f, minv, dt, lam, mu):
    for _ in range(nsteps):
        for c in range(cells.shape[0]):
            e0, e1, e2, e3, e4, e5 = _strain(c, cells, grad, u)
            s0, s1, s2, s3, s4, s5 = elastic_point(e0, e1, e2, e3, e4, e5, lam, mu)
            _scatter(c, cells, grad, vol, f, s0, s1, s2, s3, s4, s5)
        _nodal_update(u, v, f, minv, dt)


@njit(cache=True, fastmath=False, error_model="numpy")
def steps_j2(nsteps, cells, grad, vol, u, v, f, minv, dt, eps_p, alpha, w_plastic,
             lam, mu, curve_a, curve_y, curve_h):
    n_plastic = 0
    for _ in range(nsteps):
        for c in range(cells.shape[0]):
            e0, e1, e2, e3, e4, e5 = _strain(c, cells, grad, u)
            (s0, s1, s2, s3, s4, s5, p0, p1, p2, p3, p4, p5, da, dw) = j2_point(
                e0 - eps_p[c, 0], e1 - eps_p[c, 1], e2 - eps_p[c, 2],
                e3 - eps_p[c, 3], e4 - eps_p[c, 4], e5 - eps_p[c, 5],
                alpha[c], lam, mu, curve_a, curve_y, curve_h,
            )
            if da > 0.0:
                n_plastic += 1
                eps_p[c, 0] += p0
                eps_p[c, 1] += p1
                eps_p[c, 2] += p2
                eps_p[c, 3] += p3
                eps_p[c, 4] += p4
                eps_p[c, 5] += p5
                alpha[c] += da
                w_plastic[c] += dw
            _scatter(c, cells, grad, vol, f, s0, s1, s2, s3, s4, s5)
        _nodal_update(u, v, f, minv, dt)
    return n_plastic


def bench_step(nx: int, nsteps: int, repeat: int, fractions=(0.0, 0.1, 0.25, 1.0)) -> dict:
    """ns per cell per step of the fused step: elastic, then J2 with a fraction of cells yielding.

    The block is strained homogeneously (uniaxial strain 2e-3 along x, 10 x the grains' yield
    strain) and keeps straining slowly (velocity prescribed, see below). For a J2 case with
    yielding fraction f, one untimed step first puts every cell on the yield surface, then the
    cells outside the first f of the cell order (a slab of the block, as a contact zone is a
    compact set of cells in a renumbered mesh) get eps_p = dev(eps): their trial stress is
    hydrostatic and they stay elastic during the timed steps. The cases run interleaved,
    ``repeat`` times each.
    """
    h = 10e-6
    x, cells = kuhn_mesh(nx, h)
    grad, vol = p1_gradients(x, cells)
    nc, nn = cells.shape[0], x.shape[0]
    grains = J2Plastic(**GRAIN, hardening=([0.0, 0.05], [10e6, 110e6]))
    lam, mu = grains.lam, grains.mu
    # The nodal update runs in full but with a zero inverse mass, so that the motion stays the
    # prescribed homogeneous straining (a free block would ring with waves from its faces and
    # yield in a pattern that depends on the mesh size); the cost is that of a real update.
    minv = np.zeros(nn)
    dt = 0.5 * h / grains.wave_speed
    # Strain increment per step: small enough that the cells held elastic stay elastic over a
    # whole run (a fifth of the yield strain in all), positive so that yielding cells yield
    # again in every step.
    e0 = 2e-3

    def fresh():
        u = np.zeros((nn, 3))
        u[:, 0] = e0 * x[:, 0]
        vel = np.zeros((nn, 3))
        vel[:, 0] = rate * x[:, 0]
        return u, vel, np.zeros((nn, 3))

    # Small meshes take more steps, so that every timed run does ~4e6 cell-steps (less noise).
    nsteps = max(nsteps, int(round(4e6 / nc)))
    rate = 0.2 * (grains.initial_yield / (2 * mu)) / nsteps / dt
    names = ["elastic"] + [f"j2_yielding_{f:g}" for f in fractions]
    times: dict[str, list[float]] = {k: [] for k in names}
    frac: dict[str, float] = {}
    for r in range(repeat + 1):  # the first round compiles and warms the caches
        for name in names:
            u, vel, f = fresh()
            if name == "elastic":
                t0 = time.perf_counter()
                steps_elastic(nsteps, cells, grad, vol, u, vel, f, minv, dt, lam, mu)
                t = time.perf_counter() - t0
            else:
                fy = float(name.rsplit("_", 1)[1])
                st = grains.new_state(nc)
                steps_j2(1, cells, grad, vol, u, vel, f, minv, dt, st.eps_p, st.alpha,
                         st.w_plastic, *grains.kernel_args)
                keep = int(round(fy * nc))
                st.eps_p[keep:] = 0.0
                st.eps_p[keep:, 0] = 2.0 * e0 / 3.0  # dev of (e0, 0, 0)
                st.eps_p[keep:, 1:3] = -e0 / 3.0
                t0 = time.perf_counter()
                n_pl = steps_j2(nsteps, cells, grad, vol, u, vel, f, minv, dt, st.eps_p,
                                st.alpha, st.w_plastic, *grains.kernel_args)
                t = time.perf_counter() - t0
                frac[name] = n_pl / (nsteps * nc)
            if r > 0:
                times[name].append(t / (nsteps * nc) * 1e9)
        _progress(f"fused step: round {r}/{repeat} done")
    out = {}
    for name in names:
        out[name] = {"best_ns": min(times[name]), "median_ns": float(np.median(times[name])),
                     "fraction_yielding": frac.get(name, 0.0)}
    base = out["elastic"]
    for name in names[1:]:
        out[name]["overhead_vs_elastic_best"] = out[name]["best_ns"] / base["best_ns"] - 1.0
        out[name]["overhead_vs_elastic_median"] = out[name]["median_ns"] / base["median_ns"] - 1.0
    # Overhead is affine in the yielding fraction: fit it and find where it reaches 40 %.
    fy = np.array([out[k]["fraction_yielding"] for k in names[1:]])
    ov = np.array([out[k]["overhead_vs_elastic_best"] for k in names[1:]])
    slope, icpt = np.polyfit(fy, ov, 1)
    f40 = (0.40 - icpt) / slope if slope > 0 else float("inf")
    return {"n_cells": int(nc), "n_nodes": int(nn), "steps_per_run": nsteps, "cases": out,
            "overhead_fit": {"at_zero_yielding": float(icpt), "per_unit_yielding": float(slope),
                             "yielding_fraction_at_40pct": float(f40)}}


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = res["fused_step"]
    fig, axes = plt.subplots(1, 1 + len(steps), figsize=(4.2 + 3.4 * len(steps), 3.4))
    s = res["stress_ns_per_point"]
    names = list(s)
    axes[0].barh(names, [s[k]["best_ns"] for k in names], color="tab:blue")
    axes[0].set_xlabel("ns per point (best)")
    axes[0].set_title(f"stress(), {res['n_points']:.0e} points", fontsize=9)
    axes[0].invert_yaxis()
    axes[0].tick_params(axis="y", labelsize=7)
    for ax, fs in zip(axes[1:], steps.values()):
        c = fs["cases"]
        names = list(c)
        colors = ["tab:gray"] + ["tab:blue"] * (len(names) - 1)
        ax.bar(range(len(names)), [c[k]["best_ns"] for k in names], color=colors)
        ax.set_xticks(range(len(names)),
                      ["elastic"] + [f"J2\n{100 * c[k]['fraction_yielding']:.0f}%"
                                     for k in names[1:]], fontsize=7)
        ax.axhline(1.4 * c["elastic"]["best_ns"], color="k", ls="--", lw=1, label="elastic + 40 %")
        ax.set_ylabel("ns per cell per step (best)")
        ax.set_title(f"fused P1 step, {fs['n_cells']} cells\n(J2: % of cells yielding)",
                     fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle("Constitutive cost, one core, shared machine (noisy)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="points for the stress() timing")
    ap.add_argument("--nx", default="12,40",
                    help="cubes per side of the step meshes, comma-separated (default 12: "
                         "10 368 cells, data in cache; 40: 384 000 cells, memory-bound)")
    ap.add_argument("--steps", type=int, default=10,
                    help="explicit steps per timed run (at least 4e6 cell-steps per run)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs (best and median kept)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    args = ap.parse_args(argv)
    import numba

    res = {
        "benchmark": "materials",
        "note": "one core, numba-compiled; shared machine with other jobs running, so timings "
                "are noisy upwards (best of repeats and median reported)",
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "numba": numba.__version__, "numpy": np.__version__},
        "n_points": args.n,
        "stress_ns_per_point": bench_stress(args.n, args.repeat),
        "fused_step": {f"nx{nx}": bench_step(nx, args.steps, args.repeat)
                       for nx in (int(v) for v in args.nx.split(","))},
        "memory_bytes_per_point": {
            "state_elastic": 0,
            "state_j2": 6 * 8 + 8 + 8,  # eps_p (6), alpha, w_plastic, float64
            "array_api_strain_and_stress": 2 * 6 * 8,  # eps and sigma arrays of stress()
            "fused_step_mesh_data": 4 * 8 + 12 * 8 + 8,  # cells (int64), gradients, volume
        },
        "target": {"max_plastic_overhead": 0.40},
    }
    for label, fs in res["fused_step"].items():
        c = fs["cases"]
        res["target"][label] = {
            "n_cells": fs["n_cells"],
            "overhead_no_cell_yielding": c["j2_yielding_0"]["overhead_vs_elastic_best"],
            "overhead_every_cell_yielding": c["j2_yielding_1"]["overhead_vs_elastic_best"],
            "yielding_fraction_at_40pct": fs["overhead_fit"]["yielding_fraction_at_40pct"],
        }
        res["target"][label]["met_when_no_cell_yields"] = bool(
            res["target"][label]["overhead_no_cell_yielding"] <= 0.40)
        res["target"][label]["met_when_every_cell_yields"] = bool(
            res["target"][label]["overhead_every_cell_yielding"] <= 0.40)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "materials.json").write_text(json.dumps(res, indent=2) + "\n")
    plot(res, args.out / "materials.png")
    print(json.dumps({"stress": res["stress_ns_per_point"], "target": res["target"]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
