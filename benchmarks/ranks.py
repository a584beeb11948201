"""1 rank against 2 on the default scene: the step's time per rank, its collectives, its balance.

Issue 19 item 3. The scene is the shipped ``default`` (43 grains, ~28k tetrahedra): its mesh is
made once (``--mesh-dir``, rank 0, the workflow's own meshing and initial adjustment) and then
each configuration runs, under ``mpirun -n R`` for R > 1, the workflow's model of the loading:
the scene's materials, the six walls of the oedometer (top: the workflow's SeatingPlaten, servo
on for ``--seating-steps``, then switched to the scene's displacement ramp as at the end of the
seating), BodyContact between all grains, the scene's numerics (mass scaling, contact mass
ratio). After ``--warmup`` steps it measures ``--steps`` steps of :meth:`ExplicitSolver.run`
(checks every 10 steps included) with :class:`~fem_grains.solver.time.profiling.StepProfile`
and a :class:`~fem_grains.solver.time.profiling.CountingComm`: per rank the seconds per step of
each phase, split into compute and MPI time (exchanges and waits), the MPI calls per step,
and the rank's work (cells, surface, slave, halo and candidate nodes, candidate pairs).

Configurations (same run, same machine, one after the other):

* ``old``: the code of commit ``--old-commit`` (default de1670c, extracted with ``git archive``
  into a temporary folder; the profiling module is loaded from this tree), graph partition;
* ``graph``: this tree with dolfinx's graph partition (``numerics.partition = "graph"``);
* ``grains``: this tree with whole grains to ranks by step cost (the default).

Each on 1 and 2 ranks (``grains`` on 1 rank is ``graph``'s serial run: the partition only
matters on more than one). The JSON holds per configuration the step time (the slowest rank),
the per-rank breakdown and work, the imbalance ratios (max / mean) of the compute time and of
the cost model, and the same-run ratios: speed-up of 2 ranks over 1 (same code), and the new
2-rank step against the old one. The load average is recorded before and after: on a shared
machine the waits include the other rank being descheduled, so read the counts, the work and
the compute-time balance beside the wall times.

Usage::

    python benchmarks/ranks.py [--steps 300] [--warmup 30] [--configs old graph grains] [--ranks 1 2]
        [--out benchmarks/results/ranks.json]

``--worker`` runs one configuration (launched by the first form).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
TREE = HERE.parent
RESULTS = HERE / "results"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _profiling():
    """This tree's profiling module, also when ``fem_grains`` is the old commit's."""
    spec = importlib.util.spec_from_file_location("fem_grains_profiling",
                                                  TREE / "fem_grains" / "solver" / "time" / "profiling.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ============================================================================ mesh (once)
def make_mesh(mesh_dir: Path) -> dict:
    """The default scene's meshes (workflow meshing + initial adjustment), cached in ``mesh_dir``."""
    from fem_grains.scene import load_scene, resolve_scene
    from fem_grains.workflow.grains import _make_mesh

    made_file = mesh_dir / "mesh" / "made.json"
    if made_file.exists():
        return json.loads(made_file.read_text())
    mesh_dir.mkdir(parents=True, exist_ok=True)
    s = resolve_scene(load_scene("default"))
    made = _make_mesh(s, mesh_dir, _log)
    made_file.write_text(json.dumps(made, default=float))
    return made


# ============================================================================ worker
def _measure(comm, prof, solver, profile, label: str, n: int) -> dict:
    """``n`` steps of ``solver.run`` (checks included) with the profile reset; rank 0 returns
    the stage's record (per-rank breakdown and work, imbalance ratios), the others {}."""
    comm.Barrier()
    profile.reset()
    dt = solver.dt
    w0, c0 = time.perf_counter(), time.process_time()
    solver.run(solver.t + (n - 0.5) * dt, n_records=1, progress=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    bd = profile.breakdown()
    work = prof.rank_work(solver)
    per_rank = comm.gather(dict(bd, work=work, wall_s=wall, cpu_s=cpu), root=0)
    if comm.rank:
        return {}
    walls_ = [r["wall_s"] for r in per_rank]
    cpu_c = [r["compute_cpu_s_per_step"] for r in per_rank]
    return {"stage": label, "steps": bd["steps"], "wall_s": max(walls_),
            "s_per_step": max(walls_) / max(bd["steps"], 1), "per_rank": per_rank,
            # the slowest rank's compute CPU time per step: the step's floor on an idle machine
            "compute_cpu_s_per_step_max": max(cpu_c),
            "imbalance_compute_cpu": prof.imbalance(cpu_c),
            "imbalance_compute_wall": prof.imbalance([r["compute_s_per_step"] for r in per_rank]),
            "imbalance_cells": prof.imbalance([r["work"]["cells"] for r in per_rank]),
            "imbalance_candidate_pairs": prof.imbalance([r["work"]["candidate_pairs"] for r in per_rank]),
            "imbalance_slave_nodes": prof.imbalance([r["work"]["slave_nodes"] for r in per_rank]),
            "comm_share_per_rank": [r["comm_s_per_step"] / max(r["step_s"], 1e-300) for r in per_rank],
            "contact_share_per_rank": [r["phases"].get("apply:contact", {}).get("s_per_step", 0.0)
                                       / max(r["step_s"], 1e-300) for r in per_rank],
            "contact_cpu_share_per_rank": [r["phases"].get("apply:contact", {}).get("compute_cpu_s_per_step", 0.0)
                                           / max(r["compute_cpu_s_per_step"], 1e-300) for r in per_rank]}


def worker(args) -> None:
    import fem_grains  # noqa: F401
    import numpy as np
    from mpi4py import MPI

    from fem_grains.meshing import assembly
    from fem_grains.scene import load_scene, resolve_scene
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidPlane
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.workflow.grains import _motion, _oedometer
    from fem_grains.workflow.seating import Seating

    prof = _profiling()
    comm = MPI.COMM_WORLD
    if args.grains:
        solver, counter, t_read, n_grains = assembly_solver(comm, args.grains, args.partition)
        profile = prof.StepProfile(solver, counter)
        solver.run(args.warmup * solver.dt * 0.999, n_records=1, progress=False)
        out = {"configuration": args.partition, "code": args.code, "ranks": comm.size, "mesh_read_s": t_read,
               "cells": solver.model.n_global_cells(), "grains": n_grains, "dt": solver.dt,
               "declared_step_collectives": solver.step_collectives()}
        stages = [_measure(comm, prof, solver, profile, "loading (open contacts, oedometer.py's assembly)",
                           args.steps)]
        if comm.rank == 0:
            out["stages"] = stages
            Path(args.part).write_text(json.dumps(out, indent=1, default=float))
        return
    made = json.loads((Path(args.mesh_dir) / "mesh" / "made.json").read_text())
    s = resolve_scene(load_scene("default"))
    t0 = time.perf_counter()
    if args.partition == "old":
        mbm = assembly.read_msh(made["mesh_file"], comm)
    else:
        mbm = assembly.read_msh(made["mesh_file"], comm, partition=args.partition)
    t_read = time.perf_counter() - t0
    ids = [int(b) for b in mbm.body_ids]
    model = build_model(mbm, s.materials.for_bodies(ids))
    counter = prof.counted_model(model)
    walls, height, area = _oedometer(s.walls, model, made["image_box"])
    top = next(w for w in walls if w["name"] == "top_platen")
    ld = s.loading
    mat0 = model.materials[0]
    transit = height / mat0.wave_speed
    seat = Seating(ld, height, area, transit, mat0)
    motion, t_load, _, _ = _motion(ld, np.asarray(top["normal"]), height, mat0.wave_speed)
    c = s.contact
    acts = [BodyContact("contact", mu=c.mu, penalty_scale=c.penalty_scale, tangential_scale=c.tangential_scale,
                        force_axis=np.abs(top["normal"]))]
    for w in walls:
        mu = s.walls.friction[w["name"]]
        acts.append(seat.platen(w, mu, s.walls.penalty_scale, ld) if w is top else
                    RigidPlane(w["name"], w["point"], w["normal"], mu=mu, penalty_scale=s.walls.penalty_scale))
    num = s.numerics
    settings = Settings(dt_safety=num.dt_safety, mass_scaling_dt=num.mass_scaling_dt, damping=seat.damping,
                        contact_mass_ratio=num.contact_mass_ratio or None)
    travel = ld.vertical_strain * height + ld.seating_travel * height
    solver = ExplicitSolver(model, acts, settings=settings, travel=travel)
    solver.prepare()
    profile = prof.StepProfile(solver, counter)
    dt = solver.dt
    out = {"configuration": args.partition, "code": args.code, "ranks": comm.size, "mesh_read_s": t_read,
           "cells": model.n_global_cells(), "grains": len(ids), "dt": dt,
           "declared_step_collectives": solver.step_collectives()}

    solver.run(args.warmup * dt * 0.999 + solver.t, n_records=1, progress=False)  # numba caches, first rebuild
    stages = ([_measure(comm, prof, solver, profile, "seating (servo on)", args.seating_steps)]
              if args.seating_steps else [])
    seat.platen_.servo.switch_time = solver.t  # as Seating.run does once seated
    seat.load(motion)
    solver.settings = __import__("dataclasses").replace(solver.settings, damping=num.damping_for(t_load))
    solver.run(solver.t + 10.5 * dt, n_records=1, progress=False)
    stages.append(_measure(comm, prof, solver, profile, "loading (displacement control)", args.steps))
    if comm.rank == 0:
        out["stages"] = stages
        Path(args.part).write_text(json.dumps(out, indent=1, default=float))


def assembly_solver(comm, n_grains: int, partition: str):
    """The 630-grain oedometer assembly of ``benchmarks/oedometer.py`` (copies of cluster10,
    J2 grains, six rigid walls, Coulomb contact), distributed by ``partition``; the step fixed at
    the value that benchmark's solver takes (4.33e-10 s, no contact mass scaling: the power
    iterations on 512k cells would take most of the run on a loaded machine and change no
    per-step cost)."""
    import numpy as np

    sys.path.insert(0, str(HERE))
    import oedometer as oe
    from fem_grains.meshing.assembly import from_arrays
    from fem_grains.solver import build_model
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.materials import J2Plastic
    from fem_grains.solver.time import ExplicitSolver, Settings

    arrays = oe.assembly_arrays(n_grains) if comm.rank == 0 else (None, None, None)
    kw = {} if partition == "old" else {"partition": partition}
    t0 = time.perf_counter()
    mbm = from_arrays(comm, *arrays, **kw)
    t_read = time.perf_counter() - t0
    mat = J2Plastic(oe.MATERIAL["E"], oe.MATERIAL["nu"], oe.MATERIAL["rho"], oe.HARDENING, name="grain")
    model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
    counter = _profiling().counted_model(model)
    walls, travel, reach = oe.box_walls(model, 0.000166)
    solver = ExplicitSolver(model, [BodyContact("contact", mu=oe.MU)] + walls, travel=travel,
                            settings=Settings(contact_mass_ratio=None))
    solver.dt = 4.33e-10
    solver._clock.dt = solver.dt
    solver._inv_m = np.where(solver.mass > 0, 1.0 / solver.mass, 0.0)
    return solver, counter, t_read, len(mbm.body_ids)


# ============================================================================ driver
def _old_tree(commit: str) -> Path:
    dest = Path(tempfile.gettempdir()) / f"fem_grains_{commit}"
    if not (dest / "fem_grains").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        arch = subprocess.run(["git", "-C", str(TREE), "archive", commit], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    return dest


def run_config(args, conf: str, ranks: int) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    code = "new"
    if conf == "old":
        env["PYTHONPATH"] = str(_old_tree(args.old_commit))
        env["NUMBA_CACHE_DIR"] = str(_old_tree(args.old_commit) / ".numba_cache")
        code = args.old_commit
    else:
        env["PYTHONPATH"] = str(TREE)
    cmd = [sys.executable, __file__, "--worker", "--partition", conf, "--code", code,
           "--mesh-dir", str(args.mesh_dir), "--steps", str(args.steps), "--warmup", str(args.warmup),
           "--seating-steps", str(args.seating_steps), "--grains", str(args.grains)]
    return launch_worker(cmd, env, ranks)


def launch_worker(cmd: list[str], env: dict, ranks: int) -> dict:
    """Run the worker command ``cmd`` (under ``mpirun -n ranks``, the launcher next to the Python
    executable, for ranks > 1) with ``--part FILE`` appended; returns the JSON its rank 0 wrote
    there, with the load average before and after and the wall time of the launch."""
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as tf:
        part = tf.name
    cmd = list(cmd) + ["--part", part]
    if ranks > 1:
        cmd = [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)] + cmd
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, cwd=str(TREE))
    res = json.loads(Path(part).read_text())
    os.unlink(part)
    res.update(load_before=load0, load_after=os.getloadavg(), process_wall_s=time.perf_counter() - t0)
    return res


def ratios(runs: dict) -> dict:
    """Same-run ratios of the loading stage's step times."""
    def t(key):
        r = runs.get(key)
        return r["stages"][-1]["s_per_step"] if r else None

    def cpu(key):
        r = runs.get(key)
        return r["stages"][-1]["compute_cpu_s_per_step_max"] if r else None

    out = {}
    for conf in ("old", "graph", "grains"):
        one = t(f"{conf},1") or t("graph,1")
        two = t(f"{conf},2")
        if one and two:
            out[f"speedup_2_over_1_{conf}"] = one / two
        one_c, two_c = cpu(f"{conf},1") or cpu("graph,1"), cpu(f"{conf},2")
        if one_c and two_c:
            # the serial compute CPU time over the slowest rank's: the speed-up the division of
            # the work allows on an idle machine (no wait, no memory-bandwidth contention)
            out[f"work_bound_speedup_2_over_1_{conf}"] = one_c / two_c
    if t("old,2") and t("grains,2"):
        out["new_grains_2_over_old_2_step_time"] = t("grains,2") / t("old,2")
    if t("old,1") and t("graph,1"):
        out["new_1_over_old_1_step_time"] = t("graph,1") / t("old,1")
    return out


def plot(data: dict, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = data["runs"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [2.2, 1]})
    ax = axes[0]
    labels, x = [], 0
    colors = {"internal_force": "#4477aa", "apply:contact": "#ee6677", "walls": "#ccbb44", "update_and_rest": "#aaaaaa",
              "ghost": "#66ccee"}
    for key, r in runs.items():
        st = r["stages"][-1]
        for k, pr in enumerate(st["per_rank"]):
            ph = pr["phases"]
            cpu = "compute_cpu_s_per_step"
            parts = {"internal_force": ph.get("internal_force", {}).get(cpu, 0.0),
                     "apply:contact": ph.get("apply:contact", {}).get(cpu, 0.0),
                     "walls": sum(v[cpu] for n, v in ph.items() if n.startswith("apply:") and n != "apply:contact"),
                     "update_and_rest": ph.get("update_and_rest", {}).get(cpu, 0.0)}
            bottom = 0.0
            for name, v in parts.items():
                ax.bar(x, 1e3 * v, bottom=1e3 * bottom, color=colors[name],
                       label=name if (x == 0) else None, width=0.8)
                bottom += v
            labels.append(f"{key}\nrank {k}")
            x += 1
        x += 0.5
    ax.set_xticks([i for i in range(len(labels))] if False else [], [])
    ax.set_ylabel("compute CPU ms per step (loading stage)")
    ax.set_title("per rank: CPU time of each phase (outside MPI; load-independent work)")
    pos = []
    x = 0
    for key, r in runs.items():
        for _ in r["stages"][-1]["per_rank"]:
            pos.append(x)
            x += 1
        x += 0.5
    ax.set_xticks(pos, labels, fontsize=7)
    ax.legend(fontsize=8)
    ax = axes[1]
    rat = data["ratios"]
    confs = [c for c in ("old", "graph", "grains") if f"speedup_2_over_1_{c}" in rat]
    if not confs:
        ax.text(0.5, 0.5, "no 1-rank run measured:\nsee the per-rank work (left)", ha="center", va="center",
                transform=ax.transAxes)
    xs = np.arange(len(confs))
    ax.bar(xs - 0.2, [rat[f"speedup_2_over_1_{c}"] for c in confs], 0.4, color="#4477aa", label="wall clock")
    ax.bar(xs + 0.2, [rat.get(f"work_bound_speedup_2_over_1_{c}", 0.0) for c in confs], 0.4, color="#228833",
           label="compute CPU (work bound)")
    ax.axhline(1.5, color="k", ls="--", lw=0.8, label="target 1.5x")
    ax.axhline(1.0, color="r", ls=":", lw=0.8)
    ax.set_xticks(xs, confs)
    ax.set_ylabel("1 rank / 2 ranks per step (same run)")
    ax.set_title(f"speed-up, load {data['load_average'][0]:.1f}-{data['load_average'][1]:.1f}")
    ax.legend(fontsize=8)
    what = "default scene" if not data.get("assembly_grains") else "oedometer.py assembly"
    fig.suptitle(f"{what} ({data['cells']} cells, {data['grains']} grains), {data['steps']} steps measured")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--partition", default="grains")
    ap.add_argument("--code", default="new")
    ap.add_argument("--part")
    ap.add_argument("--mesh-dir", default=str(Path(tempfile.gettempdir()) / "fem_grains_ranks_mesh"))
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=30)
    ap.add_argument("--seating-steps", type=int, default=100)
    ap.add_argument("--grains", type=int, default=0,
                    help="measure oedometer.py's assembly of this many grains instead of the default scene")
    ap.add_argument("--configs", nargs="+", default=["old", "graph", "grains"])
    ap.add_argument("--ranks", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--old-commit", default="de1670c")
    ap.add_argument("--out", default=str(RESULTS / "ranks.json"))
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    sys.path.insert(0, str(TREE))
    made = {"mesh_file": f"oedometer.py assembly of {args.grains} grains"} if args.grains else \
        make_mesh(Path(args.mesh_dir))
    runs = {}
    load0 = os.getloadavg()
    for conf in args.configs:
        for r in args.ranks:
            if conf == "grains" and r == 1:
                continue  # the same serial run as graph's
            _log(f"--- {conf} on {r} rank(s)")
            runs[f"{conf},{r}"] = run_config(args, conf, r)
    first = next(iter(runs.values()))
    data = {"benchmark": "ranks", "description": __doc__.split("\n\n")[0],
            "updated": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "machine": {"node": platform.node(), "processor": platform.processor(), "cpu_count": os.cpu_count()},
            "load_average": [load0[0], os.getloadavg()[0]], "cells": first["cells"], "grains": first["grains"],
            "steps": args.steps, "seating_steps": args.seating_steps, "mesh_file": made["mesh_file"],
            "assembly_grains": args.grains,
            "runs": runs}
    data["ratios"] = ratios(runs)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1, default=float))
    plot(data, out.with_suffix(".png"))
    print(json.dumps(data["ratios"], indent=1))


if __name__ == "__main__":
    main()
