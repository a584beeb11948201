"""Strain-free initial adjustment (meshing.adjust): two meshed grains of a labelled pair touching
in the image; the adjustment moves only the nodes at their image contact, closes its gaps and
overlaps, keeps the grains' volumes within the meshing tolerance and refuses bad input."""

from __future__ import annotations

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.imaging.contacts import find_contacts
from fem_grains.meshing.adjust import seat_image_contacts
from fem_grains.meshing.from_labels import MeshParams, mesh_labels
from fem_grains.meshing.overlap import contact_gaps

V = 10e-6


@pytest.fixture(scope="module")
def pair():
    """Two spheres of radius 7 voxels whose voxels touch along x, and a third one apart (no
    image contact): meshed without contact shrink (gaps and overlaps of a fraction of a voxel)."""
    z, y, x = np.mgrid[:20, :20, :52].astype(float)
    lab = np.zeros((20, 20, 52), np.int32)
    lab[(x - 9.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2 <= 49] = 1
    lab[(x - 23.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2 <= 49] = 2
    lab[(x - 41.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2 <= 49] = 3
    lab = np.ascontiguousarray(lab.transpose(2, 1, 0))  # mesh frame: array axis k is coordinate k
    res = mesh_labels(lab, V, MeshParams(size_max=4, size_min=1.5, contact_shrink=0.0).validate(), jobs=1,
                      progress=False)
    con = find_contacts(lab, V, 26)
    return lab, res, con


def test_only_contact_nodes_move_and_the_contact_closes(pair):
    lab, res, con = pair
    assert con.pairs.tolist() == [[1, 2]]  # the image's one contact
    grains, rep = seat_image_contacts(res.grains, con, V, tolerance_vox=0.5)
    before = {g.label: g.x for g in res.grains}
    after = {g.label: g.x for g in grains}
    # grain 3 touches nothing in the image: not a node of it moves
    assert np.array_equal(before[3], after[3])
    moved = np.concatenate([np.linalg.norm(after[k] - before[k], axis=1) for k in (1, 2)])
    assert rep["nodes_moved"] == np.count_nonzero(moved > 0) > 0
    # each move at most the tolerance (0.5 voxel), and only near the contact (x = 16.5 voxels)
    assert moved.max() <= 0.5 * V * (1 + 1e-9)
    assert rep["max_move_voxels"] == pytest.approx(moved.max() / V)
    for k in (1, 2):
        m = np.linalg.norm(after[k] - before[k], axis=1) > 0
        assert np.all(np.abs(before[k][m, 0] / V - 16.5) < 5.0), k
    # the contact is closed: no node overlaps the other grain (was up to a fraction of a voxel)
    import dataclasses

    gaps = contact_gaps(dataclasses.replace(res, grains=grains), lab)
    assert gaps["max_overlap_m"] < 1e-9 * V
    # volumes within the meshing tolerance (chord tolerance over the surface)
    assert 0 < rep["max_grain_volume_change"] <= rep["volume_tolerance"]


def test_bad_inputs(pair):
    lab, res, con = pair
    with pytest.raises(InputError, match="more than a voxel"):
        seat_image_contacts(res.grains, con, V, tolerance_vox=1.5)
    with pytest.raises(InputError, match="no contacts"):
        seat_image_contacts(res.grains, con.select(np.zeros(len(con), bool)), V)


def test_overlaps_outside_the_contact_radius_are_closed(pair):
    # the contact's centre put 30 voxels off (a patch cut by the image border has its centroid
    # off the patch): the radius passes seat nothing, the whole-surface closure of the image
    # pair still leaves no node inside the other grain (the meshes overlap without it)
    import dataclasses

    lab, res, con = pair
    far = dataclasses.replace(con, point=np.asarray(con.point) + np.array([0.0, 0.0, 30.0 * V]))
    before = contact_gaps(res, lab)
    assert before["max_overlap_m"] > 1e-3 * V  # the premise: the meshes overlap at the contact
    grains, rep = seat_image_contacts(res.grains, far, V, tolerance_vox=0.5)
    assert rep["contacts_adjusted"] == 0
    after = contact_gaps(dataclasses.replace(res, grains=grains), lab)
    assert after["max_overlap_m"] < 1e-9 * V
    assert 0 < rep["max_move_voxels"] <= 1.0


def test_relative_tolerance_closes_a_contact_wider_than_the_tolerance(pair):
    # a tolerance below the contact's smallest gap closes nothing of it; measured from that gap
    # (relative) it seats the nodes nearest the contact, none moving more than a voxel
    import dataclasses

    lab, res, con = pair
    gx = {g.label: g.x.copy() for g in res.grains}
    # open the contact: grain 2 moved 0.6 voxel along +x (rigidly: no overlap is left)
    shifted = [dataclasses.replace(g, x=g.x + np.array([0.6 * V, 0, 0])) if g.label == 2 else g for g in res.grains]
    opened = contact_gaps(dataclasses.replace(res, grains=shifted), lab)
    assert opened["max_overlap_m"] == 0.0
    _, rep0 = seat_image_contacts(shifted, con, V, tolerance_vox=0.1)
    assert rep0["contacts_adjusted"] == 0 and rep0["nodes_moved"] == 0
    grains, rep = seat_image_contacts(shifted, con, V, tolerance_vox=0.1, relative=True)
    assert rep["contacts_adjusted"] == 1 and rep["nodes_moved"] > 0 and rep["relative"]
    assert rep["max_move_voxels"] <= 1.0 + 1e-9
    assert np.array_equal(next(g for g in grains if g.label == 3).x, gx[3])
    after = contact_gaps(dataclasses.replace(res, grains=grains), lab)
    assert after["max_overlap_m"] < 1e-9 * V


@pytest.fixture(scope="module")
def border():
    """Sphere 1 grazes the image face x = 0 (12 voxels of it), sphere 3 is cut by it (44), sphere
    2 stands clear of every face; meshed as the workflow does (surfaces pinned at the border)."""
    x, y, z = np.mgrid[:40, :20, :40].astype(float)
    lab = np.zeros((40, 20, 40), np.int32)
    lab[(x - 6.8) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2 <= 49] = 1
    lab[(x - 28.5) ** 2 + (y - 9.5) ** 2 + (z - 9.5) ** 2 <= 49] = 2
    lab[(x - 6.0) ** 2 + (y - 9.5) ** 2 + (z - 28.5) ** 2 <= 49] = 3
    res = mesh_labels(lab, V, MeshParams(size_max=4, size_min=1.5, contact_shrink=0.0).validate(), jobs=1,
                      progress=False)
    return lab, res


def test_grains_the_border_cuts_are_seated_on_the_walls(border):
    from fem_grains.meshing.adjust import adjustment_change, seat_on_walls

    lab, res = border
    assert int((lab[0] == 1).sum()) == 12 and int((lab[0] == 3).sum()) == 44
    g0 = {g.label: g for g in res.grains}
    assert g0[1].x[:, 0].min() > 0.01 * V  # the premise: the grazing grain is smoothed off the wall
    grains, rep = seat_on_walls(res.grains, lab, V, tolerance_vox=0.5)
    g1 = {g.label: g for g in grains}
    assert g1[1].x[:, 0].min() == 0.0 and g1[3].x[:, 0].min() == 0.0  # on the wall x = 0
    assert np.array_equal(g1[2].x, g0[2].x)  # no face voxel: not moved
    assert rep["image_wall_contacts"] == 2 and rep["per_wall"]["x_min"] == [2, rep["wall_contacts_adjusted"]]
    for k in (1, 3):
        d = g1[k].x - g0[k].x
        m = np.linalg.norm(d, axis=1) > 0
        assert np.all(d[m, 1:] == 0.0) and np.all(d[m, 0] < 0)  # only toward the wall, normal to it
        assert np.all(-d[m, 0] <= 0.5 * V * (1 + 1e-12))  # within the tolerance
        assert np.all(g0[k].x[m, 0] <= 0.5 * V * (1 + 1e-12))
    # only over grain 1's patch (radius ~2 voxels about y = z = 10) and the margin of 2 voxels
    m1 = np.linalg.norm(g1[1].x - g0[1].x, axis=1) > 0
    assert np.all(np.abs(g0[1].x[m1, 1:] / V - 10.0) < 2.5 + 2.0)
    ch = adjustment_change(res.grains, grains, V)
    assert ch["nodes_moved"] == rep["nodes_moved"] > 0
    assert ch["max_move_voxels"] == pytest.approx(rep["max_move_voxels"])
    assert 0 < rep["max_grain_volume_change"] <= rep["volume_tolerance"]
    with pytest.raises(InputError, match="more than a voxel"):
        seat_on_walls(res.grains, lab, V, tolerance_vox=1.5)
    with pytest.raises(InputError, match="3-D"):
        seat_on_walls(res.grains, lab[0], V)
