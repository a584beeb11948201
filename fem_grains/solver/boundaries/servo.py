"""Stress-controlled boundaries of a triaxial sample (ch. 4.3): servo walls and moving mirror planes.

A triaxial test holds the lateral boundaries at the confining stress sigma_3 while the axial one
moves at a prescribed strain rate (after an isotropic compression). Two kinds of boundary:

* :class:`ServoWall` -- a frictionless rigid wall (a :class:`~fem_grains.solver.boundaries.platens.RigidPlane`)
  whose position is servo-controlled so that its compressive force follows ``stress(t) * area()``,
  the area following the sample (the other walls' positions); optionally switched to
  displacement control at ``switch_time`` (the axial wall after the isotropic stage);
* :class:`MovingMirrorPlane` -- a mirror (symmetry) plane ``x_axis = value`` of the model whose
  nodes share one normal displacement: a rigid plate of the mass of its nodes, loaded by
  ``stress(t) * area()`` (an exact traction resultant, no gain needed) or with a prescribed
  advance (like :class:`~fem_grains.solver.interaction.PrescribedMotion` with one component);
  the force of the sample on its nodes over the current face area is the stress. With the six
  faces of the FCC unit cell as such planes the model is the infinite array.

The wall servo: ``d(t + dt) = d(t) + (dt / tau) (F_target - F) / k_servo``, with ``k_servo`` the
sample's stiffness dF/dd at the wall. :func:`fem_grains.theory.fcc_face_stiffness` estimates it from the Hertz
contact stiffness of the FCC contacts at the target stress (the gain is reported in the history
and the summary): with ``k_servo`` at or above the true stiffness the servo relaxes the force
error with a time constant of at least ``tau`` and does not overshoot; a wall moving at speed v
lags by ``k_servo tau v`` in force. Within one step the force answers the wall's motion through
its active penalty springs, much stiffer than the sample at first contact: the gain is raised to
``2 (dt / tau) k_penalty`` when that is larger (one step then corrects at most half the error;
measured: without it a wall touching 13 pole nodes of MR 0.45 spheres diverged in 500 steps).
The wall's speed is bounded by ``max_speed``.

Energy: each boundary's ``work`` is the work of its reaction along its displacement (trapezoid
rule), so the solver's balance (Eq. 3-6) closes with it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.solver.interaction import Interaction
from fem_grains.solver.boundaries.platens import RigidPlane

__all__ = ["ServoControl", "ServoWall", "MovingMirrorPlane"]


class ServoControl:
    """The stress servo shared by the boundaries: target, gain, time constant, speed limit.

    Parameters
    ----------
    stress
        Target compressive stress (Pa) as a function of time; must be > 0 where it is used at
        ``t > 0`` (checked at ``t_check``).
    area
        ``area() -> float``: the current area (m^2) of the boundary (following the sample).
    k_servo
        Gain: the boundary's stiffness dF/dd (N/m), e.g. :func:`fem_grains.theory.fcc_face_stiffness`.
    tau
        Time constant of the servo (s); a few periods of the sample's slowest mode.
    max_speed
        Largest boundary speed (m/s).
    switch_time
        From this time on the boundary is displacement-controlled: ``d = d(switch_time) +
        displacement(t)`` (``displacement`` given to the boundary).
    t_check
        Time at which ``stress`` is checked to be > 0 (the end of the loading ramp).
    """

    def __init__(self, stress: Callable[[float], float], area: Callable[[], float], k_servo: float, tau: float,
                 max_speed: float = math.inf, switch_time: float | None = None, t_check: float | None = None):
        for name, v in (("k_servo", k_servo), ("tau", tau), ("max_speed", max_speed)):
            if not (v > 0):
                raise InputError(f"servo {name} must be > 0, got {v}")
        target = float(stress(t_check if t_check is not None else (switch_time or 1.0)))
        if not (math.isfinite(target) and target > 0):
            raise InputError(f"servo target stress must be > 0 (compressive), got {target} Pa")
        self.stress, self.area = stress, area
        self.k_servo, self.tau, self.max_speed = float(k_servo), float(tau), float(max_speed)
        self.switch_time = switch_time

    def step(self, force: float, t: float, dt: float, k_contact: float = 0.0) -> tuple[float, float]:
        """Advance of the boundary (m, toward the sample) over [t, t + dt] and the target force.

        ``k_contact`` (N/m) is the stiffness with which the force answers the boundary's own
        motion within a step (a wall's active penalty springs): the gain used is
        ``max(k_servo, 2 (dt / tau) k_contact)``, so that one step corrects at most half the force
        error (a stiff first contact would otherwise make the loop diverge).
        """
        target = float(self.stress(t)) * float(self.area())
        k = max(self.k_servo, 2.0 * (dt / self.tau) * k_contact)
        dd = (dt / self.tau) * (target - force) / k
        lim = self.max_speed * dt
        return min(max(dd, -lim), lim), target


class ServoWall(RigidPlane):
    """A frictionless rigid wall held at a target mean stress, optionally switched to strain control.

    Parameters
    ----------
    name, point, normal
        As :class:`~fem_grains.solver.boundaries.platens.RigidPlane` (``normal`` points into the sample).
        A wall that starts inside a sphere is an InputError (from RigidPlane).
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

    state_fields = RigidPlane.state_fields + ("advance", "_switch_advance", "_target")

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

    def _motion(self, t: float) -> np.ndarray:
        return self.advance * self.normal

    def _servo_on(self, t: float) -> bool:
        s = self.servo
        return s is not None and (s.switch_time is None or t < s.switch_time)

    def prescribe(self, v, f, t, dt) -> None:
        """Move the wall for the step t -> t + dt (servo from the reaction at t, or prescribed)."""
        if self._servo_on(t):
            force = float(self._comm.allreduce(float(-self._reaction @ self.normal)))
            k_act = float(self._comm.allreduce(float(self.k[self.gap < 0].sum()) if len(self.k) else 0.0))
            dd, self._target = self.servo.step(force * self.force_factor, t, dt, k_act * self.force_factor)
            self.advance += dd
        else:
            if math.isnan(self._switch_advance):
                self._switch_advance = self.advance
            t0 = 0.0 if self.servo is None else self.servo.switch_time
            self.advance = self._switch_advance + float(self.displacement(t + dt)) - float(self.displacement(t0))

    def attach(self, solver) -> None:
        super().attach(solver)
        self._comm = solver.comm

    def area(self) -> float:
        return math.nan if self.servo is None else float(self.servo.area())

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
    the solver's ``symmetry`` too (:class:`~fem_grains.solver.time.explicit.Symmetry` ``(axis, value)``:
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

    def attach(self, solver) -> None:
        m = solver.model
        x0 = m.x0.reshape(-1, 3)[: m.n_owned]
        nodes = np.flatnonzero(np.abs(x0[:, self.axis] - self.value) <= self.tol * m.size())
        if solver.comm.allreduce(len(nodes)) == 0:
            raise InputError(f"mirror plane {self.name!r} ({'xyz'[self.axis]} = {self.value:.6e} m) holds no node")
        self.dofs = 3 * nodes + self.axis
        solver.free[self.dofs] = 0
        self._solver = solver
        self._comm = solver.comm
        self._static = 0.0
        self._r_prev = np.zeros(len(self.dofs))
        self._du_prev = np.zeros(len(self.dofs))
        self._t = solver.t

    def _loaded(self, t: float) -> bool:
        return self.stress is not None and (self.switch_time is None or t < self.switch_time)

    def force(self) -> float:
        """Compressive force (N) of the sample on the plane at the last step (global)."""
        return self.outward * self._static

    def mass(self) -> float:
        """Mass of the plate (its nodes' lumped mass, scaled if the model is), kg (global)."""
        return float(self._comm.allreduce(float(self._solver.mass[self.dofs].sum())))

    def prescribe(self, v, f, t, dt) -> None:
        """Velocity of the plane's dofs over [t, t + dt]: from its load (central difference) or prescribed."""
        sol = self._solver
        old = self.advance
        self._static = float(self._comm.allreduce(float(f[self.dofs].sum())))
        if self._loaded(t):
            self._target = float(self.stress(t)) * float(self._area())
            # M_p a_p = sum f_i + F_ext along +axis; the load pushes toward the sample (-outward)
            a_p = (self._static - self.outward * self._target) / self.mass()
            self._v += dt * a_p
            new = old - self.outward * self._v * dt
        else:
            if math.isnan(self._switch_advance):
                self._switch_advance = old
            t0 = 0.0 if self.stress is None else self.switch_time
            new = self._switch_advance + float(self.displacement(t + dt)) - float(self.displacement(t0))
            self._v = -self.outward * (new - old) / dt
        v_new = self._v
        mass = sol.mass[self.dofs]
        # support reaction R = M a - F on the driven dofs (a from the change of velocity), its
        # work by the trapezoid rule over the increment that ended at t (as PrescribedMotion);
        # under a load, sum R = F_ext exactly
        r = mass * (v_new - v[self.dofs]) / dt - f[self.dofs]
        self.work += 0.5 * float((r + self._r_prev) @ self._du_prev)
        self._r_prev, self._du_prev = r, np.full(len(self.dofs), v_new * dt)
        v[self.dofs] = v_new
        self.advance = new
        self._t = t + dt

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
