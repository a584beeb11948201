"""Energy closure of the ``damage`` material at one point along strain paths (issue 17, item 4).

Why the ``breakage`` ledger misses 2-5 % to the peak for chi >= 49: the material's stress is the
Lee-Fenves split of the *effective stress*, ``sigma = (1 - d_t) sigma_bar+ + (1 - d_c) sigma_bar-``,
and its ledger counts the recoverable energy ``psi = (1 - d_t) Y_t + (1 - d_c) Y_c`` with
``Y_t,c = 1/2 sigma_bar+- : eps`` and the dissipation ``sum Y dd`` (trapezoid). Along any path
``W = int sigma : d eps`` should equal ``psi + w_damage``. This script integrates W finely (the
time step plays no part: 20,000 increments per leg) for proportional paths and for paths that
change direction after the tensile damage has started.

Finding (written to ``benchmarks/results/damage_energy_paths.json``): closure to round-off on
every proportional path (uniaxial, mixed-sign, shear, biaxial) and on paths that stay in one
sign pattern, but +12 % and -41 % errors when a compressive principal strain is added to a
cracked point or tension to a compressed one: ``(1 - d_t) sigma_bar+ + (1 - d_c) sigma_bar-``
is not the gradient of ``psi`` (their difference is ``(d_c - d_t) (sigma_bar+ - d psi0+/d eps)``,
which vanishes on proportional paths only). The fix is a model with a potential (a strain split,
Miehe 2010 / Amor 2009, or the stress split with ``sigma_bar+-`` taken as ``d psi0+-/d eps``), not
a smaller step; reporting ``W - psi`` as the dissipation closes the ledger by construction but
makes it negative on the second kind of path (energy created), which shows the inconsistency
rather than removing it.

    PYTHONPATH=. python benchmarks/damage_energy_paths.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from fem_grains.solver.materials import DamageMaterial

OUT = Path(__file__).parent / "results" / "damage_energy_paths.json"
N = 20000           # increments per leg
SCALE = 6.0         # strain at the end of a leg, in units of sigma_t / E
CHI = 49.0          # the first chi whose breakage ledger misses 1 %
WEIGHT = np.array([1, 1, 1, 2, 2, 2.0])  # Voigt rows with tensor shears: sigma : eps

PATHS = {
    "uniaxial stress (eps = [1, -nu, -nu])": [[1, -0.3, -0.3, 0, 0, 0]],
    "tension x, compression y (eps = [1, -1, 0])": [[1, -1, 0, 0, 0, 0]],
    "tension x, compression y and z (eps = [1, -1, -1])": [[1, -1, -1, 0, 0, 0]],
    "tension x with shear xy (eps = [1, 0, 0, 0, 0, 1])": [[1, 0, 0, 0, 0, 1]],
    "biaxial tension (eps = [1, 1, 0])": [[1, 1, 0, 0, 0, 0]],
    "pull x, then pull y": [[1, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0]],
    "pull x, then shear xy (principal axes rotate)": [[1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 1]],
    "compress y, then pull x": [[0, -1, 0, 0, 0, 0], [1, -1, 0, 0, 0, 0]],
    "pull x (softening), then compress y": [[1, 0, 0, 0, 0, 0], [1, -1, 0, 0, 0, 0]],
}


def closure(legs: list[list[float]]) -> dict:
    mat = DamageMaterial(63e9, 0.3, 2500.0, 2000e6, CHI, fracture_energy=160.0, erosion_limit=1.0)
    st = mat.new_state(1)
    ep = mat.sigma_t / mat.E * SCALE
    work, s_prev, e_prev = 0.0, np.zeros(6), np.zeros(6)
    start = np.zeros(6)
    for leg in legs:
        end = np.asarray(leg, float) * ep
        for k in range(1, N + 1):
            e = start + (end - start) * k / N
            s = mat.stress(e[None], st, length=1e-4)[0]
            work += 0.5 * np.dot((s + s_prev) * WEIGHT, e - e_prev)
            s_prev, e_prev = s, e
        start = end
    psi = float(mat.strain_energy_density(e_prev[None], st)[0])
    w = float(st.w_damage[0])
    return {"work_J_per_m3": work, "recoverable_J_per_m3": psi, "damage_dissipation_J_per_m3": w,
            "closure_error": (work - psi - w) / work, "d_t": float(st.d_t[0]), "d_c": float(st.d_c[0])}


def main() -> None:
    t0 = time.perf_counter()
    rows = {name: closure(legs) for name, legs in PATHS.items()}
    for name, r in rows.items():
        print(f"{name:52s} (W - psi - w) / W = {100 * r['closure_error']:+8.3f} %   d_t = {r['d_t']:.3f}")
    rec = {"case": "damage_energy_paths", "params": {"E": 63e9, "nu": 0.3, "sigma_c": 2000e6, "chi": CHI,
                                                     "fracture_energy": 160.0, "length_m": 1e-4,
                                                     "increments_per_leg": N, "leg_strain_over_peak": SCALE},
           "wall_s": time.perf_counter() - t0, "paths": rows}
    OUT.write_text(json.dumps(rec, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
