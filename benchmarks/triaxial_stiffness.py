"""Stiffness scaling of the ``triaxial`` scene's grains: what softer grains cost in accuracy.

The step of the explicit update is dt ~ h sqrt(rho / E), the rate of a quasi-static test is set
by the inertial number I = eps_dot d sqrt(rho / p') (GDR MiDi 2004), which does not contain E: at
a fixed I the axial stage takes axial_strain / eps_dot / dt ~ sqrt(E) steps, so grains 100 x
softer than the thesis's 70 GPa run the same test in 10 x fewer steps. What they change is the
stiffness number kappa = E / p' (Roux & Chevoir 2005; Agnolin & Roux 2007: contact deflections of
order (p' / E)^(2/3) d): this benchmark measures how much q, q/p' and eps_v move with it.

Each run is the shipped scene at one ``material.E`` (same ``loading.inertial_number``, same
axial strain, the mass damping alpha held at the same value in 1/s: ``damping_per_load_time`` =
alpha x t_end of that run), for example::

    fem-grains run triaxial --set material.E=700MPa --set loading.inertial_number=2e-3 \\
        --set loading.axial_strain=0.02 --set numerics.damping_per_load_time=15.87 --out E700MPa

This reads the runs (``benchmarks/triaxial_rate.py``'s :func:`read_run`; the ``DIR.log`` of
``/usr/bin/time -v`` beside a run folder for its CPU time) and writes
``benchmarks/results/triaxial_stiffness.json`` (per run: E, kappa = E / sigma_3, steps, wall and
CPU time, the axial stage's E_K/E_U, I, q, q/p', eps_v at common strains and their differences
from the stiffest run) and ``triaxial_stiffness.png``: the curves, and the speed-accuracy chart
(the difference in q from the stiffest run against the steps of the run).

Usage: ``python benchmarks/triaxial_stiffness.py [--load=LABEL:TEXT ...] LABEL=RUN_DIR [...]``
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from triaxial_rate import read_run  # noqa: E402  (the same records, read once)

from fem_grains.plotting import pyplot, save_figure  # noqa: E402

OUT = Path(__file__).parent / "results"
STRAINS = (0.0025, 0.005, 0.0075, 0.01, 0.015, 0.019)


def with_stiffness(run: dict) -> dict:
    """E, kappa, and the series on the axial stage's own strain: softer grains compact more in
    the isotropic stage (0.08 % axially at 700 MPa, 0.58 % at 70 MPa), so the curves are
    compared from the start of the axial loading, (eps - eps_0) / (1 - eps_0)."""
    folder = Path(run["folder"])
    scene = json.loads((folder / "scene.json").read_text())
    run["E"] = float(scene["material"]["E"])
    run["kappa"] = run["E"] / float(scene["loading"]["confining_pressure"])
    with open(folder / "triaxial.csv") as fh:
        before = [float(r["axial_strain"]) for r in csv.DictReader(fh) if float(r["t"]) <= run["t_isotropic_end"]]
    eps0 = before[-1] if before else 0.0
    run["axial_strain_at_isotropic_end"] = eps0
    run["series"]["axial_strain_run"] = run["series"]["axial_strain"]
    run["series"]["axial_strain"] = ((np.array(run["series"]["axial_strain"]) - eps0) / (1.0 - eps0)).tolist()
    eps = np.array(run["series"]["axial_strain"])
    run["at_axial_strain"] = {f"{e:g}": {k: float(np.interp(e, eps, run["series"][k]))
                                         for k in ("q", "q_over_p", "volumetric_strain")}
                              for e in STRAINS if eps.size and eps[-1] >= e}
    summary = json.loads((Path(run["folder"]) / "summary.json").read_text())
    run["isotropic_rel_error_diagonal"] = summary["isotropic_stage"]["rel_error_diagonal"]
    run["dt"] = summary["solver"].get("dt")
    return run


def compare(runs: list[dict]) -> dict:
    """Every run against the stiffest (runs ordered stiffest first)."""
    ref = runs[0]
    out = {}
    for r in runs[1:]:
        out[r["label"]] = {e: {"q_rel_diff": v["q"] / ref["at_axial_strain"][e]["q"] - 1.0,
                               "q_over_p_rel_diff": v["q_over_p"] / ref["at_axial_strain"][e]["q_over_p"] - 1.0,
                               "volumetric_strain_diff": v["volumetric_strain"]
                               - ref["at_axial_strain"][e]["volumetric_strain"]}
                           for e, v in r["at_axial_strain"].items() if e in ref["at_axial_strain"]}
    return out


def plot(runs: list[dict], comparison: dict, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    colour = {}
    for r in runs:
        s = r["series"]
        e = 100 * np.array(s["axial_strain"])
        lab = f"{r['label']} (kappa {r['kappa']:.0e}, {r['steps']:,} steps)"
        c = colour[r["label"]] = ax[0, 0].plot(e, np.array(s["q"]) / 1e3, label=lab)[0].get_color()
        ax[0, 1].plot(e, 100 * np.array(s["volumetric_strain"]), color=c, label=lab)
        ax[1, 0].semilogy(e, r["series_kinetic_to_internal"], color=c, label=f"{r['label']} E_K")
        ax[1, 0].semilogy(e, r["series_fluctuating_kinetic_to_internal"], "--", color=c)
    for lab, d in comparison.items():
        r = next(x for x in runs if x["label"] == lab)
        errs = [abs(v["q_rel_diff"]) * 100 for k, v in d.items() if float(k) >= 0.005]
        if errs:
            ax[1, 1].loglog([r["steps"]], [max(errs)], "o", color=colour[lab])
            ax[1, 1].annotate(f" {lab}: max {max(errs):.1f} %, median {np.median(errs):.1f} %",
                              (r["steps"], max(errs)), fontsize=8)
    ax[1, 1].axvline(runs[0]["steps"], color="k", ls=":", lw=0.8)
    ax[1, 1].annotate(f" {runs[0]['label']} (reference)", (runs[0]["steps"], ax[1, 1].get_ylim()[0]), fontsize=8,
                      rotation=90)
    ax[1, 0].axhline(1e-2, color="k", lw=0.8, ls=":")
    for a, (yl, ti) in zip(ax.flat, (("q (kPa)", "deviatoric stress"), ("eps_v (%, compr. +)", "volumetric strain"),
                                     ("E_K / E_U (solid), E_K' / E_U (dashed)", "kinetic / strain energy"),
                                     ("max |q - q_ref| / q_ref, eps_a >= 0.5 % (%)", "speed against accuracy"))):
        a.set_ylabel(yl)
        a.set_title(ti)
        a.grid(alpha=0.3, which="both")
        a.set_xlabel("axial strain of the axial stage (%)")
    ax[1, 1].set_xlabel("steps of the run")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("triaxial scene: grains' stiffness E at a fixed inertial number (same rate, same damping)")
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv: list[str]) -> None:
    loads = dict(a[len("--load="):].split(":", 1) for a in argv if a.startswith("--load="))
    pairs = [a.split("=", 1) for a in argv if not a.startswith("--")]
    if not pairs:
        raise SystemExit(__doc__)
    runs = sorted((with_stiffness(read_run(lab, Path(d))) for lab, d in pairs), key=lambda r: -r["E"])
    for r in runs:
        r["load"] = loads.get(r["label"])
    comparison = compare(runs)
    OUT.mkdir(exist_ok=True)
    rec = {"benchmark": "triaxial_stiffness", "strains_compared": STRAINS, "reference": runs[0]["label"],
           "comparison": comparison, "runs": runs}
    (OUT / "triaxial_stiffness.json").write_text(json.dumps(rec, indent=1))
    plot(runs, comparison, OUT / "triaxial_stiffness.png")
    for r in runs:
        print(r["label"], {k: r[k] for k in ("E", "steps", "wall_s", "cpu_s", "max_kinetic_to_internal_after_isotropic",
                                             "max_fluctuating_kinetic_to_internal_after_isotropic",
                                             "isotropic_rel_error_diagonal")}, r["steady"])
    print(json.dumps(comparison, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
