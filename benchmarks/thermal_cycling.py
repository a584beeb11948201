"""App. A thermal cycling: the runs behind docs/thermal_cycling.md, collected into one record.

Usage: ``python benchmarks/thermal_cycling.py RUN_DIR [RUN_DIR ...] --labels L1 L2 ... --out
benchmarks/results/thermal_cycling`` where each RUN_DIR holds a finished ``fem-grains run
thermal_cycling`` (its ``summary.json``): writes ``OUT.json`` (per run: void ratio and Delta D_r
per cycle, the measured packing, wall times, energy balance; the run's scaling) and ``OUT.png``
(e and Delta D_r against the cycle for every run). It runs nothing itself: the runs are
``fem-grains run thermal_cycling --set ...`` (docs/thermal_cycling.md lists the commands).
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

ap = argparse.ArgumentParser()
ap.add_argument("runs", nargs="+")
ap.add_argument("--labels", nargs="+", required=True)
ap.add_argument("--out", default="benchmarks/results/thermal_cycling")
args = ap.parse_args()
if len(args.labels) != len(args.runs):
    raise SystemExit("give one label per run")
record = {"case": "thermal_cycling", "runs": {}}
for label, run in zip(args.labels, args.runs):
    s = json.loads((Path(run) / "summary.json").read_text())
    scene = json.loads((Path(run) / "scene.json").read_text())
    record["runs"][label] = {k: s[k] for k in KEYS} | {"scene": scene}
out = Path(args.out)
out.with_suffix(".json").write_text(json.dumps(record, indent=1))

fig, ax = plt.subplots(1, 2, figsize=(11, 4))
for label, r in record["runs"].items():
    n = list(range(r["cycles_completed"] + 1))
    ax[0].plot(n, [0.0] + [e - r["void_ratio_initial"] for e in r["void_ratio_per_cycle"]], "o-", label=label)
    ax[1].plot(n, [0.0] + r["delta_Dr_per_cycle"], "s-", label=label)
ax[0].set_xlabel("cycle")
ax[0].set_ylabel("e - e_seated (e from the piston height)")
ax[1].set_xlabel("cycle")
ax[1].set_ylabel("Delta D_r (%), symmetric log scale")
ax[1].set_yscale("symlog", linthresh=0.1)
ax[1].set_title("24 glass spheres, container 4 d50, Delta T = 60 K")
ax[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(out.with_suffix(".png"), dpi=110)
print(out.with_suffix(".json"), out.with_suffix(".png"))
