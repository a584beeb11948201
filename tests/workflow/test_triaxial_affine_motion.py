"""The triaxial records' motion relative to the platens (fluctuating_kinetic, axial_strain_rate,
inertial_number; fem_grains.analysis.affine_motion) on a tiny scene."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene
from fem_grains.workflow import triaxial


def test_the_records_carry_the_fluctuating_energy_and_the_inertial_number(tmp_path, monkeypatch):
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    built, build = {}, triaxial._build
    monkeypatch.setattr(triaxial, "_build", lambda *a, **kw: built.update(build(*a, **kw)) or built)  # keep its parts
    sets = ["sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5",
            "numerics.n_records=20", "output.strains=[0.5]", "loading.iso_periods=1", "loading.hold_periods=1",
            "loading.hold_end=fixed", "loading.shear_periods=4", "loading.axial_strain=0.001",
            "loading.inertial_number=0"]
    s, _ = triaxial.read_scene(apply_overrides(load_scene("triaxial"), sets))
    summary = triaxial.run_scene(s, tmp_path, progress=False)
    rows = [r for r in summary_rows(tmp_path) if r["t"] > built["stage"].t_shear0 + 0.1 * 4 * built["T"]]
    assert rows, "no record after the smooth start"
    # after the smooth start the top platen moves down at the constant speed axial_strain H / (0.95
    # shear T); the rate is per current height H (1 - eps_a) (the bottom platen is fixed)
    for r in rows:
        rate = 0.001 / (0.95 * 4 * built["T"]) / (1.0 - r["axial_strain"])
        assert r["axial_strain_rate"] == pytest.approx(rate, rel=1e-9)  # round-off of the step's difference
        assert r["inertial_number"] == pytest.approx(rate * 2 * s.sample.grain_radius * math.sqrt(s.material.rho / r["p"]))
    # the last record is the final state: its fluctuating energy from the solver's arrays, by hand
    # (owned nodes, current positions, the top platen's velocity downward); this loose sample's
    # grains are still at rest (E_K = 0), so all of the platens' affine field counts as
    # fluctuation: E_K' = 1/2 sum m v_affine^2 > 0 (E_K' is not bounded by E_K)
    sol = built["solver"]
    bottom, top = built["walls"]
    n3 = 3 * sol.model.n_owned
    z = (sol.model.x0[:n3] + sol.u.array[:n3])[2::3]
    zb, zt = bottom.position(sol.t)[2], top.position(sol.t)[2]
    v_top = -rows[-1]["axial_strain_rate"] * (zt - zb)
    vz = sol.v.array[:n3].reshape(-1, 3)
    expect = 0.5 * np.sum(sol.mass[:n3].reshape(-1, 3) * (vz - np.c_[0 * z, 0 * z, v_top * (z - zb) / (zt - zb)]) ** 2)
    assert rows[-1]["fluctuating_kinetic"] == pytest.approx(expect, rel=1e-10) and expect > 0
    assert summary["inertial_number"] == rows[-1]["inertial_number"]
    assert summary["axial_strain_rate"] == rows[-1]["axial_strain_rate"]


def summary_rows(out):
    import csv

    with open(out / "triaxial.csv") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def test_the_axial_stage_runs_at_the_inertial_number_asked_for(tmp_path, monkeypatch):
    """loading.inertial_number: the constant axial strain rate is I / (d sqrt(rho / sigma_3))
    whatever the transit time T (it replaces shear_periods), and the summary says the stage's
    length in T. Softer grains (T 10 x longer) keep the same rate."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    built, build = {}, triaxial._build
    monkeypatch.setattr(triaxial, "_build", lambda *a, **kw: built.update(build(*a, **kw)) or built)
    sets = ["sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5",
            "numerics.n_records=20", "output.strains=[0.5]", "loading.iso_periods=1", "loading.hold_periods=1",
            "loading.hold_end=fixed", "loading.shear_periods=4", "loading.axial_strain=0.001",
            "loading.inertial_number=4e-3", "material.E=700MPa"]
    s, problems = triaxial.read_scene(apply_overrides(load_scene("triaxial"), sets))
    assert not problems
    summary = triaxial.run_scene(s, tmp_path, progress=False)
    rate = 4e-3 / (2 * s.sample.grain_radius * math.sqrt(s.material.rho / s.loading.confining_pressure))
    periods = 0.001 / (0.95 * rate * built["T"])
    assert summary["axial_stage_transit_times"] == pytest.approx(periods, rel=1e-12)
    assert periods != pytest.approx(4.0, rel=0.1)  # shear_periods is not what set it
    rows = [r for r in summary_rows(tmp_path) if r["t"] > built["stage"].t_shear0 + 0.1 * periods * built["T"]]
    assert rows, "no record after the smooth start"
    for r in rows:  # the rate per current height (the bottom platen fixed); round-off of the step's difference
        assert r["axial_strain_rate"] * (1.0 - r["axial_strain"]) == pytest.approx(rate, rel=1e-9)
    _, problems = triaxial.read_scene(apply_overrides(load_scene("triaxial"), ["loading.inertial_number=-1e-3"]))
    assert any("inertial_number" in p for p in problems), problems
