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
from fem_grains.solver.boundaries.rigid_core import rotation_matrix
from fem_grains.solver.boundaries.servo import ServoPlane
from fem_grains.solver.interaction import SolverView

__all__ = ["RollingPlane"]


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

    Notes
    -----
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
                 reach: float | None = None, mu: float = 0.0, tangential_scale: float = 1.0):
        super().__init__(name, point, normal, approach, t_approach, normal_force, k_servo, tau, None, bodies,
                         penalty_scale, reach, mu, tangential_scale, None)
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
        sdu = np.cross(d_rot, p - self._p_last) + (cr - self._creep_last) * tdir + (self._dn - self._dn_last) * n
        self.contact(u, f, p, n, sdu, d_rot)
        self.normal, self.tdir = n, tdir
        self._p_last, self._t_last = p, t
        self._roll_last, self._creep_last, self._dn_last = th, cr, self._dn
        self._measure(n, self._dn)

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
