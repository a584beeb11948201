"""The contact's edge statistics without gathering the surface on one rank (issue 19 item 4):
``global_percentile`` over two ranks equals numpy's percentile of the whole set, to the bit
(the search radius and skin come from it, so the 1- and 2-rank runs must see the same one)."""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.solver.contact.body_contact import global_percentile


def test_equals_numpy_percentile_of_the_whole_set():
    comm = MPI.COMM_WORLD
    rng = np.random.default_rng(11)
    for trial in range(4):
        n = int(rng.integers(1, 2000))
        allv = rng.lognormal(-9.0, 1.0, n)
        if trial % 3 == 0:
            allv = np.round(allv, 6)  # repeated values
        cut = int(rng.integers(0, n + 1))  # one rank may hold nothing
        mine = allv[:cut] if comm.rank == 0 else allv[cut:]
        for q in (5.0, 62.5):
            assert global_percentile(comm, mine, q) == float(np.percentile(allv, q)), (trial, q)
