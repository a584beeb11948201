"""Force- and stress-controlled boundaries (ch. 4.2, 4.3, App. B): one servo law, servo platens
and walls, and moving mirror planes.

* :class:`ServoControl` -- the one servo law of the code (below), used by every servo-controlled
  kinematic boundary;
* :class:`ServoPlane` -- a rigid platen moved toward the body by a prescribed approach first
  (displacement control, smoothstep), then held at a constant normal force by the servo, while
  its tangential displacement and its spin are imposed (Mindlin tangential loading, Eq. 4-3;
  torsion, Eq. 4-4 and App. B); :class:`~fem_grains.solver.boundaries.rolling.RollingPlane`
  rolls one;
* :class:`ServoWall` -- a frictionless rigid wall of a triaxial sample held at the confining
  stress sigma_3 (force ``stress(t) * area()``, the area following the sample), optionally
  switched to displacement control at ``switch_time`` (the axial wall after the isotropic
  stage);
* :class:`MovingMirrorPlane` -- a mirror (symmetry) plane ``x_axis = value`` of the model whose
  nodes share one normal displacement: a rigid plate of the mass of its nodes, loaded by
  ``stress(t) * area()`` (an exact traction resultant, no servo needed) or with a prescribed
  advance. With the six faces of the FCC unit cell as such planes the model is the infinite
  array.

The servo law
-------------
A servo boundary is kinematic for the solver: each step it sets its advance d toward the
sample, and the contact answers with the force F(d, t). Quasi-statically dF = k dd - r dt, with
k the contact's stiffness and r the rate at which the force relaxes at a held position (a
yielding grain, a twisted or rolled contact redistributing its tractions). But within a step the
force answers the boundary's own motion through its active penalty springs, K_p dd, with K_p
thousands of times k on a soft or yielding body (every active node's spring closes by dd at
once): a kinematic law dd = (dt / tau) (F* - F) / k, exact for the quasi-static stiffness,
overshoots by K_p dt / (k tau) in one step, and the old law had to bound its gain by
2 (dt / tau) K_p, which made the App. B sphere with a hardening modulus of 1 MPa (K_p / k ~ 1e4)
a loop of some 30 transit times: its 95 N fell to 66 N (53 % at worst) during the twist.

The one law here moves the boundary as a rigid plate of a control mass m with a damper, driven
by the force error and its integral (the measured force F at the previous step, F* the target):

    m dv/dt = (F* - F) + I - c v,    dI/dt = (F* - F) / (2 tau),    dd = v dt,    |v| <= max_speed,
    k_g = min(k_servo, 1.5 k_sec),   m = max(k_g tau^2 / 4, K_p dt^2),   c = 2 sqrt(k_g m),

integrated by central differences with the solver's step. Against the quasi-static stiffness
k_g it is a critically damped oscillator of time constant tau / 2; against the penalty springs
it is a mass m on K_p, a passive system whose explicit update is stable when K_p dt^2 / m <= 1
(the bound on m): the stiff within-step answer decelerates the plate instead of being amplified
by a gain. The integral I (advanced from 2 tau after the servo's first step, when the control
mass has settled, and only within 25 % of the target and below the speed bound, so that no
transient winds it up: on the Mindlin case an earlier integral turned the approach's 7 %
overshoot into a 2 % undershoot) takes up a steady relaxation r: under a
constant r the force tends to F* exactly, where a proportional law lags by c r / k_g = r tau.
The gain stiffness k_g is the caller's estimate ``k_servo`` (e.g. the Hertz tangent
3 F / (2 delta), :func:`fem_grains.theory.fcc_face_stiffness` for a wall of the FCC array),
lowered to 1.5 times the measured secant stiffness k_sec = F_peak / (d(F_peak) - d_contact) of
the loading envelope (once F_peak is a tenth of the target): the tangent of a Hertzian contact is 1.5 times its secant and that of a
fully plastic one (F proportional to the approach) equal to it, so 1.5 k_sec bounds the tangent
from above for both, and a yielding grain, far softer than the elastic estimate, does not slow
the loop. ``tau`` must be a few wave transit times of the body (quasi-static loading).

K_p is the stiffness of the springs the step can close, not only of those closed when the force
was measured: the open springs with a gap below the step's largest advance
(:meth:`ServoControl.reach`, from the speed and the lightest mass) count too. With the closed
ones alone, a plate that had just lost its contact, or that starts touching the body at gap 0,
moved with the light mass k_g tau^2 / 4 into springs with K_p dt^2 / m = 3.4 on the seating of
a 60-cell sphere (K_p = 1.2e7 N/m, k_g = 6.9e4 N/m): it hit the node with 3.4 times the target
force, the node bounced off, the contact opened again and the plate chattered until the energy
balance broke within 28 steps. Whether it did hung on the last bit of the initial gap: the
platen 1 ulp (1.4e-20 m) into the top node seated on one rank, at gap 0 the same scene failed on
two ranks (and on one rank with the platen 1e-15 m higher). The first contact ``d_contact`` of
the secant is placed where the closed springs closed, ``d - F / K_closed``, for the same reason.

Energy: each boundary's ``work`` is the work of its reaction along its displacement (trapezoid
rule), so the solver's balance (Eq. 3-6) closes with it. SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.solver.boundaries.platens import RigidPlane, smoothstep
from fem_grains.solver.interaction import Interaction, SolverView

__all__ = ["ServoControl", "ServoPlane", "ServoWall", "MovingMirrorPlane"]


class ServoControl:
    """The servo law (module docstring): a damped control mass driven by the force error and its integral.

    Parameters
    ----------
    target
        Target compressive stress (Pa) as a function of time, or, with ``area=None``, the
        target compressive force (N); must be > 0 at ``t_check``.
    area
        ``area() -> float``: the current area (m^2) of the boundary (following the sample);
        None: ``target`` is a force.
    k_servo
        Gain: the boundary's quasi-static stiffness dF/dd (N/m).
    tau
        Time constant of the servo (s); several wave transit times of the body.
    max_speed
        Largest boundary speed (m/s).
    switch_time
        From this time on the boundary is displacement-controlled (``displacement`` given to
        the boundary).
    t_check
        Time at which ``target`` is checked to be > 0 (default ``switch_time`` or 1 s).

    Attributes
    ----------
    speed, integral
        The boundary's speed v (m/s) and the integral term I (N).
    d_contact, f_peak, k_secant, t_on
        Advance at first contact (m), peak force so far (N), the secant stiffness there (N/m)
        and the time of the servo's first step (s); with ``speed`` and ``integral`` the owning
        boundary's checkpoint state.
    gain
        The gain stiffness k_g of the last step (N/m).
    """

    def __init__(self, target: Callable[[float], float], area: Callable[[], float] | None, k_servo: float,
                 tau: float, max_speed: float = math.inf, switch_time: float | None = None,
                 t_check: float | None = None):
        for name, v in (("k_servo", k_servo), ("tau", tau), ("max_speed", max_speed)):
            if not (v > 0):
                raise InputError(f"servo {name} must be > 0, got {v}")
        self.target, self.area = target, area
        unit = "N" if area is None else "Pa"
        value = float(target(t_check if t_check is not None else (switch_time or 1.0)))
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"servo target must be > 0 (compressive), got {value} {unit}")
        self.k_servo, self.tau, self.max_speed = float(k_servo), float(tau), float(max_speed)
        self.switch_time = switch_time
        self.integral = 0.0
        self.speed = 0.0
        self.d_contact = math.nan
        self.f_peak = 0.0
        self.k_secant = math.inf
        self.t_on = math.nan
        self.gain = self.k_servo

    def target_force(self, t: float) -> float:
        """The target compressive force at t (N)."""
        if self.area is None:
            return float(self.target(t))
        return float(self.target(t)) * float(self.area())

    def observe(self, force: float, advance: float, k_closed: float = 0.0) -> None:
        """The force (N) measured at the boundary's advance (m), every step (also under
        displacement control): the advance at first contact and the secant stiffness
        F / (d - d_contact) of the loading envelope (updated when the force exceeds its peak
        so far: a force relaxing at a held or advancing position does not lower it).

        ``k_closed`` (N/m): the stiffness of the boundary's closed penalty springs, which carry
        ``force``; the first contact is then placed where they closed, ``d - F / k_closed``,
        not at the advance of the first step that sees a force (a boundary that starts touching
        the body would otherwise place it 0 or one step's advance away, on the last bit of the
        initial gap)."""
        if math.isnan(self.d_contact):
            if force > 0.0:
                self.d_contact = advance - (force / k_closed if k_closed > 0.0 else 0.0)
            return
        travel = advance - self.d_contact
        if force > self.f_peak and travel > 0.0:
            self.f_peak = force
            self.k_secant = force / travel

    def _gain(self, target: float) -> float:
        """The gain stiffness k_g (N/m): the measured secant once the loading envelope carries a
        tenth of the target (below, the first contact's secant says little about the contact
        under load), else ``k_servo``."""
        return min(self.k_servo, 1.5 * self.k_secant) if self.f_peak >= 0.1 * abs(target) else self.k_servo

    def reach(self, t: float, dt: float) -> float:
        """The largest advance toward the sample (m) of the step that starts at t, whatever force
        is measured: the speed bound ``|v| + dt (F* + max(I, 0)) / m_0`` (a compressive force
        F >= 0 only lowers the drive ``F* - F + I``; the damper only slows the plate) times dt,
        with the lightest control mass ``m_0 = k_g tau^2 / 4``, at most ``max_speed dt``. The
        penalty springs with a gap below it are the ones the step can close (``k_contact`` of
        :meth:`step`)."""
        target = self.target_force(t)
        m0 = 0.25 * self._gain(target) * self.tau * self.tau
        v = abs(self.speed) + dt * (abs(target) + max(self.integral, 0.0)) / m0
        return min(v, self.max_speed) * dt

    def step(self, force: float, t: float, dt: float, k_contact: float = 0.0) -> tuple[float, float]:
        """Advance of the boundary (m, toward the sample) over [t, t + dt] and the target force.

        ``force`` is the compressive force measured at t (N); ``k_contact`` (N/m) the stiffness
        of the boundary's penalty springs that the step can close: the active ones and the open
        ones with a gap below :meth:`reach` (module docstring). Updates :attr:`speed` and
        :attr:`integral`.
        """
        target = self.target_force(t)
        tau = self.tau
        if math.isnan(self.t_on):
            self.t_on = t
        k = self._gain(target)
        # the platen's control mass: a loop of time constant tau / 2 on the contact's stiffness,
        # and within the explicit limit on its own penalty springs (K_p dt^2 / m <= 1 < 4)
        m = max(0.25 * k * tau * tau, k_contact * dt * dt)
        self.gain = k
        err = target - force
        v = self.speed + dt * (err + self.integral - 2.0 * math.sqrt(k * m) * self.speed) / m
        lim = self.max_speed
        if abs(v) <= lim and abs(err) <= 0.25 * abs(target) and t - self.t_on >= 2.0 * tau:
            # integrated once the control mass has settled (2 tau after the servo took over) and
            # near the target only: no wind-up in the first transient, a large one or at the
            # speed bound, so the integral takes up the slow relaxation, not the transient
            self.integral += dt * err / (2.0 * tau)
        self.speed = min(max(v, -lim), lim)
        return self.speed * dt, target


class _ServoState:
    """The servo's evolving state as attributes of the boundary that owns it (checkpoints), and
    its per-step measurement."""

    @property
    def _servo_state(self) -> npt.NDArray[np.float64]:
        sv = self.servo
        if sv is None:
            return np.zeros(6)
        return np.array([sv.integral, sv.speed, sv.d_contact, sv.f_peak, sv.k_secant, sv.t_on])

    @_servo_state.setter
    def _servo_state(self, value: npt.NDArray) -> None:
        if self.servo is not None:
            sv = self.servo
            sv.integral, sv.speed, sv.d_contact, sv.f_peak, sv.k_secant, sv.t_on = (float(x) for x in value)

    def _measure(self, normal: npt.NDArray, advance: float, t: float, dt: float) -> None:
        """One reduction: the compressive force on the plane at t, the stiffness of the springs
        the next step can close (gap below the servo's :meth:`ServoControl.reach`, the closed ones
        included: the servo's input at the next step) and that of the closed ones (where the
        first contact closed, :meth:`ServoControl.observe`), full model."""
        reach = 0.0 if self.servo is None else self.servo.reach(t, dt)
        k_near = float(self.k[self.gap < reach].sum()) if len(self.k) else 0.0
        k_closed = float(self.k[self.gap < 0.0].sum()) if len(self.k) else 0.0
        local = np.array([float(-self._reaction @ normal), k_near, k_closed])
        glob = np.empty(3)
        self._comm.Allreduce(local, glob)
        self._last_force, self._k_active, k_closed = glob * self.force_factor
        if self.servo is not None:
            self.servo.observe(self._last_force, advance, k_closed)


class ServoPlane(_ServoState, RigidPlane):
    """A rigid platen: prescribed approach, then constant normal force, with tangential motion.

    Phase 1 (``0 <= t <= t_approach``): the platen advances along its normal by
    ``approach * smoothstep(t / t_approach)`` (displacement control). Phase 2: the servo
    (:class:`ServoControl`) moves it along the normal so that its compressive force follows
    ``normal_force(t)``. The tangential displacement ``tangential(t)`` (a 3-vector; its normal
    part is ignored) and the spin are imposed throughout; with ``mu > 0`` they drag the body
    through friction.

    Parameters
    ----------
    name, point, normal, bodies, penalty_scale, reach, mu, tangential_scale, spin
        As for :class:`~fem_grains.solver.boundaries.platens.RigidPlane` (``spin``: a twist of
        the platen about its normal).
    approach
        Phase-1 advance toward the body, m (e.g. the Hertz approach of the target force).
    t_approach
        Duration of phase 1, s.
    normal_force
        Target compressive force of the full model (N) as a function of time, for t > t_approach;
        a number means a constant.
    k_servo
        Quasi-static normal stiffness used as the servo's gain (N/m), e.g. the Hertz tangent
        3 F / (2 delta).
    tau
        Servo time constant, s (several wave transit times for a quasi-static run).
    tangential
        Tangential platen displacement (3,) in m as a function of time; default none.
    max_speed
        Bound of the servo's speed (m/s); default none.
    """

    hooks = ("apply", "stiffness", "record", "surface")
    step_collectives = ("allreduce (sum) of the platen's compressive force and penalty stiffness, closing and closed "
                        "(servo input)",)
    state_fields = RigidPlane.state_fields + ("_dn", "_last_force", "_k_active", "_servo_state")

    def __init__(self, name, point, normal, approach: float, t_approach: float,
                 normal_force: float | Callable[[float], float], k_servo: float, tau: float,
                 tangential: Callable[[float], np.ndarray] | None = None, bodies=None,
                 penalty_scale: float = 1.0, reach: float | None = None, mu: float = 0.0,
                 tangential_scale: float = 1.0, spin: Callable[[float], float] | None = None,
                 max_speed: float = math.inf):
        super().__init__(name, point, normal, None, bodies, penalty_scale, reach, mu, tangential_scale, spin)
        for label, v in (("approach", approach), ("t_approach", t_approach), ("k_servo", k_servo), ("tau", tau)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"servo platen {name!r}: {label} must be > 0, got {v}")
        self.approach, self.t_approach = float(approach), float(t_approach)
        self.normal_force = normal_force if callable(normal_force) else (lambda t, F=float(normal_force): F)
        self.servo = ServoControl(self.normal_force, None, k_servo, tau, max_speed=max_speed,
                                  t_check=self.t_approach)
        self.k_servo, self.tau = self.servo.k_servo, self.servo.tau
        self.tangential = tangential or (lambda t: np.zeros(3))
        self._dn = 0.0
        self._last_force = 0.0
        self._k_active = 0.0
        self.motion = self._motion

    def _motion(self, t: float) -> np.ndarray:
        tan = np.asarray(self.tangential(t), dtype=np.float64)
        tan = tan - (tan @ self.normal) * self.normal
        return tan + self._dn * self.normal

    def _advance(self, t: float, dt: float) -> None:
        """The normal advance at t: the approach ramp, then the servo (from the force measured
        at the previous step; nothing moves when t is not a new time, e.g. a run call's first
        force evaluation)."""
        if t <= self.t_approach:
            self._dn = self.approach * smoothstep(t / self.t_approach)
        elif t > self._t_last:
            self._dn += self.servo.step(self._last_force, self._t_last, dt, self._k_active)[0]

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Update the normal position (ramp or servo), then apply the platen contact."""
        self._advance(t, dt)
        super().apply(u, f, t, dt)
        self._measure(self.normal, self._dn, t, dt)


class ServoWall(_ServoState, RigidPlane):
    """A frictionless rigid wall held at a target mean stress, optionally switched to strain control.

    Parameters
    ----------
    name, point, normal
        As :class:`~fem_grains.solver.boundaries.platens.RigidPlane` (``normal`` points into the
        sample). A wall that starts inside a sphere is an InputError (from RigidPlane).
    servo
        :class:`ServoControl` (None: displacement control from the start).
    displacement
        ``displacement(t) -> float``: advance (m) toward the sample imposed after
        ``servo.switch_time`` (added to the advance reached then), or from t = 0 without servo.
    penalty_scale, reach, bodies
        As RigidPlane.

    History columns: RigidPlane's ``<name>_force`` (compressive, N), ``<name>_disp`` (advance,
    m), plus ``<name>_stress`` (force / area, Pa), ``<name>_area`` (m^2), ``<name>_target`` (N)
    and ``<name>_k_servo`` (N/m).
    """

    hooks = ("apply", "stiffness", "record", "surface")
    step_collectives = ("allreduce (sum) of the wall's compressive force and penalty stiffness, closing and closed "
                        "(servo input; none once the wall is under displacement control, unless its motion reads the "
                        "force)",)
    state_fields = RigidPlane.state_fields + ("advance", "_switch_advance", "_target", "_last_force", "_k_active",
                                              "_servo_state")

    def __init__(self, name: str, point: npt.ArrayLike, normal: npt.ArrayLike, servo: ServoControl | None = None,
                 displacement: Callable[[float], float] | None = None, bodies: list[int] | None = None,
                 penalty_scale: float = 1.0, reach: float | None = None):
        super().__init__(name, point, normal, motion=self._motion, bodies=bodies, penalty_scale=penalty_scale,
                         reach=reach, mu=0.0)
        if servo is None and displacement is None:
            raise InputError(f"wall {name!r}: give a servo, a displacement, or both")
        self.servo, self.displacement = servo, displacement
        self.advance = 0.0
        self._switch_advance = math.nan
        self._target = 0.0
        self._last_force = 0.0
        self._k_active = 0.0

    def _motion(self, t: float) -> np.ndarray:
        return self.advance * self.normal

    @property
    def switch_advance(self) -> float:
        """The advance (m) at which the prescribed displacement took over (NaN before)."""
        return self._switch_advance

    def _servo_on(self, t: float) -> bool:
        s = self.servo
        return s is not None and (s.switch_time is None or t < s.switch_time)

    def _advance(self, t: float, dt: float) -> None:
        """Move the wall for the step that ends at t (servo from the force at the previous step,
        or prescribed); nothing moves when t is not a new time."""
        t_prev = self._t_last
        if not t > t_prev:
            return
        if self._servo_on(t_prev):
            dd, self._target = self.servo.step(self._last_force, t_prev, dt, self._k_active)
            self.advance += dd
        else:
            if math.isnan(self._switch_advance):
                self._switch_advance = self.advance
            t0 = 0.0 if self.servo is None else self.servo.switch_time
            self.advance = self._switch_advance + float(self.displacement(t)) - float(self.displacement(t0))

    def _force_needed(self, t: float) -> bool:
        """Whether the next step reads the measured force: while the servo drives it (a subclass
        whose prescribed motion reads the force too says so here)."""
        return self._servo_on(t)

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Move the wall (servo or prescribed), then apply the wall contact; the measured force
        (one reduction) is taken only while the next step reads it (:meth:`_force_needed`)."""
        self._advance(t, dt)
        super().apply(u, f, t, dt)
        if self._force_needed(t):
            self._measure(self.normal, self.advance, t, dt)

    def area(self) -> float:
        return math.nan if self.servo is None or self.servo.area is None else float(self.servo.area())

    def record(self, comm) -> dict[str, float]:
        out = super().record(comm)
        a = self.area()
        out[f"{self.name}_area"] = a
        out[f"{self.name}_stress"] = out[f"{self.name}_force"] / a if a > 0 else math.nan
        out[f"{self.name}_target"] = self._target
        out[f"{self.name}_k_servo"] = math.nan if self.servo is None else self.servo.k_servo
        return out


class MovingMirrorPlane(Interaction):
    """A mirror plane ``x_axis = value`` of the model that moves along its normal, loaded or driven.

    Its nodes (reference coordinate within ``tol`` times the model size of the plane) share one
    normal displacement (their tangential motion is free, as on a fixed symmetry plane): the
    plane is a rigid plate of the mass of its nodes. Two controls:

    * stress (``stress``, ``area``): the plate carries the external force ``stress(t) * area()``
      toward the sample and moves by central differences, ``M_p a_p = sum_i f_i + F_ext``
      (Eq. 3-4 for its one dof, ``f_i`` the nodal forces of its nodes): an exact traction
      resultant, stable with the model's step (tying nodes together cannot raise the highest
      eigenfrequency). An integrating servo on a kinematic plane would not do: the force of the
      plane's element layer responds to its displacement with the stiffness of the elements,
      thousands of times the sample's, so a gain from the sample's stiffness overshoots by that
      factor (measured: it diverged within 30 steps);
    * displacement (``displacement``): the advance toward the sample is prescribed, from
      ``switch_time`` on if a stress is also given (the axial face after the isotropic stage).

    The cut faces in this plane are not contact surfaces: list the plane's reference position in
    the solver's ``symmetry`` too (:class:`~fem_grains.solver.boundaries.Symmetry` ``(axis, value)``:
    :class:`~fem_grains.solver.contact.body_contact.BodyContact` leaves out the triangles lying in a
    symmetry plane); this plane then drives those dofs.

    Parameters
    ----------
    name
        Label; history columns ``<name>_force`` (compressive force of the sample on the plate,
        ``outward * sum f_i``, N), ``<name>_disp`` (advance, m), ``<name>_stress`` (Pa),
        ``<name>_area`` (m^2), ``<name>_target`` (N), ``<name>_mass`` (kg).
    axis, value
        The plane ``x[axis] = value`` (reference coordinates, m).
    outward
        +1 if the sample lies at ``x[axis] < value`` (an upper face), -1 otherwise.
    stress
        Target compressive stress (Pa) as a function of time; > 0 at ``t_check``.
    area
        ``area() -> float``: current area of the face (m^2), following the sample.
    displacement, switch_time
        Prescribed advance (m) as a function of time; with a stress, used from ``switch_time``
        on, added to the advance reached then.
    t_check
        Time at which the stress target is checked to be > 0.
    tol
        Relative tolerance of the node selection.
    """

    hooks = ("prescribe", "record")
    step_collectives = ("allreduce (sum) of the normal force of the sample on the plane and of the plate's mass",)
    state_fields = ("advance", "_v", "_switch_advance", "_target", "_static", "_r_prev", "_du_prev", "_t")

    def __init__(self, name: str, axis: int, value: float, outward: int,
                 stress: Callable[[float], float] | None = None, area: Callable[[], float] | None = None,
                 displacement: Callable[[float], float] | None = None, switch_time: float | None = None,
                 t_check: float | None = None, tol: float = 1e-9):
        super().__init__()
        if axis not in (0, 1, 2) or outward not in (1, -1):
            raise InputError(f"mirror plane {name!r}: axis must be 0, 1 or 2 and outward +-1, got {axis}, {outward}")
        if stress is None and displacement is None:
            raise InputError(f"mirror plane {name!r}: give a stress, a displacement, or both")
        if stress is not None:
            if area is None:
                raise InputError(f"mirror plane {name!r}: a stress control needs the face area")
            tc = t_check if t_check is not None else (switch_time if switch_time is not None else 1.0)
            target = float(stress(tc))
            if not (math.isfinite(target) and target > 0):
                raise InputError(f"mirror plane {name!r}: target stress must be > 0 (compressive), got {target} Pa")
        if stress is not None and displacement is not None and switch_time is None:
            raise InputError(f"mirror plane {name!r}: stress and displacement control need a switch_time")
        self.name, self.axis, self.value, self.outward = name, int(axis), float(value), int(outward)
        self.stress, self._area, self.displacement = stress, area, displacement
        self.switch_time, self.tol = switch_time, tol
        self.advance = 0.0
        self._v = 0.0
        self._switch_advance = math.nan
        self._target = 0.0
        self._t = 0.0

    def attach(self, view: SolverView) -> None:
        x0 = view.x0.reshape(-1, 3)[: view.n_owned]
        nodes = np.flatnonzero(np.abs(x0[:, self.axis] - self.value) <= self.tol * view.size)
        if view.comm.allreduce(len(nodes)) == 0:
            raise InputError(f"mirror plane {self.name!r} ({'xyz'[self.axis]} = {self.value:.6e} m) holds no node")
        self.dofs = 3 * nodes + self.axis
        self._view = view
        self._comm = view.comm
        self._static = 0.0
        self._r_prev = np.zeros(len(self.dofs))
        self._du_prev = np.zeros(len(self.dofs))
        self._t = view.t

    def constrained_dofs(self) -> npt.NDArray[np.int64]:
        """The normal dofs of the plane's nodes (driven by the plate)."""
        return self.dofs

    def _loaded(self, t: float) -> bool:
        return self.stress is not None and (self.switch_time is None or t < self.switch_time)

    def force(self) -> float:
        """Compressive force (N) of the sample on the plane at the last step (global)."""
        return self.outward * self._static

    def mass(self) -> float:
        """Mass of the plate (its nodes' lumped mass, scaled if the model is), kg (global)."""
        return float(self._comm.allreduce(float(self._view.mass[self.dofs].sum())))

    def prescribe(self, f, t, dt) -> npt.NDArray[np.float64]:
        """Velocity of the plane's dofs over [t, t + dt]: from its load (central difference) or prescribed."""
        old = self.advance
        mass = self._view.mass[self.dofs]
        # one reduction: the force of the sample on the plate and the plate's mass
        local = np.array([float(f[self.dofs].sum()), float(mass.sum())])
        glob = np.empty(2)
        self._comm.Allreduce(local, glob)
        self._static = float(glob[0])
        if self._loaded(t):
            self._target = float(self.stress(t)) * float(self._area())
            # M_p a_p = sum f_i + F_ext along +axis; the load pushes toward the sample (-outward)
            a_p = (self._static - self.outward * self._target) / float(glob[1])
            self._v += dt * a_p
            new = old - self.outward * self._v * dt
        else:
            if math.isnan(self._switch_advance):
                self._switch_advance = old
            t0 = 0.0 if self.stress is None else self.switch_time
            new = self._switch_advance + float(self.displacement(t + dt)) - float(self.displacement(t0))
            self._v = -self.outward * (new - old) / dt
        v_new = self._v
        # support reaction R = M a - F on the driven dofs (a from the change of velocity), its
        # work by the trapezoid rule over the increment that ended at t (as PrescribedMotion);
        # under a load, sum R = F_ext exactly
        r = mass * (v_new - self._view.v[self.dofs]) / dt - f[self.dofs]
        self.work += 0.5 * float((r + self._r_prev) @ self._du_prev)
        self._r_prev, self._du_prev = r, np.full(len(self.dofs), v_new * dt)
        self.advance = new
        self._t = t + dt
        return np.full(len(self.dofs), v_new)

    def area(self) -> float:
        return math.nan if self._area is None else float(self._area())

    def record(self, comm) -> dict[str, float]:
        force = self.force()
        a = self.area()
        return {
            f"{self.name}_force": force,
            f"{self.name}_disp": self.advance,
            f"{self.name}_area": a,
            f"{self.name}_stress": force / a if a > 0 else math.nan,
            f"{self.name}_target": self._target,
            f"{self.name}_mass": self.mass(),
        }
