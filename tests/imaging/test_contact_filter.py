"""The contact filter of ``fem-grains image analyze`` with its default options (26-connectivity,
``--min-contact-links 4``), through the command line, on exact partial-volume images of two
spheres of radius 10 voxels along <100>, <110> and <111> (each voxel's covered fraction counted
on 6^3 sub-voxel points), passed as exact labels (a voxel belongs to the sphere covering at least
half of it) and as a grey image that the command thresholds and segments itself.

Contacts that the image resolves (overlap, touch, gaps up to 0.5 voxel along <110> and <111>,
where the grains share only voxel edges and corners) must be found; pairs across gaps of 1.5
voxels or more (corner touches of grains that do not touch) must not. A <100> pair at a gap of
0.25-0.5 voxel may be invisible in the exact labels (no voxel of either sphere reaches the
middle plane), so it is only asserted at gap <= 0.
"""

import csv

import numpy as np
import pytest
import tifffile

from fem_grains import cli
from fem_grains.imaging import contacts

from _imaging_helpers import fraction_labels, sphere_pair_fractions

DIRECTIONS = {"100": (1, 0, 0), "110": (1, 1, 0), "111": (1, 1, 1)}
SHIFTS = ((0.13, 0.41, 0.77), (0.62, 0.05, 0.33))


def _found(tmp_path, fractions, as_labels, extra=()):
    """Number of contacts in contacts.csv after ``fem-grains image analyze`` with defaults."""
    if as_labels:
        f = tmp_path / "labels.npy"
        np.save(f, fraction_labels(fractions))
        extra = ("--labelled",) + tuple(extra)
    else:
        f = tmp_path / "grey.tif"
        tifffile.imwrite(f, np.round(200 * np.clip(fractions.sum(0), 0, 1)).astype(np.uint8))
    out = tmp_path / "out"
    rc = cli.main(["image", "analyze", str(f), "--voxel-size", "5um", "--out", str(out), "--no-plots",
                   "--quiet", *extra])
    assert rc == 0
    with open(out / "contacts.csv") as fh:
        rows = list(csv.DictReader(fh))
    if not as_labels and rows:
        assert {(r["a"], r["b"]) for r in rows} == {("1", "2")}  # segmentation gave the two spheres
    return len(rows)


def _expected(direction, gap):
    """True: must be found; False: must not be; None: at the resolution limit (not asserted)."""
    if gap >= 1.5:
        return False
    if gap <= 0.0 or (gap <= 0.5 and direction != "100"):
        return True
    return None


@pytest.mark.parametrize("as_labels", [True, False], ids=["labels", "grey"])
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_default_filter_finds_resolved_contacts_only(tmp_path, capsys, direction, as_labels):
    for gap in (-0.5, 0.0, 0.25, 0.5, 1.5, 2.0):
        want = _expected(direction, gap)
        if want is None:
            continue
        for shift in SHIFTS:
            fr = sphere_pair_fractions(10, DIRECTIONS[direction], gap, shift)
            n = _found(tmp_path, fr, as_labels)
            assert n == int(want), f"<{direction}> gap {gap} shift {shift}: {n} contacts, expected {int(want)}"
    capsys.readouterr()


def test_point_contacts_along_111_have_no_faces_but_are_kept(tmp_path, capsys):
    """The case of issue 13: at a 0.5 voxel gap along <111> the spheres share no voxel face (the
    old face-count filter dropped it at 6 and 26); 26-connectivity sees corner/edge links."""
    fr = sphere_pair_fractions(10, DIRECTIONS["111"], 0.5, SHIFTS[0])
    c = contacts.find_contacts(fraction_labels(fr), 5e-6, 26, min_links=0)
    assert len(c) == 1 and c.area_voxels[0] == 0 and c.n_links[0] >= 14
    assert c.area_m2[0] > 0  # the area counts links, not faces
    assert _found(tmp_path, fr, True) == 1
    assert _found(tmp_path, fr, True, ("--connectivity", "6")) == 0  # the bias of ch. 2.3.1
    capsys.readouterr()


@pytest.mark.parametrize("radius", [5, 20, 30])
def test_filter_across_sizes(radius):
    """The cut-off does not move much with the grain size: a 0.5 voxel gap is kept and a 1.5
    voxel gap dropped along <111> (the direction with the longest links) from r = 5 to 30
    (a fixed link count does not: up to 15 links at a 1.5 voxel gap at r = 30)."""
    for gap, want in ((0.5, 1), (1.5, 0)):
        fr = sphere_pair_fractions(radius, DIRECTIONS["111"], gap, SHIFTS[1])
        assert len(contacts.find_contacts(fraction_labels(fr), 5e-6, 26)) == want, (radius, gap)


def test_flat_contact_area_is_unbiased_at_both_connectivities():
    """area_m2 = n_links v^2 / sum_o |o . n|: unbiased for a flat interface of any orientation.

    Two half-spaces fill a 64^3 box; the reference is the area of the plane inside the box
    (sampled on a 0.05 voxel grid). Links that leave the box are lost along the perimeter,
    about (perimeter x mean link reach) / area ~ 2 % at 64 voxels: tolerance 3 %.
    """
    n = 64
    k, j, i = np.meshgrid(*(np.arange(n) + 0.5,) * 3, indexing="ij")
    w = np.arange(-n, n, 0.05) + 0.025
    for normal in ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 2, 3)):
        nv = np.asarray(normal, float) / np.linalg.norm(normal)
        lab = np.where((i - n / 2) * nv[0] + (j - n / 2) * nv[1] + (k - n / 2) * nv[2] < 0, 1, 2)
        a1 = np.cross(nv, [0.3, 0.5, 0.7])
        a1 /= np.linalg.norm(a1)
        a2 = np.cross(nv, a1)
        q = n / 2 + w[:, None, None] * a1 + w[None, :, None] * a2
        true = np.count_nonzero(np.all((q > 0) & (q < n), axis=2)) * 0.05**2
        for conn in (6, 26):
            c = contacts.find_contacts(lab.astype(np.int32), 1.0, conn, min_links=0)
            assert abs(c.area_m2.sum() / true - 1) < 0.03, (normal, conn, c.area_m2.sum(), true)
