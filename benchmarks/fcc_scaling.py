"""Weak scaling of the FCC triaxial model and the projected cost of the thesis's 2,000-sphere run.

Usage::

    python benchmarks/fcc_scaling.py                 # 1 and 2 ranks (mpirun), JSON + PNG
    python benchmarks/fcc_scaling.py --ranks 1       # one rank only
    mpirun -n R python benchmarks/fcc_scaling.py --worker R   # (what the driver runs)

Weak scaling: rank count r runs an FCC sample between rigid frictionless walls (``rigid_full``,
whole spheres, as the thesis's sample) of 2 x 2 x 2r cubic cells, coarse mesh (so that a rank
holds about the same number of cells), and times ``--steps`` explicit steps (after a warm-up that
compiles the kernels) of the isotropic stage. The figure is the time per cell-step per rank.

Projection: the ``fcc_triaxial_2000`` scene (7 x 7 x 8 cells, 1,913 spheres) has
``cells_per_sphere x 1913`` cells (one sphere meshed with the scene's hybrid mesh here) and
``t_end / dt`` steps (dt: the stable step of the scene's mesh, measured on its unit cell, where the
refined contact patches set it); its time on r ranks is ``steps x cells x t_cell / (r e(r))`` with
``e(r)`` the weak-scaling efficiency measured at 2 ranks, carried to more ranks unchanged (an
assumption: the surface halo exchange of the contact grows with the rank count). The thesis ran
16.2 M elements in about 24 h on one workstation.

Wall times on a shared machine are inflated by other jobs; the JSON says how many cores it saw.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def worker(ranks: int, steps: int, out: Path) -> None:
    import fem_grains  # noqa: F401
    from mpi4py import MPI

    from fem_grains.workflow.fcc_array import FccTriaxialParams, FccTriaxialRun

    comm = MPI.COMM_WORLD
    p = FccTriaxialParams(boundary="rigid_full", cells=(2, 2, 2 * ranks), mr=0.3, core_mr=0.4, h_contact=None,
                       mass_scaling_dt="auto", n_records=20)
    t0 = time.perf_counter()
    run = FccTriaxialRun(p, comm).build()
    t_build = time.perf_counter() - t0
    sol = run.solver
    sol.run(sol.t + 20 * sol.dt, n_records=2, progress=False)  # warm-up: numba compilation
    comm.Barrier()
    t1 = time.perf_counter()
    sol.run(sol.t + steps * sol.dt, n_records=2, progress=False)
    comm.Barrier()
    wall = time.perf_counter() - t1
    cells = run.model.n_global_cells()
    if comm.rank == 0:
        rec = {"ranks": ranks, "cells": cells, "cells_per_rank": cells / ranks, "spheres": len(run.meta["body_ids"]),
               "steps": steps, "wall_s": wall, "s_per_step": wall / steps,
               "s_per_cell_step_per_rank": wall / steps / (cells / ranks), "build_s": t_build,
               "dt": sol.dt}
        out.write_text(json.dumps(rec, indent=1))


def cells_per_sphere(scene) -> int:
    """Cells of one sphere meshed as the scene says (the replicated mesh of fcc_assembly)."""
    from fem_grains.meshing.packings import fcc_sphere_spec
    from fem_grains.meshing.primitives import mesh_spheres

    m = scene.mesh
    rc = m.contact_radius if m.contact_radius is not None else 4 * m.h_contact
    spec = fcc_sphere_spec(scene.sample.R, m.mr, m.core_mr, "full", m.h_contact, rc, m.grading,
                           walls=True)
    _, cells, _ = mesh_spheres([spec])
    return len(cells)


def project(weak: list[dict]) -> dict:
    import fem_grains  # noqa: F401

    from fem_grains.meshing.packings import fcc_sites
    from fem_grains.scene import load_scene, resolve_scene
    from fem_grains.workflow.fcc_array import contact_period

    scene = resolve_scene(load_scene("fcc_triaxial_2000"))
    p = scene.params()
    n_sph = len(fcc_sites(*p.cell_counts, p.R))
    t0 = time.perf_counter()
    cps = cells_per_sphere(scene)
    t_mesh_one = time.perf_counter() - t0
    cells = cps * n_sph
    T = contact_period(p) * max(p.cell_counts)
    t_end = (p.iso_periods + p.hold_periods + p.shear_periods) * T
    one = next(w for w in weak if w["ranks"] == 1)
    # the step of the scene's mesh (its contact patches limit it), from its unit cell
    from dataclasses import replace

    from mpi4py import MPI

    from fem_grains.workflow.fcc_array import FccTriaxialRun

    cell = FccTriaxialRun(replace(p, boundary="symmetric"), MPI.COMM_SELF).build()
    dt = cell.solver.dt
    steps = t_end / dt
    eff2 = None
    two = [w for w in weak if w["ranks"] == 2]
    if two:
        eff2 = one["s_per_cell_step_per_rank"] / two[0]["s_per_cell_step_per_rank"]
    rows = []
    for r in (1, 2, 4, 8, 16, 32, 64, 128, 256):
        e = 1.0 if r == 1 else (eff2 if eff2 is not None else float("nan"))
        hours = steps * cells * one["s_per_cell_step_per_rank"] / (r * e) / 3600.0
        rows.append({"ranks": r, "efficiency": e, "hours": hours})
    return {"spheres": n_sph, "cells_per_sphere": cps, "cells": cells, "t_end": t_end, "dt": dt, "steps": steps,
            "weak_efficiency_2_ranks": eff2, "mesh_one_sphere_s": t_mesh_one, "dt_source": "unit cell of the scene's mesh",
            "unit_cell_cells": cell.model.n_global_cells(), "projection": rows,
            "thesis": {"elements": 16_197_200, "nodes": 4_099_372, "hours": 24.0, "machine": "DELL Precision T7610"}}


def chart(rec: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fem_grains.plotting import save_figure

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    w = rec["weak"]
    ax.plot([x["ranks"] for x in w], [1e9 * x["s_per_cell_step_per_rank"] for x in w], "o-")
    ax.set_xlabel("MPI ranks (cells per rank held about fixed)")
    ax.set_ylabel("time per cell-step per rank (ns)")
    ax.set_title(f"weak scaling, {w[0]['cells_per_rank']:.0f} cells/rank (shared {rec['cpu_count']}-core machine)",
                 fontsize=9)
    pr = rec["projection"]
    rows = [r for r in pr["projection"] if math.isfinite(r["hours"])]
    ax2.loglog([r["ranks"] for r in rows], [r["hours"] for r in rows], "s-", label="projected, fcc_triaxial_2000")
    ax2.axhline(24.0, color="k", ls="--", label="thesis: 24 h, one workstation (Abaqus)")
    ax2.set_xlabel("MPI ranks")
    ax2.set_ylabel("hours")
    ax2.set_title(f"{pr['spheres']} spheres, {pr['cells'] / 1e6:.1f} M cells, {pr['steps'] / 1e3:.0f} k steps",
                  fontsize=9)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=RESULTS / "fcc_scaling.json")
    a = ap.parse_args(argv)
    tmp = a.out.with_suffix(".worker.json")
    if a.worker is not None:
        worker(a.worker, a.steps, tmp.with_name(f"{tmp.stem}{a.worker}.json"))
        return 0
    weak = []
    mpirun = Path(sys.executable).with_name("mpirun")
    for r in a.ranks:
        f = tmp.with_name(f"{tmp.stem}{r}.json")
        cmd = [sys.executable, __file__, "--worker", str(r), "--steps", str(a.steps), "--out", str(a.out)]
        if r > 1:
            cmd = [str(mpirun), "-n", str(r)] + cmd
        env = dict(os.environ, OMP_NUM_THREADS="1")
        subprocess.run(cmd, check=True, env=env)
        weak.append(json.loads(f.read_text()))
        f.unlink()
    rec = {"weak": weak, "cpu_count": os.cpu_count(), "projection": project(weak),
           "note": "shared machine: wall times inflated by other jobs"}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(rec, indent=1))
    png = chart(rec, a.out.with_suffix(".png"))
    for w in weak:
        print(f"{w['ranks']} rank(s): {w['cells']} cells, {1e3 * w['s_per_step']:.1f} ms/step, "
              f"{1e9 * w['s_per_cell_step_per_rank']:.0f} ns per cell-step per rank")
    pr = rec["projection"]
    print(f"fcc_triaxial_2000: {pr['cells'] / 1e6:.2f} M cells, {pr['steps']:.3g} steps; "
          + ", ".join(f"{r['ranks']} ranks {r['hours']:.3g} h" for r in pr["projection"]) + f"; {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
