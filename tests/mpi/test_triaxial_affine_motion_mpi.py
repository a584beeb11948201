"""The triaxial records' fluctuating kinetic energy (a sum over each rank's owned nodes) and
inertial number on 2 ranks equal the serial run's (to round-off)."""

import csv
from pathlib import Path

import fem_grains  # noqa: F401
import pytest
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene
from fem_grains.workflow import triaxial

SETS = ["sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5",
        "numerics.n_records=10", "output.strains=[0.5]", "loading.iso_periods=1", "loading.hold_periods=1",
        "loading.hold_end=fixed", "loading.shear_periods=2", "loading.axial_strain=0.001",
        "loading.inertial_number=0"]


def test_fluctuating_kinetic_energy_two_ranks_match_serial(tmp_path_factory):
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    folder = world.bcast(str(tmp_path_factory.mktemp("txa")) if world.rank == 0 else None, root=0)
    s, _ = triaxial.read_scene(apply_overrides(load_scene("triaxial"), SETS))
    both = triaxial.run_scene(s, Path(folder) / "two", comm=world, progress=False)
    alone = triaxial.run_scene(s, Path(folder) / f"one{world.rank}", comm=MPI.COMM_SELF, progress=False)
    assert both["steps"] == alone["steps"]
    for k in ("inertial_number", "axial_strain_rate"):
        assert both[k] == pytest.approx(alone[k], rel=1e-10)
    world.barrier()
    e2, e1 = (_column(Path(folder) / d / "triaxial.csv", "fluctuating_kinetic") for d in ("two", f"one{world.rank}"))
    # a sum of ~1e3 positive terms split over two ranks: round-off ~1e-15 relative
    assert len(e2) == len(e1) > 5 and max(e1) > 0
    assert e2 == pytest.approx(e1, rel=1e-10)


def _column(path, key):
    with open(path) as fh:
        return [float(r[key]) for r in csv.DictReader(fh)]
