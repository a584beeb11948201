"""Rigid flat platens: analytic planes in node-to-surface penalty contact with the bodies.

The contact law is the plane law of :mod:`fem_grains.solver.contact.node_to_surface` (penalty
normal force, optional Coulomb friction with an elastic stick predictor, ch. 3.2.3 and 4.2),
evaluated by one fused compiled pass over the candidate nodes
(:func:`~fem_grains.solver.contact.plane_contact_nodes`); with ``mu = 0`` (the default) the
platen is frictionless. Every plane boundary (servo platens, rolling platens, servo walls) goes
through :meth:`RigidPlane.contact`.

A platen is the plane through ``point + motion(t)`` with unit ``normal`` pointing toward the
bodies. The penalty of each surface node is scaled from the stiffness of the elements under it,
k_i = s E A_i^2 / V_i (A_i tributary surface area, V_i nodal volume; the LS-DYNA-style segment
stiffness, :func:`~fem_grains.solver.contact.penalty.penalty_stiffness`), so that
k_i / m_i = s E A_i^2 / (rho V_i^2) ~ s c^2 / h^2 stays comparable with the element
eigenfrequencies and the stable step can be reduced for it (Eq. 3-5).

Motions: :func:`linear_ramp` (constant speed) and :func:`smooth_ramp` (the smoothstep
3 s^2 - 2 s^3 of :func:`smoothstep`, zero speed at both ends: the quasi-static choice). SI units.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.contact.penalty import penalty_stiffness
from fem_grains.solver.contact.rigid import plane_contact_nodes
from fem_grains.solver.interaction import Interaction, SolverView

__all__ = ["RigidPlane", "linear_ramp", "smooth_ramp", "smoothstep"]


def smoothstep(s: float) -> float:
    """3 s^2 - 2 s^3 on [0, 1] (zero rate at both ends), clipped outside."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def linear_ramp(direction: npt.ArrayLike, distance: float, duration: float) -> Callable[[float], np.ndarray]:
    """Motion of constant speed: moves ``distance`` along ``direction`` in ``duration`` s."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    return lambda t: d * distance * min(max(t / duration, 0.0), 1.0)


def smooth_ramp(direction: npt.ArrayLike, distance: float, duration: float) -> Callable[[float], np.ndarray]:
    """Motion with zero velocity at both ends (smoothstep 3s^2 - 2s^3): the quasi-static choice."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)

    def motion(t: float) -> np.ndarray:
        return d * distance * smoothstep(t / duration)

    return motion


class RigidPlane(Interaction):
    """A rigid flat platen, frictionless or with Coulomb friction.

    Attributes
    ----------
    name
        Label used in histories (e.g. ``"top"``).
    point
        A point of the plane at t = 0, m.
    normal
        Normal pointing toward the bodies (normalised here).
    motion
        Displacement of the plane (3,) in m as a function of time (s); default: fixed.
    bodies
        Ids of the bodies it touches (default: all).
    penalty_scale
        Dimensionless s of the penalty k_i = s E A_i^2 / V_i.
    reach
        Only surface nodes whose initial gap is below ``reach`` (m) are candidates; default: the
        platen's largest travel plus a tenth of the model size.
    mu
        Coulomb friction coefficient (>= 0; 0: frictionless). The platen's tangential motion
        (the tangential part of ``motion``) drives the slip.
    tangential_scale
        Stick spring k_t = tangential_scale * k_n.
    spin
        Rotation angle (rad) of the platen about its normal through its current point, as a
        function of time (a twisting platen, ch. 4.2.4); the plane itself is unchanged, its
        material points move by ``d(angle) n x (x - point)`` (linearised), which drives the
        friction slip. Default: no spin.
    """

    hooks = ("apply", "stiffness", "record", "surface")
    state_fields = ("history_ft", "gap", "pressure_area", "_x_last", "_p_last", "_t_last", "_reaction", "_moment",
                    "_angle", "_n_active")

    def __init__(
        self,
        name: str,
        point: npt.ArrayLike,
        normal: npt.ArrayLike,
        motion: Callable[[float], np.ndarray] | None = None,
        bodies: list[int] | None = None,
        penalty_scale: float = 1.0,
        reach: float | None = None,
        mu: float = 0.0,
        tangential_scale: float = 1.0,
        spin: Callable[[float], float] | None = None,
    ):
        super().__init__()
        self.spin = spin
        if not (np.isfinite(mu) and mu >= 0):
            raise InputError(f"platen {name!r}: friction coefficient mu must be finite and >= 0, got {mu}")
        if not (np.isfinite(tangential_scale) and tangential_scale > 0):
            raise InputError(f"platen {name!r}: tangential_scale must be > 0, got {tangential_scale}")
        self.mu, self.tangential_scale = float(mu), float(tangential_scale)
        self.name, self.normal, self.motion, self.bodies = name, normal, motion, bodies
        self.penalty_scale, self.reach = penalty_scale, reach
        self.point = np.asarray(point, dtype=np.float64)
        n = np.asarray(self.normal, dtype=np.float64)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
            raise InputError(f"platen {self.name!r}: normal must be a non-zero 3-vector, got {self.normal}")
        if self.point.shape != (3,) or not np.all(np.isfinite(self.point)):
            raise InputError(f"platen {self.name!r}: point must be a finite 3-vector, got {self.point}")
        if not (self.penalty_scale > 0 and np.isfinite(self.penalty_scale)):
            raise InputError(f"platen {self.name!r}: penalty_scale must be > 0, got {self.penalty_scale}")
        self.normal = n / np.linalg.norm(n)
        if self.motion is None:
            self.motion = lambda t: np.zeros(3)

    def position(self, t: float) -> np.ndarray:
        """Current point of the plane."""
        return self.point + np.asarray(self.motion(t), dtype=np.float64)

    def attach(self, view: SolverView) -> None:
        """Select candidate surface nodes, compute their penalty stiffness and the force factor.

        The platen force is reported for the full (unreduced) model: each symmetry plane of the
        solver whose normal is perpendicular to the platen's normal mirrors part of its contact.
        """
        self.force_factor = float(2 ** sum(abs(self.normal[s.axis]) < 1e-12 for s in view.symmetry))
        x0 = view.x0.reshape(-1, 3)
        nodes = view.surface_nodes(self.bodies)
        gap0 = (x0[nodes] - self.point) @ self.normal
        size = view.size
        reach = self.reach if self.reach is not None else view.travel + 0.1 * size
        tol = -1e-9 * max(size, 1e-30)
        inside = gap0 < tol
        n_in = view.comm.allreduce(int(np.count_nonzero(inside)))
        if n_in:
            worst = view.comm.allreduce(float(-gap0.min()) if len(gap0) else 0.0, op=MPI.MAX)
            raise InputError(
                f"platen {self.name!r} starts inside the bodies: {n_in} surface node(s) behind it, "
                f"up to {worst:.3e} m deep"
            )
        self.nodes = nodes[gap0 < reach].astype(np.int32)
        self._view, self._reach = view, reach
        self.k = penalty_stiffness(*view.penalty_geometry(self.nodes), self.penalty_scale)
        self.gap = np.zeros(len(self.nodes))
        self.pressure_area = np.zeros(len(self.nodes))
        self._x0 = view.x0
        self._comm = view.comm
        self._t_last = view.t
        self._p_last = self.position(view.t)
        self._reaction = np.zeros(3)
        self._moment = np.zeros(3)
        self._angle = 0.0 if self.spin is None else float(self.spin(view.t))
        self._n_active = 0
        self.history_ft = np.zeros((len(self.nodes), 3))
        self._x_last = x0[self.nodes].copy()
        self._kt = self.tangential_scale * self.k
        #: spring energy released / created by surface rebuilds (erosion), J, this rank (:meth:`rebuild_surface`)
        self.rebuild_released = 0.0
        self.rebuild_created = 0.0

    def rebuild_surface(self) -> None:
        """Cells left the model (erosion): the candidate nodes are re-selected from the exterior
        of the remaining cells (hook ``"surface"``; collective), by the rule of :meth:`attach`
        (initial gap below the reach), so that newly exposed faces of fragments touch the platen.
        Nodes that remain keep their penalty and friction state; new ones start free, their
        penalty from the one law capped at the largest k / m before
        (:func:`~fem_grains.solver.contact.body_contact.carry_penalty`); the spring energy of a
        node that leaves while in contact is counted as dissipated (:attr:`rebuild_released`),
        and that of a new node that starts behind the plane (a spring nobody's work loaded) as
        negative dissipation (:attr:`rebuild_created`), so that the balance does not jump."""
        from fem_grains.solver.contact.body_contact import carry_penalty

        view = self._view
        x0 = view.x0.reshape(-1, 3)
        m3 = view.mass.reshape(-1, 3)
        k_old = self.penalty_nodes()[1]
        ratio = view.comm.allreduce(float(np.max(k_old / m3[self.nodes, 0])) if len(self.nodes) else 0.0, op=MPI.MAX)
        nodes = view.surface_nodes(self.bodies)
        gap0 = (x0[nodes] - self.point) @ self.normal
        new = nodes[gap0 < self._reach].astype(np.int32)
        old = self.nodes.astype(np.int64)
        lut = np.full(len(x0), -1, dtype=np.int64)
        lut[old] = np.arange(len(old))
        j = lut[new]
        was = j >= 0
        gone = np.setdiff1d(np.arange(len(old)), j[was])
        closed = gone[self.gap[gone] < 0.0]
        kt_old = self._kt[closed]
        released = float(np.sum(0.5 * self.k[closed] * self.gap[closed] ** 2)
                         + np.sum(0.5 * np.einsum("ij,ij->i", self.history_ft[closed], self.history_ft[closed]) / kt_old))
        k_law = penalty_stiffness(*view.penalty_geometry(new), self.penalty_scale)
        self.k = carry_penalty(old, self.k, new, k_law, ratio * m3[new, 0] / max(1.0, self.tangential_scale))
        self._kt = self.tangential_scale * self.k
        x_now = x0[new] + view.u.reshape(-1, 3)[new]
        hist, x_last = np.zeros((len(new), 3)), x_now.copy()
        gap = (x_now - self._p_last) @ self.normal
        area = np.zeros(len(new))
        hist[was], x_last[was] = self.history_ft[j[was]], self._x_last[j[was]]
        gap[was], area[was] = self.gap[j[was]], self.pressure_area[j[was]]
        self.nodes, self.history_ft, self._x_last, self.gap, self.pressure_area = new, hist, x_last, gap, area
        behind = ~was & (gap < 0.0)  # new nodes already behind the plane: their next step's spring energy
        created = float(np.sum(0.5 * self.k[behind] * gap[behind] ** 2))
        self.dissipated += released - created
        self.rebuild_released += released
        self.rebuild_created += created

    def state(self) -> dict[str, npt.NDArray | float]:
        """:meth:`Interaction.state` and the rebuild counters."""
        return dict(super().state(), rebuild_released=self.rebuild_released, rebuild_created=self.rebuild_created)

    def load_state(self, d) -> None:
        """:meth:`Interaction.load_state` and the rebuild counters (0 in a checkpoint without them)."""
        super().load_state(d)
        self.rebuild_released = float(d.get("rebuild_released", 0.0))
        self.rebuild_created = float(d.get("rebuild_created", 0.0))

    def stiffness_action(self, x: npt.NDArray, y: npt.NDArray) -> None:
        """y -= K_c x for the penalty springs of all candidate nodes (as if all were closed);
        with friction the stick springs k_t act in the tangential directions too."""
        if self.nodes is None or len(self.nodes) == 0:
            return
        xi = x.reshape(-1, 3)[self.nodes]
        xn = xi @ self.normal
        y3 = y.reshape(-1, 3)
        y3[self.nodes] -= (self.k * xn)[:, None] * self.normal
        if self.mu > 0:
            y3[self.nodes] -= self._kt[:, None] * (xi - xn[:, None] * self.normal)

    def penalty_nodes(self) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.float64]]:
        return self.nodes, (np.maximum(self.k, self._kt) if self.mu > 0 else self.k)

    def contact(self, u: npt.NDArray, f: npt.NDArray, p: npt.NDArray, n: npt.NDArray, sdu: npt.NDArray,
                d_rot: npt.NDArray) -> None:
        """The plane law at the plane through ``p`` with normal ``n``, whose material moved by
        ``sdu + d_rot x (x - p)`` over the step (translation at ``p`` and rotation increment,
        linearised): forces into ``f``, reaction and moment about ``p`` on the plane, gaps,
        normal forces, energies, and the work of the plane over the step (trapezoid)."""
        r_old, m_old = self._reaction, self._moment
        reaction, moment = np.empty(3), np.empty(3)
        # one compiled pass over the candidate nodes (no per-step input checks or temporaries)
        diss, stored, n_act = plane_contact_nodes(
            self._x0, u, self.nodes, self._x_last, p, n, sdu, d_rot, self.k, self._kt,
            self.mu, self.history_ft, f, self.gap, self.pressure_area, reaction, moment)
        self._reaction = reaction
        self._moment = moment
        self.stored = stored
        self.dissipated += diss
        self._n_active = int(n_act)
        # work done by the platen on the system: minus the force (and moment) on it along its
        # material's motion
        self.work += -0.5 * float((r_old + reaction) @ sdu)
        if d_rot.any():
            self.work += -0.5 * float((m_old + moment) @ d_rot)

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Add the contact forces at time t to ``f``; accumulate the platen's work (trapezoid)."""
        p = self.position(t)
        d_angle = 0.0
        if self.spin is not None:
            angle = float(self.spin(t))
            d_angle = angle - self._angle
            self._angle = angle
        self.contact(u, f, p, self.normal, p - self._p_last, d_angle * self.normal)
        self._p_last = p
        self._t_last = t

    def n_active(self) -> int:
        return self._n_active

    def record(self, comm) -> dict[str, float]:
        r = np.empty(3)
        comm.Allreduce(self._reaction, r, op=MPI.SUM)
        x = self._p_last
        gap = comm.allreduce(float(self.gap.min()) if len(self.gap) else np.inf, op=MPI.MIN)
        out = {
            # compressive force on the platen for the full model (symmetry accounted for)
            f"{self.name}_force": float(-r @ self.normal) * self.force_factor,
            f"{self.name}_disp": float((x - self.point) @ self.normal),  # advance toward the bodies
            f"{self.name}_min_gap": gap,
        }
        if self.mu > 0:
            m = np.empty(3)
            comm.Allreduce(self._moment, m, op=MPI.SUM)
            rt = r - (r @ self.normal) * self.normal
            d = x - self.point
            for k, c in enumerate("xyz"):
                # tangential force on the platen and its moment about the platen point (this model)
                out[f"{self.name}_tforce_{c}"] = float(rt[k])
                out[f"{self.name}_moment_{c}"] = float(m[k])
                out[f"{self.name}_tdisp_{c}"] = float(d[k] - (d @ self.normal) * self.normal[k])
            out[f"{self.name}_spin"] = self._angle
        return out
