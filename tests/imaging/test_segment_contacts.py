"""Accuracy targets of issue 4 on synthetic packings with known truth."""

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.imaging import contacts, fabric, morphology, segment, synthetic
from _imaging_helpers import match_labels


def test_thresholds_agree_and_split_phases(packing, segmented):
    _, th = segmented
    # void ~ 0, solid ~ 1 with noise sd 0.125: both thresholds must sit near the midpoint; 0.1 is
    # under one noise sd, while a wrong peak assignment would be off by ~0.5
    assert abs(th.otsu - 0.5) < 0.1 and abs(th.gaussian - 0.5) < 0.1
    assert th.gaussian_fit["ok"] and th.method == "gaussian"


def test_segmentation_recovers_grains(packing, segmented):
    labels, _ = segmented
    s2t, matched_true, matched_seg = match_labels(packing.labels, labels)
    n_true = packing.labels.max()
    # targets: >= 98 % of grains matched at overlap >= 0.9, < 1 % over-segmentation
    assert matched_true.size / n_true >= 0.98
    extra = labels.max() - matched_seg.size
    assert extra / n_true < 0.01
    assert labels.min() == 0 and set(np.unique(labels)) == set(range(labels.max() + 1))


def _pair_set(c, s2t):
    a, b = s2t[c.a], s2t[c.b]
    return set(zip(np.minimum(a, b).tolist(), np.maximum(a, b).tolist()))


@pytest.mark.parametrize("conn", [6, 26])
def test_contact_pairs_precision_recall(packing, segmented, conn):
    labels, _ = segmented
    s2t, _, _ = match_labels(packing.labels, labels)
    c = contacts.find_contacts(labels, packing.voxel_size, conn)
    found = _pair_set(c, s2t)
    true = set(map(tuple, packing.pairs.tolist()))
    tp = len(found & true)
    # target: >= 97 % precision and recall
    assert tp / len(found) >= 0.97
    assert tp / len(true) >= 0.97


def _normal_errors(c, s2t, sample):
    tn = {tuple(p): n for p, n in zip(sample.pairs.tolist(), sample.normals)}
    err = []
    for i in range(len(c)):
        a, b = int(s2t[c.a[i]]), int(s2t[c.b[i]])
        key = (min(a, b), max(a, b))
        if key in tn and c.region[i] == 0:
            err.append(np.degrees(np.arccos(min(1.0, abs(c.normal[i] @ tn[key])))))
    return np.array(err)


def test_contact_normals_26(packing, segmented):
    labels, _ = segmented
    s2t, _, _ = match_labels(packing.labels, labels)
    c = contacts.find_contacts(labels, packing.voxel_size, 26)
    err = _normal_errors(c, s2t, packing)
    assert err.size > 100
    assert np.median(err) <= 5.0  # target: median angle <= 5 degrees with 26-connectivity
    # on the true labels the plane fit is much better (no segmentation error): 2 degrees is
    # ~3x the measured 0.6 degrees, and far below the 5 degree target
    ct = contacts.find_contacts(packing.labels, packing.voxel_size, 26)
    assert np.median(_normal_errors(ct, np.arange(packing.labels.max() + 1), packing)) < 2.0


def test_six_connectivity_misses_oblique_contacts():
    """The directional bias of ch. 2.3.1: grains that touch at the image resolution (gap below a
    voxel) along <111> (BCC) share only voxel corners, which 6-connectivity cannot see, while
    26-connectivity finds them; contacts along <100> are found by both."""
    bcc = synthetic.lattice_packing("bcc", 2, 30, gap_vox=0.3, noise=0)
    true = set(map(tuple, bcc.pairs.tolist()))
    rec = {}
    for conn in (6, 26):
        c = contacts.find_contacts(bcc.labels, bcc.voxel_size, conn)  # default filter (>= 4 links, area >= 0.12 R)
        rec[conn] = len(true & set(map(tuple, c.pairs.tolist()))) / len(true)
    assert rec[26] == 1.0
    assert rec[6] < 0.1  # measured 0: the bias is all-or-nothing here
    # the oblique normals that 6-connectivity does see on an FCC array sit near <110> anyway,
    # so its roses over-weight the axis-aligned contacts of a random packing
    fcc = synthetic.lattice_packing("fcc", 2, 30, gap_vox=0.6, noise=0)
    c6 = contacts.find_contacts(fcc.labels, fcc.voxel_size, 6)
    c26 = contacts.find_contacts(fcc.labels, fcc.voxel_size, 26)
    assert len(c6.pairs) < 0.5 * len(c26.pairs)


def test_multiple_regions_are_separate_contacts():
    """Two grains touching at two separated patches give two contacts (regions 0 and 1)."""
    lab = np.zeros((20, 20, 20), np.int32)
    lab[2:18, 2:18, 2:10] = 1
    lab[2:6, 2:18, 10:18] = 2
    lab[14:18, 2:18, 10:18] = 2
    lab[6:14, 2:18, 10:18] = 0
    c = contacts.find_contacts(lab, 1e-6, 26)
    assert len(c) == 2 and list(c.region) == [0, 1]
    # a flat face normal to x: plane fit must give +x exactly (points are coplanar)
    np.testing.assert_allclose(np.abs(c.normal[:, 0]), 1.0, atol=1e-9)
    # 4 x 16 faces each, normal along an axis: at 26 the 9 link offsets crossing the plane give
    # (16 + 2 * 15) * (4 + 4 + 3) = 506 links (the diagonal ones are cut at the patch's edges),
    # area_m2 = n_links v^2 / 9; at 6 a link is a face and area_m2 = faces * v^2 exactly
    assert list(c.area_voxels) == [64, 64] and list(c.n_links) == [506, 506]
    np.testing.assert_allclose(c.area_m2, 506e-12 / 9, rtol=1e-12)
    c6 = contacts.find_contacts(lab, 1e-6, 6)
    assert list(c6.n_links) == [64, 64]
    np.testing.assert_allclose(c6.area_m2, 64e-12, rtol=1e-12)


def test_fcc_fabric_isotropic():
    f = synthetic.lattice_packing("fcc", 3, 30)
    g = morphology.grain_properties(f.labels, f.voxel_size, surface=False)
    c = contacts.find_contacts(f.labels, f.voxel_size, 26, g.centroid)
    assert set(map(tuple, c.pairs.tolist())) == set(map(tuple, f.pairs.tolist()))
    fab = fabric.fabric_tensor(c.normal)
    assert fab.anisotropy <= 0.01  # target
    np.testing.assert_allclose(np.trace(fab.tensor), 1.0, atol=1e-12)  # unit vectors
    # spheres: normals and branch vectors coincide (ch. 2.3); 3 degrees ~ 5x the fit error
    assert np.median(c.alpha_deg) < 3.0


def test_sphericity_and_shape_of_sphere():
    lab, _ = synthetic._render_spheres((60, 60, 60), np.array([[30.2, 29.7, 30.1]]), np.array([20.0]))
    g = morphology.grain_properties(lab, 5e-6)
    assert abs(g.sphericity[0] - 1.0) <= 0.03  # target: within 3 % for a 40-voxel sphere
    assert g.ei[0] > 0.98  # PCA of a sphere: equal axes to the voxel-discretisation noise
    # axis length 2 sqrt(5 lambda) is exact for a solid ball: 40 voxels to 1 %
    np.testing.assert_allclose(g.axis_lengths[0] / 5e-6, 40.0, rtol=0.01)
    # Eq. 3-8 for a ball: I = 2/5 m R^2 on every axis
    m = g.volume_m3[0] * 2650
    np.testing.assert_allclose(g.inertia_eigvals[0], 0.4 * m * (20 * 5e-6) ** 2, rtol=0.02)
    assert not g.touches_border[0]


def test_ellipsoid_elongation_index():
    """EI = b / a (Eq. 2-2) of an axis-aligned ellipsoid with semi-axes 24, 16, 10 voxels."""
    z, y, x = np.ogrid[:40, :50, :70]
    lab = (((x - 35) / 24.0) ** 2 + ((y - 25) / 16.0) ** 2 + ((z - 20) / 10.0) ** 2 <= 1).astype(np.int32)
    g = morphology.grain_properties(lab, 1.0, surface=False)
    # discretisation error of the semi-axes ~ 0.5 voxel / 16 = 3 %
    assert abs(g.ei[0] - 16 / 24) < 0.03
    assert abs(abs(g.axes[0, 0, 0]) - 1) < 1e-6  # major axis along x


def test_border_grain_flagged(packing):
    g = morphology.grain_properties(packing.labels, packing.voxel_size, surface=False)
    lab = packing.labels
    on_face = np.unique(np.concatenate([lab[0].ravel(), lab[-1].ravel(), lab[:, 0].ravel(),
                                        lab[:, -1].ravel(), lab[:, :, 0].ravel(), lab[:, :, -1].ravel()]))
    on_face = on_face[on_face > 0]
    assert set(np.flatnonzero(g.touches_border) + 1) == set(on_face.tolist())


def test_irregular_and_ellipsoid_generators_have_consistent_truth():
    for gen in (synthetic.irregular_packing, synthetic.ellipsoid_packing):
        s = gen((80, 80, 80), diameter_vox=24, seed=3)
        assert s.pairs.shape[0] == s.normals.shape[0] == s.areas.shape[0] > 5
        np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0, atol=1e-9)
        c = contacts.find_contacts(s.labels, s.voxel_size, 26, min_links=0)
        found = set(map(tuple, c.pairs.tolist()))
        true = set(map(tuple, s.pairs.tolist()))
        # truth pairs come from the implicit functions; the label adjacency must agree for
        # nearly all of them (a few overlaps may be hidden behind a third grain)
        assert len(found & true) >= 0.9 * len(true)


def test_bad_inputs():
    with pytest.raises(InputError, match="constant"):
        segment.threshold_otsu(np.ones((5, 5, 5)))
    with pytest.raises(InputError, match="3D"):
        segment.segment(np.zeros((5, 5)), 5e-6)
    with pytest.raises(InputError, match="empty"):
        segment.check_volume(np.zeros((0, 4, 4)))
    with pytest.raises(InputError, match="NaN"):
        segment.check_volume(np.full((3, 3, 3), np.nan))
    with pytest.raises(InputError, match="voxel size"):
        segment.segment(np.random.default_rng(0).random((8, 8, 8)), 0.0)
    gap = np.zeros((4, 4, 4), np.int32)
    gap[0, 0, 0], gap[3, 3, 3] = 1, 3
    with pytest.raises(InputError, match="gaps"):
        contacts.check_labels(gap)
    with pytest.raises(InputError, match="connectivity"):
        contacts.find_contacts(np.ones((4, 4, 4), np.int32), 1.0, 18)
