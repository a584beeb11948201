"""Issue 14's axial stage: is it quasi-static? The rate check of the ``triaxial`` scene.

A quasi-static test gives the same q(eps_a), q/p'(eps_a) and eps_v(eps_a) at any slower rate.
Each run is the shipped scene to a smaller axial strain at a chosen rate, with the mass damping
held at the shipped scene's (the scene's damping is ``numerics.damping_per_load_time`` / t_end,
t_end = (iso_periods + hold_periods + shear_periods) T, so a run with other ``shear_periods``
sets ``damping_per_load_time = 40 x t_end / (850 T)``)::

    fem-grains run triaxial --set loading.axial_strain=0.03 --set loading.shear_periods=180 \\
        --set numerics.damping_per_load_time=20.235294117647058 --out R180      # the shipped rate
    fem-grains run triaxial --set loading.axial_strain=0.03 --set loading.shear_periods=720 \\
        --set numerics.damping_per_load_time=45.64705882352941 --out R720      # 4 x slower
    fem-grains run triaxial --set loading.axial_strain=0.005 --set loading.shear_periods=480 \
        --set numerics.damping_per_load_time=34.35294117647059 --out R16X      # 16 x slower, to 0.5 %

This reads their ``triaxial.csv`` / ``summary.json`` (and the ``/usr/bin/time -v`` log beside a
run folder, ``DIR.log``, for the CPU time, when there is one) and writes
``benchmarks/results/triaxial_rate.json``: per run the axial strain rate, steps, wall and CPU
time, the axial stage's largest E_K/E_U and fluctuating E_K'/E_U (the grains' kinetic energy
relative to the platens' affine field, ``fem_grains.analysis.affine_motion``), the inertial
number I = eps_dot d sqrt(rho / p') (GDR MiDi 2004; da Cruz et al. 2005), and q, q/p', eps_v
interpolated at common axial strains; the differences of each run from the slowest one that reached each strain. The
picture ``triaxial_rate.png``: q, q/p', eps_v, E_K/E_U and E_K'/E_U (log) and I (log) against
the axial strain.

Usage: ``python benchmarks/triaxial_rate.py [--name=STEM] [--load=LABEL:TEXT ...] LABEL=RUN_DIR [...]``
(``--name``: the results' file stem, default ``triaxial_rate``; ``--strains=0.01,0.05``: the
axial strains compared, of the run: from its start)
(slowest last or first: the runs are ordered by their strain rate).
"""

from __future__ import annotations

import csv
import json
import re
import sys
from pathlib import Path

import numpy as np

from fem_grains.plotting import pyplot, save_figure

OUT = Path(__file__).parent / "results"
#: Axial strains at which the runs' curves are compared (after the smooth start of every run).
STRAINS = (0.001, 0.002, 0.003, 0.004, 0.0049, 0.01, 0.015, 0.02, 0.025, 0.0295)


def read_run(label: str, folder: Path) -> dict:
    """One run's records after the isotropic stage and its figures."""
    summary = json.loads((folder / "summary.json").read_text())
    with open(folder / "triaxial.csv") as fh:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    t0 = summary["t_isotropic_end"]
    axial = [r for r in rows if r["t"] > t0]
    cpu = None
    log = folder.with_suffix(".log")
    if log.exists():
        text = log.read_text(errors="replace")
        m_u = re.search(r"User time \(seconds\): ([\d.]+)", text)
        m_s = re.search(r"System time \(seconds\): ([\d.]+)", text)
        if m_u and m_s:
            cpu = float(m_u.group(1)) + float(m_s.group(1))
    col = {k: np.array([r[k] for r in axial]) for k in ("axial_strain", "q", "q_over_p", "volumetric_strain",
                                                         "kinetic", "internal", "fluctuating_kinetic",
                                                         "inertial_number", "axial_strain_rate", "p")}
    ek = col["kinetic"] / np.maximum(col["internal"], 1e-300)
    ekf = col["fluctuating_kinetic"] / np.maximum(col["internal"], 1e-300)
    # the constant-rate part: after the smooth start (10 % of the stage's time)
    steady = col["axial_strain"] >= 0.1 * summary["axial_strain"]
    eps = col["axial_strain"]
    at = {f"{e:g}": {k: float(np.interp(e, eps, col[k])) for k in ("q", "q_over_p", "volumetric_strain")}
          for e in STRAINS if eps.size and eps[-1] >= e}
    return {
        "label": label, "folder": str(folder), "steps": summary["steps"], "wall_s": summary["wall_s"],
        "setup_s": summary["setup_s"], "cpu_s": cpu, "transit_time_s": summary["transit_time"],
        "axial_strain_end": summary["axial_strain"], "t_isotropic_end": t0,
        "axial_strain_rate": float(np.median(col["axial_strain_rate"][steady])),
        "axial_stage_steps": summary["steps"] - summary["isotropic_stage_end"]["step"],
        "isotropic_stage_end": {k: summary["isotropic_stage_end"].get(k) for k in ("met", "step", "hold_transit_times")},
        "max_kinetic_to_internal_after_isotropic": summary["max_kinetic_to_internal_after_isotropic"],
        "max_fluctuating_kinetic_to_internal_after_isotropic":
            summary["max_fluctuating_kinetic_to_internal_after_isotropic"],
        "steady": {"kinetic_to_internal_median": float(np.median(ek[steady])),
                   "fluctuating_kinetic_to_internal_median": float(np.median(ekf[steady])),
                   "fluctuating_share_of_kinetic_median":
                       float(np.median(col["fluctuating_kinetic"][steady] / np.maximum(col["kinetic"][steady], 1e-300))),
                   "inertial_number_median": float(np.median(col["inertial_number"][steady])),
                   "inertial_number_max": float(np.max(col["inertial_number"][steady]))},
        "at_axial_strain": at, "series": {k: v.tolist() for k, v in col.items()},
        "series_kinetic_to_internal": ek.tolist(), "series_fluctuating_kinetic_to_internal": ekf.tolist(),
    }


def compare(runs: list[dict]) -> dict:
    """Each run's q, q/p', eps_v at the common strains against the slowest run that reached that
    strain (runs ordered slowest first)."""
    out = {}
    for i, r in enumerate(runs):
        d = {}
        for e, vals in r["at_axial_strain"].items():
            ref = next((x for x in runs[:i] if e in x["at_axial_strain"]), None)
            if ref is None:
                continue
            rv = ref["at_axial_strain"][e]
            d[e] = {"against": ref["label"], "q_rel_diff": vals["q"] / rv["q"] - 1.0,
                    "q_over_p_rel_diff": vals["q_over_p"] / rv["q_over_p"] - 1.0,
                    "volumetric_strain_diff": vals["volumetric_strain"] - rv["volumetric_strain"]}
        if d:
            out[r["label"]] = d
    return out


def plot(runs: list[dict], path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(2, 3, figsize=(13, 7.5))
    for r in runs:
        s = r["series"]
        e = 100 * np.array(s["axial_strain"])
        lab = f"{r['label']}: {r['axial_strain_rate']:.3g} 1/s"
        c = ax[0, 0].plot(e, np.array(s["q"]) / 1e3, label=lab)[0].get_color()
        ax[0, 1].plot(e, s["q_over_p"], color=c, label=lab)
        ax[0, 2].plot(e, 100 * np.array(s["volumetric_strain"]), color=c, label=lab)
        ax[1, 0].semilogy(e, r["series_kinetic_to_internal"], color=c, label=f"{r['label']} E_K")
        ax[1, 0].semilogy(e, r["series_fluctuating_kinetic_to_internal"], "--", color=c, label=f"{r['label']} E_K'")
        ax[1, 1].semilogy(e, s["inertial_number"], color=c, label=lab)
        ax[1, 2].plot(e, np.array(s["fluctuating_kinetic"]) / np.maximum(s["kinetic"], 1e-300), color=c, label=lab)
    ax[1, 0].axhline(1e-2, color="k", lw=0.8, ls=":")
    ax[1, 1].axhline(1e-3, color="k", lw=0.8, ls=":")
    for a, yl in zip(ax.flat, ("q (kPa)", "q / p'", "eps_v since the start (%, compr. +)",
                               "E_K / E_U (solid), E_K' / E_U (dashed)", "inertial number I", "E_K' / E_K")):
        a.set_xlabel("axial strain (%)")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8)
    ax[1, 0].legend(fontsize=7)
    ax[0, 0].set_title("deviatoric stress")
    ax[0, 1].set_title("stress ratio")
    ax[0, 2].set_title("volumetric strain")
    ax[1, 0].set_title("kinetic / strain energy (dotted: 1 %)")
    ax[1, 1].set_title("I = eps_dot d sqrt(rho/p') (dotted: 1e-3)")
    ax[1, 2].set_title("share of E_K off the affine field")
    fig.suptitle("triaxial scene, axial stage at several rates (mass damping as shipped)")
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv: list[str]) -> None:
    loads = dict(a[len("--load="):].split(":", 1) for a in argv if a.startswith("--load="))
    name = next((a[len("--name="):] for a in argv if a.startswith("--name=")), "triaxial_rate")
    global STRAINS
    STRAINS = next((tuple(float(v) for v in a[len("--strains="):].split(",")) for a in argv
                    if a.startswith("--strains=")), STRAINS)
    pairs = [a.split("=", 1) for a in argv if not a.startswith("--")]
    if not pairs:
        raise SystemExit(__doc__)
    runs = sorted((read_run(lab, Path(d)) for lab, d in pairs), key=lambda r: r["axial_strain_rate"])
    for r in runs:
        r["load"] = loads.get(r["label"])
    OUT.mkdir(exist_ok=True)
    rec = {"benchmark": name, "strains_compared": STRAINS, "comparison": compare(runs),
           "runs": runs}
    (OUT / f"{name}.json").write_text(json.dumps(rec, indent=1))
    plot(runs, OUT / f"{name}.png")
    for r in runs:
        print(r["label"], {k: r[k] for k in ("axial_strain_rate", "steps", "wall_s", "cpu_s",
                                             "max_kinetic_to_internal_after_isotropic",
                                             "max_fluctuating_kinetic_to_internal_after_isotropic")}, r["steady"])
    print(json.dumps(rec["comparison"], indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
