"""Explicit unit conversion: everything inside fem-grains is SI.

A scene file or a command line may give a length as ``"5um"``, ``"1.1 mm"``, ``"3e-6"`` (metres)
or ``{value = 300, unit = "um"}``, a pressure as ``"63GPa"``, a time as ``"20us"``; these helpers
are the only place that converts. An element size may also be given in voxels of an image
(``"5vox"`` or a bare number): :func:`length_or_voxels`.
"""

from __future__ import annotations

import math
import re
from typing import Any

from fem_grains.errors import InputError

__all__ = ["to_si", "length_or_voxels"]

_LENGTH = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6, "nm": 1e-9, "cm": 1e-2}
_PRESSURE = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9}
_TIME = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6, "ns": 1e-9}
_TABLES = {"length": _LENGTH, "pressure": _PRESSURE, "time": _TIME}
_NUM_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-zµμ]*)\s*$")


def to_si(value: Any, kind: str = "length", name: str = "value") -> float:
    """Convert ``value`` to SI.

    Parameters
    ----------
    value
        A number (already SI), a string such as ``"5um"`` or ``"63 GPa"``, or a mapping
        ``{"value": 300, "unit": "um"}``.
    kind
        ``"length"``, ``"pressure"`` or ``"time"``.
    name
        Name of the quantity, used in error messages.

    Returns
    -------
    float
        The value in metres, pascals or seconds.
    """
    table = _TABLES[kind]
    if isinstance(value, dict):
        unknown = set(value) - {"value", "unit"}
        if unknown or "value" not in value:
            raise InputError(f"{name}: expected {{value = ..., unit = ...}}, got keys {sorted(value)}")
        number, unit = value["value"], value.get("unit", "")
    elif isinstance(value, str):
        match = _NUM_UNIT.match(value)
        if not match:
            raise InputError(f"{name}: cannot read {value!r} as a {kind} (e.g. '5um', '1.1mm')")
        number, unit = float(match.group(1)), match.group(2)
    else:
        number, unit = value, ""
    try:
        number = float(number)
    except (TypeError, ValueError):
        raise InputError(f"{name}: {value!r} is not a number") from None
    if unit and unit not in table:
        raise InputError(f"{name}: unknown {kind} unit {unit!r}; use one of {sorted(table)}")
    out = number * (table[unit] if unit else 1.0)
    if not math.isfinite(out):
        raise InputError(f"{name}: {value!r} is not finite")
    return out


def length_or_voxels(value: Any, voxel: float, default_vox: float, name: str = "value") -> float:
    """A length in voxels of an image: ``"8vox"``, ``8`` or ``"8"`` (voxels), or a length such as
    ``"40um"`` or ``{value = 40, unit = "um"}`` (divided by ``voxel``).

    Parameters
    ----------
    value
        The length; None gives ``default_vox``.
    voxel
        Voxel edge (m).
    default_vox
        Value (voxels) when ``value`` is None.
    name
        Name of the quantity, used in error messages.

    Returns
    -------
    float
        The length in voxels.
    """
    if value is None:
        return float(default_vox)
    if isinstance(value, bool):
        raise InputError(f"{name}: expected a length ('40um') or voxels ('8vox'), got {value!r}")
    if isinstance(value, (int, float)):
        out = float(value)  # a bare number is in voxels
    else:
        text = value.strip() if isinstance(value, str) else None
        if text is not None and text.endswith("vox"):
            try:
                out = float(text[:-3])
            except ValueError:
                raise InputError(f"{name}: cannot read {value!r} as voxels (e.g. '8vox')") from None
        else:
            try:
                out = float(text) if text is not None else None
            except ValueError:
                out = None
            if out is None:
                out = to_si(value, "length", name) / voxel
    if not math.isfinite(out):
        raise InputError(f"{name}: {value!r} is not finite")
    return out
