"""Validation case ``rough_contact`` (issue 16 item 3): a coarse smooth cap against Hertz and
the BEM, a coarse rough cap against the BEM, and the bad-input errors."""

import json
import warnings

import numpy as np
import pytest

from fem_grains import cli
from fem_grains.errors import InputError
from fem_grains.imaging.surface import self_affine_surface, write_height_map
from fem_grains.validation.rough_contact import RoughContactParams, run_rough_contact

#: A cap small enough for a test: 60 um window of 4 um elements, 1 and 2 N (a = 18-23 um).
COARSE = dict(forces="1,2", window=60e-6, h_patch=4e-6, h_far=30e-6, depth=100e-6, fine_depth=8e-6)


def _run(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 4 um elements are "coarse" for 1 N on purpose
        return run_rough_contact(RoughContactParams(**(COARSE | kw)), progress=False)


def test_smooth_cap_matches_hertz_coarsely():
    rec = _run()
    s = rec["series"]
    # 4.6-5.8 elements across a: the area is within ~6 % (3 um elements: 2.3 %, 2 um: see the notes);
    # the error has a sign (the finite clamped cap is stiffer than the half-space) and so can fail
    err = np.asarray(s["contact_area"]) / np.asarray(s["contact_area_hertz"]) - 1
    assert np.all(np.abs(err) < 0.08), err
    # the approach lacks the compliance below the clamped base (~F / (pi E* depth)): 10-20 % short of Hertz
    ratio = np.asarray(s["approach"]) / np.asarray(s["approach_hertz"])
    assert np.all((ratio > 0.75) & (ratio < 1.0)), ratio
    assert rec["scalars"]["rms_slope"] is None
    assert set(s) >= {"force", "contact_area", "approach", "max_pressure"}


def test_rough_cap_against_bem(tmp_path):
    hm = self_affine_surface(24, 4e-6, 0.8, 0.4e-6, rolloff_wavelength=60e-6, short_wavelength=24e-6, seed=2)
    f = write_height_map(hm, tmp_path / "map.npy")
    rec = _run(height_map=str(f))
    s, sc = rec["series"], rec["scalars"]
    assert sc["rms_slope"] > 0 and sc["rms_height"] > 0
    err = np.asarray(s["contact_area"]) / np.asarray(s["contact_area_bem"]) - 1
    assert np.all(np.abs(err) < 0.15), err  # the 15 % (here at 4 um elements)
    # roughness lowers the area below Hertz at light load
    assert s["contact_area"][0] < s["contact_area_hertz"][0]
    assert sc["pr_as_printed_argument"] > 100 * sc["pr_corrected_argument"]


def test_bad_inputs(tmp_path):
    h = np.zeros((32, 32))
    h[3, 3] = np.nan
    np.save(tmp_path / "nan.npy", h)
    with pytest.raises(InputError, match="NaN"):
        _run(height_map=str(tmp_path / "nan.npy"), spacing=4e-6)
    np.save(tmp_path / "small.npy", np.zeros((10, 10)))
    with pytest.raises(InputError, match="larger than the height map"):
        _run(height_map=str(tmp_path / "small.npy"), spacing=4e-6)
    write_height_map(self_affine_surface(32, 4e-6, 0.8, 0.1e-6), tmp_path / "m.npy")
    with pytest.raises(InputError, match="mismatched spacing"):
        _run(height_map=str(tmp_path / "m.npy"), spacing=3e-6)
    with pytest.raises(InputError, match="larger than the cap"):
        _run(depth=1e-6)
    with pytest.raises(InputError, match="forces"):
        _run(forces="1,x")
    with pytest.raises(InputError, match="mu"):  # --history shears: it needs friction
        run_rough_contact(RoughContactParams(**(COARSE | {"mu": 0.0})), history=True)
    with pytest.raises(InputError, match="mu"):
        run_rough_contact(RoughContactParams(**(COARSE | {"mu": 0.0})), tangential=True)
    with pytest.warns(UserWarning, match="coarse"):
        with pytest.raises(InputError, match="edge"):  # 30 N needs a > 30 um: beyond the window
            run_rough_contact(RoughContactParams(**(COARSE | {"forces": "1,30"})), progress=False)


def test_cli_record(tmp_path):
    js = tmp_path / "r.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cli.main(["validate", "rough_contact", "--forces", "1.5", "--window", "60um", "--h-patch", "4um",
                         "--h-far", "30um", "--depth", "100um", "--fine-depth", "8um", "--json", str(js),
                         "--quiet", "--no-bem"]) == 0
    rec = json.loads(js.read_text())
    assert rec["series"]["force"] == [1.5]
    assert rec["series"]["contact_area_bem"] == [None]
    assert js.with_suffix(".png").is_file()
    # --yield-stress implies --history, which refuses a frictionless platen before any meshing
    assert cli.main(["validate", "rough_contact", "--yield-stress", "10MPa", "--mu", "0", "--json", str(js)]) == 2


def test_tangential_smooth_cap():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = run_rough_contact(RoughContactParams(**(COARSE | {"forces": "2"})), progress=False, bem=False,
                                tangential=True)
    (c,) = rec["series"]["tangential"]
    d, q = np.asarray(c["displacement"]), np.asarray(c["force"])
    assert np.all(np.diff(d) > 0)  # monotonic loading, softening toward sliding
    assert np.all(np.diff(q) / np.diff(d) <= (q[1] / d[1]) * (1 + 1e-6))
    assert q[-1] == pytest.approx(0.98 * 0.2 * 2.0, rel=1e-9)
    # Eq. 4-3 with the Hertz approach; the clamped base (no compliance below it) stiffens the
    # curve and so raises the fitted mu by ~10 % (measured 0.221 at 1-2 N)
    assert 0.19 < c["effective_mu"] < 0.24
    assert rec["scalars"]["effective_mu"] == [c["effective_mu"]]
