"""Speed against accuracy of the visual hull (issue 15): pixel size against volume error and wall time.

A sphere and the tilted scalene ellipsoid of the ``visual_hull`` validation case (longest axis
0.75 mm) are photographed N = 25 times, 7.2 degrees apart (the thesis's set-up), at pixel sizes
giving 25 to 300 pixels across; each set is reconstructed (Otsu silhouettes, sub-pixel carving,
no surface or mesh) and its hull volume compared with the exact hull of the 25 silhouettes
(:func:`fem_grains.theory.visual_hull_ellipsoid_volume`). The wall time is that of
:func:`fem_grains.imaging.silhouette.reconstruct` alone (the rendering of the photographs is
not counted), best of ``--repeat`` runs. Writes ``benchmarks/results/visual_hull.json`` and
``visual_hull.png``.

Usage: ``python benchmarks/visual_hull.py [--across 25 50 ...] [--n 25] [--out benchmarks/results]``.
Timings are wall-clock on whatever machine runs it (see the JSON's ``machine`` entry).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np


def run(across: list[int], n: int, repeat: int) -> dict:
    from fem_grains import theory
    from fem_grains.imaging.silhouette import reconstruct
    from fem_grains.imaging.synthetic_photographs import render_photographs
    from fem_grains.validation.visual_hull import VisualHullParams

    angles = np.arange(n) * math.pi / n
    rows = []
    for shape in ("sphere", "ellipsoid"):
        for k in across:
            p = VisualHullParams(shape=shape, pixel_size=0.75e-3 / k)
            A = p.ellipsoid()
            size = int(math.ceil(1.25 * k)) | 1
            ims = render_photographs(A, angles, p.pixel_size, (size, size), noise=0.03 * 160.0, seed=k)
            exact = theory.visual_hull_ellipsoid_volume(A, angles)
            walls = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                rec = reconstruct(ims, p.pixel_size, angles, counts=(), properties=False)
                walls.append(time.perf_counter() - t0)
            rows.append({"shape": shape, "pixels_across": k, "pixel_size": p.pixel_size, "n_voxels": rec.hull.n_voxels,
                         "rel_error": rec.volume / exact - 1.0, "wall_s": min(walls)})
            print(f"{shape:9s} {k:4d} px across: V/V_hull - 1 = {100 * rows[-1]['rel_error']:+.3f} %, "
                  f"{rows[-1]['wall_s']:.2f} s", flush=True)
    return {"n_photographs": n, "rows": rows,
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                        "numba_threads": os.environ.get("NUMBA_NUM_THREADS")}}


def plot(res: dict, path: Path) -> Path:
    from fem_grains.plotting import save_figure
    from fem_grains.validation.framework import pyplot

    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for shape, fmt in (("sphere", "ko-"), ("ellipsoid", "rs-")):
        r = [x for x in res["rows"] if x["shape"] == shape]
        k = [x["pixels_across"] for x in r]
        a.plot(k, [100 * abs(x["rel_error"]) for x in r], fmt, label=shape, ms=4)
        b.plot(k, [x["wall_s"] for x in r], fmt, label=shape, ms=4)
    a.axhline(1.0, color="0.5", ls=":", label="target 1 %")
    ticks = sorted({x["pixels_across"] for x in res["rows"]})
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.minorticks_off()
        ax.set_xlabel("pixels across the grain")
        ax.legend()
    a.set_ylabel("|V_hull / V_hull_exact - 1| (%)")
    b.set_ylabel("reconstruction wall time (s)")
    a.set_title(f"visual hull of N = {res['n_photographs']} photographs: accuracy", fontsize=9)
    b.set_title("silhouettes + carving (no surface, no mesh)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--across", type=int, nargs="+", default=[25, 50, 75, 100, 150, 200, 300])
    ap.add_argument("--n", type=int, default=25)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = ap.parse_args()
    res = run(args.across, args.n, args.repeat)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "visual_hull.json").write_text(json.dumps(res, indent=1))
    print(plot(res, out / "visual_hull.png"))


if __name__ == "__main__":
    main()
