"""Validation case ``hertz``: an elastic sphere between rigid platens (thesis ch. 4.2.2, Fig. 4-3).

The sphere (E, nu, R) is pressed between a fixed and a moving rigid flat platen. By symmetry
only one octant is meshed: the planes x = 0 and y = 0 are symmetry planes of the contact, and
the equatorial plane z = 0 stands for the fixed platen's half (each platen approaches the centre
by the same delta). The explicit force-approach curve is compared with

* Hertz's half-space formula, Eq. 4-2 (the theory the thesis compares with), and
* a converged static axisymmetric P2 solution for the *finite* sphere
  (:mod:`fem_grains.analysis.reference_sphere`), which is measurably stiffer than Hertz.

"Discretisation error" is the explicit FE against the finite-sphere reference; "theory error"
is the reference against Hertz. ``max_rel_error`` is the discretisation error over the reported
approach range.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.contact_common import MR_HELP, SphereParams
from fem_grains.validation.framework import (Case, Curve, Switch, as_float_array, curve_chart, energy_residual,
                                             finite_or_none, make_record, param, params_record, validate_fields)


@dataclass
class HertzParams(SphereParams):
    """Inputs of the ``hertz`` case (SI units).

    Attributes
    ----------
    E, nu, rho, R
        Young's modulus (Pa), Poisson's ratio, density (kg/m^3), radius (m); Table 4-1 defaults.
    mr
        Meshing ratio MR = s / 2R (Eq. 4-1) of the sphere away from the contact.
    refine
        Refine the mesh around the contact point.
    h_contact
        Element size in the contact zone (m); default a(delta_min) / 8 with a = sqrt(R delta).
    delta_max
        Largest approach per contact (m).
    delta_min
        Smallest approach in the reported range (m).
    penalty_scale
        Penalty scale s of the platen contact (k_i = s E A_i^2 / V_i).
    load_periods
        Loading time as a multiple of the dilatational transit time 2R / c_d.
    n_records
        Number of points of the recorded curve.
    dt
        Fixed time step (s); default 0.9 of the estimated critical step.
    mass_scaling_dt
        Selective mass scaling toward this step (s), optional.
    """

    case_name = "hertz"  # named in error messages (a class attribute, not a field)
    mr: float = param(0.023, MR_HELP, check=(0.0, 1.0))
    refine: bool = param(True, "refine the mesh around the contact (default on)", negatable=True)
    h_contact: float | None = param(None, "element size at the contact (m)", unit="length", check="positive")
    delta_max: float = param(10e-6, "largest approach per contact", unit="length", check="positive")
    delta_min: float = param(2e-6, "smallest approach of the error range", unit="length", check="positive")
    penalty_scale: float = param(4.0, "platen penalty scale s", check="positive")
    load_periods: float = param(24.0, "loading time in units of the wave transit time 2R/c_d", check="positive")
    n_records: int = 120
    dt: float | None = param(None, "fixed time step (s); default 0.9 x critical", kind=float, check="positive")
    mass_scaling_dt: float | None = param(None, "selective mass scaling target step (s)", kind=float,
                                          check="positive")
    extra: dict = field(default_factory=dict)

    def validate(self) -> None:
        validate_fields(self, self.case_name)
        if not (self.delta_max < 0.2 * self.R):
            raise InputError(
                f"delta_max must be in (0, 0.2 R) = (0, {0.2 * self.R:.3g}) m (small-strain contact), got {self.delta_max}"
            )
        if not (self.delta_min < self.delta_max):
            raise InputError(f"delta_min must be in (0, delta_max), got {self.delta_min}")
        if self.h_contact is not None and not (self.h_contact < self.R):
            raise InputError(f"h_contact must be in (0, R), got {self.h_contact}")
        if not self.n_records >= 2:
            raise InputError("n_records must be >= 2")

    @property
    def contact_size(self) -> float:
        return self.h_contact if self.h_contact is not None else math.sqrt(self.R * self.delta_min) / 8.0


def sphere_octant_arrays(p: HertzParams):
    """The gmsh mesh of the sphere octant, refined at the pole (0, 0, R): (x, cells, cell_body) arrays.

    One mesh for the case and for whoever meshes the same problem elsewhere (the CalculiX
    peer benchmark, ``benchmarks/peers/calculix_hertz.py``).
    """
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres

    a_max = math.sqrt(p.R * p.delta_max)
    refine = Refinement(((0.0, 0.0, p.R),), p.contact_size, 1.3 * a_max) if p.refine else None
    return mesh_spheres([SphereSpec(p.R, p.mr, part="octant", refine=refine)])


def build_sphere_octant(p: HertzParams, comm: MPI.Comm):
    """Mesh of the sphere octant (:func:`sphere_octant_arrays`), distributed over ``comm``."""
    from fem_grains.meshing import assembly

    x, cells, body = sphere_octant_arrays(p) if comm.rank == 0 else (None, None, None)
    return assembly.from_arrays(comm, x, cells, body)


def run_hertz(
    p: HertzParams,
    comm: MPI.Comm = MPI.COMM_WORLD,
    out_dir: str | Path | None = None,
    progress: bool = True,
    reference: bool = True,
) -> dict:
    """Run the case and return the validation record (the ``--json`` layout).

    Returns
    -------
    dict
        ``{"case", "params", "max_rel_error", "wall_s", "series": {"delta", "force",
        "force_theory", "force_reference"}, "scalars": {...}, "solver": {...}}``.
    """
    from fem_grains import theory
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.solver.boundaries import Symmetry
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidPlane, smooth_ramp

    p.validate()
    t0 = time.perf_counter()
    mbm = build_sphere_octant(p, comm)
    model = build_model(mbm, {int(mbm.body_ids[0]): LinearElastic(p.E, p.nu, p.rho, name="sphere")})
    mat = model.materials[0]
    t_load = p.load_periods * 2.0 * p.R / mat.wave_speed
    top = RigidPlane("top", (0.0, 0.0, p.R), (0.0, 0.0, -1.0),
                     motion=smooth_ramp((0.0, 0.0, -1.0), p.delta_max, t_load), penalty_scale=p.penalty_scale)
    settings = Settings(dt=p.dt, mass_scaling_dt=p.mass_scaling_dt)
    solver = ExplicitSolver(model, [top], [Symmetry(0), Symmetry(1), Symmetry(2)], settings, travel=p.delta_max)
    solver.prepare()
    t_mesh = time.perf_counter() - t0
    fields = None
    if out_dir is not None:
        from fem_grains.solver.io import FieldWriter

        fields = FieldWriter(Path(out_dir) / "fields.xdmf", model)
    try:
        hist = solver.run(t_load, n_records=p.n_records, out_dir=out_dir, progress=progress, label="hertz",
                          fields=fields, field_times=[t_load * k / 4 for k in range(1, 5)])
    finally:
        if fields is not None:
            fields.close()
    wall = time.perf_counter() - t0
    if out_dir is not None:
        from fem_grains.solver.io import write_history

        write_history(Path(out_dir) / "history.h5", hist.columns, solver.report(), comm)

    delta = hist.array("top_disp")
    force = hist.array("top_force")
    ke, ie = hist.array("kinetic"), hist.array("internal")
    f_hertz = theory.hertz_force(np.maximum(delta, 0.0), p.R, p.E, p.nu)  # Eq. 4-2
    in_range = (delta >= p.delta_min * (1 - 1e-9)) & (delta <= p.delta_max * (1 + 1e-9))
    if reference:
        from fem_grains.analysis.reference_sphere import sphere_between_plates_force

        ref = sphere_between_plates_force(delta[in_range], p.R, p.E, p.nu)
        f_ref = np.full_like(delta, np.nan)
        f_ref[in_range] = ref["force"]
        disc = np.abs(force[in_range] / f_ref[in_range] - 1.0)
        theory_err = f_ref[in_range] / f_hertz[in_range] - 1.0
    else:
        f_ref = np.full_like(delta, np.nan)
        disc = np.abs(force[in_range] / f_hertz[in_range] - 1.0)
        theory_err = np.zeros(0)
    gap = hist.array("top_min_gap")
    loaded = delta > 0.1 * p.delta_max
    en = solver.energies
    return make_record(
        "hertz", params_record(p, h_contact=p.contact_size, load_time=t_load),
        float(disc.max()) if disc.size else float("nan"), wall,
        series={
            "delta": delta.tolist(),
            "force": force.tolist(),
            "force_theory": f_hertz.tolist(),
            "force_reference": finite_or_none(f_ref),
        },
        scalars={
            "max_rel_error_vs_hertz": float(np.max(np.abs(force[in_range] / f_hertz[in_range] - 1.0))),
            "reference_minus_hertz_max": float(np.max(theory_err)) if theory_err.size else None,
            "max_penetration_fraction": float(np.max(-gap[loaded] / delta[loaded])) if np.any(loaded) else 0.0,
            "max_kinetic_to_internal": float(np.max(ke[loaded] / np.maximum(ie[loaded], 1e-300))) if np.any(loaded) else 0.0,
            "energy_balance_residual": energy_residual(en),
            "setup_s": t_mesh,
        },
        solver=solver.report(),
    )


def force_chart(record: dict, path, d: np.ndarray, f: np.ndarray, refs: dict, ratios, fe_label: str, **kw) -> Path:
    """Force-approach chart (Fig. 4-3b) of the FE force ``f`` (N) at the approaches ``d`` (um).

    ``refs`` maps a label to ``(force, fmt)``, the curves compared with; ``ratios`` lists
    ``(label, numerator, denominator, fmt)``: the relative differences drawn on the error panel,
    from the record's ``delta_min`` on. ``kw`` goes to :func:`~fem_grains.validation.framework.curve_chart`.
    """
    m = d >= record["params"]["delta_min"] * 1e6 * (1 - 1e-9)
    curves = [Curve(y, fmt, label) for label, (y, fmt) in refs.items()]
    curves.append(Curve(f, "r.", f"{fe_label}, MR = {record['params']['mr']}", {"ms": 3}))
    errors = [Curve(num[m] / den[m] - 1, fmt, label) for label, num, den, fmt in ratios]
    return curve_chart(path, d, curves, errors, error_x=d[m], ylabel="normal force F_N (N)", **kw)


def plot(record: dict, path: str | Path) -> Path:
    """Force-approach chart like Fig. 4-3b, with the errors against Hertz and the reference."""
    s = record["series"]
    d = np.asarray(s["delta"]) * 1e6
    f, fh, fr = np.asarray(s["force"]), np.asarray(s["force_theory"]), as_float_array(s["force_reference"])
    return force_chart(
        record, path, d, f, {"Hertz, Eq. 4-2 (half-space)": (fh, "k-"), "finite sphere, static P2 reference": (fr, "b--")},
        [("uFE vs Hertz", f, fh, "r-"), ("uFE vs reference (discretisation)", f, fr, "g-"),
         ("reference vs Hertz (theory)", fr, fh, "b--")], "explicit uFE",
        xlabel="approach per contact, delta (um)", title="Normal loading of an elastic sphere (cf. Fig. 4-3b)",
        error_title=f"max discretisation error {100 * record['max_rel_error']:.2f} %, wall {record['wall_s']:.1f} s")


CASE = Case(
    "hertz", HertzParams, run_hertz,
    options=("E", "nu", "rho", "R", "mr", "refine", "h_contact", "delta_max", "delta_min", "penalty_scale",
             "load_periods", "dt", "mass_scaling_dt",
             Switch("--no-reference", "skip the finite-sphere reference solve", "reference", invert=True)),
    plot=plot, help="elastic sphere between rigid platens vs Hertz (Fig. 4-3)",
    summary="hertz: max discretisation error {max_rel_error:.2f %} (vs Hertz {max_rel_error_vs_hertz:.2f %}), penetration "
            "{max_penetration_fraction:.2f %} of the approach, max KE/IE {max_kinetic_to_internal:.2f %}, wall {wall_s:.1f} s",
    description=__doc__)
