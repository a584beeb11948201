"""A servo platen rolling on a held sphere with imposed creep (ch. 4.2.5), as a solver Interaction.

The plane turns about the sphere's centre (exact rotation), its material turns about the current
contact point (pure rolling) and creeps along the rolling direction; its distance to the centre
follows the :class:`~fem_grains.solver.boundaries.servo.ServoPlane` approach and servo law
(:class:`~fem_grains.solver.boundaries.servo.ServoControl`). The contact is the fused plane pass
of :meth:`~fem_grains.solver.boundaries.platens.RigidPlane.contact`, with the plane's material
motion given as a translation and a rotation increment. SI units.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.boundaries.platens import smoothstep
from fem_grains.solver.boundaries.rigid_core import rotation_matrix
from fem_grains.solver.boundaries.servo import ServoControl, ServoPlane
from fem_grains.solver.contact.body_contact import BodyContact, _gather_surface, _scatter_surface
from fem_grains.solver.interaction import Interaction, SolverView

__all__ = ["RollingPairContact", "RollingPlane", "force_moment_radius"]


def force_moment_radius(s0: float, s1: float, s2: float, szz: float) -> float:
    """Radius a of a circular contact from the moments of its compressive nodal forces f_i (m).

    Hertz's pressure p0 sqrt(1 - r^2 / a^2) has <r^2> = 2 a^2 / 5 about its centre, so
    a = sqrt(5/2 (var_s + <z^2>)) with ``s0 = sum f_i``, ``s1 = sum f_i s_i``,
    ``s2 = sum f_i s_i^2`` (s along the rolling direction, about any origin: the centroid is
    taken out) and ``szz = sum f_i z_i^2`` (z across it, from a mirror plane through the centre
    of a half model). 0 without force.
    """
    if not s0 > 0:
        return 0.0
    var = s2 / s0 - (s1 / s0) ** 2 + szz / s0
    return float(np.sqrt(max(2.5 * var, 0.0)))


class RollingPlane(ServoPlane):
    """A servo platen rolling around a fixed centre, with imposed creep (ch. 4.2.5).

    In the frame of a sphere whose centre and orientation are held (the rigid core), a flat
    rolling on it is a plane that rotates by ``roll(t)`` about ``axis`` through ``center`` (its
    normal turns, the contact point travels over the sphere by ``R roll``), whose material points
    turn about the current contact point (no slip there: pure rolling) and, in addition, move by
    ``creep(t)`` along the rolling direction (the creep displacement; creep ratio
    ``d creep / (R d roll)``). The plane's distance to the centre follows the ServoPlane's
    approach then its constant-force servo, along the current normal. The rotation of the plane
    is exact (finite angles), the body stays at small strain.

    Parameters
    ----------
    name, point, normal, approach, t_approach, normal_force, k_servo, tau, bodies, penalty_scale,
    reach, mu, tangential_scale
        As for :class:`ServoPlane` (``point``, ``normal``: the plane at zero roll).
    center
        Centre of the rolling rotation (the sphere's centre), m.
    axis
        Rolling axis (perpendicular to ``normal``); normalised here.
    roll
        Roll angle (rad) as a function of time.
    creep
        Extra displacement (m) of the plane's material along the rolling direction, a function
        of time; default none (pure rolling).
    rolling_radius
        Distance from ``center`` of the point about which the plane's material turns (m): the
        rolling radius R of Johnson's convention, where zero creep means the contact travels over
        the plane's material as fast as over the sphere's (R theta'). Default: the current contact
        point on the plane, at R - delta_n (the earlier convention, whose zero creep is Johnson's
        creep delta_n / R).

    Notes
    -----
    With ``rolling_radius`` the material turns about the point at that distance from the
    centre (on the current normal through it) instead of the contact point.

    History columns: ``<name>_force`` (compressive force, full model), ``<name>_disp`` (servo
    advance), ``<name>_min_gap``, ``<name>_roll`` (rad), ``<name>_creep`` (m),
    ``<name>_tforce`` (force on the platen along the rolling direction, full model),
    ``<name>_moment`` (moment on the platen about ``center`` along ``axis``, full model) and
    ``<name>_moment_contact`` (the same about the current contact point).
    """

    state_fields = ServoPlane.state_fields + ("normal", "tdir", "_roll_last", "_creep_last", "_dn_last")

    def __init__(self, name, point, normal, approach: float, t_approach: float,
                 normal_force: float | Callable[[float], float], k_servo: float, tau: float,
                 center: npt.ArrayLike, axis: npt.ArrayLike, roll: Callable[[float], float],
                 creep: Callable[[float], float] | None = None, bodies=None, penalty_scale: float = 1.0,
                 reach: float | None = None, mu: float = 0.0, tangential_scale: float = 1.0,
                 rolling_radius: float | None = None):
        super().__init__(name, point, normal, approach, t_approach, normal_force, k_servo, tau, None, bodies,
                         penalty_scale, reach, mu, tangential_scale, None)
        if rolling_radius is not None and not (np.isfinite(rolling_radius) and rolling_radius > 0):
            raise InputError(f"rolling platen {name!r}: rolling_radius must be > 0, got {rolling_radius}")
        self.rolling_radius = None if rolling_radius is None else float(rolling_radius)
        c = np.asarray(center, dtype=np.float64).reshape(-1)
        e = np.asarray(axis, dtype=np.float64).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InputError(f"rolling platen {name!r}: center must be a finite 3-vector, got {center}")
        if e.shape != (3,) or not np.all(np.isfinite(e)) or np.linalg.norm(e) == 0:
            raise InputError(f"rolling platen {name!r}: axis must be a non-zero 3-vector, got {axis}")
        e = e / np.linalg.norm(e)
        if abs(e @ self.normal) > 1e-9:
            raise InputError(f"rolling platen {name!r}: axis {axis} must lie in the plane (perpendicular to its normal)")
        if not callable(roll):
            raise InputError(f"rolling platen {name!r}: roll must be a function of time")
        self.center, self.axis, self.roll = c, e, roll
        self.creep = creep or (lambda t: 0.0)
        self._n0, self._p0 = self.normal.copy(), self.point.copy()
        self._t0 = np.cross(e, self._p0 - c)
        if np.linalg.norm(self._t0) == 0:
            raise InputError(f"rolling platen {name!r}: its point must not lie on the rolling axis")
        self._t0 /= np.linalg.norm(self._t0)
        self.tdir = self._t0.copy()

    def frame(self, t: float, dn: float) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray]:
        """Normal, contact point (on the plane) and rolling direction at roll ``roll(t)``, advance ``dn``."""
        rot = rotation_matrix(self.axis * float(self.roll(t)))
        n = rot @ self._n0
        return n, self.center + rot @ (self._p0 - self.center) + dn * n, rot @ self._t0

    def position(self, t: float) -> np.ndarray:
        return self.frame(t, self._dn)[1]

    def attach(self, view: SolverView) -> None:
        super().attach(view)
        self._roll_last = float(self.roll(view.t))
        self._creep_last = float(self.creep(view.t))
        self._dn_last = self._dn

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Servo the advance, roll the plane, apply the frictional contact (the plane law of
        :meth:`~fem_grains.solver.boundaries.platens.RigidPlane.contact`)."""
        self._advance(t, dt)
        n, p, tdir = self.frame(t, self._dn)
        th, cr = float(self.roll(t)), float(self.creep(t))
        # material motion of the plane: turn about the old contact point (pure rolling), creep
        # along the rolling direction, servo advance along the normal; as a translation at the
        # new point p plus the rotation increment d_rot
        d_rot = (th - self._roll_last) * self.axis
        pivot = self._p_last if self.rolling_radius is None else self.center - self.rolling_radius * self.normal
        sdu = np.cross(d_rot, p - pivot) + (cr - self._creep_last) * tdir + (self._dn - self._dn_last) * n
        self.contact(u, f, p, n, sdu, d_rot)
        self.normal, self.tdir = n, tdir
        self._p_last, self._t_last = p, t
        self._roll_last, self._creep_last, self._dn_last = th, cr, self._dn
        self._measure(n, self._dn, t, dt)

    def record(self, comm) -> dict[str, float]:
        r, m_p = np.empty(3), np.empty(3)
        comm.Allreduce(self._reaction, r, op=MPI.SUM)
        comm.Allreduce(self._moment, m_p, op=MPI.SUM)
        gap = comm.allreduce(float(self.gap.min()) if len(self.gap) else np.inf, op=MPI.MIN)
        ff = self.force_factor
        # the contact pass gives the moment about the contact point p; about the centre:
        m = m_p + np.cross(self._p_last - self.center, r)
        m_contact = m_p
        return {
            f"{self.name}_force": float(-r @ self.normal) * ff,
            f"{self.name}_disp": self._dn,
            f"{self.name}_min_gap": gap,
            f"{self.name}_roll": self._roll_last,
            f"{self.name}_creep": self._creep_last,
            f"{self.name}_tforce": float(r @ self.tdir) * ff,
            f"{self.name}_moment": float(m @ self.axis) * ff,
            f"{self.name}_moment_contact": float(m_contact @ self.axis) * ff,
        }


class RollingPairContact(BodyContact):
    """Two identical elastic spheres rolling on each other with imposed creep (ch. 4.2.5).

    The thesis's set-up of Johnson's creep law (Eq. 4-5): two spheres of one material (Dundurs
    beta = 0, no coupling between pressure and tangential traction) rolling at a constant normal
    force. Rolling turns the spheres relative to each other by finite angles, which a
    small-strain body cannot follow in the solver's frame, so each sphere is solved in its own
    rigid frame (its centre and orientation held by a rigid core there) and the rigid motion
    between the two frames is prescribed: the ``held`` body's frame is the solver's, the
    ``rolling`` body's reference coordinates X (displacement u) sit at

        x = c1 + (d0 - delta) n(phi) + Q(psi) (X + u - c2),    n(phi) = Rot(axis, phi) e0,

    with c1, c2 the two centres at t = 0, d0 = |c2 - c1|, e0 = (c2 - c1) / d0, Q(psi) the
    rotation by psi about ``axis``. The contact travels over the held sphere's surface (radius R,
    the rolling radius) by the orbit angle ``phi = roll(t)``, at V_1 = R phi', and over the
    rolling sphere's by phi - psi, at V_2 = R (psi' - phi'). Johnson's creep ratio is
    xi = (V_1 - V_2) / V with V = R phi'; zero creep, equal peripheral speeds, is psi' = 2 phi'
    (the two surfaces' material velocities at the contact are then equal: both centres are
    R - delta / 2 from it, the rolling sphere's rigid velocity there is (R - delta / 2)(2 phi' -
    psi')). The creep is imposed as

        d psi = (2 - xi) d phi,    xi = creep_ratio(t),

    the same rule rolling forward or back (xi is taken along the current rolling direction). The
    mutual approach delta follows the approach ramp, then the servo
    (:class:`~fem_grains.solver.boundaries.servo.ServoControl`) on the compressive contact force.

    The contact itself is :class:`~fem_grains.solver.contact.body_contact.BodyContact`'s
    (node-to-surface both ways, Coulomb friction) evaluated at the lab positions above: the
    rolling body's surface positions and their increments (the friction slip) are mapped to the
    solver's frame, its contact forces back to its own frame (f_body = Q^T f). The frames' own
    accelerations are not applied to the bodies (quasi-static rolling: the orbit speed is a few
    hundredths of the shear-wave speed in the case). The prescribed frame motion does work on the contact,
    ``work = -sum f . dx_frame`` (trapezoid), so the solver's energy balance (Eq. 3-6) still
    closes. SI units.

    Parameters
    ----------
    name
        Label of the history columns (below).
    held, rolling
        Body ids of the sphere solved in the solver's frame and of the one in the moving frame.
    center_held, center_rolling
        Their centres at t = 0 (m); the spheres touch (or nearly) on the line between them.
    radius
        Their radius R (m, the rolling radius).
    axis
        Rolling axis (perpendicular to the centre line).
    roll
        Orbit angle phi (rad) of the contact over the held sphere, a function of time.
    creep_ratio
        Creep ratio xi, a function of time (read where the roll moves).
    approach, t_approach, normal_force, k_servo, tau
        Mutual approach (m) reached by a smoothstep at ``t_approach`` (s), then the servo's target
        compressive force of the full model (N, a number or a function of time), its gain (N/m) and
        time constant (s), as for :class:`~fem_grains.solver.boundaries.servo.ServoPlane`.
    mu, penalty_scale, tangential_scale, force_factor
        As for BodyContact (``force_factor``: symmetry multiplier of the reported forces, moments and
        of the servo's force).

    Notes
    -----
    History columns (full model): ``<name>_force`` (compressive force along the centre line),
    ``<name>_tforce`` (tangential force on the held sphere along d n / d phi), ``<name>_moment``
    (moment of the contact forces on the held sphere about its centre, along ``axis``),
    ``<name>_roll`` (phi), ``<name>_spin`` (psi), ``<name>_approach`` (delta), ``<name>_radius``
    (contact radius from the second moment of the contact force, Hertz: <r^2> = 2 a^2 / 5),
    ``<name>_n_active``, ``<name>_max_pressure``, ``<name>_min_gap``. The reduced half model's
    mirror plane must contain the centre line and be perpendicular to ``axis`` (the radius uses
    the mirror: the force centroid lies on it).
    """

    step_collectives = BodyContact.step_collectives + (
        "allreduce (sum) of the force, moment and force moments on the held sphere (servo input)",)
    # the halo's positions are the frame-mapped ones, known only in apply: no early exchange; and
    # its two elastic spheres never lose cells: no surface rebuild (a rebuild would drop the frame)
    hooks = ("apply", "stiffness", "record")
    begin_exchange = Interaction.begin_exchange
    rebuild_surface = Interaction.rebuild_surface

    def __init__(self, name: str, held: int, rolling: int, center_held: npt.ArrayLike,
                 center_rolling: npt.ArrayLike, radius: float, axis: npt.ArrayLike, roll: Callable[[float], float],
                 creep_ratio: Callable[[float], float], approach: float, t_approach: float,
                 normal_force: float | Callable[[float], float], k_servo: float, tau: float, mu: float = 0.0,
                 penalty_scale: float = 1.0, tangential_scale: float = 1.0, force_factor: float = 1.0):
        super().__init__(name, mu=mu, pairs=[(int(held), int(rolling))], penalty_scale=penalty_scale,
                         tangential_scale=tangential_scale, force_factor=force_factor)
        c1 = np.asarray(center_held, dtype=np.float64).reshape(-1)
        c2 = np.asarray(center_rolling, dtype=np.float64).reshape(-1)
        e = np.asarray(axis, dtype=np.float64).reshape(-1)
        where = f"rolling pair {name!r}"
        if c1.shape != (3,) or c2.shape != (3,) or not (np.all(np.isfinite(c1)) and np.all(np.isfinite(c2))):
            raise InputError(f"{where}: the centres must be finite 3-vectors, got {center_held}, {center_rolling}")
        d0 = float(np.linalg.norm(c2 - c1))
        if d0 == 0.0:
            raise InputError(f"{where}: the two centres coincide")
        if e.shape != (3,) or not np.all(np.isfinite(e)) or np.linalg.norm(e) == 0:
            raise InputError(f"{where}: axis must be a non-zero 3-vector, got {axis}")
        e = e / np.linalg.norm(e)
        e0 = (c2 - c1) / d0
        if abs(e @ e0) > 1e-9:
            raise InputError(f"{where}: axis {axis} must be perpendicular to the centre line")
        for label, v in (("radius", radius), ("approach", approach), ("t_approach", t_approach)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{where}: {label} must be > 0, got {v}")
        if not (callable(roll) and callable(creep_ratio)):
            raise InputError(f"{where}: roll and creep_ratio must be functions of time")
        self.held, self.rolling = int(held), int(rolling)
        self.c1, self.c2, self.d0, self.e0, self.axis = c1, c2, d0, e0, e
        self.radius = float(radius)
        self.roll, self.creep_ratio = roll, creep_ratio
        self.approach, self.t_approach = float(approach), float(t_approach)
        self.normal_force = normal_force if callable(normal_force) else (lambda t, F=float(normal_force): F)
        self.servo = ServoControl(self.normal_force, None, k_servo, tau, t_check=self.t_approach)
        self.phi = self.psi = self.delta = 0.0
        self._t_last = -np.inf
        self._last_force = 0.0
        self._k_active = 0.0
        self._sums = np.zeros(10)

    # ------------------------------------------------------------------ frames
    def frame(self) -> tuple[npt.NDArray, npt.NDArray]:
        """(Q, c): the rolling body's lab position is ``c + Q X`` for a body-frame point X."""
        q = rotation_matrix(self.axis * self.psi)
        n = rotation_matrix(self.axis * self.phi) @ self.e0
        return q, self.c1 + (self.d0 - self.delta) * n - q @ self.c2

    def directions(self) -> tuple[npt.NDArray, npt.NDArray]:
        """Centre-line direction n (held towards rolling centre) and d n / d phi (rolling direction)."""
        n = rotation_matrix(self.axis * self.phi) @ self.e0
        return n, np.cross(self.axis, n)

    def attach(self, view) -> None:
        super().attach(view)
        node_body = np.asarray(view.node_body)
        self._moving = np.flatnonzero(node_body[self._surf] == self.rolling)
        self._x_lab = self._x0c[self._moving].copy()  # lab positions at the last call (identity frame)
        self._f_lab = np.zeros((len(self._moving), 3))
        self._t_last = float(view.t)

    def _advance(self, t: float, dt: float) -> None:
        """The frame at t: approach ramp or servo (force of the last step), orbit, spin with creep."""
        if t <= self.t_approach:
            self.delta = self.approach * smoothstep(t / self.t_approach)
        else:
            self.delta += self.servo.step(self._last_force, self._t_last, dt, self._k_active)[0]
        phi = float(self.roll(t))
        self.psi += (2.0 - float(self.creep_ratio(t))) * (phi - self.phi)
        self.phi = phi

    # ------------------------------------------------------------------ stepping
    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Move the frame, detect the contacts at the lab positions, apply the forces (rotated to
        the rolling body's frame), account the frame's work, measure (collective)."""
        new_time = t > self._t_last
        if new_time:
            self._advance(t, dt)
        n_s = len(self._surf)
        xc, duc = self._xc, self._duc
        _gather_surface(self._x0c, u, self._surf, self._uc_prev, xc, duc)
        q, c = self.frame()
        mv = self._moving
        du_body = duc[mv].copy()
        x_lab = xc[mv] @ q.T + c
        xc[mv] = x_lab
        duc[mv] = x_lab - self._x_lab
        dx_frame = duc[mv] - du_body @ q.T
        self._x_lab = x_lab
        xc, duc, rebuilt = self._update_surface(n_s)
        fc = self._fc
        st = None
        if self.contact is not None:
            st = self.contact.step(xc, duc, fc, rebuild=rebuilt)
        self.halo.return_forces(fc)
        f_lab = fc[mv].copy()
        # work of the prescribed frame motion on the contact (trapezoid of the old and new force)
        self.work -= 0.5 * float(np.sum((f_lab + self._f_lab) * dx_frame))
        self._f_lab = f_lab
        fc[mv] = f_lab @ q  # to the rolling body's frame: Q^T f per row
        _scatter_surface(f, self._surf, fc)
        fc[n_s:] = 0.0
        self.last = st
        self._measure(st, xc)
        if new_time:
            self._t_last = t

    def _measure(self, st, xc: npt.NDArray) -> None:
        """Force, moment and force moments on the held sphere, full model (one allreduce)."""
        n, tdir = self.directions()
        local = np.zeros(10)
        k_act = 0.0
        if st is not None:
            self.stored = st.stored_energy
            self.dissipated += st.dissipation
            self._n_active = st.n_active
            self.pressure = st.pressure
            self._min_gap = float(st.gap.min()) if st.n_active else np.inf
            if st.n_active:
                body = self.contact.body_ids[self.contact._node_body]
                sign = np.where(body[st.slave] == self.held, 1.0, 0.0) - np.where(st.master_body == self.held, 1.0, 0.0)
                fh = st.force * sign[:, None]  # force on the held sphere at each contact
                r = xc[st.slave] - self.c1
                fn = -(fh @ n)  # compressive part
                s = r @ tdir
                zz = r @ self.axis
                local[0:3] = fh.sum(axis=0)
                local[3:6] = np.cross(r, fh).sum(axis=0)
                local[6] = fn.sum()
                local[7] = (fn * s).sum()
                local[8] = (fn * s * s).sum()
                local[9] = (fn * zz * zz).sum()
                k_act = float(self.k_n[st.slave[st.slave < len(self.k_n)]].sum())
        glob = np.empty(11)
        self.comm.Allreduce(np.append(local, k_act), glob)
        self._sums = glob[:10]
        self._last_force = float(-glob[0:3] @ n) * self.force_factor
        self._k_active = glob[10] * self.force_factor
        self.servo.observe(self._last_force, self.delta, self._k_active)

    def contact_radius(self) -> float:
        """Contact radius (m) of the current contact, :func:`force_moment_radius`."""
        return force_moment_radius(*self._sums[6:10])

    def record(self, comm) -> dict[str, float]:
        out = super().record(comm)
        n, tdir = self.directions()
        ff = self.force_factor
        out.update({
            f"{self.name}_force": self._last_force,
            f"{self.name}_tforce": float(self._sums[0:3] @ tdir) * ff,
            f"{self.name}_moment": float(self._sums[3:6] @ self.axis) * ff,
            f"{self.name}_roll": self.phi,
            f"{self.name}_spin": self.psi,
            f"{self.name}_approach": self.delta,
            f"{self.name}_radius": self.contact_radius(),
        })
        return out
