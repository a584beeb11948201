"""App. A thermal cycling: the runs behind docs/thermal_cycling.md, collected into one record.

Usage: ``python benchmarks/thermal_cycling.py RUN_DIR [RUN_DIR ...] --labels L1 L2 ... --out
benchmarks/results/thermal_cycling`` where each RUN_DIR holds a finished ``fem-grains run
thermal_cycling`` (its ``summary.json``): writes ``OUT.json`` (per run: void ratio and Delta D_r
per cycle, the measured packing, wall times, energy balance; the run's scaling) and ``OUT.png``
(e and Delta D_r against the cycle for every run). It runs nothing itself: the runs are
``fem-grains run thermal_cycling --set ...`` (docs/thermal_cycling.md lists the commands).

A RUN may also be ``RECORD.json#LABEL``: the run ``LABEL`` of a record this script wrote before
(the same keys and the run's resolved scene with its hash), so that a committed run enters a new
comparison without being run again. ``--compare A B`` (repeatable) adds the per-cycle difference
of Delta D_r between runs A and B (piston height and measurement volume) over the cycles both
completed, and its largest magnitude: two seeds give the seed spread, two rates the rate effect.
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

KEYS = ("container", "alpha_container", "cycles_completed", "void_ratio_initial", "void_ratio_per_cycle",
        "delta_Dr_per_cycle", "piston_height_per_cycle", "solid_fraction_per_cycle",
        "measured_solid_fraction_per_cycle", "measured_coordination_per_cycle", "kinetic_over_cycle_work",
        "energy_balance_residual", "steps", "dt", "n_cells", "ranks", "wall_s", "wall_s_per_stage", "pour", "scaling")
#: keys added later (measurement volume, faceting, where E_K peaks); absent from older summaries
OPTIONAL = ("measured_void_ratio_initial", "measured_void_ratio_per_cycle", "measured_relative_density_per_cycle",
            "measured_delta_Dr_per_cycle", "measured_void_ratio_spheres_per_cycle", "measured_volume", "faceting",
            "void_ratio_spheres_per_cycle", "kinetic_peak_phase", "kinetic_start_over_peak", "ramp_fraction",
            "complete", "tapping", "contact_added_mass_fraction", "penalty_scale")


def project(n: list[int], y: list[float], n_to: int) -> dict:
    """Delta D_r(N) fitted by least squares with two forms and evaluated at ``n_to`` cycles:
    logarithmic a + b ln N (compaction of a tapped or cycled granular packing grows with ln N
    over decades, Knight et al. 1995) and saturating a (1 - exp(-N / N0)) (N0 scanned); the
    spread of the two is the projection's uncertainty (with few cycles the forms part fast)."""
    import numpy as np

    n = np.asarray(n, float)
    y = np.asarray(y, float)
    out = {"n_fit": len(n), "n_to": n_to}
    if len(n) < 3:
        return out | {"note": "fewer than 3 cycles: no projection"}
    A = np.column_stack([np.ones_like(n), np.log(n)])
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    rms_log = float(np.sqrt(np.mean((A @ [a, b] - y) ** 2)))
    best = None
    for n0 in np.geomspace(0.2, 200.0, 400):
        f = 1 - np.exp(-n / n0)
        amp = float(f @ y / (f @ f))
        r = float(np.sqrt(np.mean((amp * f - y) ** 2)))
        if best is None or r < best[2]:
            best = (amp, n0, r)
    amp, n0, rms_sat = best
    return out | {"log": {"a": float(a), "b": float(b), "rms": rms_log, "at_n_to": float(a + b * np.log(n_to)),
                          "at_5": float(a + b * np.log(5))},
                  "saturating": {"amplitude": amp, "n0": float(n0), "rms": rms_sat,
                                 "at_n_to": float(amp * (1 - np.exp(-n_to / n0))),
                                 "at_5": float(amp * (1 - np.exp(-5 / n0)))}}

def load_run(arg: str) -> tuple[dict, dict]:
    """(summary, resolved scene) of a run folder, or of run LABEL in ``RECORD.json#LABEL``."""
    path, _, label = arg.partition("#")
    if label and path.endswith(".json") and Path(path).is_file():
        runs = json.loads(Path(path).read_text())["runs"]
        if label not in runs:
            raise SystemExit(f"{path} has no run {label!r} (it has {sorted(runs)})")
        r = dict(runs[label])
        r.pop("projection", None)
        return r, r.pop("scene")
    return json.loads((Path(arg) / "summary.json").read_text()), json.loads((Path(arg) / "scene.json").read_text())


def compare(a: dict, b: dict) -> dict:
    """Delta D_r of run b minus run a, cycle by cycle over the cycles both completed (per cent)."""
    n = min(a["cycles_completed"], b["cycles_completed"])
    out = {"cycles": n, "scene_hashes": [a["scene_hash"], b["scene_hash"]]}
    for key in ("delta_Dr_per_cycle", "measured_delta_Dr_per_cycle"):
        if key in a and key in b:
            d = [y - x for x, y in zip(a[key][:n], b[key][:n])]
            out[key.replace("_per_cycle", "_difference_per_cycle")] = d
            out[key.replace("_per_cycle", "_max_abs_difference")] = max(abs(v) for v in d) if d else None
    return out


ap = argparse.ArgumentParser()
ap.add_argument("runs", nargs="+")
ap.add_argument("--labels", nargs="+", required=True)
ap.add_argument("--out", default="benchmarks/results/thermal_cycling")
ap.add_argument("--project", type=int, default=0, help="project Delta D_r to this many cycles (0: no)")
ap.add_argument("--fit-cycles", type=int, default=0,
                help="fit the projection to the first K cycles only (0: all); checks it against the cycles run")
ap.add_argument("--measured", action="store_true", help="also plot the measurement volume's Delta D_r")
ap.add_argument("--title", default="200 glass spheres, container 8 d50, Delta T = 60 K")
ap.add_argument("--compare", nargs=2, action="append", default=[], metavar=("A", "B"),
                help="record Delta D_r of run B minus run A per cycle (labels)")
args = ap.parse_args()
if len(args.labels) != len(args.runs):
    raise SystemExit("give one label per run")
record = {"case": "thermal_cycling", "runs": {}}
for label, run in zip(args.labels, args.runs):
    s, scene = load_run(run)
    record["runs"][label] = ({k: s[k] for k in KEYS} | {k: s[k] for k in OPTIONAL if k in s} |
                             {"scene_hash": scene["scene_hash"], "source": run, "scene": scene})
    if args.project:
        r = record["runs"][label]
        k = r["cycles_completed"] if args.fit_cycles <= 0 else min(args.fit_cycles, r["cycles_completed"])
        n = list(range(1, k + 1))
        r["projection"] = {"piston": project(n, r["delta_Dr_per_cycle"][:k], args.project)}
        if "measured_delta_Dr_per_cycle" in r:
            r["projection"]["measured"] = project(n, r["measured_delta_Dr_per_cycle"][:k], args.project)
        if k < r["cycles_completed"]:  # also the fit to every cycle run
            r["projection"]["piston_all_cycles"] = project(list(range(1, r["cycles_completed"] + 1)),
                                                           r["delta_Dr_per_cycle"], args.project)
        if r["cycles_completed"] >= args.project and k < args.project:  # the projection against the run
            r["projection"]["piston"]["run_at_n_to"] = r["delta_Dr_per_cycle"][args.project - 1]
for a, b in args.compare:
    if a not in record["runs"] or b not in record["runs"]:
        raise SystemExit(f"--compare {a!r} {b!r}: give labels of the runs ({sorted(record['runs'])})")
    record.setdefault("comparisons", {})[f"{b} - {a}"] = compare(record["runs"][a], record["runs"][b])
out = Path(args.out)
out.with_suffix(".json").write_text(json.dumps(record, indent=1))

fig, ax = plt.subplots(1, 3, figsize=(16, 5.6))
for label, r in record["runs"].items():
    n = list(range(r["cycles_completed"] + 1))
    ax[0].plot(n, [0.0] + [e - r["void_ratio_initial"] for e in r["void_ratio_per_cycle"]], "o-", label=label)
    line, = ax[1].plot(n, [0.0] + r["delta_Dr_per_cycle"], "s-", label=f"{label} (piston height)")
    ax[2].semilogy(n[1:], r["kinetic_over_cycle_work"], "o-", color=line.get_color(), label=label)
    if args.measured and "measured_delta_Dr_per_cycle" in r:
        ax[1].plot(n, [0.0] + r["measured_delta_Dr_per_cycle"], "^--", color=line.get_color(), ms=4,
                   label=f"{label} (measurement volume)")
    pr = r.get("projection", {}).get("piston", {})
    if "log" in pr:
        import numpy as np

        nn = np.arange(1, pr["n_to"] + 1)
        ax[1].plot(nn, pr["log"]["a"] + pr["log"]["b"] * np.log(nn), ":", color=line.get_color(), lw=1)
        ax[1].plot(nn, pr["saturating"]["amplitude"] * (1 - np.exp(-nn / pr["saturating"]["n0"])), "-.",
                   color=line.get_color(), lw=0.8)
ax[0].set_xlabel("cycle")
ax[0].set_ylabel("e - e_seated (e from the piston height)")
ax[1].set_xlabel("cycle")
ax[1].set_ylabel("Delta D_r (%), symmetric log scale")
if args.project:
    ax[1].text(0.02, 0.98, f"fits to {args.fit_cycles or 'all'} cycles: a + b ln N dotted, A (1 - exp(-N/N0)) dash-dot",
               transform=ax[1].transAxes, fontsize=7, va="top")
ax[1].set_yscale("symlog", linthresh=0.1)
ax[2].set_xlabel("cycle")
ax[2].set_ylabel("max E_K in the cycle / the cycle's external work")
ax[2].set_title("quasi-static check (issue 18, item 5)")
ax[2].text(0.02, 0.02, "colours: the runs of the legend below", transform=ax[2].transAxes, fontsize=7)
ax[1].set_title(args.title)
ax[1].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
fig.tight_layout()
fig.savefig(out.with_suffix(".png"), dpi=110)
print(out.with_suffix(".json"), out.with_suffix(".png"))
