"""The validation-case framework: a parameters dataclass becomes the options, bad values are
refused naming the option, and every case writes the same JSON contract."""

import argparse
import dataclasses
import importlib
import json
from dataclasses import dataclass

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.validation import cli, framework
from fem_grains.validation.framework import (RECORD_KEYS, Case, Curve, Switch, curve_chart, format_summary,
                                             make_record, param, params_record, validate_fields)


@dataclass
class ToyParams:
    size: float = param(1e-3, "size (m)", unit="length", check="positive")
    stress: float = param(5e6, "stress (Pa)", unit="pressure", check="nonneg")
    ratio: float = param(0.5, "a ratio", check=(0.0, 1.0))
    mode: str = param("a", "the mode", choices=("a", "b"))
    smooth: bool = param(True, "smooth it (default on)", negatable=True)
    values: tuple[float, ...] = param((1.0, 2.0), "some values", check="positive")
    count: int = param(3, "how many")
    step: float | None = param(None, "a step (s)", kind=float, check="positive")
    hidden: float = 7.0  # no help: not an option

    def validate(self) -> None:
        validate_fields(self, "toy")


def _toy_run(p, comm, out_dir=None, progress=True, extra=True):
    p.validate()
    x = np.linspace(0.0, 1.0, 5)
    return make_record("toy", params_record(p, extra=extra), 0.0123, 1.5,
                       series={"x": x.tolist(), "y": (p.size * x).tolist()},
                       scalars={"peak": p.size, "count": p.count}, solver={"steps": 10})


def _toy_plot(record, path):
    x = np.asarray(record["series"]["x"])
    y = np.asarray(record["series"]["y"])
    return curve_chart(path, x, [Curve(y, "r.", "computed"), Curve(y * 1.01, "k-", "theory")],
                       [Curve(y / (1.01 * y + 1e-300) - 1, "r-", "difference")], xlabel="x", ylabel="y",
                       title="toy")


TOY = Case("toy", ToyParams, _toy_run,
           options=("size", "stress", "ratio", "mode", "smooth", "values", "count", "step",
                    Switch("--no-extra", "leave the extra out", "extra", invert=True)),
           plot=_toy_plot, summary="toy: error {max_rel_error:.2f %}, peak {peak:.1f um}, wall {wall_s:.1f} s",
           help="a toy case", description="A toy case of the framework test.")


def _parser():
    p = argparse.ArgumentParser(prog="t")
    sub = p.add_subparsers(dest="case")
    TOY.add_parser(sub)
    return p


def test_dataclass_becomes_options():
    p = _parser()
    a = p.parse_args(["toy", "--size", "10um", "--stress", "2MPa", "--mode", "b", "--no-smooth", "--values", "3",
                      "4", "5", "--count", "2", "--step", "1e-8", "--no-extra"])
    params, switches = TOY.from_args(a)
    assert params.size == pytest.approx(10e-6) and params.stress == 2e6
    assert params.mode == "b" and params.smooth is False
    assert params.values == (3.0, 4.0, 5.0) and isinstance(params.values, tuple)
    assert params.count == 2 and isinstance(params.count, int) and params.step == 1e-8
    assert params.hidden == 7.0 and switches == {"extra": False}
    # defaults: the dataclass's own
    params, switches = TOY.from_args(p.parse_args(["toy"]))
    assert params == ToyParams() and switches == {"extra": True}
    # a field without help is no option; a choice outside the list is refused by argparse
    with pytest.raises(SystemExit):
        p.parse_args(["toy", "--hidden", "1"])
    with pytest.raises(SystemExit):
        p.parse_args(["toy", "--mode", "c"])
    with pytest.raises(SystemExit):
        p.parse_args(["toy", "--size", "10parsec"])


@pytest.mark.parametrize("field, value, option", [("size", -1e-3, "--size"), ("size", float("nan"), "--size"),
                                                  ("stress", -1.0, "--stress"), ("ratio", 1.0, "--ratio"),
                                                  ("mode", "c", "--mode"), ("values", (1.0, -2.0), "--values"),
                                                  ("step", 0.0, "--step")])
def test_bad_values_are_refused_naming_the_option(field, value, option):
    with pytest.raises(InputError, match=f"toy: {field} \\({option}"):
        dataclasses.replace(ToyParams(), **{field: value}).validate()


def test_record_contract_chart_and_summary(tmp_path, capsys):
    out = tmp_path / "toy.json"
    a = _parser().parse_args(["toy", "--size", "2mm", "--json", str(out), "--quiet"])
    assert a.func(a) == 0
    rec = json.loads(out.read_text())
    assert list(rec) == list(RECORD_KEYS)
    assert rec["params"]["size"] == pytest.approx(2e-3) and rec["params"]["mpi_ranks"] >= 1
    assert rec["params"]["extra"] is True and "hidden" in rec["params"]
    assert out.with_suffix(".png").is_file()
    line = capsys.readouterr().out
    assert line.startswith("toy: error 1.23 %, peak 2000.0 um, wall 1.5 s; chart ")
    # extra keys go between scalars and solver; no solver key when there is none
    assert list(make_record("c", {}, 0.0, 0.0, {}, {}, {"s": 1}, energies={})) == [*RECORD_KEYS[:-1], "energies",
                                                                                   "solver"]
    assert "solver" not in make_record("c", {}, 0.0, 0.0, {}, {}, runs=[])


def test_summary_units():
    rec = {"case": "c", "max_rel_error": 0.5, "wall_s": 2.0, "params": {"a": 1.0}, "scalars": {"a": 2e-6, "e": 3e-6}}
    assert format_summary("{max_rel_error:.1f %} {a:.0f um} {e:.1f uJ} {wall_s:.0f} s", rec) == "50.0 % 2 um 3.0 uJ 2 s"


@pytest.mark.parametrize("name", cli.CASE_MODULES)
def test_every_case_declares_its_options(name):
    """Each case's options are fields (or switches) with help, its default parameters are
    valid, and a non-finite or negative number in a checked field is refused naming it."""
    case = importlib.import_module(name).CASE
    fields = {f.name: f for f in dataclasses.fields(case.params)}
    for opt in case.options:
        if not isinstance(opt, Switch):
            assert fields[opt].metadata.get("help"), f"{case.name}: option {opt} has no help text"
    case.params().validate()
    checked = [f for f in dataclasses.fields(case.params) if f.metadata.get("check") and f.name in case.options
               and isinstance(getattr(case.params(), f.name), float)]
    assert checked, case.name
    for f in checked:
        with pytest.raises(InputError, match=framework.flag_of(f)):
            dataclasses.replace(case.params(), **{f.name: float("nan")}).validate()
