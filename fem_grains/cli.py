"""The ``fem-grains`` command line.

Each subcommand lives beside the code it drives and exposes ``register(subparsers)``; this
module only collects them, so importing it stays cheap (heavy imports happen inside the
subcommand functions). Errors a user can fix (:class:`~fem_grains.errors.FemGrainsError`)
print one clear message and exit with status 2; a numerical instability exits with 3, a run
interrupted by SIGTERM (after writing its checkpoint) with 4.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

from fem_grains.errors import FemGrainsError, InputError, InstabilityError, RunInterrupted

#: Modules that each provide ``register(subparsers)``, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = (
    "fem_grains.validation.cli",  # validate CASE
    "fem_grains.imaging.cli",  # image analyze VOLUME
    "fem_grains.meshing.cli",  # mesh LABELS
    "fem_grains.workflow.cli",  # run SCENE, scene show/list
    "fem_grains.workflow.virtualise",  # virtualise PHOTOS
    "fem_grains.imaging.surface_cli",  # surface synth|analyze MAP
)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="fem-grains",
        description="Micro finite-element model of sand grains in frictional contact.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    # PETSc turns SIGPIPE into MPI_Abort: restore the default so `| head` ends quietly.
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InstabilityError as err:
        print(f"fem-grains: unstable: {err}", file=sys.stderr)
        return 3
    except RunInterrupted as err:
        print(f"fem-grains: interrupted: {err} (continue with --resume)", file=sys.stderr)
        return 4
    except (InputError, FemGrainsError) as err:
        print(f"fem-grains: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
