"""Mesh convergence of the ``rough_contact`` case: contact-area error against wall time.

Two patch element sizes on each of two surfaces (issue 16 item 3, "a mesh-convergence pair"):

* the smooth cap, against Hertz (pi a0^2, Eq. 6-1): h_patch = 3 um and 2 um;
* a synthetic rough cap against the boundary-element solution of the same surface
  (:mod:`fem_grains.validation.bem_contact`): the map is a self-affine Gaussian surface with
  the thesis's rms height 0.77 um, Hurst exponent 0.8, roll-off wavelength 100 um and
  short-wavelength cut-off 16 um on a 64 x 64 grid of 2 um (a scaled-down stand-in for the
  106 um x 106 um, 0.184 um interferometer map of section 6.2.1: the thesis's 2.8 million
  elements do not run here in minutes); h_patch = 4 um (twice the map spacing) and 2 um
  (the map spacing).

Each run writes its record (``rough_contact_<surface>_h<um>.json`` + chart, and the nodal
contact forces at the largest load, ``..._field.npz``, for ``demos/ch6_roughness.py``); the summary
``rough_contact_convergence.json`` and the chart ``rough_contact_convergence.png`` (max area
error over 1-10 N against wall time) go to ``--out``.

    .venv/bin/python benchmarks/rough_contact.py [--out benchmarks/results] [--only smooth|rough]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import fem_grains  # noqa: F401

from fem_grains.imaging.surface import self_affine_surface, write_height_map
from fem_grains.validation.rough_contact import CASE, RoughContactParams, run_rough_contact

MAP = dict(n=64, spacing=2e-6, hurst=0.8, rms_height=0.77e-6, rolloff_wavelength=100e-6, short_wavelength=16e-6, seed=1)
RUNS = [("smooth", 3e-6), ("smooth", 2e-6), ("rough", 4e-6), ("rough", 2e-6)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    ap.add_argument("--only", choices=("smooth", "rough"), default=None)
    ap.add_argument("--reuse", action="store_true", help="take the records already in --out instead of rerunning")
    ap.add_argument("--h-patch", type=float, default=None, help="only this patch size (um)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    m = dict(MAP)
    hm = self_affine_surface(m.pop("n"), m.pop("spacing"), m.pop("hurst"), m.pop("rms_height"), **m)
    map_path = write_height_map(hm, args.out / "rough_contact_map.npy", meta=MAP)
    rows = []
    for surface, h in RUNS:
        if (args.only and surface != args.only) or (args.h_patch and abs(h * 1e6 - args.h_patch) > 1e-9):
            continue
        name = f"rough_contact_{surface}_h{h * 1e6:g}um"
        caught = []
        if args.reuse and (args.out / f"{name}.json").is_file():
            rec = json.loads((args.out / f"{name}.json").read_text())
            wall = rec["wall_s"]
        else:
            p = RoughContactParams(height_map=str(map_path) if surface == "rough" else None, h_patch=h)
            t0 = time.perf_counter()
            with warnings.catch_warnings(record=True) as caught, tempfile.TemporaryDirectory() as tmp:
                warnings.simplefilter("always")
                rec = run_rough_contact(p, progress=True, out_dir=tmp)
                shutil.move(Path(tmp) / "contact_field.npz", args.out / f"{name}_field.npz")
            rec["params"]["mpi_ranks"] = 1
            wall = time.perf_counter() - t0
            (args.out / f"{name}.json").write_text(json.dumps(rec, indent=1))
        CASE.plot(rec, args.out / f"{name}.png")
        sc = rec["scalars"]
        rows.append({"surface": surface, "h_patch": h, "wall_s": wall, "n_cells": sc["n_cells"],
                     "n_nodes": sc["n_nodes"], "n_candidates": sc["n_candidates"],
                     "error_vs_hertz": sc["max_rel_error_vs_hertz"], "error_vs_bem": sc["max_rel_error_vs_bem"],
                     "reference": "BEM" if surface == "rough" else "Hertz",
                     "error": sc["max_rel_error_vs_bem"] if surface == "rough" else sc["max_rel_error_vs_hertz"],
                     "mesh_s": sc["mesh_s"], "factor_s": sc["factor_s"], "contact_s": sc["contact_s"],
                     "warnings": [str(w.message) for w in caught] or rec.get("notes", [])})
        print(f"{name}: error {100 * rows[-1]['error']:.2f} % vs {rows[-1]['reference']}, wall {wall:.1f} s")
    summary = {"benchmark": "rough_contact_convergence", "map": MAP, "rows": rows,
               "machine": {"node": platform.node(), "cpus": os.cpu_count(),
                           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")},
               "note": "wall times on a 2-core machine shared by eight sessions (about 4x slower than alone)"}
    path = args.out / "rough_contact_convergence.json"
    if path.is_file():  # keep the rows of the runs not redone here
        done = {(r["surface"], r["h_patch"]) for r in rows}
        old = json.loads(path.read_text())
        summary["rows"] = [r for r in old["rows"] if (r["surface"], r["h_patch"]) not in done] + rows
    path.write_text(json.dumps(summary, indent=1))
    chart(summary, args.out / "rough_contact_convergence.png")


def chart(summary: dict, path: Path) -> Path:
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for surface, fmt in (("smooth", "ko-"), ("rough", "rs-")):
        rows = sorted((r for r in summary["rows"] if r["surface"] == surface), key=lambda r: r["wall_s"])
        if not rows:
            continue
        ref = rows[0]["reference"]
        ax.plot([r["wall_s"] for r in rows], [100 * r["error"] for r in rows], fmt,
                label=f"{surface} cap vs {ref}")
        for r in rows:
            ax.annotate(f"h {r['h_patch'] * 1e6:g} um, {r['n_cells'] // 1000}k cells", (r["wall_s"], 100 * r["error"]),
                        textcoords="offset points", xytext=(5, 4), fontsize=7)
    ax.axhline(5, color="k", ls=":", lw=0.7, label="5 % (smooth vs Hertz target)")
    ax.axhline(15, color="r", ls=":", lw=0.7, label="15 % (rough vs BEM target)")
    ax.set_xlabel("wall time (s, shared 2-core machine)")
    ax.set_ylabel("max |A_FE / A_ref - 1| over 1-10 N (%)")
    ax.set_title("rough_contact: contact-area error against cost", fontsize=9)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


if __name__ == "__main__":
    main()
