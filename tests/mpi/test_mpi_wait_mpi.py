"""Rank-0 work behind a wait that does not spin (``fem_grains._mpi``), on 2 ranks.

MPICH's blocking collectives poll: rank 1 parked in ``bcast`` while rank 0 works burns its core
(1.0 s of CPU per second of wait on an idle machine). :func:`on_rank0` must leave the waiting
rank idle, hand rank 0's result to every rank, and raise rank 0's InputError everywhere.
"""

import time

import fem_grains  # noqa: F401
import pytest
from mpi4py import MPI

from fem_grains._mpi import on_rank0
from fem_grains.errors import InputError

WAIT_S = 1.0


def _slow_answer():
    time.sleep(WAIT_S)
    return {"answer": 42}


def test_waiting_rank_stays_idle_and_gets_the_result():
    comm = MPI.COMM_WORLD
    comm.Barrier()
    cpu0 = time.process_time()
    res = on_rank0(comm, _slow_answer)
    cpu = time.process_time() - cpu0
    assert res == {"answer": 42}
    if comm.rank == 1:
        # a busy wait costs ~WAIT_S of CPU (less only on a machine loaded several times over);
        # sleeping in 5 ms polls costs a few ms: 0.25 s leaves room for a slow machine's wake-ups
        assert cpu < 0.25 * WAIT_S


def test_input_error_on_rank0_reaches_every_rank():
    def bad():
        raise InputError("corrupt image: test")

    with pytest.raises(InputError, match="corrupt image: test"):
        on_rank0(MPI.COMM_WORLD, bad)
