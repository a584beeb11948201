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
    ap.add_argument("--h-patch", type=float, default=CASE_ARGS["h_patch"] * 1e6, help="patch element size (um)")
    ap.add_argument("--tag", default="", help="suffix of the record's name (one process per force level)")
    ap.add_argument("--merge", nargs="+", type=Path, default=None,
                    help="merge these per-level records into rough_contact_history_<surface>.json instead of running")
    args = ap.parse_args()
    if args.merge:
        rec = merge(args.merge)
        name = f"rough_contact_history_{args.surface}"
        (args.out / f"{name}.json").write_text(json.dumps(rec, indent=1))
        CASE.plot(rec, args.out / f"{name}.png")
        return
    args.out.mkdir(parents=True, exist_ok=True)
    kw = dict(CASE_ARGS, forces=args.forces, h_patch=args.h_patch * 1e-6)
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
    name = f"rough_contact_history_{args.surface}{args.tag}"
    (args.out / f"{name}.json").write_text(json.dumps(rec, indent=1))
    CASE.plot(rec, args.out / f"{name}.png")
    sc = rec["scalars"]
    for k in sorted(k for k in sc if k.startswith("history_") and isinstance(sc[k], list)):
        print(f"{k}: {sc[k]}")
    print(f"{name}: wall {rec['benchmark']['wall_s']:.0f} s")


def merge(paths: list[Path]) -> dict:
    """One record from per-level records of the same set-up (run as parallel processes): the
    static series over the union of their forces, the history levels and the per-level
    ``history_*`` scalars concatenated in order of the peak force."""
    import numpy as np

    recs = sorted((json.loads(p.read_text()) for p in paths), key=lambda r: r["series"]["history"][0]["peak_force"])
    out = json.loads(json.dumps(recs[0]))
    per_force = {}
    for r in recs:
        s = r["series"]
        for i, f in enumerate(s["force"]):
            per_force[f] = {k: v[i] for k, v in s.items() if isinstance(v, list) and len(v) == len(s["force"])}
    forces = sorted(per_force)
    for k in per_force[forces[0]]:
        out["series"][k] = [per_force[f][k] for f in forces]
    out["series"]["history"] = [lev for r in recs for lev in r["series"]["history"]]
    for k, v in recs[0]["scalars"].items():
        if k.startswith("history_") and isinstance(v, list):
            out["scalars"][k] = [x for r in recs for x in r["scalars"][k]]
    for k in ("max_rel_error_vs_hertz", "max_rel_error_vs_bem"):
        vals = [r["scalars"][k] for r in recs if r["scalars"].get(k) is not None]
        out["scalars"][k] = max(vals) if vals else None
    out["max_rel_error"] = max(r["max_rel_error"] for r in recs)
    out["params"]["forces"] = ",".join(f"{lev['peak_force']:g}" for lev in out["series"]["history"])
    out["wall_s"] = float(np.sum([r["wall_s"] for r in recs]))
    out["benchmark"]["merged_from"] = [p.name for p in paths]
    out["benchmark"]["wall_s_per_level"] = [r["benchmark"]["wall_s"] for r in recs]
    out["benchmark"]["load_average_per_level"] = [r["benchmark"]["load_average"] for r in recs]
    out["benchmark"]["warnings"] = sorted({w for r in recs for w in r["benchmark"]["warnings"]})
    out["benchmark"]["note"] = ("the levels ran as parallel processes (one per peak force) on a 2-core machine shared "
                                "by seven sessions; wall_s is their sum")
    return out


if __name__ == "__main__":
    main()
