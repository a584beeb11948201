"""Contact validation cases against the mesh resolution, and the per-step cost of contact.

1. Error against wall time: each case (``hertz2``, ``mindlin``, ``torsion``, ``torsion_appB``)
   is run at several meshing ratios MR = s / 2R (Eq. 4-1). The element size at the contact
   follows the MR: ``h_contact = (a / 8) * MR / 0.045`` (a/8 at the thesis's MR = 0.045,
   a/16 at 0.023, a/26 at 0.014), the rest of the sphere is meshed at MR.
2. Step cost: on the ``hertz2`` sphere pair (two octants touching, contact candidates built)
   the time of the internal-force kernel and of one ``BodyContact.apply`` (narrow phase, law,
   force scatter, list reused) per step; ``contact_overhead`` = contact / internal force.

The broad phase's scaling with the number of surface nodes (1e3 to 1e6) is charted by
``benchmarks/broadphase.py`` (``benchmarks/results/broadphase.json``).

Writes ``benchmarks/results/contact_mr.json`` and ``contact_mr.png``. Timings are wall-clock on
a shared machine (2 cores, several other jobs running): compare within one file only.

``rolling`` (two identical spheres, issue 20) keeps its own contact size law,
``h_contact = (a/4) MR/0.2`` (its default mesh is MR 0.2, h = a/4); its rows can also be made from
records of ``fem-grains validate rolling --json`` runs (``--records FILE ...``, no run), which is how
``benchmarks/results/contact_rolling_mr.json`` was written.

Usage: ``python benchmarks/contact_mr.py [--mr 0.12 0.09 0.06 0.045] [--cases hertz2 mindlin ...]
[--step-mr 0.023] [--merge] [--records FILE ...]``. The committed file: ``--mr 0.12 0.09 0.06 0.045 --step-mr 0.023``
for all cases, then ``--mr 0.023 --cases mindlin torsion torsion_appB --step-mr 0 --merge``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.errors import InstabilityError

OUT = Path(__file__).parent / "results"


def _case(name: str, mr: float) -> dict:
    """Run one case at MR with the contact size scaled from a/8 at MR = 0.045."""
    f = mr / 0.045
    if name == "hertz2":
        from fem_grains.validation.hertz2 import Hertz2Params, run_hertz2

        p = Hertz2Params(mr=mr)
        p.h_contact = Hertz2Params(mr=mr).contact_size * f
        rec = run_hertz2(p, MPI.COMM_SELF, progress=False)
        err = rec["max_rel_error"]
    elif name == "mindlin":
        from fem_grains.validation.mindlin import MindlinParams, run_mindlin

        p = MindlinParams(mr=mr)
        p.h_contact = p.contact_size * f
        rec = run_mindlin(p, MPI.COMM_SELF, progress=False)
        err = rec["scalars"]["stick_rms_rel"]
    elif name == "torsion":
        from fem_grains.validation.torsion import TorsionParams, run_torsion

        p = TorsionParams(mr=mr)
        p.h_contact = p.contact_size * f
        rec = run_torsion(p, MPI.COMM_SELF, progress=False)
        err = rec["max_rel_error"]
    elif name == "torsion_appB":
        from fem_grains.validation.torsion_appB import TorsionAppBParams, run_torsion_appb

        p = TorsionAppBParams(mr=mr)
        p.h_contact = p.contact_size * f
        rec = run_torsion_appb(p, MPI.COMM_SELF, progress=False)
        err = rec["max_rel_error"]
    elif name == "rolling":
        from fem_grains.validation.rolling import RollingParams, run_rolling

        p = RollingParams(mr=mr)
        p.h_contact = p.contact_size * mr / 0.2
        rec = run_rolling(p, MPI.COMM_SELF, progress=False)
        err = rec["max_rel_error"]
    else:
        raise SystemExit(f"unknown case {name}")
    return _row(name, mr, rec, err)


def _row(name: str, mr: float, rec: dict, err: float) -> dict:
    """One chart row from a case record."""
    return {"case": name, "mr": mr, "h_contact": rec["params"]["h_contact"], "error": err,
            "max_rel_error": rec["max_rel_error"], "wall_s": rec["wall_s"], "steps": rec["solver"]["steps"],
            "n_cells": rec["solver"]["n_cells"], "scalars": rec["scalars"]}


def step_cost(mr: float, repeats: int = 50) -> dict:
    """Per-step wall time of the internal force and of the contact on the hertz2 sphere pair."""
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver.materials import LinearElastic, group_cells
    from fem_grains.solver import build_model
    from fem_grains.validation.contact_common import build_mesh
    from fem_grains.validation.hertz2 import Hertz2Params, sphere_pair_arrays

    p = Hertz2Params(mr=mr)
    p.h_contact = p.contact_size * mr / 0.045
    mbm = build_mesh(MPI.COMM_SELF, lambda: sphere_pair_arrays(p, 0.0))
    mat = LinearElastic(p.E, p.nu, p.rho)
    model = build_model(mbm, {1: mat, 2: mat})
    contact = BodyContact("contact", pairs=[(1, 2)], penalty_scale=1.0)
    s = ExplicitSolver(model, [contact], [Symmetry(0), Symmetry(1), Symmetry(2, -p.R)], Settings())
    # press the upper sphere 2 um into the lower one (a rigid shift: contacts active)
    x0 = model.x0.reshape(-1, 3)
    u = np.zeros_like(x0)
    u[model.node_body == 1, 2] = -2e-6
    u = u.ravel()
    f = np.zeros_like(u)
    # the cells as the solver groups them: one elastic group, the material protocol's kernel call
    (g,) = group_cells(model.materials, model.mat, model.cells, model.gv, 1.0 / model.vol, model.vol)

    def t_int():
        f[:] = 0.0
        g.internal_force(u, f)

    def t_con():
        contact.apply(u, f, 0.0, 1e-9)

    t_int()
    t_con()
    out = {}
    for name, fn in (("internal_force_s", t_int), ("contact_s", t_con)):
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(repeats):
                fn()
            best = min(best, (time.perf_counter() - t0) / repeats)
        out[name] = best
    out.update(mr=mr, n_cells=int(len(model.cells)), surface_nodes=int(len(contact.nodes)),
               active_contacts=int(contact.n_active()), contact_overhead=out["contact_s"] / out["internal_force_s"])
    return out


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for case in sorted({r["case"] for r in data["rows"]}):
        rows = sorted((r for r in data["rows"] if r["case"] == case and r.get("error") is not None),
                      key=lambda r: r["wall_s"])
        ax.loglog([r["wall_s"] for r in rows], [100 * r["error"] for r in rows], "o-", label=case)
        for r in rows:
            ax.annotate(f"{r['mr']}", (r["wall_s"], 100 * r["error"]), fontsize=7)
    ax.set_xlabel("wall time (s, shared machine)")
    ax.set_ylabel("error (%): see docs/contact_cases.md")
    ax.set_title("contact cases: error vs wall time (labels: MR)")
    ax.legend(fontsize=8)
    sc = data.get("step_cost")
    if sc:
        ax2.bar(["internal force", "contact"], [1e3 * sc["internal_force_s"], 1e3 * sc["contact_s"]])
        ax2.set_ylabel("wall time per step (ms)")
        ax2.set_title(f"sphere pair MR {sc['mr']}: contact / internal = {sc['contact_overhead']:.2f}")
    else:
        ax2.axis("off")  # rows only (e.g. --records): no step-cost panel
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mr", type=float, nargs="+", default=[0.12, 0.09, 0.06, 0.045])
    ap.add_argument("--cases", nargs="+", default=["hertz2", "mindlin", "torsion", "torsion_appB"])
    ap.add_argument("--step-mr", type=float, default=0.023, help="MR of the step-cost test (0: skip)")
    ap.add_argument("--out", type=Path, default=OUT / "contact_mr.json")
    ap.add_argument("--records", type=Path, nargs="+", default=None,
                    help="rows from these validation records (JSON of `fem-grains validate CASE --json`), no run")
    ap.add_argument("--merge", action="store_true",
                    help="keep the rows (and step cost) of an existing --out file, replacing re-run (case, MR)")
    args = ap.parse_args()
    old = json.loads(args.out.read_text()) if args.merge and args.out.exists() else {"rows": []}
    rows = []
    for path in args.records or []:
        rec = json.loads(path.read_text())
        rows.append(_row(rec["case"], rec["params"]["mr"], rec, rec["max_rel_error"]))
    for case in ([] if args.records else args.cases):
        for mr in args.mr:
            t0 = time.perf_counter()
            try:
                rows.append(_case(case, mr))
            except InstabilityError as e:  # recorded, not hidden
                rows.append({"case": case, "mr": mr, "error": None, "wall_s": time.perf_counter() - t0,
                             "failed": str(e).splitlines()[0]})
                print(f"{case} MR {mr}: FAILED {rows[-1]['failed']}", flush=True)
                continue
            print(f"{case} MR {mr}: error {100 * rows[-1]['error']:.2f} %, wall {time.perf_counter() - t0:.1f} s",
                  flush=True)
    done = {(r["case"], r["mr"]) for r in rows}
    rows = [r for r in old["rows"] if (r["case"], r["mr"]) not in done] + rows
    rows.sort(key=lambda r: (r["case"], -r["mr"]))
    data = {"rows": rows, "step_cost": step_cost(args.step_mr) if args.step_mr else old.get("step_cost"),
            "machine": platform.platform(), "note": "wall-clock on a shared 2-core machine (several jobs)"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1))
    plot(data, args.out.with_suffix(".png"))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
