"""Validation case ``breakage``: a damage sphere crushed between rigid platens (thesis App. C, Table C-2).

App. C.2 compresses a sphere (D = 2.2 mm, E = 63 GPa, nu = 0.3; Table C-1) against a rigid
plate with a damage-plasticity model and reports the normal force at the onset of breakage for
sigma_c = 2000 MPa and chi = 9, 19, 49, 99, 199 (sigma_t = 200, 100, 40, 20, 10 MPa):
942, 589, 263, 138, 65 N (Table C-2). Here the sphere is the ``damage`` material
(:mod:`fem_grains.solver.materials.damage`: tensile cracking and compressive crushing,
strengths from Christensen's criterion, Eq. C-3, crack band softening).

The model uses the symmetry the problem has: one octant of the sphere (planes x = 0 and y = 0
through the loading axis, the equatorial plane z = 0 for the other platen), refined around the
pole, loaded by a frictionless rigid platen at constant speed (after a smooth start) until the
force has fallen to ``stop_fraction`` of its peak or the approach reaches ``delta_max``. The
force is reported for the whole sphere (per contact).

Scalars: ``peak_force`` (N), ``displacement_at_peak`` (approach per contact at the peak, m),
``first_tensile_damage_force`` (N; the force at the first record with tensile damage anywhere),
``fragments`` (connected pieces of the remaining cells of the whole sphere: the octant's pieces
counted with their mirror images, a piece that touches k symmetry planes standing for 8 / 2^k),
``damage_dissipation`` (J, whole sphere), ``energy_balance_residual_to_peak`` (the ledger's
residual up to the peak over the external work), ``eroded_fraction`` (volume), ``mass_lost``
(kg, whole sphere), ``hiramatsu_oka_force`` (``sigma_t D^2 / 0.9``, the splitting estimate of
Hiramatsu & Oka 1966, for orientation), ``russell_muir_wood_force`` (Eq. C-5 with a(mu) of
Eq. C-6 and the Hertz contact angle, :func:`fem_grains.theory.russell_muir_wood_force`) and,
where chi is one of Table C-2's, ``table_c2_force`` and ``rel_error_vs_table_c2``.

The unstated parameters, ONE set for every chi: the tensile fracture energy
``fracture_energy`` = 160 J/m^2 for all chi (the strengths of Table C-2 differ at one
toughness, as flaws of different sizes in one material do, sigma_t ~ K_Ic / sqrt(flaw)); it is
the material-length default ``sigma_t^2 l_ch / E`` at chi = 9 and admits the default mesh at
every chi (2 E G_ft / sigma_t^2 = 0.5 mm at chi = 9). The crushing energy is the material
default ``sigma_c^2 l_ch / E`` = 15.9 kJ/m^2 (l_ch = 0.25 mm), the erosion limit 0.99, MR 0.06
with elements of MR 2R / 4 at the pole. With ``fracture_energy = None`` (the material
length default) the weak grains become far more brittle (chi = 199: G_ft = 0.4 J/m^2) and break
at a small fraction of Table C-2's force (docs/breakage.md).

``--sweep`` runs the five chi of Table C-2 at the given sigma_c with that set, each on the mesh a
single ``--chi`` run has (refined for its own contact: one mesh refined for chi = 9's contact
over a disc 2.7 times wider raised chi = 199's peak from 59.7 N to 84.9 N at MR 0.06 and
lowered it to 52.5 N at MR 0.09, docs/breakage.md), and draws the peak forces against the table
and against Russell & Muir Wood. The record's ``max_rel_error`` is the largest relative
difference from Table C-2 (None off the table's chi).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.analysis.fragments import count_fragments
from fem_grains.errors import InputError
from fem_grains.validation.framework import Case, make_record, param, params_record, pyplot, validate_fields

#: Extra loading after the peak, before the run may stop, in units of the approach at the peak.
POST_PEAK_MARGIN = 0.05


@dataclass
class BreakageParams:
    """Inputs of the ``breakage`` case (SI units; App. C defaults).

    Attributes
    ----------
    E, nu, rho, D
        Table C-1: Young's modulus (Pa), Poisson's ratio, density (kg/m^3), diameter (m).
    sigma_c, chi
        Uniaxial compressive strength (Pa) and Christensen's microstructure factor (Eq. C-3).
    material_length, fracture_energy, crushing_energy, erosion_limit
        The damage material's unstated parameters (:class:`~fem_grains.solver.materials.DamageMaterial`).
    mr, h_contact, refine_radius
        Meshing ratio MR = s/2R (Eq. 4-1) away from the contact; element size at the pole (m)
        and radius of the refined disc (m; default 1.3 a of Hertz at 1.5 x the splitting estimate).
    delta_max
        Largest approach per contact (m); default 2.5 x the Hertz approach at the splitting
        estimate ``sigma_t D^2 / 0.9``.
    load_periods
        Loading time to ``delta_max`` in dilatational transit times 2R/c_d.
    stop_fraction
        The run stops once the force has fallen below this fraction of its peak.
    penalty_scale
        Platen penalty scale s.
    n_records
        History records over the loading.
    sweep
        Run the five chi of Table C-2.
    """

    E: float = param(63e9, "Young's modulus (Pa, or '63GPa')", unit="pressure", check="positive")
    nu: float = param(0.3, "Poisson's ratio", check=(-1.0, 0.5))
    rho: float = param(2500.0, "density (kg/m^3)", check="positive")
    D: float = param(2.2e-3, "sphere diameter (m, or '2.2mm')", unit="length", check="positive")
    sigma_c: float = param(2000e6, "compressive strength |sigma_c| (Pa, or '2000MPa')", unit="pressure",
                           check="positive")
    chi: float = param(9.0, "Christensen's microstructure factor chi = |sigma_c|/sigma_t - 1 (Eq. C-3)",
                       check="positive")
    material_length: float = param(0.25e-3, "Hillerborg length E G_f / f^2 of the default fracture energies",
                                   unit="length", check="positive")
    fracture_energy: float | None = param(160.0, "tensile fracture energy G_ft (J/m^2), the same for every chi "
                                          "(see the description); None: sigma_t^2 l_ch / E",
                                          kind=float, check="positive")
    crushing_energy: float | None = param(None, "compressive fracture energy G_fc (J/m^2); default sigma_c^2 l_ch / E",
                                          kind=float, check="positive")
    erosion_limit: float = param(0.99, "damage at which a cell is eroded, in (0, 1]")
    mr: float = param(0.06, "meshing ratio MR = s/2R (Eq. 4-1)", check=(0.0, 1.0))
    h_contact: float | None = param(None, "element size at the pole (m); default MR x 2R / 4", unit="length",
                                    check="positive")
    refine_radius: float | None = param(None, "radius of the refined disc at the pole (m)", unit="length",
                                        check="positive")
    delta_max: float | None = param(None, "largest approach per contact (m)", unit="length", check="positive")
    load_periods: float = param(40.0, "loading time to delta_max in transit times 2R/c_d", check="positive")
    stop_fraction: float = param(0.6, "stop once the force falls below this fraction of its peak", check=(0.0, 1.0))
    penalty_scale: float = param(4.0, "platen penalty scale s", check="positive")
    n_records: int = param(150, "history records over the loading")
    sweep: bool = param(False, "run the five chi of Table C-2 (942, 589, 263, 138, 65 N)", negatable=True)
    extra: dict = field(default_factory=dict)

    @property
    def R(self) -> float:
        return 0.5 * self.D

    @property
    def sigma_t(self) -> float:
        return self.sigma_c / (1.0 + self.chi)

    def validate(self) -> None:
        """InputError for out-of-range inputs, before any meshing (also the material's checks)."""
        validate_fields(self, "breakage")
        if not (0.0 < self.erosion_limit <= 1.0):
            raise InputError(f"breakage: erosion_limit (--erosion-limit) must lie in (0, 1], got {self.erosion_limit!r}")
        if self.n_records < 10:
            raise InputError(f"breakage: n_records must be >= 10, got {self.n_records}")
        for chi in self.chis():
            self.material(chi)  # refuses chi <= 0, sigma_c >= E, bad energies
        if self.delta_max is not None and not self.delta_max < 0.2 * self.R:
            raise InputError(f"breakage: delta_max must be below 0.2 R = {0.2 * self.R:.3g} m, got {self.delta_max}")
        h = self.contact_size
        l_max = min(self.material(chi).max_element_size for chi in self.chis())
        longest = max(h, 2.0 * self.mr * self.D)  # the gmsh octants' longest edges reach about 2 s (2.25 s seen)
        if longest >= l_max:
            raise InputError(
                f"breakage: edges of up to {longest:.3g} m (2 MR D) are longer than the crack band admits "
                f"({l_max:.3g} m; snap-back): lower --mr / --h-contact or raise --material-length / --fracture-energy")

    def chis(self) -> tuple[float, ...]:
        from fem_grains.theory import TABLE_C2

        return tuple(row[0] for row in TABLE_C2) if self.sweep else (float(self.chi),)

    def material(self, chi: float):
        from fem_grains.solver.materials import DamageMaterial

        return DamageMaterial(self.E, self.nu, self.rho, self.sigma_c, chi, fracture_energy=self.fracture_energy,
                              crushing_energy=self.crushing_energy, material_length=self.material_length,
                              erosion_limit=self.erosion_limit, name="sphere")

    @property
    def contact_size(self) -> float:
        return self.h_contact if self.h_contact is not None else self.mr * self.D / 4.0

    def splitting_estimate(self, chi: float) -> float:
        """Hiramatsu & Oka (1966): ``F = sigma_t D^2 / 0.9`` (N)."""
        return self.sigma_c / (1.0 + chi) * self.D ** 2 / 0.9

    def approach_max(self, chi: float) -> float:
        from fem_grains import theory

        if self.delta_max is not None:
            return self.delta_max
        return min(2.5 * float(theory.hertz_approach(self.splitting_estimate(chi), self.R, self.E, self.nu)),
                   0.19 * self.R)


def sphere_mesh(p: BreakageParams, comm: MPI.Comm, chis: tuple[float, ...] | None = None):
    """The octant, refined at the pole for the largest contact of ``chis`` (default: the chi
    values run)."""
    from fem_grains import theory
    from fem_grains.meshing import assembly
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres

    f_big = 1.5 * max(p.splitting_estimate(chi) for chi in (chis or p.chis()))
    radius = p.refine_radius if p.refine_radius is not None else \
        1.3 * float(theory.hertz_contact_radius(f_big, p.R, p.E, p.nu))
    refine = Refinement(((0.0, 0.0, p.R),), p.contact_size, min(radius, 0.9 * p.R))
    if comm.rank == 0:
        x, cells, body = mesh_spheres([SphereSpec(p.R, p.mr, part="octant", refine=refine)])
    else:
        x = cells = body = None
    return assembly.from_arrays(comm, x, cells, body)


def run_one(p: BreakageParams, chi: float, mbm, comm: MPI.Comm, progress: bool = True,
            out_dir: str | Path | None = None) -> dict:
    """One sphere to beyond its peak: curve and scalars of one chi."""
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidPlane, Symmetry
    from fem_grains.solver.time import ExplicitSolver, Settings

    t0 = time.perf_counter()
    mat = p.material(chi)
    model = build_model(mbm, {int(mbm.body_ids[0]): mat})
    d_max = p.approach_max(chi)
    t_load = p.load_periods * 2.0 * p.R / mat.wave_speed
    t_start = 0.05 * t_load  # smooth start (zero initial velocity), then constant speed
    v = d_max / (t_load - 0.5 * t_start)

    def motion(t: float) -> np.ndarray:
        if t < t_start:
            z = 0.5 * v * t * t / t_start
        else:
            z = 0.5 * v * t_start + v * (t - t_start)
        return np.array([0.0, 0.0, -min(z, d_max)])

    top = RigidPlane("top", (0.0, 0.0, p.R), (0.0, 0.0, -1.0), motion=motion, penalty_scale=p.penalty_scale)
    solver = ExplicitSolver(model, [top], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings(), travel=d_max)
    solver.prepare()  # the material's check_group ran when the cells were grouped: snap-back refused
    first_t = {"force": None, "disp": None}

    def on_record(s, rec: dict) -> None:
        if first_t["force"] is None:
            n_dam = sum(int(np.count_nonzero(st.d_t > 0.0)) for _, st in s.material_states())
            if comm.allreduce(n_dam) > 0:
                first_t["force"] = float(rec["top_force"])
                first_t["disp"] = float(rec["top_disp"])

    n_chunks = 20
    peak = 0.0
    d_peak = 0.0
    stopped_at = None
    for k in range(1, n_chunks + 1):
        solver.run(t_load * k / n_chunks, n_records=max(p.n_records // n_chunks, 2), on_record=on_record,
                   progress=False, label=f"breakage chi={chi:g}", out_dir=out_dir)
        f = solver.history.array("top_force")
        d = solver.history.array("top_disp")
        i = int(np.argmax(f))
        peak, d_peak = float(f[i]), float(d[i])
        if f[-1] < p.stop_fraction * peak and d[-1] > (1.0 + POST_PEAK_MARGIN) * d_peak:
            stopped_at = float(d[-1])
            break
    h = solver.history
    f, d = h.array("top_force"), h.array("top_disp")
    i_peak = int(np.argmax(f))
    # the ledger up to the peak (octant values; relative residual is scale-free)
    ext = h.array("external")
    res = h.array("kinetic") + h.array("internal") + h.array("penalty") + h.array("damping") - ext
    if "friction" in h.columns:
        res = res + h.array("friction")
    rng = slice(0, i_peak + 1)
    w_ext_peak = float(np.max(np.abs(ext[rng]))) if i_peak >= 0 else float("nan")
    resid_peak = float(np.max(np.abs(res[rng])) / w_ext_peak) if w_ext_peak > 0 else float("nan")
    resid_all = float(np.max(np.abs(res)) / max(np.max(np.abs(ext)), 1e-300))
    states = solver.material_states()
    (index, st), = states
    vol = model.vol[index]
    w_dam = comm.allreduce(float(np.dot(vol, st.w_damage)))
    v_er = comm.allreduce(float(np.dot(vol, st.eroded)))
    v_all = comm.allreduce(float(vol.sum()))
    n_dt = comm.allreduce(int(np.count_nonzero(st.d_t > 0)))
    n_dc = comm.allreduce(int(np.count_nonzero(st.d_c > 0)))
    eroded = np.zeros(len(model.cells))
    eroded[index] = st.eroded
    frag = count_fragments(model, eroded, planes=(0, 1, 2))
    from fem_grains import theory

    table = {row[0]: row[3] for row in theory.TABLE_C2}
    f_tab = table.get(float(chi)) if abs(p.sigma_c - 2000e6) < 1e-6 * 2000e6 and abs(p.D - 2.2e-3) < 1e-9 else None
    sc = {
        "chi": float(chi), "sigma_t": mat.sigma_t,
        "peak_force": float(f[i_peak]), "displacement_at_peak": float(d[i_peak]),
        "first_tensile_damage_force": first_t["force"], "first_tensile_damage_displacement": first_t["disp"],
        "fragments": frag["fragments"], "octant_pieces": frag["octant_pieces"],
        "damage_dissipation": 8.0 * w_dam,
        "energy_balance_residual_to_peak": resid_peak, "energy_balance_residual": resid_all,
        "eroded_fraction": v_er / v_all if v_all > 0 else 0.0, "mass_lost": 8.0 * mat.rho * v_er,
        "damaged_cells_tension": n_dt, "damaged_cells_compression": n_dc,
        "hiramatsu_oka_force": p.splitting_estimate(chi),
        "russell_muir_wood_force": float(theory.russell_muir_wood_force(mat.sigma_t, chi, p.R, p.E, p.nu)),
        "hertz_force_at_peak_displacement": float(theory.hertz_force(max(d[i_peak], 0.0), p.R, p.E, p.nu)),
        "table_c2_force": f_tab, "rel_error_vs_table_c2": (float(f[i_peak]) / f_tab - 1.0) if f_tab else None,
        "fracture_energy": mat.fracture_energy, "crushing_energy": mat.crushing_energy,
        "stopped_at_displacement": stopped_at, "delta_max": d_max,
        "n_cells": model.n_global_cells(), "wall_s": time.perf_counter() - t0,
    }
    return {"scalars": sc, "delta": d.tolist(), "force": f.tolist(), "solver": solver.report()}


def run_breakage(p: BreakageParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir: str | Path | None = None,
                 progress: bool = True) -> dict:
    """Run one chi (or the sweep) and return the validation record."""
    from fem_grains import theory

    p.validate()
    t0 = time.perf_counter()
    runs = []
    setup = 0.0
    for chi in p.chis():  # each chi on the mesh a single --chi run has: refined for its own contact
        t1 = time.perf_counter()
        mbm = sphere_mesh(p, comm, (chi,))
        setup += time.perf_counter() - t1
        runs.append(run_one(p, chi, mbm, comm, progress=progress, out_dir=out_dir))
    series: dict[str, list] = {}
    for r in runs:
        key = f"chi{r['scalars']['chi']:g}"
        series[f"delta_{key}"] = r["delta"]
        series[f"force_{key}"] = r["force"]
    dgrid = np.linspace(0.0, max(max(r["delta"]) for r in runs), 60)
    series["delta_hertz"] = dgrid.tolist()
    series["force_hertz"] = theory.hertz_force(dgrid, p.R, p.E, p.nu).tolist()  # Eq. 4-2 = Eq. C-7 corrected
    if len(runs) == 1:
        scalars = dict(runs[0]["scalars"])
    else:
        scalars = {}
        for name in ("peak_force", "displacement_at_peak", "first_tensile_damage_force", "fragments",
                     "damage_dissipation", "energy_balance_residual_to_peak", "rel_error_vs_table_c2",
                     "russell_muir_wood_force", "table_c2_force", "hiramatsu_oka_force", "eroded_fraction",
                     "mass_lost", "wall_s", "chi", "sigma_t"):
            scalars[name] = [r["scalars"][name] for r in runs]
        pk = np.array(scalars["peak_force"])
        scalars["monotonic_in_chi"] = bool(np.all(np.diff(pk) < 0))
    scalars["setup_s"] = setup
    errs = [r["scalars"]["rel_error_vs_table_c2"] for r in runs]
    max_err = max(abs(e) for e in errs) if all(e is not None for e in errs) else None
    return make_record("breakage", params_record(p, chis=list(p.chis())), max_err, time.perf_counter() - t0, series,
                       scalars, runs[-1]["solver"])


def plot(record: dict, path: str | Path) -> Path:
    """Force against approach per chi with Hertz; with the sweep, peak force against chi vs
    Table C-2, Russell & Muir Wood (Eq. C-5) and Hiramatsu-Oka."""
    from fem_grains import theory

    plt = pyplot()
    s, sc, pr = record["series"], record["scalars"], record["params"]
    chis = pr["chis"]
    sweep = len(chis) > 1
    fig, axs = plt.subplots(1, 2 if sweep else 1, figsize=(13 if sweep else 7, 4.8), squeeze=False)
    ax = axs[0, 0]
    ax.plot(np.array(s["delta_hertz"]) * 1e6, s["force_hertz"], "k--", lw=1, label="elastic, Hertz (Eq. C-7 corrected)")
    for i, chi in enumerate(chis):
        col = plt.cm.viridis(0.9 * i / max(len(chis) - 1, 1))
        ax.plot(np.array(s[f"delta_chi{chi:g}"]) * 1e6, s[f"force_chi{chi:g}"], "-", color=col,
                label=f"chi = {chi:g} (sigma_t = {pr['sigma_c'] / (1 + chi) / 1e6:g} MPa)")
    top = max(max(s[f"force_chi{chi:g}"]) for chi in chis)
    ax.set_ylim(0, 1.3 * top)
    ax.set_xlim(0, 1e6 * max(max(s[f"delta_chi{chi:g}"]) for chi in chis))
    ax.set_xlabel("approach per contact (um)")
    ax.set_ylabel("normal force F_N (N)")
    ax.set_title(f"damage sphere D = {pr['D'] * 1e3:g} mm, MR {pr['mr']:g}: force-approach (Fig. C-2)", fontsize=10)
    ax.legend(fontsize=8)
    if sweep:
        ax = axs[0, 1]
        tab = np.array(theory.TABLE_C2)
        ax.loglog(tab[:, 0], tab[:, 3], "ks", ms=7, label="Table C-2 (Abaqus CDP, thesis)")
        ax.loglog(chis, sc["peak_force"], "ro-", label="uFE damage: peak force")
        ax.loglog(chis, [v if v else np.nan for v in sc["first_tensile_damage_force"]], "r^:", mfc="none",
                  label="uFE: first tensile damage")
        cg = np.geomspace(min(chis), max(chis), 50)
        ax.loglog(cg, theory.russell_muir_wood_force(pr["sigma_c"] / (1 + cg), cg, 0.5 * pr["D"], pr["E"], pr["nu"]),
                  "b-", label="Russell & Muir Wood Eq. C-5 (Hertz angle)")
        ax.loglog(cg, pr["sigma_c"] / (1 + cg) * pr["D"] ** 2 / 0.9, "g--", lw=1, label="Hiramatsu & Oka sigma_t D^2/0.9")
        ax.fill_between(tab[:, 0], 0.7 * tab[:, 3], 1.3 * tab[:, 3], color="gray", alpha=0.2, label="Table C-2 +-30 %")
        ax.set_xlabel("chi = |sigma_c| / sigma_t - 1")
        ax.set_ylabel("normal force at breakage (N)")
        errs = [e for e in sc["rel_error_vs_table_c2"] if e is not None]
        ax.set_title(f"sigma_c = {pr['sigma_c'] / 1e6:g} MPa; max |error| vs Table C-2 "
                     f"{100 * max(abs(e) for e in errs):.0f} %" if errs else "", fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def summary_line(record: dict) -> str:
    sc = record["scalars"]
    if isinstance(sc["peak_force"], list):
        body = ", ".join(f"chi {c:g}: {f:.0f} N" + (f" ({100 * e:+.0f} %)" if e is not None else "")
                         for c, f, e in zip(sc["chi"], sc["peak_force"], sc["rel_error_vs_table_c2"]))
        return f"breakage sweep: {body}; monotonic {sc['monotonic_in_chi']}; wall {record['wall_s']:.0f} s"
    e = sc["rel_error_vs_table_c2"]
    return (f"breakage chi {sc['chi']:g}: peak {sc['peak_force']:.1f} N at {1e6 * sc['displacement_at_peak']:.1f} um"
            + (f" (Table C-2 {sc['table_c2_force']:g} N, {100 * e:+.1f} %)" if e is not None else "")
            + f"; first tensile damage at {sc['first_tensile_damage_force'] or float('nan'):.1f} N; "
            f"{sc['fragments']} fragments; damage dissipation {1e6 * sc['damage_dissipation']:.2f} uJ; energy residual to "
            f"peak {100 * sc['energy_balance_residual_to_peak']:.2f} %; wall {record['wall_s']:.0f} s")


CASE = Case(
    "breakage", BreakageParams, run_breakage,
    options=("chi", "sigma_c", "D", "mr", "sweep", "E", "nu", "rho", "material_length", "fracture_energy",
             "crushing_energy", "erosion_limit", "h_contact", "refine_radius", "delta_max", "load_periods",
             "stop_fraction", "penalty_scale", "n_records"),
    plot=plot, summary=summary_line,
    help="damage sphere crushed between platens: peak force against Table C-2 (App. C)",
    description=__doc__, raw_description=True)
