"""The ``rolling`` case with each creep in its own process, merged into one record.

``fem-grains validate rolling`` rolls all its creeps one after the other on one model; on a
machine shared by many jobs the creeps can instead run side by side, one
``fem-grains validate rolling --creep-ratios X --json d_X.json`` each (same options otherwise),
and this script merges their records: ``steady`` and the per-roll lists concatenated in creep
order, ``max_rel_error`` the RMS of (Q - Q_Johnson)/(mu F_N) over all rolls (each against
Johnson at its own run's measured a), ``params.contact_radius`` the mean measured a,
``wall_s`` the sum of the runs' wall times (what one process would have taken; ``wall_s_max``
the longest). Each run starts its roll from rest after its own approach, where the one-model
run starts from the previous roll's traction: both are compared where the contact has rolled
>= 4 a, after the transient.

Usage: ``python benchmarks/rolling_creeps.py d_0.1.json d_0.4.json ... --out merged.json
[--png merged.png]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import fem_grains  # noqa: F401

PER_ROLL = ("steady_tangential_force_johnson", "steady_rel_error", "rolling_moment", "rolling_moment_definition",
            "rolling_moment_johnson")


def merge(records: list[dict]) -> dict:
    """One record from single-creep records of the same case options (docstring)."""
    from fem_grains.validation.rolling import free_rolling_creep

    recs = sorted(records, key=lambda r: r["scalars"]["steady"][0]["creep"])
    first = recs[0]
    for r in recs[1:]:
        for k in ("flat", "mu", "nu", "Fn", "E", "R", "mr", "h_contact", "roll_contacts", "steady_contacts",
                  "roll_periods"):
            if r["params"][k] != first["params"][k]:
                raise SystemExit(f"records differ in {k}: {r['params'][k]} vs {first['params'][k]}")
    params = dict(first["params"])
    params["creep_ratios"] = [x for r in recs for x in r["params"]["creep_ratios"]]
    params["contact_radius"] = float(np.mean([r["params"]["contact_radius"] for r in recs]))
    params["creep_full_slip"] = float(np.mean([r["params"]["creep_full_slip"] for r in recs]))
    params["creep_shift"] = float(np.mean([r["params"]["creep_shift"] for r in recs]))
    params["merged_from"] = "one process per creep (benchmarks/rolling_creeps.py)"
    sc = {"steady": [st for r in recs for st in r["scalars"]["steady"]]}
    for k in PER_ROLL:
        sc[k] = [x for r in recs for x in r["scalars"][k]]
    mfn = params["mu"] * params["Fn"]
    m_scale = mfn * params["R"]
    m = np.asarray(sc["rolling_moment"])
    sc["max_abs_drift"] = float(max(abs(st["drift"]) for st in sc["steady"]))
    sc["rms_moment_vs_definition"] = float(np.sqrt(np.mean(((m - sc["rolling_moment_definition"]) / m_scale) ** 2)))
    sc["rms_moment_vs_johnson"] = float(np.sqrt(np.mean(((m - sc["rolling_moment_johnson"]) / m_scale) ** 2)))
    sc["free_rolling_creep"] = free_rolling_creep([st["creep"] for st in sc["steady"]],
                                                  [st["tangential_force"] for st in sc["steady"]])
    sc["contact_radius"] = params["contact_radius"]
    sc["contact_radius_rel_to_hertz"] = params["contact_radius"] / params["contact_radius_hertz"] - 1.0
    sc["frictional_dissipation"] = float(sum(r["scalars"]["frictional_dissipation"] for r in recs))
    for k in ("normal_force_rel_dev_max", "max_kinetic_to_internal", "energy_balance_residual"):
        sc[k] = float(max(r["scalars"][k] for r in recs))
    series = {k: [x for r in recs for x in r["series"][k]] for k in first["series"]}
    rms = float(np.sqrt(np.mean(np.square(sc["steady_rel_error"]))))
    solver = dict(first["solver"])
    solver["steps"] = int(sum(r["solver"]["steps"] for r in recs))
    return {"case": "rolling", "params": params, "max_rel_error": rms,
            "wall_s": float(sum(r["wall_s"] for r in recs)), "wall_s_max": float(max(r["wall_s"] for r in recs)),
            "series": series, "scalars": sc, "solver": solver}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("records", type=Path, nargs="+")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--png", type=Path, default=None)
    args = ap.parse_args()
    from fem_grains.validation.rolling import plot, summary_line

    rec = merge([json.loads(p.read_text()) for p in args.records])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rec, indent=1))
    plot(rec, args.png or args.out.with_suffix(".png"))
    print(summary_line(rec))


if __name__ == "__main__":
    main()
