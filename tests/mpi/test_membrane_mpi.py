"""The membrane under 2 ranks: the validation case gives the same figures on every rank; the
membrane's contact with grains, not yet reconciled across ranks, is refused before stepping."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.solver import build_model
from fem_grains.solver.boundaries.membrane import Membrane, MembraneInteraction
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver
from fem_grains.validation.membrane import MembraneParams, run_membrane
from tests.conftest import box_arrays

comm = MPI.COMM_WORLD
pytestmark = pytest.mark.skipif(comm.size != 2, reason="runs on 2 ranks")


def test_membrane_case_is_rank_independent():
    rec = run_membrane(MembraneParams(load_periods=4.0, hold_periods=3.0, n_records=5), comm, progress=False)
    values = comm.allgather(rec["scalars"]["radial_displacement"])
    assert values[0] == values[1]


def test_membrane_contact_refuses_two_ranks():
    x, c = box_arrays(3, 1e-3)
    x[:, :2] -= 0.5e-3
    mbm = assembly.from_arrays(comm, x if comm.rank == 0 else None, c if comm.rank == 0 else None,
                               np.ones(len(c), np.int32) if comm.rank == 0 else None)
    model = build_model(mbm, {1: LinearElastic(1e9, 0.3, 2500.0)})
    surf = cylinder_surface(1e-3 / math.cos(math.pi / 32), 1e-3, 0.2e-3)
    mem = Membrane(surf, 0.1e-3, 1e6, 0.49)
    with pytest.raises(InputError, match="one MPI rank"):
        ExplicitSolver(model, [MembraneInteraction(mem, lambda t: 1e5)])


def test_triaxial_scene_refuses_two_ranks_before_any_work(tmp_path):
    from fem_grains.scene import load_scene
    from fem_grains.workflow import triaxial

    s, problems = triaxial.read_scene(load_scene("triaxial"))
    assert not problems
    out = comm.bcast(str(tmp_path), root=0)
    with pytest.raises(InputError, match="one MPI rank"):
        triaxial.run_scene(s, out, comm, progress=False)
    from pathlib import Path

    assert not (Path(out) / "scene.json").exists()  # refused before the run folder was touched
