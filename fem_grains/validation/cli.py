"""``fem-grains validate CASE``: run a validation case, write its JSON record and chart.

Every case writes ``{"case", "params", "max_rel_error", "wall_s", "series": {...},
"scalars": {...}}`` so that speed-accuracy charts and regression checks share one format.
A case is a module of :mod:`fem_grains.validation` listed in :data:`CASE_MODULES`; it provides
``add_parser(cases)`` (its arguments, with :func:`common_arguments`) whose ``func`` returns the
record and ``plot(record, path)``.
"""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

from fem_grains.units import to_si

#: Modules that each define one validation case.
CASE_MODULES = ("fem_grains.validation.hertz", "fem_grains.validation.hertz_plastic", "fem_grains.validation.hertz_cycle",
                "fem_grains.validation.hertz2", "fem_grains.validation.mindlin", "fem_grains.validation.torsion",
                "fem_grains.validation.torsion_appB", "fem_grains.validation.torsion_appB_plastic",
                "fem_grains.validation.rolling", "fem_grains.validation.thornton")


def length(text: str) -> float:
    """argparse type: a length such as '10um' or '1.1mm' (plain numbers are metres)."""
    return to_si(text, "length", "length")


def pressure(text: str) -> float:
    """argparse type: a stress or modulus such as '63GPa' (plain numbers are pascals)."""
    return to_si(text, "pressure", "pressure")


def common_arguments(p: argparse.ArgumentParser) -> None:
    """Options every case shares: where to write, and how loud."""
    p.add_argument("--json", type=Path, default=None, help="write the JSON record here")
    p.add_argument("--png", type=Path, default=None, help="chart (default: next to the JSON, or ./CASE.png)")
    p.add_argument("--out", type=Path, default=None, help="folder for run outputs (last good state if it diverges)")
    p.add_argument("--quiet", action="store_true", help="no progress line")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand with one sub-subcommand per case."""
    p = sub.add_parser("validate", help="run a validation case against theory (JSON + PNG)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cases = p.add_subparsers(dest="case", required=True, metavar="CASE")
    for name in CASE_MODULES:
        module = importlib.import_module(name)
        case = module.add_parser(cases)
        case.set_defaults(func=_runner(module))


def _runner(module):
    def run(args: argparse.Namespace) -> int:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
        record = args.case_func(args, comm)
        record["params"]["mpi_ranks"] = comm.size
        if comm.rank == 0:
            png = args.png or (args.json.with_suffix(".png") if args.json else Path(f"{record['case']}.png"))
            if args.json:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps(record, indent=1))
            module.plot(record, png)
            print(module.summary_line(record) + f"; chart {png}" + (f", record {args.json}" if args.json else ""))
        return 0

    return run


def material_arguments(p: argparse.ArgumentParser, defaults, rho: bool = True) -> None:
    """The elastic constants and radius of a sphere case (--E, --nu, [--rho], --R), SI defaults
    taken from the case's parameter dataclass ``defaults``."""
    p.add_argument("--E", type=pressure, default=defaults.E, help="Young's modulus (Pa, or e.g. '63GPa')")
    p.add_argument("--nu", type=float, default=defaults.nu, help="Poisson's ratio")
    if rho:
        p.add_argument("--rho", type=float, default=defaults.rho, help="density (kg/m^3)")
    p.add_argument("--R", type=length, default=defaults.R, help="sphere radius (m, or e.g. '1.1mm')")


def mesh_arguments(p: argparse.ArgumentParser, defaults) -> None:
    """The mesh of a sphere case: --mr (Eq. 4-1) and --h-contact (default: the case's own)."""
    p.add_argument("--mr", type=float, default=defaults.mr, help="meshing ratio MR = s/2R (Eq. 4-1)")
    p.add_argument("--h-contact", type=length, default=getattr(defaults, "h_contact", None),
                   help="element size at the contact (m, or e.g. '6um'); default about a/8")
