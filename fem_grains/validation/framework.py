"""One framework for the validation cases: parameters, command line, JSON record, summary, charts.

A case module holds its physics: a parameters dataclass whose fields are declared with
:func:`param` (default, help text, unit, choices, checks), a ``run`` function returning the
record, and what it compares with (theory, a reference solution). It declares itself as a
:class:`Case`; this module does the plumbing every case shares:

The parameter declarations (:func:`param`, :func:`validate_fields`, :func:`make_record`) live in
:mod:`fem_grains.params` (shared with the workflow's FCC triaxial test) and are re-exported here.

* :meth:`Case.add_parser` turns the dataclass into ``argparse`` options (lengths, pressures and
  times parsed by :func:`fem_grains.units.to_si`; a bool field becomes ``--x/--no-x``);
* :func:`validate_fields` refuses a bad value with an :class:`~fem_grains.errors.InputError`
  that names the field and its option, before any meshing (the ``_validate_*`` helpers);
* :func:`make_record` builds the JSON contract ``{"case", "params", "max_rel_error", "wall_s",
  "series", "scalars", "solver"}`` (a case may add e.g. ``"energies"``);
* :meth:`Case.main` runs the case under MPI, writes the JSON and the PNG next to it and prints
  the summary line;
* :func:`curve_chart` draws the standard chart: the computed series against theory or a
  reference, with a panel of their relative differences (energy charts:
  :func:`fem_grains.analysis.energy.plot_energies`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import string
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem_grains.plotting import pyplot
from fem_grains.params import (RECORD_KEYS, add_field_option, flag_of, length, make_record,
                               override, param, params_record, pressure, time_span, validate_fields)

__all__ = ["RECORD_KEYS", "Case", "Curve", "Switch", "as_float_array", "common_arguments", "curve_chart",
           "energy_residual", "finite_or_none", "flag_of", "format_summary", "length", "make_record", "override",
           "param", "params_record", "pressure", "pyplot", "save_with_energies", "time_span", "validate_fields"]


def energy_residual(energies) -> float:
    """Relative energy-balance residual of a solver's :class:`Energies`."""
    return abs(energies.residual()) / energies.scale()


# ---------------------------------------------------------------------------------------------
# the summary line
# ---------------------------------------------------------------------------------------------
#: Units a summary field may be printed in, and their factor from SI.
SUMMARY_UNITS = {"%": 100.0, "um": 1e6, "uJ": 1e6, "kPa": 1e-3, "mm": 1e3}


class _SummaryFormatter(string.Formatter):
    """``{name:.2f %}`` prints 100 x the value and " %" (likewise um, uJ, kPa, mm)."""

    def format_field(self, value: Any, format_spec: str) -> str:
        spec, _, unit = format_spec.partition(" ")
        if not unit:
            return format(value, format_spec)
        return format(value * SUMMARY_UNITS[unit], spec) + " " + unit


def format_summary(template: str, record: dict) -> str:
    """The summary line of ``record`` from a ``str.format`` template over its params, its scalars
    and its top-level numbers (``max_rel_error``, ``wall_s``), in that order of precedence from
    last to first; a format spec may end with a unit of :data:`SUMMARY_UNITS`
    (``"error {max_rel_error:.2f %}"``)."""
    names = record["params"] | record["scalars"] | {k: v for k, v in record.items() if not isinstance(v, dict)}
    return _SummaryFormatter().vformat(template, (), names)


# ---------------------------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Switch:
    """A command-line flag that is not a parameter: ``store_true`` passed to ``run`` as
    ``keyword`` (negated with ``invert``, e.g. ``--no-reference`` as ``reference=False``)."""

    flag: str
    help: str
    keyword: str
    invert: bool = False

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


def common_arguments(p: argparse.ArgumentParser) -> None:
    """Options every case shares: where to write, and how loud."""
    p.add_argument("--json", type=Path, default=None, help="write the JSON record here")
    p.add_argument("--png", type=Path, default=None, help="chart (default: next to the JSON, or ./CASE.png)")
    p.add_argument("--out", type=Path, default=None, help="folder for run outputs (last good state if it diverges)")
    p.add_argument("--quiet", action="store_true", help="no progress line")


@dataclass(frozen=True)
class Case:
    """A validation case as the command line sees it.

    Attributes
    ----------
    name
        ``fem-grains validate NAME``.
    params
        The parameters dataclass (fields from :func:`param`).
    run
        ``run(params, comm, out_dir=..., progress=..., **switches) -> record``.
    options
        The options in ``--help`` order: field names of ``params`` and :class:`Switch` es.
    plot
        ``plot(record, path) -> Path``.
    summary
        The headline numbers: a :func:`format_summary` template, or ``summary(record) -> str``.
    help, description
        One line for the list of cases; the case's ``--help`` text (its module docstring).
    raw_description
        Keep the description's line breaks in ``--help``.
    """

    name: str
    params: type
    run: Callable[..., dict]
    options: tuple
    plot: Callable[[dict, Any], Path]
    summary: str | Callable[[dict], str]
    help: str
    description: str | None = None
    raw_description: bool = False

    def _fields(self) -> dict[str, dataclasses.Field]:
        return {f.name: f for f in dataclasses.fields(self.params)}

    def add_parser(self, cases: argparse._SubParsersAction) -> argparse.ArgumentParser:
        """The case's sub-parser: one option per entry of ``options``, then the common ones."""
        kw = {"formatter_class": argparse.RawDescriptionHelpFormatter} if self.raw_description else {}
        p = cases.add_parser(self.name, help=self.help, description=self.description, **kw)
        fields, defaults = self._fields(), self.params()
        for opt in self.options:
            if isinstance(opt, Switch):
                p.add_argument(opt.flag, action="store_true", help=opt.help)
            else:
                add_field_option(p, fields[opt], getattr(defaults, opt))
        common_arguments(p)
        p.set_defaults(func=self.main)
        return p

    def from_args(self, args: argparse.Namespace) -> tuple[Any, dict]:
        """(parameters, run keywords) from parsed options; fields not on the command line keep
        their defaults."""
        defaults, values, switches = self.params(), {}, {}
        for opt in self.options:
            if isinstance(opt, Switch):
                on = bool(getattr(args, opt.dest))
                switches[opt.keyword] = (not on) if opt.invert else on
                continue
            v = getattr(args, opt)
            values[opt] = tuple(v) if isinstance(getattr(defaults, opt), tuple) and isinstance(v, list) else v
        return self.params(**values), switches

    def summary_line(self, record: dict) -> str:
        """The case's one-line summary of ``record``."""
        return format_summary(self.summary, record) if isinstance(self.summary, str) else self.summary(record)

    def main(self, args: argparse.Namespace) -> int:
        """Run the case from parsed options; write the JSON record and the chart on rank 0, print
        the summary line."""
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
        params, switches = self.from_args(args)
        record = self.run(params, comm, out_dir=args.out, progress=not args.quiet, **switches)
        record["params"]["mpi_ranks"] = comm.size
        if comm.rank == 0:
            png = args.png or (args.json.with_suffix(".png") if args.json else Path(f"{record['case']}.png"))
            if args.json:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps(record, indent=1))
            self.plot(record, png)
            print(self.summary_line(record) + f"; chart {png}" + (f", record {args.json}" if args.json else ""))
        return 0


# ---------------------------------------------------------------------------------------------
# the standard chart
# ---------------------------------------------------------------------------------------------
@dataclass
class Curve:
    """One line of a chart: values, matplotlib format string, label, other keywords, and its own
    abscissa ``x`` where it is not the chart's."""

    y: Any
    fmt: str
    label: str
    kw: dict = field(default_factory=dict)
    x: Any = None


def curve_chart(path, x, curves: Sequence[Curve], errors: Sequence[Curve] = (), *, xlabel: str, ylabel: str,
                title: str, error_title: str = "", error_x=None, error_ylabel: str = "relative difference (%)",
                hlines: Sequence[tuple[float, str]] = (), vlines: Sequence[float] = (), figsize=None,
                dpi: int = 130, legend: dict | None = None) -> Path:
    """The standard validation chart: the computed series against theory or a reference (left),
    and their relative differences in per cent (right; omitted without ``errors``).

    Curves whose values are all NaN are skipped. ``hlines`` are ``(y, label)`` dotted reference
    levels on the left panel, ``vlines`` x positions marked there. ``error_x`` is the abscissa
    of the error curves (default ``x``).
    """
    from fem_grains.plotting import save_figure

    plt = pyplot()

    panels = 2 if errors else 1
    fig, axs = plt.subplots(1, panels, figsize=figsize or ((11, 4.2) if panels == 2 else (6.5, 4.5)), squeeze=False)
    ax = axs[0, 0]
    for y, label in hlines:
        ax.axhline(y, color="0.5", lw=0.6, ls=":", label=label)
    for xv in vlines:
        ax.axvline(xv, color="0.6", lw=0.6, ls=":")
    for c in curves:
        y = np.asarray(c.y, dtype=float)
        if np.any(np.isfinite(y)):
            ax.plot(x if c.x is None else c.x, y, c.fmt, label=c.label, **c.kw)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(**(legend or {}))
    if errors:
        bx = axs[0, 1]
        for c in errors:
            y = np.asarray(c.y, dtype=float)
            if np.any(np.isfinite(y)):
                bx.plot(x if error_x is None else error_x, 100.0 * y, c.fmt, label=c.label, **c.kw)
        bx.axhline(0, color="k", lw=0.5)
        bx.set_xlabel(xlabel)
        bx.set_ylabel(error_ylabel)
        bx.legend()
        bx.set_title(error_title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=dpi)


def save_with_energies(fig, path, record: dict, title: str, scale: float = 1.0, dpi: int = 130) -> Path:
    """Save a case's chart ``fig`` at ``path`` and, when the record holds ``energies``, their
    chart next to it, ``<stem>_energy.png`` (:func:`fem_grains.analysis.energy.plot_energies`;
    ``scale`` multiplies every energy, e.g. 4 for an octant's energies per contact)."""
    from fem_grains.analysis.energy import plot_energies
    from fem_grains.plotting import save_figure

    path = save_figure(fig, path, dpi=dpi)
    if record.get("energies"):
        plot_energies(record["energies"], path.with_name(path.stem + "_energy.png"), scale=scale, title=title)
    return path


def finite_or_none(values) -> list:
    """A list for JSON: NaN -> None."""
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(values, dtype=float)]


def as_float_array(values) -> np.ndarray:
    """A JSON list (None for missing) as a float array (NaN for missing)."""
    return np.array([np.nan if v is None else v for v in values], dtype=float)
