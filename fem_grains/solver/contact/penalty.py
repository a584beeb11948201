"""The penalty contact law: normal penalty force with Coulomb friction, and its stiffness.

The law on one contact (slave node s, closest point q on the master, unit outward normal n of
the master; the thesis's "hard contact" regularised by a penalty, with "Coulomb friction in the
tangential direction", ch. 3.2.3 and 4.2):

* gap ``g = (x_s - q) . n``; the contact is active when ``g < 0``;
* normal force on the slave ``fn = k_n (-g)`` (penalty, ``k_n`` per slave node [N/m]);
* tangential force from :mod:`fem_grains.solver.contact.friction` (stick predictor with ``k_t``,
  return to ``|ft| <= mu fn``, the sliding limit mu F_N of Eq. 4-3) on the tangential part of the
  slip increment of the slave relative to the master, with the previous tangential force first
  transported into the current tangent plane;
* the force ``f = fn n + ft`` acts on the slave (the master takes ``-f``); these forces enter
  Eq. 3-1 as F_c.  The stored penalty energy is ``k_n g^2 / 2 + |ft|^2 / (2 k_t)``.

:func:`contact_law_one` and :func:`penalty_energy_one` are the compiled law on one contact,
inlined into the deformable (:mod:`~fem_grains.solver.contact.node_to_surface`) and rigid
(:mod:`~fem_grains.solver.contact.rigid`) contact kernels, so both use one law.
:func:`penalty_stiffness` sizes ``k_n`` from the material under a node and :func:`node_areas`
gives the lumped surface area it needs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fem_grains.errors import InputError
from fem_grains.geometry import vertex_areas
from fem_grains.solver.contact.friction import coulomb_one, transport_one

__all__ = ["contact_law_one", "node_contact_one", "penalty_energy_one", "node_areas", "penalty_stiffness"]


@njit(cache=True, inline="always")
def contact_law_one(gap, n0, n1, n2, r0, r1, r2, kn, kt, mu, h0, h1, h2):
    """Penalty normal force and Coulomb friction for one active contact (compiled, inlined).

    gap < 0 is the penetration [m], n the unit outward normal of the master, r the slip
    increment of the slave relative to the master [m], kn and kt the penalties [N/m], mu the
    friction coefficient, h the previous tangential force [N] (any plane).
    Returns (f0, f1, f2, fn, ft0, ft1, ft2, dissipation, slipping).
    """
    fn = -kn * gap
    rn = r0 * n0 + r1 * n1 + r2 * n2
    t0 = r0 - rn * n0
    t1 = r1 - rn * n1
    t2 = r2 - rn * n2
    a0, a1, a2 = transport_one(h0, h1, h2, n0, n1, n2)
    ft0, ft1, ft2, d, s = coulomb_one(a0, a1, a2, t0, t1, t2, fn, kt, mu)
    return fn * n0 + ft0, fn * n1 + ft1, fn * n2 + ft2, fn, ft0, ft1, ft2, d, s


@njit(cache=True, inline="always")
def penalty_energy_one(kn, kt, gap, ft0, ft1, ft2):
    """Energy [J] stored in the penalty springs of one contact, ``k_n g^2 / 2 + |ft|^2 / (2 k_t)``
    (compiled, inlined)."""
    return 0.5 * kn * gap * gap + (ft0 * ft0 + ft1 * ft1 + ft2 * ft2) / (2.0 * kt)


@njit(cache=True, inline="always")
def node_contact_one(i, j, gap, n0, n1, n2, r0, r1, r2, kn, kt, mu, history, f, fn_out, reaction):
    """:func:`contact_law_one` at the penetrating node ``i`` (dofs from ``j``) of a node-to-rigid-
    surface kernel: its friction history, the nodal force vector ``f``, ``fn_out[i]`` and the
    surface's ``reaction`` (the opposite of the force on the node) are updated in place.

    Returns ``(f0, f1, f2, dissipation, stored)``: the force on the node (N), the friction
    dissipation of the increment (J) and the penalty energy stored in the node's springs (J).
    """
    f0, f1, f2, fn, ft0, ft1, ft2, dd, _ = contact_law_one(
        gap, n0, n1, n2, r0, r1, r2, kn[i], kt[i], mu, history[i, 0], history[i, 1], history[i, 2])
    history[i, 0] = ft0
    history[i, 1] = ft1
    history[i, 2] = ft2
    f[j] += f0
    f[j + 1] += f1
    f[j + 2] += f2
    fn_out[i] = fn
    reaction[0] -= f0
    reaction[1] -= f1
    reaction[2] -= f2
    return f0, f1, f2, dd, penalty_energy_one(kn[i], kt[i], gap, ft0, ft1, ft2)


def node_areas(x: np.ndarray, triangles: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Lumped surface area of each node: a third of the area of each triangle it belongs to
    (:func:`fem_grains.geometry.vertex_areas` at ``nodes``).

    Parameters
    ----------
    x : (N, 3) float array
        Node coordinates [m].
    triangles : (m, 3) int array
        Surface triangles as node ids into ``x``.
    nodes : (ns,) int array
        The nodes whose area is wanted (global ids).

    Returns
    -------
    (ns,) float array
        Area [m^2]; 0 for a node in no triangle.
    """
    x = np.asarray(x, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    return vertex_areas(x, tri)[np.asarray(nodes, dtype=np.int64)]


def penalty_stiffness(E: float | np.ndarray, area: np.ndarray, volume: float | np.ndarray,
                      factor: float = 1.0) -> np.ndarray:
    """The one penalty law of the code: normal stiffness per node ``k_n = factor E A^2 / V`` [N/m].

    ``A`` is the node's tributary surface area and ``V`` its nodal volume (a quarter of each cell
    around it), so ``V / A = h`` is the depth of material under the node and ``E A^2 / V = E A / h``
    the axial stiffness of that column (the LS-DYNA segment stiffness). Then
    ``k_n / m = factor E A^2 / (rho V^2) ~ factor c^2 / h^2``: the penalty frequency stays
    comparable with the element eigenfrequencies, so the stable step (Eq. 3-5) is lowered by a
    bounded factor, and the penetration is a fraction of the elastic approach. Rigid platens,
    deformable contact and rigid-core ties all take it
    (:meth:`~fem_grains.solver.interaction.SolverView.penalty_stiffness`).

    Parameters
    ----------
    E : float or (ns,) array
        Young's modulus [Pa] under the node.
    area : (ns,) float array
        Tributary surface area of each node [m^2] (:func:`node_areas`).
    volume : float or (ns,) array
        Nodal volume [m^3] (> 0).
    factor : float
        Scale s (> 0).

    Returns
    -------
    (ns,) float array
        Stiffness [N/m].
    """
    area = np.asarray(area, dtype=np.float64)
    if not (np.isfinite(factor) and factor > 0):
        raise InputError(f"penalty scale must be > 0, got {factor}")
    if np.any(~np.isfinite(area)) or np.any(area < 0):
        raise InputError("node areas must be finite and >= 0")
    E = np.asarray(E, dtype=np.float64)
    volume = np.asarray(volume, dtype=np.float64)
    if np.any(~(E > 0)) or np.any(~(volume > 0)):
        raise InputError("E and the nodal volumes must be > 0")
    return factor * E * area * area / volume
