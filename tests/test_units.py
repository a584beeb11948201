"""Explicit unit conversion (fem_grains.units): the only place where non-SI units enter."""

import pytest

from fem_grains.errors import InputError
from fem_grains.units import to_si


@pytest.mark.parametrize("value, kind, si", [
    ("5um", "length", 5e-6), ("1.1 mm", "length", 1.1e-3), ({"value": 300, "unit": "um"}, "length", 3e-4),
    (3e-6, "length", 3e-6), ("63GPa", "pressure", 63e9), ("50 kPa", "pressure", 5e4),
    ("20us", "time", 2e-5), ("2ns", "time", 2e-9), ("1.5ms", "time", 1.5e-3), (0.1, "time", 0.1),
])
def test_conversions(value, kind, si):
    assert to_si(value, kind) == pytest.approx(si, rel=1e-15)


@pytest.mark.parametrize("value, kind, match", [
    ("5 furlongs", "length", "unknown length unit"), ("20 um", "time", "unknown time unit"),
    ("fast", "time", "cannot read"), ("nan", "pressure", "cannot read|not finite"),
    ({"value": 1, "units": "m"}, "length", "expected"),
])
def test_bad_units_are_named(value, kind, match):
    with pytest.raises(InputError, match=match):
        to_si(value, kind, name="loading.time")


@pytest.mark.parametrize("value, voxels", [
    ("8vox", 8.0), ("1.5vox", 1.5), (5, 5.0), ("5", 5.0), ("40um", 4.0), ({"value": 20, "unit": "um"}, 2.0),
    (None, 3.0),
])
def test_length_or_voxels(value, voxels):
    from fem_grains.units import length_or_voxels

    # 10 um voxels; None takes the default (3 voxels); exact in binary except 40e-6 / 10e-6 (one rounding)
    assert length_or_voxels(value, 10e-6, 3.0, "meshing.size") == pytest.approx(voxels, rel=4e-16)


@pytest.mark.parametrize("value, match", [("eightvox", "cannot read"), ("5 furlongs", "unknown length unit"),
                                          (True, "expected a length")])
def test_length_or_voxels_names_bad_input(value, match):
    from fem_grains.units import length_or_voxels

    with pytest.raises(InputError, match=f"meshing.size: .*{match}|{match}"):
        length_or_voxels(value, 10e-6, 3.0, "meshing.size")
