"""``fem-grains mesh``: gmsh's own terminal output stays off (issue 13 item 5).

gmsh writes its ``Info`` / ``Warning`` lines from C++ straight to the process's file
descriptors, past Python's ``sys.stdout``; ``capfd`` reads the descriptors, so a gmsh session
left with ``General.Terminal`` on (or a ``gmsh.write`` at the default verbosity) fails here.
"""

from __future__ import annotations

import json

import numpy as np

from fem_grains.cli import main


def test_mesh_prints_no_gmsh_lines(tmp_path, capfd):
    z, y, x = np.mgrid[:20, :20, :34]
    labels = np.zeros((20, 20, 34), np.int32)
    labels[(z - 10) ** 2 + (y - 10) ** 2 + (x - 9) ** 2 < 49] = 1
    labels[(z - 10) ** 2 + (y - 10) ** 2 + (x - 24) ** 2 < 49] = 2
    np.save(tmp_path / "two.npy", labels)
    out = tmp_path / "mesh"
    assert main(["mesh", str(tmp_path / "two.npy"), "--voxel-size", "10um", "--out", str(out), "--jobs", "1",
                 "--quiet"]) == 0
    text = capfd.readouterr()
    both = text.out + text.err
    assert json.loads(text.out)["grains"] == 2  # stdout is the JSON summary alone
    assert "Info" not in both and "Warning :" not in both, both[:2000]
    assert (out / "grains.msh").is_file()
