"""Packing of a checkpointed ``thermal_cycling`` (or pouring) state: solid fraction profile and
void ratio in a measurement volume (issue 18, item 2: pouring reports e away from the walls).

Usage: ``python benchmarks/thermal_cycling_packing.py RUN_DIR CHECKPOINT --out
benchmarks/results/thermal_cycling_pour200 [--margin 1.0] [--slice 0.25]``. It rebuilds the run's
model from ``RUN_DIR/scene.json`` (:func:`fem_grains.workflow.thermal_cycling._build`: the same
seeded spheres and mesh), restores the state of ``CHECKPOINT`` and measures, with the exact
clipped solid volume (:mod:`fem_grains.analysis.measurement_volume`):

* phi(z) in slices ``--slice`` d50 thick of the cylinder ``--margin`` d50 inside the wall;
* the top of the sample, z_s: the highest slice whose phi is at least half the mean phi of
  the slices from ``margin`` to the half height;
* phi, e, D_r in the measurement volume ``margin`` d50 from the wall, the base and z_s, with
  the meshed grains' volume and with the true spheres' (the faceting ratio), and the
  piston-free bulk e = pi R^2 z_s / V_s - 1 for comparison.

Writes ``OUT.json`` and ``OUT.png``. Serial. The checkpoint's scene identity is not compared
(keys added after the run started, e.g. ``loading.ramp_fraction``, change only the cycles).
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.analysis.measurement_volume import clipped_volume, polygon_prism_planes, polygon_prism_volume
from fem_grains.scene import resolve_scene
from fem_grains.workflow import thermal_cycling as tc


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("checkpoint")
    ap.add_argument("--out", required=True)
    ap.add_argument("--margin", type=float, default=1.0, help="distance from wall, base and top, d50")
    ap.add_argument("--slice", type=float, default=0.25, help="slice thickness of the profile, d50")
    ap.add_argument("--label", default="")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    scene = json.loads((Path(args.run) / "scene.json").read_text())
    scene.pop("scene_hash", None)  # the run folder's record, not a scene key
    scene = {k: ({kk: vv for kk, vv in v.items() if vv is not None} if isinstance(v, dict) else v)
             for k, v in scene.items()}  # unset optional keys (null in the record)
    s = resolve_scene(scene)
    st = tc._Setup(s)
    model, solver, acts = tc._build(s, st, comm)
    solver.prepare()
    solver.load_checkpoint(args.checkpoint, None)
    t0 = time.perf_counter()
    x = model.x0.reshape(-1, 3) + solver.u.array.reshape(-1, 3)
    p = x[np.asarray(model.cells)]
    d50 = s.grains.d50
    r_in = st.Rc - args.margin * d50
    zc_lo, zc_hi = p[:, :, 2].min(axis=1), p[:, :, 2].max(axis=1)

    def phi(z_lo, z_hi):
        sel = (zc_hi > z_lo) & (zc_lo < z_hi)  # only the cells that reach the slice
        nrm, off = polygon_prism_planes(r_in, z_lo, z_hi, 64)
        return clipped_volume(p[sel], nrm, off) / polygon_prism_volume(r_in, z_lo, z_hi, 64)

    h = args.slice * d50
    z_max = float(x[:, 2].max())
    edges = np.arange(0.0, z_max + h, h)
    prof = np.array([phi(a, b) for a, b in zip(edges[:-1], edges[1:])])
    mid = 0.5 * (edges[:-1] + edges[1:])
    bulk = prof[(mid > args.margin * d50) & (mid < 0.5 * z_max)].mean()
    top = float(edges[1:][np.flatnonzero(prof >= 0.5 * bulk).max()])
    z_lo, z_hi = args.margin * d50, top - args.margin * d50
    phi_voi = phi(z_lo, z_hi) if z_hi > z_lo else float("nan")
    v_mesh = float(np.abs(model.vol).sum())
    facet = v_mesh / st.v_solid_sphere
    g = s.grains

    def dr(e):
        return (g.e_max - e) / (g.e_max - g.e_min)

    e_voi = (1 - phi_voi) / phi_voi
    phi_sph = phi_voi / facet
    e_sph = (1 - phi_sph) / phi_sph
    e_bulk = math.pi * st.Rc**2 * top / v_mesh - 1
    rec = {"case": "thermal_cycling_packing", "label": args.label, "run": str(args.run),
           "checkpoint": str(args.checkpoint), "t": solver.t, "step": solver.step_count,
           "kinetic": solver.energies.kinetic, "n_grains": g.n, "container_diameter_d50": s.container.diameter,
           "n_cells": model.n_global_cells(), "margin_d50": args.margin, "slice_d50": args.slice,
           "profile_z_d50": (mid / d50).tolist(), "profile_phi": prof.tolist(), "bulk_phi_profile": float(bulk),
           "top_d50": top / d50, "highest_node_d50": z_max / d50,
           "measurement_volume": {"radius_d50": r_in / d50, "z_lo_d50": z_lo / d50, "z_hi_d50": z_hi / d50,
                                  "shape": "64-gon prism inscribed in the cylinder"},
           "solid_fraction": phi_voi, "void_ratio": e_voi, "relative_density": dr(e_voi),
           "faceting_mesh_over_sphere": facet, "solid_fraction_spheres": phi_sph, "void_ratio_spheres": e_sph,
           "relative_density_spheres": dr(e_sph), "void_ratio_bulk_top": e_bulk,
           "e_min": g.e_min, "e_max": g.e_max, "wall_s_measure": time.perf_counter() - t0}
    out = Path(args.out)
    out.with_suffix(".json").write_text(json.dumps(rec, indent=1))
    plot(rec, out.with_suffix(".png"))
    print(json.dumps({k: rec[k] for k in ("solid_fraction", "void_ratio", "void_ratio_spheres", "void_ratio_bulk_top",
                                          "top_d50", "wall_s_measure")}))


def plot(rec: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 6))
    ax.plot(rec["profile_phi"], rec["profile_z_d50"], "-", color="C0", label="phi(z), exact clipped solid")
    mv = rec["measurement_volume"]
    ax.axhspan(mv["z_lo_d50"], mv["z_hi_d50"], color="C1", alpha=0.15,
               label=f"measurement volume: phi = {rec['solid_fraction']:.3f}, e = {rec['void_ratio']:.3f}")
    ax.axhline(rec["top_d50"], color="k", lw=0.8, ls="--", label="top of the sample")
    ax.set_xlabel(f"solid fraction in r < {mv['radius_d50']:.1f} d50 (slices {rec['slice_d50']:g} d50)")
    ax.set_ylabel("z / d50")
    ax.set_xlim(0, 1)
    ax.set_title(f"{rec['label']}: {rec['n_grains']} grains, container {rec['container_diameter_d50']:g} d50",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
