"""App. B's elastic torsion case (``torsion_appB``, Fig. B-5) on a coarse mesh, through its CLI.

One run (MR 0.2, h = 40 um = a/2.7 at the contact, about 10 s on one core) checked for the JSON
record it writes and for the physics of Sec. B.2: the platen held after a 10 um approach, then
twisted by 0.04 rad, against Lubkin's exact moment (Eqs. B-1/B-2) with F_N the measured force.
"""

import json
import math

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest

from fem_grains import theory
from fem_grains.cli import main
from fem_grains.errors import InputError
from fem_grains.validation.torsion_appB import TorsionAppBParams

SERIES = {"twist_angle", "twisting_moment", "moment_lubkin", "moment_deresiewicz", "normal_force"}
SCALARS = {"normal_force", "normal_force_hertz", "moment_at_end", "full_slip_moment", "rms_vs_lubkin",
           "rms_vs_deresiewicz", "contact_radius", "frictional_dissipation", "max_kinetic_to_internal",
           "energy_balance_residual"}


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    out = tmp_path_factory.mktemp("appB") / "appB.json"
    assert main(["validate", "torsion_appB", "--mr", "0.2", "--h-contact", "40um", "--json", str(out), "--quiet"]) == 0
    assert out.with_suffix(".png").is_file()
    return json.loads(out.read_text())


def test_record_layout(record):
    assert list(record) == ["case", "params", "max_rel_error", "wall_s", "series", "scalars", "solver"]
    assert record["case"] == "torsion_appB"
    assert set(record["series"]) == SERIES and set(record["scalars"]) == SCALARS
    pr = record["params"]
    assert pr["mr"] == 0.2 and pr["h_contact"] == pytest.approx(40e-6)
    assert pr["delta_n"] == 10e-6 and pr["beta_end"] == 0.04 and pr["nu"] == 0.3 and pr["mpi_ranks"] >= 1
    assert {"Fn_measured", "contact_radius", "G", "r_core"} <= set(pr)
    n = len(record["series"]["twist_angle"])
    assert n > 20 and all(len(v) == n for v in record["series"].values())
    assert record["max_rel_error"] == record["scalars"]["rms_vs_lubkin"]


def test_normal_force_against_hertz(record):
    # Hertz (Eq. 4-2, half-space) at the 10 um approach is a lower bound: the finite half sphere on
    # its symmetry plane and rigid core is stiffer (+8.3 % at MR 0.09, h = a/8, docs/contact_cases.md;
    # +11 % on this coarse mesh), so between Hertz and 15 % above it
    sc = record["scalars"]
    f_hertz = float(theory.hertz_force(10e-6, 1.1e-3, 63e9, 0.3))
    assert sc["normal_force_hertz"] == pytest.approx(f_hertz, rel=1e-12)
    assert f_hertz < sc["normal_force"] < 1.15 * f_hertz
    # the platen is held after the approach: the normal force stays while it twists (the twist
    # loads the contact tangentially only; within 2 % for the records' dynamic ripple)
    fn = np.asarray(record["series"]["normal_force"])
    assert np.max(np.abs(fn / sc["normal_force"] - 1.0)) < 0.02
    a = math.sqrt(1.1e-3 * 10e-6)  # Hertz a at the approach, for the mesh
    assert sc["contact_radius"] == pytest.approx(float(theory.hertz_contact_radius(sc["normal_force"], 1.1e-3, 63e9, 0.3)),
                                                 rel=1e-12)
    assert a < sc["contact_radius"] < 1.1 * a


def test_moment_against_lubkin(record):
    s, sc = record["series"], record["scalars"]
    beta, m = np.asarray(s["twist_angle"]), np.asarray(s["twisting_moment"])
    assert beta[0] < 0.01 * 0.04 and beta[-1] == pytest.approx(0.04, rel=1e-6)
    # full slip (3 pi / 16) mu F_N a is the bound the moment approaches and cannot pass (Lubkin);
    # 0.04 rad is G a^2 beta / (mu F_N) = 0.48, where Lubkin's moment is 97 % of it
    m_slip = sc["full_slip_moment"]
    assert m_slip == pytest.approx(3 * math.pi / 16 * 0.22 * sc["normal_force"] * sc["contact_radius"], rel=1e-12)
    assert np.all(m <= 1.01 * m_slip)
    assert 0.85 * m_slip < sc["moment_at_end"]
    # the moment grows with the twist (stick, then slip spreading inwards) and does not fall back:
    # within 3 % of its running maximum (the slip plateau ripples by about 1 % from record to record)
    assert np.all(m >= np.maximum.accumulate(m) - 0.03 * m_slip)
    # RMS of (M - M_Lubkin) / (mu F_N a): 3.0-3.6 % from MR 0.12 to 0.023 (flat in MR: the finite
    # sphere against the half-space theory, docs/contact_cases.md), 3.2 % here; 5 % is the
    # torsion case's target
    assert sc["rms_vs_lubkin"] < 0.05
    assert sc["rms_vs_deresiewicz"] > sc["rms_vs_lubkin"]  # Eq. B-3 overshoots Lubkin (docs/theory.md)
    assert sc["frictional_dissipation"] > 0.0
    assert sc["energy_balance_residual"] < 1e-3 and sc["max_kinetic_to_internal"] < 0.01


@pytest.mark.parametrize("kw, match", [(dict(delta_n=0.2e-3), "delta_n"), (dict(beta_end=0.0), "beta_end"),
                                       (dict(mu=0.0), "mu > 0"), (dict(r_core=2e-3), "core"), (dict(nu=0.5), "nu")])
def test_bad_inputs_are_refused(kw, match):
    with pytest.raises(InputError, match=match):
        TorsionAppBParams(**kw).validate()


def test_cli_refuses_a_bad_option(capsys):
    assert main(["validate", "torsion_appB", "--beta-end", "-0.1", "--quiet"]) == 2
    assert "--beta-end" in capsys.readouterr().err
