"""Scene type ``thermal_cycling``: grains poured into a container, seated under a dead-load piston
and heated and cooled N times (thesis App. A).

App. A pours glass ballotini and sands into PMMA (32 mm) and aluminium (140 mm) cylinders
(H/D ~ 1.2), seats them under a piston of about 0.7 kPa and heats them from 25 to 85 C and back
once a day (Delta T = 60 K); the samples densify, more in PMMA (alpha_c = 77e-6 1/K) than in
aluminium (23.5e-6), most in the first cycles (Tables A-2, A-4). The run:

1. **pouring** (:mod:`fem_grains.workflow.pouring`): ``grains.n`` spheres, diameters uniform in
   d50 (1 +- ``grains.spread``), at random non-overlapping positions in the container, fall and
   settle under gravity with mass-proportional damping; the piston is parked above them;
   (``pouring.taps`` > 0) then **tapped**: the container lifted and lowered ``taps`` times
   (:func:`~fem_grains.workflow.pouring.tap_lift`, amplitude ``pouring.tap_amplitude`` d50,
   frequency ``pouring.tap_frequency`` / t_f, a rest of ``pouring.tap_rest_fall_times`` t_f
   after each); at the end of the pour and of the taps ``pour.json`` gets whether the sample
   is at rest (E_K below ``scaling.rest_fraction`` of the work of gravity), its settle time in
   t_f and the packing in the measurement volume below the free surface. The contact mass
   scaling and the penalties are scene keys (``scaling.contact_mass_ratio``,
   ``scaling.penalty_scale``): with mass scaling the weight moves a larger inertia and a pour
   falls slower (:mod:`fem_grains.workflow.pouring`);
2. **seating**: the piston (:class:`~fem_grains.solver.boundaries.DeadLoadPiston`, mass = its
   dead weight / g) is put on the highest grain and let go under its load;
3. **cycles**: dT(t) = heat-hold-cool-hold cycles of ``loading.delta_T``
   (:func:`~fem_grains.solver.materials.thermal.cyclic_temperature`); the grains take the
   eigenstrain alpha_g dT (:class:`~fem_grains.solver.materials.thermal.ThermalStrain`), the
   wall and the base expand by alpha_c dT (:class:`~fem_grains.solver.boundaries.CylinderWall`,
   :class:`~fem_grains.solver.boundaries.ExpandingBase`). After every cycle (back at the
   reference temperature, after the hold): piston height H, void ratio
   e = pi R_0^2 H / V_s - 1, relative density D_r = (e_max - e) / (e_max - e_min) with Table
   A-1's e_min, e_max, solid fraction, and the packing in a measurement volume
   ``output.measure_margin`` d50 (1 by default) away from the wall, the base and the piston (the
   64-gon prism inscribed in that cylinder, the solid in it exact by clipping the tetrahedra:
   :func:`~fem_grains.workflow.pouring.measure_packing`; keys ``measured_*``). V_s is the volume
   of the meshed grains (the faceted polyhedra the simulation has and whose facets touch), a
   fraction ``faceting.mesh_over_sphere`` of the true spheres' (pi/6) sum d^3; the
   ``*_spheres`` keys give e with the true spheres' volume instead (the same packing with each
   facet grain replaced by its circumscribed sphere's volume).

**Scaling (what it keeps and what it changes).** Kept: the grain size d50 (180 um, glass
ballotini), the materials (glass E = 63 GPa, nu = 0.22, alpha_g = 9e-6; Table A-3's container
alphas), friction, Delta T = 60 K (so every thermal strain), and the ratio of the piston
pressure to the self-weight stress at the base (0.7 kPa against rho_b g H of the 38 mm thesis
sample, 1.2). Changed: the container is ``container.diameter`` d50 across instead of 178 d50
(PMMA): a few hundred grains instead of millions (the shipped scene: 200 grains, 8 d50), so the
wall's radial growth per heating is alpha_c dT R_c, 0.018 d50 (PMMA, 8 d50) against 0.4 d50 in
the thesis (the densification per cycle cannot match the thesis's in size, only in trend), and
the seated sample is lower than the thesis's (shipped scene H/D = 0.47 against 1.2); gravity is
raised to g* so that the self-weight strain rho g* H / E is ``scaling.weight_strain`` (shipped
4e-4: grains still nearly rigid, contacts deform by ~4e-4 d50) and the piston pressure by the
same factor (the stresses keep their ratios; the contact compliance against the thermal
displacements is larger than in the laboratory); time is compressed: a day-long cycle lasts
``loading.cycle_fall_times`` free-fall times t_f = sqrt(2 H / g*) of the sample (shipped: 4 t_f =
3.5e-5 s, a compression of 2.4e9; the summary gives the factor). The rate check is two runs at
different ``loading.cycle_fall_times`` against the spread of two seeds (docs/thermal_cycling.md,
"Rate check").

Outputs: ``summary.json`` (``void_ratio_per_cycle``, ``delta_Dr_per_cycle`` in per cent, one per
completed cycle, piston heights, solid fractions, energies, timings), ``cycles.json``,
``history.csv``, ``thermal_cycling.png``, ``checkpoint.h5`` (written at every stage and cycle
boundary: ``--resume`` continues across a cycle boundary), ``scene.json``. SI units.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fem_grains.scene import SceneSettings, open_run_folder, read_scene_tables, setting, table

__all__ = ["CONTAINER_ALPHA", "ThermalCyclingScene", "read_scene", "run_scene", "OUTPUTS"]

#: Files a run writes into its folder (deleted by ``--overwrite``).
OUTPUTS = ("cycles.json", "pour.json", "history.csv", "thermal_cycling.png", "scene.json", "checkpoint.h5.tmp",
           "last_good_state.h5")

#: Linear thermal expansion coefficients of the containers, 1/K (thesis Table A-3).
CONTAINER_ALPHA = {"pmma": 77e-6, "aluminium": 23.5e-6}

#: Self-weight stress at the base of the thesis's PMMA sample: rho_b g H, rho_b = 2500 / (1 + 0.6),
#: H = 1.2 x 32 mm (App. A); the piston's 0.7 kPa is 1.2 times it.
_THESIS_SELF_WEIGHT = 2500.0 / 1.6 * 9.81 * 1.2 * 0.032

_POS = dict(lo=0.0, open_lo=True)


@dataclass(frozen=True)
class Grains:
    """``[grains]``: the spheres poured (glass ballotini by default)."""

    n: int = setting("int", 24, 2, doc="number of grains")
    d50: float = setting("length", 180e-6, **_POS, doc="median diameter (App. A glass ballotini: 180 um)")
    spread: float = setting("float", 0.1, 0.0, 0.5, doc="diameters uniform in d50 (1 +- spread)")
    mr: float = setting("float", 0.35, 0.1, 0.6, doc="meshing ratio of the sphere mesh (Eq. 4-1)")
    seed: int = setting("int", 1, 0, doc="random positions and sizes")
    E: float = setting("pressure", 63e9, **_POS, doc="Young's modulus (glass)")
    nu: float = setting("float", 0.22, -1.0, 0.5, open_lo=True, open_hi=True, doc="Poisson's ratio")
    rho: float = setting("float", 2500.0, **_POS, doc="density, kg/m^3")
    alpha: float = setting("float", 9e-6, -1e-3, 1e-3, doc="thermal expansion, 1/K (Table A-3 glass 9e-6)")
    mu: float = setting("float", 0.3, 0.0, doc="friction between grains")
    e_min: float = setting("float", 0.50, **_POS, doc="Table A-1 minimum void ratio (glass ballotini)")
    e_max: float = setting("float", 0.75, **_POS, doc="Table A-1 maximum void ratio (glass ballotini)")


@dataclass(frozen=True)
class Container:
    """``[container]``: the rigid cylinder and base, expanding with alpha_c dT."""

    material: str = setting("str", "pmma", choices=tuple(CONTAINER_ALPHA), doc="Table A-3 alpha_c")
    alpha: float | None = setting("float", None, -1e-3, 1e-3, doc="explicit alpha_c, 1/K (overrides material)")
    diameter: float = setting("float", 4.0, **_POS, doc="inner diameter in d50")
    mu: float = setting("float", 0.3, 0.0, doc="friction of the wall and the base")
    pour_fraction: float = setting("float", 0.15, 0.01, 0.3, doc="solid fraction of the pouring volume")

    @property
    def alpha_c(self) -> float:
        return CONTAINER_ALPHA[self.material] if self.alpha is None else self.alpha


@dataclass(frozen=True)
class Loading:
    """``[loading]``: piston and temperature cycles; times in free-fall times t_f of the sample."""

    cycles: int = setting("int", 2, 1, doc="number of heat-cool cycles")
    delta_T: float = setting("float", 60.0, doc="temperature rise of a cycle, K (App. A: 25 to 85 C)")
    piston_pressure: float = setting("pressure", 700.0, **_POS, doc="dead load / area (App. A ~0.7 kPa), scaled")
    cycle_fall_times: float = setting("float", 4.0, 1.0, doc="period of one cycle / t_f")
    ramp_fraction: float = setting("float", 0.4, 0.05, 0.5, doc="heating ramp (and cooling ramp) / period; "
                                   "the rest is the holds at dT and at 0")
    pour_fall_times: float = setting("float", 10.0, 0.5, doc="pouring stage / t_f")
    seat_fall_times: float = setting("float", 8.0, 0.5, doc="seating under the piston / t_f")


@dataclass(frozen=True)
class Scaling:
    """``[scaling]``: gravity, damping and the settling check."""

    weight_strain: float = setting("float", 1e-4, 0.0, 1e-2, open_lo=True, doc="rho g* H / E: sets gravity g*")
    damping_fall_times: float = setting("float", 1.5, 0.0, doc="mass-proportional damping alpha t_f")
    rest_fraction: float = setting("float", 0.01, 0.0, 1.0, open_lo=True,
                                   doc="at rest: E_K below this fraction of the gravity work")
    max_quasi_static_ratio: float = setting("float", 1e-4, 0.0, open_lo=True,
                                            doc="largest wall speed alpha_c dT/dt R_c over the wave speed")
    penalty_scale: float = setting("float", 1.0, 0.0, open_lo=True,
                                   doc="s of every penalty k = s E A^2 / V (grains, wall, base, piston)")
    contact_mass_ratio: float = setting("float", 0.25, 0.0,
                                        doc="solver's contact mass scaling beta (0: none; it slows a pour: "
                                        "the weight stays the physical mass's)")


@dataclass(frozen=True)
class Pouring:
    """``[pouring]``: tapping after the pour (the container, wall and base, lifted and lowered
    along its axis; :func:`~fem_grains.workflow.pouring.tap_lift`)."""

    taps: int = setting("int", 0, 0, doc="number of taps after the pour (0: none)")
    tap_amplitude: float = setting("float", 0.5, 0.0, open_lo=True, doc="lift of a tap, in d50")
    tap_frequency: float = setting("float", 1.5, 0.0, open_lo=True,
                                   doc="1 / duration of a tap, in 1 / t_f (Gamma = 2 pi^2 A f^2 / g*)")
    tap_rest_fall_times: float = setting("float", 1.5, 0.0, doc="rest after every tap / t_f")


@dataclass(frozen=True)
class Output:
    """``[output]``."""

    plots: bool = setting("bool", True, doc="write thermal_cycling.png", hashed=False)
    measure_margin: float = setting("float", 1.0, 0.0, doc="measurement volume: distance from the wall, the base "
                                    "and the piston, in d50", hashed=False)
    n_records: int = setting("int", 400, 10, doc="history records over the run")


@dataclass(frozen=True)
class ThermalCyclingScene(SceneSettings):
    """A resolved ``thermal_cycling`` scene."""

    grains: Grains = table(Grains)
    container: Container = table(Container)
    loading: Loading = table(Loading)
    scaling: Scaling = table(Scaling)
    output: Output = table(Output)
    pouring: Pouring = table(Pouring)


def read_scene(scene: dict) -> tuple[ThermalCyclingScene, list[str]]:
    """A ``thermal_cycling`` scene validated in one pass (nothing run); settings and problems."""
    s, problems = read_scene_tables(ThermalCyclingScene, scene)
    if problems:
        return s, problems
    g, c = s.grains, s.container
    if c.diameter <= 1.0 + g.spread:
        problems.append(f"container.diameter = {c.diameter:g} d50 is not wider than the largest grain "
                        f"({1 + g.spread:g} d50): the container is smaller than the grains")
    if s.output.measure_margin >= 0.5 * c.diameter:
        problems.append(f"output.measure_margin = {s.output.measure_margin:g} d50 leaves no measurement volume in a "
                        f"container {c.diameter:g} d50 across (needs < {0.5 * c.diameter:g})")
    if not g.e_max > g.e_min:
        problems.append(f"grains: e_max = {g.e_max:g} must be above e_min = {g.e_min:g}")
    if not math.isfinite(s.loading.delta_T) or s.loading.delta_T == 0:
        problems.append(f"loading.delta_T = {s.loading.delta_T!r}: need a finite, non-zero temperature change")
    return s, problems


# ----------------------------------------------------------------------------- the run
class _Setup:
    """Everything derived from the settings before any stepping (same on every rank)."""

    def __init__(self, s: ThermalCyclingScene):
        g, c, ld, sc = s.grains, s.container, s.loading, s.scaling
        rng = np.random.default_rng(g.seed)
        self.d = g.d50 * rng.uniform(1 - g.spread, 1 + g.spread, g.n)
        self.Rc = 0.5 * c.diameter * g.d50
        self.v_solid_sphere = math.pi / 6 * float((self.d**3).sum())
        area = math.pi * self.Rc**2
        self.h_pour = self.v_solid_sphere / (c.pour_fraction * area)
        # expected sample height at e ~ 0.65 (sets g* and the piston's scaled pressure)
        self.h_sample = self.v_solid_sphere * 1.65 / area
        self.g = sc.weight_strain * g.E / (g.rho * self.h_sample)
        self.t_fall = math.sqrt(2 * self.h_sample / self.g)
        self.stress_factor = g.rho / 1.65 * self.g * self.h_sample / _THESIS_SELF_WEIGHT
        self.p_piston = ld.piston_pressure * self.stress_factor
        self.load = self.p_piston * area
        self.piston_mass = self.load / self.g
        self.damping = sc.damping_fall_times / self.t_fall
        self.t_pour = ld.pour_fall_times * self.t_fall
        pr = s.pouring
        self.tap_amplitude = pr.tap_amplitude * g.d50
        self.tap_frequency = pr.tap_frequency / self.t_fall
        self.tap_gamma = 2.0 * math.pi**2 * self.tap_amplitude * self.tap_frequency**2 / self.g
        self.t_taps = self.t_pour + pr.taps * (1.0 / self.tap_frequency + pr.tap_rest_fall_times * self.t_fall)
        self.t_seat = self.t_taps + ld.seat_fall_times * self.t_fall
        self.period = ld.cycle_fall_times * self.t_fall
        self.cycle_ends = [self.t_seat + (k + 1) * self.period for k in range(ld.cycles)]
        self.alpha_c = c.alpha_c
        self.time_compression = 86400.0 / self.period
        from fem_grains.solver.materials.thermal import cyclic_temperature

        self.temperature = cyclic_temperature(ld.cycles, ld.delta_T, self.period, ramp_fraction=ld.ramp_fraction)


def _build(s: ThermalCyclingScene, st: _Setup, comm):
    from fem_grains.meshing import assembly
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import DeadLoadPiston
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver.materials.thermal import ThermalStrain
    from fem_grains.solver.time import ExplicitSolver, Settings
    from fem_grains.workflow.pouring import place_spheres, pouring_interactions, sphere_grains, tap_lift

    g, ld = s.grains, s.loading
    arrays = None
    if comm.rank == 0:
        centres = place_spheres(st.d, st.Rc, st.h_pour, gap=0.02 * g.d50, seed=g.seed)
        arrays = sphere_grains(st.d, centres, mr=g.mr)
    x, cells, body = arrays if comm.rank == 0 else (np.zeros((0, 3)), np.zeros((0, 4), np.int64), np.zeros(0, np.int32))
    mbm = assembly.from_arrays(comm, x, cells, body)
    mat = LinearElastic(g.E, g.nu, g.rho, name="glass", thermal_expansion=g.alpha)
    model = build_model(mbm, {int(b): mat for b in mbm.body_ids})
    hist = st.temperature
    hist.check_quasi_static(st.alpha_c, st.Rc, mat.wave_speed, s.scaling.max_quasi_static_ratio)

    def delta_T(t: float) -> float:
        return hist(t - st.t_seat)

    def wall_strain(t: float) -> float:
        return st.alpha_c * delta_T(t)

    pr, ps = s.pouring, s.scaling.penalty_scale
    lift = tap_lift(pr.taps, st.tap_amplitude, st.tap_frequency, pr.tap_rest_fall_times * st.t_fall, st.t_pour)
    acts = pouring_interactions(st.Rc, [0.0, 0.0, -st.g], g.mu, s.container.mu, wall_strain=wall_strain,
                                penalty_scale=ps, lift=lift)
    top = st.h_pour + 0.5 * g.d50 + (st.tap_amplitude if pr.taps else 0.0)
    acts.append(DeadLoadPiston("piston", [0.0, 0.0, top], [0.0, 0.0, -1.0], load=st.load, mass=st.piston_mass,
                               damping=st.damping, mu=s.container.mu, reach=np.inf, held=True, penalty_scale=ps))
    acts.append(ThermalStrain(model, delta_T))
    beta = s.scaling.contact_mass_ratio
    solver = ExplicitSolver(model, acts, settings=Settings(damping=st.damping, contact_mass_ratio=beta or None),
                            travel=st.h_pour)
    return model, solver, acts


def _measure(comm, s, st, model, solver, acts, cycle: int) -> dict:
    from mpi4py import MPI

    from fem_grains.workflow.pouring import PackingMeasure, measure_packing

    piston = acts[4]
    z_top = float(piston.position(solver.t)[2])
    x = model.x0.reshape(-1, 3) + solver.u.array.reshape(-1, 3)
    vs = comm.allreduce(float(np.abs(model.vol).sum()))
    e = math.pi * st.Rc**2 * z_top / vs - 1.0
    g = s.grains
    gap = s.output.measure_margin * g.d50
    if z_top - gap > gap:
        m = measure_packing(comm, x, model.cells, model.cell_body, st.Rc - gap, gap, z_top - gap,
                            acts[1].active_body_pairs())
    else:  # the sample is lower than the two margins: no measurement volume (NaN, said in the log)
        nan = float("nan")
        m = PackingMeasure(solid_fraction=nan, void_ratio=nan, coordination=nan, n_grains=0, radius=st.Rc - gap,
                           z_lo=gap, z_hi=z_top - gap)
    e_voi = m.void_ratio
    facet = vs / st.v_solid_sphere  # meshed (faceted) solid volume over the true spheres'
    phi_sph = m.solid_fraction / facet
    e_sph = (1 - phi_sph) / phi_sph if phi_sph > 0 else float("inf")  # no grain in the volume (measure_packing's)
    ke = solver.energies.kinetic
    zmax = comm.allreduce(float(x[:, 2].max()) if len(x) else -np.inf, op=MPI.MAX)
    return {"cycle": cycle, "t": solver.t, "piston_height": z_top, "highest_node": zmax, "void_ratio": e,
            "relative_density": (g.e_max - e) / (g.e_max - g.e_min), "solid_fraction": 1.0 / (1.0 + e),
            "measured": m.to_dict() | {
                "relative_density": (g.e_max - e_voi) / (g.e_max - g.e_min),
                "solid_fraction_spheres": phi_sph, "void_ratio_spheres": e_sph,
                "relative_density_spheres": (g.e_max - e_sph) / (g.e_max - g.e_min)},
            "solid_volume_mesh": vs, "solid_volume_spheres": st.v_solid_sphere,
            "void_ratio_spheres": math.pi * st.Rc**2 * z_top / st.v_solid_sphere - 1.0, "kinetic": ke, "gravity_work": solver.history.array("gravity_work")[-1]
            if len(solver.history.array("gravity_work")) else 0.0, "balance_residual": solver.energies.residual(),
            "external_work": solver.energies.external}


def _free_packing(comm, s, st, model, solver, acts, stage: str) -> dict:
    """The state at the end of the pour or of the taps (no piston on the sample): at rest or
    not (:func:`~fem_grains.workflow.pouring.at_rest`), the settle time (in t_f, from the start
    of the pour or from the end of the last tap, :func:`~fem_grains.workflow.pouring.settle_time`
    over the records of the stage), the free surface (90 % quantile of the grains' tops,
    :func:`~fem_grains.workflow.pouring.surface_height`) and the packing in the measurement
    volume ``output.measure_margin`` d50 from the wall, the base and that surface."""
    from mpi4py import MPI

    from fem_grains.workflow.pouring import (PackingMeasure, at_rest, grain_centres, measure_packing, settle_time,
                                             surface_height)

    x = model.x0.reshape(-1, 3) + solver.u.array.reshape(-1, 3)
    zmax = comm.allreduce(float(x[:, 2].max()) if len(x) else -np.inf, op=MPI.MAX)
    ke, wg = solver.energies.kinetic, float(solver.history.array("gravity_work")[-1])
    cols = solver.history.columns
    t = np.asarray(cols["t"])
    t0 = 0.0 if stage == "pour" else st.t_taps - s.pouring.tap_rest_fall_times * st.t_fall
    sel = (t > t0 + 1e-3 * solver.dt) & (t <= solver.t + 0.5 * solver.dt)
    t_settle = settle_time(t[sel], np.asarray(cols["kinetic"])[sel], np.asarray(cols["gravity_work"])[sel],
                           s.scaling.rest_fraction) if sel.any() else float("nan")
    c, v_body = grain_centres(comm, x, model.cells, model.cell_body)
    ids = np.flatnonzero(v_body > 0)
    top = surface_height(c[ids, 2], st.d[ids - 1])
    gap = s.output.measure_margin * s.grains.d50
    if top - gap > gap:
        m = measure_packing(comm, x, model.cells, model.cell_body, st.Rc - gap, gap, top - gap,
                            acts[1].active_body_pairs())
    else:
        nan = float("nan")
        m = PackingMeasure(nan, nan, nan, 0, st.Rc - gap, gap, top - gap)
    return {"stage": stage, "t": solver.t, "kinetic_over_gravity_work": ke / wg if wg > 0 else float("inf"),
            "at_rest": bool(at_rest(ke, wg, s.scaling.rest_fraction)),
            "settle_time_fall_times": (t_settle - t0) / st.t_fall, "rest_fraction": s.scaling.rest_fraction,
            "top": zmax, "surface": top, "void_ratio_surface": math.pi * st.Rc**2 * top /
            comm.allreduce(float(np.abs(model.vol).sum())) - 1.0, "measured": m.to_dict(),
            "taps": s.pouring.taps, "tap_gamma": st.tap_gamma, "steps": solver.step_count}


def run_scene(settings: ThermalCyclingScene, out_dir: Path, comm=None, resume: bool = False,
              max_steps: int | None = None, progress: bool = True) -> dict:
    """Run a resolved ``thermal_cycling`` scene into ``out_dir``; returns the summary."""
    from mpi4py import MPI

    if not isinstance(settings, ThermalCyclingScene):
        raise TypeError(f"run_scene needs the resolved scene, got {type(settings).__name__}")
    s = settings
    comm = MPI.COMM_WORLD if comm is None else comm
    out, h, ckpt = open_run_folder(s, out_dir, comm, resume)

    def log(msg: str) -> None:
        if progress and comm.rank == 0:
            print(msg, flush=True)

    t0 = time.perf_counter()
    st = _Setup(s)
    model, solver, acts = _build(s, st, comm)
    piston = acts[4]
    meta = {"scene_hash": h}
    cycles: list[dict] = []
    if resume:
        solver.load_checkpoint(ckpt, meta)
        cycles = json.loads((out / "cycles.json").read_text()) if (out / "cycles.json").exists() else []
        cycles = comm.bcast(cycles, root=0)
        log(f"resumed at t = {solver.t:.4e} s (step {solver.step_count}), {max(len(cycles) - 1, 0)} cycles done")
    else:
        stable = solver.prepare()
        log(f"{model.n_global_cells()} cells, {s.grains.n} grains, container {s.container.diameter:g} d50 "
            f"({s.container.material if s.container.alpha is None else 'alpha'} alpha_c = {st.alpha_c:.3g}); "
            f"g* = {st.g:.4g} m/s^2, t_f = {st.t_fall:.4g} s, dt = {solver.dt:.4g} s ({stable.describe()})")
    stages = ([("pour", st.t_pour)] + ([("taps", st.t_taps)] if s.pouring.taps else []) + [("seat", st.t_seat)] +
              [(f"cycle {k + 1}", te) for k, te in enumerate(st.cycle_ends)])
    t_end = stages[-1][1]
    n_rec = max(1, int(s.output.n_records * (st.period / t_end)))  # records per stage of one period
    steps_left = max_steps
    wall = {}
    for name, t_stage in stages:
        if solver.t >= t_stage - 0.5 * solver.dt:
            continue
        ts = time.perf_counter()
        n0 = solver.step_count
        # the pour and the taps: a record every 1/4 t_f at least (their settle time is read from them)
        n_stage = max(n_rec, int(4 * (t_stage - solver.t) / st.t_fall)) if name in ("pour", "taps") else n_rec
        solver.run(t_stage, n_records=n_stage, out_dir=out, progress=progress, label=name, checkpoint=ckpt,
                   max_steps=steps_left, checkpoint_meta=meta)
        wall[name] = time.perf_counter() - ts
        if solver.stopped_early:
            if comm.rank == 0:
                (out / "cycles.json").write_text(json.dumps(cycles, indent=1))
            log(f"stopped in stage {name} after --max-steps; continue with --resume")
            return {"stopped_early": True, "steps": solver.step_count, "t": solver.t, "checkpoint": str(ckpt)}
        if steps_left is not None:
            steps_left -= solver.step_count - n0
        if name in ("pour", "taps"):
            pour = _free_packing(comm, s, st, model, solver, acts, name)
            if name == "taps" or not s.pouring.taps:
                piston.release([0.0, 0.0, pour["top"] + 0.01 * s.grains.d50])
            log(f"{'poured' if name == 'pour' else 'tapped'}: E_K / W_gravity = {pour['kinetic_over_gravity_work']:.3e} "
                f"({'at rest' if pour['at_rest'] else 'NOT at rest'}, settled after "
                f"{pour['settle_time_fall_times']:.2f} t_f), surface at {pour['surface'] / s.grains.d50:.2f} d50, "
                f"measured e = {pour['measured']['void_ratio']:.4f}")
            if comm.rank == 0:
                old = json.loads((out / "pour.json").read_text()) if name == "taps" and (out / "pour.json").exists() \
                    else {}
                rec = pour if name == "pour" else dict(old, tapped=pour)
                (out / "pour.json").write_text(json.dumps(rec, indent=1, default=float))
        else:
            k = 0 if name == "seat" else int(name.split()[1])
            cycles.append(_measure(comm, s, st, model, solver, acts, k))
            c = cycles[-1]
            log(f"{name}: H = {c['piston_height'] / s.grains.d50:.4f} d50, e = {c['void_ratio']:.5f}, "
                f"D_r = {100 * c['relative_density']:.3f} %, E_K = {c['kinetic']:.3e} J")
            if comm.rank == 0:
                (out / "cycles.json").write_text(json.dumps(cycles, indent=1))
            if k >= 1 and solver.t < t_end - 0.5 * solver.dt:  # a partial summary after every cycle
                _write_outputs(s, _summary(s, st, solver, cycles, out, h, time.perf_counter() - t0, wall) |
                               {"complete": False}, solver, out, comm)
        solver.write_checkpoint(ckpt, meta)
        if steps_left is not None and steps_left < 1 and solver.t < t_end - 0.5 * solver.dt:
            log(f"stopped after stage {name} (--max-steps); continue with --resume")
            return {"stopped_early": True, "steps": solver.step_count, "t": solver.t, "checkpoint": str(ckpt)}
    summary = _summary(s, st, solver, cycles, out, h, time.perf_counter() - t0, wall) | {"complete": True}
    _write_outputs(s, summary, solver, out, comm)
    return summary


def _write_outputs(s, summary: dict, solver, out: Path, comm) -> None:
    """summary.json, history.csv and the chart (rank 0); after every cycle and at the end."""
    if comm.rank == 0:
        _write_history(out / "history.csv", solver.history.columns)
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
        if s.output.plots:
            plot(summary, solver.history.columns, out / "thermal_cycling.png")


def _summary(s, st, solver, cycles, out, h, wall_s, wall) -> dict:
    e = [c["void_ratio"] for c in cycles]
    dr = [c["relative_density"] for c in cycles]
    cols = solver.history.columns
    t = np.asarray(cols.get("t", []))
    # kinetic energy against the work of one cycle (quasi-static check)
    ext = np.asarray(cols.get("external", []))
    ke = np.asarray(cols.get("kinetic", []))
    ke_ratio, ke_phase, ke_start = [], [], []
    for k in range(1, len(cycles)):
        sel = (t > cycles[k - 1]["t"]) & (t <= cycles[k]["t"])
        w_cycle = abs(ext[sel][-1] - ext[sel][0]) if sel.any() else float("nan")
        ke_ratio.append(float(ke[sel].max() / w_cycle) if sel.any() and w_cycle > 0 else float("nan"))
        # where in the cycle the peak is (0: start of heating, ramp_fraction: end of heating, 0.5: start
        # of cooling) and how much of it the cycle started with (the state it inherited)
        ke_phase.append(float((t[sel][np.argmax(ke[sel])] - cycles[k - 1]["t"]) / st.period) if sel.any() else
                        float("nan"))
        ke_start.append(float(ke[sel][0] / ke[sel].max()) if sel.any() and ke[sel].max() > 0 else float("nan"))
    pour = json.loads((out / "pour.json").read_text()) if (out / "pour.json").exists() else {}
    return {
        "type": "thermal_cycling", "scene_hash": h, "container": s.container.material if s.container.alpha is None
        else "explicit", "alpha_container": st.alpha_c, "alpha_grains": s.grains.alpha,
        "cycles_completed": len(cycles) - 1,
        "void_ratio_initial": e[0] if e else None, "relative_density_initial": dr[0] if dr else None,
        "void_ratio_per_cycle": e[1:],
        "relative_density_per_cycle": dr[1:],
        "delta_Dr_per_cycle": [100.0 * (d - dr[0]) for d in dr[1:]],
        "piston_height_per_cycle": [c["piston_height"] for c in cycles[1:]],
        "solid_fraction_per_cycle": [c["solid_fraction"] for c in cycles[1:]],
        "measured_solid_fraction_per_cycle": [c["measured"]["solid_fraction"] for c in cycles[1:]],
        "measured_coordination_per_cycle": [c["measured"]["coordination"] for c in cycles[1:]],
        "measured_void_ratio_initial": cycles[0]["measured"]["void_ratio"] if cycles else None,
        "measured_void_ratio_per_cycle": [c["measured"]["void_ratio"] for c in cycles[1:]],
        "measured_relative_density_per_cycle": [c["measured"]["relative_density"] for c in cycles[1:]],
        "measured_delta_Dr_per_cycle": [100.0 * (c["measured"]["relative_density"] - cycles[0]["measured"]
                                                 ["relative_density"]) for c in cycles[1:]],
        "measured_void_ratio_spheres_per_cycle": [c["measured"]["void_ratio_spheres"] for c in cycles[1:]],
        "measured_volume": {k: cycles[0]["measured"][k] for k in ("radius", "z_lo", "z_hi")} | {
            "margin_d50": s.output.measure_margin, "shape": "64-gon prism inscribed in the cylinder"}
        if cycles else None,
        "faceting": {"solid_volume_mesh": cycles[0]["solid_volume_mesh"] if cycles else None,
                     "solid_volume_spheres": st.v_solid_sphere,
                     "mesh_over_sphere": cycles[0]["solid_volume_mesh"] / st.v_solid_sphere if cycles else None,
                     "void_ratio_uses": "the meshed (faceted) grains' volume; *_spheres keys use the true spheres'"},
        "void_ratio_spheres_per_cycle": [c["void_ratio_spheres"] for c in cycles[1:]],
        "seated": cycles[0] if cycles else None, "pour": pour,
        "kinetic_over_cycle_work": ke_ratio, "kinetic_peak_phase": ke_phase, "kinetic_start_over_peak": ke_start,
        "ramp_fraction": s.loading.ramp_fraction,
        "tapping": {"taps": s.pouring.taps, "amplitude": st.tap_amplitude, "frequency": st.tap_frequency,
                    "gamma": st.tap_gamma, "rest_fall_times": s.pouring.tap_rest_fall_times},
        "contact_added_mass_fraction": solver.contact_added_mass, "penalty_scale": s.scaling.penalty_scale,
        "energy_balance_residual": solver.energies.residual() / max(abs(solver.energies.external), 1e-300),
        "scaling": {"d50": s.grains.d50, "container_radius": st.Rc, "gravity": st.g, "fall_time": st.t_fall,
                    "cycle_period": st.period, "time_compression": st.time_compression,
                    "stress_factor": st.stress_factor, "piston_pressure_scaled": st.p_piston,
                    "piston_load": st.load, "piston_mass": st.piston_mass, "damping": st.damping},
        "steps": solver.step_count, "dt": solver.dt, "n_cells": solver.model.n_global_cells(),
        "ranks": solver.comm.size, "wall_s": wall_s, "wall_s_per_stage": wall,
        "solver": solver.report(),
    }


def _write_history(path: Path, cols: dict) -> None:
    keys = list(cols)
    n = len(cols[keys[0]]) if keys else 0
    with open(path, "w") as fh:
        fh.write(",".join(keys) + "\n")
        for i in range(n):
            fh.write(",".join(f"{cols[k][i]:.10g}" for k in keys) + "\n")


def plot(summary: dict, cols: dict, path: Path) -> None:
    """Void ratio and Delta D_r per cycle; piston height and temperature against time."""
    from fem_grains.plotting import pyplot

    plt = pyplot()

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    n = np.arange(0, summary["cycles_completed"] + 1)
    e = [summary["void_ratio_initial"]] + summary["void_ratio_per_cycle"]
    ax[0].plot(n, e, "o-")
    ax[0].set_xlabel("cycle")
    ax[0].set_ylabel("void ratio e")
    ax[0].set_title(f"{summary['container']} (alpha_c = {summary['alpha_container']:.3g} 1/K)")
    ax[1].plot(n, [0.0] + summary["delta_Dr_per_cycle"], "s-", color="C1")
    ax[1].set_xlabel("cycle")
    ax[1].set_ylabel("Delta D_r (%)")
    ax[1].set_title("densification (Table A-2 trend: PMMA > aluminium)")
    t = np.asarray(cols["t"])
    d50 = summary["scaling"]["d50"]
    ax[2].plot(t * 1e3, -np.asarray(cols["piston_position"]) / d50, color="C2")
    ax[2].set_xlabel("t (ms, compressed)")
    ax[2].set_ylabel("piston height / d50", color="C2")
    ax2 = ax[2].twinx()
    ax2.plot(t * 1e3, cols["thermal_dT"], color="C3", lw=0.8)
    ax2.set_ylabel("dT (K)", color="C3")
    seat = summary["seated"]
    if seat:
        lo = seat["piston_height"] / d50
        ax[2].set_ylim(lo * 0.995, lo * 1.003)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
