"""``fem-grains validate CASE``: run a validation case, write its JSON record and chart.

Every case writes ``{"case", "params", "max_rel_error", "wall_s", "series": {...},
"scalars": {...}, "solver": {...}}`` so that speed-accuracy charts and regression checks share one format.
A case is a module of :mod:`fem_grains.validation` listed in :data:`CASE_MODULES`; it declares
itself as ``CASE``, a :class:`fem_grains.validation.framework.Case` (its parameters, run, chart
and summary line), and the framework does the rest.
"""

from __future__ import annotations

import argparse
import importlib

#: Modules that each define one validation case.
CASE_MODULES = ("fem_grains.validation.hertz", "fem_grains.validation.hertz_plastic", "fem_grains.validation.hertz_cycle",
                "fem_grains.validation.hertz2", "fem_grains.validation.mindlin", "fem_grains.validation.torsion",
                "fem_grains.validation.torsion_appB", "fem_grains.validation.torsion_appB_plastic",
                "fem_grains.validation.rolling", "fem_grains.validation.thornton", "fem_grains.validation.visual_hull",
                "fem_grains.validation.membrane",
                "fem_grains.validation.rough_contact",
                "fem_grains.validation.breakage")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand with one sub-subcommand per case."""
    p = sub.add_parser("validate", help="run a validation case against theory (JSON + PNG)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cases = p.add_subparsers(dest="case", required=True, metavar="CASE")
    for name in CASE_MODULES:
        importlib.import_module(name).CASE.add_parser(cases)
