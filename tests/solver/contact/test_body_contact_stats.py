"""global_percentile on one rank is numpy's percentile; bad input is an InputError."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.contact.body_contact import global_percentile


def test_one_rank_equals_numpy():
    v = np.random.default_rng(2).uniform(1e-6, 1e-4, 777)
    for q in (0.0, 5.0, 50.0, 99.0, 100.0):
        assert global_percentile(MPI.COMM_SELF, v, q) == float(np.percentile(v, q))


def test_bad_input():
    with pytest.raises(InputError, match="non-negative"):
        global_percentile(MPI.COMM_SELF, np.array([1.0, -1.0]), 5.0)
    with pytest.raises(InputError, match="empty"):
        global_percentile(MPI.COMM_SELF, np.empty(0), 5.0)
