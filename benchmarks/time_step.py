"""The time step the mesh allows, and what mass scaling does to the result (issue 19, item 2).

For each ``grains`` scene named (default: ``default`` and ``oedometer``) the scene's grains are
meshed once (the scene's own synthetic image, segmentation and meshing) and the oedometer is run
twice from that mesh, as ``fem-grains run`` runs it (:func:`fem_grains.workflow.grains.run_scene`:
seating at the scene's stress, then the quasi-static loading), side by side in one invocation:

* ``unscaled``: no mass scaling at all (``numerics.contact_mass_ratio = 0``, no
  ``mass_scaling_dt``): the step is 0.9 of the critical step of the mesh *with* the contact
  penalty springs (Eq. 3-5, power iteration);
* ``scaled``: the scene's defaults: selective mass scaling of the limiting (sliver) cells toward
  ``numerics.mass_scaling_dt``, contact mass scaling (beta = ``contact_mass_ratio``, raised until
  the total added mass is within ``numerics.added_mass_limit``, 1 % by default).

Reported per run (from its ``summary.json``): the step, the critical steps (the mesh with its own
mass and no springs = the step the mesh allows, ``dt_critical_mesh_unscaled``; the mesh with the
run's mass, ``dt_critical_mesh``; with the springs, ``dt_critical_contact``), the ratios of the
step to both, the added mass (contact and selective, fraction of the total, nodes and cells
scaled), steps, wall time. Between the two runs: the vertical stress-strain curves (both charted)
compared on the common strain range at the unscaled run's records (linear interpolation of the
scaled one): ``max_rel_difference`` = max |sigma_s - sigma_u| / max |sigma_u| over that range
(target <= 1 %), and the pointwise relative difference where |sigma_u| >= 10 % of its peak; the
step ratio and the wall time ratio (the time gained).

Loading, shortened (the unscaled runs take ~6x more steps): ``--vertical-strain`` (default
0.003, the default scene's is 0.05) at the scene's platen speed (its ``vertical_strain /
transit_times``), with the quasi-static ramp's exponential start at ``--ramp-tau-transits``
(default 2.5 transit times H / c_d; the scenes' 25 make the start alone ~300 transit times long,
the log of the strain over the seating deflection times tau). The same mesh, strain range and
loading both ways. ``--grains N``: a smaller sample of the same scene (its synthetic generator
at about N grains; the same grain size, mesh settings, material, contact and walls).

Usage::

    python benchmarks/time_step.py [--scenes default oedometer] [--vertical-strain 0.003] [--ramp-tau-transits 2.5]
        [--work DIR] [--out benchmarks/results/time_step.json] [--jobs 2]

Each (scene, config) runs in its own process (``--worker``), ``--jobs`` at a time; the machine's
load average is recorded at the start and end. ``--report-only`` merges the finished runs of
``--work`` again (JSON + chart) without running anything.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
CONFIGS = ("unscaled", "scaled")
TARGET_REL_DIFF = 0.01
SOLVER_KEYS = ("dt", "dt_critical_mesh_unscaled", "dt_critical_mesh", "dt_critical_contact", "dt_element_bound",
               "dt_over_mesh_critical", "dt_over_mesh_critical_unscaled", "contact_mass_ratio",
               "contact_mass_ratio_used", "added_mass_limit", "contact_added_mass_fraction",
               "contact_mass_scaled_nodes", "mass_scaling_dt", "mass_scaled_cells", "added_mass_fraction",
               "total_added_mass_fraction", "limiting_cell", "limiting_body", "n_cells", "steps")


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _scene(name: str, strain: float | None, tau_transits: float | None = None, grains: int | None = None) -> dict:
    """The scene as a dict, single run (no sweep), no pictures or fields, loading shortened to
    ``strain`` at the scene's own platen speed, the quasi-static ramp's exponential start with the
    time constant ``tau_transits`` (transit times)."""
    from fem_grains.scene import load_scene

    sc = load_scene(name)
    sc.pop("sweep", None)
    if grains is not None:  # a smaller sample of the same scene (the same grains, mesh, material, contact)
        sc["input"]["synthetic"]["n_grains"] = grains
    ld = sc.setdefault("loading", {})
    if strain is not None:
        speed = ld["vertical_strain"] / ld["transit_times"]  # strain per transit time
        ld["vertical_strain"] = strain
        ld["transit_times"] = strain / speed
    if tau_transits is not None:
        ld["ramp_tau_transits"] = tau_transits
    out = sc.setdefault("output", {})
    out.update(plots=False, fields=False, checkpoint_every=0, probe_grains=[])  # no probes: not compared
    return sc


def mesh_scene(name: str, strain: float | None, work: Path, n_grains: int | None = None) -> dict:
    """Mesh the scene's grains once (rank 0, serial): ``work/NAME/mesh/grains.msh`` and the
    walls' box of the image."""
    from fem_grains.scene import resolve_scene
    from fem_grains.workflow import grains

    d = work / name
    made_file = d / "mesh" / "made.json"
    if made_file.exists():
        return json.loads(made_file.read_text())
    d.mkdir(parents=True, exist_ok=True)
    s = resolve_scene(_scene(name, strain, grains=n_grains))
    made = grains._make_mesh(s, d, _log)  # the workflow's own meshing step (labels -> grains.msh)
    made_file.write_text(json.dumps(made, default=float))
    return made


def run_config(name: str, config: str, strain: float | None, work: Path, tau: float | None = None) -> dict:
    """One oedometer run of the scene from its mesh, with or without mass scaling."""
    from fem_grains.scene import resolve_scene
    from fem_grains.workflow import grains

    made = json.loads((work / name / "mesh" / "made.json").read_text())
    sc = _scene(name, strain, tau)
    sc.pop("input", None)
    lo, hi = made["image_box"]
    sc["input"] = {"mesh": str(Path(made["mesh_file"]).resolve())}
    sc.setdefault("walls", {}).update(lo=lo, hi=hi)  # the image's box, as the synthetic run has it
    num = sc.setdefault("numerics", {})
    if config == "unscaled":
        num.pop("mass_scaling_dt", None)
        num.update(contact_mass_ratio=0.0, added_mass_limit=0.0)
    s = resolve_scene(sc)
    out = work / name / config
    t0 = time.perf_counter()
    summary = grains.run_scene(s, out, progress=False)
    return {"wall_s": time.perf_counter() - t0, "out": str(out), "summary_steps": summary.get("steps")}


def _history(out: Path) -> tuple[dict, dict | None]:
    """The run's history columns (``history.h5`` of a finished run, else the ``checkpoint.h5`` a
    stopped one wrote) and the checkpoint's header (None for a finished run)."""
    from mpi4py import MPI

    from fem_grains.solver.io.checkpoint import read_checkpoint
    from fem_grains.workflow.plots import read_history

    if (out / "history.h5").exists():
        return read_history(out / "history.h5"), None
    header, history, _ = read_checkpoint(out / "checkpoint.h5", MPI.COMM_SELF)
    return {k: np.asarray(v) for k, v in history.items()}, header


def _curve(h: dict, height: float, area: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertical strain (platen travel over the initial height, seating included: its travel is
    ~1e-4 of the loading's) and vertical stress (platen force over the box's cross-section)."""
    return (np.asarray(h["top_platen_disp"], float) / height, np.asarray(h["top_platen_force"], float) / area)


def _solver_from_checkpoint(header: dict) -> dict:
    """The solver figures of a stopped run from its checkpoint header."""
    st, ms = header["stable"], header.get("mass_scaling") or {}
    dt = header["dt"]
    sel = ms.get("added_mass_fraction", 0.0)
    return {"dt": dt, "steps": header["step"], "dt_critical_mesh": st["dt_mesh"],
            "dt_critical_contact": st["dt_contact"], "dt_critical_mesh_unscaled": st["dt_mesh_unscaled"],
            "dt_element_bound": st["dt_element_min"], "dt_over_mesh_critical": dt / st["dt_mesh"],
            "dt_over_mesh_critical_unscaled": dt / st["dt_mesh_unscaled"],
            "contact_added_mass_fraction": header["contact_added_mass"],
            "contact_mass_scaled_nodes": header["contact_scaled_nodes"],
            "contact_mass_ratio_used": header.get("contact_mass_ratio_used"), "added_mass_fraction": sel,
            "total_added_mass_fraction": header["contact_added_mass"] + sel}


def compare(eps_u, sig_u, eps_s, sig_s) -> dict:
    """sigma_s against sigma_u on the common strain range, at the unscaled run's records."""
    order = np.argsort(eps_s, kind="stable")
    lo, hi = max(eps_u.min(), eps_s.min()), min(eps_u.max(), eps_s.max())
    sel = (eps_u >= lo) & (eps_u <= hi)
    e, su = eps_u[sel], sig_u[sel]
    ss = np.interp(e, eps_s[order], sig_s[order])
    peak = float(np.abs(su).max())
    diff = np.abs(ss - su)
    big = np.abs(su) >= 0.1 * peak
    return {"strain_range": [float(lo), float(hi)], "points": int(sel.sum()), "peak_stress_unscaled_Pa": peak,
            "max_rel_difference": float(diff.max() / peak),
            "max_pointwise_rel_difference_above_10pct_peak": float((diff[big] / np.abs(su[big])).max()),
            "final_stress_Pa": {"unscaled": float(su[-1]), "scaled": float(ss[-1])}}


def _plot(result: dict, curves: dict, path: Path) -> None:
    """Top: both stress-strain curves of each scene; bottom: their difference over the peak."""
    from fem_grains.plotting import pyplot

    plt = pyplot()
    names = list(curves)
    fig, axes = plt.subplots(2, len(names), figsize=(5.6 * len(names), 7.0), squeeze=False,
                             gridspec_kw={"height_ratios": [2.2, 1.0]})
    for col, name in enumerate(names):
        ax, bx = axes[0, col], axes[1, col]
        r = result["scenes"][name]
        for config, style in zip(CONFIGS, ("-", "--")):
            e, s = curves[name][config]
            sv = r["runs"][config]["solver"]
            lab = (f"{config}: dt {sv['dt'] * 1e9:.3g} ns, {r['runs'][config]['steps']} steps, "
                   f"added mass {100 * sv.get('total_added_mass_fraction', 0.0):.2f} %")
            ax.plot(e, s / 1e3, style, label=lab)
        c = r["comparison"]
        ax.set_title(f"{name} ({r.get('cells', '?')} cells): max |diff| / peak = {100 * c['max_rel_difference']:.2f} %\n"
                     f"step x{r['dt_ratio']:.2f}, wall time "
                     + (f"x{r['wall_ratio']:.2f}" if r["wall_ratio"] else "n/a (a run stopped early)")
                     + " (scaled / unscaled)", fontsize=9)
        ax.set_ylabel("vertical stress (kPa)")
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
        (eu, su), (es, ss) = curves[name]["unscaled"], curves[name]["scaled"]
        lo, hi = c["strain_range"]
        sel = (eu >= lo) & (eu <= hi)
        order = np.argsort(es, kind="stable")
        d = (np.interp(eu[sel], es[order], ss[order]) - su[sel]) / c["peak_stress_unscaled_Pa"]
        bx.plot(eu[sel], 100 * d, "k-", lw=1)
        bx.axhline(100 * TARGET_REL_DIFF, color="r", ls=":", lw=1, label="target +-1 %")
        bx.axhline(-100 * TARGET_REL_DIFF, color="r", ls=":", lw=1)
        bx.set_xlabel("vertical strain (platen travel / initial height)")
        bx.set_ylabel("(scaled - unscaled) / peak (%)")
        bx.legend(fontsize=7)
        bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _load() -> list[float]:
    return list(os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["default", "oedometer"])
    ap.add_argument("--vertical-strain", type=float, default=0.003,
                    help="strain of the loading (at the scene's platen speed); 0: the scene's own")
    ap.add_argument("--ramp-tau-transits", type=float, default=2.5,
                    help="time constant of the quasi-static ramp's exponential start (the scenes: 25 transit times, "
                         "whose start alone takes ~300 transit times); 0: the scene's")
    ap.add_argument("--grains", type=int, help="about this many grains instead of the scene's (input.synthetic.n_grains)")
    ap.add_argument("--work", type=Path, default=Path("out/time_step"))
    ap.add_argument("--out", type=Path, default=RESULTS / "time_step.json")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--worker", nargs=2, metavar=("SCENE", "CONFIG"), help=argparse.SUPPRESS)
    ap.add_argument("--mesh-only", metavar="SCENE", help=argparse.SUPPRESS)
    ap.add_argument("--report-only", action="store_true", help="only merge the finished runs in --work")
    a = ap.parse_args(argv)
    strain = a.vertical_strain or None
    a.ramp_tau_transits = a.ramp_tau_transits or None
    import fem_grains  # noqa: F401  (MPI before dolfinx)

    if a.mesh_only:
        mesh_scene(a.mesh_only, strain, a.work, a.grains)
        return 0
    if a.worker:
        name, config = a.worker
        res = run_config(name, config, strain, a.work, a.ramp_tau_transits)
        (a.work / name / f"{config}.json").write_text(json.dumps(res))
        return 0
    load0, t_start = _load(), time.perf_counter()
    base = [sys.executable, str(Path(__file__).resolve()), "--vertical-strain", str(a.vertical_strain),
            "--ramp-tau-transits", str(a.ramp_tau_transits), "--work", str(a.work)] + (
        ["--grains", str(a.grains)] if a.grains else [])

    def launch(jobs: list[list[str]]) -> None:
        running: list = []
        for cmd in jobs:
            while len(running) >= a.jobs:
                running = [p for p in running if p.poll() is None] or []
                time.sleep(1.0)
            _log("run: " + " ".join(cmd[2:]))
            running.append(subprocess.Popen(base + cmd))
        for p in running:
            if p.wait() != 0:
                raise SystemExit(f"a worker failed ({p.args})")

    if not a.report_only:
        launch([["--mesh-only", n] for n in a.scenes])
        # the slow (unscaled) runs first
        launch([["--worker", n, c] for c in CONFIGS for n in a.scenes])
    result = {"benchmark": "time_step", "description": __doc__.splitlines()[0],
              "updated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "machine": {"node": platform.node(), "cpu_count": os.cpu_count(), "python": platform.python_version(),
                          "load_average_start": load0, "load_average_end": _load(), "jobs_in_parallel": a.jobs,
                          "note": "2-core machine shared with other jobs: wall times are upper bounds; the step and "
                                  "step counts are exact"},
              "vertical_strain": strain, "n_grains_asked": a.grains, "ramp_tau_transits": a.ramp_tau_transits, "target": {"max_rel_difference": TARGET_REL_DIFF,
                                                    "min_dt_over_mesh_critical": 0.85},
              "scenes": {}, "total_wall_s": None}
    curves = {}
    for name in a.scenes:
        made = json.loads((a.work / name / "mesh" / "made.json").read_text())
        runs, curves[name], hist = {}, {}, {}
        for config in CONFIGS:
            out = a.work / name / config
            hist[config], header = _history(out)
            if header is None:
                summ = json.loads((out / "summary.json").read_text())
                wk = json.loads((a.work / name / f"{config}.json").read_text())
                runs[config] = {"complete": True, "wall_s": wk["wall_s"],
                                "solve_s": summ.get("timings_s", {}).get("solve"), "steps": summ["steps"],
                                "loading_time_s": summ.get("loading_time_s"),
                                "final_vertical_strain": summ.get("final_vertical_strain"),
                                "max_kinetic_to_internal_loaded": summ.get("max_kinetic_to_internal_loaded"),
                                "seating_steps": (summ.get("seating") or {}).get("steps"),
                                "sample_height_m": summ["sample_height_m"], "sample_area_m2": summ["sample_area_m2"],
                                "seating_travel_m": (summ.get("seating") or {}).get("platen_travel_m", 0.0),
                                "solver": {k: summ["solver"][k] for k in SOLVER_KEYS if k in summ["solver"]}}
            else:  # stopped (SIGTERM) before the end: compared on the strain it reached
                sv = _solver_from_checkpoint(header)
                runs[config] = {"complete": False, "steps": sv["steps"], "t_s": header["t"], "solver": sv,
                                "note": "stopped before the end of the loading (time limit of the session); its "
                                        "history up to the checkpoint is compared"}
        lo, hi = (np.asarray(v, float) for v in made["image_box"])  # the walls' box (vertical axis z)
        height0, area = float(hi[2] - lo[2]), float((hi[0] - lo[0]) * (hi[1] - lo[1]))
        for config in CONFIGS:
            curves[name][config] = _curve(hist[config], height0, area)
        cmp_ = compare(*curves[name]["unscaled"], *curves[name]["scaled"])
        su, ss = runs["unscaled"], runs["scaled"]
        result["scenes"][name] = {
            "cells": json.loads((a.work / name / "mesh" / "quality.json").read_text())["totals"]["n_cells"],
            "grains": made.get("info", {}).get("meshed_grains"), "sample_height_m": height0, "sample_area_m2": area,
            "runs": runs, "comparison": cmp_,
            "dt_ratio": ss["solver"]["dt"] / su["solver"]["dt"],
            "steps_ratio": ss["steps"] / su["steps"] if su["complete"] and ss["complete"] else None,
            "wall_ratio": ((ss["solve_s"] or ss["wall_s"]) / (su["solve_s"] or su["wall_s"])
                           if su["complete"] and ss["complete"] else None),
            "met": {"max_rel_difference": cmp_["max_rel_difference"] <= TARGET_REL_DIFF,
                    "added_mass_below_1pct": ss["solver"].get("total_added_mass_fraction", 0.0) < 0.01,
                    "dt_over_mesh_critical_unscaled": ss["solver"]["dt_over_mesh_critical_unscaled"] >= 0.85,
                    "dt_over_mesh_critical_scaled_mass": ss["solver"]["dt_over_mesh_critical"] >= 0.85},
        }
    result["total_wall_s"] = time.perf_counter() - t_start
    result["machine"]["load_average_end"] = _load()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1))
    _plot(result, curves, a.out.with_suffix(".png"))
    _log(f"wrote {a.out} and {a.out.with_suffix('.png')}")
    for name, r in result["scenes"].items():
        _log(f"{name}: max rel diff {r['comparison']['max_rel_difference']:.3%}, dt x{r['dt_ratio']:.2f}, "
             f"wall x{r['wall_ratio'] or float('nan'):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
