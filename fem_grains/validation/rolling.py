"""Validation case ``rolling``: rolling with creep at constant normal force (ch. 4.2.5, Fig. 4-6).

Johnson's creep law (Eq. 4-5, thesis): a circular contact between two *identical* elastic
bodies rolling with a creep ratio xi transmits the tangential force Q given by

    xi = 3 mu F_N (4 - 3 nu) / (16 G a^2) {1 - (1 - Q / mu F_N)^(1/3)}      (Eq. 4-5)

(full slip, Q = mu F_N, from eps0 = 3 mu F_N (4 - 3 nu) / (16 G a^2) on). Creep follows
Johnson's convention: xi = (V_1 - V_2) / V, the difference of the peripheral speeds of the two
surfaces relative to the contact over the rolling speed V, rolling radius R; zero creep means
the two surfaces' material velocities are equal at the contact (docs/contact_cases.md has a
sketch).

Two counter-bodies (``flat``):

* ``"deformable"`` (default): the thesis's set-up, "two spheres in contact" at F_N = 70 N: two
  identical spheres of one material (Dundurs beta = 0: the Hertz pressure does not strain the
  two surfaces differently, the assumption of Eq. 4-5). Sphere 1 is held by a rigid core (App. B,
  Fig. B-3) in the solver's frame, sphere 2 by a rigid core in its own rigid frame, which orbits
  sphere 1 (the contact travels over sphere 1 by R phi) and turns by psi with
  d psi = (2 - xi) d phi (:class:`~fem_grains.solver.boundaries.rolling.RollingPairContact`;
  rolling spins the spheres by finite angles, which the small-strain solver can only follow in
  each body's own frame). The mutual approach follows a ramp, then a servo that holds F_N. Both
  half spheres (z >= 0, z = 0 the mirror plane containing the centres and the rolling
  direction) are refined along their contact tracks. Hertz for the pair: R* = R/2,
  E* = E / (2 (1 - nu^2)).
* ``"rigid"``: an elastic sphere, held, and a rigid frictional platen rolled over it
  (:class:`~fem_grains.solver.boundaries.rolling.RollingPlane`, the earlier model), the platen's
  material turning about the point at the rolling radius R from the centre (Johnson's zero
  creep). One elastic body: eps0 with 2 G. Its Dundurs beta = (1 - 2 nu) / (2 (1 - nu)) (0.36 at
  nu = 0.22) couples pressure and traction: the pressure strains the sphere's surface radially
  inward by a mean of about (1 - 2 nu) p0 / (6 G) over the contact, and the contact travels over
  a curved surface (about -delta_n / (8 R)); the case compares Johnson at the shifted creep
  xi - (1 - 2 nu) p0 / (6 G) - delta_n / (8 R) (``creep_shift``), as an explanation, not a
  target: the coupling varies across the contact by more than eps0, so no constant shift is
  exact.

Steady state. The creeps are rolled one after the other on one model (no new approach per
creep): each roll moves the contact ``roll_contacts`` a over sphere 1 (forward, then back over
the same track, and so on; a smoothstep in time), at its own creep. Johnson's steady state holds
once the contact has rolled over a few diameters; Q is compared over the window where the contact
has rolled ``steady_contacts`` a or more since the roll began, its mean against Eq. 4-5 at the
creep of the roll and the *measured* contact radius a (from the second moment of the contact
force, Hertz: <r^2> = 2 a^2 / 5, mean over the windows). The drift (``scalars.steady[i].drift``)
is the change of Q over the window's last a (a straight-line fit), in per cent of mu F_N: a
steady roll has a drift near 0.

The rolling moment is measured from its definition, the moment of the contact forces on sphere
1 about its centre (along the rolling axis), and checked against Q times the lever arm
R - delta / 2 (R - delta_n for the rigid flat), the distance from the centre to the contact plane
(the off-centre pressure adds a small moment).

Errors: ``max_rel_error`` = RMS over the rolls of (Q - Q_Johnson) / (mu F_N).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.contact_common import ContactSphereParams, validate_core, validate_friction
from fem_grains.validation.framework import (Case, energy_residual, make_record, override, param, params_record, pyplot,
                                             validate_fields)


@dataclass
class RollingParams(ContactSphereParams):
    """Inputs (SI units): those of :class:`ContactSphereParams` (Table 4-1 material; F_N 70 N, ch. 4.2.5) and

    Attributes
    ----------
    flat
        Counter-body: ``"deformable"`` (an identical sphere, the thesis's set-up; default) or
        ``"rigid"`` (a rigid platen on one elastic sphere).
    r_core
        Radius of the rigid cores (m); default R / 2 (with R / 4 the sphere rocks on its core with
        a period of about 10 transit times, which the roll excites).
    creep_ratios
        Creeps of the rolls in units of the full-slip creep eps0 = 3 mu F_N (4 - 3 nu) / (16 G a^2)
        (Eq. 4-5; 2 G for the rigid flat; a of Hertz), one roll each.
    roll_contacts
        Rolling distance of each roll, in a (the contact's travel over sphere 1).
    steady_contacts
        Start of the compared window, in a rolled since the roll began.
    roll_periods
        Duration of each roll in wave transit times 2R/c_d.
    records_per_roll
        Records of each roll.
    """

    Fn: float = override(ContactSphereParams, "Fn", 70.0)
    # cost: two spheres with refined tracks and four rolls of 6 a; the default mesh is MR 0.2 with
    # h = a/4 along the tracks (contact_size): RMS 3.6 % against 5.3 % at h = a/3 (the FE's Q
    # below Johnson's in partial slip shrinks with h; docs/contact_cases.md)
    mr: float = override(ContactSphereParams, "mr", 0.2)
    flat: str = param("deformable", "counter-body: an identical sphere (two identical bodies, the thesis's set-up "
                      "of Eq. 4-5) or a rigid platen", choices=("deformable", "rigid"))
    r_core: float | None = param(None, "rigid core radius (m); default R/2", unit="length")
    creep_ratios: tuple[float, ...] = param((0.1, 0.4, 0.7, 1.2),
                                            "creeps / full-slip creep 3 mu F_N (4 - 3 nu) / (16 G a^2) (Eq. 4-5; "
                                            "2G for the rigid flat), one roll each", check="positive")
    roll_contacts: float = param(6.0, "rolling distance of each roll / a", check="positive")
    steady_contacts: float = param(4.0, "start of the compared window / a", check="positive")
    # 6 a in 24 transit times (peak rolling speed 0.027 of the shear wave speed): as the contact
    # crosses the facets of the mesh it shakes the spheres, with a kinetic energy that grows as
    # speed^2 h^4: measured KE/IE 4.1 % at 12 transit times and h = a/3, 18.7 % at h = a/2
    roll_periods: float = param(24.0, "duration of each roll / (2R/c_d)", check="positive")
    approach_periods: float = override(ContactSphereParams, "approach_periods", 8.0)
    hold_periods: float = override(ContactSphereParams, "hold_periods", 8.0)
    records_per_roll: int = 60

    def validate(self) -> None:
        validate_fields(self, "rolling")
        validate_friction(self.mu, "no traction")
        validate_core(self.r_core, self.R)
        xi = np.asarray(self.creep_ratios, dtype=float)
        if xi.ndim != 1 or xi.size == 0 or not np.all(np.isfinite(xi)) or np.any(xi <= 0):
            raise InputError(f"creep_ratios must be a non-empty list of numbers > 0, got {self.creep_ratios}")
        if not (0 < self.steady_contacts < self.roll_contacts - 0.5):
            raise InputError(f"need 0 < steady_contacts < roll_contacts - 0.5 (the window must hold the drift's last "
                             f"a / 2 at least), got {self.steady_contacts}, {self.roll_contacts}")
        if self.records_per_roll < 10:
            raise InputError(f"records_per_roll must be >= 10, got {self.records_per_roll}")
        a = self.hertz()[0]
        if self.roll_contacts * a / self.R > 1.0:
            raise InputError(f"roll_contacts = {self.roll_contacts} rolls the contact over more than 1 rad")

    @property
    def pair(self) -> bool:
        return self.flat == "deformable"

    def hertz(self) -> tuple[float, float]:
        """(contact radius a, mutual approach delta_n) of Hertz at Fn (Eq. 4-2): two identical
        spheres (R* = R/2, E* = E / (2 (1 - nu^2))) or a sphere on a rigid flat."""
        from fem_grains import theory

        if self.flat == "deformable":
            a = float(theory.hertz_contact_radius(self.Fn, self.R, self.E, self.nu, self.E, self.nu, R2=self.R))
            return a, 2.0 * a * a / self.R
        a = float(theory.hertz_contact_radius(self.Fn, self.R, self.E, self.nu))
        return a, a * a / self.R

    @property
    def contact_size(self) -> float:
        """Element size along the contact tracks: ``h_contact``, default a / 4."""
        return self.h_contact if self.h_contact is not None else self.hertz()[0] / 4.0

    @property
    def core(self) -> float:
        return self.r_core if self.r_core is not None else 0.5 * self.R

    @property
    def shear_modulus(self) -> float:
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def creep_modulus(self) -> float:
        """The G of Eq. 4-5: G for two identical bodies, 2 G for one elastic body on a rigid flat
        (only the sphere's surface strains: half the creep at the same traction)."""
        return self.shear_modulus if self.pair else 2.0 * self.shear_modulus

    def creep_scale(self, a: float | None = None) -> float:
        """Full-slip creep eps0 = 3 mu F_N (4 - 3 nu) / (16 G a^2) (Eq. 4-5, :attr:`creep_modulus`),
        at the Hertz radius unless ``a`` is given."""
        a = self.hertz()[0] if a is None else a
        return 3.0 * self.mu * self.Fn * (4.0 - 3.0 * self.nu) / (16.0 * self.creep_modulus * a * a)  # Eq. 4-5

    def creep_shift(self, a: float, dn: float) -> float:
        """Rigid flat: the creep offset (1 - 2 nu) p0 / (6 G) + delta_n / (8 R) of the coupling and
        the curvature (p0 = 3 F_N / (2 pi a^2)); 0 for the identical pair (beta = 0)."""
        if self.pair:
            return 0.0
        p0 = 3.0 * self.Fn / (2.0 * math.pi * a * a)
        return (1.0 - 2.0 * self.nu) * p0 / (6.0 * self.shear_modulus) + dn / (8.0 * self.R)


def johnson_pair_force(creep, Fn: float, a: float, mu: float, G: float, nu: float) -> np.ndarray:
    """Eq. 4-5 inverted, Q (N) along the direction of the creep xi = (V_1 - V_2) / V on body 1.

    ``Q = mu F_N sign(xi) [1 - (1 - |xi| / eps0)^3]`` below full slip (|xi| < eps0 =
    3 mu F_N (4 - 3 nu) / (16 G a^2)), ``mu F_N sign(xi)`` beyond; G of two identical bodies (2 G
    for one on a rigid flat). :func:`fem_grains.theory.johnson_creep_force` with the sign of the
    traction on body 1 (Johnson's Q is the traction on the body whose creep is counted, -xi).
    """
    from fem_grains import theory

    return -np.asarray(theory.johnson_creep_force(creep, Fn, a, mu, G, nu, "x"), dtype=float)


def track_points(R: float, a: float, phi_end: float, center=(0.0, 0.0, 0.0), mirror: bool = False):
    """Points along the contact track on a sphere's equator, angle -2a/R to phi_end + 2a/R from
    +x about z (``mirror``: the x-mirror image, the track of the rolling sphere of a pair)."""
    phi = np.arange(-2.0 * a / R, phi_end + 2.0 * a / R + 1e-12, 0.5 * a / R)
    sx = -1.0 if mirror else 1.0
    return tuple((center[0] + sx * R * math.cos(f), center[1] + R * math.sin(f), 0.0) for f in phi)


def track_sphere_arrays(R: float, mr: float, h_contact: float, a: float, phi_end: float):
    """Half sphere z >= 0 refined along the equator arc from angle -2a/R to phi_end + 2a/R."""
    from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres

    refine = Refinement(track_points(R, a, phi_end), h_contact, 1.5 * a)
    x, cells, _ = mesh_spheres([SphereSpec(R, mr, part="half", refine=refine)])
    return x, cells, np.ones(len(cells), np.int32)


def sphere_pair_track_arrays(R: float, mr: float, h_contact: float, a: float, phi_end: float):
    """Two half spheres z >= 0 touching at (R, 0, 0): body 1 centred at the origin, body 2 (its
    mirror image about x = R) at (2R, 0, 0); each refined along its contact track (body 2's
    track runs to +y too: the contact moves over it by phi - psi ~ -phi in its frame)."""
    from fem_grains.meshing.primitives import orient_positive

    x, cells, _ = track_sphere_arrays(R, mr, h_contact, a, phi_end)
    y = np.array(x, dtype=np.float64, copy=True)
    y[:, 0] = 2.0 * R - y[:, 0]
    c2 = orient_positive(y, cells)
    x_all = np.concatenate([x, y])
    cells_all = np.concatenate([cells, c2 + len(x)])
    body = np.concatenate([np.full(len(cells), 1, np.int32), np.full(len(c2), 2, np.int32)])
    return x_all, cells_all, body


def free_rolling_creep(creep: np.ndarray, traction: np.ndarray) -> float | None:
    """Creep at which the steady traction changes sign (linear interpolation), or None.

    Johnson's theory has Q = 0 at zero creep; a model with normal-tangential coupling or
    curvature effects rolls freely at a non-zero creep, and this is that offset.

    Parameters
    ----------
    creep, traction
        Creep ratios (-) and steady tractions (N) of the runs, same length.
    """
    c, q = np.asarray(creep, dtype=float), np.asarray(traction, dtype=float)
    order = np.argsort(c)
    c, q = c[order], q[order]
    k = np.nonzero(np.sign(q[:-1]) * np.sign(q[1:]) < 0)[0]
    if k.size == 0:
        return None
    i = int(k[0])
    return float(c[i] - q[i] * (c[i + 1] - c[i]) / (q[i + 1] - q[i]))


def steady_window(s: np.ndarray, q: np.ndarray, a: float, start: float) -> tuple[np.ndarray, float]:
    """Mask of the window s >= start * a and the drift there: the change of q over the window's
    last a from a straight-line fit (same units as q; 0 with fewer than 3 points).

    Parameters
    ----------
    s
        Distance rolled since the roll began (m), increasing.
    q
        The series (e.g. Q in N).
    a
        Contact radius (m).
    start
        Window start in a.
    """
    s, q = np.asarray(s, float), np.asarray(q, float)
    win = s >= start * a
    last = win & (s >= s[win].max() - a) if np.any(win) else win
    if np.count_nonzero(last) < 3:
        return win, 0.0
    slope = np.polyfit(s[last], q[last], 1)[0]
    return win, float(slope * a)


class _Schedule:
    """The rolls one after the other: roll k over [t1 + k T_r, t1 + (k + 1) T_r], the contact
    travelling phi_end forward (k even) or back (k odd) by a smoothstep, at creep xi_k."""

    def __init__(self, t1: float, t_roll: float, phi_end: float, creeps):
        self.t1, self.t_roll, self.phi_end = t1, t_roll, phi_end
        self.creeps = [float(c) for c in creeps]

    def index(self, t: float) -> int:
        return int(min(max((t - self.t1) // self.t_roll, 0), len(self.creeps) - 1))

    def roll(self, t: float) -> float:
        from fem_grains.validation.contact_common import smooth

        if t <= self.t1:
            return 0.0
        k = self.index(t)
        f = smooth(t, self.t1 + k * self.t_roll, self.t1 + (k + 1) * self.t_roll)
        return self.phi_end * (f if k % 2 == 0 else 1.0 - f)

    def creep(self, t: float) -> float:
        return self.creeps[self.index(t)] if t > self.t1 else 0.0

    def creep_displacement(self, t: float, R: float) -> float:
        """Rigid flat: the platen's creep displacement along its fixed rolling direction,
        sum of xi_k R d theta over the rolls so far (m)."""
        if t <= self.t1:
            return 0.0
        k = self.index(t)
        done = sum(c * R * self.phi_end * (1.0 if j % 2 == 0 else -1.0) for j, c in enumerate(self.creeps[:k]))
        start = 0.0 if k % 2 == 0 else self.phi_end
        return done + self.creeps[k] * R * (self.roll(t) - start)

    @property
    def t_end(self) -> float:
        return self.t1 + len(self.creeps) * self.t_roll


def _run_pair(p: RollingParams, mbm, sched: _Schedule, a: float, dn: float, progress: bool, out_dir):
    """Two identical spheres (module docstring); the history and the solver."""
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidCore, RollingPairContact, Symmetry
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver.time import ExplicitSolver, Settings

    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    model = build_model(mbm, {1: mat, 2: LinearElastic(p.E, p.nu, p.rho, name="sphere 2")})
    T = 2.0 * p.R / mat.wave_speed
    # both passes of the node-to-surface contact act in parallel: half the platen's penalty each
    contact = RollingPairContact(
        "pair", held=1, rolling=2, center_held=(0.0, 0.0, 0.0), center_rolling=(2.0 * p.R, 0.0, 0.0),
        radius=p.R, axis=(0.0, 0.0, 1.0), roll=sched.roll, creep_ratio=sched.creep, approach=dn,
        t_approach=p.approach_periods * T, normal_force=p.Fn, k_servo=1.5 * p.Fn / dn, tau=2.0 * T, mu=p.mu,
        penalty_scale=0.5 * p.penalty_scale, tangential_scale=p.tangential_scale, force_factor=2.0)
    cores = [RigidCore("core1", (0.0, 0.0, 0.0), r_core=p.core, body=1),
             RigidCore("core2", (2.0 * p.R, 0.0, 0.0), r_core=p.core, body=2)]
    solver = ExplicitSolver(model, [contact, *cores], [Symmetry(2)], Settings(), travel=2 * dn)
    solver.prepare()
    hist = solver.run(sched.t_end, n_records=p.records_per_roll * len(sched.creeps) + 20, out_dir=out_dir,
                      progress=progress, label="rolling (sphere pair)")
    return {"phi": hist.array("pair_roll"), "Q_t": hist.array("pair_tforce"), "moment": hist.array("pair_moment"),
            "fn": hist.array("pair_force"), "dn": hist.array("pair_approach"), "a": hist.array("pair_radius"),
            "lever": p.R - 0.5 * hist.array("pair_approach")}, hist, solver


def _run_rigid(p: RollingParams, mbm, sched: _Schedule, a: float, dn: float, progress: bool, out_dir):
    """One sphere under a rolling rigid platen (module docstring); the history and the solver."""
    from fem_grains.solver import build_model
    from fem_grains.solver.boundaries import RigidCore, RollingPlane, Symmetry, force_moment_radius
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver.time import ExplicitSolver, Settings

    mat = LinearElastic(p.E, p.nu, p.rho, name="sphere")
    model = build_model(mbm, {1: mat})
    T = 2.0 * p.R / mat.wave_speed
    phi_end = sched.phi_end
    top = RollingPlane("top", (p.R, 0.0, 0.0), (-1.0, 0.0, 0.0), approach=dn, t_approach=p.approach_periods * T,
                       normal_force=p.Fn, k_servo=1.5 * p.Fn / dn, tau=2.0 * T, center=(0.0, 0.0, 0.0),
                       axis=(0.0, 0.0, 1.0), roll=sched.roll, creep=lambda t: sched.creep_displacement(t, p.R),
                       penalty_scale=p.penalty_scale,
                       reach=p.R * (1.0 - math.cos(phi_end + 3.0 * a / p.R)) + 3.0 * dn,
                       mu=p.mu, tangential_scale=p.tangential_scale, rolling_radius=p.R)
    core = RigidCore("core", (0.0, 0.0, 0.0), r_core=p.core)
    solver = ExplicitSolver(model, [top, core], [Symmetry(2)], Settings(), travel=2 * dn)
    solver.prepare()
    comm = model.comm
    radius = []

    def on_record(sol, rec):
        # contact radius from the moments of the platen's nodal normal forces (k |gap|)
        pen = top.gap < 0
        fn = top.k[pen] * -top.gap[pen]
        x = (sol.u.array.reshape(-1, 3) + model.x0.reshape(-1, 3))[top.nodes[pen]]
        s = x @ top.tdir
        sums = comm.allreduce(np.array([fn.sum(), (fn * s).sum(), (fn * s * s).sum(), (fn * x[:, 2] ** 2).sum()]))
        radius.append(force_moment_radius(*sums))

    hist = solver.run(sched.t_end, n_records=p.records_per_roll * len(sched.creeps) + 20, on_record=on_record,
                      out_dir=out_dir, progress=progress, label="rolling (rigid flat)")
    return {"phi": hist.array("top_roll"), "Q_t": -hist.array("top_tforce"), "moment": -hist.array("top_moment"),
            "fn": hist.array("top_force"), "dn": hist.array("top_disp"), "a": np.asarray(radius),
            "lever": p.R - hist.array("top_disp")}, hist, solver


def run_rolling(p: RollingParams, comm: MPI.Comm = MPI.COMM_WORLD, out_dir=None, progress: bool = True) -> dict:
    """Run the case (all creeps on one model, module docstring) and return the validation record."""
    from fem_grains.analysis.energy import max_kinetic_to_internal
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.validation.contact_common import build_mesh

    p.validate()
    t0 = time.perf_counter()
    a_h, dn = p.hertz()
    eps0_h = p.creep_scale()
    phi_end = p.roll_contacts * a_h / p.R
    T = 2.0 * p.R / LinearElastic(p.E, p.nu, p.rho).wave_speed
    t1 = (p.approach_periods + p.hold_periods) * T
    creeps = [float(x) * eps0_h for x in p.creep_ratios]
    sched = _Schedule(t1, p.roll_periods * T, phi_end, creeps)
    if p.pair:
        mbm = build_mesh(comm, lambda: sphere_pair_track_arrays(p.R, p.mr, p.contact_size, a_h, phi_end))
        r, hist, solver = _run_pair(p, mbm, sched, a_h, dn, progress, out_dir)
    else:
        mbm = build_mesh(comm, lambda: track_sphere_arrays(p.R, p.mr, p.contact_size, a_h, phi_end))
        r, hist, solver = _run_rigid(p, mbm, sched, a_h, dn, progress, out_dir)
    t = hist.array("t")
    mfn = p.mu * p.Fn
    # per roll: distance rolled, traction along the rolling direction, the steady window
    rolls, windows = [], []
    for k, xi in enumerate(creeps):
        t_a, t_b = t1 + k * sched.t_roll, t1 + (k + 1) * sched.t_roll
        sel = (t > t_a + 1e-12 * T) & (t <= t_b + 1e-12 * T)
        direction = 1.0 if k % 2 == 0 else -1.0
        s = p.R * np.abs(r["phi"][sel] - (0.0 if k % 2 == 0 else phi_end))
        q = direction * r["Q_t"][sel]
        m = direction * r["moment"][sel]
        win, drift = steady_window(s, q, a_h, p.steady_contacts)
        rolls.append({"sel": sel, "s": s, "q": q, "m": m, "win": win, "drift": drift, "xi": xi})
        windows.append(np.flatnonzero(sel)[win])
    win_all = np.concatenate(windows)
    a = float(np.mean(r["a"][win_all]))  # measured contact radius
    G = p.shear_modulus
    shift = p.creep_shift(a, dn)
    eps0 = p.creep_scale(a)
    steady, q_j, rel, m_fe, m_def, m_j = [], [], [], [], [], []
    for k, ro in enumerate(rolls):
        qj = float(johnson_pair_force(ro["xi"] - shift, p.Fn, a, p.mu, p.creep_modulus, p.nu))
        q_mean = float(np.mean(ro["q"][ro["win"]]))
        lever = float(np.mean(r["lever"][windows[k]]))
        steady.append({"creep": ro["xi"], "tangential_force": q_mean, "drift": 100.0 * ro["drift"] / mfn})
        q_j.append(qj)
        rel.append((q_mean - qj) / mfn)
        m_fe.append(float(np.mean(ro["m"][ro["win"]])))
        m_def.append(q_mean * lever)
        m_j.append(qj * lever)
    rel_a = np.asarray(rel)
    rms = float(np.sqrt(np.mean(rel_a**2)))
    fn_roll = r["fn"][t > t1]
    mask_loaded = t >= p.approach_periods * T
    en = solver.energies
    series = {"roll_distance": np.concatenate([ro["s"] for ro in rolls]).tolist(),
              "tangential_force": np.concatenate([ro["q"] for ro in rolls]).tolist(),
              "rolling_moment": np.concatenate([ro["m"] for ro in rolls]).tolist(),
              "creep": np.concatenate([np.full(len(ro["s"]), ro["xi"]) for ro in rolls]).tolist(),
              "normal_force": np.concatenate([r["fn"][ro["sel"]] for ro in rolls]).tolist(),
              "contact_radius": np.concatenate([r["a"][ro["sel"]] for ro in rolls]).tolist()}
    m_scale = mfn * p.R
    compared = ("steady tangential force Q (mean where the contact rolled >= steady_contacts a in the roll) of "
                "each creep vs Eq. 4-5 inverted at the measured a, " +
                ("two identical spheres (G)" if p.pair else
                 "one elastic sphere on a rigid flat (2G) at the creep less creep_shift"))
    return make_record(
        "rolling",
        params_record(p, creep_ratios=list(p.creep_ratios), h_contact=p.contact_size, r_core=p.core,
                      contact_radius=a, contact_radius_hertz=a_h, delta_n=dn, G=G, creep_modulus=p.creep_modulus,
                      creep_full_slip=eps0, creep_full_slip_hertz=eps0_h, creep_shift=shift, phi_end=phi_end,
                      compared=compared),
        rms, time.perf_counter() - t0, series=series,
        scalars={
            "steady": steady,
            "steady_tangential_force_johnson": q_j,
            "steady_rel_error": rel,
            "max_abs_drift": float(max(abs(st["drift"]) for st in steady)),
            "rolling_moment": m_fe,
            "rolling_moment_definition": m_def,
            "rolling_moment_johnson": m_j,
            "rms_moment_vs_definition": float(np.sqrt(np.mean(((np.asarray(m_fe) - m_def) / m_scale) ** 2))),
            "rms_moment_vs_johnson": float(np.sqrt(np.mean(((np.asarray(m_fe) - m_j) / m_scale) ** 2))),
            "free_rolling_creep": free_rolling_creep(np.asarray(creeps), [st["tangential_force"] for st in steady]),
            "contact_radius": a,
            "contact_radius_rel_to_hertz": a / a_h - 1.0,
            "normal_force_rel_dev_max": float(np.max(np.abs(fn_roll / p.Fn - 1.0))),
            "frictional_dissipation": en.friction,
            "max_kinetic_to_internal": max_kinetic_to_internal(hist, mask_loaded),
            "energy_balance_residual": energy_residual(en),
        },
        solver=solver.report(),
    )


def plot(record: dict, path) -> Path:
    """Q against the distance rolled for each creep (steady windows marked) and the steady Q
    against the creep with Johnson's curve (Eq. 4-5)."""
    plt = pyplot()

    from fem_grains.plotting import save_figure

    s, sc, pr = record["series"], record["scalars"], record["params"]
    muf = pr["mu"] * pr["Fn"]
    a = pr["contact_radius"]
    dist = np.asarray(s["roll_distance"]) / pr["contact_radius_hertz"]  # the window's unit
    q = np.asarray(s["tangential_force"]) / muf
    xi = np.asarray(s["creep"])
    eps0 = pr["creep_full_slip"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    for k, st in enumerate(sc["steady"]):
        m = np.isclose(xi, st["creep"])
        c = f"C{k % 10}"
        nominal = st["creep"] / pr["creep_full_slip_hertz"]
        ax.plot(dist[m], q[m], "-", color=c, lw=1, label=f"xi = {nominal:.2f} eps0_Hertz, drift {st['drift']:+.2f} %")
        ax.axhline(sc["steady_tangential_force_johnson"][k] / muf, color=c, ls=":", lw=0.8)
    ax.axvline(pr["steady_contacts"], color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("distance rolled in the roll / a (Hertz)")
    ax.set_ylabel("Q / (mu F_N)")
    ax.set_title(f"{pr['flat']} counter-body, F_N = {pr['Fn']} N, mu = {pr['mu']}, nu = {pr['nu']}, MR = {pr['mr']}: "
                 "dotted: Johnson", fontsize=8)
    ax.legend(fontsize=7)
    e = np.linspace(0.0, 1.3 * eps0, 300)
    shift = pr.get("creep_shift", 0.0)
    qj = johnson_pair_force(e - shift, pr["Fn"], a, pr["mu"], pr["creep_modulus"], pr["nu"]) / muf
    label = "Johnson, Eq. 4-5 (identical bodies)" if pr["flat"] == "deformable" else \
        "Johnson, Eq. 4-5 with 2G at xi - creep_shift"
    bx.plot(e / eps0, qj, "k-", label=label)
    if shift:
        bx.plot(e / eps0, johnson_pair_force(e, pr["Fn"], a, pr["mu"], pr["creep_modulus"], pr["nu"]) / muf, "k--",
                lw=0.8, label="Johnson, Eq. 4-5 with 2G, unshifted")
    xs = np.array([st["creep"] for st in sc["steady"]]) / eps0
    bx.plot(xs, [st["tangential_force"] / muf for st in sc["steady"]], "ro", label="uFE steady (window mean)")
    bx.set_xlabel("creep xi / eps0 (full-slip creep at the measured a)")
    bx.set_ylabel("Q / (mu F_N)")
    bx.set_title(f"RMS (Q - Q_J)/(mu F_N) = {100 * record['max_rel_error']:.2f} %, a = {1e6 * a:.1f} um", fontsize=9)
    bx.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=130)


def summary_line(record: dict) -> str:
    sc = record["scalars"]
    q = ", ".join(f"{100 * e:+.1f}" for e in sc["steady_rel_error"])
    d = ", ".join(f"{st['drift']:+.2f}" for st in sc["steady"])
    return (f"rolling ({record['params']['flat']}): RMS (Q - Q_Johnson)/(mu F_N) {100 * record['max_rel_error']:.2f} % "
            f"[{q}], drift [{d}] % of mu F_N, a = {1e6 * sc['contact_radius']:.1f} um "
            f"({100 * sc['contact_radius_rel_to_hertz']:+.1f} % vs Hertz), F_N dev "
            f"{100 * sc['normal_force_rel_dev_max']:.2f} %, KE/IE {100 * sc['max_kinetic_to_internal']:.2f} %, "
            f"energy residual {sc['energy_balance_residual']:.1e}, wall {record['wall_s']:.1f} s")


CASE = Case(
    "rolling", RollingParams, run_rolling,
    options=("E", "nu", "R", "mu", "Fn", "mr", "h_contact", "flat", "r_core", "creep_ratios", "roll_contacts",
             "steady_contacts", "roll_periods", "penalty_scale", "tangential_scale"),
    plot=plot, summary=summary_line, help="rolling with creep at constant F_N vs Johnson, Eq. 4-5 (Fig. 4-6)",
    description=__doc__)
