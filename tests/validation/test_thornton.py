"""The ``thornton`` case (ch. 4.3): FCC packings, servo boundaries, failure against Eq. 4-7, scenes."""

import json
import math

import fem_grains  # noqa: F401
import numpy as np
import pytest

from fem_grains.cli import main
from fem_grains.errors import InputError
from fem_grains.meshing.packings import (
    fcc_assembly, fcc_lattice_constant, fcc_sites, fcc_unit_cell, random_dense_sites, simple_cubic_sites,
    touching_pairs,
)
from fem_grains.solver.boundaries import MovingMirrorPlane, ServoControl
from fem_grains.theory import fcc_contact_force, fcc_face_stiffness
from fem_grains.validation.thornton import ThorntonParams
from fem_grains.workflow.fcc_triaxial import read_scene

R = 1.1e-3
# the coarse unit cell of the fast tests: MR 0.2, no contact refinement (2.8 k cells)
COARSE = dict(mr=0.2, core_mr=0.3, h_contact=None, mass_scaling_dt=None)


def test_fcc_sites_and_contacts():
    c = fcc_sites(2, 2, 2, R)
    # (n+1)^3 corners + 3 n^2 (n+1) face centres
    assert len(c) == 27 + 36
    pairs = touching_pairs(c, R)
    deg = np.bincount(pairs.ravel() - 1, minlength=len(c))
    centre = np.flatnonzero(np.all(np.isclose(c, fcc_lattice_constant(R)), axis=1))
    assert deg[centre] == 12  # the FCC coordination number of an interior sphere
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    assert d[d > 0].min() == pytest.approx(2 * R)  # nearest neighbours touch, none overlap
    sc = simple_cubic_sites(2, 3, 4, R)
    assert len(sc) == 24 and len(touching_pairs(sc, R)) == 1 * 3 * 4 + 2 * 2 * 4 + 2 * 3 * 3


def test_random_dense_sites_do_not_overlap():
    pos, side = random_dense_sites(40, R, solid_fraction=0.5, gap=1e-3 * R, seed=1)
    d = pos[:, None] - pos[None]
    d -= side * np.round(d / side)  # periodic box
    dist = np.linalg.norm(d, axis=2)[np.triu_indices(len(pos), 1)]
    assert dist.min() >= 2 * R * (1 - 1e-6)


def test_unit_cell_is_four_spheres_in_the_cube():
    fm = fcc_unit_cell(R, 0.3, 0.4)
    a = fcc_lattice_constant(R)
    assert len(fm.body_ids) == 14 and fm.parts.count("octant") == 8
    assert fm.x.min() >= 0.0 and fm.x.max() <= a
    from fem_grains.meshing.quality import tet_volumes

    vol = tet_volumes(fm.x, fm.cells)
    assert np.all(vol > 0)
    # an inscribed polyhedral mesh: below 4 sphere volumes, and within its chordal error
    # (edges 2R MR = 0.66 mm: relative volume deficit ~ 3 (h/R)^2 / 8 ~ 0.13 at most)
    v4 = 4 * 4 / 3 * math.pi * R**3
    assert 0.85 * v4 < vol.sum() < v4


def test_bad_inputs():
    with pytest.raises(InputError, match="interior sphere"):
        fcc_assembly(1, 2, 2, R, mr=0.3)
    with pytest.raises(InputError, match="interior sphere"):
        ThorntonParams(boundary="rigid", cells=1).validate()
    with pytest.raises(InputError, match="sigma3"):
        ThorntonParams(sigma3=0.0).validate()
    with pytest.raises(InputError, match="> 0"):
        ServoControl(lambda t: -50e3, lambda: 1e-5, 1e6, 1e-5)
    with pytest.raises(InputError, match="> 0"):
        fcc_face_stiffness(0.0, R, 63e9, 0.22, 3e-3)
    with pytest.raises(InputError, match="> 0"):
        MovingMirrorPlane("top", 2, 1.0, +1, stress=lambda t: 0.0, area=lambda: 1.0)
    with pytest.raises(InputError, match="mu"):
        ThorntonParams(mu=1.0).validate()


def test_wall_inside_spheres_is_refused():
    from fem_grains.validation.thornton import ThorntonRun

    p = ThorntonParams(boundary="rigid", cells=2, mr=0.45, core_mr=0.5, h_contact=None, mass_scaling_dt=None)
    run = ThorntonRun(p, __import__("mpi4py").MPI.COMM_WORLD)
    # walls moved 0.1 R into the sample: the spheres on the boundary start behind them
    import fem_grains.workflow.fcc_array as th  # where ThorntonRun builds its sample

    real = th.build_sample

    def shrunk(q):
        fm = real(q)
        fm.box = fm.box + np.array([[0.1 * R] * 3, [-0.1 * R] * 3])
        return fm

    th.build_sample = shrunk
    try:
        with pytest.raises(InputError, match="starts inside"):
            run.build()
    finally:
        th.build_sample = real


def test_hertz_servo_gain():
    # N = sqrt(2) sigma R^2 (Love average over an FCC sphere); unit cell face: dF/dd = 2 k_c
    from fem_grains import theory

    n = fcc_contact_force(50e3, R)
    assert n == pytest.approx(math.sqrt(2) * 50e3 * R * R)
    k_c = 1.5 * n / float(theory.hertz_approach(n, R, 63e9, 0.22, 63e9, 0.22, R2=R))
    assert fcc_face_stiffness(50e3, R, 63e9, 0.22, fcc_lattice_constant(R)) == pytest.approx(2 * k_c)


def test_cli_unit_cell_holds_sigma3_and_fails_below_the_bound(tmp_path):
    out = tmp_path / "th.json"
    rc = main(["validate", "thornton", "--mu", "0.22", "--mr", "0.2", "--core-mr", "0.3", "--no-refine",
               "--no-mass-scaling", "--json", str(out), "--quiet"])
    assert rc == 0
    rec = json.loads(out.read_text())
    assert {"mu", "sigma3", "sample_size", "boundary"} <= set(rec["params"])
    assert {"axial_strain", "sigma1", "sigma3"} <= set(rec["series"])
    sc = rec["scalars"]
    for k in ("sigma1_failure", "axial_strain_failure", "sigma1_theory", "rel_error", "energy_balance_residual"):
        assert sc[k] is not None
    assert out.with_suffix(".png").is_file()
    # the loaded mirror planes hold the confining stress: after the isotropic ramp within the
    # ripple of its smooth end (0.5 %), during shearing within 3 %
    assert sc["sigma3_after_isotropic"] == pytest.approx(50e3, rel=5e-3)
    assert sc["servo_sigma3_max_rel_dev"] < 0.03
    assert sc["gap_detected"]  # the contacts normal to sigma_1 opened (failure, ch. 4.3.2)
    assert sc["energy_balance_residual"] < 0.01
    # Eq. 4-7 is an upper bound of sigma_1/sigma_3 for any static state with N_h >= 0 and
    # |T| <= mu N (module docstring): the ratio stays below it, with 2 % for the dynamic ripple of
    # the plateau (its scatter is 1-3 %). On this faceted mesh (facets of 440 um, ~20 deg) the
    # facet tilt lowers the effective friction (ratio 2.16, -31 %); the comparison with Eq. 4-7
    # itself is test_refined_unit_cell_fails_at_eq_4_7.
    assert sc["stress_ratio_failure"] < sc["stress_ratio_theory"] * 1.02


@pytest.mark.slow
def test_refined_unit_cell_fails_at_eq_4_7():
    """The unit cell with its contact points refined to 32 um fails at Thornton's stress ratio.

    Eq. 4-7 (theory.thornton_fcc_sigma1): 2 sigma_1 / (sigma_2 + sigma_3) = 2 (1 + mu) / (1 - mu)
    = 3.128 at mu = 0.22. It is an upper bound of any static state (module docstring), so above
    it only the dynamic ripple of the plateau mean: +1 %. Below it the discretisation: the ratio
    converges as the contact points are refined, -0.9 % at 32 um (this mesh) and -0.2, -0.3,
    -0.5 % at 16, 8, 4 um (docs/thornton.md), so -3 %. A frictionless array (2.0, -36 %) or the
    unrefined facets (2.16, -31 %) fail."""
    from fem_grains import theory
    from fem_grains.validation.thornton import run_thornton

    rec = run_thornton(ThorntonParams(h_contact=32e-6), progress=False)
    sc = rec["scalars"]
    ratio_theory = float(theory.thornton_fcc_sigma1(50e3, 0.22)) / 50e3  # Eq. 4-7, sigma_2 = sigma_3
    assert sc["stress_ratio_theory"] == pytest.approx(ratio_theory, rel=1e-12)
    assert sc["gap_detected"]
    assert -0.03 < sc["stress_ratio_failure"] / ratio_theory - 1.0 < 0.01
    assert rec["max_rel_error"] == pytest.approx(abs(sc["rel_error"]), rel=1e-12) and abs(sc["rel_error"]) < 0.03
    assert sc["energy_balance_residual"] < 0.01


def test_shipped_scenes_validate_and_bad_scenes_are_listed():
    from fem_grains.scene import load_scene

    assert read_scene(load_scene("fcc_triaxial"))[1] == []
    big = load_scene("fcc_triaxial_2000")
    assert read_scene(big)[1] == []
    assert big["sample"]["cells"] == [7, 7, 8] and len(fcc_sites(7, 7, 8, R)) == 1913
    _, probs = read_scene({"type": "fcc_triaxial", "sample": {"boundary": "rigid", "cells": [1, 2, 2]},
                           "loading": {"sigma3": "-5kPa"}, "mesh": {"mrr": 0.1}})
    text = "\n".join(probs)
    assert "sigma3" in text and "mrr" in text and "did you mean 'mr'" in text and "interior" in text


def test_scene_runs_a_few_steps_and_resumes(tmp_path):
    """A reduced copy of the 2,000-sphere scene (2 x 2 x 2 cells as its eighth model, coarse
    mesh) builds, runs a few steps with a checkpoint, and resumes (the 1,913-sphere mesh is
    benchmarked separately: benchmarks/fcc_scaling.py)."""
    from fem_grains.scene import load_scene, resolve_scene
    from fem_grains.workflow.fcc_triaxial import run_scene

    sc = load_scene("fcc_triaxial_2000")
    sc["sample"]["cells"] = [2, 2, 2]
    sc["sample"]["boundary"] = "rigid"
    sc["mesh"].update(mr=0.45, core_mr=0.5)
    sc["mesh"]["h_contact"] = "60um"
    sc["mesh"]["contact_radius"] = "60um"
    sc["numerics"]["mass_scaling_dt"] = False
    res = run_scene(resolve_scene(sc), tmp_path / "run", max_steps=5, progress=False)
    assert res["stopped_early"] and res["steps"] == 5
    assert (tmp_path / "run" / "checkpoint.h5").is_file()
    res2 = run_scene(resolve_scene(sc), tmp_path / "run", resume=True, max_steps=5, progress=False)
    assert res2["stopped_early"] and res2["steps"] == 10


def test_unresolved_contact_refinement_is_refused():
    # MR 0.45 surface elements (~1 mm) with 8 um patches growing at 1.5 m/m: gmsh samples the
    # size field at its vertices and misses the patches of a whole sphere (measured 0.36 mm from
    # the contact point to the nearest node); faceted contacts would bias Eq. 4-7 by ~30 %
    with pytest.raises(InputError, match="missed its contact refinement"):
        fcc_assembly(2, 2, 2, R, mr=0.45, core_mr=0.5, h_contact=8e-6, contact_radius=16e-6, grading=1.5)
