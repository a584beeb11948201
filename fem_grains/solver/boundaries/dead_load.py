"""A rigid piston under a dead load: a platen with its own mass, free to move along its normal.

App. A seats the sample under a piston of about 0.7 kPa and reads the sample height from its
position. The piston is a :class:`~fem_grains.solver.boundaries.platens.RigidPlane` (the same
penalty law and friction) whose position s along its normal n (pointing to the bodies) obeys

    M s'' = F + r . n - c M s'

with M its mass, F the dead load (N, pushing toward the bodies: its weight and what it carries),
r the force of the bodies on it (r . n < 0 when they push back) and c an optional
mass-proportional damping (1/s). It is advanced with the solver's central difference and step:
at time t_n the contact force at s_n gives a_n, then v_{n+1/2} = ((1 - c dt/2) v_{n-1/2} + dt a_n)
/ (1 + c dt/2) and s_{n+1} = s_n + dt v_{n+1/2} (Eqs. 3-2, 3-3). A second evaluation at the same
time (a new ``run`` call) does not advance it. Stability needs the piston on its contact springs
slower than the step: dt sqrt(sum k_i / M) < 2, checked (with every candidate spring closed) at
the first evaluation, before any step.

Energy: its ``work`` is that of a platen (the contact forces along the piston's motion, on the
bodies); ``NAME_load_work`` (F times its travel) and ``NAME_kinetic`` (1/2 M s'^2) are in its
history, so that W_load = W_platen + E_K,piston + damping of the piston. SI units.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.boundaries.platens import RigidPlane

__all__ = ["DeadLoadPiston"]


class DeadLoadPiston(RigidPlane):
    """A rigid plane of mass ``mass`` pushed toward the bodies by the constant force ``load``.

    Parameters
    ----------
    name, point, normal
        As for :class:`~fem_grains.solver.boundaries.platens.RigidPlane` (``normal`` toward the
        bodies, the direction of the load).
    load
        Dead load F (> 0), N.
    mass
        Piston mass M (> 0), kg.
    damping
        Mass-proportional damping c of the piston's motion, 1/s (>= 0).
    mu, penalty_scale, tangential_scale, bodies, reach
        As for RigidPlane.
    held
        Start parked (fixed where it is, no dynamics) until :meth:`release` (e.g. while the
        grains are poured below it).

    Raises
    ------
    InputError
        A load or mass that is not > 0, a negative damping.
    """

    state_fields = RigidPlane.state_fields + ("s", "s_dot", "_t_advanced", "load_work", "held")
    step_collectives = ("allreduce of the force of the bodies on the piston (3 doubles)",)

    def __init__(self, name: str, point: npt.ArrayLike, normal: npt.ArrayLike, load: float, mass: float,
                 damping: float = 0.0, mu: float = 0.0, penalty_scale: float = 1.0, tangential_scale: float = 1.0,
                 bodies: list[int] | None = None, reach: float | None = None, held: bool = False):
        for what, v in (("load", load), ("mass", mass)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"piston {name!r}: the {what} must be > 0, got {v}")
        if not (np.isfinite(damping) and damping >= 0):
            raise InputError(f"piston {name!r}: damping must be >= 0, got {damping}")
        super().__init__(name, point, normal, motion=self._displacement, bodies=bodies, penalty_scale=penalty_scale,
                         reach=reach, mu=mu, tangential_scale=tangential_scale)
        self.load, self.mass, self.damping = float(load), float(mass), float(damping)
        self.s = 0.0
        self.s_dot = 0.0
        self.load_work = 0.0
        self._t_advanced = -np.inf
        self._checked = False
        self.held = bool(held)

    def _displacement(self, t: float) -> np.ndarray:
        return self.s * self.normal

    def attach(self, view) -> None:
        super().attach(view)
        self._t_advanced = -np.inf

    def _check_stable(self, dt: float) -> None:
        k_sum = self._comm.allreduce(float(self.k.sum()), op=MPI.SUM)
        omega = np.sqrt(k_sum / self.mass)
        if dt * omega >= 1.8:
            m_min = k_sum * (dt / 1.8) ** 2
            raise InputError(f"piston {self.name!r}: a mass of {self.mass:.4g} kg on its contact springs "
                             f"(sum k = {k_sum:.4g} N/m) is unstable with the step {dt:.4g} s; give it a mass of "
                             f"at least {m_min:.4g} kg")
        self._checked = True

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Contact at the current position s_n, then (once per time) the piston's own step."""
        if not self._checked:
            self._check_stable(dt)
        super().apply(u, f, t, dt)
        if t <= self._t_advanced or self.held:
            return
        r = np.empty(3)
        self._comm.Allreduce(self._reaction, r, op=MPI.SUM)
        a = (self.load + float(r @ self.normal) * self.force_factor) / self.mass
        c1, c2 = 1.0 - 0.5 * self.damping * dt, 1.0 / (1.0 + 0.5 * self.damping * dt)
        self.s_dot = (c1 * self.s_dot + dt * a) * c2
        ds = dt * self.s_dot
        self.s += ds
        self.load_work += self.load * ds
        self._t_advanced = t

    def release(self, point: npt.ArrayLike) -> None:
        """Move the parked piston (at rest) so that its plane passes through ``point`` and let it
        go: from the next step it moves under its load. Call it between ``run`` calls, on every
        rank with the same point."""
        self.s = float((np.asarray(point, dtype=np.float64) - self.point) @ self.normal)
        self.s_dot = 0.0
        self.held = False

    def record(self, comm) -> dict[str, float]:
        out = super().record(comm)
        out[f"{self.name}_position"] = float(self.position(self._t_last) @ self.normal)
        out[f"{self.name}_kinetic"] = 0.5 * self.mass * self.s_dot**2
        out[f"{self.name}_load_work"] = self.load_work
        return out
