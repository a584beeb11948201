"""Validation case ``thornton``: an FCC array of spheres under triaxial compression (thesis ch. 4.3).

Thornton (1979): an FCC array of uniform rigid spheres loaded along its cube axes fails when
the contacts in the planes normal to sigma_1 open and the inclined contacts slide, at
``2 sigma_1 / (sigma_2 + sigma_3) = 2 (1 + mu) / (1 - mu)`` (Eq. 4-7; 156.4 kPa at mu = 0.22 and
sigma_2 = sigma_3 = 50 kPa). For any static state of the array (horizontal contact force N_h >= 0,
inclined contacts with |T| <= mu N) the same equilibrium gives
``sigma_1 / sigma_3 = 2 (N + T) / (N - T + N_h) <= 2 (1 + mu) / (1 - mu)``: the theory is the
upper bound that the elastic array reaches at failure.

Three boundary treatments (``boundary``):

* ``"symmetric"`` (default): the unit cell of the INFINITE array, 8 octant spheres at the corners
  and 6 half spheres at the face centres of a cube of side ``a = 2 sqrt(2) R``
  (:func:`fem_grains.meshing.packings.fcc_unit_cell`). The cube faces are mirror planes of the
  array; the three at x, y, z = 0 are fixed symmetry planes, the three at ``a`` are
  :class:`~fem_grains.solver.boundaries.servo.MovingMirrorPlane` s: rigid plates loaded by sigma_3
  times their current area (the top one during the isotropic stage only, then
  strain-controlled). The stresses are the plates' forces over their areas: no wall effect.
* ``"rigid"``: ``n x n x n`` cells of whole spheres between six frictionless rigid walls (the
  thesis's boundaries), as the eighth of the sample cut by its mid-planes (lattice planes, hence
  mirror planes: :func:`~fem_grains.meshing.packings.fcc_octant_sample`); the three outer walls
  are :class:`~fem_grains.solver.boundaries.servo.ServoWall` s held at sigma_3 (the top one then
  strain-controlled), gain from the Hertz stiffness of the sample
  (:func:`~fem_grains.theory.fcc_face_stiffness`).
* ``"rigid_full"``: the same sample in full (walls at x, y, z = -R fixed), as the thesis ran it.

Loading (ch. 4.3.1): isotropic compression to sigma_3 (the servo targets follow a smoothstep
ramp over ``iso_periods``, then ``hold_periods`` at constant stress), then axial compression at a
constant strain rate (smooth start over ``accel_periods``) with the lateral stress held. Times
are in units of ``T_c = 2 pi sqrt(m_s / (8 k_c))`` (m_s sphere mass, k_c Hertz contact stiffness
at sigma_3; the period of a face-centre sphere on its 8 contacts) times the number of cells.
Quasi-static checks: kinetic / internal energy and the energy balance are reported; selective
mass scaling of the refined contact elements (``mass_scaling_dt``) is reported as added mass.

Failure is detected automatically: the peak of sigma_1 and the loss of contact between the
initially touching spheres in the planes normal to sigma_1 (their total normal force falls below
``gap_fraction`` of its value at the end of the isotropic stage).
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.plotting import pyplot, save_figure
from fem_grains.params import make_record, params_record
from fem_grains.validation.framework import Case, Switch
from fem_grains.workflow.fcc_array import (  # noqa: F401  (the triaxial test, shared with the scene fcc_triaxial)
    BOUNDARIES,
    FccTriaxialParams,
    FccTriaxialRun,
    PairForces,
    build_sample,
    contact_period,
    detect_failure,
    failure_scalars,
    plot,
)

SWEEP_MU = (0.22, 0.3, 0.4, 0.5, 0.6)

#: The case's parameters and run are those of the FCC triaxial test (fem_grains.workflow.fcc_array).
ThorntonParams = FccTriaxialParams
ThorntonRun = FccTriaxialRun


def run_thornton(p: ThorntonParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True) -> dict:
    """Run one triaxial test and return its JSON record."""
    t0 = time.perf_counter()
    run = ThorntonRun(p, comm).build()
    run.run(progress=progress, out_dir=out_dir)
    return run.record(time.perf_counter() - t0)


def run_sweep(p: ThorntonParams, mus=SWEEP_MU, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None,
              progress: bool = True) -> dict:
    """Fig. 4-7b: the case at every mu; one record with per-mu scalars and the runs."""
    t0 = time.perf_counter()
    runs = []
    for mu in mus:
        q = ThorntonParams(**(asdict(p) | {"mu": float(mu)}))
        runs.append(run_thornton(q, comm, out_dir, progress))
    rel = [r["scalars"]["rel_error"] for r in runs]
    return make_record(
        "thornton", params_record(p, sweep_mu=list(mus), sample_size=runs[0]["params"]["sample_size"]),
        float(np.max(np.abs(rel))), time.perf_counter() - t0,
        series={"mu": list(mus),
                   "sigma1_failure": [r["scalars"]["sigma1_failure"] for r in runs],
                   "sigma1_theory": [r["scalars"]["sigma1_theory"] for r in runs],
                   "stress_ratio_failure": [r["scalars"]["stress_ratio_failure"] for r in runs],
                   "stress_ratio_theory": [r["scalars"]["stress_ratio_theory"] for r in runs],
                "rel_error": rel},
        scalars={"max_abs_rel_error": float(np.max(np.abs(rel))),
                 "energy_balance_residual": float(max(r["scalars"]["energy_balance_residual"] for r in runs))},
        runs=runs)


def plot_energy_comparison(records: dict, prefix) -> list[Path]:
    """Elastic against elastic-plastic runs (ch. 4.3.3): Figs. 4-8, 4-9 and 4-11.

    ``records`` maps a label (e.g. "elastic", "elastic-plastic") to a ``thornton`` record.
    Writes ``<prefix>_work.png`` (external work against time, Fig. 4-8; internal against
    recoverable strain energy, Fig. 4-9a; plastic against frictional dissipation, Fig. 4-9b, the
    shearing start and failure marked) and ``<prefix>_energy.png`` (every energy and the
    dissipated-energy indices, Fig. 4-11, :func:`fem_grains.analysis.energy.plot_energies`).
    """
    plt = pyplot()

    from fem_grains.analysis.energy import energy_series, plot_energies

    prefix = Path(prefix)
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
    for (label, rec), color in zip(records.items(), ("tab:blue", "tab:red", "tab:green", "tab:purple")):
        e = energy_series(rec["series"]["energies"])
        t = e["t"] * 1e6
        axs[0].plot(t, e["external"] * 1e9, color=color, label=label)
        axs[1].plot(t, e["internal"] * 1e9, color=color, label=f"{label}: internal")
        axs[1].plot(t, e["recoverable"] * 1e9, color=color, ls="--", label=f"{label}: recoverable")
        axs[2].plot(t, e["plastic"] * 1e9, color=color, label=f"{label}: plastic")
        axs[2].plot(t, e["friction"] * 1e9, color=color, ls=":", label=f"{label}: friction")
        sc = rec["scalars"]
        ig = None if sc["axial_strain_failure"] is None else int(np.argmin(np.abs(
            np.asarray(rec["series"]["axial_strain"]) - sc["axial_strain_failure"])))
        for ax in axs:
            ax.axvline(rec["params"]["t_shear_start"] * 1e6, color="0.6", lw=0.6)
            if ig is not None:
                ax.axvline(t[ig], color=color, lw=0.6, ls="-.")
    titles = ("Fig. 4-8: external work", "Fig. 4-9a: internal vs recoverable strain energy",
              "Fig. 4-9b: plastic vs frictional dissipation")
    for ax, title in zip(axs, titles):
        ax.set_xlabel("time (us); grey: start of shearing, dash-dot: failure")
        ax.set_ylabel("energy (nJ)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = [save_figure(fig, prefix.with_name(prefix.name + "_work.png"), dpi=130)]
    out.append(plot_energies({k: r["series"]["energies"] for k, r in records.items()},
                             prefix.with_name(prefix.name + "_energy.png"),
                             title="FCC unit cell under triaxial compression (ch. 4.3.3)"))
    return out


def summary_line(record: dict) -> str:
    if "runs" in record:
        parts = ", ".join(f"mu {m}: {100 * e:+.2f} %" for m, e in zip(record["series"]["mu"], record["series"]["rel_error"]))
        return f"thornton sweep: stress ratio at failure vs Eq. 4-7: {parts}; wall {record['wall_s']:.0f} s"
    sc = record["scalars"]
    return (f"thornton ({record['params']['sample_size']}, mu = {record['params']['mu']}): sigma_1 at failure "
            f"{sc['sigma1_failure'] / 1e3:.2f} kPa vs Eq. 4-7 {sc['sigma1_theory'] / 1e3:.2f} kPa "
            f"(stress ratio error {100 * sc['rel_error']:+.2f} %), gap {'found' if sc['gap_detected'] else 'NOT found'}, "
            f"energy residual {100 * sc['energy_balance_residual']:.2f} %, KE/IE {100 * sc['max_kinetic_to_internal_shear']:.2f} %, "
            f"wall {record['wall_s']:.0f} s")


def run_case(p: ThorntonParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True,
             sweep: bool = False, refine: bool = True, mass_scaling: bool = True) -> dict:
    """The command line's run: one test (or, with ``sweep``, :func:`run_sweep`), without the
    contact refinement (``refine=False``: ``h_contact = None``) or the mass scaling."""
    p = replace(p, h_contact=p.h_contact if refine else None, mass_scaling_dt=p.mass_scaling_dt if mass_scaling else None)
    if sweep:
        return run_sweep(p, SWEEP_MU, comm, out_dir=out_dir, progress=progress)
    return run_thornton(p, comm, out_dir=out_dir, progress=progress)


CASE = Case(
    "thornton", ThorntonParams, run_case,
    options=("mu", Switch("--sweep", f"run every mu of Fig. 4-7b {SWEEP_MU}", "sweep"), "sigma3", "E", "nu", "rho",
             "R", "boundary", "cells", "mr", "core_mr", "h_contact", "stop_after", "servo_tau_periods",
             "contact_radius", "grading",
             Switch("--no-refine", "no refinement at the contact points (coarse checks)", "refine", invert=True),
             Switch("--no-mass-scaling", "no selective mass scaling", "mass_scaling", invert=True),
             "yield_stress", "shear_periods", "axial_strain_max"),
    plot=plot, summary=summary_line, help="FCC array under triaxial compression vs Thornton, Eq. 4-7 (Fig. 4-7)",
    description=__doc__, raw_description=True)
