"""Validation case ``membrane``: the thin-cylinder closed form and the pressure's work."""

import pytest

from fem_grains.errors import InputError
from fem_grains.validation.membrane import MembraneParams, closed_form, run_membrane


def test_membrane_meets_the_closed_form_and_the_work():
    p = MembraneParams(load_periods=6.0, hold_periods=5.0, n_records=20)
    rec = run_membrane(p, progress=False)
    sc = rec["scalars"]
    u_lin, u_green = closed_form(p)
    assert sc["radial_displacement_theory"] == pytest.approx(u_lin)
    # at the default mesh (R/8): faceting -0.17 % (O(h^2)) on top of the Green strain's
    # -eps/2 = -0.56 % against the small-strain closed form; target 1 %
    assert rec["max_rel_error"] < 0.01
    assert abs(sc["rel_error_vs_green"]) < 0.004
    # the pressure forces' work is p dV to the trapezoidal rule's O(dt^2): round-off level here
    assert abs(rec["work"]["rel_error"]) < 1e-5
    assert abs(sc["energy_balance_residual"]) < 1e-5
    assert sc["kinetic_to_strain"] < 1e-6


def test_faceting_error_converges_at_second_order():
    errs = []
    for n in (4, 8):
        p = MembraneParams(element_size=5.5e-3 / n, load_periods=6.0, hold_periods=5.0, n_records=5)
        errs.append(abs(run_membrane(p, progress=False)["scalars"]["rel_error_vs_green"]))
    assert 3.0 < errs[0] / errs[1] < 5.0


@pytest.mark.parametrize("kw, word", [({"thickness": 0.0}, "thickness"), ({"nu": 0.5}, "nu"),
                                      ({"pressure": -1.0}, "pressure"), ({"pressure": 50e6}, "small-strain")])
def test_bad_input_before_stepping(kw, word):
    with pytest.raises(InputError, match=word):
        run_membrane(MembraneParams(**kw), progress=False)
