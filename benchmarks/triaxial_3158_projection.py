"""Time to solution of the thesis's ch. 7 triaxial (3,158 grains, 10.1 M tetrahedra) for the
``triaxial`` scene's current schedule: the isotropic stage in transit times, the axial stage at an
inertial number (``loading.inertial_number``), with the thesis's grains (70 GPa) and with the
default scene's stiffness scaling.

The cost of a step on 2, 16, 64 and 256 ranks is ``benchmarks/weak_scaling.py``'s projection
(``benchmarks/results/weak_scaling.json``: measured per-rank compute rates, halo volumes and the
membrane; step s per network and rank count). What changes here is the number of steps:

* isotropic stage: ``iso_periods`` + the hold (the rest criterion's minimum ``hold_periods``; the
  shipped default came to rest at the first check) transit times T = H / c, c = sqrt(E / rho)
  (weak_scaling's T scaled by sqrt(70 GPa / E)); steps = periods x T / dt, dt ~ h sqrt(rho / E),
  so this count does not depend on E;
* axial stage: axial strain / (0.95 eps_dot) at eps_dot = I / (d sqrt(rho / sigma_3)) (GDR MiDi
  2004), d = 1.2 mm (the thesis's typical grain, 7.3.1): steps ~ sqrt(E) / I.

The lab's rate (0.1 %/min, 7.3.1) is I = 3e-9 at d = 1.2 mm: beyond any explicit model (the
count is printed). Writes ``benchmarks/results/triaxial_3158_projection.json``.

Usage: ``python benchmarks/triaxial_3158_projection.py``
"""

from __future__ import annotations

import json
import math
from pathlib import Path

OUT = Path(__file__).parent / "results"
E_THESIS = 70e9


def steps_of(E: float, inertial_number: float, ts: dict, iso_periods: float = 150.0, hold_periods: float = 100.0,
             axial_strain: float = 0.10, d: float = 1.2e-3, rho: float = 2500.0, sigma3: float = 100e3) -> dict:
    scale = math.sqrt(E_THESIS / E)  # T and dt both grow by it
    dt = ts["dt_s"] * scale
    T = ts["transit_time_s"] * scale
    rate = inertial_number / (d * math.sqrt(rho / sigma3))
    iso = (iso_periods + hold_periods) * T / dt
    shear = axial_strain / (0.95 * rate) / dt
    return {"E": E, "inertial_number": inertial_number, "axial_strain_rate_per_s": rate, "dt_s": dt,
            "transit_time_s": T, "isotropic_steps": iso, "axial_steps": shear, "steps": iso + shear,
            "physical_time_s": (iso_periods + hold_periods) * T + axial_strain / (0.95 * rate)}


def main() -> None:
    ws = json.loads((OUT / "weak_scaling.json").read_text())
    ts = ws["projection"]["time_step_and_loading"]
    cases = {"thesis 70 GPa, I = 1e-3 (triaxial_3158 as shipped)": steps_of(70e9, 1e-3, ts),
             "thesis 70 GPa, I = 2e-3": steps_of(70e9, 2e-3, ts),
             "700 MPa, I = 2e-3": steps_of(700e6, 2e-3, ts),
             "700 MPa, I = 1e-3 (the triaxial default's grains and rate)": steps_of(700e6, 1e-3, ts)}
    lab = steps_of(70e9, 1.7e-5 * 1.2e-3 * math.sqrt(2500 / 100e3), ts)
    old = ts["steps"]
    for c in cases.values():
        c["hours"] = {net: {n: c["steps"] * v["step_s"] / 3600.0 for n, v in by.items()}
                      for net, by in ws["projection"]["by_network"].items()}
        c["steps_vs_weak_scaling_schedule"] = c["steps"] / old
    rec = {"benchmark": "triaxial_3158_projection", "source": "benchmarks/results/weak_scaling.json (step s per rank count)",
           "weak_scaling_schedule_steps": old, "lab_rate": {"inertial_number": lab["inertial_number"], "steps": lab["steps"]},
           "cases": cases}
    OUT.mkdir(exist_ok=True)
    (OUT / "triaxial_3158_projection.json").write_text(json.dumps(rec, indent=1))
    for name, c in cases.items():
        h = c["hours"]["hdr_infiniband"]
        print(f"{name}: {c['steps']:.3g} steps ({c['isotropic_steps']:.3g} + {c['axial_steps']:.3g}); hours on "
              + ", ".join(f"{n} ranks {v:.3g}" for n, v in h.items()) + " (HDR IB)")
    print(f"lab rate: I = {lab['inertial_number']:.2g}, {lab['steps']:.3g} steps")


if __name__ == "__main__":
    main()
