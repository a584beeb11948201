"""The triaxial force balance (ch. 7.3.4) on 2 ranks equals the serial run's: the same common
nodes (partition-independent input node ids, each contact node gathered once from the rank that
owns it) and the same changes of force and displacement magnitude, to round-off."""

from pathlib import Path

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene
from fem_grains.workflow import triaxial

# a seated FCC lattice of 15 grains (contacts from the start), pinned against scene changes
SETS = ["sample.packing=fcc", "sample.n_grains=4", "sample.seat=true", "sample.grain_radius=0.25mm", "sample.aspect=2",
        "mesh.mr=0.3", "material.E=70GPa", "material.nu=0.3", "material.rho=2500", "numerics.n_records=10",
        "loading.iso_periods=1", "loading.hold_periods=1", "loading.hold_end=fixed", "loading.shear_periods=2", "loading.inertial_number=0",
        "loading.axial_strain=0.001", "output.strains=[0.0002,0.0008]"]


def test_force_balance_two_ranks_match_serial(tmp_path_factory, monkeypatch):
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    monkeypatch.setattr(triaxial, "_roses", lambda *a: None)  # pictures of the normals: not checked here
    folder = Path(world.bcast(str(tmp_path_factory.mktemp("fbm")) if world.rank == 0 else None, root=0))
    s, problems = triaxial.read_scene(apply_overrides(load_scene("triaxial"), SETS))
    assert not problems
    both = triaxial.run_scene(s, folder / "two", comm=world, progress=False)
    alone = triaxial.run_scene(s, folder / f"one{world.rank}", comm=MPI.COMM_SELF, progress=False)
    assert both["steps"] == alone["steps"]
    assert both["force_balance"] is not None and len(both["force_balance"]) == len(alone["force_balance"]) == 1
    two, one = both["force_balance"][0], alone["force_balance"][0]
    assert two["common_nodes"] == one["common_nodes"] > 0
    for k in ("active_nodes_first", "active_nodes_second", "nodes_lost", "nodes_gained"):
        assert two[k] == one[k], k
    # forces summed in another order on two ranks over ~170 steps: round-off, ~1e-12 relative
    for k in ("d_normal_force", "d_tangential_force", "d_displacement"):
        for stat in ("mean", "median", "std"):
            assert two[k][stat] == pytest.approx(one[k][stat], rel=1e-8, abs=1e-12 * (abs(one[k]["std"]) + 1e-30)), (k, stat)
    world.barrier()
    with np.load(folder / "two" / "force_balance_nodes.npz") as z2, \
            np.load(folder / f"one{world.rank}" / "force_balance_nodes.npz") as z1:
        for k in (0, 1):
            assert np.array_equal(z2[f"{k}_node"], z1[f"{k}_node"])
            assert z2[f"{k}_normal_force"] == pytest.approx(z1[f"{k}_normal_force"], rel=1e-8)
            assert z2[f"{k}_displacement"] == pytest.approx(z1[f"{k}_displacement"], rel=1e-8, abs=1e-18)
