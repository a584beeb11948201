"""A rigid core tied to a node set by penalty springs (App. B, Fig. B-3), as a solver Interaction.

The core is a rigid body tied to the nodes inside a sphere of radius ``r_core`` about its centre,
or to the nodes on a plane (a rigid "equator" plate), through which a displacement and a rotation
are imposed (kinematic mode: springs k_i (target_i - x_i)), or, in load mode, a force and a
moment distributed over the same nodes. Its ``work`` accumulator counts the work it does on the
system (trapezoid rule over each step), ``stored`` the energy of its springs, so the solver's
energy balance (Eq. 3-6) closes with them. SI units.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.solver.contact.penalty import penalty_stiffness
from fem_grains.solver.interaction import Interaction, SolverView

__all__ = ["RigidCore", "rotation_matrix"]


def rotation_matrix(theta: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix of the rotation vector ``theta`` (axis times angle, rad), Rodrigues."""
    th = np.asarray(theta, dtype=np.float64).reshape(3)
    a = float(np.linalg.norm(th))
    if a == 0.0:
        return np.eye(3)
    k = th / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)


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
        Tie stiffness k_i = s E_i V_i^(1/3) (the penalty s E_i A_i^2 / V_i of
        :func:`~fem_grains.solver.contact.penalty.penalty_stiffness` with A_i = V_i^(2/3)
        for interior nodes; s ~ 1-2: comparable with the element stiffness, so the stable step
        drops by about 1/sqrt(1 + s)).
    force_factor
        Symmetry multiplier of the reported force and moment.
    """

    hooks = ("apply", "stiffness", "record")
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

    def attach(self, view: SolverView) -> None:
        """Select the tied nodes, check the core fits its body, size the springs."""
        comm = view.comm
        x0 = view.x0.reshape(-1, 3)
        own = np.arange(view.n_owned)
        in_body = own if self.body is None else own[view.node_body[own] == self.body]
        if self.body is not None and comm.allreduce(len(in_body)) == 0:
            raise InputError(f"core {self.name!r}: body {self.body} is not in the model")
        size = view.size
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
        # the one penalty formula, with the area of the nodal volume's cube (interior nodes)
        self.k = penalty_stiffness(*view.penalty_geometry(self.nodes, surface=False), self.penalty_scale)
        n_glob = comm.allreduce(len(self.nodes))
        self._share = 1.0 / n_glob
        J = np.einsum("ij,ij->", self.R, self.R) * np.eye(3) - self.R.T @ self.R
        Jg = np.empty((3, 3))
        comm.Allreduce(np.ascontiguousarray(J), Jg, op=MPI.SUM)
        # a planar or collinear node set has a singular J about some axis: pseudo-inverse
        self._J_inv = np.linalg.pinv(Jg)
        self._t_last = view.t
        self._f_old = np.zeros((len(self.nodes), 3))
        self._target_old = self._target(view.t)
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
