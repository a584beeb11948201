"""Bad material input raises InputError naming the body and the offending value."""

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.solver.materials.hardening import (
    HardeningCurve,
    bilinear_hardening,
    elastic_perfectly_plastic,
    linear_hardening,
)
from fem_grains.solver.materials import J2Plastic, LinearElastic, material_from_mapping

GOOD = ([0.0, 0.05], [10e6, 110e6])


@pytest.mark.parametrize(
    "kwargs, value",
    [
        (dict(E=0.0), "0.0"),
        (dict(E=-63e9), "-63000000000.0"),
        (dict(E=math.nan), "nan"),
        (dict(E=math.inf), "inf"),
        (dict(E="stiff"), "stiff"),
        (dict(nu=0.5), "0.5"),
        (dict(nu=-1.0), "-1.0"),
        (dict(nu=0.7), "0.7"),
        (dict(nu=math.nan), "nan"),
        (dict(rho=0.0), "0.0"),
        (dict(rho=-2500.0), "-2500.0"),
    ],
)
@pytest.mark.parametrize("cls", ["elastic", "j2"])
def test_elastic_constants(cls, kwargs, value):
    args = dict(E=63e9, nu=0.22, rho=2500.0) | kwargs
    with pytest.raises(InputError) as err:
        if cls == "elastic":
            LinearElastic(**args, name="grain 17")
        else:
            J2Plastic(**args, hardening=GOOD, name="grain 17")
    msg = str(err.value)
    assert "grain 17" in msg and value in msg


@pytest.mark.parametrize(
    "curve, fragment",
    [
        (([0.0, 0.05, 0.05], [10e6, 50e6, 110e6]), "strictly increasing"),
        (([0.0, 0.05, 0.02], [10e6, 50e6, 110e6]), "strictly increasing"),
        (([0.0, 0.05], [110e6, 10e6]), "softening"),
        (([0.0, 0.05], [-10e6, 10e6]), "-10000000.0"),
        (([0.0], [0.0]), "positive"),
        (([0.01, 0.05], [10e6, 110e6]), "start at plastic strain 0"),
        (([0.0, math.nan], [10e6, 110e6]), "not finite"),
        (([0.0, 0.05], [10e6, math.inf]), "not finite"),
        (([0.0, 0.05], [10e6]), "2 plastic strains but 1"),
        (([[0.0, 0.05]], [[10e6, 110e6]]), "1-D"),
        (([], []), "empty"),
        ((["a"], [1e6]), "not a list of numbers"),
        (([0.0], [200e9]), "small strain"),  # 200 GPa (units slip, MPa meant): above 3 G
        (42.0, "pair"),
        ({"eps_p": [0.0]}, "sigma_y"),
    ],
)
def test_hardening_curve(curve, fragment):
    with pytest.raises(InputError) as err:
        J2Plastic(63e9, 0.22, 2500.0, curve, name="grain 17")
    msg = str(err.value)
    assert "grain 17" in msg and fragment in msg


def test_flat_segments_are_fine():
    m = J2Plastic(63e9, 0.22, 2500.0, ([0.0, 0.01, 0.02], [50e6, 50e6, 80e6]), name="g")
    assert not m.hardening.is_perfectly_plastic
    epp = J2Plastic(63e9, 0.22, 2500.0, elastic_perfectly_plastic(1e8))
    assert epp.hardening.is_perfectly_plastic


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: bilinear_hardening(100e6, 63e9, 63e9, name="s"), "below Young's modulus"),
        (lambda: bilinear_hardening(100e6, 63e9, 70e9, name="s"), "70000000000.0"),
        (lambda: bilinear_hardening(100e6, 63e9, -1e9, name="s"), "softening"),
        (lambda: bilinear_hardening(-100e6, 63e9, 20e9, name="s"), "-100000000.0"),
        (lambda: linear_hardening(100e6, -5e9, name="s"), "softening"),
        (lambda: linear_hardening(100e6, 5e9, eps_p_max=0.0, name="s"), "eps_p_max"),
        (lambda: elastic_perfectly_plastic(math.nan, name="s"), "nan"),
        (lambda: elastic_perfectly_plastic(-1.0, name="s"), "-1.0"),
    ],
)
def test_helpers(call, fragment):
    with pytest.raises(InputError) as err:
        call()
    assert "'s'" in str(err.value) and fragment in str(err.value)


def test_bilinear_conversion_and_curve_values():
    # Tangent E_t = 20 GPa, E = 63 GPa (App. B.3): H = E E_t / (E - E_t).
    a, y = bilinear_hardening(100e6, 63e9, 20e9, eps_p_max=0.1)
    assert a.tolist() == [0.0, 0.1]
    assert (y[1] - y[0]) / 0.1 == pytest.approx(63e9 * 20e9 / 43e9, rel=1e-14)
    # Uniaxial check of the tangent meaning: d sigma / d eps_total = (1/E + 1/H)^-1 = E_t.
    H = (y[1] - y[0]) / 0.1
    assert 1.0 / (1.0 / 63e9 + 1.0 / H) == pytest.approx(20e9, rel=1e-14)
    c = HardeningCurve(*GOOD)
    assert c.yield_stress(0.025) == pytest.approx(60e6, rel=1e-15)
    assert c.yield_stress(0.5) == 110e6  # perfectly plastic beyond the last point
    assert c.plastic_work(0.1) == pytest.approx(0.5 * 120e6 * 0.05 + 110e6 * 0.05, rel=1e-15)


def test_wrong_shapes_and_state():
    m = J2Plastic(63e9, 0.22, 2500.0, GOOD, name="grain 3")
    st = m.new_state(4)
    for bad in (np.zeros((4, 3)), np.zeros(6), np.zeros((4, 6), dtype=np.float32), [[0.0] * 6]):
        with pytest.raises(InputError, match="grain 3.*shape"):
            m.stress(bad, st)
    with pytest.raises(InputError, match="grain 3.*state is for 4 points, strain for 5"):
        m.stress(np.zeros((5, 6)), st)
    with pytest.raises(InputError, match="grain 3"):
        m.stress(np.zeros((4, 6)), None)
    with pytest.raises(InputError, match="grain 3.*out"):
        m.stress(np.zeros((4, 6)), st, out=np.zeros((4, 5)))
    with pytest.raises(InputError, match="grain 3"):
        m.new_state(-1)


def test_material_from_mapping():
    m = material_from_mapping({"model": "j2", "E": "63 GPa", "nu": 0.3, "rho": 2500,
                               "yield_stress": "100 MPa", "tangent_modulus": "20 GPa"}, name="sph")
    assert isinstance(m, J2Plastic) and m.E == 63e9
    assert m.hardening.slopes[0] == pytest.approx(63e9 * 20e9 / 43e9, rel=1e-14)
    m = material_from_mapping({"model": "j2", "E": 100e9, "nu": 0.15, "rho": 2650,
                               "hardening": {"eps_p": [0, 0.05], "sigma_y": [10e6, 110e6]}})
    assert m.hardening.sigma_y.tolist() == [10e6, 110e6]
    m = material_from_mapping({"model": "j2", "E": 63e9, "nu": 0.22, "rho": 2500,
                               "yield_stress": 100e6})
    assert m.hardening.is_perfectly_plastic
    assert isinstance(material_from_mapping({"E": 63e9, "nu": 0.22, "rho": 2500}), LinearElastic)
    for spec, frag in [
        ({"model": "drucker_prager", "E": 1e9, "nu": 0.2, "rho": 1}, "unknown material model"),  # "damage" exists (App. C)
        ({"E": 1e9, "nu": 0.2}, "missing rho"),
        ({"E": 1e9, "nu": 0.2, "rho": 1, "yield_stress": 1e6}, "unknown keys"),
        ({"model": "j2", "E": 1e9, "nu": 0.2, "rho": 1}, "needs yield_stress"),
        ({"model": "j2", "E": 1e9, "nu": 0.2, "rho": 1, "yield_stress": 1e6,
          "tangent_modulus": 1e8, "plastic_modulus": 1e8}, "not both"),
    ]:
        with pytest.raises(InputError, match=frag):
            material_from_mapping(spec, name="sph")
