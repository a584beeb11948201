"""Appendix A of the thesis: thermal cycling densifies a granular sample in a container.

Run: ``python demos/appA_thermal_cycling.py [OUTPUT_FOLDER]`` (default ``./out/appA``): tells the
story from the committed runs of the shipped scene ``thermal_cycling``
(``benchmarks/results/thermal_cycling_200.json`` and ``thermal_cycling_rate_200.json``) in a few
seconds and draws ``appA_comparison.png``. ``--run`` runs the simulations themselves instead:
the shipped scene (200 grains, 8-d50 container) four times, ``--cycles`` cycles each (5; the slow
run 3); each run is 60,000-85,000 steps, 15-30 min serial on a loaded 2-core machine (1.5-2 h in
all; a run folder that holds a finished ``summary.json`` is reused, so an interrupted demo
continues where it stopped). ``--set KEY=VALUE`` changes the scene of every run (e.g.
``--set grains.seed=2``).

The story of App. A: glass ballotini are poured into a PMMA or an aluminium cylinder, seated
under a 0.7 kPa piston and heated from 25 to 85 C and back once a day. The container expands
more than the grains (Table A-3: alpha_c = 77e-6 or 23.5e-6 1/K, glass 9e-6): at every heating
the grains get room, they fall into it, and at cooling the wall squeezes them back into a denser
arrangement; PMMA, which expands three times as much as aluminium, densifies the sample more,
and most of the change comes in the first cycles (Table A-2). The runs:

* PMMA and aluminium containers (the comparison of Table A-2);
* a control whose container expands like the grains (alpha_c = alpha_g = 9e-6): what remains
  is the end of the seating and the grains' own expansion, nothing differential;
* PMMA with cycles twice as slow (the rate-independence check of the time compression), against
  the spread of two seeds (from the committed record; ``--run`` runs one seed).

Read the scaling (a container 8 grains across, H/D = 0.47; gravity and the piston pressure raised
together; a day-long cycle compressed to 4 free-fall times) in
``fem_grains/scenes/thermal_cycling.toml`` and ``docs/thermal_cycling.md`` before comparing
numbers with the thesis: the trend is what this small sample can show.
"""

# %%
import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
#: label -> (run folder under OUT with --run, --set overrides, run label in the committed record)
RUNS = {
    "pmma": ("pmma", [], "pmma"),
    "aluminium": ("aluminium", ["container.material=aluminium"], "aluminium"),
    "control (alpha_c = alpha_g)": ("control", ["container.alpha=9e-6"], "control (alpha_c = alpha_g)"),
    "pmma, cycles 2x slower": ("pmma_slow", ["loading.cycle_fall_times=8.0"], "pmma, cycles 2x slower"),
}
#: the second seed's runs in the committed record (the seed spread)
SEED2 = {"pmma": "pmma seed 2", "aluminium": "aluminium seed 2"}

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/appA")
ap.add_argument("--run", action="store_true", help="run the simulations (1.5-2 h serial) instead of reading "
                "the committed results")
ap.add_argument("--cycles", type=int, default=5, help="with --run: cycles per run (the slow run: at most 3)")
ap.add_argument("--set", action="append", default=[], help="with --run: KEY=VALUE for every run")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)


def committed() -> dict[str, dict]:
    """The runs of the committed records, by label."""
    runs = {}
    for name in ("thermal_cycling_200.json", "thermal_cycling_rate_200.json"):
        f = RESULTS / name
        if f.exists():
            runs.update({label: r for label, r in json.loads(f.read_text())["runs"].items() if label not in runs})
    return runs


def simulate() -> dict[str, dict]:
    """Run the shipped scene for every entry of RUNS (reusing finished run folders)."""
    import fem_grains  # noqa: F401
    from mpi4py import MPI

    from fem_grains.scene import apply_overrides, load_scene, resolve_scene
    from fem_grains.workflow.thermal_cycling import run_scene

    runs = {}
    for label, (folder, sets, _) in RUNS.items():
        cycles = min(args.cycles, 3) if "slower" in label else args.cycles
        summary = out / folder / "summary.json"
        if summary.exists() and json.loads(summary.read_text()).get("complete", True):
            runs[label] = json.loads(summary.read_text())
            continue
        sc = apply_overrides(load_scene("thermal_cycling"), list(args.set) + sets + [f"loading.cycles={cycles}"])
        print(f"running {label} ({cycles} cycles) into {out / folder} ...", flush=True)
        runs[label] = run_scene(resolve_scene(sc), out / folder, MPI.COMM_SELF, progress=False)
    return runs


runs = simulate() if args.run else committed()
if not runs:
    raise SystemExit(f"no committed results under {RESULTS}: run with --run")
source = f"simulated into {out}" if args.run else f"committed runs ({RESULTS})"
print(f"App. A thermal cycling, shipped scene `thermal_cycling`: {source}")
for label, (_, _, rec_label) in RUNS.items():
    r = runs.get(label if args.run else rec_label)
    if r is None:
        continue
    print(f"  {label}: e seated {r['void_ratio_initial']:.5f}; e per cycle {[round(e, 5) for e in r['void_ratio_per_cycle']]}; "
          f"Delta D_r (%) {[round(d, 3) for d in r['delta_Dr_per_cycle']]}; max E_K / cycle work "
          f"{max(r['kinetic_over_cycle_work']):.2e}; wall {r['wall_s']:.0f} s")

for label in SEED2.values():
    r = runs.get(label) if not args.run else None
    if r is not None:
        print(f"  {label}: e seated {r['void_ratio_initial']:.5f}; Delta D_r (%) "
              f"{[round(d, 3) for d in r['delta_Dr_per_cycle']]}; max E_K / cycle work "
              f"{max(r['kinetic_over_cycle_work']):.2e}; wall {r['wall_s']:.0f} s")

# %% the story in numbers
pm, al = runs.get("pmma"), runs.get("aluminium")
if pm and al:
    n = min(pm["cycles_completed"], al["cycles_completed"])
    ratio = [p / a for p, a in zip(pm["delta_Dr_per_cycle"][:n], al["delta_Dr_per_cycle"][:n])]
    print(f"PMMA densifies {min(ratio):.1f}-{max(ratio):.1f} x more than aluminium after every cycle "
          "(Table A-2: more in PMMA)")
    for label, r in (("PMMA", pm), ("aluminium", al)):
        d = r["delta_Dr_per_cycle"]
        print(f"{label}: the first cycle gives {100 * d[0] / d[-1]:.0f} % of the {len(d)}-cycle change "
              f"(Table A-2: most of it early)")
pm2, al2 = runs.get(SEED2["pmma"]), runs.get(SEED2["aluminium"])
if pm2 and al2:
    print(f"seed 2: PMMA {pm2['delta_Dr_per_cycle'][-1]:.3f} % against aluminium {al2['delta_Dr_per_cycle'][-1]:.3f} % "
          f"after {pm2['cycles_completed']} cycles (first cycle {100 * pm2['delta_Dr_per_cycle'][0] / pm2['delta_Dr_per_cycle'][-1]:.0f} "
          "% of PMMA's change); read aluminium's change against the seated "
          "reference's resolution, +-0.24 % (docs/thermal_cycling.md)")
ctl = runs.get("control (alpha_c = alpha_g)")
if ctl and pm:
    print(f"control (no differential expansion): Delta D_r {ctl['delta_Dr_per_cycle'][0]:.3f} % after cycle 1 against "
          f"PMMA's {pm['delta_Dr_per_cycle'][0]:.3f} %: the rest is the container's expansion")
slow = runs.get("pmma, cycles 2x slower")
if slow and pm:
    k = min(slow["cycles_completed"], pm["cycles_completed"])
    rate = max(abs(a - b) for a, b in zip(slow["delta_Dr_per_cycle"][:k], pm["delta_Dr_per_cycle"][:k]))
    line = f"rate check (cycles 2x slower, same seed, {k} cycles): Delta D_r changes by at most {rate:.3f} %"
    if pm2:
        spread = max(abs(a - b) for a, b in zip(pm2["delta_Dr_per_cycle"][:k], pm["delta_Dr_per_cycle"][:k]))
        line += f", the two seeds differ by up to {spread:.3f} % ({'within' if rate < spread else 'NOT within'} the spread)"
    print(line)

# %%
fig, ax = plt.subplots(1, 2, figsize=(12, 4.3))
shown = dict(runs) if args.run else {lab: runs[rec] for lab, (_, _, rec) in RUNS.items() if rec in runs}
if not args.run:
    shown.update({v: runs[v] for v in SEED2.values() if v in runs})
for label, r in shown.items():
    n = list(range(0, r["cycles_completed"] + 1))
    style = "--" if "seed 2" in label else "-"
    ax[0].plot(n, [0.0] + [e - r["void_ratio_initial"] for e in r["void_ratio_per_cycle"]], "o" + style, label=label)
    ax[1].plot(n, [0.0] + r["delta_Dr_per_cycle"], "s" + style, label=label)
ax[0].set_xlabel("cycle")
ax[0].set_ylabel("e - e_seated (e from the piston height)")
ax[0].set_title("200 glass spheres, 8-d50 container, Delta T = 60 K")
ax[1].set_xlabel("cycle")
ax[1].set_ylabel("Delta D_r (%), symmetric log scale")
ax[1].set_yscale("symlog", linthresh=0.1)
ax[1].set_title("Table A-2 trend: PMMA > aluminium, most in the first cycles")
ax[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(out / "appA_comparison.png", dpi=110)
print(f"chart: {out / 'appA_comparison.png'}")
