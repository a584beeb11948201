"""Loading history of the rough cap (issue 16 item 4; thesis section 6.2.6, Figs. 6-8, 6-9):
``rough_contact --history`` at the thesis's 2/4/8 N unloaded to 1/2/4 N, elastic against
elastic-plastic (yield 10 MPa hardening to 110 MPa at 0.05, ch. 3), pre-loaded against virgin,
with the static elastic solve of the same mesh.

The map: a self-affine Gaussian surface with the thesis's rms height 0.77 um, Hurst exponent
0.8, roll-off wavelength 100 um and short-wavelength cut-off 16 um, on an 80 x 80 grid of 4 um
(316 um square): the elastic-plastic contact at 8 N is about 230 um across (mean pressure
~200 MPa at a 10 MPa yield), so the window must be ~280 um wide, and a 2 um grid over it (as
``benchmarks/rough_contact.py`` uses over 128 um) would quadruple the mesh. h_patch = the map
spacing, 4 um.

    .venv/bin/python benchmarks/rough_history.py [--out benchmarks/results] [--surface rough|smooth] [--forces 2,4,8]

Writes ``rough_contact_history_<surface>.json`` with its charts (``.png``: areas against load;
``_history.png``: the history).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings
from pathlib import Path

import fem_grains  # noqa: F401

from fem_grains.imaging.surface import self_affine_surface, write_height_map
from fem_grains.validation.rough_contact import CASE, RoughContactParams, run_rough_contact

MAP = dict(n=80, spacing=4e-6, hurst=0.8, rms_height=0.77e-6, rolloff_wavelength=100e-6, short_wavelength=16e-6, seed=1)
CASE_ARGS = dict(window=280e-6, h_patch=4e-6, depth=150e-6, h_far=40e-6, fine_depth=10e-6)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    ap.add_argument("--surface", choices=("rough", "smooth"), default="rough")
    ap.add_argument("--forces", default="2,4,8")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    kw = dict(CASE_ARGS, forces=args.forces)
    if args.surface == "rough":
        m = dict(MAP)
        hm = self_affine_surface(m.pop("n"), m.pop("spacing"), m.pop("hurst"), m.pop("rms_height"), **m)
        kw["height_map"] = str(write_height_map(hm, args.out / "rough_contact_history_map.npy", meta=MAP))
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = run_rough_contact(RoughContactParams(**kw), progress=True, history=True)
    rec["params"]["mpi_ranks"] = 1
    rec["benchmark"] = {"map": MAP if args.surface == "rough" else None, "wall_s": time.perf_counter() - t0,
                        "warnings": sorted({str(w.message) for w in caught}),
                        "load_average": os.getloadavg(),
                        "machine": {"node": platform.node(), "cpus": os.cpu_count(),
                                    "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")}}
    name = f"rough_contact_history_{args.surface}"
    (args.out / f"{name}.json").write_text(json.dumps(rec, indent=1))
    CASE.plot(rec, args.out / f"{name}.png")
    sc = rec["scalars"]
    for k in sorted(k for k in sc if k.startswith("history_") and isinstance(sc[k], list)):
        print(f"{k}: {sc[k]}")
    print(f"{name}: wall {rec['benchmark']['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
