"""Charts of an oedometer run (fem_grains.workflow.plots): written from a small history, read
back from history.h5, one chart per figure of ch. 3.3, the sweep comparison overlaying runs."""

from __future__ import annotations

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest

from fem_grains.solver.io import write_history
from fem_grains.workflow.plots import plot_run, plot_sweep, read_history

RUN_CHARTS = {"stress_strain.png", "force_displacement.png", "energy.png", "energy_ledger.png", "dissipation.png"}


def _history(n: int = 40, yield_stress: float = 10e6, probes: bool = True) -> dict[str, np.ndarray]:
    """A loading path that balances (Eq. 3-6): the platen's work goes into strain energy, plastic
    and frictional dissipation and a little kinetic energy."""
    t = np.linspace(0.0, 5e-5, n)
    strain = 0.03 * t / t[-1]
    stress = 1e9 * strain / (1 + 1e9 * strain / (10 * yield_stress))
    disp = strain * 1e-3
    force = stress * 1e-6
    external = np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(disp))])
    plastic, friction, kinetic = 0.3 * external, 0.1 * external, 1e-3 * external
    h = dict(t=t, vertical_strain=strain, vertical_stress=stress, top_platen_disp=disp, top_platen_force=force,
             bottom_force=-force, x_min_force=0.2 * force, external=external, kinetic=kinetic, plastic=plastic,
             friction=friction, internal=external - friction - kinetic, recoverable=external - friction - kinetic - plastic,
             penalty=np.zeros(n), damping=np.zeros(n))
    if probes:
        h.update(grain1_von_mises=stress * 0.8, grain1_ux=disp * 0.1, grain1_uy=disp * 0.0, grain1_uz=-disp * 0.5)
    return h


def _is_drawn_png(path) -> bool:
    """A PNG with something drawn on it (not one flat colour)."""
    import matplotlib.image as mpimg

    if path.read_bytes()[:8] != b"\x89PNG\r\n\x1a\n":
        return False
    img = mpimg.imread(path)
    return img.shape[0] > 100 and img.shape[1] > 100 and float(np.ptp(img[..., :3])) > 0.5


def test_run_charts_from_history_h5(tmp_path):
    write_history(tmp_path / "history.h5", _history())
    h = read_history(tmp_path / "history.h5")
    assert h["vertical_strain"][-1] == pytest.approx(0.03, rel=1e-15)  # float64 round-trip: exact
    written = plot_run(h, tmp_path, {"title": "tiny"})
    assert {p.name for p in written} == RUN_CHARTS | {"probes.png"}
    for p in written:
        assert p.parent == tmp_path and _is_drawn_png(p), p


def test_probe_chart_only_with_probes(tmp_path):
    written = plot_run(_history(probes=False), tmp_path)
    assert {p.name for p in written} == RUN_CHARTS
    assert not (tmp_path / "probes.png").exists()


def test_sweep_comparison_chart(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {"10 MPa": _history(yield_stress=10e6), "40 MPa": _history(yield_stress=40e6)}
    opened = set(plt.get_fignums())
    (path,) = plot_sweep(runs, tmp_path)
    assert path == tmp_path / "sweep_comparison.png" and _is_drawn_png(path)
    assert set(plt.get_fignums()) == opened  # save_figure closes what it drew
