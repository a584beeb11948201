"""Issue 14's isotropic check: the grains' averaged stress against the applied boundary stress at
the end of the ``triaxial`` scene's isotropic stage, for runs that differ in the membrane.

Each run is ``fem-grains run triaxial --set loading.hold_periods=250 --set
loading.axial_strain=0.002 --set loading.shear_periods=5 [--set membrane.E=... --set
membrane.reference=...] --out DIR``. This collects their ``summary.json`` / ``triaxial.csv``
into ``benchmarks/results/triaxial_isotropic.json`` (per run: the three diagonal components of
the grains' average, of the applied boundary stress and of the tractions the grains receive, the
errors against both, KE/IE, the membrane's Love-form share and its mean meridional tension
N_z = -internal_zz R_m / 2, steps, wall time and the machine's load given on the command line)
and draws ``triaxial_isotropic.png``: the errors per run and component, and the grains' radial
and axial averages against t / T beside the applied stress.

It also writes the membrane stiffness table (``membrane_stiffness``): E t against sigma_3 R for
the thesis's specimen (R = 5.5 mm) and the shipped sample (R = 0.75 mm), for the thesis's
E = 125 MPa, the old scaled default (17 MPa) and latex (1.4 MPa, ASTM D4767's typical E_m), all
at the issue's t = 0.3 mm, with ASTM D4767's axial membrane correction 4 E t eps_1 / D at
eps_1 = 10 %, and the hoop-tension radial stress E t eps_theta / R per 1 % hoop strain
(a barrelling sample stretches its membrane around it; Henkel & Gilbert 1952's hoop theory).

Usage: ``python benchmarks/triaxial_isotropic.py [--load=LABEL:TEXT ...] [--note=LABEL:TEXT ...] [--png=NAME]
LABEL=RUN_DIR [...]`` (a run without ``summary.json``, stopped by a membrane fold, is listed under
``stopped_runs`` with its last record and the ``--note``)

**Where the grains' kinetic energy is** (``--split NAME [--set KEY=VALUE ...] [--stop T_OVER_T]
[--nrec N]``): builds the scene (the shipped ``triaxial`` with the overrides), runs its isotropic
stage with the solver alone (the servo is not switched; the damping is the scene's, from its
planned schedule) to ``--stop`` transit times (default: the planned end of the hold) and at each
of ``N`` records splits the grains' kinetic energy into each grain's rigid translation and
rotation and its deformation, and gives the whole sample's rigid translation and spin about z,
the membrane's kinetic energy and each platen's servo speed, integral and force; writes
``benchmarks/results/triaxial_isotropic_split_NAME.json``. This is how the 5.5 % of the full
runs was traced to a rigid drift of the whole sample between two servo-controlled platens
(docs/triaxial.md, "End of the isotropic stage").
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from fem_grains.plotting import pyplot, save_figure

OUT = Path(__file__).parent / "results"
COMP = ("xx", "yy", "zz")
#: The shipped sample's rim radius (m), for runs stopped before their summary.json (which gives it).
RIM_RADIUS = 0.7517e-3


def stiffness_table(sigma3: float = 100e3, t: float = 0.3e-3, eps1: float = 0.10) -> list[dict]:
    """E t against sigma_3 R (N/m) and ASTM D4767's axial membrane correction 4 E t eps_1 / D (Pa)."""
    rows = []
    for where, R in (("thesis specimen (11 mm)", 5.5e-3), ("shipped triaxial sample", 0.75e-3)):
        for label, E in (("thesis E = 125 MPa", 125e6), ("scaled E t / R of the thesis (17 MPa)", 17e6),
                         ("latex E = 1.4 MPa", 1.4e6)):
            et = E * t
            rows.append({"sample": where, "membrane": label, "E": E, "thickness": t, "radius": R, "E_t": et,
                         "sigma3_R": sigma3 * R, "E_t_over_sigma3_R": et / (sigma3 * R),
                         "hoop_strain_unsupported": sigma3 * R / et,
                         "astm_axial_correction_at_10pct": 4.0 * et * eps1 / (2.0 * R),
                         "hoop_tension_radial_stress_per_pct_hoop_strain": et * 0.01 / R})
    return rows


def run_record(label: str, where: Path, load: str | None) -> tuple[dict, dict[str, np.ndarray]]:
    s = json.loads((where / "summary.json").read_text())
    scene = json.loads((where / "scene.json").read_text()) if (where / "scene.json").exists() else {}
    iso = s["isotropic_stage"]
    with open(where / "triaxial.csv") as fh:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    col = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    share = {k.replace("_stress", ""): v[:3] for k, v in iso["membrane_share"].items()}
    r_m = float(np.mean(iso["membrane_profile"]["r"]))
    rec = {
        "label": label, "run_dir": str(where), "membrane": scene.get("membrane", {}),
        "steps": s["steps"], "wall_s": s["wall_s"], "setup_s": s["setup_s"], "load": load,
        "t_over_T": iso["t"] / s["transit_time"], "transit_time": s["transit_time"], "t_isotropic_record": iso["t"],
        "average_grain_stress": iso["average_grain_stress"][:3], "boundary_stress": iso["boundary_stress"][:3],
        "boundary_traction_stress": iso["boundary_traction_stress"][:3],
        "rel_error_diagonal": iso["rel_error_diagonal"][:3],
        "rel_error_diagonal_vs_tractions": iso["rel_error_diagonal_vs_tractions"][:3],
        "max_abs_rel_error": max(abs(e) for e in iso["rel_error_diagonal"][:3]),
        "kinetic_to_internal": iso["kinetic_to_internal"], "membrane_share": share,
        "membrane_keeps": [share["internal"][i] + share["rim"][i] for i in range(3)],
        "membrane_mean_radius": r_m, "meridional_tension_N_per_m": -share["internal"][2] * r_m / 2.0,
        "end_area_over_mean_section": iso["end_area"] / iso["mean_section"],
        "fit": {k: col[k][-1] for k in col if k.startswith("membrane_fit_")} or None,
        "isotropic_stage_end": s.get("isotropic_stage_end"),
        "servo_platens": scene.get("loading", {}).get("servo_platens", "both (before the key)"),
        "bending": scene.get("membrane", {}).get("bending", False),
    }
    mb, ld = scene.get("membrane", {}), scene.get("loading", {})
    if "E" in mb and "thickness" in mb:
        # the membrane's dimensionless stiffness E t / (sigma_3 R), R its radius (the rims')
        rec["E_t_over_sigma3_R"] = mb["E"] * mb["thickness"] / (ld.get("confining_pressure", 1e5) * s["membrane_radius"])
    return rec, col


def kinetic_split(name: str, sets: list[str], stop: float | None, n_records: int) -> Path:
    """The ``--split`` mode (module docstring): the isotropic stage with the grains' kinetic
    energy split at every record; returns the JSON written."""
    from mpi4py import MPI

    from fem_grains.scene import apply_overrides, load_scene, resolve_scene
    from fem_grains.workflow import triaxial as tx

    s = resolve_scene(apply_overrides(load_scene("triaxial"), sets))
    b = tx._build(s, MPI.COMM_WORLD, print)
    solver, mem, T = b["solver"], b["membrane"], b["T"]
    solver.prepare()
    rec0 = tx._Recorder(s, solver, b["walls"], mem, b["contact"], b["hc"],
                        mem.membrane.enclosed_volume(mem.membrane.x0), b["a_platen"], b["stage"])
    model = solver.model
    n_own = model.n_owned
    body, x0 = model.node_body[:n_own], model.x0.reshape(-1, 3)[:n_own]
    m = solver.mass.reshape(-1, 3)[:n_own, 0]
    grains = [body == g for g in np.unique(body)]
    rows: list[dict] = []
    path = OUT / f"triaxial_isotropic_split_{name}.json"

    def split(sol, rec):
        rec0(sol, rec)
        v = sol.v.array.reshape(-1, 3)[:n_own]
        x = x0 + sol.u.array.reshape(-1, 3)[:n_own]
        ke = 0.5 * float(np.sum(m[:, None] * v * v))
        trans = rot = 0.0
        for k in grains:
            mk, vk = m[k], v[k]
            M = mk.sum()
            P = mk @ vk
            r = x[k] - mk @ x[k] / M
            L = (mk[:, None] * np.cross(r, vk)).sum(0)
            inertia = np.einsum("n,nij->ij", mk, np.einsum("ni,ni->n", r, r)[:, None, None] * np.eye(3)
                                - r[:, :, None] * r[:, None, :])
            trans += P @ P / (2 * M)
            rot += 0.5 * np.linalg.solve(inertia, L) @ L
        M, P = m.sum(), m @ v
        r = x - m @ x / M
        lz = float(m @ (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]))
        izz = float(m @ (r[:, 0] ** 2 + r[:, 1] ** 2))
        row = {"t_over_T": sol.t / T, "step": sol.step_count, "kinetic": ke, "internal": rec["internal"],
               "grain_translation": trans, "grain_rotation": rot, "grain_deformation": ke - trans - rot,
               "sample_translation": float(P @ P / (2 * M)), "sample_translation_velocity": (P / M).tolist(),
               "sample_spin_z": 0.5 * lz * lz / izz, "membrane_kinetic": rec.get("membrane_kinetic"),
               "sigma_a": rec0.rows[-1]["sigma_a"], "sigma_r": rec0.rows[-1]["sigma_r"],
               "walls": {w.name: {"force": rec.get(f"{w.name}_force"), "advance": w.advance,
                                  **({"speed": w.servo.speed, "integral": w.servo.integral} if w.servo else {})}
                         for w in b["walls"]}}
        rows.append(row)
        print(f"t/T {row['t_over_T']:.1f} E_K/E_U {ke / rec['internal']:.4f}: sample translation "
              f"{row['sample_translation'] / ke:.3f}, grains' translation {trans / ke:.3f}, rotation {rot / ke:.3f}",
              flush=True)

    t_stop = b["t_shear0"] if stop is None else stop * T
    t0 = time.perf_counter()
    solver.run(t_stop, n_records=n_records, on_record=split, progress=False)
    OUT.mkdir(exist_ok=True)
    path.write_text(json.dumps({"sets": sets, "transit_time": T, "damping_per_s": solver.settings.damping,
                                "dt": solver.dt, "wall_s": time.perf_counter() - t0, "rows": rows}, default=float))
    return path


def main(argv: list[str]) -> None:
    if "--split" in argv:
        opt = {a: argv[i + 1] for i, a in enumerate(argv) if a in ("--split", "--stop", "--nrec")}
        sets = [argv[i + 1] for i, a in enumerate(argv) if a == "--set"]
        print(kinetic_split(opt["--split"], sets, float(opt["--stop"]) if "--stop" in opt else None,
                            int(opt.get("--nrec", 60))))
        return
    loads = dict(a[len("--load="):].split(":", 1) for a in argv if a.startswith("--load="))
    png = next((a.split("=", 1)[1] for a in argv if a.startswith("--png=")), "triaxial_isotropic.png")
    runs = [a.split("=", 1) for a in argv if not a.startswith("--")]
    notes = dict(a[len("--note="):].split(":", 1) for a in argv if a.startswith("--note="))
    recs, cols, stopped = [], [], []
    for label, where in runs:
        if not (Path(where) / "summary.json").exists():  # a run stopped (a membrane fold, or by hand)
            rows = json.loads((Path(where) / "records.json").read_text())["rows"]
            last = rows[-1]
            st = {"label": label, "run_dir": where, "load": loads.get(label), "stopped": notes.get(label),
                  "last_record_t": last["t"], "last_record_step": last["step"],
                  "last_record_average_grain_stress": [last[f"average_grain_stress_{c}"] for c in COMP]}
            scene_file = Path(where) / "scene.json"
            if scene_file.exists() and "membrane_internal_stress_xx" in last:
                # the check at its last record (not at rest: reported as such)
                sc = json.loads(scene_file.read_text())
                avg = st["last_record_average_grain_stress"]
                bnd = [last[f"boundary_stress_{c}"] for c in COMP]
                keeps = [last[f"membrane_internal_stress_{c}"] + last[f"membrane_rim_stress_{c}"] for c in COMP]
                st.update(membrane=sc["membrane"], boundary_stress=bnd, rel_error_diagonal=[a / b - 1 for a, b in zip(avg, bnd)],
                          membrane_keeps=keeps, kinetic_to_internal=last["kinetic"] / last["internal"],
                          membrane_kinetic=last.get("membrane_kinetic"),
                          max_membrane_kinetic=max(r.get("membrane_kinetic", 0.0) for r in rows),
                          E_t_over_sigma3_R=sc["membrane"]["E"] * sc["membrane"]["thickness"]
                          / (sc["loading"]["confining_pressure"] * RIM_RADIUS),
                          bending=sc["membrane"].get("bending", False), isotropic_stage_end=None)
            stopped.append(st)
            print(f"{label}: stopped ({notes.get(label)})")
            continue
        r, c = run_record(label, Path(where), loads.get(label))
        recs.append(r)
        cols.append(c)
        print(f"{label}: grains {[round(v / 1e3, 1) for v in r['average_grain_stress']]} kPa, applied "
              f"{[round(v / 1e3, 1) for v in r['boundary_stress']]}, vs applied "
              f"{[round(100 * e, 2) for e in r['rel_error_diagonal']]} %, vs tractions "
              f"{[round(100 * e, 2) for e in r['rel_error_diagonal_vs_tractions']]} %, KE/IE "
              f"{r['kinetic_to_internal']:.4f}, N_z {r['meridional_tension_N_per_m']:.1f} N/m")
    # the isotropic check against the membrane's dimensionless stiffness (runs that give it)
    by_stiffness = sorted(({"label": r["label"], "E_t_over_sigma3_R": r["E_t_over_sigma3_R"], "bending": r["bending"],
                            "rel_error_diagonal": r["rel_error_diagonal"],
                            "membrane_keeps_over_sigma3": [k / r["boundary_stress"][0] for k in r["membrane_keeps"]],
                            "kinetic_to_internal": r["kinetic_to_internal"],
                            "criterion_met": (r["isotropic_stage_end"] or {}).get("met")}
                           for r in recs + stopped if "E_t_over_sigma3_R" in r), key=lambda e: e["E_t_over_sigma3_R"])
    for e in by_stiffness:
        e["at_rest_record"] = e["label"] not in {st["label"] for st in stopped}
    out = {"target_rel_error": 0.03, "runs": recs, "stopped_runs": stopped, "membrane_stiffness": stiffness_table(),
           "check_against_membrane_stiffness": by_stiffness}
    OUT.mkdir(exist_ok=True)
    (OUT / png.replace(".png", ".json")).write_text(json.dumps(out, indent=1, default=float))

    plt = pyplot()
    fig, ax = plt.subplots(1, 4, figsize=(20, 4.6))
    w = 0.8 / max(len(recs), 1)
    for i, r in enumerate(recs):
        ax[0].bar(np.arange(3) + (i - 0.5 * (len(recs) - 1)) * w, [100 * e for e in r["rel_error_diagonal"]], w,
                  label=r["label"])
    ax[0].axhspan(-3, 3, color="0.85", zorder=0, label="target +-3 %")
    ax[0].set_xticks(range(3), [f"sigma_{c}" for c in COMP])
    ax[0].set_ylabel("grains' average vs applied boundary stress (%)")
    ax[0].set_title("end of the isotropic stage", fontsize=9)
    ax[0].legend(fontsize=7)
    for (r, c), colr in zip(zip(recs, cols), ("C0", "C1", "C2", "C3", "C4", "C5")):
        T = r["transit_time"]
        keep = c["t"] <= r["t_isotropic_record"] * (1 + 1e-9)
        tt = c["t"][keep] / T
        ax[1].plot(tt, -0.5e-3 * (c["average_grain_stress_xx"] + c["average_grain_stress_yy"])[keep], "-", color=colr,
                   label=r["label"])
        ax[2].plot(tt, -1e-3 * c["average_grain_stress_zz"][keep], "-", color=colr, label=r["label"])
        ax[2].plot(tt, -1e-3 * c["boundary_stress_zz"][keep], ":", color=colr)
    ax[1].plot(tt, -1e-3 * c["boundary_stress_xx"][keep], "k:", label="applied (cell pressure)")
    ax[1].set_ylabel("radial compression, grains' average (kPa)")
    ax[2].set_ylabel("axial compression (kPa): grains (solid), applied (dotted)")
    for a in ax[1:3]:
        a.set_xlabel("t / T (transit times)")
        a.set_ylim(0, None)
        a.legend(fontsize=7)
    if by_stiffness:
        by_stiffness = [e for e in by_stiffness if e["bending"]] or by_stiffness  # one family on the chart
        x = [e["E_t_over_sigma3_R"] for e in by_stiffness]
        for i, (c, mk) in enumerate(zip(COMP, ("o", "s", "^"))):
            ax[3].semilogx(x, [100 * e["rel_error_diagonal"][i] for e in by_stiffness], mk + "-", label=f"sigma_{c} vs applied")
        ax[3].semilogx(x, [100 * e["membrane_keeps_over_sigma3"][2] for e in by_stiffness], "k:",
                       label="membrane keeps, zz (% of sigma_3)")
        for e in by_stiffness:
            ax[3].annotate(e["label"] + ("" if e["at_rest_record"] else " (not at rest)"),
                           (e["E_t_over_sigma3_R"], 100 * max(e["rel_error_diagonal"])), fontsize=6,
                           textcoords="offset points", xytext=(2, 4))
        ax[3].axhspan(-3, 3, color="0.85", zorder=0)
        ax[3].axvspan(0.2, 0.8, color="y", alpha=0.2, zorder=0, label="lab latex (38 / 11 mm specimens)")
        ax[3].set_xlabel("membrane stiffness E t / (sigma_3 R) (membranes with bending)")
        ax[3].set_ylabel("error vs applied (%)")
        ax[3].legend(fontsize=7)
    fig.suptitle("triaxial scene (41 grains unless labelled): isotropic stage, issue 14's 3 % check")
    fig.tight_layout()
    save_figure(fig, OUT / png)


if __name__ == "__main__":
    main(sys.argv[1:])
