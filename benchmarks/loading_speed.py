"""Where a ``grains`` run's E_K / E_U peaks in its loading, and what sets it (issue 13 item 3).

    python benchmarks/loading_speed.py RUN_DIR [RUN_DIR ...] --out benchmarks/results/NAME

For each finished run folder (``history.csv`` + ``summary.json``) over the loading records
(``stage == 1``):

* the largest E_K / E_U, its strain, time (transit times H / c_d from the seated state) and the
  ramp's phase there (before / after its switch to constant speed);
* the affine kinetic energy of the sample, ``m v^2 / 6`` (m the grains' mass, v the platen
  speed from the recorded travel), against the measured E_K;
* the packing's secant constrained modulus ``M_s = sigma' / eps`` (sigma' the vertical stress
  above the seating stress) and its transit time ``T_p = H sqrt(rho_b / M_s)`` (rho_b the bulk
  density) in units of H / c_d: ``E_K / E_U ~ (1/3) (T_p / t_eps)^2`` with ``t_eps = eps / eps_dot``
  (``fem_grains.workflow.kinetic_ramp``);
* for the first run given (the reference), the loading time the kinetic-bound law
  ``v = min(v_c, sqrt(6 R W / m))`` would take on its recorded work ``W(d)`` (rate-independent
  response assumed), for a few R and v_c.

Writes ``NAME.json`` and ``NAME.png`` (E_K / E_U and the platen speed against the strain, each run).

    python benchmarks/loading_speed.py --partial RUN_DIR [RUN_DIR ...] --out NAME

reads the history of interrupted runs from their ``checkpoint.h5`` (``--max-steps`` or SIGTERM;
the seating's end from the platen's switch state, the sample's height and mass from ``mesh/``
and ``scene.json``) and writes the same per-record figures over the loading done so far.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _history(run: Path) -> dict:
    h = np.genfromtxt(run / "history.csv", delimiter=",", names=True)
    return {k: np.asarray(h[k]) for k in h.dtype.names}


def analyse(run: Path) -> dict:
    s = json.loads((run / "summary.json").read_text())
    h = _history(run)
    load = h["stage"] == 1
    t, eps = h["t"][load], h["vertical_strain"][load]
    ke, ie, ext = h["kinetic"][load], h["internal"][load], h["external"][load]
    seat = s.get("seating") or {}
    H = seat.get("height_m") or s["sample_height_m"]
    T_d = s["transit_time_s"]
    rho = 2650.0  # the shipped scenes' quartz
    mass = float(np.sum(s["per_grain"]["volume"])) * rho
    rho_b = mass / (s["sample_area_m2"] * H)
    d = eps * H
    v = np.gradient(d, t)
    ratio = ke / np.maximum(ie, 1e-300)
    i = int(np.argmax(ratio))
    ramp = seat.get("loading_ramp") or {}
    t0 = t[0]
    sw = ramp.get("switch_s")
    sig = h["vertical_stress"][load] - seat.get("stress_Pa", 0.0)
    ok = eps > 1e-7
    m_s = np.where(ok, sig / np.where(ok, eps, 1.0), np.nan)
    T_p = np.where(m_s > 0, H * np.sqrt(rho_b / np.where(m_s > 0, m_s, 1.0)), np.nan) / T_d
    marks = [1e-6, 1e-5, 1e-4, 1e-3, 3e-3, 1e-2, 2e-2, 5e-2, 0.1]
    table = []
    for e in marks:
        if e <= eps.max():
            j = int(np.argmin(np.abs(eps - e)))
            table.append({"strain": float(eps[j]), "kinetic_to_internal": float(ratio[j]),
                          "secant_modulus_Pa": float(m_s[j]), "packing_transit_T_d": float(T_p[j]),
                          "affine_over_measured_kinetic": float(mass * v[j] ** 2 / 6 / max(ke[j], 1e-300)),
                          "platen_speed_m_per_s": float(v[j])})
    out = {
        "run": str(run), "n_grains": s["n_grains"], "n_cells": s["n_cells"], "steps": s["steps"],
        "mpi_ranks": s.get("mpi_ranks"), "ramp": ramp, "loading_transit_times": s["loading_transit_times"],
        "mass_kg": mass, "bulk_density": rho_b, "wall_s": s.get("wall_s"), "timings_s": s.get("timings_s"),
        "max_kinetic_to_internal": s["max_kinetic_to_internal"],
        "max_kinetic_to_internal_seating": s.get("max_kinetic_to_internal_seating"),
        "max_at": {"strain": float(eps[i]), "transit_times_from_seated": float((t[i] - t0) / T_d),
                   "phase": (None if sw is None else ("before the switch" if t[i] - t0 < sw else "after the switch")),
                   "kinetic_J": float(ke[i]), "internal_J": float(ie[i]),
                   "affine_kinetic_J": float(mass * v[i] ** 2 / 6)},
        "records_above_0.01": int(np.sum(ratio > 0.01)), "n_records": int(load.sum()),
        "final_vertical_stress_Pa": float(h["vertical_stress"][load][-1]),
        "by_strain": table,
        "_curves": {"strain": eps.tolist(), "ratio": ratio.tolist(), "speed": v.tolist(),
                    "stress": h["vertical_stress"][load].tolist(), "d": d.tolist(), "ext": ext.tolist(),
                    "T_d": T_d, "H": H},
    }
    return out


def predicted_times(ref: dict) -> list[dict]:
    """Loading time of the kinetic-bound law on the reference run's recorded work W(d)."""
    c = ref["_curves"]
    d, W = np.asarray(c["d"]), np.asarray(c["ext"])
    W0 = max(float(W[0]), 1e-300)
    x = np.concatenate([[0.0], d])
    w = np.maximum(np.concatenate([[W0], W]), W0)
    xf = np.linspace(0.0, x[-1], 200001)
    wf = np.exp(np.interp(xf, x, np.log(w)))
    rows = []
    for R in (0.003, 0.0035, 0.004, 0.005):
        vE = np.sqrt(6 * R * wf / ref["mass_kg"])
        for vc in (0.8, 1.0, 1.6, 2.0, np.inf):
            vv = np.minimum(vE, vc)
            T = float(np.trapezoid(1 / vv[1:], xf[1:]) + (xf[1] - xf[0]) / vv[0])
            k = int(np.argmax(vE >= vc)) if np.isfinite(vc) and np.any(vE >= vc) else len(xf) - 1
            rows.append({"ratio": R, "top_speed_m_per_s": float(vc) if np.isfinite(vc) else None,
                         "loading_transit_times": T / c["T_d"], "switch_strain": float(xf[k] / c["H"])})
    return rows


def analyse_partial(run: Path) -> dict:
    """E_K / E_U of an interrupted run (its checkpoint's history) over the loading so far."""
    import h5py

    with h5py.File(run / "checkpoint.h5", "r") as h:
        g = h["history"]
        hist = {}
        for k in g:
            n = g[k].attrs["name"]
            hist[n.decode() if isinstance(n, bytes) else str(n)] = np.asarray(g[k][()])
        seat = None
        for r in (k for k in h if k.startswith("rank_0")):
            grp = h[r]
            def find(gg):
                nonlocal seat
                for kk in gg:
                    if kk == "_seat_state" and seat is None:
                        seat = np.asarray(gg[kk][()])
                    elif isinstance(gg[kk], h5py.Group):
                        find(gg[kk])
            find(grp)
    scene = json.loads((run / "scene.json").read_text())
    t, ke, ie, d = hist["t"], hist["kinetic"], hist["internal"], hist["top_platen_disp"]
    t_s = float(seat[0])
    load = t >= t_s - 1e-15
    rho = float(scene["materials"]["default"]["rho"])
    E, nu = float(scene["materials"]["default"]["E"]), float(scene["materials"]["default"]["nu"])
    c_d = np.sqrt(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)) / rho)
    made = json.loads((run / "mesh" / "made.json").read_text())
    if made.get("image_box") is not None:
        lo, hi = np.asarray(made["image_box"][0]), np.asarray(made["image_box"][1])
    else:  # a mesh input: the walls stand on the mesh's bounding box
        from fem_grains.meshing.assembly import msh_arrays

        xm = msh_arrays(made["mesh_file"])[0]
        lo, hi = xm.min(axis=0), xm.max(axis=0)
    H = float(hi[2] - lo[2])
    T_d = H / c_d
    r = ke / np.maximum(ie, 1e-300)
    L = np.where(load)[0]
    i = L[int(np.argmax(r[L]))]
    eps = (d - d[L[0]]) / H
    rows = [{"transit_times_from_seated": float((t[j] - t_s) / T_d), "strain": float(eps[j]),
             "kinetic_to_internal": float(r[j]), "vertical_stress_Pa": float(hist["top_platen_force"][j] / ((hi[0] - lo[0]) * (hi[1] - lo[1]))),
             "kinetic_J": float(ke[j]), "internal_J": float(ie[j]), "friction_J": float(hist["friction"][j]),
             "penalty_J": float(hist["penalty"][j]), "external_J": float(hist["external"][j])} for j in L]
    return {"run": str(run), "interrupted_at_step": int(hist["step"][-1]), "kinetic_ratio": scene["loading"].get("kinetic_ratio"),
            "ramp": scene["loading"].get("ramp"), "transit_time_s": T_d,
            "max_kinetic_to_internal_so_far": float(r[i]), "max_at_strain": float(eps[i]),
            "max_at_transit_times": float((t[i] - t_s) / T_d), "final_strain_so_far": float(eps[L[-1]]),
            "records": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--labels", nargs="*", default=None)
    ap.add_argument("--partial", action="store_true", help="interrupted runs: read their checkpoint's history")
    ap.add_argument("--reference", type=Path, default=None,
                    help="with --partial: a finished run of the same sample whose stress-strain curve to compare with")
    a = ap.parse_args()
    if a.partial:
        labels = a.labels or [r.name for r in a.runs]
        out = {lab: analyse_partial(r) for r, lab in zip(a.runs, labels)}
        if a.reference is not None:
            ref = analyse(a.reference)["_curves"]
            for v in out.values():
                e = np.array([r["strain"] for r in v["records"]])
                sg = np.array([r["vertical_stress_Pa"] for r in v["records"]])
                sel = e > 1e-5  # above the seating stress's own scatter (5 kPa: 0.5 % of the stress there)
                if sel.any():
                    s0 = np.interp(e[sel], ref["strain"], ref["stress"])
                    v["stress_vs_reference"] = {"reference": str(a.reference), "strain_range": [float(e[sel][0]), float(e[sel][-1])],
                                                "max_rel_difference": float(np.max(np.abs(sg[sel] / s0 - 1))),
                                                "mean_rel_difference": float(np.mean(sg[sel] / s0 - 1))}
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.with_suffix(".json").write_text(json.dumps(out, indent=1))
        print(json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "records"} for k, v in out.items()}, indent=1))
        return
    res = [analyse(r) for r in a.runs]
    labels = a.labels or [r.name for r in a.runs]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    for r, lab in zip(res, labels):
        c = r["_curves"]
        e = np.maximum(np.asarray(c["strain"]), 1e-8)
        ax[0].loglog(e, np.maximum(c["ratio"], 1e-7), label=f"{lab}: max {r['max_kinetic_to_internal']:.3g}, "
                     f"{r['loading_transit_times']:.0f} H/c_d")
        ax[1].semilogx(e, c["speed"], label=lab)
        ax[2].plot(c["strain"], np.asarray(c["stress"]) / 1e6, label=lab)
    ax[0].axhline(0.01, color="k", ls="--", lw=0.8, label="quasi-static bound 0.01")
    ax[0].set(xlabel="vertical strain from the seated state", ylabel="E_K / E_U", title="kinetic / internal energy")
    ax[1].set(xlabel="vertical strain", ylabel="platen speed (m/s)", title="platen speed")
    ax[2].set(xlabel="vertical strain", ylabel="vertical stress (MPa)", title="stress-strain")
    for x in ax:
        x.grid(alpha=0.3)
        x.legend(fontsize=7)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out.with_suffix(".png"), dpi=110)
    # the stress-strain curves against the first run's, at common strains
    comp = []
    if len(res) > 1:
        c0 = res[0]["_curves"]
        for r, lab in zip(res[1:], labels[1:]):
            c = r["_curves"]
            grid = np.linspace(0.005, min(max(c0["strain"]), max(c["strain"])), 50)
            s0 = np.interp(grid, c0["strain"], c0["stress"])
            s1 = np.interp(grid, c["strain"], c["stress"])
            comp.append({"run": lab, "against": labels[0], "max_rel_stress_difference_above_0.005":
                         float(np.max(np.abs(s1 - s0) / s0)), "final_rel_difference": float(s1[-1] / s0[-1] - 1)})
    for r in res:
        r.pop("_curves")
    out = {"runs": dict(zip(labels, res)), "stress_strain_comparison": comp}
    if res:
        out["kinetic_bound_prediction_on_" + labels[0]] = predicted_times(analyse(a.runs[0]))
    a.out.with_suffix(".json").write_text(json.dumps(out, indent=1, default=float))
    print(json.dumps({k: (v if k != "runs" else {n: {kk: vv for kk, vv in rr.items() if kk in
                      ("max_kinetic_to_internal", "max_at", "loading_transit_times", "steps")} for n, rr in v.items()})
                      for k, v in out.items()}, indent=1, default=float))


if __name__ == "__main__":
    main()
