"""IO round trips, the CLI through fem_grains.cli.main, networks and fabric on known cases."""

import csv
import json

import numpy as np
import pytest

from fem_grains.cli import main
from fem_grains.errors import InputError
from fem_grains.imaging import contacts, fabric, io, network, synthetic


def test_io_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.integers(0, 70000, (4, 5, 6)).astype(np.int32)
    for name in ("l.tif", "l.h5"):
        io.write_labels(tmp_path / name, a, 5e-6)
        v = io.read_volume(tmp_path / name)
        assert v.voxel_size == 5e-6 and np.array_equal(v.data, a)
    np.save(tmp_path / "a.npy", a)
    assert np.array_equal(io.read_volume(tmp_path / "a.npy", 1e-6).data, a)
    a.astype(">u2").tofile(tmp_path / "a.raw")
    v = io.read_volume(tmp_path / "a.raw", 1e-6, shape=(4, 5, 6), dtype="uint16", byte_order="big")
    assert np.array_equal(v.data, a.astype(np.uint16))
    with pytest.raises(InputError, match="bytes"):
        io.read_volume(tmp_path / "a.raw", 1e-6, shape=(4, 5, 7), dtype="uint16")
    import tifffile

    d = tmp_path / "slices"
    d.mkdir()
    for k in range(4):  # names that sort wrongly as text: 10 before 2
        tifffile.imwrite(d / f"s{[0, 1, 2, 10][k]}.tif", a[k].astype(np.uint16))
    assert np.array_equal(io.read_volume(d, 1e-6).data, a.astype(np.uint16))
    with pytest.raises(InputError, match="3D"):
        np.save(tmp_path / "b.npy", np.zeros((3, 3)))
        io.read_volume(tmp_path / "b.npy", 1e-6)


def test_cli_analyze(tmp_path):
    s = synthetic.sphere_packing((90, 90, 90), diameter_vox=30, seed=5)
    np.save(tmp_path / "img.npy", s.image)
    out = tmp_path / "out"
    rc = main(["image", "analyze", str(tmp_path / "img.npy"), "--voxel-size", "5um", "--out", str(out),
               "--quiet"])
    assert rc == 0
    summ = json.loads((out / "summary.json").read_text())
    for k in ("n_grains", "n_contacts", "fabric_normals", "fabric_branch", "table_2_4"):
        assert k in summ
    for k in ("tensor", "eigenvalues", "anisotropy", "beta_deg"):
        assert k in summ["fabric_normals"]
    assert set(summ["table_2_4"]) >= {"contact_network", "truss_network", "force_chains"}
    assert summ["n_grains"] == s.n_grains  # 30-voxel spheres: every grain found
    with open(out / "grains.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summ["n_grains"]
    assert {"label", "volume_m3", "cx", "cy", "cz", "sphericity", "ei", "touches_border"} <= set(rows[0])
    with open(out / "contacts.csv") as f:
        crow = list(csv.DictReader(f))
    assert len(crow) == summ["n_contacts"]
    need = {"a", "b", "region", "area_voxels", "area_m2", "nx", "ny", "nz", "bx", "by", "bz", "alpha_deg"}
    assert need <= set(crow[0])
    assert all(int(r["a"]) < int(r["b"]) for r in crow)
    assert (out / "labels.tif").exists() and (out / "rose_normals_area.png").exists()
    # --labelled skips segmentation and reproduces the true contacts
    io.write_labels(tmp_path / "lab.tif", s.labels, s.voxel_size)
    out2 = tmp_path / "out2"
    assert main(["image", "analyze", str(tmp_path / "lab.tif"), "--labelled", "--connectivity", "6",
                 "--out", str(out2), "--quiet", "--no-plots"]) == 0
    assert json.loads((out2 / "summary.json").read_text())["n_grains"] == s.n_grains
    # bad input: one-line error, exit status 2
    assert main(["image", "analyze", str(tmp_path / "img.npy"), "--voxel-size", "0um", "--out",
                 str(tmp_path / "o3"), "--quiet"]) == 2
    np.save(tmp_path / "flat.npy", np.ones((10, 10, 10), np.float32))
    assert main(["image", "analyze", str(tmp_path / "flat.npy"), "--voxel-size", "5um", "--out",
                 str(tmp_path / "o4"), "--quiet"]) == 2


def test_fabric_tensor_known_cases():
    axes = np.eye(3)
    f = fabric.fabric_tensor(np.vstack([axes, -axes]))
    # Eq. 2-1, isotropic: a mean of six outer products of unit axes, 1/3 rounded once or twice
    np.testing.assert_allclose(f.tensor, np.eye(3) / 3, atol=4 * np.finfo(np.float64).eps)
    v = np.array([[0, 0, 1.0]] * 3 + [[1, 0, 0.0]])
    f = fabric.fabric_tensor(v)
    # LAPACK's symmetric eigensolver is backward stable: |error| <= a few n eps ||F|| (n = 3)
    np.testing.assert_allclose(f.eigenvalues, [0.75, 0.25, 0.0], atol=16 * np.finfo(np.float64).eps)
    assert f.anisotropy == pytest.approx(0.75) and f.beta_deg == pytest.approx(90.0)
    c, e, m = fabric.rose_histogram(np.array([[1, 0, 1.0], [-1, 0, -1.0], [0, 0, 1.0]]), bins=4,
                                    scalar=np.array([1.0, 3.0, 5.0]))
    # bins [0, 45), [45, 90), [90, 135), [135, 180): 45 and 225 degrees are one orientation
    # (bin 1), the vertical is 90 degrees (bin 2); shading = mean scalar per bin
    assert list(c) == [0, 2, 1, 0] and m[1] == 2.0 and m[2] == 5.0


def _column_contacts():
    """A vertical column of 4 grains, each braced sideways by a grain touching both of a pair
    (3-cycles), plus one isolated horizontal contact."""
    cen = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3], [1, 0, 0.5], [1, 0, 2.5],
                    [5, 5, 0], [6, 5, 0]], float)
    pairs = [(1, 2), (2, 3), (3, 4), (1, 5), (2, 5), (3, 6), (4, 6), (7, 8)]
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    d = cen[b - 1] - cen[a - 1]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    pt = 0.5 * (cen[a - 1] + cen[b - 1])
    k = len(pairs)
    # 10 faces, area 10 voxel^2 (voxel size 1 m): the vectorial volume draws area_m2 / v^2
    c = contacts.Contacts(a, b, np.zeros(k, int), np.full(k, 10), np.full(k, 10.0), n, pt,
                          np.full(k, 10), n, np.zeros(k), 26, 1.0)
    return c, cen


def test_network_criteria():
    c, cen = _column_contacts()
    net = network.contact_network(c, cen)
    # contact network: all 8 grains; truss: 1-6 (two triangles 1-2-5 and 3-4-6)
    assert net.in_contact.all()
    assert list(np.flatnonzero(net.in_truss) + 1) == [1, 2, 3, 4, 5, 6]
    # contact 2-3 is in no triangle; grain 2 has a vertical truss contact below (1-2) but its
    # contact above (2-3) is not a truss contact: no grain has both -> no force chain
    assert not net.in_chain.any()
    # adding a grain touching 2 and 3 makes 2-3 a truss contact: grains 2 and 3 become load
    # bearing (contact below and above); 1 and 4 end the column (only one side)
    cen2 = np.vstack([cen, [[-1, 0, 1.5]]])
    c2, _ = _column_contacts()
    extra = dict(a=np.array([2, 3]), b=np.array([9, 9]))
    for key in ("a", "b"):
        setattr(c2, key, np.r_[getattr(c2, key), extra[key]])
    d = cen2[c2.b[-2:] - 1] - cen2[c2.a[-2:] - 1]
    nn = d / np.linalg.norm(d, axis=1)[:, None]
    c2.normal = np.vstack([c2.normal, nn])
    c2.branch = np.vstack([c2.branch, nn])
    c2.point = np.vstack([c2.point, 0.5 * (cen2[c2.a[-2:] - 1] + cen2[c2.b[-2:] - 1])])
    for key in ("region", "area_voxels", "area_m2", "n_links", "alpha_deg"):
        setattr(c2, key, np.r_[getattr(c2, key), getattr(c2, key)[:2]])
    net2 = network.contact_network(c2, cen2)
    assert list(np.flatnonzero(net2.in_chain) + 1) == [2, 3]
    row = net2.table_row()
    assert row["contact_network"] == 9 and row["force_chains"] == 2
    assert row["force_chains_pct"] == pytest.approx(200 / 9)


def test_vectorial_volume_and_columns():
    c, cen = _column_contacts()
    cen_v = cen * 10 + 5  # voxel units, voxel size 1
    c.point = c.point * 10 + 5
    sel = np.zeros(len(c), bool)
    sel[:3] = True  # the vertical column 1-2-3-4
    vv = network.vectorial_volume((40, 20, 80), cen_v, c, sel, 1.0)
    # a straight vertical line from z=5 to z=35 at x=5, y=5, intensity = area (10)
    assert vv[5:36, 5, 5].min() == 10 and vv.sum() == 10 * 31
    mip = network.max_intensity_projection(vv, axis=1)
    f, kept = network.filter_projection(mip, sigma_vox=1.0, min_length_vox=20)
    assert kept[20, 5] > 0  # the 31-voxel line survives a 20-voxel minimum length
    f, kept = network.filter_projection(mip, sigma_vox=1.0, min_length_vox=40)
    assert not kept.any()  # but not a 40-voxel one
    # one column through a 20 x 80 section, scaled to 60^2 voxels (3600 / 1600), in the 31 of
    # 40 slices the line crosses; 5 % allows the low-pass filter to lengthen it by a voxel
    assert network.column_density(vv, 60, 1.0) == pytest.approx(3600 / 1600 * 31 / 40, rel=0.05)


def test_force_chains_in_fcc_arrays():
    """FCC with [001] vertical: every normal is 45 or 90 degrees from z, none within 35 degrees,
    so there are 3-cycles but no force chains. FCC with [011] vertical: each grain has a contact
    straight above and below inside 3-cycles, so every grain with all 12 neighbours is load
    bearing (the load-transmission criterion of ch. 2.4.1)."""
    from fem_grains.imaging import analyze

    for vertical, expect in (("001", False), ("110", True)):
        s = synthetic.lattice_packing("fcc", 3, 24, vertical=vertical, noise=0)
        r = analyze.analyze_volume(s.labels, s.voxel_size, None, labelled=True, progress=False)
        net = r["_data"]["network"]
        full = net.coordination == 12
        assert full.sum() >= 8 and net.in_truss[full].all()
        assert net.in_chain[full].all() == expect and net.in_chain.any() == expect
