"""Energy accounting of a run as the thesis reports it (ch. 3.3.2, Eqs. 3-6 and 3-7; ch. 4.3.3).

The explicit solver records, per history row, the global energies (J) of the model it ran:

============== =================================================================================
column         meaning
============== =================================================================================
``kinetic``    E_K = int 1/2 rho v.v dV (Eq. 3-7, first term)
``internal``   E_U = int rho U dV = recoverable strain energy + plastic dissipation (Eq. 3-7)
``recoverable`` int w_e dV, the elastic strain energy (Abaqus ALLSE)
``plastic``    int w_plastic dV, the plastic dissipation (Abaqus ALLPD)
``friction``   frictional dissipation at the contacts (0 or absent for frictionless runs)
``penalty``    elastic energy stored in the contact penalty springs
``damping``    work of the viscous (mass-proportional) damping, if any
``external``   work of the external forces (platens, walls) since the start, int E_WF dt
============== =================================================================================

Eq. 3-6 then reads ``E_K + E_U + E_penalty + W_damping + W_friction = W_ext`` (the constant is 0:
every run starts at rest and unstrained). The **balance residual** is the left side minus the
right side; it is reported relative to the largest external work of the run.

Dissipated-energy indices (ch. 4.3.3, Fig. 4-11): with W_e the recoverable energy, W_p the
plastic and W_f the frictional dissipation,

* plastic index ``I_p = W_p / (W_e + W_p + W_f)``,
* friction index ``I_f = W_f / (W_e + W_p + W_f)``.

Without friction ``I_p = W_p / (W_e + W_p)``, the ratio of plastic to total contact energy of
Amini et al. (2015) that the thesis takes over; with friction the total contact energy includes
the frictional part, so that ``I_p + I_f <= 1``.

Every function takes a solver :class:`~fem_grains.solver.time.explicit.History` or a plain mapping
of column name to sequence (for example ``History.columns`` read back from a JSON record), so
later scenes reuse them unchanged. A ``scale`` multiplies every energy: 4 turns the energies of
a quarter model into those of the full contact, for example.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fem_grains.errors import InputError

__all__ = [
    "ENERGY_COLUMNS",
    "energy_series",
    "balance_residual",
    "dissipation_indices",
    "energy_summary",
    "max_kinetic_to_internal",
    "plot_energies",
]

#: Energy columns of a history, in the order they are charted.
ENERGY_COLUMNS = ("kinetic", "internal", "recoverable", "plastic", "friction", "penalty", "damping", "external")


def _columns(history: Any) -> Mapping[str, Sequence[float]]:
    cols = getattr(history, "columns", history)
    if not isinstance(cols, Mapping):
        raise InputError(f"energy: expected a History or a mapping of columns, got {type(history).__name__}")
    if "t" not in cols:
        raise InputError("energy: the history has no time column 't'")
    return cols


def energy_series(history: Any, scale: float = 1.0) -> dict[str, np.ndarray]:
    """Time and energy columns of a history as arrays, with the balance residual (Eq. 3-6).

    Parameters
    ----------
    history
        A solver ``History`` or a mapping ``{column: sequence}`` with at least ``t``.
    scale
        Factor applied to every energy (e.g. the symmetry factor of a reduced model), > 0.

    Returns
    -------
    dict
        ``t`` (s) and every name of :data:`ENERGY_COLUMNS` (J; a missing column is zeros;
        ``recoverable`` defaults to ``internal - plastic``), plus ``residual`` =
        ``kinetic + internal + penalty + damping + friction - external`` (J).

    Raises
    ------
    InputError
        No ``t`` column, columns of different lengths, non-finite values or a bad scale.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f"energy: scale must be finite and > 0, got {scale!r}")
    cols = _columns(history)
    t = np.asarray(cols["t"], dtype=np.float64)
    n = t.shape[0]
    out: dict[str, np.ndarray] = {"t": t}
    for name in ENERGY_COLUMNS:
        if name in cols:
            v = np.asarray(cols[name], dtype=np.float64)
            if v.shape != (n,):
                raise InputError(f"energy: column {name!r} has shape {v.shape}, the time column has ({n},)")
            out[name] = scale * v
        else:
            out[name] = np.zeros(n)
    if "recoverable" not in cols:
        out["recoverable"] = out["internal"] - out["plastic"]
    for name, v in out.items():
        if not np.all(np.isfinite(v)):
            raise InputError(f"energy: column {name!r} holds non-finite values")
    out["residual"] = (out["kinetic"] + out["internal"] + out["penalty"] + out["damping"] + out["friction"]
                       - out["external"])  # Eq. 3-6
    return out


def balance_residual(history: Any) -> dict[str, float]:
    """Energy balance (Eq. 3-6) of a run, relative to its largest external work.

    Returns
    -------
    dict
        ``max_abs`` (J), the largest ``|residual|`` over the run; ``final_abs`` (J);
        ``external_max`` (J), the largest ``|W_ext|``; ``relative`` = ``max_abs / external_max``
        (the figure issue 7 requires below 1 %); ``final_relative`` = ``final_abs / external_max``.
        The relative values are NaN when no external work was done.
    """
    s = energy_series(history)
    if s["t"].size == 0:
        raise InputError("energy: the history is empty")
    res = np.abs(s["residual"])
    w = float(np.max(np.abs(s["external"])))
    rel = (lambda x: x / w) if w > 0 else (lambda x: float("nan"))
    return {"max_abs": float(res.max()), "final_abs": float(res[-1]), "external_max": w,
            "relative": rel(float(res.max())), "final_relative": rel(float(res[-1]))}


def dissipation_indices(history: Any) -> dict[str, np.ndarray]:
    """Plastic and friction dissipated-energy indices over time (ch. 4.3.3, Fig. 4-11).

    ``I_p = W_p / (W_e + W_p + W_f)`` and ``I_f = W_f / (W_e + W_p + W_f)`` with W_e the
    recoverable strain energy, W_p the plastic and W_f the frictional dissipation; both are 0
    where the total contact energy is still zero (before first contact).

    Returns
    -------
    dict
        ``t`` (s), ``plastic_index``, ``friction_index`` (dimensionless arrays).
    """
    s = energy_series(history)
    total = s["recoverable"] + s["plastic"] + s["friction"]
    tiny = 1e-12 * max(float(np.max(np.abs(total))) if total.size else 0.0, 1e-300)
    ok = total > tiny
    safe = np.where(ok, total, 1.0)
    return {"t": s["t"], "plastic_index": np.where(ok, s["plastic"] / safe, 0.0),
            "friction_index": np.where(ok, s["friction"] / safe, 0.0)}


def energy_summary(history: Any, scale: float = 1.0) -> dict[str, float]:
    """Headline energy figures of a run (JSON-ready floats).

    Returns
    -------
    dict
        Final ``kinetic``, ``internal``, ``recoverable``, ``plastic_dissipation``,
        ``friction_dissipation``, ``penalty``, ``damping``, ``external_work`` (J, times
        ``scale``); ``external_work_max`` (J); ``energy_balance_residual`` (relative, see
        :func:`balance_residual`); final ``plastic_index`` and ``friction_index``;
        ``max_kinetic_to_internal`` over the rows where the internal energy exceeds 1 % of its
        maximum (the quasi-static check of ch. 3.3.2, Fig. 3-7).
    """
    s = energy_series(history, scale)
    if s["t"].size == 0:
        raise InputError("energy: the history is empty")
    b = balance_residual(history)
    ind = dissipation_indices(history)
    ie = s["internal"]
    loaded = ie > 0.01 * max(float(ie.max()), 1e-300)
    ke_ie = float(np.max(s["kinetic"][loaded] / ie[loaded])) if np.any(loaded) else 0.0
    return {
        "kinetic": float(s["kinetic"][-1]), "internal": float(ie[-1]),
        "recoverable": float(s["recoverable"][-1]), "plastic_dissipation": float(s["plastic"][-1]),
        "friction_dissipation": float(s["friction"][-1]), "penalty": float(s["penalty"][-1]),
        "damping": float(s["damping"][-1]), "external_work": float(s["external"][-1]),
        "external_work_max": float(np.max(np.abs(s["external"]))),
        "energy_balance_residual": b["relative"],
        "plastic_index": float(ind["plastic_index"][-1]), "friction_index": float(ind["friction_index"][-1]),
        "max_kinetic_to_internal": ke_ie,
    }


_STYLE = {"kinetic": ("k", "-"), "internal": ("tab:blue", "-"), "recoverable": ("tab:cyan", "--"),
          "plastic": ("tab:red", "-"), "friction": ("tab:green", "-"), "penalty": ("tab:gray", ":"),
          "damping": ("tab:brown", ":"), "external": ("tab:purple", "-.")}


def max_kinetic_to_internal(history: Any, mask: Any = None) -> float:
    """Largest kinetic / internal energy ratio over the records, the quasi-static check (ch. 3.3.2).

    Parameters
    ----------
    history
        A ``History`` or a mapping of columns with ``kinetic`` and ``internal``.
    mask
        Records to consider (then those with internal > 0); default the records where the
        internal energy exceeds 5 % of its maximum.

    Returns
    -------
    float
        The ratio; 0 when no record qualifies.
    """
    cols = _columns(history)
    ke, ie = np.asarray(cols["kinetic"], dtype=np.float64), np.asarray(cols["internal"], dtype=np.float64)
    m = ie > 0.05 * ie.max() if mask is None else np.asarray(mask, bool) & (ie > 0)
    return float(np.max(ke[m] / ie[m])) if np.any(m) else 0.0


def plot_energies(
    histories: Any | Mapping[str, Any],
    path: str | Path,
    title: str = "",
    scale: float = 1.0,
    time_unit: float = 1e-6,
) -> Path:
    """Chart of the energies against time (Figs. 3-7, 4-9) and of the dissipation indices (Fig. 4-11).

    Parameters
    ----------
    histories
        One history (``History`` or mapping of columns) or a mapping ``{label: history}`` to
        overlay several runs (energies in the left panel per run, indices on the right).
    path
        PNG file to write.
    title
        Figure title.
    scale
        Factor applied to every energy (see :func:`energy_series`).
    time_unit
        Time axis unit in s (default microseconds).

    Returns
    -------
    Path
        The PNG written.
    """
    from fem_grains.plotting import pyplot

    plt = pyplot()

    if isinstance(histories, Mapping) and "t" not in histories and not hasattr(histories, "columns"):
        runs = dict(histories)
    else:
        runs = {"": histories}
    if not runs:
        raise InputError("energy: nothing to plot")
    n = len(runs)
    fig, axs = plt.subplots(n, 2, figsize=(12, 3.3 * n + 0.8), squeeze=False)
    unit = "us" if time_unit == 1e-6 else f"{time_unit:g} s"
    for (ax, ax2), (label, h) in zip(axs, runs.items()):
        s = energy_series(h, scale)
        ind = dissipation_indices(h)
        t = s["t"] / time_unit
        for name in ENERGY_COLUMNS:
            v = s[name]
            if name in ("friction", "damping", "penalty") and not np.any(v):
                continue  # nothing to show (frictionless, undamped)
            color, ls = _STYLE[name]
            ax.plot(t, v * 1e6, color=color, ls=ls, label=name)
        ax.plot(t, s["residual"] * 1e6, color="orange", lw=0.8, label="balance residual (Eq. 3-6)")
        b = balance_residual(h)
        ax.set_title(f"{label + ': ' if label else ''}energies; |residual| <= "
                     f"{100 * b['relative']:.2g} % of max W_ext", fontsize=9)
        ax.set_xlabel(f"time ({unit})")
        ax.set_ylabel("energy (uJ)")
        ax.legend(fontsize=7, ncol=2)
        ax2.plot(t, ind["plastic_index"], color="tab:red", label="plastic index I_p")
        if np.any(ind["friction_index"]):
            ax2.plot(t, ind["friction_index"], color="tab:green", label="friction index I_f")
        ax2.set_xlabel(f"time ({unit})")
        ax2.set_ylabel("dissipated-energy index")
        ax2.set_ylim(-0.02, 1.02)
        ax2.set_title("I_p = W_p/(W_e+W_p+W_f), I_f = W_f/(W_e+W_p+W_f) (Fig. 4-11)", fontsize=9)
        ax2.legend(fontsize=7)
    if title:
        fig.suptitle(title)
        fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.35 / (3.3 * n + 0.8)))
    else:
        fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
