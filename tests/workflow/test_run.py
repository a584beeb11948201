"""``fem-grains run``: a tiny end-to-end oedometer (synthetic image -> segmentation -> meshes ->
explicit run -> every output), restart (--max-steps then --resume gives the uninterrupted run
bitwise), the output-folder guard, a changed scene on --resume, and the CLI exit codes."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import fem_grains  # noqa: F401  (MPI before dolfinx)
import h5py
import numpy as np
import pytest

from fem_grains.cli import main

TINY = """
type = "grains"
title = "tiny oedometer"
[input]
synthetic = {{n_grains = 4, diameter_vox = 12, voxel_size = "20um", seed = 3, solid_fraction = 0.64}}
[meshing]
size = "6vox"
size_min = "3vox"
jobs = 1
[materials.default]
model = "j2"
E = "100GPa"
nu = 0.15
rho = 2650
hardening = {{eps_p = [0, 0.05], sigma_y = ["10MPa", "110MPa"]}}
[contact]
mu = 0.23
[walls]
friction = {{top_platen = 0.1}}
[loading]
vertical_strain = 0.03
transit_times = 15
[numerics]
damping_per_load_time = 2.0
n_records = 40
[output]
probe_grains = [1]
field_times = [0, 0.5, 1]
{extra}
"""

SUMMARY_KEYS = ("n_grains", "n_cells", "steps", "wall_s", "final_vertical_strain", "energy_balance_residual",
                "max_kinetic_to_internal", "n_active_contacts", "top_platen_force", "vertical_stress")
GRAIN_COLUMNS = ("label", "n_active_contacts", "von_mises_mean", "von_mises_max", "translation_x", "translation_y",
                 "translation_z", "rotation_angle_deg", "inertia_eig1", "inertia_eig2", "inertia_eig3")


def _scene(path: Path, extra: str = "") -> Path:
    path.write_text(TINY.format(extra=extra))
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One complete run of the tiny scene through the command line."""
    d = tmp_path_factory.mktemp("tiny")
    scene = _scene(d / "tiny.toml")
    out = d / "out"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    return scene, out, json.loads((out / "summary.json").read_text())


def test_every_output_is_written(tiny):
    _, out, summary = tiny
    for name in ("history.h5", "history.csv", "grains.csv", "fields.xdmf", "summary.json", "stress_strain.png",
                 "force_displacement.png", "energy.png", "energy_ledger.png", "dissipation.png", "probes.png",
                 "scene.json", "scene.toml", "labels.tif", "mesh/grains.msh", "mesh/quality.json"):
        assert (out / name).is_file(), name
    for k in SUMMARY_KEYS:
        assert summary[k] is not None, k
    rows = list(csv.DictReader(open(out / "grains.csv")))
    assert len(rows) == summary["n_grains"] >= 2
    assert set(GRAIN_COLUMNS) <= set(rows[0])


def test_run_follows_the_loading_path_and_closes_the_energy_balance(tiny):
    _, out, s = tiny
    # displacement control: the platen reaches the prescribed strain exactly (to round-off)
    assert s["final_vertical_strain"] == pytest.approx(0.03, rel=1e-9)
    # Eq. 3-6 closes to the trapezoidal error of the work integrals: far below 1 % of the work
    assert abs(s["energy_balance_residual"]) < 1e-2
    with h5py.File(out / "history.h5") as h:
        stress, force = h["vertical_stress"][()], h["top_platen_force"][()]
        for name in ("bottom_force", "x_min_force", "top_platen_tforce_x", "grain1_von_mises", "plastic", "friction"):
            assert name in h, name
    # vertical stress is the platen force over the sample's cross-section, at every record
    assert np.allclose(stress * s["sample_area_m2"], force, rtol=1e-12, atol=0)
    assert s["steps"] > 0 and s["n_cells"] > 100


def test_previous_run_is_not_overwritten(tiny, capsys):
    scene, out, _ = tiny
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 2
    assert "holds a previous run" in capsys.readouterr().err


@pytest.fixture(scope="module")
def mesh_scene(tiny, tmp_path_factory):
    """The tiny sample's meshes as input (no meshing), for the restart tests."""
    d = tmp_path_factory.mktemp("restart")
    mesh = tiny[1] / "mesh" / "grains.msh"
    text = TINY.format(extra="").replace(
        'synthetic = {n_grains = 4, diameter_vox = 12, voxel_size = "20um", seed = 3, solid_fraction = 0.64}',
        f'mesh = "{mesh}"')
    (d / "mesh.toml").write_text(text)
    return d / "mesh.toml", d


def test_max_steps_then_resume_equals_one_run(mesh_scene):
    scene, d = mesh_scene
    assert main(["run", str(scene), "--out", str(d / "full"), "--quiet"]) == 0
    full = json.loads((d / "full" / "summary.json").read_text())
    part = d / "part"
    assert main(["run", str(scene), "--out", str(part), "--quiet", "--max-steps", str(full["steps"] // 3)]) == 0
    assert (part / "checkpoint.h5").is_file() and not (part / "summary.json").exists()
    assert main(["run", str(scene), "--out", str(part), "--quiet", "--resume"]) == 0
    res = json.loads((part / "summary.json").read_text())
    # same rank count: the continuation is bitwise the uninterrupted run (interface of the solver)
    for k in SUMMARY_KEYS:
        if k != "wall_s":
            assert res[k] == full[k], k
    with h5py.File(d / "full" / "history.h5") as a, h5py.File(part / "history.h5") as b:
        assert set(a) == set(b)
        for k in a:
            assert np.array_equal(a[k][()], b[k][()]), k


def test_resume_refuses_a_changed_scene(mesh_scene, capsys):
    scene, d = mesh_scene
    part = d / "changed"
    assert main(["run", str(scene), "--out", str(part), "--quiet", "--max-steps", "20"]) == 0
    code = main(["run", str(scene), "--out", str(part), "--quiet", "--resume", "--set", "contact.mu=0.3"])
    assert code == 2
    assert "belongs to another scene" in capsys.readouterr().err


def test_exit_codes(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.format(extra="").replace("vertical_strain", "vertical_strian"))
    assert main(["run", str(bad), "--out", str(tmp_path / "o"), "--check"]) == 2
    assert "did you mean 'vertical_strain'" in capsys.readouterr().err
    from fem_grains.errors import InstabilityError, RunInterrupted
    from fem_grains.workflow import grains

    good = _scene(tmp_path / "good.toml")
    for exc, code in ((InstabilityError("diverged"), 3), (RunInterrupted("stopped", "x/checkpoint.h5"), 4)):
        def boom(*a, _e=exc, **k):
            raise _e
        monkeypatch.setattr(grains, "run_scene", boom)
        assert main(["run", str(good), "--out", str(tmp_path / f"o{code}")]) == code


def test_sigterm_writes_a_checkpoint_and_exits_4(mesh_scene):
    scene, d = mesh_scene
    out = d / "killed"
    cmd = [sys.executable, "-m", "fem_grains.cli", "run", str(scene), "--out", str(out),
           "--set", "loading.transit_times=2000", "--set", "output.progress_every=0"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    t0 = time.time()
    for line in proc.stderr:  # wait until it steps
        if line.startswith("step "):
            break
        assert time.time() - t0 < 120
    proc.send_signal(signal.SIGTERM)
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 4
    assert "checkpoint.h5" in err and (out / "checkpoint.h5").is_file()


def test_yield_stress_sweep(mesh_scene):
    scene, d = mesh_scene
    text = scene.read_text() + '\n[sweep]\nyield_stress = ["10MPa", "40MPa"]\n'
    sweep = d / "sweep.toml"
    sweep.write_text(text)
    out = d / "sweep"
    assert main(["run", str(sweep), "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert list(s["runs"]) == ["yield_10MPa", "yield_40MPa"]
    assert (out / "sweep_comparison.png").is_file()
    for sub in ("yield_10MPa", "yield_40MPa"):
        assert (out / sub / "history.h5").is_file() and (out / sub / "grains.csv").is_file()
    lo, hi = (s["runs"][k]["energies"]["plastic_dissipation"] for k in ("yield_10MPa", "yield_40MPa"))
    # same loading path, harder grains: no more plastic work (Fig. 3-12's trend), strictly less once any yields
    assert hi <= lo and (lo == 0 or hi < lo)
