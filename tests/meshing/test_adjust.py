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
