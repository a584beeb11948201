"""Rank-0 work that the other ranks wait for without spinning.

MPICH (the MPI of the ``dolfinx-solver-real`` wheel) waits in a blocking collective by polling:
a rank parked in ``comm.bcast`` while rank 0 meshes the grains keeps a core at 100 % (measured
here: rank 1 used 1.19 s of CPU in a 3 s ``bcast`` on a loaded 2-core machine, 0.05 s with the
wait below). On a machine with as many cores as ranks that core is the one rank 0's meshing
workers need: the default scene's meshing (two gmsh worker processes) then shares two cores
among three busy processes. :func:`idle_wait` posts a non-blocking barrier and sleeps between
tests, so a waiting rank costs nothing; :func:`on_rank0` runs a function on rank 0 behind such a
wait and hands its result (or its :class:`~fem_grains.errors.InputError`) to every rank.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from fem_grains.errors import InputError

__all__ = ["idle_wait", "on_rank0"]


def idle_wait(comm, poll_s: float = 0.005) -> None:
    """Barrier over ``comm`` that sleeps ``poll_s`` seconds between tests instead of polling."""
    if comm.size == 1:
        return
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(poll_s)


def on_rank0(comm, fn: Callable[..., Any], *args) -> Any:
    """``fn(*args)`` on rank 0, its result broadcast; an InputError there is raised on every rank.

    The other ranks wait in :func:`idle_wait` (no busy polling) while rank 0 works.
    """
    res, err = None, None
    if comm.rank == 0:
        try:
            res = fn(*args)
        except InputError as e:
            err = str(e)
    idle_wait(comm)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    return comm.bcast(res, root=0)
