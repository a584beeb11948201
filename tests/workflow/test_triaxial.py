"""Scene type ``triaxial``: the scene keys, bad input before stepping, a few steps' outputs."""

import json

import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene
from fem_grains.workflow import triaxial


def _spy_build(monkeypatch) -> dict:
    """What the scene's ``_build`` returns, kept for the test (filled when the run builds)."""
    built = {}
    build = triaxial._build

    def spy(*args, **kw):
        built.update(build(*args, **kw))
        return built

    monkeypatch.setattr(triaxial, "_build", spy)
    return built


def _read(*sets):
    scene = load_scene("triaxial")
    if sets:
        scene = apply_overrides(scene, list(sets))
    return triaxial.read_scene(scene)


def test_shipped_scenes_are_valid_and_take_the_issue_keys():
    s, problems = _read("loading.confining_pressure=200kPa", "loading.axial_strain=0.01")
    assert not problems
    assert s.loading.confining_pressure == 200e3 and s.loading.axial_strain == 0.01
    s, problems = _read("membrane.ends=sliding")
    assert not problems and s.membrane.ends == "sliding"
    s, problems = _read("membrane.bending=false")
    assert not problems and s.membrane.bending is False and _read()[0].membrane.bending is True
    s, problems = triaxial.read_scene(load_scene("triaxial_3158"))
    assert not problems and s.sample.n_grains == 3158


@pytest.mark.parametrize("key, word", [("membrane.thickness=0", "membrane.thickness"),
                                       ("membrane.thickness=-1mm", "membrane.thickness"),
                                       ("membrane.nu=0.5", "membrane.nu"),
                                       ("loading.confining_pressure=0", "confining_pressure"),
                                       ("loading.confining_pressure=-5kPa", "confining_pressure"),
                                       ("loading.axial_strain=0.3", "axial_strain"),
                                       ("membrane.ends=clamped", "membrane.ends"),
                                       ("membrane.bending=maybe", "membrane.bending"),
                                       ("membrane.bending=1", "membrane.bending")])
def test_bad_input_is_listed_before_stepping(key, word):
    _, problems = _read(key)
    assert any(word in p for p in problems), problems


def test_unreachable_axial_strain():
    _, problems = _read("sample.n_grains=40", "sample.aspect=0.1", "loading.axial_strain=0.25")
    assert any("cannot travel" in p for p in problems), problems


def test_fabric_tensor():
    n = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0, 0, -1.0]])
    f = triaxial.fabric_tensor(n)
    assert np.trace(f) == pytest.approx(1.0)
    assert f[2, 2] == pytest.approx(0.5) and f[0, 1] == 0.0


def test_a_few_steps_give_every_output(tmp_path):
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("the membrane contact runs on one rank")
    s, problems = _read("sample.packing=random", "sample.n_grains=10", "sample.solid_fraction=0.25", "mesh.mr=0.5",
                        "numerics.n_records=10", "output.strains=[0.0]")
    assert not problems
    summary = triaxial.run_scene(s, tmp_path, max_steps=20, progress=False)
    assert summary["stopped_early"] and summary["steps"] == 20
    assert len(summary["average_grain_stress"]) == 6 and len(summary["boundary_stress"]) == 6
    assert json.loads((tmp_path / "summary.json").read_text())["type"] == "triaxial"
    assert (tmp_path / "triaxial.csv").exists() and (tmp_path / "triaxial.png").exists()
    assert summary["solver"]["limiting_interaction"] == "membrane"
    # a snapshot at zero axial strain (the first record): the chain block is there, with its
    # definition, and every grain it names is one of the sample's
    chains = summary["force_chains_vs_stress_chains"]
    assert len(chains) == 1 and chains[0]["target_strain"] == 0.0
    assert "nodal normal contact forces" in chains[0]["definition"] and "overlap_percent_major_principal_stress" in chains[0]
    assert set(chains[0]["stress_chain_grains"]) <= set(range(1, 11))
    assert len(chains[0]["stress_chain_grains"]) == chains[0]["n_force_chain_grains"]


def test_resume_continues_bitwise(tmp_path):
    """A run stopped after 30 steps and resumed for 30 more ends where the uninterrupted run
    ends: grains, membrane (its volume feeds the servo's area at once) and every record kept."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("the membrane contact runs on one rank")
    from fem_grains.solver.io.checkpoint import read_checkpoint

    s, problems = _read("sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5",
                        "numerics.n_records=5000", "output.strains=[0.0]")
    assert not problems
    straight, split = tmp_path / "straight", tmp_path / "split"
    full = triaxial.run_scene(s, straight, max_steps=60, progress=False)
    first = triaxial.run_scene(s, split, max_steps=30, progress=False)
    assert first["stopped_early"] and first["steps"] == 30
    with pytest.raises(Exception, match="previous run"):
        triaxial.run_scene(s, split, max_steps=30, progress=False)  # not without --resume
    second = triaxial.run_scene(s, split, resume=True, max_steps=30, progress=False)
    assert second["steps"] == full["steps"] == 60
    a = read_checkpoint(straight / "checkpoint.h5", MPI.COMM_WORLD)[2]
    b = read_checkpoint(split / "checkpoint.h5", MPI.COMM_WORLD)[2]
    assert np.array_equal(a["u"], b["u"]) and np.array_equal(a["v"], b["v"])
    mem_a = next(v for v in a["interactions"].values() if v["__name__"] == "membrane")
    mem_b = next(v for v in b["interactions"].values() if v["__name__"] == "membrane")
    assert np.array_equal(mem_a["m_u"], mem_b["m_u"]) and np.array_equal(mem_a["m_v"], mem_b["m_v"])
    rows_a = json.loads((straight / "records.json").read_text())["rows"]
    rows_b = json.loads((split / "records.json").read_text())["rows"]
    assert len(rows_a) >= 2 and [r["step"] for r in rows_a] == [r["step"] for r in rows_b]
    assert rows_a[-1] == rows_b[-1]


def test_a_membrane_stop_writes_the_last_good_state(tmp_path, monkeypatch):
    """The membrane's own stops (a fold, a grain through it) are raised inside its hook: the
    scene writes the last state that passed the solver's checks and names it."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("the membrane contact runs on one rank")
    from fem_grains.errors import InstabilityError
    from fem_grains.solver.boundaries.membrane import MembraneInteraction

    def fold(self, t):
        raise InstabilityError(f"membrane element 7 inverted at t = {t:.4e} s (step {self._calls})")

    monkeypatch.setattr(MembraneInteraction, "_check", fold)
    s, problems = _read("sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5")
    assert not problems
    with pytest.raises(InstabilityError, match="membrane element 7 inverted") as err:
        triaxial.run_scene(s, tmp_path, max_steps=80, progress=False)
    assert err.value.last_good is not None and (tmp_path / "last_good_state.h5").exists()


def test_axial_stress_is_the_love_form_of_the_applied_loads():
    """triaxial.axial_stress: with the confining pressure on a membrane pressed into the sample
    (its volume well below A_end H) and the platens' force F on the grains, the zz moment of the
    applied loads over V is -sigma_a = -(sigma_r + (F - sigma_r A_end) / (V / H)); F / (V / H)
    alone misses the pressure's own zz moment."""
    from fem_grains.meshing.membrane import cylinder_surface
    from fem_grains.solver.boundaries.membrane import Membrane, MembraneInteraction

    surf = cylinder_surface(1e-3, 3e-3, 0.2e-3)
    mem = Membrane(surf, 0.3e-3, 17e6, 0.49, ends="fixed")
    z = mem.x0[:, 2]
    # the wall pressed in between the rims (held at the platens' radius), as into boundary voids
    mem.u[:, :2] = -0.25 * (np.sin(np.pi * z / 3e-3) ** 2)[:, None] * mem.x0[:, :2]
    p, F = 1e5, 0.4
    mem.compute_forces(p)
    mi = MembraneInteraction(mem, lambda t: p, contact=False)
    mi.grain_nodes = np.zeros(0, np.int64)
    mi._fc = np.zeros((mem.n, 3))
    h, v = 3e-3, mem.volume
    a_end = 0.5 * sum(mem.end_areas())
    assert a_end * h / v > 1.2  # a strongly non-cylindrical sample: the two areas differ
    zz = (mi.force_moments()["pressure"][2, 2] - F * h) / v  # top platen at z = h pushes -F
    assert -zz == pytest.approx(triaxial.axial_stress(F, p, a_end, v / h), rel=1e-9)
    assert abs(-zz - F / (v / h)) > 0.1 * p


def test_membrane_keys_reach_the_solver_and_a_fitted_membrane_fits_once(tmp_path, monkeypatch):
    """membrane.mu sets the grain-membrane friction; membrane.reference = "fitted" puts a
    MembraneFit before the membrane's own interaction, which fits it at the end of the
    isotropic ramp and books the energy it releases (the run's energy balance holds)."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    from fem_grains.solver.boundaries.membrane import MembraneInteraction
    from fem_grains.solver.boundaries.membrane_fit import MembraneFit

    built = _spy_build(monkeypatch)
    sets = ("sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5",
            "loading.iso_periods=1", "numerics.n_records=10", "output.strains=[0.0]")
    s, problems = _read(*sets, "membrane.mu=0.1", "membrane.reference=fitted")
    assert not problems and s.membrane.mu == 0.1
    summary = triaxial.run_scene(s, tmp_path, max_steps=80, progress=False)
    kinds = [type(p) for p in built["solver"].interactions]
    assert kinds.index(MembraneFit) == kinds.index(MembraneInteraction) - 1
    assert built["membrane"].mu == 0.1 and built["fit"].fit_time == pytest.approx(built["t_iso"])
    assert built["membrane"].membrane.bending is not None  # membrane.bending: a shell by default
    fit = summary["membrane_fit"]
    # fitted at the first step at or after the end of the ramp (one transit time: ~20 steps)
    assert built["t_iso"] <= fit["fitted_at"] < built["t_iso"] + 2 * summary["t"] / summary["steps"]
    assert fit["released_energy"] > -1e-20 and summary["steps"] == 80  # J; not yet strained here: round-off
    s, _ = _read(*sets)
    assert s.membrane.mu is None and s.membrane.reference == "cylinder"


def _rows(ratios, sigma_a, sigma_r=1e5):
    return [{"kinetic": r, "internal": 1.0, "sigma_a": a, "sigma_r": sigma_r} for r, a in zip(ratios, sigma_a)]


def test_isotropic_rest_needs_every_record_of_the_chunk():
    """The end-of-hold test: E_K <= rest_ratio E_U and |sigma_a / sigma_r - 1| <= band at every
    record; one record out (either bound) or no record at all is not at rest."""
    ok = triaxial.isotropic_rest(_rows([0.004, 0.009, 0.01], [1.01e5, 0.981e5, 1.019e5]), 1e-2, 0.02)
    assert ok["met"] is True and ok["records"] == 3 and ok["max_kinetic_to_internal"] == 0.01
    assert ok["max_axial_stress_deviation"] == pytest.approx(0.019, rel=1e-12)
    assert not triaxial.isotropic_rest(_rows([0.004, 0.0101, 0.001], [1e5] * 3), 1e-2, 0.02)["met"]
    assert not triaxial.isotropic_rest(_rows([0.001] * 3, [1e5, 1.021e5, 1e5]), 1e-2, 0.02)["met"]
    assert not triaxial.isotropic_rest(_rows([0.001], [1e5], sigma_r=0.0), 1e-2, 0.02)["met"]  # no pressure yet
    assert not triaxial.isotropic_rest([], 1e-2, 0.02)["met"]


def _tiny(*sets):
    return _read("sample.packing=random", "sample.n_grains=6", "sample.solid_fraction=0.25", "mesh.mr=0.5",
                 "numerics.n_records=10", "output.strains=[0.5]", "loading.iso_periods=1", "loading.hold_periods=1",
                 "loading.hold_chunk_periods=1", "loading.hold_max_periods=3", "loading.shear_periods=1",
                 "loading.inertial_number=0",
                 "loading.axial_strain=0.001", *sets)


def test_the_isotropic_stage_ends_when_at_rest(tmp_path, monkeypatch):
    """hold_end = "rest": at rest at the first check, the axial stage starts after hold_periods
    (the servo switched then, the axial motion counted from there); the top platen alone is
    servo-controlled, the bottom one does not move; with servo_platens = "both" both are."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    built, checks, rest = _spy_build(monkeypatch), [], triaxial.isotropic_rest

    def at_rest(rows, rest_ratio, band):  # the test itself: test_isotropic_rest_needs_every_record_of_the_chunk
        checks.append(rows)
        return dict(rest(rows, rest_ratio, band), met=True)

    monkeypatch.setattr(triaxial, "isotropic_rest", at_rest)
    s, problems = _tiny()
    assert not problems and s.loading.hold_end == "rest" and s.loading.servo_platens == "top"
    met = triaxial.run_scene(s, tmp_path / "met", progress=False)
    end, T, dt = met["isotropic_stage_end"], built["T"], met["t"] / met["steps"]
    assert end["met"] is True and not end["capped"] and len(checks) == 1 and end["records_in_chunk"] >= 2
    assert all(end["t"] - T < r["t"] <= end["t"] for r in checks[0])  # the chunk before the check
    assert end["hold_transit_times"] == pytest.approx(1.0, abs=1.5 * dt / T)
    assert met["t_isotropic_end"] == end["t"] and met["isotropic_stage"]["step"] == end["step"]
    bottom, top = built["walls"]
    assert bottom.servo is None and bottom.advance == 0.0 and top.servo.switch_time == end["t"]
    assert met["t"] == pytest.approx(end["t"] + T, abs=1.5 * dt) and met["axial_strain"] > 0.0
    s, _ = _tiny("loading.servo_platens=both", "loading.hold_end=fixed")
    both = triaxial.run_scene(s, tmp_path / "both", max_steps=30, progress=False)
    assert all(w.servo is not None for w in built["walls"]) and both["isotropic_stage_end"]["ended"] is False


def test_the_isotropic_stage_ends_at_its_cap_and_resumes_across_it(tmp_path):
    """Never at rest (this loose sample carries no strain energy), the hold lasts
    hold_max_periods and the summary says the criterion was not met; a run stopped after that
    switch and resumed ends as the uninterrupted one (the switch time comes back from
    records.json, the axial stage goes on from it)."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    s, _ = _tiny()
    full = triaxial.run_scene(s, tmp_path / "straight", progress=False)
    end, dt = full["isotropic_stage_end"], full["t"] / full["steps"]
    assert end["met"] is False and end["capped"] and end["max_kinetic_to_internal"] == np.inf
    assert end["hold_transit_times"] == pytest.approx(3.0, rel=0.05)
    assert full["t"] - end["t"] == pytest.approx(full["transit_time"], abs=1.5 * dt)
    first = triaxial.run_scene(s, tmp_path / "split", max_steps=end["step"] + 5, progress=False)
    assert first["stopped_early"] and first["isotropic_stage_end"]["step"] == end["step"]
    second = triaxial.run_scene(s, tmp_path / "split", resume=True, progress=False)
    assert second["steps"] == full["steps"] and second["isotropic_stage_end"] == end
    rows_a = json.loads((tmp_path / "straight" / "records.json").read_text())["rows"]
    rows_b = json.loads((tmp_path / "split" / "records.json").read_text())["rows"]
    assert [r["step"] for r in rows_a] == [r["step"] for r in rows_b] and rows_a[-1] == rows_b[-1]


def test_hold_cap_below_its_minimum_is_refused():
    _, problems = _read("loading.hold_periods=100", "loading.hold_max_periods=50")
    assert any("hold_max_periods" in p for p in problems), problems


def test_the_axial_stage_reaches_its_target_strain(tmp_path, monkeypatch):
    """The top platen travels loading.axial_strain x H over shear_periods (its smooth start
    included) from where the isotropic stage left it."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    built = _spy_build(monkeypatch)
    s, _ = _tiny("loading.hold_end=fixed", "loading.shear_periods=10")
    summary = triaxial.run_scene(s, tmp_path, progress=False)
    top = built["walls"][1]
    dt = summary["t"] / summary["steps"]
    # the end is within a step of the planned one: at most 1.5 steps of the constant speed (the old
    # rate, which did not count the smooth start, fell 5 % = 5e-5 H short, 6 x this)
    rate = 0.001 * built["hc"] / (0.95 * 10 * built["T"])
    assert top.advance - top._switch_advance == pytest.approx(0.001 * built["hc"], abs=1.5 * rate * dt)


def test_force_balance_between_the_output_strains_is_kept_across_a_resume(tmp_path, monkeypatch):
    """summary.json force_balance (ch. 7.3.4): one interval per pair of consecutive snapshots,
    computed from the contact nodes each snapshot stored in force_balance_nodes.npz; a run stopped
    after the first snapshot and resumed keeps that snapshot's nodes (the file as written before
    the stop) and ends with both intervals. A seated FCC lattice (15 grains): contacts from the
    start (a loose random packing has none in a few hundred steps)."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("a serial scene test")
    from fem_grains.analysis.force_balance import NodalForces, force_balance, force_balance_summary

    monkeypatch.setattr(triaxial, "_roses", lambda *a: None)  # 12 polar plots a run, not what is checked here
    s, problems = _read("sample.packing=fcc", "sample.n_grains=4", "sample.seat=true", "sample.grain_radius=0.25mm",
                        "sample.aspect=2", "mesh.mr=0.3", "material.E=70GPa", "material.nu=0.3", "material.rho=2500",
                        "numerics.n_records=10", "loading.iso_periods=1", "loading.hold_periods=1",
                        "loading.hold_end=fixed", "loading.shear_periods=2", "loading.inertial_number=0", "loading.axial_strain=0.001",
                        "output.strains=[0.0002,0.0005,0.0008]")
    assert not problems
    out = tmp_path / "run"
    first = triaxial.run_scene(s, out, max_steps=130, progress=False)
    assert first["stopped_early"] and len(first["snapshots"]) == 1, "the stop must fall between the snapshots"
    with np.load(out / "force_balance_nodes.npz") as z:
        kept = {k: np.array(z[k]) for k in z.files}
    assert kept["0_node"].size > 0 and first["force_balance"] == []
    done = triaxial.run_scene(s, out, resume=True, progress=False)
    snaps, fb = done["snapshots"], done["force_balance"]
    assert len(snaps) == 3 and [i["interval"] for i in fb] == ["i1", "i2"]
    with np.load(out / "force_balance_nodes.npz") as z:
        for k, a in kept.items():
            if k.startswith("0_"):
                assert np.array_equal(z[k], a), k
        rec = [NodalForces(*(np.array(z[f"{k}_{n}"]) for n in ("node", "normal_force", "tangential_force",
                                                                "displacement"))) for k in range(3)]
        assert z["step"].tolist() == [sn["step"] for sn in snaps]
    for k, iv in enumerate(fb):
        assert iv["strains"] == [snaps[k]["axial_strain"], snaps[k + 1]["axial_strain"]]
        again = force_balance_summary(force_balance(rec[k], rec[k + 1]), iv["strains"])
        assert {key: iv[key] for key in again} == again
        # every active node holds at least one active contact (a snapshot's normals: one per contact)
        assert 0 < iv["common_nodes"] <= min(iv["active_nodes_first"], iv["active_nodes_second"])
        assert iv["active_nodes_first"] <= snaps[k]["n_active_nodes"]
        assert 0.0 <= iv["fraction_gaining_normal"] <= 1.0
    assert (out / "force_balance.png").exists()
    assert set(triaxial.OUTPUTS) >= {"force_balance.png", "force_balance_nodes.npz"}


def test_a_jammed_sample_is_deposited_and_seated(tmp_path, monkeypatch):
    """sample.packing = "jammed": the deposited packing's report in the summary, its contacts
    seated (the membrane's cylinder the deposition's, the top platen on the highest grain)."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("the membrane contact runs on one rank")
    from fem_grains.meshing import seat_packing

    seated = {}
    seat = seat_packing.seat_sphere_packing

    def spy(*args, **kw):
        x, rep = seat(*args, **kw)
        seated.update(rep, kw=kw)
        return x, rep

    monkeypatch.setattr(seat_packing, "seat_sphere_packing", spy)
    s, problems = _read("sample.packing=jammed", "sample.n_grains=12", "numerics.n_records=10", "output.strains=[0.0]")
    assert not problems
    summary = triaxial.run_scene(s, tmp_path, max_steps=5, progress=False)
    pk = summary["packing"]
    assert pk["n_grains"] == summary["n_grains"] == 12 and pk["rattlers"] == 0 and pk["contacts"] >= 12
    assert seated["pairs"] == pk["contacts"] and seated["pairs_seated"] == seated["pairs"]
    assert seated["kw"]["r_wall"] == summary["sample_radius"] == pk["cylinder_radius"]
    assert seated["kw"]["z_hi"] == summary["sample_height"] == pk["height"]
