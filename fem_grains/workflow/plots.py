"""Charts of an oedometer run as the thesis draws them (ch. 3.3, Figs. 3-7 and 3-9 to 3-12, 3-15).

Every function takes histories as mappings of column name -> sequence (a solver
:class:`~fem_grains.solver.time.explicit.History`'s ``columns`` or :func:`read_history` of a
``history.h5``), with the columns ``vertical_strain``, ``vertical_stress``, ``top_platen_disp``,
``top_platen_force``, the energies of :mod:`fem_grains.analysis.energy` and the walls'
``<name>_force``. A mapping ``{label: history}`` overlays several runs (the yield-stress sweep
of ch. 3.3.3).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from fem_grains.plotting import save_figure

__all__ = ["read_history", "plot_run", "plot_sweep"]

_WALLS = ("bottom", "x_min", "x_max", "y_min", "y_max", "z_min", "z_max")


def read_history(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a ``history.h5`` written by :func:`fem_grains.solver.io.fields.write_history`."""
    import h5py

    with h5py.File(path, "r") as h:
        return {k: h[k][()] for k in h.keys()}


def _figure(ncols: int = 1, nrows: int = 1, w: float = 5.2, h: float = 4.0):
    from fem_grains.plotting import pyplot

    plt = pyplot()

    fig, ax = plt.subplots(nrows, ncols, figsize=(w * ncols, h * nrows), squeeze=False)
    return fig, ax.ravel()


def _a(h: Mapping, key: str) -> np.ndarray:
    return np.asarray(h.get(key, []), dtype=np.float64)


def _stress_strain(ax, runs: Mapping[str, Mapping]) -> None:
    for label, h in runs.items():
        ax.plot(_a(h, "vertical_strain"), _a(h, "vertical_stress") / 1e6, label=label or None)
    ax.set_xlabel("vertical strain")
    ax.set_ylabel("vertical stress (MPa)")
    ax.set_title("stress-strain at the top platen (Fig. 3-9)", fontsize=9)


def _force_displacement(ax, runs: Mapping[str, Mapping]) -> None:
    for label, h in runs.items():
        ax.plot(_a(h, "top_platen_disp") * 1e6, _a(h, "top_platen_force"), label=label or None)
    ax.set_xlabel("top platen displacement (um)")
    ax.set_ylabel("top platen force (N)")
    ax.set_title("force-displacement (Fig. 3-10)", fontsize=9)


def _energies(ax, runs: Mapping[str, Mapping]) -> None:
    for k, (label, h) in enumerate(runs.items()):
        e = _a(h, "vertical_strain")
        ax.plot(e, _a(h, "internal"), color=f"C{k}", label=f"{label + ': ' if label else ''}internal E_U")
        ax.plot(e, _a(h, "kinetic"), color=f"C{k}", ls="--", label=f"{label + ': ' if label else ''}kinetic E_K")
    ax.set_xlabel("vertical strain")
    ax.set_ylabel("energy (J)")
    ax.set_title("kinetic and internal energy (Fig. 3-7)", fontsize=9)


def _ratio(ax, runs: Mapping[str, Mapping], limit: float) -> None:
    for label, h in runs.items():
        ie, ke = _a(h, "internal"), _a(h, "kinetic")
        loaded = ie > 0.01 * max(float(ie.max()) if ie.size else 0.0, 1e-300)
        ax.semilogy(_a(h, "vertical_strain")[loaded], ke[loaded] / ie[loaded], label=label or None)
    ax.axhline(limit, color="k", ls=":", label=f"quasi-static limit {limit:g}")
    ax.set_xlabel("vertical strain")
    ax.set_ylabel("E_K / E_U")
    ax.set_title("quasi-static check (ch. 3.3.2), where E_U > 1 % of its maximum", fontsize=9)


def _dissipation(ax, runs: Mapping[str, Mapping], key: str, what: str, fig: str) -> None:
    for label, h in runs.items():
        ax.plot(_a(h, "vertical_strain"), _a(h, key), label=label or None)
    ax.set_xlabel("vertical strain")
    ax.set_ylabel(f"{what} dissipation (J)")
    ax.set_title(f"{what} dissipation (Fig. {fig})", fontsize=9)


def _legend(axes) -> None:
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)


def plot_run(history: Mapping, out_dir: str | Path, summary: Mapping | None = None) -> list[Path]:
    """The charts of one run into ``out_dir``; returns the PNGs written.

    * ``stress_strain.png`` (Fig. 3-9) and ``force_displacement.png`` (Fig. 3-10, with the
      reaction force of every wall against the platen displacement);
    * ``energy.png``: kinetic and internal energy and their ratio, the quasi-static check
      (Fig. 3-7); ``energy_ledger.png``: every energy of Eq. 3-6 with the balance residual
      (:func:`fem_grains.analysis.energy.plot_energies`);
    * ``dissipation.png``: frictional and plastic dissipation (Figs. 3-11, 3-12);
    * ``probes.png`` (Fig. 3-15), when the run has material-point probes.
    """
    from fem_grains.analysis.energy import plot_energies
    from fem_grains.workflow.grains import QUASI_STATIC_LIMIT

    out = Path(out_dir)
    runs = {"": history}
    title = (summary or {}).get("title") or ""
    written = []
    fig, (ax,) = _figure()
    _stress_strain(ax, runs)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    written.append(save_figure(fig, out / "stress_strain.png"))

    fig, (ax, ax2) = _figure(2)
    _force_displacement(ax, runs)
    d = _a(history, "top_platen_disp") * 1e6
    for name in ("top_platen",) + _WALLS:
        if f"{name}_force" in history:
            ax2.plot(d, _a(history, f"{name}_force"), label=name)
    ax2.set_xlabel("top platen displacement (um)")
    ax2.set_ylabel("wall reaction force, normal (N)")
    ax2.set_title("reaction force of every wall", fontsize=9)
    _legend([ax2])
    fig.tight_layout()
    written.append(save_figure(fig, out / "force_displacement.png"))

    fig, (ax, ax2) = _figure(2)
    _energies(ax, runs)
    _ratio(ax2, runs, QUASI_STATIC_LIMIT)
    _legend([ax, ax2])
    fig.tight_layout()
    written.append(save_figure(fig, out / "energy.png"))
    written.append(plot_energies(dict(history), out / "energy_ledger.png", title=title))

    fig, (ax, ax2) = _figure(2)
    _dissipation(ax, runs, "friction", "frictional", "3-11")
    _dissipation(ax2, runs, "plastic", "plastic", "3-12")
    fig.tight_layout()
    written.append(save_figure(fig, out / "dissipation.png"))

    probes = sorted({k[: -len("_von_mises")] for k in history if k.endswith("_von_mises")})
    if probes:
        fig, (ax, ax2) = _figure(2)
        t = _a(history, "t")
        frac = t / t[-1] if t.size and t[-1] > 0 else t
        for name in probes:
            ax.plot(frac, _a(history, f"{name}_von_mises") / 1e6, label=name)
            u = np.sqrt(sum(_a(history, f"{name}_u{c}") ** 2 for c in "xyz"))
            ax2.plot(frac, u * 1e6, label=name)
        ax.set_xlabel("t / t_end")
        ax.set_ylabel("von Mises stress (MPa)")
        ax2.set_xlabel("t / t_end")
        ax2.set_ylabel("displacement magnitude (um)")
        ax.set_title("stress at material points (Fig. 3-15)", fontsize=9)
        ax2.set_title("displacement at material points (Fig. 3-15)", fontsize=9)
        _legend([ax, ax2])
        fig.tight_layout()
        written.append(save_figure(fig, out / "probes.png"))
    return written


def plot_sweep(runs: Mapping[str, Mapping], out_dir: str | Path, summaries: Mapping | None = None) -> list[Path]:
    """The yield-stress comparison of ch. 3.3.3 into ``out_dir/sweep_comparison.png``: stress-strain
    (Fig. 3-9), force-displacement (Fig. 3-10), energies (Fig. 3-7), frictional and plastic
    dissipation (Figs. 3-11, 3-12), one curve per run (``{label: history}``)."""
    from fem_grains.workflow.grains import QUASI_STATIC_LIMIT

    fig, ax = _figure(3, 2, w=5.0, h=3.9)
    _stress_strain(ax[0], runs)
    _force_displacement(ax[1], runs)
    _energies(ax[2], runs)
    _ratio(ax[3], runs, QUASI_STATIC_LIMIT)
    _dissipation(ax[4], runs, "friction", "frictional", "3-11")
    _dissipation(ax[5], runs, "plastic", "plastic", "3-12")
    _legend(ax)
    fig.suptitle("effect of the yield stress (ch. 3.3.3)", fontsize=10)
    fig.tight_layout()
    return [save_figure(fig, Path(out_dir) / "sweep_comparison.png")]
