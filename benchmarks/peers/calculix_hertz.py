"""A peer side by side: the ``hertz`` sphere in CalculiX's explicit solver and in fem-grains.

The same problem in both codes, in one run on the same machine, one core each:

* the octant of an elastic sphere (thesis Table 4-1: R = 1.1 mm, E = 63 GPa, nu = 0.22,
  rho = 2500 kg/m^3) meshed by gmsh through :func:`fem_grains.meshing.primitives.mesh_spheres`
  at a meshing ratio MR (Eq. 4-1), symmetry planes x = 0, y = 0 and the equator z = 0 (which
  stands for the lower platen), pressed by a rigid flat platen that moves by delta_max = 10 um
  along a smooth step over the ``hertz`` case's loading time (24 dilatational transit times);
* fem-grains: :func:`fem_grains.validation.hertz.run_hertz` on the same mesh (both codes get
  it from :func:`fem_grains.validation.hertz.sphere_octant_arrays`, the same gmsh call; the
  cell counts are checked equal). A mesh is a meshing ratio MR (Eq. 4-1) and an element size
  at the contact h_c (``hertz --h-contact``; none: unrefined);
* CalculiX 2.x (``ccx``): the same nodes and tetrahedra written as C3D4 elements, the platen a
  rigid C3D8 slab (``*RIGID BODY``) whose reference node follows the same smooth step
  (``*AMPLITUDE``), node-to-surface penalty contact of the sphere's cap nodes against the slab
  (``*CONTACT PAIR, TYPE=NODE TO SURFACE``, linear pressure-overclosure) and ``*DYNAMIC,
  EXPLICIT`` with CalculiX's own stable increment. Its penalty slope is set to the one fem-grains
  uses, k_i = s E A_i^2 / V_i (``fem_grains.solver.contact.penalty``), expressed per unit area
  as CalculiX wants it: K = s E median(A_i / V_i) over the cap's nodes (N/m^3).

Rate runs (``--rate``): on meshes too large for CalculiX to load fully here, both codes run
the same problem with the loading compressed to a fraction of its time (``--rate-fraction``,
the platen still travels delta_max, so contact is active in both): only the cost per
cell-step is taken from them.

Compared: cell-steps per second of each code, the wall time to 10 um approach, and the force
error of each against the converged finite-sphere reference
(:func:`fem_grains.analysis.reference_sphere.sphere_between_plates_force`): the largest
|F / F_ref - 1| over delta = 2 .. 10 um, as the ``hertz`` case reports it. The chart puts error
against wall time (speed against accuracy) and the rates side by side.

The script installs nothing: without ``ccx`` on PATH (Debian/Ubuntu: ``apt-get install
calculix-ccx``) it says so and exits with status 0 without writing results.

CalculiX chooses its own stable increment (``Volumetric COURANT``), 15 to 20 times smaller
than fem-grains' 0.9 x the element-by-element critical step on the same mesh; forcing a larger
one (``*DYNAMIC, EXPLICIT, DIRECT``) made no progress in 5 minutes here. Cell-steps per second
compare the cost of one step independently of that choice; the wall time includes it.

Usage: ``python benchmarks/peers/calculix_hertz.py [--both MR:H_C ...] [--fem-only MR:H_C ...]
[--out benchmarks/results/calculix_hertz.json]``, e.g. ``--both 0.12:none 0.09:52um``
(the committed file: the defaults).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import fem_grains  # noqa: F401  (dolfinx_solver before dolfinx)
import numpy as np
from mpi4py import MPI

from fem_grains.geometry import vertex_areas

OUT = Path(__file__).resolve().parents[1] / "results"


def _fmt(v: float) -> str:
    """A number CalculiX's fixed-width reader accepts (at most 20 characters)."""
    return f"{v:.10e}"


def _lines(ids) -> list[str]:
    ids = [str(int(i) + 1) for i in ids]
    return [",".join(ids[j:j + 16]) for j in range(0, len(ids), 16)]


def cap_penalty_slope(x: np.ndarray, cells: np.ndarray, cap: np.ndarray, E: float, s: float) -> float:
    """K = s E median(A_i / V_i) over the cap nodes (N/m^3): fem-grains' k_i = s E A_i^2 / V_i per area."""
    faces = np.concatenate([cells[:, [0, 1, 2]], cells[:, [0, 1, 3]], cells[:, [0, 2, 3]], cells[:, [1, 2, 3]]])
    key = np.sort(faces, axis=1)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = faces[count[inv.ravel()] == 1]
    r = np.linalg.norm(x, axis=1)
    outer = boundary[np.all(r[boundary] > r.max() * (1 - 1e-6), axis=1)]  # sphere surface, not symmetry planes
    area = vertex_areas(x, outer)
    p = x[cells]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])) / 6.0
    v_node = np.bincount(cells.ravel(), np.repeat(vol / 4.0, 4), minlength=len(x))
    return float(s * E * np.median(area[cap] / v_node[cap]))


def write_deck(path: Path, x: np.ndarray, cells: np.ndarray, p, t_load: float, n_print: int) -> dict:
    """The CalculiX input deck of the octant under the rigid platen (SI units)."""
    R, tol = p.R, 1e-9 * p.R
    n = len(x)
    r = np.linalg.norm(x, axis=1)
    a_max = math.sqrt(R * p.delta_max)
    cap = np.where((r > R * (1 - 1e-6)) & (x[:, 2] > R - 4.0 * p.delta_max - 3.0 * a_max * a_max / R))[0]
    K = cap_penalty_slope(x, cells, cap, p.E, p.penalty_scale)
    L = ["*HEADING", "fem-grains peer benchmark: hertz octant (benchmarks/peers/calculix_hertz.py)", "*NODE"]
    L += [f"{i + 1},{_fmt(q[0])},{_fmt(q[1])},{_fmt(q[2])}" for i, q in enumerate(x)]
    w = 3.0 * a_max + 0.1 * R  # the slab covers the contact with room to spare
    slab = [(-0.1 * R, -0.1 * R), (w, -0.1 * R), (w, w), (-0.1 * R, w)]
    h = 0.1 * R
    for k, z in enumerate((R, R + h)):
        L += [f"{n + 1 + 4 * k + j},{_fmt(sx)},{_fmt(sy)},{_fmt(z)}" for j, (sx, sy) in enumerate(slab)]
    ref, rot = n + 9, n + 10
    L += [f"{ref},0,0,{_fmt(R + h)}", f"{rot},0,0,{_fmt(R + h)}"]
    L.append("*ELEMENT,TYPE=C3D4,ELSET=SPHERE")
    L += [f"{k + 1},{c[0] + 1},{c[1] + 1},{c[2] + 1},{c[3] + 1}" for k, c in enumerate(cells)]
    L += ["*ELEMENT,TYPE=C3D8,ELSET=PLATE", f"{len(cells) + 1}," + ",".join(str(n + 1 + i) for i in range(8))]
    for name, ids in (("XSYM", np.where(np.abs(x[:, 0]) < tol)[0]), ("YSYM", np.where(np.abs(x[:, 1]) < tol)[0]),
                      ("ZSYM", np.where(np.abs(x[:, 2]) < tol)[0]), ("CAP", cap)):
        L += [f"*NSET,NSET={name}"] + _lines(ids)
    L += ["*NSET,NSET=REFN", str(ref)]
    L += ["*MATERIAL,NAME=SPHERE", "*ELASTIC", f"{_fmt(p.E)},{p.nu}", "*DENSITY", _fmt(p.rho),
          "*SOLID SECTION,ELSET=SPHERE,MATERIAL=SPHERE", "*SOLID SECTION,ELSET=PLATE,MATERIAL=SPHERE",
          f"*RIGID BODY,ELSET=PLATE,REF NODE={ref},ROT NODE={rot}",
          "*SURFACE,NAME=SLAVE,TYPE=NODE", "CAP", "*SURFACE,NAME=MASTER", "PLATE,S1",
          "*CONTACT PAIR,INTERACTION=PEN,TYPE=NODE TO SURFACE", "SLAVE,MASTER",
          "*SURFACE INTERACTION,NAME=PEN", "*SURFACE BEHAVIOR,PRESSURE-OVERCLOSURE=LINEAR", _fmt(K)]
    ts = np.linspace(0.0, 1.0, 81)
    L.append("*AMPLITUDE,NAME=RAMP")  # the same smooth step as fem_grains.solver.boundaries.smooth_ramp
    L += [f"{_fmt(t * t_load)},{_fmt(t ** 3 * (10.0 - 15.0 * t + 6.0 * t * t))}" for t in ts]
    L += ["*STEP,NLGEOM=NO,INC=100000000", "*DYNAMIC,EXPLICIT", f"{_fmt(t_load / 1e4)},{_fmt(t_load)}",
          "*BOUNDARY", "XSYM,1,1", "YSYM,2,2", "ZSYM,3,3", f"{ref},1,2", f"{rot},1,3",
          "*BOUNDARY,AMPLITUDE=RAMP", f"{ref},3,3,{_fmt(-p.delta_max)}",
          f"*NODE PRINT,NSET=REFN,FREQUENCY={n_print}", "U,RF", "*END STEP"]
    path.write_text("\n".join(L) + "\n")
    return {"penalty_slope_N_per_m3": K, "cap_nodes": int(cap.size)}


_BLOCK = re.compile(r"(displacements|forces) \(\w+,\w+,\w+\) for set REFN and time\s+(\S+)\s+\d+\s+(\S+)\s+(\S+)\s+(\S+)")


def read_dat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(approach, force) of the platen's reference node from CalculiX's ``.dat`` printout (full sphere)."""
    u, f = {}, {}
    for kind, t, _x, _y, z in _BLOCK.findall(path.read_text()):
        (u if kind == "displacements" else f)[float(t)] = float(z)
    times = sorted(set(u) & set(f))
    delta = -np.array([u[t] for t in times])
    force = -4.0 * np.array([f[t] for t in times])  # the octant carries a quarter of the contact force
    return delta, force


def _label(p) -> str:
    return f"MR {p.mr:g}, " + (f"h_c {p.h_contact * 1e6:.0f} um" if p.refine else "unrefined")


def run_ccx(p, workdir: Path, rate_only: bool = False) -> dict:
    """Mesh, write, run CalculiX and measure; returns a record."""
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.validation.hertz import sphere_octant_arrays

    mr = p.mr
    x, cells, _ = sphere_octant_arrays(p)
    t_load = p.load_periods * 2.0 * p.R / LinearElastic(p.E, p.nu, p.rho).wave_speed
    deck = workdir / f"hertz_mr{round(mr * 1000):04d}"
    info = write_deck(deck.with_suffix(".inp"), x, cells, p, t_load, n_print=50)
    env = dict(os.environ, OMP_NUM_THREADS="1", CCX_NPROC_STIFFNESS="1", CCX_NPROC_RESULTS="1")
    t0 = time.perf_counter()
    proc = subprocess.run(["ccx", "-i", deck.name], cwd=workdir, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    log = proc.stdout + proc.stderr
    if proc.returncode != 0 or "*ERROR" in log:
        raise RuntimeError(f"ccx failed at MR {mr}: " + " | ".join(l for l in log.splitlines() if "ERROR" in l)[:500])
    if rate_only:
        dt = float(re.search(r"SELECTED time increment:\s*(\S+)", log).group(1))
        steps = int(math.ceil(t_load / dt))
        return {"code": "calculix", "mesh": _label(p), "rate_only": True, "mr": mr, "h_contact": p.h_contact,
                "n_cells": int(len(cells)), "dt": dt, "steps": steps, "wall_s": wall,
                "cell_steps_per_s": len(cells) * steps / wall}
    dt = float(re.search(r"SELECTED time increment:\s*(\S+)", log).group(1))
    steps = int(math.ceil(t_load / dt))
    delta, force = read_dat(deck.with_suffix(".dat"))
    return {"code": "calculix", "mesh": _label(p), "mr": mr, "h_contact": p.h_contact, "n_cells": int(len(cells)), "n_nodes": int(len(x)), "dt": dt,
            "steps": steps, "wall_s": wall, "cell_steps_per_s": len(cells) * steps / wall,
            "delta": delta, "force": force, **info}


def run_fem(p, rate_only: bool = False) -> dict:
    """fem-grains' ``hertz`` case on the mesh of ``p``."""
    from fem_grains.validation.hertz import run_hertz

    mr = p.mr
    rec = run_hertz(p, MPI.COMM_SELF, progress=False, reference=False)
    if rate_only:
        sol = rec["solver"]
        stepping = rec["wall_s"] - rec["scalars"]["setup_s"]
        return {"code": "fem-grains", "mesh": _label(p), "rate_only": True, "mr": mr, "h_contact": p.h_contact,
                "n_cells": int(sol["n_cells"]), "dt": float(sol["dt"]), "steps": int(sol["steps"]),
                "wall_s": rec["wall_s"], "stepping_s": stepping,
                "cell_steps_per_s": int(sol["n_cells"]) * int(sol["steps"]) / stepping}
    s, sol = rec["series"], rec["solver"]
    steps = int(sol["steps"])
    n_cells = int(sol["n_cells"])
    stepping = rec["wall_s"] - rec["scalars"]["setup_s"]
    return {"code": "fem-grains", "mesh": _label(p), "mr": mr, "h_contact": p.h_contact, "n_cells": n_cells, "dt": float(sol["dt"]), "steps": steps,
            "wall_s": rec["wall_s"], "stepping_s": stepping, "cell_steps_per_s": n_cells * steps / stepping,
            "delta": np.asarray(s["delta"]), "force": np.asarray(s["force"]),
            "max_penetration_fraction": rec["scalars"]["max_penetration_fraction"]}


def force_error(run: dict, p) -> None:
    """``max_rel_error`` against the finite-sphere reference over [delta_min, delta_max] (in place)."""
    from fem_grains.analysis.reference_sphere import sphere_between_plates_force

    d, f = run.pop("delta"), run.pop("force")
    m = (d >= p.delta_min * (1 - 1e-9)) & (d <= p.delta_max * (1 + 1e-9))
    ref = sphere_between_plates_force(d[m], p.R, p.E, p.nu)["force"]
    run["max_rel_error"] = float(np.max(np.abs(f[m] / ref - 1.0)))
    run["force_at_delta_max"] = float(f[m][-1])
    run["reference_at_delta_max"] = float(ref[-1])


def chart(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.3))
    for code, fmt in (("fem-grains", "ro-"), ("calculix", "bs-")):
        every = sorted((r for r in result["runs"] if r["code"] == code), key=lambda r: r["n_cells"])
        runs = sorted((r for r in every if not r.get("rate_only")), key=lambda r: r["wall_s"])
        if not runs:
            continue
        a1.loglog([r["wall_s"] for r in runs], [100 * r["max_rel_error"] for r in runs], fmt, label=code)
        for r in runs:
            a1.annotate(r["mesh"], (r["wall_s"], 100 * r["max_rel_error"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 4))
        a2.loglog([r["n_cells"] for r in every], [r["cell_steps_per_s"] for r in every], fmt, label=code)
    a1.set_xlabel("wall time to 10 um approach (s, one core)")
    a1.set_ylabel("max |F/F_ref - 1| over 2-10 um (%)")
    a1.set_title("speed against accuracy: hertz sphere octant")
    a1.grid(True, which="both", alpha=0.3)
    a1.legend()
    a2.set_xlabel("tetrahedra")
    a2.set_ylabel("cell-steps per second")
    s = result["summary"]
    a2.set_title(f"throughput: fem-grains / CalculiX {s['rate_ratio_min']:.0f}x (smallest) to "
                 f"{s['rate_ratio_largest_mesh']:.0f}x (largest mesh)", fontsize=9)
    a2.grid(True, which="both", alpha=0.3)
    a2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _mesh(text: str):
    """``MR:H_C`` (H_C a length such as ``52um``, or ``none`` for an unrefined mesh) -> HertzParams."""
    from fem_grains.units import to_si
    from fem_grains.validation.hertz import HertzParams

    mr, _, h = text.partition(":")
    if h in ("", "none"):
        return HertzParams(mr=float(mr), refine=False)
    return HertzParams(mr=float(mr), refine=True, h_contact=to_si(h, "length", name="h_contact"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--both", nargs="+", default=["0.12:none", "0.09:52um"],
                    help="meshes MR:H_C run in both codes (H_C the contact element size, or none)")
    ap.add_argument("--fem-only", nargs="+", default=["0.09:26um", "0.045:13um", "0.023:none", "0.023:5.9um"],
                    help="further meshes run in fem-grains only (the accuracy it reaches within CalculiX's wall time)")
    ap.add_argument("--rate", nargs="*", default=["0.045:13um"],
                    help="meshes MR:H_C whose cell-steps per second both codes measure on a compressed loading")
    ap.add_argument("--rate-fraction", type=float, default=0.02, help="loading time of the rate runs (fraction)")
    ap.add_argument("--merge", action="store_true",
                    help="keep the runs of --out (but those of the --rate meshes), run only --rate")
    ap.add_argument("--out", type=Path, default=OUT / "calculix_hertz.json")
    args = ap.parse_args(argv)
    if shutil.which("ccx") is None:
        print("calculix_hertz: CalculiX's ccx is not on PATH (Debian/Ubuntu: apt-get install calculix-ccx); "
              "skipped, nothing written")
        return 0
    both = [_mesh(m) for m in args.both]
    fem_only = [_mesh(m) for m in args.fem_only]
    for p in both + fem_only:
        p.validate()
    p = both[0]
    version = subprocess.run(["ccx", "-v"], capture_output=True, text=True).stdout.strip().splitlines()[-1]
    run_fem(_mesh("0.12:none"))  # compile the kernels first: no JIT time in the measured runs
    runs = json.loads(args.out.read_text())["runs"] if args.merge else []
    rerun = {_label(_mesh(m)) for m in args.rate}
    runs = [r for r in runs if not (r.get("rate_only") and r["mesh"] in rerun)]
    with tempfile.TemporaryDirectory() as tmp:
        for q in [] if args.merge else both:
            c = run_ccx(q, Path(tmp))
            force_error(c, q)
            f = run_fem(q)
            force_error(f, q)
            if f["n_cells"] != c["n_cells"]:
                raise RuntimeError(f"meshes differ ({_label(q)}): {f['n_cells']} against {c['n_cells']} cells")
            runs += [c, f]
            print(f"{_label(q)}: {c['n_cells']} cells; calculix {c['wall_s']:.1f} s, {c['cell_steps_per_s']:.3g} "
                  f"cell-steps/s, error {100 * c['max_rel_error']:.2f} %; fem-grains {f['wall_s']:.1f} s, "
                  f"{f['cell_steps_per_s']:.3g} cell-steps/s, error {100 * f['max_rel_error']:.2f} %", flush=True)
        for text in args.rate:
            q = _mesh(text)
            q.load_periods *= args.rate_fraction
            c = run_ccx(q, Path(tmp), rate_only=True)
            f = run_fem(q, rate_only=True)
            if f["n_cells"] != c["n_cells"]:
                raise RuntimeError(f"meshes differ ({_label(q)}): {f['n_cells']} against {c['n_cells']} cells")
            runs += [c, f]
            print(f"rate, {_label(q)}: {c['n_cells']} cells; calculix {c['cell_steps_per_s']:.3g}, fem-grains "
                  f"{f['cell_steps_per_s']:.3g} cell-steps/s", flush=True)
    for q in [] if args.merge else fem_only:
        f = run_fem(q)
        force_error(f, q)
        runs.append(f)
        print(f"{_label(q)}: fem-grains only, {f['n_cells']} cells, {f['wall_s']:.1f} s, "
              f"error {100 * f['max_rel_error']:.2f} %", flush=True)
    pairs = [(c, f) for c in runs if c["code"] == "calculix"
             for f in runs if f["code"] == "fem-grains" and f["mesh"] == c["mesh"]
             and bool(f.get("rate_only")) == bool(c.get("rate_only"))]
    ratios = [f["cell_steps_per_s"] / c["cell_steps_per_s"] for c, f in pairs]
    accuracy = [r for r in runs if not r.get("rate_only")]
    ccx_best = min((c for c in accuracy if c["code"] == "calculix"), key=lambda r: r["max_rel_error"])
    fem_within = [f for f in accuracy if f["code"] == "fem-grains" and f["wall_s"] <= ccx_best["wall_s"]]
    fem_best = min(fem_within, key=lambda r: r["max_rel_error"]) if fem_within else None
    result = {
        "benchmark": "calculix_hertz",
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": {"cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
                    "state": "shared: other jobs were running, wall times are noisy upwards for both codes alike"},
        "calculix": version,
        "problem": {"R": p.R, "E": p.E, "nu": p.nu, "rho": p.rho, "delta_max": p.delta_max, "delta_min": p.delta_min,
                    "penalty_scale": p.penalty_scale, "load_periods": p.load_periods, "symmetry": "octant"},
        "targets": {"rate_ratio": 50.0, "more_accurate_at_equal_wall_time": True},
        "runs": runs,
        "summary": {
            "rate_ratio_by_mesh": {c["mesh"] + (" (rate run)" if c.get("rate_only") else ""): f["cell_steps_per_s"] / c["cell_steps_per_s"] for c, f in pairs},
            "rate_ratio_min": min(ratios),
            "rate_ratio_largest_mesh": max(pairs, key=lambda cf: cf[0]["n_cells"])[1]["cell_steps_per_s"]
            / max(pairs, key=lambda cf: cf[0]["n_cells"])[0]["cell_steps_per_s"],
            "wall_ratio_by_mesh": {c["mesh"]: c["wall_s"] / f["wall_s"] for c, f in pairs if not c.get("rate_only")},
            "dt_ratio_by_mesh": {c["mesh"]: f["dt"] / c["dt"] for c, f in pairs},
            "calculix_best_error": ccx_best["max_rel_error"], "calculix_best_wall_s": ccx_best["wall_s"],
            "fem_grains_best_error_within_that_wall_time": fem_best["max_rel_error"] if fem_best else None,
            "fem_grains_mesh_of_it": fem_best["mesh"] if fem_best else None,
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    chart(result, args.out.with_suffix(".png"))
    print(f"rate ratio fem-grains / CalculiX: {min(ratios):.0f}x .. {max(ratios):.0f}x; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
