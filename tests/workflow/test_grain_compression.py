"""Scene type ``grain_compression``: bad scenes, the measurements, a sphere against Hertz, a grain."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_grains import theory
from fem_grains.errors import InputError
from fem_grains.scene import load_scene, resolve_scene
from fem_grains.workflow import grain_compression as gc


def _scene(**tables):
    s = {"type": "grain_compression"}
    s.update(tables)
    return s


def _problems(scene) -> str:
    with pytest.raises(InputError) as e:
        resolve_scene(scene)
    return str(e.value)


def test_bad_scenes_are_refused_before_any_work(tmp_path):
    assert "give exactly one of" in _problems(_scene())
    assert "got mesh, sphere" in _problems(_scene(input={"mesh": str(tmp_path / "g.msh"), "sphere": {"diameter": "1mm"}}))
    assert "grain.msh not found" in _problems(_scene(input={"virtualise": str(tmp_path)}))
    assert "no such file" in _problems(_scene(input={"labels": str(tmp_path / "nothing.tif")}))
    assert "at most 0.1 R" in _problems(_scene(input={"sphere": {"diameter": "0.1mm"}}, loading={"travel": "30um"}))
    msg = _problems(_scene(input={"sphere": {"diameter": "1mm"}, "voxel_size": "5um"}, platens={"muu": 0.1},
                           material={"model": "plastic", "E": "-5GPa"}))
    assert "belong to input.labels" in msg and "did you mean 'mu'" in msg
    assert "'elastic_plastic'" in msg and "material.E" in msg
    (tmp_path / "g.stl").write_text("solid")
    assert "use a .msh or .xdmf" in _problems(_scene(input={"mesh": str(tmp_path / "g.stl")}))


def test_shipped_scenes_read():
    s = resolve_scene(load_scene("grain_compression_sphere"))
    assert s.input.source == "sphere" and s.input.sphere.diameter == pytest.approx(0.815e-3)
    assert s.material.E == 100e9 and s.material.nu == 0.22 and s.loading.travel == pytest.approx(30e-6)
    # the irregular grain is made at run time (a fresh checkout has no photographs): a valid scene
    g = resolve_scene(load_scene("grain_compression"))
    assert g.input.source == "synthetic" and g.input.synthetic.length == pytest.approx(0.8e-3)
    assert g.input.synthetic.n_photographs == 25
    assert "got virtualise, synthetic" in _problems({**load_scene("grain_compression"),
                                                     "input": {"virtualise": ".", "synthetic": {"length": "1mm"}}})


def test_seating_approach_and_rigid_rotation():
    d = np.array([0.0, 1.0, 2.0, 3.0])
    f = np.array([0.0, 1.0, 3.0, 9.0])
    assert gc.seating_approach(d, f, 2.0) == pytest.approx(1.5)
    assert gc.seating_approach(d, f, 10.0) is None
    rng = np.random.default_rng(0)
    x0 = rng.standard_normal((50, 3))
    t = math.radians(7.0)
    R = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    u = x0 @ R.T + [1.0, 2.0, 3.0] - x0
    assert gc.rigid_rotation(x0, u, rng.uniform(1, 2, 50), MPI.COMM_SELF) == pytest.approx(7.0, abs=1e-9)


def test_sphere_against_hertz_and_the_finite_sphere(tmp_path):
    """A coarse full sphere (Table 5-1) between two platens closing by 30 um.

    Tolerance from the mesh convergence (docs/grain_compression.md): against the converged
    finite-sphere reference the largest error over 6-30 um is 5.0 % at this mesh (MR 0.3, 16 um at
    the poles) and 1.5 % at the shipped one (MR 0.2, 4 um), so 6.5 % here. The reference itself is
    12 % above Hertz at 15 um per contact: a model that reproduced Hertz to 3 % would fail."""
    scene = _scene(input={"sphere": {"diameter": "0.815mm", "mr": 0.3, "h_contact": "16um"}},
                   seating={"method": "as_given"}, platens={"mu": 0.0}, loading={"travel": "30um", "load_periods": 12},
                   numerics={"n_records": 40}, output={"field_times": [1.0]})
    s = gc.run_scene(resolve_scene(scene), tmp_path / "out", comm=MPI.COMM_SELF, progress=False)
    hz = s["hertz"]
    assert hz["max_rel_error_vs_reference"] < 0.065
    assert hz["force_end"] / hz["force_hertz_end"] - 1 > 0.06  # the finite sphere is stiffer than Hertz
    # two contacts in series: F = 4/3 E* sqrt(R) (travel/2)^1.5 at the end
    assert hz["force_hertz_end"] == pytest.approx(float(theory.hertz_force(15e-6, 0.4075e-3, 100e9, 0.22)))
    # delta_i: the approach at 2 N, Hertz in series 2 (2 N / (4/3 E* sqrt R))^(2/3) = 1.37 um
    d2 = 2 * (2.0 / (4 / 3 * 100e9 / (1 - 0.22**2) * math.sqrt(0.4075e-3))) ** (2 / 3)
    assert s["delta_i"] == pytest.approx(d2, rel=0.3)
    assert s["platen_force_difference_max"] < 0.05 and s["rotation_max_deg"] < 0.1
    a = hz["contact_area_end"] / hz["contact_area_hertz_end"]
    assert 0.7 < a < 1.6  # nodal tributary areas: the ring of partly loaded elements counts whole
    out = tmp_path / "out"
    for f in ("force_displacement.csv", "force_displacement.png", "section.png", "fields.xdmf", "summary.json"):
        assert (out / f).is_file(), f
    rows = list(csv.DictReader(open(out / "force_displacement.csv")))
    assert float(rows[-1]["approach_m"]) == pytest.approx(30e-6, rel=1e-6)


def _ellipsoid_labels(path, a=(12, 8, 5), tilt_deg=35.0):
    """A tilted ellipsoid (semi-axes in voxels) as a labelled volume."""
    import tifffile

    n = 2 * max(a) + 6
    g = np.arange(n) - (n - 1) / 2
    z, y, x = np.meshgrid(g, g, g, indexing="ij")
    t = math.radians(tilt_deg)
    xr, zr = x * math.cos(t) + z * math.sin(t), -x * math.sin(t) + z * math.cos(t)
    lab = ((xr / a[0]) ** 2 + (y / a[1]) ** 2 + (zr / a[2]) ** 2 <= 1).astype(np.uint8) * 3
    tifffile.imwrite(path, lab)
    return lab


def test_a_tilted_grain_from_labels_seats_flat_and_yields(tmp_path):
    """An ellipsoid tilted 35 deg about y rolls onto its flat side (its shortest axis vertical),
    then, elastic-perfectly plastic, yields at the contacts."""
    _ellipsoid_labels(tmp_path / "grain.tif")
    scene = _scene(input={"labels": str(tmp_path / "grain.tif"), "voxel_size": "30um", "mesh_size": "90um"},
                   material={"model": "elastic_plastic"}, loading={"travel": "10um", "load_periods": 40},
                   numerics={"n_records": 30}, output={"field_times": []})
    s = gc.run_scene(resolve_scene(scene), tmp_path / "out", comm=MPI.COMM_SELF, progress=False)
    axis = np.asarray(s["loading_axis"])
    # the short axis z' is (cos t, 0, -sin t) in the array's index order (i0, i1, i2), which are
    # the mesh's (x, y, z): gravity -z is 55 deg from it
    t = math.radians(35.0)
    short = np.array([math.cos(t), 0.0, -math.sin(t)])
    assert abs(axis @ short) > 0.98  # within 11 deg: a hull face of a 10-voxel-thin ellipsoid
    assert s["seating"]["rotation_deg"] == pytest.approx(math.degrees(math.acos(abs(short[2]))), abs=11.0)
    assert s["plastic_dissipation_end"] > 0 and s["delta_i"] is not None
    assert s["contact_area_end"]["top"] > 0 and s["contact_area_end"]["bottom"] > 0
    assert s["source"]["label"] == 3
