"""The ``visual_hull`` validation case: CLI, JSON contract, and the 1 % target against the exact hull."""

import json

import numpy as np
import pytest

import fem_grains  # noqa: F401  (MPI before dolfinx)
from fem_grains import theory
from fem_grains.cli import main
from fem_grains.validation.framework import RECORD_KEYS
from fem_grains.validation.visual_hull import VisualHullParams, run_visual_hull


def test_cli_sphere_record_and_target(tmp_path, capsys):
    out = tmp_path / "vh.json"
    assert main(["validate", "visual_hull", "--projections", "2", "4", "25", "--json", str(out), "--quiet"]) == 0
    rec = json.loads(out.read_text())
    assert list(rec)[:6] == list(RECORD_KEYS[:6])
    s = rec["series"]
    assert s["n_projections"] == [2, 4, 25]
    # the exact hull: the thesis's V_R / V_M (0.785, 0.948, 0.9987)
    assert s["ratio_true_to_hull_exact"] == pytest.approx(theory.visual_hull_sphere_ratio([2, 4, 25]).tolist(), rel=1e-12)
    err = np.abs(np.array(s["volume_reconstructed"]) / np.array(s["volume_hull_exact"]) - 1)
    assert rec["max_rel_error"] == pytest.approx(err.max(), rel=1e-12)
    assert rec["max_rel_error"] < 0.01  # the target at ~150 pixels across
    assert rec["params"]["pixels_across"] == pytest.approx(150.0)
    assert out.with_suffix(".png").is_file()
    assert "visual_hull (sphere)" in capsys.readouterr().out


def test_ellipsoid_meets_the_target():
    rec = run_visual_hull(VisualHullParams(shape="ellipsoid", projections=(2, 3, 7, 30)), progress=False)
    assert rec["max_rel_error"] < 0.01
    # the true volume is below every hull, approached from above as N grows
    r = np.array(rec["series"]["ratio_true_to_hull_exact"])
    assert np.all(r < 1) and np.all(np.diff(r) > 0)


def test_bad_options(capsys):
    assert main(["validate", "visual_hull", "--projections", "1", "4", "--quiet"]) == 2
    assert "--projections" in capsys.readouterr().err
    assert main(["validate", "visual_hull", "--pixel-size", "0", "--quiet"]) == 2
    assert main(["validate", "visual_hull", "--pixel-size", "200um", "--quiet"]) == 2
    assert "pixels across" in capsys.readouterr().err
