"""Appendix A of the thesis: thermal cycling densifies a granular sample in a container.

Run: ``python demos/appA_thermal_cycling.py [OUTPUT_FOLDER] [--cycles N] [--grains N]`` (default
``./out/appA``, 3 cycles, 24 grains: about 10 minutes per run on a busy 2-core machine, four runs).

The story of App. A: glass ballotini are poured into a PMMA or an aluminium cylinder, seated
under a 0.7 kPa piston and heated from 25 to 85 C and back once a day. The container expands
more than the grains (Table A-3: alpha_c = 77e-6 or 23.5e-6 1/K, glass 9e-6): at every heating
the grains get room, they fall into it, and at cooling the wall squeezes them back into a denser
arrangement; PMMA, which expands three times as much as aluminium, densifies the sample more
(Table A-2). The demo runs the shipped scene ``thermal_cycling`` four times:

* PMMA and aluminium containers (the comparison of Table A-2);
* a control whose container expands like the grains (alpha_c = alpha_g = 9e-6): what remains
  is the settling that has nothing to do with the temperature;
* PMMA with cycles twice as slow (the rate-independence check of the time compression).

It prints e and Delta D_r after every cycle and draws ``appA_comparison.png``. Read the scaling
(a container 4 grains across; gravity and the piston pressure raised together; a cycle a few
free-fall times long) in ``fem_grains/workflow/thermal_cycling.py`` before comparing numbers with
the thesis: the trend is what this small sample can show.
"""

# %%
import argparse
import json
from pathlib import Path

import fem_grains  # noqa: F401
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene, resolve_scene
from fem_grains.workflow.thermal_cycling import run_scene

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/appA")
ap.add_argument("--cycles", type=int, default=3)
ap.add_argument("--grains", type=int, default=24)
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

runs = {
    "pmma": [],
    "aluminium": ["container.material=aluminium"],
    "control (alpha_c = alpha_g)": ["container.alpha=9e-6"],
    "pmma, cycles 2x slower": ["loading.cycle_fall_times=8.0"],
}
results = {}
for label, sets in runs.items():
    folder = out / {"pmma": "pmma", "aluminium": "aluminium", "control (alpha_c = alpha_g)": "control",
                    "pmma, cycles 2x slower": "pmma_slow"}[label]
    sc = apply_overrides(load_scene("thermal_cycling"), sets + [f"loading.cycles={args.cycles}",
                                                                f"grains.n={args.grains}"])
    summary_file = folder / "summary.json"
    if summary_file.exists():
        results[label] = json.loads(summary_file.read_text())
    else:
        results[label] = run_scene(resolve_scene(sc), folder, MPI.COMM_SELF, progress=True)
    r = results[label]
    print(f"{label}: e0 = {r['void_ratio_initial']:.4f}; e per cycle "
          f"{[round(e, 4) for e in r['void_ratio_per_cycle']]}; Delta D_r (%) "
          f"{[round(d, 2) for d in r['delta_Dr_per_cycle']]}; wall {r['wall_s']:.0f} s")

# %%
fig, ax = plt.subplots(1, 2, figsize=(11, 4))
for label, r in results.items():
    n = list(range(0, r["cycles_completed"] + 1))
    ax[0].plot(n, [r["void_ratio_initial"]] + r["void_ratio_per_cycle"], "o-", label=label)
    ax[1].plot(n, [0.0] + r["delta_Dr_per_cycle"], "s-", label=label)
ax[0].set_xlabel("cycle")
ax[0].set_ylabel("void ratio e (piston height)")
ax[1].set_xlabel("cycle")
ax[1].set_ylabel("Delta D_r (%)")
ax[1].set_title("Table A-2 trend: PMMA > aluminium, most in the first cycles")
ax[0].legend(fontsize=8)
fig.tight_layout()
fig.savefig(out / "appA_comparison.png", dpi=110)
print(f"chart: {out / 'appA_comparison.png'}")
