"""Prescribed displacement of a node set: the kinematic boundary condition of the explicit loop.

The driven dofs are taken out of the dynamics; before each update their velocity is set to the
displacement increment over the step, and the support reaction R = M a - F (the force the support
exerts on the bodies) and its trapezoidal work enter the energy ledger (Eq. 3-6). SI units.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.solver.interaction import Interaction, SolverView

__all__ = ["PrescribedMotion"]


class PrescribedMotion(Interaction):
    """Prescribed displacement of a node set (kinematic: the dofs are taken out of the dynamics).

    Parameters
    ----------
    name
        Label (history columns ``<name>_reaction_x`` ..., the force the support exerts on the
        bodies, and ``<name>_disp_x`` ...).
    select
        ``select(x0) -> bool mask`` over reference node coordinates (n, 3), m.
    displacement
        ``displacement(t) -> (3,)`` imposed displacement (m) at time t (s).
    components
        Which components are imposed (the others stay free).
    """

    hooks = ("prescribe", "record")
    state_fields = ("_reaction", "_r_prev", "_du_prev", "_t")

    def __init__(self, name: str, select, displacement, components: tuple[int, ...] = (0, 1, 2)):
        super().__init__()
        self.name, self.select, self.displacement = name, select, displacement
        self.components = tuple(int(c) for c in components)
        if not self.components or any(c not in (0, 1, 2) for c in self.components):
            raise InputError(f"{name}: components must be a non-empty subset of (0, 1, 2), got {components}")

    def attach(self, view: SolverView) -> None:
        x0 = view.x0.reshape(-1, 3)[: view.n_owned]
        nodes = np.flatnonzero(np.asarray(self.select(x0), dtype=bool))
        if view.comm.allreduce(len(nodes)) == 0:
            raise InputError(f"prescribed motion {self.name!r} selects no node")
        comp = np.array(self.components)
        self.dofs = (3 * nodes[:, None] + comp[None, :]).ravel()
        self._comp_of_dof = np.tile(comp, len(nodes))
        self._view = view
        self._reaction = np.zeros(3)
        self._r_prev = np.zeros(len(self.dofs))
        self._du_prev = np.zeros(len(self.dofs))
        self._t = view.t

    def constrained_dofs(self) -> npt.NDArray[np.int64]:
        """The imposed components of the selected nodes."""
        return self.dofs

    def prescribe(self, f, t, dt) -> npt.NDArray[np.float64]:
        d_old = np.asarray(self.displacement(t), dtype=np.float64)
        d_new = np.asarray(self.displacement(t + dt), dtype=np.float64)
        v_new = ((d_new - d_old) / dt)[self._comp_of_dof]
        mass = self._view.mass[self.dofs]
        # support reaction R = M a - F on the driven dofs (a from the change of velocity)
        r = mass * (v_new - self._view.v[self.dofs]) / dt - f[self.dofs]
        # trapezoidal work over the increment that ended at t (the reaction at its both ends)
        self.work += 0.5 * float((r + self._r_prev) @ self._du_prev)
        self._r_prev, self._du_prev = r, v_new * dt
        self._reaction = np.bincount(self._comp_of_dof, r, minlength=3)
        self._t = t + dt
        return v_new

    def record(self, comm) -> dict[str, float]:
        r = np.empty(3)
        comm.Allreduce(self._reaction, r)
        d = np.asarray(self.displacement(self._t), dtype=np.float64)
        out = {}
        for c, ax in enumerate("xyz"):
            out[f"{self.name}_reaction_{ax}"] = float(r[c])
            out[f"{self.name}_disp_{ax}"] = float(d[c])
        return out
