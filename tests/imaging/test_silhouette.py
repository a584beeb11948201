"""Visual hull from photographs (imaging.silhouette, theory's exact hulls, ``fem-grains virtualise``)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from fem_grains import theory
from fem_grains.cli import main
from fem_grains.errors import InputError
from fem_grains.imaging import silhouette as sil
from fem_grains.imaging.synthetic_photographs import ellipse_on_image, render_photographs, tilted_rotation

PX = 5e-6


# ---------------------------------------------------------------------------------------------
# exact hulls
# ---------------------------------------------------------------------------------------------
def _clip(poly: np.ndarray, n: np.ndarray, h: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of the convex polygon ``poly`` with ``n . q <= h``."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        da, db = n @ a - h, n @ b - h
        if da <= 0:
            out.append(a)
        if da * db < 0:
            out.append(a + (b - a) * da / (da - db))
    return np.array(out)


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _brute_force_area(Q: np.ndarray, angles: np.ndarray) -> float:
    poly = 100.0 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    Qi = np.linalg.inv(Q)
    for t in angles:
        n = np.array([math.cos(t), -math.sin(t)])
        h = math.sqrt(n @ Qi @ n)
        poly = _clip(_clip(poly, n, h), -n, h)
    return _area(poly)


@pytest.mark.parametrize("seed", range(4))
def test_supporting_polygon_against_brute_force_clipping(seed):
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(2, 2)) + 2 * np.eye(2)
    Q = L @ L.T
    angles = np.sort(rng.uniform(0, np.pi, 2 + seed * 3))
    angles[1:] = np.maximum(angles[1:], angles[0] + 0.3)  # keep the polygon bounded (gaps < 180 deg)
    exact = theory.supporting_polygon_area(Q, angles)
    # both are exact intersections of the same half-planes: they agree to round-off
    assert exact == pytest.approx(_brute_force_area(Q, angles), rel=1e-10)


@pytest.mark.parametrize("n, ratio", [(2, 0.785), (4, 0.948), (25, 0.9987)])
def test_sphere_ratio_closed_form(n, ratio):
    assert theory.visual_hull_sphere_ratio(n) == pytest.approx(ratio, abs=5e-4)  # the values
    angles = np.arange(n) * np.pi / n
    v = theory.visual_hull_ellipsoid_volume(np.eye(3), angles)
    assert 4 / 3 * np.pi / v == pytest.approx(float(theory.visual_hull_sphere_ratio(n)), rel=1e-12)


def test_ellipsoid_hull_by_projections_on_a_grid():
    """The slice argument against hull membership tested view by view on a point grid."""
    A = theory.ellipsoid_matrix([1.0, 0.6, 0.45], tilted_rotation(35, 25))
    angles = np.arange(5) * np.pi / 5
    m = 120
    ext = np.sqrt(np.diag(np.linalg.inv(A))) * 1.3
    axes = [np.linspace(-e, e, m, endpoint=False) + e / m for e in ext]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    inside = np.ones(x.shape, bool)
    for t in angles:
        M, qc = ellipse_on_image(A, (0, 0, 0), t)
        u = x * math.cos(t) - y * math.sin(t)
        du, dz = u - qc[0], z - qc[1]
        inside &= M[0, 0] * du**2 + 2 * M[0, 1] * du * dz + M[1, 1] * dz**2 <= 1
    v_grid = inside.sum() * np.prod(2 * ext / m)
    # a 120^3 point grid counts a smooth solid to ~0.1 %
    assert v_grid == pytest.approx(theory.visual_hull_ellipsoid_volume(A, angles), rel=3e-3)


# ---------------------------------------------------------------------------------------------
# carving
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 5, 12])
def test_carved_sphere_matches_exact_hull(n):
    d = 60 * PX
    angles = np.arange(n) * np.pi / n
    ims = render_photographs(theory.ellipsoid_matrix([d / 2] * 3), angles, PX, (81, 81), seed=n)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = sil.reconstruct(ims, PX, angles, counts=(), properties=False)
    assert bool(caught) == (n == 2)  # 2 photographs: always "too few"
    # 60 pixels across, the edge found to ~0.1 pixel: 2 x 0.1 / 30 ~ 0.7 % of a slice's area
    assert rec.volume == pytest.approx(float(theory.visual_hull_sphere_volume(d, n)), rel=0.01)
    assert rec.bright


def _centroid_px(hull):
    k, j, i = np.nonzero(hull.voxels)
    return hull.origin + 0.5 + np.array([i.mean(), j.mean(), k.mean()])


def test_carving_turns_the_right_way():
    """An off-axis ellipsoid turned counter-clockwise (seen from above) is found where it was put;
    with the angles' sign flipped the hull is its mirror image (y -> -y, same volume)."""
    A = theory.ellipsoid_matrix([20 * PX, 14 * PX, 12 * PX], tilted_rotation(30, 40))
    angles = np.arange(9) * np.pi / 9
    ims = render_photographs(A, angles, PX, (80, 100), centre=(8 * PX, 5 * PX, None), seed=1)
    good = sil.reconstruct(ims, PX, angles, counts=(), properties=False)
    bad = sil.reconstruct(ims, PX, -angles, counts=(), properties=False)
    exact = theory.visual_hull_ellipsoid_volume(A, angles)
    assert good.volume == pytest.approx(exact, rel=0.03)  # 40 pixels across
    # the hull of a centred-symmetric solid is centred on it: to a fraction of a pixel
    assert _centroid_px(good.hull)[:2] == pytest.approx([8.0, 5.0], abs=0.3)
    assert _centroid_px(bad.hull)[:2] == pytest.approx([8.0, -5.0], abs=0.3)
    assert _centroid_px(good.hull)[2] == pytest.approx(40.0, abs=0.3)  # mid-height of 80 rows


def test_convergence_warning_with_few_photographs():
    A = theory.ellipsoid_matrix([30 * PX, 20 * PX, 16 * PX], tilted_rotation(30, 20))
    angles = np.arange(4) * np.pi / 4
    ims = render_photographs(A, angles, PX, (81, 81))
    with pytest.warns(UserWarning, match="too few photographs"):
        rec = sil.reconstruct(ims, PX, angles, properties=False)
    assert rec.counts == [2, 3, 4] and rec.warnings
    # 25 photographs: no warning (the hull changes by about 0.1 % from 24 to 25)
    angles = np.arange(25) * np.pi / 25
    rec = sil.reconstruct(render_photographs(A, angles, PX, (81, 81)), PX, angles, properties=False)
    assert not rec.warnings and abs(rec.volumes[-1] / rec.volumes[-2] - 1) < 0.01


def test_view_angles():
    assert np.rad2deg(sil.view_angles(25))[1] == pytest.approx(7.2)
    assert np.rad2deg(sil.view_angles(25, 7.2))[-1] == pytest.approx(172.8)
    sil.view_angles(10, 36.0)  # a full turn
    sil.view_angles(10, -18.0)  # clockwise
    with pytest.raises(InputError, match="does not match"):
        sil.view_angles(25, 5.0)
    with pytest.raises(InputError, match="3 angles for 4"):
        sil.view_angles(4, angles_deg=[0, 10, 20])
    with pytest.raises(InputError, match="gap"):
        sil.view_angles(3, angles_deg=[0, 10, 20])
    with pytest.raises(InputError, match="at least 2"):
        sil.view_angles(1)


# ---------------------------------------------------------------------------------------------
# photographs written by another program, and the command line
# ---------------------------------------------------------------------------------------------
def _disk_photo(h, w, col, row, radius, background, grain, ss=6, rng=None, noise=3.0):
    """A photograph of a sphere drawn independently of fem-grains: a disc with partial pixels."""
    r = (np.arange(h * ss) + 0.5) / ss - 0.5
    c = (np.arange(w * ss) + 0.5) / ss - 0.5
    inside = ((r[:, None] - row) ** 2 + (c[None] - col) ** 2 <= radius**2).astype(float)
    cover = inside.reshape(h, ss, w, ss).mean(axis=(1, 3))
    img = background + (grain - background) * cover
    if rng is not None:
        img = img + noise * rng.standard_normal(img.shape)
    return img


def _sphere_set(n, diameter_px=60, offset=(9.0, -6.0), size=(90, 110), dark=True, seed=0):
    """Photographs of an off-axis sphere (centre (x0, y0) pixels from the axis), turned by
    i x 180/n degrees counter-clockwise seen from above; the axis is the centre column."""
    rng = np.random.default_rng(seed)
    h, w = size
    axis = (w - 1) / 2
    out = []
    for i in range(n):
        t = i * np.pi / n
        u = offset[0] * math.cos(t) - offset[1] * math.sin(t)
        bg, gr = (210.0, 50.0) if dark else (30.0, 220.0)
        out.append(_disk_photo(h, w, axis + u, h / 2, diameter_px / 2, bg, gr, rng=rng))
    return out


def test_tiff_photographs_of_a_dark_grain_through_the_cli(tmp_path, capsys):
    import tifffile

    n, d = 12, 60
    photos = tmp_path / "photos"
    photos.mkdir()
    for i, im in enumerate(_sphere_set(n, d, dark=True)):
        tifffile.imwrite(photos / f"IMG_{i:04d}.tif", np.clip(np.round(im * 257), 0, 65535).astype(np.uint16))
    out = tmp_path / "out"
    assert main(["virtualise", str(photos), "--pixel-size", "5um", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("volume_hull", "volume_mesh", "n_photographs", "step_deg", "pixel_size", "diameter_equivalent",
                "sphericity", "principal_lengths"):
        assert key in s
    exact = float(theory.visual_hull_sphere_volume(d * PX, n))
    assert s["volume_hull"] == pytest.approx(exact, rel=0.02)  # the acceptance for foreign photographs
    assert s["grain_side"] == "darker" and s["n_photographs"] == n and s["step_deg"] == pytest.approx(15.0)
    # the mesh is the hull's, to the volume-matched meshing's accuracy (ch. 3.2.2: about 1 %)
    assert s["volume_mesh"] == pytest.approx(s["volume_hull"], rel=0.03)
    assert 0.9 < s["sphericity"] < 1.02  # a 24-gon prism-like hull of a sphere, marching-cubes area
    for f in ("hull.tif", "grain.msh", "grain.xdmf", "virtualise.png"):
        assert (out / f).is_file(), f


def test_jpeg_colour_photographs_with_a_pedestal(tmp_path, capsys):
    from PIL import Image

    n, d = 10, 60
    photos = tmp_path / "photos"
    photos.mkdir()
    for i, im in enumerate(_sphere_set(n, d, offset=(0.0, 0.0), dark=False, seed=3)):
        im = im.copy()
        im[45 + d // 2 - 2:, 52:58] = 150.0  # the pedestal under the grain, down to the image border
        rgb = np.repeat(np.clip(np.round(im), 0, 255).astype(np.uint8)[..., None], 3, axis=2)
        Image.fromarray(rgb).save(photos / f"view{i:02d}.jpg", quality=95)
    out = tmp_path / "out"
    assert main(["virtualise", str(photos), "--pixel-size", "5um", "--out", str(out), "--quiet", "--no-mesh"]) == 2
    assert "touches the image border (bottom)" in capsys.readouterr().err
    row = 45 + d // 2 - 2
    assert main(["virtualise", str(photos), "--pixel-size", "5um", "--out", str(out), "--quiet", "--no-mesh",
                 "--pedestal-row", str(row)]) == 0
    s = json.loads((out / "summary.json").read_text())
    # the cut at the pedestal row removes the sphere's cap below it: compare with the exact hull
    # of the sphere above that row (each slice the same 2N-gon, scaled)
    r = d / 2
    zc = row - 0.5 - 45.0  # the cut (top edge of the pedestal row) below the centre, pixels
    cap = np.pi * (r - zc) ** 2 * (3 * r - (r - zc)) / 3  # pixels^3
    exact = (np.pi * d**3 / 6 - cap) * PX**3 / float(theory.visual_hull_sphere_ratio(n))
    assert s["volume_hull"] == pytest.approx(exact, rel=0.02)
    assert s["grain_side"] == "brighter"


def _write_pngs(folder, images):
    import imageio.v3 as iio

    folder.mkdir(parents=True, exist_ok=True)
    for i, im in enumerate(images):
        iio.imwrite(folder / f"p{i:02d}.png", np.clip(np.round(im), 0, 255).astype(np.uint8))


def _bad(kind, folder):
    """A photograph folder with one problem; returns the extra options and the expected message."""
    good = _sphere_set(6, 40, size=(64, 64), dark=False)
    if kind == "sizes":
        _write_pngs(folder, good + [np.zeros((50, 64))])
        return [], "p06.png: size 64 x 50"
    if kind == "empty":
        good[2] = np.full((64, 64), 30.0)
        _write_pngs(folder, good)
        return [], "p02.png: uniform"
    if kind == "full":
        good[3] = _disk_photo(64, 64, 31.5, 31.5, 42, 30.0, 220.0)  # only the corners are background
        _write_pngs(folder, good)
        return [], "p03.png: full silhouette"
    if kind == "border":
        good[4] = _disk_photo(64, 64, 8, 32, 20, 30.0, 220.0)
        _write_pngs(folder, good)
        return [], "p04.png: the silhouette touches the image border (left)"
    if kind == "one":
        _write_pngs(folder, good[:1])
        return [], "at least 2"
    if kind == "step":
        _write_pngs(folder, good)
        return ["--step-deg", "20"], "does not match the count"
    if kind == "pixel0":
        _write_pngs(folder, good)
        return ["--pixel-size", "0"], "pixel-size"
    if kind == "pixelneg":
        _write_pngs(folder, good)
        return ["--pixel-size=-5um"], "pixel-size"
    if kind == "corrupt":
        _write_pngs(folder, good)
        (folder / "p01.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really a png")
        return [], "p01.png: cannot be read"
    if kind == "angles":
        _write_pngs(folder, good)
        (folder.parent / "angles.txt").write_text("0 30 60\n")
        return ["--angles", str(folder.parent / "angles.txt")], "3 angles for 6 photographs"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["sizes", "empty", "full", "border", "one", "step", "pixel0", "pixelneg",
                                  "corrupt", "angles"])
def test_bad_input_exits_2_with_one_line(kind, tmp_path, capsys):
    folder = tmp_path / "photos"
    extra, expected = _bad(kind, folder)
    args = ["virtualise", str(folder), "--pixel-size", "5um", "--out", str(tmp_path / "out"), "--quiet", "--no-mesh"]
    if any(e.startswith("--pixel-size") for e in extra):
        i = args.index("--pixel-size")
        del args[i:i + 2]
    assert main(args + extra) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_angles_file_and_n_max(tmp_path):
    n = 12
    folder = tmp_path / "photos"
    _write_pngs(folder, _sphere_set(n, 40, size=(64, 80), dark=False))
    (tmp_path / "angles.txt").write_text("# turn of each photograph, degrees\n" + "\n".join(str(15 * i) for i in range(n)))
    out = tmp_path / "out"
    assert main(["virtualise", str(folder), "--pixel-size", "5um", "--out", str(out), "--quiet", "--no-mesh",
                 "--angles", str(tmp_path / "angles.txt"), "--n-max", "6"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["n_photographs"] == 6 and s["angles_deg"] == pytest.approx([0, 30, 60, 90, 120, 150])
    assert s["step_deg"] is None and s["volume_mesh"] is None
    # 40 pixels across: within 2 % of the exact hull of the 6 views kept
    assert s["volume_hull"] == pytest.approx(float(theory.visual_hull_sphere_volume(40 * PX, 6)), rel=0.02)


def test_wrong_axis_column_is_warned_about(tmp_path, capsys):
    folder = tmp_path / "photos"
    _write_pngs(folder, _sphere_set(8, 40, size=(64, 80), dark=False))
    out = tmp_path / "out"
    assert main(["virtualise", str(folder), "--pixel-size", "5um", "--out", str(out), "--quiet", "--no-mesh"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert min(s["silhouette_coverage"]) > sil.MIN_COVERAGE and not s["warnings"]
    capsys.readouterr()
    # the axis 12 pixels off: the off-axis sphere's silhouettes no longer agree
    assert main(["virtualise", str(folder), "--pixel-size", "5um", "--out", str(out), "--quiet", "--no-mesh",
                 "--axis-column", "27.5"]) == 0
    assert "check the rotation axis" in capsys.readouterr().err
