"""Kinematic drivers of the thesis's contact tests (ch. 4.2, App. B), as solver Interactions.

* :class:`RigidCore` -- a rigid body tied by penalty springs to the nodes inside a sphere of
  radius ``r_core`` (App. B, Fig. B-3), or to the nodes on a plane (a rigid "equator" plate),
  through which a displacement and a rotation are imposed; or, in load mode, a force and a
  moment distributed over the same nodes.
* :class:`ServoPlane` -- a rigid platen moved toward the body by a prescribed approach first
  (displacement control), then held at a constant normal force by a servo, while its tangential
  displacement is imposed (Mindlin tangential loading, Eq. 4-3).
* :class:`BodyForce` -- a uniform acceleration field (gravity) on the bodies.

Every driver's ``work`` accumulator counts the work it does on the system (trapezoid rule over
each step), ``stored`` the energy of its penalty springs, so the solver's energy balance
(Eq. 3-6) closes with them.
"""

from __future__ import annotations

from collections.abc import Callable

import dolfinx.la
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.interaction import Interaction
from fem_grains.solver.contact.rigid import rigid_plane_contact
from fem_grains.solver.boundaries.platens import RigidPlane

__all__ = ["RigidCore", "ServoPlane", "RollingPlane", "BodyForce", "rotation_matrix", "smoothstep"]


def smoothstep(s: float) -> float:
    """3 s^2 - 2 s^3 on [0, 1] (zero rate at both ends), clipped outside."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def rotation_matrix(theta: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix of the rotation vector ``theta`` (axis times angle, rad), Rodrigues."""
    th = np.asarray(theta, dtype=np.float64).reshape(3)
    a = float(np.linalg.norm(th))
    if a == 0.0:
        return np.eye(3)
    k = th / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)


def _node_tie_stiffness(model, nodes: npt.NDArray) -> npt.NDArray:
    """E_i h_i with h_i = V_i^(1/3) (V_i nodal volume, E_i volume-weighted modulus), per node."""
    n_local = len(model.x0) // 3
    e_cell = np.array([m.E for m in model.materials])[model.mat]
    acc = model.new_vector()
    a3 = acc.array.reshape(-1, 3)
    a3[:, 0] = np.bincount(model.cells.ravel(), np.repeat(model.vol / 4.0, 4), minlength=n_local)
    a3[:, 1] = np.bincount(model.cells.ravel(), np.repeat(e_cell * model.vol / 4.0, 4), minlength=n_local)
    acc.scatter_reverse(dolfinx.la.InsertMode.add)
    acc.scatter_forward()
    v, ev = a3[nodes, 0], a3[nodes, 1]
    return (ev / v) * np.cbrt(v)


class RigidCore(Interaction):
    """A rigid core tied to a node set by penalty springs (App. B, Fig. B-3).

    Parameters
    ----------
    name
        Label; history columns ``<name>_force_{x,y,z}``, ``<name>_moment_{x,y,z}`` (force and
        moment that the core exerts on the body, about ``center``, times ``force_factor``),
        ``<name>_disp_{x,y,z}``, ``<name>_angle`` (|rotation vector|, rad) and
        ``<name>_rotation_{x,y,z}``.
    center
        Centre of the core (and of the rotation), m.
    r_core
        Radius of the core: the nodes with |X - center| <= r_core are tied. Must be smaller than
        the body's outer radius about ``center`` (InputError otherwise).
    body
        Body whose nodes are tied (default all).
    plane
        ``(axis, value)``: tie the nodes on the plane X[axis] = value instead of a ball (a rigid
        plate glued to a flat face, e.g. the equator of a hemisphere).
    translation, rotation
        Functions of time giving the core's displacement (3,) in m and rotation vector (3,) in
        rad (kinematic mode). Default: at rest.
    force, moment
        Functions of time giving the force (3,) in N and moment (3,) in N m about ``center``
        applied to the tied nodes (load mode: no springs; force shared equally, the moment as
        f_i = (J^-1 M) x r_i with J = sum(|r_i|^2 I - r_i r_i^T)). Exclusive with the kinematic
        arguments.
    components
        Components tied in kinematic mode (default all three).
    finite_rotation
        Use the exact rotation (Rodrigues) for the target positions; default False: the
        linearised rotation ``theta x r``, consistent with the small-strain solver (a finite
        rotation of angle b strains a small-strain body by about b^2 / 2).
    penalty_scale
        Tie stiffness k_i = s E_i V_i^(1/3) (s ~ 1-2: comparable with the element stiffness, so
        the stable step drops by about 1/sqrt(1 + s)).
    force_factor
        Symmetry multiplier of the reported force and moment.
    """

    state_fields = ("_t_last", "_f_old", "_target_old", "_u_old", "_reaction", "_react_moment")

    def __init__(
        self,
        name: str,
        center: npt.ArrayLike,
        r_core: float | None = None,
        body: int | None = None,
        plane: tuple[int, float] | None = None,
        translation: Callable[[float], np.ndarray] | None = None,
        rotation: Callable[[float], np.ndarray] | None = None,
        force: Callable[[float], np.ndarray] | None = None,
        moment: Callable[[float], np.ndarray] | None = None,
        components: tuple[int, ...] = (0, 1, 2),
        penalty_scale: float = 2.0,
        force_factor: float = 1.0,
        finite_rotation: bool = False,
    ):
        super().__init__()
        self.name = name
        self.finite_rotation = bool(finite_rotation)
        self.center = np.asarray(center, dtype=np.float64).reshape(-1)
        if self.center.shape != (3,) or not np.all(np.isfinite(self.center)):
            raise InputError(f"core {name!r}: center must be a finite 3-vector, got {center}")
        if (r_core is None) == (plane is None):
            raise InputError(f"core {name!r}: give exactly one of r_core (a ball) or plane (axis, value)")
        if r_core is not None and not (np.isfinite(r_core) and r_core > 0):
            raise InputError(f"core {name!r}: r_core must be > 0, got {r_core}")
        self.load_mode = force is not None or moment is not None
        if self.load_mode and (translation is not None or rotation is not None):
            raise InputError(f"core {name!r}: give either a motion (translation/rotation) or a load (force/moment)")
        if not (np.isfinite(penalty_scale) and penalty_scale > 0):
            raise InputError(f"core {name!r}: penalty_scale must be > 0, got {penalty_scale}")
        comps = tuple(int(c) for c in components)
        if not comps or any(c not in (0, 1, 2) for c in comps):
            raise InputError(f"core {name!r}: components must be a subset of (0, 1, 2), got {components}")
        self.r_core, self.body, self.plane = r_core, body, plane
        zero = lambda t: np.zeros(3)  # noqa: E731
        self.translation = translation or zero
        self.rotation = rotation or zero
        self.force = force or zero
        self.moment = moment or zero
        self.mask = np.zeros(3)
        self.mask[list(comps)] = 1.0
        self.penalty_scale = float(penalty_scale)
        self.force_factor = float(force_factor)

    def attach(self, solver) -> None:
        """Select the tied nodes, check the core fits its body, size the springs."""
        model = solver.model
        comm = model.comm
        x0 = model.x0.reshape(-1, 3)
        own = np.arange(model.n_owned)
        in_body = own if self.body is None else own[model.node_body[own] == self.body]
        if self.body is not None and comm.allreduce(len(in_body)) == 0:
            raise InputError(f"core {self.name!r}: body {self.body} is not in the model")
        size = model.size()
        r = np.linalg.norm(x0[in_body] - self.center, axis=1)
        if self.plane is not None:
            axis, value = self.plane
            sel = in_body[np.abs(x0[in_body, int(axis)] - value) <= 1e-9 * size]
        else:
            r_out = comm.allreduce(float(r.max()) if len(r) else 0.0, op=MPI.MAX)
            if self.r_core >= r_out:
                raise InputError(f"core {self.name!r}: r_core = {self.r_core:.4g} m is not smaller than its "
                                 f"body's outer radius {r_out:.4g} m about the core centre")
            sel = in_body[r <= self.r_core * (1 + 1e-12)]
        if comm.allreduce(len(sel)) == 0:
            raise InputError(f"core {self.name!r}: no node inside the core (r_core too small for the mesh?)")
        self.nodes = sel.astype(np.int32)
        self.X = x0[self.nodes].copy()
        self.R = self.X - self.center
        self.k = self.penalty_scale * _node_tie_stiffness(model, self.nodes)
        n_glob = comm.allreduce(len(self.nodes))
        self._share = 1.0 / n_glob
        J = np.einsum("ij,ij->", self.R, self.R) * np.eye(3) - self.R.T @ self.R
        Jg = np.empty((3, 3))
        comm.Allreduce(np.ascontiguousarray(J), Jg, op=MPI.SUM)
        # a planar or collinear node set has a singular J about some axis: pseudo-inverse
        self._J_inv = np.linalg.pinv(Jg)
        self._t_last = solver.t
        self._f_old = np.zeros((len(self.nodes), 3))
        self._target_old = self._target(solver.t)
        self._u_old = np.zeros((len(self.nodes), 3))
        self._reaction = np.zeros(3)
        self._react_moment = np.zeros(3)

    def _target(self, t: float) -> np.ndarray:
        th = np.asarray(self.rotation(t), dtype=np.float64)
        d = self.center + np.asarray(self.translation(t), dtype=np.float64)
        if self.finite_rotation:
            return d + self.R @ rotation_matrix(th).T
        return d + self.R + np.cross(th, self.R)

    def penalty_nodes(self) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.float64]]:
        """None: the tie springs enter the stable step through :meth:`stiffness_action` only.
        Contact mass scaling at tied nodes would make a moving core heavy (its rigid-body
        inertia then loads the body dynamically), so the step is reduced instead."""
        return np.zeros(0, np.int32), np.zeros(0)

    def stiffness_action(self, x: npt.NDArray, y: npt.NDArray) -> None:
        if self.load_mode or len(self.nodes) == 0:
            return
        y.reshape(-1, 3)[self.nodes] -= self.k[:, None] * self.mask * x.reshape(-1, 3)[self.nodes]

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Spring (or load) forces on the tied nodes; work of the core over the step."""
        u3 = u.reshape(-1, 3)[self.nodes]
        x = self.X + u3
        if self.load_mode:
            M = self._J_inv @ np.asarray(self.moment(t), dtype=np.float64)
            fi = self._share * np.asarray(self.force(t), dtype=np.float64) + np.cross(M, self.R)
            fi = np.broadcast_to(fi, x.shape).copy()
            self.work += 0.5 * float(np.sum((self._f_old + fi) * (u3 - self._u_old)))
            self._u_old = u3.copy()
        else:
            tgt = self._target(t)
            d = (tgt - x) * self.mask
            fi = self.k[:, None] * d
            self.stored = 0.5 * float(np.sum(self.k[:, None] * d * d))
            self.work += 0.5 * float(np.sum((self._f_old + fi) * (tgt - self._target_old)))
            self._target_old = tgt
        f.reshape(-1, 3)[self.nodes] += fi
        self._f_old = fi
        self._reaction = fi.sum(axis=0)
        self._react_moment = np.cross(x - self.center, fi).sum(axis=0)
        self._t_last = t

    def record(self, comm) -> dict[str, float]:
        g = np.empty(6)
        comm.Allreduce(np.concatenate([self._reaction, self._react_moment]), g, op=MPI.SUM)
        g *= self.force_factor
        d = np.asarray(self.translation(self._t_last), dtype=np.float64)
        th = np.asarray(self.rotation(self._t_last), dtype=np.float64)
        out = {}
        for k, c in enumerate("xyz"):
            out[f"{self.name}_force_{c}"] = float(g[k])
            out[f"{self.name}_moment_{c}"] = float(g[3 + k])
            out[f"{self.name}_disp_{c}"] = float(d[k])
            out[f"{self.name}_rotation_{c}"] = float(th[k])
        out[f"{self.name}_angle"] = float(np.linalg.norm(th))
        return out


class ServoPlane(RigidPlane):
    """A rigid platen: prescribed approach, then constant normal force, with tangential motion.

    Phase 1 (``0 <= t <= t_approach``): the platen advances along its normal by
    ``approach * smoothstep(t / t_approach)`` (displacement control). Phase 2: a servo moves it
    along the normal so that its compressive force follows ``normal_force(t)``:
    ``d_n += (dt / tau) (F_target - F) / k_servo`` each step (a first-order relaxation of time
    constant ``tau`` when ``k_servo`` is the contact's normal stiffness). The tangential
    displacement ``tangential(t)`` (a 3-vector; its normal part is ignored) is imposed
    throughout; with ``mu > 0`` it drags the body through friction.

    Parameters
    ----------
    name, point, normal, bodies, penalty_scale, reach, mu, tangential_scale, spin
        As for :class:`~fem_grains.solver.boundaries.platens.RigidPlane` (``spin``: a twist of the platen
        about its normal).
    approach
        Phase-1 advance toward the body, m (e.g. the Hertz approach of the target force).
    t_approach
        Duration of phase 1, s.
    normal_force
        Target compressive force of the full model (N) as a function of time, for t > t_approach;
        a number means a constant.
    k_servo
        Normal stiffness used by the servo (N/m), e.g. the Hertz tangent 3 F / (2 delta).
    tau
        Servo time constant, s (several wave transit times for a quasi-static run).
    tangential
        Tangential platen displacement (3,) in m as a function of time; default none.
    """

    state_fields = RigidPlane.state_fields + ("_dn", "_last_force")

    def __init__(self, name, point, normal, approach: float, t_approach: float,
                 normal_force: float | Callable[[float], float], k_servo: float, tau: float,
                 tangential: Callable[[float], np.ndarray] | None = None, bodies=None,
                 penalty_scale: float = 1.0, reach: float | None = None, mu: float = 0.0,
                 tangential_scale: float = 1.0, spin: Callable[[float], float] | None = None):
        super().__init__(name, point, normal, None, bodies, penalty_scale, reach, mu, tangential_scale, spin)
        for label, v in (("approach", approach), ("t_approach", t_approach), ("k_servo", k_servo), ("tau", tau)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"servo platen {name!r}: {label} must be > 0, got {v}")
        self.approach, self.t_approach = float(approach), float(t_approach)
        self.k_servo, self.tau = float(k_servo), float(tau)
        self.normal_force = normal_force if callable(normal_force) else (lambda t, F=float(normal_force): F)
        self.tangential = tangential or (lambda t: np.zeros(3))
        self._dn = 0.0
        self._last_force = 0.0
        self.motion = self._motion

    def _motion(self, t: float) -> np.ndarray:
        tan = np.asarray(self.tangential(t), dtype=np.float64)
        tan = tan - (tan @ self.normal) * self.normal
        return tan + self._dn * self.normal

    def attach(self, solver) -> None:
        super().attach(solver)
        self._comm = solver.comm

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Update the normal position (ramp or servo), then apply the platen contact."""
        if t <= self.t_approach:
            self._dn = self.approach * smoothstep(t / self.t_approach)
        else:
            # the servo reads the force of the previous step (one global reduction per step)
            err = float(self.normal_force(t)) - self._last_force
            self._dn += (dt / self.tau) * err / self.k_servo
        super().apply(u, f, t, dt)
        self._last_force = self._comm.allreduce(float(-self._reaction @ self.normal)) * self.force_factor


class BodyForce(Interaction):
    """A uniform acceleration field (e.g. gravity) on the physical lumped mass of the bodies.

    Parameters
    ----------
    name
        Label.
    acceleration
        (3,) m/s^2, or a function of time giving it.
    bodies
        Bodies it acts on (default all).
    """

    state_fields = ("_f_old", "_u_old")

    def __init__(self, name: str, acceleration, bodies: list[int] | None = None):
        super().__init__()
        self.name = name
        if callable(acceleration):
            self.acc = acceleration
        else:
            a = np.asarray(acceleration, dtype=np.float64).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise InputError(f"body force {name!r}: acceleration must be a finite 3-vector, got {acceleration}")
            self.acc = lambda t, a=a: a
        self.bodies = bodies

    def attach(self, solver) -> None:
        model = solver.model
        own = np.arange(model.n_owned)
        if self.bodies is not None:
            own = own[np.isin(model.node_body[own], self.bodies)]
        self.nodes = own
        self.m = model.mass.reshape(-1, 3)[own, 0].copy()
        self._f_old = np.zeros(3)
        self._u_old = np.zeros((len(own), 3))

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        a = np.asarray(self.acc(t), dtype=np.float64)
        u3 = u.reshape(-1, 3)[self.nodes]
        f.reshape(-1, 3)[self.nodes] += self.m[:, None] * a
        # work = sum m_i (a_old + a) / 2 . du_i
        self.work += float(((0.5 * (self._f_old + a)) * (self.m[:, None] * (u3 - self._u_old))).sum())
        self._f_old = a
        self._u_old = u3.copy()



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

    state_fields = ServoPlane.state_fields + ("normal", "tdir", "_roll_last", "_creep_last", "_dn_last", "_f_nodes")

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

    def attach(self, solver) -> None:
        super().attach(solver)
        self._roll_last = float(self.roll(solver.t))
        self._creep_last = float(self.creep(solver.t))
        self._dn_last = self._dn
        self._f_nodes = np.zeros((len(self.nodes), 3))

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Servo the advance, roll the plane, apply the frictional contact; work per node."""
        if t <= self.t_approach:
            self._dn = self.approach * smoothstep(t / self.t_approach)
        else:
            err = float(self.normal_force(t)) - self._last_force
            self._dn += (dt / self.tau) * err / self.k_servo
        n, p, tdir = self.frame(t, self._dn)
        th, cr = float(self.roll(t)), float(self.creep(t))
        x = self._x0.reshape(-1, 3)[self.nodes] + u.reshape(-1, 3)[self.nodes]
        du = x - self._x_last
        # material motion of the plane under each node: turn about the old contact point (pure
        # rolling), creep along the rolling direction, servo advance along the normal
        plane_du = ((th - self._roll_last) * np.cross(self.axis, x - self._p_last)
                    + (cr - self._creep_last) * tdir + (self._dn - self._dn_last) * n)
        forces = np.zeros_like(x)
        res = rigid_plane_contact(x, du, p, n, self.k, self.mu, self.history_ft, plane_du=plane_du,
                                  k_t=self._kt, forces=forces, moment_point=self.center)
        f.reshape(-1, 3)[self.nodes] += forces
        self.normal, self.tdir = n, tdir
        self.gap[:] = (x - p) @ n if len(x) else 0.0
        self.pressure_area[:] = res.fn
        self._reaction, self._moment = res.reaction, res.reaction_moment
        self.stored = res.stored_energy
        self.dissipated += res.dissipation
        self._n_active = int(np.count_nonzero(res.active))
        # work of the platen on the bodies: nodal force along the plane's material motion (trapezoid)
        self.work += 0.5 * float(np.sum((self._f_nodes + forces) * plane_du))
        self._f_nodes = forces
        self._x_last, self._p_last, self._t_last = x, p, t
        self._roll_last, self._creep_last, self._dn_last = th, cr, self._dn
        self._last_force = self._comm.allreduce(float(-self._reaction @ n)) * self.force_factor

    def record(self, comm) -> dict[str, float]:
        r, m = np.empty(3), np.empty(3)
        comm.Allreduce(self._reaction, r, op=MPI.SUM)
        comm.Allreduce(self._moment, m, op=MPI.SUM)
        gap = comm.allreduce(float(self.gap.min()) if len(self.gap) else np.inf, op=MPI.MIN)
        ff = self.force_factor
        m_contact = m - np.cross(self._p_last - self.center, r)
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
