"""Energy closure of the ``damage`` material at one point along strain paths, both splits (issue 17).

Along any strain path the work ``W = int sigma : d eps`` should equal the recoverable energy
``psi`` plus the damage dissipation ``w_damage`` (the energy released by damage growth at fixed
strain, ``sum Y dd``). The script integrates W finely (``N`` increments per leg: the step plays
no part, the trapezoid's error is ~1e-7) on proportional paths and on paths that change
direction after damage has started, for the two splits of :mod:`fem_grains.solver.materials.damage`:

* ``split = "stress"`` (the previous default): the Lee-Fenves split of the effective stress,
  ``sigma = (1 - d_t) sigma_bar+ + (1 - d_c) sigma_bar-`` with ``Y = 1/2 sigma_bar+- : eps``.
  It has no potential: ``sigma != d psi / d eps`` (their difference is
  ``(d_c - d_t) (sigma_bar+ - d psi0+/d eps)``, zero on proportional paths only), so the ledger
  closes on proportional paths but misses by +12 % when tension follows compression and by
  -41 % when compression follows tensile softening (energy created).
* ``split = "strain"`` (the default now): Miehe et al. (2010)'s spectral strain split,
  ``psi = (1 - d_t) psi0+(eps) + (1 - d_c) psi0-(eps)`` and ``sigma = d psi / d eps``, so
  ``dW = dpsi + psi0+ dd_t + psi0- dd_c`` exactly: the ledger closes on every path.

Writes ``benchmarks/results/damage_energy_paths.json`` and ``.png`` (both splits side by side).

    PYTHONPATH=. python benchmarks/damage_energy_paths.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from fem_grains.solver.materials import DamageMaterial

OUT = Path(__file__).parent / "results" / "damage_energy_paths.json"
N = 5000            # increments per leg (4x fewer than the first run: the same errors to 3 digits)
SPLITS = ("stress", "strain")  # before (Lee-Fenves) and after (Miehe 2010)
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


def closure(legs: list[list[float]], split: str) -> dict:
    mat = DamageMaterial(63e9, 0.3, 2500.0, 2000e6, CHI, fracture_energy=160.0, erosion_limit=1.0, split=split)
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


def plot(rows: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(PATHS)
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(10, 5.2))
    for k, (split, col, lab) in enumerate([("stress", "tab:red", "before: Lee-Fenves stress split (no potential)"),
                                            ("strain", "tab:blue", "after: Miehe 2010 strain split (potential)")]):
        err = [100 * rows[split][n]["closure_error"] for n in names]
        ax.barh(y + (0.2 if k == 0 else -0.2), err, height=0.38, color=col, label=lab)
        for yi, e in zip(y, err):
            ax.text(e + (1 if e >= 0 else -1), yi + (0.2 if k == 0 else -0.2), f"{e:+.2g} %" if abs(e) > 1e-3
                    else f"{e:+.1e} %", va="center", ha="left" if e >= 0 else "right", fontsize=7, color=col)
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(0, color="k", lw=0.8)
    ax.axvspan(-1, 1, color="gray", alpha=0.2, label="1 % (the issue's ledger target)")
    ax.set_xlim(-50, 20)
    ax.set_xlabel("ledger error at one point (W - psi - w_damage) / W  (%)")
    ax.set_title(f"damage material, chi = {CHI:g}, legs to {SCALE:g} sigma_t / E, {N} increments per leg", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    t0 = time.perf_counter()
    rows = {split: {name: closure(legs, split) for name, legs in PATHS.items()} for split in SPLITS}
    for name in PATHS:
        a, b = rows["stress"][name], rows["strain"][name]
        print(f"{name:52s} stress split {100 * a['closure_error']:+9.3f} %   strain split "
              f"{100 * b['closure_error']:+10.2e} %   d_t = {b['d_t']:.3f}")
    rec = {"case": "damage_energy_paths", "params": {"E": 63e9, "nu": 0.3, "sigma_c": 2000e6, "chi": CHI,
                                                     "fracture_energy": 160.0, "length_m": 1e-4,
                                                     "increments_per_leg": N, "leg_strain_over_peak": SCALE},
           "wall_s": time.perf_counter() - t0, "paths": rows["strain"], "paths_stress_split": rows["stress"],
           "max_abs_closure_error": {split: max(abs(r["closure_error"]) for r in rows[split].values())
                                     for split in SPLITS}}
    OUT.write_text(json.dumps(rec, indent=1))
    plot(rows, OUT.with_suffix(".png"))
    print(f"wrote {OUT} and .png")


if __name__ == "__main__":
    main()
