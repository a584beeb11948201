"""Where the kinetic energy of a ``thermal_cycling`` cycle comes from (issue 18, item 5).

Usage: ``python benchmarks/thermal_cycling_kinetic.py --out benchmarks/results/thermal_cycling_kinetic_pmma
[--cycles 2] [--chunks 160] [--scene thermal_cycling_24] [--set KEY=VALUE ...]``. It builds the scene
(by default ``thermal_cycling_24``, the 24-grain set-up its committed results were made with; it
releases the piston at the end of the pour, so a scene with taps is refused) exactly as
``fem-grains run thermal_cycling`` does (:func:`fem_grains.workflow.thermal_cycling._build`),
pours and seats it, then runs the cycles in ``chunks`` pieces per cycle and after every piece
records: the time within the cycle, dT, the wall's radial speed alpha_c dT'(t) R_c, the total
kinetic energy of the grains, that of the piston, the kinetic energy of the grains in three
groups (touching the wall: centre within 0.6 d50 of it; top layer: centre within 1 d50 of the
piston; the rest) and the grain with the most. Writes ``OUT.json`` and ``OUT.png``. Serial.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene, resolve_scene
from fem_grains.workflow import thermal_cycling as tc


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--cycles", type=int, default=2)
    ap.add_argument("--chunks", type=int, default=160)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--scene", default="thermal_cycling_24")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    sets = list(args.set) + [f"loading.cycles={args.cycles}"]
    s = resolve_scene(apply_overrides(load_scene(args.scene), sets))
    if s.pouring.taps:
        raise SystemExit(f"{args.scene}: pouring.taps = {s.pouring.taps}; this diagnosis seats the piston right "
                         "after the pour (add --set pouring.taps=0)")
    st = tc._Setup(s)
    model, solver, acts = tc._build(s, st, comm)
    piston = acts[4]
    t0 = time.perf_counter()
    solver.prepare()
    solver.run(st.t_pour, n_records=20, progress=False)
    x = model.x0.reshape(-1, 3) + solver.u.array.reshape(-1, 3)
    piston.release([0.0, 0.0, float(x[:, 2].max()) + 0.01 * s.grains.d50])
    solver.run(st.t_seat, n_records=20, progress=False)
    n_nodes = len(model.x0.reshape(-1, 3))
    node_body = np.zeros(n_nodes, np.int64)
    node_body[np.asarray(model.cells).ravel()] = np.repeat(np.asarray(model.cell_body), 4)
    nb = int(node_body.max()) + 1
    m_node = solver.mass.reshape(-1, 3)[:, 0]
    m_body = np.bincount(node_body, m_node, minlength=nb)
    d50 = s.grains.d50
    rows = []
    for k in range(args.cycles):
        t_start = st.t_seat + k * st.period
        for j in range(1, args.chunks + 1):
            t = t_start + j * st.period / args.chunks
            solver.run(t, n_records=1, progress=False)
            x = model.x0.reshape(-1, 3) + solver.u.array.reshape(-1, 3)
            v = solver.v.array.reshape(-1, 3)
            ke_body = np.bincount(node_body, 0.5 * m_node * (v**2).sum(axis=1), minlength=nb)
            c = np.stack([np.bincount(node_body, m_node * x[:, i], minlength=nb) for i in range(3)], axis=1)
            c = c / np.where(m_body > 0, m_body, 1.0)[:, None]
            z_top = float(piston.position(solver.t)[2])
            wall = (np.hypot(c[:, 0], c[:, 1]) > st.Rc - 0.6 * d50) & (m_body > 0)
            top = (c[:, 2] > z_top - 1.0 * d50) & (m_body > 0) & ~wall
            rest = (m_body > 0) & ~wall & ~top
            h = 1e-3 * st.period
            rate = (tc_dT(s, st, solver.t + h) - tc_dT(s, st, solver.t - h)) / (2 * h)
            rows.append({"cycle": k + 1, "phase": (solver.t - t_start) / st.period, "t": solver.t,
                         "dT": tc_dT(s, st, solver.t), "wall_speed": st.alpha_c * rate * st.Rc,
                         "kinetic": float(ke_body.sum()), "piston_kinetic": 0.5 * piston.mass * piston.s_dot**2,
                         "kinetic_wall": float(ke_body[wall].sum()), "kinetic_top": float(ke_body[top].sum()),
                         "kinetic_rest": float(ke_body[rest].sum()), "n_wall": int(wall.sum()),
                         "n_top": int(top.sum()), "n_rest": int(rest.sum()),
                         "max_grain": int(np.argmax(ke_body)), "max_grain_share": float(ke_body.max() / max(ke_body.sum(), 1e-300)),
                         "piston_height": z_top, "external": solver.energies.external,
                         "gravity_work": float(solver.history.array("gravity_work")[-1])})
    wall_s = time.perf_counter() - t0
    rec = {"case": "thermal_cycling_kinetic", "sets": sets, "cycles": args.cycles, "chunks": args.chunks,
           "period": st.period, "fall_time": st.t_fall, "piston_mass": st.piston_mass, "load": st.load,
           "n_cells": model.n_global_cells(), "steps": solver.step_count, "wall_s": wall_s, "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(rec, indent=1))
    plot(rec, out.with_suffix(".png"))
    print(out.with_suffix(".json"), f"{wall_s:.0f} s")


def tc_dT(s, st, t):
    return st.temperature(t - st.t_seat)


def plot(rec: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = rec["rows"]
    tt = np.array([q["cycle"] - 1 + q["phase"] for q in r])  # time since the first heating / period
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for key, lab in (("kinetic", "grains, all"), ("kinetic_wall", "grains at the wall"),
                     ("kinetic_top", "top layer (under the piston)"), ("kinetic_rest", "inner grains"),
                     ("piston_kinetic", "piston")):
        ax[0].semilogy(tt, np.maximum([q[key] for q in r], 1e-30), label=lab)
    ax[0].set_ylabel("kinetic energy (J)")
    ax[0].legend(fontsize=8)
    ax[0].set_title("thermal_cycling, " + "; ".join(rec["sets"]))
    ax[1].plot(tt, [q["dT"] for q in r], color="C3")
    ax[1].set_ylabel("dT (K)", color="C3")
    ax2 = ax[1].twinx()
    ax2.plot(tt, [q["wall_speed"] for q in r], color="C4", lw=0.8)
    ax2.set_ylabel("wall speed (m/s)", color="C4")
    ax[1].set_xlabel("time since the first heating / cycle period")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
