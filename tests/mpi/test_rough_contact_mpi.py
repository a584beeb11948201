"""The rough_contact case on 2 ranks: the static solve runs on rank 0 and every rank returns the
same record (the framework writes it from rank 0, and ``mpi_ranks`` is set on all)."""

import warnings

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.validation.rough_contact import RoughContactParams, run_rough_contact


def test_rough_contact_two_ranks_same_record():
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    p = RoughContactParams(forces="1.5", window=60e-6, h_patch=4e-6, h_far=30e-6, depth=100e-6, fine_depth=8e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = run_rough_contact(p, world, progress=False, bem=False)
    areas = world.allgather(rec["series"]["contact_area"])
    assert areas[0] == areas[1]
    a0 = np.cbrt(3 * 1.5 * p.R / (4 * p.e_star))
    assert abs(areas[0][0] / (np.pi * a0**2) - 1) < 0.08  # as the serial coarse test


def test_rough_contact_history_two_ranks_same_record():
    """--history runs its explicit solves on rank 0 alone (one-rank meshes, MPI.COMM_SELF) while
    rank 1 waits for the broadcast record."""
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    p = RoughContactParams(forces="1", window=80e-6, h_patch=10e-6, h_far=30e-6, depth=60e-6, fine_depth=10e-6,
                           yield_stress=100e6, history_time_scale=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = run_rough_contact(p, world, progress=False, bem=False)
    runs = rec["series"]["history"][0]["runs"]
    got = world.allgather((runs["plastic"]["residual_indentation"], runs["elastic"]["contact_area_peak"]))
    assert got[0] == got[1]
    assert runs["plastic"]["residual_indentation"] > 3 * runs["elastic"]["residual_indentation"]
