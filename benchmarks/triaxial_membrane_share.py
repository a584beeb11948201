"""Where the confining pressure goes in the ``triaxial`` scene's isotropic stage (issue 14).

Reads ``triaxial.csv`` of runs (``fem-grains run triaxial --set loading.hold_periods=250
--set loading.axial_strain=0.002 --set loading.shear_periods=5``, and the same with more grains)
and draws, against time in transit times t / T of each sample, the radial (mean of xx and yy)
Love-form stresses: the membrane's pressure, its own in-plane tension (``internal``), the
platens' reactions on its rims (``rim``), and the grains' volume-averaged stress, which at
equilibrium is their sum; plus the same for zz. Writes ``benchmarks/results/triaxial_membrane_share.png``
and prints the shares at the last record of each run.

Usage: ``python benchmarks/triaxial_membrane_share.py [--T=LABEL:SECONDS ...] [--t-iso=400] [--at=T_OVER_T] [--png=NAME]
LABEL=RUN_DIR_OR_CSV [...]``
(``--T``: the run's transit time, ``transit_time`` of its summary, for the t / T axis)
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

from fem_grains.plotting import pyplot, save_figure

OUT = Path(__file__).parent / "results"


def read(path: Path) -> dict[str, np.ndarray]:
    """Columns of a run's records (``triaxial.csv``, or ``records.json`` of a run in progress)."""
    path = Path(path)
    if path.is_dir() and (path / "triaxial.csv").exists():
        path = path / "triaxial.csv"
    if path.is_dir():  # a run still in progress: its resumable records
        rows = json.loads((path / "records.json").read_text())["rows"]
    else:
        with open(path) as fh:
            rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def main(argv: list[str]) -> None:
    runs = [a.split("=", 1) for a in argv]
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for (label, where), colr in zip(runs, ("C0", "C1", "C2", "C3")):
        col = read(Path(where))
        T = sys_T.get(label)  # the sample's transit time H / c (summary.json: transit_time)
        t = col["t"] / T if T else col["t"] * 1e6
        if T:  # the isotropic stage only (the switch to the axial stage is a transient of its own)
            keep = t <= t_iso
            col = {k: v[keep] for k, v in col.items()}
            t = t[keep]
        rad = {k: 0.5 * (col[f"membrane_{k}_stress_xx"] + col[f"membrane_{k}_stress_yy"]) / 1e3
               for k in ("pressure", "internal", "rim")}
        g = 0.5 * (col["average_grain_stress_xx"] + col["average_grain_stress_yy"]) / 1e3
        ax[0].plot(t, g, "-", color=colr, lw=2, label=f"{label}: grains (average)")
        ax[0].plot(t, rad["pressure"], ":", color=colr, label=f"{label}: pressure")
        ax[0].plot(t, rad["internal"], "--", color=colr, label=f"{label}: membrane tension")
        ax[0].plot(t, rad["rim"], "-.", color=colr, label=f"{label}: rim reactions")
        ax[1].plot(t, col["average_grain_stress_zz"] / 1e3, "-", color=colr, lw=2, label=f"{label}: grains zz")
        ax[1].plot(t, -col["sigma_a"] / 1e3, ":", color=colr, label=f"{label}: applied -sigma_a")
        ax[1].plot(t, col["membrane_internal_stress_zz"] / 1e3, "--", color=colr, label=f"{label}: membrane tension zz")
        ax[1].plot(t, col["membrane_rim_stress_zz"] / 1e3, "-.", color=colr, label=f"{label}: rim reactions zz")
        # the last record of the isotropic stage (t <= t_iso, default 150 + 250 T), and the record
        # nearest a t / T common to all runs (--at)
        for name, i in (("end of the isotropic stage", int(np.flatnonzero(t <= t_iso)[-1])),
                        (f"t/T ~ {at:g}", int(np.argmin(abs(t - at))) if at else None)):
            if i is None:
                continue
            p = rad["pressure"][i]
            print(f"{label}, {name}: t/T {t[i]:.0f}: grains {g[i]:.1f} kPa radially = pressure {p:.1f} + tension "
                  f"{rad['internal'][i]:.1f} + rims {rad['rim'][i]:+.1f} (the membrane keeps "
                  f"{100 * (rad['internal'][i] + rad['rim'][i]) / -p:.1f} %; grains {100 * (g[i] / p - 1):+.1f} % of the "
                  f"applied, KE/IE {col['kinetic'][i] / max(col['internal'][i], 1e-300):.3g}); zz grains "
                  f"{col['average_grain_stress_zz'][i] / 1e3:.1f} vs {-col['sigma_a'][i] / 1e3:.1f} kPa")

    for a, title in zip(ax, ("radial: (xx + yy) / 2", "axial: zz")):
        a.set_xlabel("t / T (transit times)" if sys_T else "t (us)")
        a.set_ylabel("Love-form stress (kPa, tension +)")
        a.set_title(title, fontsize=9)
        a.axhline(0.0, color="k", lw=0.5)
        a.legend(fontsize=6)
    fig.suptitle("where the confining pressure goes: grains receive pressure + membrane tension + rim reactions")
    fig.tight_layout()
    print(save_figure(fig, OUT / out_name))


sys_T: dict[str, float] = {}
t_iso = 400.0
at = 0.0
out_name = "triaxial_membrane_share.png"

if __name__ == "__main__":
    args = []
    for a in sys.argv[1:]:
        if a.startswith("--T="):  # --T=label:seconds
            k, v = a[4:].split(":")
            sys_T[k] = float(v)
        elif a.startswith("--t-iso="):  # end of the isotropic stage, t / T
            t_iso = float(a[8:])
        elif a.startswith("--at="):  # a t / T to compare the runs at
            at = float(a[5:])
        elif a.startswith("--png="):  # the picture's name in benchmarks/results
            out_name = a[6:]
        else:
            args.append(a)
    main(args)
