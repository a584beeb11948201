"""Declared parameters: dataclass fields that carry their help text, unit and checks.

The shared plumbing of every command that is configured by a parameters dataclass (the
validation cases, the FCC triaxial test that a scene and a case share): :func:`param` declares a
field (default, help, unit, checks, choices), :func:`validate_fields` refuses a bad value with an
:class:`~fem_grains.errors.InputError` naming the field and its option,
:func:`add_field_option` turns a field into an ``argparse`` option (lengths, pressures and times
parsed by :func:`fem_grains.units.to_si`), and :func:`make_record` / :func:`params_record` build
the JSON record ``{"case", "params", "max_rel_error", "wall_s", "series", "scalars", "solver"}``
that validation cases and benchmarks share. Shared ground: imports only errors and units.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from dataclasses import field
from typing import Any

from fem_grains.errors import InputError, check_positive
from fem_grains.units import to_si

__all__ = ["RECORD_KEYS", "add_field_option", "field_label", "flag_of", "length", "make_record", "override", "param",
           "params_record", "pressure", "time_span", "validate_fields"]

#: Keys every record holds, in this order (a case may add more between ``scalars`` and ``solver``).
RECORD_KEYS = ("case", "params", "max_rel_error", "wall_s", "series", "scalars", "solver")


def length(text: str) -> float:
    """argparse type: a length such as '10um' or '1.1mm' (plain numbers are metres)."""
    return to_si(text, "length", "length")


def pressure(text: str) -> float:
    """argparse type: a stress or modulus such as '63GPa' (plain numbers are pascals)."""
    return to_si(text, "pressure", "pressure")


def time_span(text: str) -> float:
    """argparse type: a time such as '20us' (plain numbers are seconds)."""
    return to_si(text, "time", "time")


_UNIT_TYPES = {"length": length, "pressure": pressure, "time": time_span}


def param(default: Any = dataclasses.MISSING, help: str | None = None, *, unit: str | None = None,
          check: str | tuple | None = None, choices: Sequence[str] | None = None, flag: str | None = None,
          kind: type | None = None, negatable: bool = False, default_factory: Any = dataclasses.MISSING) -> Any:
    """A parameter field: its default and what the framework needs to expose and check it.

    Parameters
    ----------
    default, default_factory
        As for :func:`dataclasses.field`.
    help
        Help text of its command-line option.
    unit
        ``"length"``, ``"pressure"`` or ``"time"``: the option accepts units ('10um', '63GPa').
    check
        ``"positive"`` (finite, > 0), ``"nonneg"`` (finite, >= 0), or ``(lo, hi)``: the open
        interval lo < value < hi. A field whose value is None is not checked.
    choices
        The allowed strings.
    flag
        The option (default ``--`` and the field name with ``-`` for ``_``).
    kind
        The option's type when the default does not tell (e.g. ``float`` for a None default).
    negatable
        A bool field: ``--x/--no-x`` (``argparse.BooleanOptionalAction``).
    """
    meta = {"help": help, "unit": unit, "check": check, "choices": tuple(choices) if choices else None,
            "flag": flag, "kind": kind, "negatable": negatable}
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


def override(base: type, name: str, default: Any, help: str | None = None) -> Any:
    """The field ``name`` of the parameters dataclass ``base`` with another default (and help
    text, if given; unit and checks kept): ``Fn: float = override(ContactSphereParams, "Fn", 40.0)``
    in a subclass."""
    f = next(f for f in dataclasses.fields(base) if f.name == name)
    return field(default=default, metadata=dict(f.metadata) | ({"help": help} if help else {}))


def flag_of(f: dataclasses.Field) -> str:
    """The command-line option of a parameter field."""
    return f.metadata.get("flag") or "--" + f.name.replace("_", "-")


def field_label(f: dataclasses.Field) -> str:
    """A parameter as an error message names it: field, option and (the start of) its help."""
    text = (f.metadata.get("help") or "").split("; ")[0]
    return f"{f.name} ({flag_of(f)}{': ' + text if text else ''})"


def _validate_interval(value: float, lo: float, hi: float, what: str, where: str) -> None:
    if not (isinstance(value, (int, float)) and lo < value < hi):
        raise InputError(f"{where}: {what} must be in ({lo:g}, {hi:g}), got {value!r}")


def validate_fields(p: Any, where: str) -> None:
    """Check every field of the parameters dataclass ``p`` that declares a ``check`` or
    ``choices`` (see :func:`param`); the message names the field and its option. A None value
    is not checked."""
    for f in dataclasses.fields(p):
        check, choices, value = f.metadata.get("check"), f.metadata.get("choices"), getattr(p, f.name)
        if value is None:
            continue
        what = field_label(f)
        for v in (value if isinstance(value, (list, tuple)) else (value,)):
            if check in ("positive", "nonneg"):
                check_positive(v, what, where, allow_zero=check == "nonneg")
            elif check is not None:
                _validate_interval(v, check[0], check[1], what, where)
        if choices and value not in choices:
            raise InputError(f"{where}: {what} must be one of {', '.join(choices)}, got {value!r}")


def params_record(p: Any, **extra: Any) -> dict:
    """The ``params`` of a record: the dataclass's fields (less a free-form ``extra``) and ``extra``."""
    return {k: v for k, v in dataclasses.asdict(p).items() if k != "extra"} | extra


def make_record(case: str, params: dict, max_rel_error: float | None, wall_s: float, series: dict,
                scalars: dict, solver: dict | None = None, **more: Any) -> dict:
    """The JSON record of a case, keys in the order of :data:`RECORD_KEYS` (``more``, e.g.
    ``energies``, before ``solver``; no ``solver`` key when it is None)."""
    rec = {"case": case, "params": params, "max_rel_error": max_rel_error, "wall_s": wall_s,
           "series": series, "scalars": scalars} | more
    if solver is not None:
        rec["solver"] = solver
    return rec


def add_field_option(p: argparse.ArgumentParser, f: dataclasses.Field, default: Any) -> None:
    meta = f.metadata
    if meta.get("negatable"):
        p.add_argument(flag_of(f), dest=f.name, action=argparse.BooleanOptionalAction, default=default,
                       help=meta.get("help"))
        return
    kw: dict[str, Any] = {"dest": f.name, "help": meta.get("help")}
    sample = default[0] if isinstance(default, (list, tuple)) and default else default
    if meta.get("unit"):
        kw["type"] = _UNIT_TYPES[meta["unit"]]
    elif meta.get("choices"):
        kw["choices"] = meta["choices"]
    elif meta.get("kind") is not None:
        kw["type"] = meta["kind"]
    elif isinstance(sample, int) and not isinstance(sample, bool):
        kw["type"] = int
    else:
        kw["type"] = float
    if isinstance(default, (list, tuple)):
        kw["nargs"] = "+"
        default = list(default)
    p.add_argument(flag_of(f), default=default, **kw)
