"""The grain_compression scene on 2 ranks gives the serial result (to round-off).

A coarse tilted ellipsoid (a scaled sphere mesh written to a .msh): the resting face found from
the surface nodes gathered over the ranks, the platens, the force history, the rotation and the
contact areas must be those of the same scene run on COMM_SELF by each rank.
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.meshing.primitives import SphereSpec, mesh_spheres
from fem_grains.scene import resolve_scene
from fem_grains.workflow import grain_compression as gc


def test_grain_compression_two_ranks_match_serial(tmp_path_factory):
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    folder = world.bcast(str(tmp_path_factory.mktemp("gc")) if world.rank == 0 else None, root=0)
    msh = f"{folder}/ellipsoid.msh"
    if world.rank == 0:
        x, c, b = mesh_spheres([SphereSpec(0.4e-3, 0.25)])
        t = np.radians(30.0)
        rot = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
        assembly.write_msh(msh, (x * [1.0, 0.8, 0.55]) @ rot.T, c, b)
    world.barrier()
    scene = {"type": "grain_compression", "input": {"mesh": msh}, "loading": {"travel": "6um", "load_periods": 10},
             "numerics": {"n_records": 20}, "output": {"field_times": [1.0]}}
    par = gc.run_scene(resolve_scene(scene), f"{folder}/par", comm=world, progress=False)
    # every rank made the same collectives: a gather now receives this gather's messages, not a
    # stale one of the run (rank 1 once kept gathering the section snapshot on every record)
    sentinel = world.gather(("sentinel", world.rank), root=0)
    if world.rank == 0:
        assert sentinel == [("sentinel", 0), ("sentinel", 1)], sentinel[1][:1] if sentinel else sentinel
    ser = gc.run_scene(resolve_scene(scene), f"{folder}/ser{world.rank}", comm=MPI.COMM_SELF, progress=False)
    assert par["n_cells"] == ser["n_cells"] and par["steps"] == ser["steps"]
    assert np.allclose(par["loading_axis"], ser["loading_axis"], atol=1e-12)
    # back onto its flat side, to within the facets of an MR 0.25 mesh (edges of 0.2 mm on a 0.4 mm
    # radius: a facet's normal is up to ~14 deg from the smooth surface's)
    assert par["seating"]["rotation_deg"] == pytest.approx(30.0, abs=14.0)
    assert par["seating"]["rotation_deg"] == pytest.approx(ser["seating"]["rotation_deg"], abs=1e-9)
    assert par["force_max"] == pytest.approx(ser["force_max"], rel=1e-8)
    for key in ("bottom", "top"):
        assert par["contact_area_end"][key] == pytest.approx(ser["contact_area_end"][key], rel=1e-8)
    assert par["rotation_max_deg"] == pytest.approx(ser["rotation_max_deg"], rel=1e-6, abs=1e-9)
