"""Scene type ``thermal_cycling``: bad inputs are refused before any stepping; a tiny run writes
its summary with one entry per completed cycle; a run stopped and resumed across a cycle
boundary ends as the uninterrupted one."""

import fem_grains  # noqa: F401
import json
import math

import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.scene import load_scene, resolve_scene
from fem_grains.workflow.thermal_cycling import CONTAINER_ALPHA, run_scene

# the smallest run that pours, seats and cycles: 4 grains, short stages (cycles of one fall time
# make the wall move at 2e-4 of the wave speed: the quasi-static guard is relaxed to 1e-3 here,
# this test checks the bookkeeping, not the physics)
# the shipped scene's physics keys otherwise (no contact mass scaling, penalties 0.3, g* from a
# self-weight strain of 4e-4); no taps (the tap test below has one)
TINY = {"grains": {"n": 4, "mr": 0.5}, "container": {"diameter": 2.6},
        "loading": {"cycles": 2, "pour_fall_times": 1.0, "seat_fall_times": 0.5, "cycle_fall_times": 1.0},
        "pouring": {"taps": 0},
        "scaling": {"max_quasi_static_ratio": 1e-3}, "output": {"n_records": 20, "plots": False}}


def _scene(**tables):
    sc = load_scene("thermal_cycling")
    for name, vals in tables.items():
        sc.setdefault(name, {}).update(vals)
    return sc


@pytest.mark.parametrize("tables, msg", [
    ({"container": {"diameter": 1.05}}, "container is smaller than the grains"),
    ({"loading": {"piston_pressure": 0.0}}, r"loading.piston_pressure = 0 is outside"),
    ({"loading": {"piston_pressure": "-1kPa"}}, r"loading.piston_pressure = -1000 is outside"),
    ({"container": {"material": "glass"}}, "container.material = 'glass': use one of 'pmma', 'aluminium'"),
    ({"loading": {"delta_T": float("nan")}}, "loading.delta_T: nan is not finite"),
    ({"loading": {"cycles": 0}}, r"loading.cycles = 0 is outside"),
])
def test_bad_scenes_are_refused_in_one_message(tables, msg):
    with pytest.raises(InputError, match=msg):
        resolve_scene(_scene(**tables))


def test_shipped_scene_resolves_with_table_a3_alphas():
    s = resolve_scene(load_scene("thermal_cycling"))
    assert s.container.alpha_c == CONTAINER_ALPHA["pmma"] == 77e-6
    assert resolve_scene(_scene(container={"material": "aluminium"})).container.alpha_c == 23.5e-6
    assert resolve_scene(_scene(container={"alpha": 1e-5})).container.alpha_c == 1e-5


def test_grains_that_do_not_fit_and_too_fast_cycles_stop_before_stepping(tmp_path):
    s = resolve_scene(_scene(**dict(TINY, grains={"n": 60, "mr": 0.5}, container={"diameter": 2.6,
                                                                                     "pour_fraction": 0.3})))
    with pytest.raises(InputError, match="do not fit in the pouring volume"):
        run_scene(s, tmp_path / "a", progress=False)
    s = resolve_scene(_scene(**dict(TINY, scaling={"max_quasi_static_ratio": 1e-12})))
    with pytest.raises(InputError, match=r"too fast to be quasi-static .* use a rate of at most"):
        run_scene(s, tmp_path / "b", progress=False)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial test (tests/mpi holds the 2-rank run)")
def test_tiny_run_and_resume_across_a_cycle_boundary(tmp_path):
    """4 grains, 2 cycles. The summary has one void ratio and one Delta D_r per completed cycle;
    stopping after the first cycle (--max-steps at its boundary) and resuming gives the same
    final state to round-off (the checkpoint restores every interaction's state)."""
    s = resolve_scene(_scene(**TINY))
    full = run_scene(s, tmp_path / "full", progress=False)
    assert full["cycles_completed"] == 2
    assert len(full["void_ratio_per_cycle"]) == 2 and len(full["delta_Dr_per_cycle"]) == 2
    d = json.loads((tmp_path / "full" / "summary.json").read_text())
    assert d["void_ratio_per_cycle"] == full["void_ratio_per_cycle"]
    assert abs(full["energy_balance_residual"]) < 0.01
    # the measurement volume's e, D_r (exact clipped solid) and the faceting, one per cycle
    for key in ("measured_void_ratio_per_cycle", "measured_delta_Dr_per_cycle", "void_ratio_spheres_per_cycle"):
        assert len(full[key]) == 2, key
    fac = full["faceting"]["mesh_over_sphere"]
    assert 0.6 < fac < 1.0  # a polyhedron inscribed in its sphere (MR 0.5: ~0.8)
    # e with the true spheres' volume: (1 + e_mesh) * V_mesh / V_sphere - 1
    assert full["void_ratio_spheres_per_cycle"][0] == pytest.approx((1 + full["void_ratio_per_cycle"][0]) * fac - 1,
                                                                    rel=1e-12)
    # steps up to the end of cycle 1, then stop; resume runs cycle 2
    cycles = json.loads((tmp_path / "full" / "cycles.json").read_text())
    n1 = round(cycles[1]["t"] / full["dt"])
    part = run_scene(s, tmp_path / "part", progress=False, max_steps=n1)
    assert part["stopped_early"]
    resumed = run_scene(s, tmp_path / "part", progress=False, resume=True)
    assert resumed["void_ratio_per_cycle"] == pytest.approx(full["void_ratio_per_cycle"], rel=1e-12, abs=0)
    assert resumed["steps"] == full["steps"]


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial test")
def test_tiny_run_with_a_tap_reports_the_pour_and_the_tapped_packing(tmp_path):
    """4 grains poured, tapped once (the container lifted by 0.3 d50 and lowered: its lift is
    back to exactly 0 after the tap), seated and cycled once: pour.json has the settle time,
    the packing before and after the tap and Gamma = 2 pi^2 A f^2 / g*; the summary reports the
    tapping; no contact mass scaling was asked, none added."""
    s = resolve_scene(_scene(**dict(TINY, loading=dict(TINY["loading"], cycles=1),
                                    pouring={"taps": 1, "tap_amplitude": 0.3, "tap_frequency": 2.0,
                                             "tap_rest_fall_times": 0.5},
                                    scaling=dict(TINY["scaling"], contact_mass_ratio=0.0, penalty_scale=0.3))))
    out = run_scene(s, tmp_path / "tap", progress=False)
    pour = json.loads((tmp_path / "tap" / "pour.json").read_text())
    for rec in (pour, pour["tapped"]):
        assert {"settle_time_fall_times", "at_rest", "surface", "measured", "kinetic_over_gravity_work"} <= set(rec)
        assert 0 < rec["surface"] < rec["top"] + 1e-12
    assert pour["stage"] == "pour" and pour["tapped"]["stage"] == "taps"
    assert pour["tapped"]["steps"] > pour["steps"]
    tap = out["tapping"]
    assert tap["taps"] == 1 and tap["gamma"] == pytest.approx(2 * math.pi**2 * tap["amplitude"] * tap["frequency"]**2
                                                               / out["scaling"]["gravity"], rel=1e-12)
    assert out["contact_added_mass_fraction"] == 0.0 and out["cycles_completed"] == 1
    import csv
    with open(tmp_path / "tap" / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    lift = [float(r["base_lift"]) for r in rows]
    assert max(lift) <= tap["amplitude"] * (1 + 1e-12) and max(lift) > 0.2 * tap["amplitude"]
    assert lift[-1] == 0.0 and [float(r["wall_lift"]) for r in rows] == lift


def test_the_shipped_scene_is_the_200_grain_set_up_without_contact_mass_scaling():
    """thermal_cycling (= thermal_cycling_200, the same scene hash): 200 grains, 8 d50, no
    contact mass scaling (it slowed the pour's fall to g/6: docs/thermal_cycling.md), taps of
    Gamma = 2 pi^2 A f^2 / g* ~ 3; thermal_cycling_24 keeps the earlier default's keys (no
    taps, beta = 0.25, penalties 1), so that its committed results stay reproducible."""
    from fem_grains.scene import scene_hash
    from fem_grains.workflow.thermal_cycling import _Setup

    s = resolve_scene(load_scene("thermal_cycling"))
    assert scene_hash(s) == scene_hash(resolve_scene(load_scene("thermal_cycling_200")))
    assert (s.grains.n, s.container.diameter, s.scaling.contact_mass_ratio, s.pouring.taps) == (200, 8.0, 0.0, 3)
    assert s.loading.cycles == 5
    st = _Setup(s)
    assert 2.0 < st.tap_gamma < 5.0
    tap = 1.0 / st.tap_frequency + s.pouring.tap_rest_fall_times * st.t_fall
    assert st.t_taps == pytest.approx(st.t_pour + 3 * tap, rel=1e-12)
    assert st.t_seat == pytest.approx(st.t_taps + s.loading.seat_fall_times * st.t_fall, rel=1e-12)
    small = resolve_scene(load_scene("thermal_cycling_24"))
    assert (small.grains.n, small.pouring.taps, small.scaling.contact_mass_ratio,
            small.scaling.penalty_scale) == (24, 0, 0.25, 1.0)
    with pytest.raises(InputError, match="pouring.taps = -1 is outside"):
        resolve_scene(_scene(pouring={"taps": -1}))
