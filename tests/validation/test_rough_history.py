"""``rough_contact --history`` (issue 16 item 4): a tiny elastic and elastic-plastic cap loaded,
unloaded, sheared and released by the explicit solver, against the static elastic solve."""

import warnings

import pytest

from fem_grains.errors import InputError
from fem_grains.validation.rough_contact import RoughContactParams, run_rough_contact

#: A cap small enough for a test: 10 um elements, 1 N unloaded to 0.5 N, yield 100 MPa.
TINY = dict(forces="1", window=80e-6, h_patch=10e-6, h_far=30e-6, depth=60e-6, fine_depth=10e-6,
            yield_stress=100e6)


@pytest.fixture(scope="module")
def record():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 10 um elements are "coarse" for 0.5 N on purpose
        return run_rough_contact(RoughContactParams(**TINY), progress=False, bem=False)  # --yield-stress: --history


def test_history_runs_and_static_reference(record):
    (lev,) = record["series"]["history"]
    assert (lev["peak_force"], lev["unloaded_force"]) == (1.0, 0.5)
    e, pl, vg = (lev["runs"][k] for k in ("elastic", "plastic", "virgin"))
    # the servo holds the forces (its loop settles within the 8 T holds): 2 %
    for r in (e, pl):
        assert r["force_peak"] == pytest.approx(1.0, rel=0.02)
        assert r["force_unloaded"] == pytest.approx(0.5, rel=0.02)
    # the explicit elastic approach against the static solve of the same mesh: the penalty springs
    # (scale 4) add ~1/4 of a surface element's compliance, the dynamics a little more: 10 %
    assert e["approach_peak"] == pytest.approx(lev["static"]["approach"][1], rel=0.10)
    # sliding at Coulomb's mu F* (the shear runs to 2 delta_t,max): 2 %
    for r in (e, pl, vg):
        assert r["effective_mu"] == pytest.approx(0.2, rel=0.02)


def test_plasticity_leaves_a_residual_indentation(record):
    (lev,) = record["series"]["history"]
    e, pl, vg = (lev["runs"][k] for k in ("elastic", "plastic", "virgin"))
    assert pl["max_plastic_strain"] > 0 and pl["plastic_dissipation"] > 0
    # Hertz p0 at 1 N is 1.4 GPa against a 100 MPa yield: a flattened, wider contact
    assert pl["contact_area_peak"] > 1.5 * e["contact_area_peak"]
    assert pl["residual_indentation"] > 3 * e["residual_indentation"]
    # pre-loaded to 1 N, it keeps more contact at 0.5 N than the virgin contact loaded to 0.5 N
    assert pl["contact_area_unloaded"] >= vg["contact_area_unloaded"]
    assert pl["residual_indentation"] > vg["residual_indentation"]
    sc = record["scalars"]
    assert sc["history_yield_stress"] == 100e6
    assert sc["history_hardening"]["sigma_y"] == pytest.approx([100e6, 200e6])


def test_history_bad_input():
    with pytest.raises(InputError, match="mu"):
        run_rough_contact(RoughContactParams(**(TINY | {"mu": 0.0})), history=True, progress=False)
    with pytest.raises(InputError, match="unload-fraction"):
        run_rough_contact(RoughContactParams(**(TINY | {"unload_fraction": 0.0})), history=True, progress=False)
    with pytest.raises(InputError, match="yield"):  # 3 G = 87.5 GPa: outside small strain
        run_rough_contact(RoughContactParams(**(TINY | {"yield_stress": 1e11})), history=True, progress=False)
