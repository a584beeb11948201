"""Tests in this folder run under `mpirun -n 2` (see run.sh: rank 0 reports to the terminal, the
other ranks write their pytest output to ``$TMPDIR/fem-grains-mpi-rank<r>.log``).

Every test here compares what two ranks compute (halo exchange, ghost scatters, reductions):
on any other number of ranks it skips itself (plain ``pytest`` on one rank reports skips, not
failures, and no test passes vacuously).
"""

from pathlib import Path

import fem_grains  # noqa: F401  (MPI before dolfinx)
import pytest
from mpi4py import MPI

#: The rank count these tests are written for.
RANKS = 2

_HERE = Path(__file__).parent


def pytest_collection_modifyitems(config, items):
    """Mark every test of this folder to skip unless ``MPI.COMM_WORLD`` has :data:`RANKS` ranks
    (this hook sees the items of the whole session: only this folder's are marked)."""
    size = MPI.COMM_WORLD.size
    if size == RANKS:
        return
    skip = pytest.mark.skip(reason=f"MPI test: run under mpirun -n {RANKS} (this run has {size} rank(s))")
    for item in items:
        if _HERE in Path(str(item.path)).parents:
            item.add_marker(skip)
