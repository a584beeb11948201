"""Height maps (issue 16 item 1): synthesis, form removal, rms height and slope, PSD, Hurst
exponent, the readers and their errors, and the ``surface`` command line."""

import json
import math

import numpy as np
import pytest
import tifffile

from fem_grains import cli
from fem_grains.errors import InputError
from fem_grains.imaging import surface as s

DX = 0.5e-6


def _sine(n=128, waves=8, amp=1e-6):
    x, _ = s.grid_coordinates((n, n), DX)
    k = 2 * np.pi * waves / (n * DX)  # periodic over the map
    return amp * np.sin(k * x)[:, None] * np.ones(n)[None, :], k, amp


def test_synthetic_surface_has_its_rms_and_hurst():
    for hurst in (0.3, 0.8):
        hm = s.self_affine_surface(256, DX, hurst, 0.77e-6, rolloff_wavelength=40e-6, short_wavelength=2e-6, seed=3)
        assert s.rms_height(hm.heights) == pytest.approx(0.77e-6, rel=1e-12)  # imposed exactly
        spec = s.power_spectrum(hm.heights, DX, window=False)
        fit = s.hurst_exponent(spec, 1.5 * 2 * np.pi / 40e-6, 0.8 * 2 * np.pi / 2e-6)
        # one 256^2 realisation: the binned log-log fit scatters by ~0.02 (seeds 1-5)
        assert fit["hurst"] == pytest.approx(hurst, abs=0.06)
    # no power above the short-wavelength cut-off
    qx = 2 * np.pi * np.fft.fftfreq(256, DX)
    c = np.abs(np.fft.fft2(hm.heights)) ** 2
    q = np.hypot(qx[:, None], qx[None, :])
    assert c[q > 1.01 * 2 * np.pi / 2e-6].max() < 1e-20 * c.max()


def test_seed_reproduces_and_differs():
    a = s.self_affine_surface(64, DX, 0.8, 1e-6, seed=1).heights
    assert np.array_equal(a, s.self_affine_surface(64, DX, 0.8, 1e-6, seed=1).heights)
    assert not np.allclose(a, s.self_affine_surface(64, DX, 0.8, 1e-6, seed=2).heights)


def test_psd_parseval_and_slopes_of_a_sine():
    h, k, amp = _sine()
    spec_c = s._psd_2d(h, DX, window=False)[2]
    area = h.size * DX * DX
    assert np.sum(spec_c) / area == pytest.approx(np.mean(h**2), rel=1e-10)  # <h^2> = sum C / A
    assert s.rms_height(h) == pytest.approx(amp / math.sqrt(2), rel=1e-10)
    # spectral slope is exact for a periodic sine; central differences give k sin(k dx)/(k dx)
    assert s.rms_slope(h, DX, "spectral") == pytest.approx(amp * k / math.sqrt(2), rel=1e-10)
    fd = s.rms_slope(h, DX, "fd")
    assert fd == pytest.approx(amp * k / math.sqrt(2) * math.sin(k * DX) / (k * DX), rel=2e-2)  # edges one-sided


def test_form_removal_plane_and_sphere():
    base = s.self_affine_surface(64, DX, 0.8, 0.2e-6, seed=4).heights
    x, y = s.grid_coordinates(base.shape, DX)
    X, Y = np.meshgrid(x, y, indexing="ij")
    tilt = 3e-6 + 0.02 * X - 0.01 * Y
    r_plain, _ = s.remove_form(base, DX, "plane")
    r_tilt, info = s.remove_form(base + tilt, DX, "plane")
    np.testing.assert_allclose(r_tilt, r_plain, atol=1e-12 * 3e-6 / 1e-6 * 1e-6)
    R = 0.6e-3
    small = 0.01 * base  # 2 nm rms against a 0.2 um sag at the map's edge
    r_sph, info = s.remove_form(small - (X**2 + Y**2) / (2 * R) + tilt, DX, "sphere")
    assert info["sphere_radius"] == pytest.approx(R, rel=0.05)  # the rough base perturbs the fit by ~1 %
    assert s.rms_height(r_sph) < 1.1 * s.rms_height(small)
    r_none, _ = s.remove_form(base + tilt, DX, "none")
    assert abs(r_none.mean()) < 1e-18
    with pytest.raises(InputError, match="form"):
        s.remove_form(base, DX, "cone")


@pytest.mark.parametrize("suffix", [".npy", ".npz", ".csv", ".txt", ".tif"])
def test_readers_roundtrip_spacing(tmp_path, suffix):
    hm = s.self_affine_surface(16, DX, 0.8, 1e-6, seed=5)
    f = tmp_path / f"map{suffix}"
    if suffix in (".csv", ".txt"):
        sep = "," if suffix == ".csv" else " "
        f.write_text(f"# spacing = {DX!r}\n" + "\n".join(sep.join(f"{v:.17g}" for v in row) for row in hm.heights))
    else:
        s.write_height_map(hm, f)
    back = s.read_height_map(f)
    assert back.spacing == pytest.approx(DX, rel=1e-12)
    np.testing.assert_allclose(back.heights, hm.heights, rtol=1e-12)
    assert s.read_height_map(f, spacing=DX).spacing == DX
    with pytest.raises(InputError, match="mismatched spacing"):
        s.read_height_map(f, spacing=1.3 * DX)


def test_reader_errors(tmp_path):
    h = np.zeros((16, 16))
    h[3, 4] = np.nan
    np.save(tmp_path / "nan.npy", h)
    with pytest.raises(InputError, match=r"NaN.*\[3, 4\]"):
        s.read_height_map(tmp_path / "nan.npy", DX)
    np.save(tmp_path / "cube.npy", np.zeros((16, 16, 2)))
    with pytest.raises(InputError, match="2-D"):
        s.read_height_map(tmp_path / "cube.npy", DX)
    np.save(tmp_path / "nospacing.npy", np.zeros((16, 16)))
    with pytest.raises(InputError, match="spacing is unknown"):
        s.read_height_map(tmp_path / "nospacing.npy")
    tifffile.imwrite(tmp_path / "tiny.tif", np.zeros((4, 16)))
    with pytest.raises(InputError, match="at least"):
        s.read_height_map(tmp_path / "tiny.tif", DX)


def test_cli_synth_then_analyze(tmp_path, capsys):
    out = tmp_path / "r.npy"
    assert cli.main(["surface", "synth", "--n", "96", "--spacing", "0.5um", "--hurst", "0.7", "--rms-height",
                     "0.77um", "--rolloff-wavelength", "20um", "--short-wavelength", "2um", "--seed", "2",
                     "--out", str(out)]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["spacing"] == pytest.approx(DX)
    js = tmp_path / "stats.json"
    assert cli.main(["surface", "analyze", str(out), "--form", "none", "--json", str(js),
                     "--fit-range", "15um,2.5um"]) == 0
    rec = json.loads(js.read_text())
    assert rec["rms_height"] == pytest.approx(0.77e-6, rel=1e-9)  # "none" removes the (zero) mean only
    assert 0.4 < rec["hurst"]["hurst"] < 1.0
    assert js.with_suffix(".png").is_file()
    assert cli.main(["surface", "analyze", str(out), "--spacing", "1um"]) == 2
    assert "mismatched spacing" in capsys.readouterr().err
