"""Energy accounting helpers (fem_grains.analysis.energy) and the cycle motion, on synthetic data."""

import numpy as np
import pytest

import fem_grains  # noqa: F401  (MPI before dolfinx)
from fem_grains.analysis import energy
from fem_grains.errors import InputError
from fem_grains.solver.time import History
from fem_grains.validation.hertz_cycle import load_unload_motion
from fem_grains.validation.hertz_plastic import sweep_hardening_curve


def _history(friction: bool = True) -> History:
    """A run with known energies: W_ext = E_K + E_U + penalty + damping + friction exactly."""
    t = np.linspace(0.0, 1e-5, 11)
    s = t / t[-1]
    h = History()
    for i in range(t.size):
        rec, pl, fr = 3e-6 * s[i], 5e-6 * s[i] ** 2, (1e-6 * s[i] if friction else 0.0)
        ke, pen, damp = 1e-9 * s[i], 2e-8 * s[i], 0.0
        row = dict(t=t[i], kinetic=ke, internal=rec + pl, plastic=pl, recoverable=rec, penalty=pen,
                   damping=damp, external=ke + rec + pl + pen + damp + fr)
        if friction:
            row["friction"] = fr
        h.append(**row)
    return h


def test_series_residual_and_scale():
    h = _history()
    s = energy.energy_series(h)
    # the synthetic run balances exactly (Eq. 3-6): round-off only, the residual being the external
    # work less a sum of 6 terms each below it: at most ~6 eps |W_ext| (64 eps allowed)
    eps = np.finfo(np.float64).eps
    assert np.max(np.abs(s["residual"])) <= 64 * eps * np.abs(s["external"]).max()
    s4 = energy.energy_series(h.columns, scale=4.0)  # a mapping works as well as a History
    # scaling by a power of two is exact in binary floating point
    np.testing.assert_allclose(s4["plastic"], 4.0 * s["plastic"], rtol=1e-15)
    b = energy.balance_residual(h)
    assert b["relative"] < 1e-12 and b["external_max"] == pytest.approx(s["external"][-1])


def test_missing_columns_default_to_zero_and_recoverable_to_internal_minus_plastic():
    cols = {"t": [0.0, 1.0], "internal": [0.0, 3.0], "plastic": [0.0, 1.0], "external": [0.0, 3.5]}
    s = energy.energy_series(cols)
    assert list(s["recoverable"]) == [0.0, 2.0]
    assert list(s["friction"]) == [0.0, 0.0] and list(s["kinetic"]) == [0.0, 0.0]
    assert s["residual"][-1] == pytest.approx(-0.5)
    assert energy.balance_residual(cols)["relative"] == pytest.approx(0.5 / 3.5)


def test_indices_match_definitions():
    h = _history(friction=True)
    ind = energy.dissipation_indices(h)
    # at the end: W_e = 3, W_p = 5, W_f = 1 (uJ)
    assert ind["plastic_index"][-1] == pytest.approx(5.0 / 9.0, rel=1e-12)
    assert ind["friction_index"][-1] == pytest.approx(1.0 / 9.0, rel=1e-12)
    assert ind["plastic_index"][0] == 0.0 and ind["friction_index"][0] == 0.0  # no contact energy yet
    assert np.all(ind["plastic_index"] + ind["friction_index"] <= 1.0 + 1e-15)
    # without friction the plastic index is Amini's W_p / (W_e + W_p)
    ind0 = energy.dissipation_indices(_history(friction=False))
    assert ind0["plastic_index"][-1] == pytest.approx(5.0 / 8.0, rel=1e-12)
    summ = energy.energy_summary(h, scale=2.0)
    assert summ["plastic_dissipation"] == pytest.approx(1e-5) and summ["friction_dissipation"] == pytest.approx(2e-6)
    assert summ["plastic_index"] == pytest.approx(5.0 / 9.0)


@pytest.mark.parametrize("bad, match", [
    ({"internal": [1.0]}, "time column"),
    ({"t": [0.0, 1.0], "internal": [1.0]}, "shape"),
    ({"t": [0.0, 1.0], "internal": [1.0, float("nan")]}, "non-finite"),
])
def test_bad_histories(bad, match):
    with pytest.raises(InputError, match=match):
        energy.energy_series(bad)


def test_bad_scale_and_type():
    with pytest.raises(InputError, match="scale"):
        energy.energy_series(_history(), scale=0.0)
    with pytest.raises(InputError, match="History"):
        energy.energy_series([1, 2, 3])


def test_plot_writes_png(tmp_path):
    out = energy.plot_energies({"a": _history(), "b": _history(False).columns}, tmp_path / "e.png", title="t")
    assert out.exists() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_load_unload_motion_legs():
    m = load_unload_motion((0, 0, -2.0), 10e-6, 1.0, 2.0, retract=1e-6)
    assert np.all(m(0.0) == 0.0)  # t^3 (10 - 15 t + 6 t^2) at t = 0: exactly zero
    assert m(1.0)[2] == pytest.approx(-10e-6, rel=1e-14)       # peak: full travel along -z
    assert m(3.0)[2] == pytest.approx(1e-6, rel=1e-14)          # back past the start by retract
    assert m(10.0)[2] == pytest.approx(1e-6, rel=1e-14)
    # smoothstep legs: zero velocity at the ends of each leg (central differences, O(h^2))
    h = 1e-6
    for t in (1e-6, 1.0, 3.0 - 1e-6):
        v = (m(t + h)[2] - m(t - h)[2]) / (2 * h)
        assert abs(v) < 1e-9 * 10e-6 / h
    for kw in (dict(distance=0.0), dict(t_load=-1.0), dict(retract=-1e-6)):
        args = dict(direction=(0, 0, -1), distance=1e-6, t_load=1.0, t_unload=1.0) | kw
        with pytest.raises(InputError):
            load_unload_motion(**args)


def test_sweep_hardening():
    # at 10 MPa both readings are the thesis's grain (ch. 3.3.1): 10 MPa -> 110 MPa at 0.05
    assert sweep_hardening_curve(10e6, "same_modulus") == ([0.0, 0.05], [10e6, 110e6])
    a, y = sweep_hardening_curve(10e6, "same_ceiling")
    assert a[1] == pytest.approx(0.05) and y == [10e6, 110e6]
    a, y = sweep_hardening_curve(30e6, "same_modulus")
    assert (y[1] - y[0]) / a[1] == pytest.approx(2e9)          # plastic modulus 2 GPa kept
    a, y = sweep_hardening_curve(30e6, "same_ceiling")
    assert y[1] == 110e6 and (y[1] - y[0]) / a[1] == pytest.approx(2e9)
    with pytest.raises(InputError):
        sweep_hardening_curve(10e6, "other")
    with pytest.raises(InputError):
        sweep_hardening_curve(120e6, "same_ceiling")
