"""1-rank against 2-rank results of a grain assembly in an oedometer (issue 8, item 1).

The ten irregular grains of ``meshes/cluster10.msh`` (segmented and meshed from a synthetic
image, 8,131 tetrahedra) are compressed between fixed frictional walls by a top platen
(displacement control, smooth ramp to a vertical strain; mass-proportional damping keeps the
loose grains from flying), with frictional ``BodyContact`` between
the grains and the thesis's ch. 3.3.1 material (E = 100 GPa, nu = 0.15, yield 10 MPa hardening
to 110 MPa at 0.05, mu = 0.23).

Three runs, all from the same mesh file:

* ``serial``: one rank;
* ``perturbed``: one rank, every initial nodal displacement set to 1e-14 times the sample size
  times a fixed random unit vector (the spread that round-off alone can cause once grains
  rearrange);
* ``parallel``: two ranks (dolfinx's graph partition; contacts between grains on different
  ranks go through the surface halo).

It reports, per history column (top platen force, wall forces, kinetic / internal / plastic /
frictional energy, external work, active contacts), the largest difference between parallel
and serial and between perturbed and serial, relative to the column's largest magnitude, and
the one-step force difference at the start is covered by ``tests/mpi/test_body_contact_mpi.py``.

Usage: ``mpirun -n 2 python benchmarks/mpi_agreement.py [--strain 0.01] [--periods 40]``
(writes ``benchmarks/results/mpi_agreement.json`` and ``.png``).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.meshing.assembly import read_msh
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.materials.hardening import bilinear_hardening
from fem_grains.solver.materials import J2Plastic
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane, smooth_ramp

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"
MESH = ROOT / "meshes" / "cluster10.msh"
COLUMNS = ("top_force", "bottom_force", "contact_force", "contact_n_active", "kinetic", "internal", "plastic",
           "friction", "damping", "external")


def run(comm: MPI.Comm, strain: float, periods: float, damping: float, perturb: float = 0.0) -> tuple[dict, float, int]:
    """One oedometer run; returns (history columns, wall time, cells).

    ``damping`` is the mass-proportional damping times the loading time (dimensionless): the
    loose grains of the cluster would otherwise fly between the walls instead of being pressed.
    """
    mbm = read_msh(MESH, comm)
    E, nu, rho = 100e9, 0.15, 2650.0
    mat = J2Plastic(E, nu, rho, bilinear_hardening(10e6, E, 2e9, eps_p_max=0.05))
    model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
    lo, hi = model.bounding_box()
    size = float(np.max(hi - lo))
    height = float(hi[2] - lo[2])
    c = mat.wave_speed
    t_load = periods * height / c
    # walls on the sample's bounding box (the grains cut by the image box touch them)
    walls = []
    for a, ax in enumerate("xy"):
        for side, (p, sign) in enumerate(((lo, 1.0), (hi, -1.0))):
            n = np.zeros(3)
            n[a] = sign
            walls.append(RigidPlane(f"{ax}_{'min' if side == 0 else 'max'}", p, n, mu=0.23))
    walls.append(RigidPlane("bottom", lo, (0, 0, 1), mu=0.23))
    walls.append(RigidPlane("top", hi, (0, 0, -1), mu=0.23,
                            motion=smooth_ramp((0, 0, -1), strain * height, t_load)))
    contact = BodyContact("contact", mu=0.23)
    solver = ExplicitSolver(model, [contact, *walls], settings=Settings(damping=damping / t_load),
                            travel=strain * height)
    if perturb:
        rng = np.random.default_rng(1)
        d = rng.standard_normal(3)
        solver.u.array[:] = np.tile(perturb * size * d / np.linalg.norm(d), len(model.x0) // 3)
    t0 = time.perf_counter()
    hist = solver.run(t_load, n_records=100, progress=False)
    wall = time.perf_counter() - t0
    cols = {k: hist.array(k).tolist() for k in ("t", *COLUMNS)}
    return cols, wall, model.n_global_cells()


def _rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b)) / scale) if scale > 0 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strain", type=float, default=0.04)
    ap.add_argument("--periods", type=float, default=100.0, help="loading time in transit times of the sample")
    ap.add_argument("--damping", type=float, default=20.0, help="mass-proportional damping x loading time")
    args = ap.parse_args()
    world = MPI.COMM_WORLD
    par, wall_par, n_cells = run(world, args.strain, args.periods, args.damping)
    if world.rank != 0:
        return
    ser, wall_ser, _ = run(MPI.COMM_SELF, args.strain, args.periods, args.damping)
    per, _, _ = run(MPI.COMM_SELF, args.strain, args.periods, args.damping, perturb=1e-14)
    rows = {k: {"parallel_vs_serial": _rel(par[k], ser[k]), "perturbed_vs_serial": _rel(per[k], ser[k])}
            for k in COLUMNS}
    out = {
        "benchmark": "mpi_agreement",
        "mesh": str(MESH.relative_to(ROOT)),
        "n_cells": n_cells,
        "ranks": world.size,
        "vertical_strain": args.strain,
        "loading_transit_times": args.periods,
        "damping_times_loading_time": args.damping,
        "max_rel_difference": rows,
        "max_parallel_vs_serial": max(r["parallel_vs_serial"] for r in rows.values()),
        "max_perturbed_vs_serial": max(r["perturbed_vs_serial"] for r in rows.values()),
        "final": {k: ser[k][-1] for k in COLUMNS},
        "wall_s": {"serial": wall_ser, "parallel": wall_par},
        "machine": platform.processor() or platform.machine(),
        "note": "wall times on a 2-core machine, possibly shared",
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "mpi_agreement.json").write_text(json.dumps(out, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fem_grains.plotting import save_figure

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    t = np.asarray(ser["t"]) * 1e6
    ax.plot(t, ser["top_force"], "k-", label="1 rank")
    ax.plot(t, par["top_force"], "r--", label="2 ranks")
    ax.set_xlabel("time (us)")
    ax.set_ylabel("top platen force (N)")
    ax.legend()
    names = list(rows)
    xk = np.arange(len(names))
    ax2.bar(xk - 0.2, [max(rows[k]["parallel_vs_serial"], 1e-17) for k in names], 0.4, label="2 ranks vs 1")
    ax2.bar(xk + 0.2, [max(rows[k]["perturbed_vs_serial"], 1e-17) for k in names], 0.4,
            label="1e-14 perturbation vs 1")
    ax2.set_yscale("log")
    ax2.set_xticks(xk, names, rotation=45, ha="right")
    ax2.set_ylabel("max relative difference")
    ax2.axhline(1e-6, color="gray", lw=0.8, ls=":")
    ax2.legend(fontsize=8)
    fig.suptitle(f"cluster10 oedometer to {args.strain:g} strain: 1 vs 2 ranks")
    save_figure(fig, OUT / "mpi_agreement.png")
    print(json.dumps({k: out[k] for k in ("max_parallel_vs_serial", "max_perturbed_vs_serial", "wall_s")}))


if __name__ == "__main__":
    main()
