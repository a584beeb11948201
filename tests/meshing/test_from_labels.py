"""Image-based meshing (ch. 3.2.2): fidelity, topology, contacts and failure handling."""

from __future__ import annotations

import json

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing import from_labels as fl
from fem_grains.meshing.overlap import contact_gaps, image_contacts

VOX = 5e-6


def _grid(n: int):
    return np.mgrid[:n, :n, :n] - n / 2 + 0.5


def _euler(tris: np.ndarray) -> int:
    edges = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
    return int(np.unique(tris).size - len(edges) + len(tris))


@pytest.fixture(scope="module")
def ball():
    r = 12.0  # 24 voxels across: the size the volume target is stated for
    x, y, z = _grid(34)
    lab = (x**2 + y**2 + z**2 <= r * r).astype(np.int32)
    return r, lab, fl.mesh_grain(lab, 1, VOX)


def test_ball_volume_area_quality(ball):
    r, lab, g = ball
    st = g.stats
    # target of the issue: mesh volume within 2 % of the voxel volume for grains >= 20 voxels
    assert abs(st["volume_mesh_m3"] / (lab.sum() * VOX**3) - 1.0) < 0.02
    # the voxelised ball itself is within ~1 % of 4/3 pi r^3 at r = 12 (digitisation); 3 %
    # covers both
    assert abs(st["volume_mesh_m3"] / (4 / 3 * np.pi * (r * VOX) ** 3) - 1.0) < 0.03
    # surface area: an inscribed polyhedron with chord tolerance 0.15 voxel on r = 12 voxels
    # differs from 4 pi r^2 by about 2 * 0.15 / 12 = 2.5 %, plus ~1 % digitisation
    assert abs(st["area_mesh_m2"] / (4 * np.pi * (r * VOX) ** 2) - 1.0) < 0.04
    assert st["min_dihedral_deg"] >= 5.0  # default min_angle
    assert _euler(g.tris) == 2  # a closed sphere-like surface
    from fem_grains.meshing.surface import enclosed_volume

    # outward boundary triangles: the divergence theorem gives the tets' volume to round-off
    assert enclosed_volume(g.x, g.tris) == pytest.approx(st["volume_mesh_m3"], rel=1e-10)
    # nodes on a sphere of radius ~r: radial error bounded by the smoothing shift + chords
    rad = np.linalg.norm(g.x[np.unique(g.tris)] - 17 * VOX, axis=1) / VOX
    assert np.all(np.abs(rad - r) < 1.0)
    assert st["stable_dt_s"] > 0 and np.isfinite(st["stable_dt_s"])


def test_torus_keeps_its_hole():
    x, y, z = _grid(44)
    lab = ((np.sqrt(x**2 + y**2) - 13) ** 2 + z**2 <= 5.5**2).astype(np.int32)
    g = fl.mesh_grain(lab, 1, VOX)
    assert _euler(g.tris) == 0  # genus 1: the through-hole survives meshing
    assert abs(g.stats["volume_rel_error"]) < 0.02  # tube 11 voxels across, curvature-sized
    assert g.stats["min_dihedral_deg"] >= 5.0
    centre = np.full(3, 22 * VOX)
    assert np.min(np.linalg.norm(g.x - centre, axis=1)) > 5 * VOX  # no node in the hole


def test_concave_grain_keeps_embayment():
    x, y, z = _grid(40)
    lab = ((x**2 + y**2 + z**2 <= 15**2) & ~((x - 12) ** 2 + y**2 + z**2 <= 10**2)).astype(np.int32)
    g = fl.mesh_grain(lab, 1, VOX)
    # the bite removes ~20 % of the ball: a 2 % volume match means the embayment is there
    assert abs(g.stats["volume_rel_error"]) < 0.02
    assert g.stats["min_dihedral_deg"] >= 5.0
    # the deepest point of the embayment (on the axis, 3 voxels inside the old ball) is empty
    hole = np.array([20 + 5.0, 20, 20]) * VOX
    from fem_grains.meshing.quality import tet_volumes

    p = g.x[g.cells]
    inside = np.ones(len(g.cells), bool)
    for k in range(4):
        q = p.copy()
        q[:, k] = hole
        inside &= tet_volumes(q.reshape(-1, 3), np.arange(4 * len(q)).reshape(-1, 4)) >= 0
    assert not inside.any()


@pytest.fixture(scope="module")
def pair():
    """Two grains sharing a flat voxel face (a ball cut by the plane x = 0)."""
    x, y, z = _grid(36)
    solid = ((x + 7) ** 2 + y**2 + z**2 <= 10**2) | ((x - 7) ** 2 + y**2 + z**2 <= 10**2)
    lab = np.where(solid, np.where(x < 0, 1, 2), 0).astype(np.int32)
    res = fl.mesh_labels(lab, VOX, jobs=1)
    return lab, res


def test_image_contacts_counts_faces():
    lab = np.zeros((6, 6, 6), np.int32)
    lab[1:3, 1:5, 1:4] = 3
    lab[3:5, 1:5, 1:4] = 7
    ic = image_contacts(lab, VOX)
    assert ic["pairs"].tolist() == [[3, 7]]
    assert ic["n_faces"].tolist() == [12]  # 4 x 3 shared faces
    assert np.allclose(ic["face_xyz"][:, 0], 3 * VOX, rtol=1e-14, atol=0)  # on the shared plane x = 3 voxels


def test_contact_starts_without_overlap(pair):
    lab, res = pair
    assert [g.label for g in res.grains] == [1, 2] and not res.failed
    gaps = contact_gaps(res, lab)
    assert gaps["n_measured"] == 1
    c = gaps["per_contact"][0]
    # stated tolerance: no overlap deeper than 0.1 voxel
    assert gaps["max_overlap_m"] <= 0.1 * VOX and not gaps["overlapping"]
    # the contact shrink (s = 0.2, sigma = 0.8) predicts a gap of 2 * 1.25 * 0.8 * 0.2 / 1.2
    # = 0.33 voxel across a flat contact; the median lies within a factor 3 of it and below
    # one voxel (the grains still touch to within the image resolution)
    assert 0.11 * VOX < c["median_gap_m"] < 1.0 * VOX
    # and both grains keep their volume (shrink only at the contact, 2 % target)
    for g in res.grains:
        assert abs(g.stats["volume_rel_error"]) < 0.02


def test_outputs_round_trip(pair, tmp_path):
    from mpi4py import MPI

    from fem_grains.meshing import assembly

    lab, res = pair
    rep = fl.write_outputs(res, tmp_path, labels=lab)
    mbm = assembly.read_msh(tmp_path / "grains.msh", MPI.COMM_SELF)
    assert mbm.body_ids.tolist() == [1, 2]
    ncells = {int(b): int(np.sum(mbm.cell_tags.values == b)) for b in (1, 2)}
    assert ncells == {g.label: len(g.cells) for g in res.grains}
    q = json.loads((tmp_path / "quality.json").read_text())
    row = q["grains"][0]
    for key in ("label", "n_cells", "n_nodes", "volume_mesh_m3", "volume_voxels_m3", "min_dihedral_deg", "stable_dt_s"):
        assert key in row
    assert q["totals"]["n_grains"] == 2 and q["missing"] == {}
    assert {w["name"] for w in q["walls"]} >= {"top_platen", "bottom", "x_min", "y_max"}
    assert (tmp_path / "grains.xdmf").is_file() and (tmp_path / "quality.png").is_file()
    assert rep["contacts"]["n_measured"] == 1


def test_failures_are_reported_not_fatal(monkeypatch):
    lab = np.zeros((40, 40, 20), np.int32)
    x, y, z = np.mgrid[:40, :40, :20] + 0.5
    lab[(x - 10) ** 2 + (y - 10) ** 2 + (z - 10) ** 2 <= 7**2] = 1
    lab[(x - 28) ** 2 + (y - 28) ** 2 + (z - 10) ** 2 <= 7**2] = 2
    lab[35:, 35:, :6] = 3  # cut by the image border (flat sides)
    lab[2, 35, 15] = 4  # a single voxel
    real = fl._gmsh_tets

    def flaky(verts, tris, grid, origin, voxel, params, label):
        if label == 2:
            raise RuntimeError("simulated gmsh failure")
        return real(verts, tris, grid, origin, voxel, params, label)

    monkeypatch.setattr(fl, "_gmsh_tets", flaky)
    with pytest.warns(UserWarning, match=r"labels \[4\]"):
        res = fl.mesh_labels(lab, VOX, fl.MeshParams(min_voxels=27))
    assert [g.label for g in res.grains] == [1, 3]
    assert set(res.failed) == {2} and "simulated gmsh failure" in res.failed[2]
    assert res.dropped == [4]
    assert 3 in res.border and 1 not in res.border
    g3 = res.grains[1]
    # the border grain keeps its flat sides on the image planes x = 40, y = 40 voxels; the box
    # face acts as a wall: pinned there and pulled back by the contact shrink (~0.17 voxel),
    # never outside the sample box
    for a in (0, 1):
        assert 39.5 * VOX < g3.x[:, a].max() <= 40 * VOX
    # a one-voxel grain that is not dropped fails with a clear message
    with pytest.warns(UserWarning):
        res1 = fl.mesh_labels(lab, VOX, fl.MeshParams(min_voxels=1), select=[4])
    assert 4 in res1.failed and "too small" in res1.failed[4]


def test_bad_input():
    lab = np.zeros((8, 8, 8), np.int32)
    lab[2:6, 2:6, 2:6] = 1
    with pytest.raises(InputError, match=r"absent"):
        fl.mesh_labels(lab, VOX, select=[1, 9])
    with pytest.raises(InputError, match="voxel size"):
        fl.mesh_labels(lab, float("nan"))
    with pytest.raises(InputError, match="no grain"):
        fl.mesh_labels(np.zeros((4, 4, 4), np.int32), VOX)
    with pytest.raises(InputError, match="3-D"):
        fl.mesh_labels(np.ones((4, 4), np.int32), VOX)
    with pytest.raises(InputError, match="min_angle"):
        fl.MeshParams(min_angle=-1).validate()
    with pytest.raises(InputError, match="integers"):
        fl.mesh_labels(lab * 0.5, VOX)


def test_cli_mesh(tmp_path, capsys):
    from fem_grains.cli import main

    x, y, z = _grid(26)
    lab = (x**2 + y**2 + z**2 <= 9**2).astype(np.uint16) * 5
    np.save(tmp_path / "lab.npy", lab)
    out = tmp_path / "out"
    rc = main(["mesh", str(tmp_path / "lab.npy"), "--voxel-size", "5um", "--out", str(out), "--quiet", "--no-xdmf"])
    assert rc == 0
    q = json.loads((out / "quality.json").read_text())
    assert [r["label"] for r in q["grains"]] == [5]
    assert (out / "grains.msh").stat().st_size > 0
    assert main(["mesh", str(tmp_path / "nope.npy"), "--voxel-size", "5um", "--out", str(out)]) == 2
    assert "not found" in capsys.readouterr().err


def test_contact_shrink_is_what_opens_the_gap(pair):
    """Without the neighbour term the two surfaces overlap slightly; the shrink opens the gap."""
    lab, res = pair
    res0 = fl.mesh_labels(lab, VOX, fl.MeshParams(contact_shrink=0.0))
    c0 = contact_gaps(res0, lab)["per_contact"][0]
    c1 = contact_gaps(res, lab)["per_contact"][0]
    assert c0["min_gap_m"] < 0 < c1["min_gap_m"]
    # each side recedes 1.25 sigma s / (1 + s) voxel (Gaussian slope 1/(sigma sqrt(2 pi)) at the
    # face; default s = 0.5, sigma = 0.8: 0.33 voxel each, the gap grows by 0.67 voxel); 0.1 voxel
    # for remeshing
    p = fl.MeshParams()
    s = p.contact_shrink
    expected = 2 * 1.25 * p.sigma * s / (1 + s) * VOX
    assert abs((c1["min_gap_m"] - c0["min_gap_m"]) - expected) < 0.1 * VOX
