"""``fem-grains run SCENE --out DIR`` and ``fem-grains scene show NAME`` / ``scene list``.

Heavy modules (dolfinx, gmsh) are imported inside the command functions only. Exit statuses
(set in :mod:`fem_grains.cli`): 2 for a scene or input error, 3 for an instability, 4 for a run
interrupted by SIGTERM (after writing its checkpoint).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` and ``scene`` subcommands."""
    p = subparsers.add_parser(
        "run", help="run a scene (TOML file or shipped scene name): image -> grains -> oedometer -> stresses",
        description=("Run a scene: a TOML file or the name of a shipped scene (fem-grains scene list). "
                     "Every problem of the scene is reported before any work; outputs go to --out "
                     "(history.h5/csv, fields.xdmf, grains.csv, PNG charts, summary.json). "
                     "See docs/scenes.md."))
    p.add_argument("scene", help="scene file (.toml) or shipped scene name (default, oedometer, ...)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.h5")
    p.add_argument("--overwrite", action="store_true", help="replace the outputs of a previous run in OUT")
    p.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="stop cleanly after N steps with a checkpoint (continue with --resume)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a scene value, e.g. --set loading.vertical_strain=0.05 (repeatable)")
    p.add_argument("--check", action="store_true", help="validate the scene and exit")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=run_command)

    s = subparsers.add_parser("scene", help="list the shipped scenes or print one (to copy and edit)")
    sub = s.add_subparsers(dest="scene_command", required=True, metavar="SUBCOMMAND")
    show = sub.add_parser("show", help="print a shipped scene (or a scene file)")
    show.add_argument("name")
    show.set_defaults(func=_show)
    ls = sub.add_parser("list", help="list the shipped scenes")
    ls.set_defaults(func=_list)


def _show(args: argparse.Namespace) -> int:
    from fem_grains.scene import scene_text

    sys.stdout.write(scene_text(args.name))
    return 0


def _list(args: argparse.Namespace) -> int:
    import tomllib

    from fem_grains.scene import list_scenes, scene_text

    for name in list_scenes():
        data = tomllib.loads(scene_text(name))
        print(f"{name:20s} {data.get('type', '?'):14s} {data.get('title', '')}")
    return 0


def run_command(args: argparse.Namespace) -> int:
    """Run ``fem-grains run``."""
    from fem_grains._mpi import on_rank0
    from fem_grains.errors import InputError
    from fem_grains.scene import apply_overrides, load_scene, prepare_output_dir, resolve_scene, scene_module

    if args.max_steps is not None and args.max_steps < 1:
        raise InputError(f"--max-steps must be >= 1, got {args.max_steps}")
    scene = apply_overrides(load_scene(args.scene), args.overrides)
    settings = resolve_scene(scene)  # every problem of the scene, before any work
    if args.check:
        print(f"{args.scene}: valid")
        return 0
    module = scene_module(scene)
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    on_rank0(comm, lambda: prepare_output_dir(args.out, resume=args.resume, overwrite=args.overwrite,
                                              outputs=getattr(module, "OUTPUTS", ())))
    summary = module.run_scene(settings, Path(args.out), comm, resume=args.resume, max_steps=args.max_steps,
                               progress=not args.quiet)
    if comm.rank == 0:
        if summary.get("stopped_early"):
            print(f"stopped early at step {summary.get('steps')}; checkpoint {summary.get('checkpoint')}; "
                  f"continue with: fem-grains run {args.scene} --out {args.out} --resume")
        elif "runs" in summary:
            for label, run in summary["runs"].items():
                print(f"{label}: final vertical stress {run['vertical_stress'] / 1e6:.4g} MPa, platen force "
                      f"{run['top_platen_force']:.4g} N, plastic dissipation "
                      f"{run['energies']['plastic_dissipation']:.3e} J, "
                      f"max E_K/E_U {run['max_kinetic_to_internal']:.3g}")
            print(f"comparison chart: {Path(args.out) / 'sweep_comparison.png'}")
        else:
            keys = ("n_grains", "n_cells", "steps", "wall_s", "final_vertical_strain", "vertical_stress",
                    "top_platen_force", "max_kinetic_to_internal", "energy_balance_residual", "n_active_contacts")
            print(json.dumps({k: summary[k] for k in keys if k in summary} | {"out": str(args.out)}, indent=1))
    return 0
