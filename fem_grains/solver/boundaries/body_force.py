"""A uniform acceleration field (gravity) on the bodies, as a solver Interaction.

The force on node i is m_i a(t) with m_i its physical lumped mass (mass added by mass scaling
carries no weight); its ``work`` is sum_i m_i (a_old + a) / 2 . du_i per step (trapezoid), for
the energy balance (Eq. 3-6): for a constant field (gravity) the trapezoid is exact, the work is
minus the change of potential energy, sum_i m_i g . u_i. Its history columns are ``NAME_work``
(J, global) and ``NAME_weight_x/y/z`` (sum m_i a, N).

With the central-difference update (Eqs. 3-2, 3-3) a free body under a constant acceleration a
starting from u = 0 and v^{-1/2} = 0 moves exactly (to round-off) by u_n = a dt^2 n (n + 1) / 2,
the trajectory a t^2 / 2 + (a dt / 2) t of a body whose velocity at t = -dt/2 is zero
(tests/solver/boundaries/test_body_force.py). SI units.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from mpi4py import MPI
from numba import njit

from fem_grains.errors import InputError
from fem_grains.solver.interaction import Interaction, SolverView

__all__ = ["BodyForce"]


@njit(cache=True, nogil=True)
def _body_force(u, f, nodes, m, a, a_old, u_old):  # pragma: no cover - compiled
    """f_i += m_i a at the nodes; returns the work sum m_i (a_old + a) / 2 . (u_i - u_old_i) and
    stores u_i in u_old (one fused pass)."""
    w = 0.0
    for k in range(nodes.shape[0]):
        j = 3 * nodes[k]
        for d in range(3):
            f[j + d] += m[k] * a[d]
            w += 0.5 * (a_old[d] + a[d]) * m[k] * (u[j + d] - u_old[k, d])
            u_old[k, d] = u[j + d]
    return w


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

    hooks = ("apply", "record")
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

    def attach(self, view: SolverView) -> None:
        own = np.arange(view.n_owned)
        if self.bodies is not None:
            own = own[np.isin(view.node_body[own], self.bodies)]
        self.nodes = own.astype(np.int64)
        # the physical lumped mass (before any mass scaling: the view's mass at attach)
        self.m = view.mass.reshape(-1, 3)[own, 0].copy()
        self._f_old = np.zeros(3)
        self._u_old = np.zeros((len(own), 3))

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        a = np.ascontiguousarray(self.acc(t), dtype=np.float64).reshape(3)
        # work = sum m_i (a_old + a) / 2 . du_i
        self.work += _body_force(u, f, self.nodes, self.m, a, self._f_old, self._u_old)
        self._f_old = a

    def record(self, comm) -> dict[str, float]:
        """``NAME_work`` (J) and the total force ``NAME_weight_x/y/z`` (N) now, global values."""
        local = np.concatenate([[self.work], self.m.sum() * np.asarray(self._f_old, dtype=np.float64)])
        glob = np.empty(4)
        comm.Allreduce(local, glob, op=MPI.SUM)
        out = {f"{self.name}_work": float(glob[0])}
        out.update({f"{self.name}_weight_{c}": float(glob[1 + k]) for k, c in enumerate("xyz")})
        return out
