"""Penalty contact with Coulomb friction against rigid analytic surfaces (platens, walls, rods).

The law of :mod:`fem_grains.solver.contact.penalty` (penalty normal force ``k_n (-g)``, Coulomb
friction with an elastic stick predictor, ch. 3.2.3 and 4.2) between nodes and a rigid surface
that may move; the surface's own displacement increment under each node drives the slip, and
the reaction force and moment on the surface are returned (for servo control and plots).

* :func:`rigid_plane_contact` -- a plane through a point with an outward normal (gap
  ``(x - p) . n``);
* :func:`rigid_cylinder_contact` -- a circular cylinder, the bodies inside (a cell wall) or
  outside (a rod);
* :func:`plane_contact_nodes` -- the plane law fused on the solver's flat arrays (gather,
  geometry, law and scatter in one compiled loop; used by the rigid platens).

Positions in metres, forces in newtons, stiffnesses in N/m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from fem_grains.errors import InputError
from fem_grains.geometry import validate_points, validate_unit_vector, validate_vector3
from fem_grains.solver.contact.friction import per_contact
from fem_grains.solver.contact.penalty import contact_law_one, node_contact_one, penalty_energy_one
from fem_grains.solver.kernels import node_position_increment

__all__ = ["RigidContactResult", "rigid_plane_contact", "rigid_cylinder_contact", "plane_contact_nodes"]


# ---------------------------------------------------------------------------------------------
# rigid analytic surfaces
# ---------------------------------------------------------------------------------------------
@dataclass
class RigidContactResult:
    """Result of a contact evaluation against a rigid surface.

    Attributes
    ----------
    forces : (n, 3) float array
        Contact forces on the nodes [N] (the array passed as ``forces``, if any).
    reaction : (3,) float array
        Force on the rigid surface [N] (minus the sum of the nodal forces).
    reaction_moment : (3,) float array
        Moment of the forces on the surface about ``moment_point`` [N m].
    fn : (n,) float array
        Normal force per node [N] (0 where separated).
    active : (n,) bool array
        Nodes in contact.
    slipping : (n,) bool array
        Nodes sliding.
    dissipation : float
        Frictional dissipation increment [J].
    stored_energy : float
        Elastic energy of the penalty springs now [J].
    """

    forces: np.ndarray
    reaction: np.ndarray
    reaction_moment: np.ndarray
    fn: np.ndarray
    active: np.ndarray
    slipping: np.ndarray
    dissipation: float
    stored_energy: float


@njit(cache=True)
def _rigid_kernel(x, du, sdu, sdu_per_node, gap, normal, kn, kt, mu, history, forces, mpoint,
                  fn_out, active, slipping, reaction, moment):
    diss = 0.0
    stored = 0.0
    for d in range(3):
        reaction[d] = 0.0
        moment[d] = 0.0
    for i in range(x.shape[0]):
        g = gap[i]
        if not g < 0.0:
            history[i, 0] = 0.0
            history[i, 1] = 0.0
            history[i, 2] = 0.0
            fn_out[i] = 0.0
            active[i] = False
            slipping[i] = False
            continue
        j = i if sdu_per_node else 0
        r0 = du[i, 0] - sdu[j, 0]
        r1 = du[i, 1] - sdu[j, 1]
        r2 = du[i, 2] - sdu[j, 2]
        f0, f1, f2, fn, ft0, ft1, ft2, dd, sl = contact_law_one(
            g, normal[i, 0], normal[i, 1], normal[i, 2], r0, r1, r2, kn[i], kt[i], mu[i],
            history[i, 0], history[i, 1], history[i, 2])
        history[i, 0] = ft0
        history[i, 1] = ft1
        history[i, 2] = ft2
        forces[i, 0] += f0
        forces[i, 1] += f1
        forces[i, 2] += f2
        fn_out[i] = fn
        active[i] = True
        slipping[i] = sl
        diss += dd
        stored += penalty_energy_one(kn[i], kt[i], g, ft0, ft1, ft2)
        reaction[0] -= f0
        reaction[1] -= f1
        reaction[2] -= f2
        # force -f acts on the surface at the node's position
        px = x[i, 0] - mpoint[0]
        py = x[i, 1] - mpoint[1]
        pz = x[i, 2] - mpoint[2]
        moment[0] -= py * f2 - pz * f1
        moment[1] -= pz * f0 - px * f2
        moment[2] -= px * f1 - py * f0
    return diss, stored


@njit(cache=True, nogil=True)
def plane_contact_nodes(x0, u, nodes, x_last, p, n, sdu, d_rot, kn, kt, mu, history, f, gap, fn_out,
                        reaction, moment):  # pragma: no cover - compiled
    """The plane law on the solver's own arrays, fused (gather, geometry, law, scatter).

    For the nodes ``nodes`` of the flat interleaved arrays ``x0`` (reference coordinates) and
    ``u``: current position, increment since ``x_last`` (updated), gap ``(x - p) . n``, the
    law of :func:`rigid_plane_contact` with the plane's material moving by
    ``sdu + d_rot x (x - p)`` (translation at ``p`` and linearised rotation increment ``d_rot``,
    a 3-vector: a spin ``d_angle n`` about the normal, a roll about an in-plane axis), forces
    added into ``f``.
    ``reaction``/``moment`` receive the force on the plane and its moment about ``p``.
    Returns (dissipation, stored energy, active contacts).
    """
    diss = 0.0
    stored = 0.0
    n_act = 0
    n0, n1, n2 = n[0], n[1], n[2]
    w0, w1, w2 = d_rot[0], d_rot[1], d_rot[2]
    for d in range(3):
        reaction[d] = 0.0
        moment[d] = 0.0
    for i in range(nodes.shape[0]):
        j = 3 * nodes[i]
        x_0, x_1, x_2, du0, du1, du2 = node_position_increment(x0, u, x_last, i, j)
        px = x_0 - p[0]
        py = x_1 - p[1]
        pz = x_2 - p[2]
        g = px * n0 + py * n1 + pz * n2
        gap[i] = g
        if not g < 0.0:
            history[i, 0] = 0.0
            history[i, 1] = 0.0
            history[i, 2] = 0.0
            fn_out[i] = 0.0
            continue
        # slip increment relative to the plane's material point (d_rot x (x - p) for a rotation)
        r0 = du0 - sdu[0] - (w1 * pz - w2 * py)
        r1 = du1 - sdu[1] - (w2 * px - w0 * pz)
        r2 = du2 - sdu[2] - (w0 * py - w1 * px)
        f0, f1, f2, dd, se = node_contact_one(i, j, g, n0, n1, n2, r0, r1, r2, kn, kt, mu, history, f, fn_out, reaction)
        n_act += 1
        diss += dd
        stored += se
        moment[0] -= py * f2 - pz * f1
        moment[1] -= pz * f0 - px * f2
        moment[2] -= px * f1 - py * f0
    return diss, stored, n_act


@njit(cache=True)
def _plane_geometry(x, p, n, gap, normal):
    for i in range(x.shape[0]):
        gap[i] = (x[i, 0] - p[0]) * n[0] + (x[i, 1] - p[1]) * n[1] + (x[i, 2] - p[2]) * n[2]
        normal[i, 0] = n[0]
        normal[i, 1] = n[1]
        normal[i, 2] = n[2]


@njit(cache=True)
def _cylinder_geometry(x, p, a, radius, inside, gap, normal):
    for i in range(x.shape[0]):
        dx = x[i, 0] - p[0]
        dy = x[i, 1] - p[1]
        dz = x[i, 2] - p[2]
        s = dx * a[0] + dy * a[1] + dz * a[2]
        rx = dx - s * a[0]
        ry = dy - s * a[1]
        rz = dz - s * a[2]
        r = np.sqrt(rx * rx + ry * ry + rz * rz)
        if r > 0.0:
            ex, ey, ez = rx / r, ry / r, rz / r
        else:
            ex, ey, ez = 0.0, 0.0, 0.0
        if inside:
            gap[i] = radius - r
            normal[i, 0] = -ex
            normal[i, 1] = -ey
            normal[i, 2] = -ez
        else:
            gap[i] = r - radius
            normal[i, 0] = ex
            normal[i, 1] = ey
            normal[i, 2] = ez
        if r == 0.0 and not inside:
            gap[i] = np.inf  # on the axis of a rod: undefined direction, treated as separated


def _is_buffer(a, shape) -> bool:
    """Whether ``a`` can be written in place: a C-contiguous float64 array of ``shape``."""
    return isinstance(a, np.ndarray) and a.shape == shape and a.dtype == np.float64 and a.flags.c_contiguous


def _rigid_common(x, du, k_n, mu, history, surface_du, k_t, forces, moment_point):
    x = validate_points(x, "x")
    n = x.shape[0]
    du = np.ascontiguousarray(du, dtype=np.float64)
    if du.shape != x.shape or not np.all(np.isfinite(du)):
        raise InputError(f"du must be a finite array of shape {x.shape}")
    if not _is_buffer(history, x.shape):
        raise InputError(f"history must be a C-contiguous float64 array of shape {x.shape} "
                         "(zeros at the start; it is updated in place)")
    kn = per_contact(k_n, n, "k_n", allow_zero=False)
    kt = kn if k_t is None else per_contact(k_t, n, "k_t", allow_zero=False)
    mu_a = per_contact(mu, n, "mu", allow_zero=True)
    if surface_du is None:
        sdu = np.zeros((1, 3))
        per_node = False
    else:
        sdu = np.ascontiguousarray(surface_du, dtype=np.float64)
        if sdu.shape == (3,):
            sdu = sdu.reshape(1, 3)
            per_node = False
        elif sdu.shape == x.shape:
            per_node = True
        else:
            raise InputError(f"surface_du must be a 3-vector or have shape {x.shape}")
        if not np.all(np.isfinite(sdu)):
            raise InputError("surface_du contains NaN or infinite values")
    if forces is None:
        forces = np.zeros_like(x)
    elif not _is_buffer(forces, x.shape):
        raise InputError(f"forces must be a C-contiguous float64 array of shape {x.shape}")
    mp = np.zeros(3) if moment_point is None else np.asarray(moment_point, dtype=np.float64).reshape(3)
    return x, du, kn, kt, mu_a, sdu, per_node, forces, mp


def _run_rigid(common, history, geometry, *surface):
    """Gaps and normals of the surface (``geometry(x, *surface, gap, normal)``), then the law."""
    x, du, kn, kt, mu_a, sdu, per_node, forces, mp = common
    n = x.shape[0]
    gap = np.empty(n)
    normal = np.empty_like(x)
    geometry(x, *surface, gap, normal)
    fn = np.empty(n)
    active = np.empty(n, dtype=np.bool_)
    slipping = np.empty(n, dtype=np.bool_)
    reaction = np.empty(3)
    moment = np.empty(3)
    diss, stored = _rigid_kernel(x, du, sdu, per_node, gap, normal, kn, kt, mu_a, history, forces,
                                 mp, fn, active, slipping, reaction, moment)
    return RigidContactResult(forces=forces, reaction=reaction, reaction_moment=moment, fn=fn,
                              active=active, slipping=slipping, dissipation=float(diss),
                              stored_energy=float(stored))


def rigid_plane_contact(
    x: np.ndarray,
    du: np.ndarray,
    plane_point,
    plane_normal,
    k_n,
    mu,
    history: np.ndarray,
    *,
    plane_du=None,
    k_t=None,
    forces: np.ndarray | None = None,
    moment_point=None,
) -> RigidContactResult:
    """Penalty contact with Coulomb friction of nodes against a rigid plane (platen, wall).

    Parameters
    ----------
    x : (n, 3) float array
        Current coordinates of the nodes that may touch the plane [m].
    du : (n, 3) float array
        Their displacement increments since the previous call [m].
    plane_point : 3-vector
        A point of the plane now [m] (move it with the platen).
    plane_normal : 3-vector
        Outward normal of the plane (pointing to the side where the bodies are); normalised here.
    k_n : float or (n,) array
        Normal penalty stiffness [N/m].
    mu : float or (n,) array
        Friction coefficient (>= 0).
    history : (n, 3) float64 array
        Tangential force per node [N], zeros at the start; updated in place (zeroed where the
        node separates).  Keep one array per (surface, node set).
    plane_du : 3-vector or (n, 3) array, optional
        Displacement increment of the plane's material point under each node over the step [m]
        (a translating platen: its translation; a rotating one: per node); default at rest.
    k_t : float or (n,) array, optional
        Tangential penalty stiffness [N/m]; default ``k_n``.
    forces : (n, 3) float64 array, optional
        Array to add the nodal forces into; a new one by default.
    moment_point : 3-vector, optional
        Point about which ``reaction_moment`` is taken [m]; default the origin.

    Returns
    -------
    RigidContactResult
        Nodal forces, reaction force and moment on the plane, per-node normal force, active and
        slipping flags, dissipation increment and stored energy.
    """
    common = _rigid_common(x, du, k_n, mu, history, plane_du, k_t, forces, moment_point)
    p = validate_vector3(plane_point, "plane_point")
    nrm = validate_unit_vector(plane_normal, "plane_normal")
    return _run_rigid(common, history, _plane_geometry, p, nrm)


def rigid_cylinder_contact(x: np.ndarray, du: np.ndarray, axis_point, axis_direction, radius: float,
                           k_n, mu, history: np.ndarray, *, inside: bool = True, surface_du=None,
                           k_t=None, forces: np.ndarray | None = None,
                           moment_point=None) -> RigidContactResult:
    """Penalty contact with Coulomb friction of nodes against a rigid circular cylinder.

    Parameters
    ----------
    x, du : (n, 3) float arrays
        Node coordinates and displacement increments [m].
    axis_point : 3-vector
        A point on the cylinder's axis [m].
    axis_direction : 3-vector
        Direction of the axis (normalised here).
    radius : float
        Cylinder radius [m] (> 0).
    k_n, mu, history, k_t, forces, moment_point
        As for :func:`rigid_plane_contact`.
    inside : bool
        True: the bodies are inside the cylinder (a cell wall); False: outside (a rod).
    surface_du : 3-vector or (n, 3) array, optional
        Displacement increment of the cylinder's material point under each node [m].

    Returns
    -------
    RigidContactResult
        As for :func:`rigid_plane_contact`.
    """
    common = _rigid_common(x, du, k_n, mu, history, surface_du, k_t, forces, moment_point)
    p = validate_vector3(axis_point, "axis_point")
    a = validate_unit_vector(axis_direction, "axis_direction")
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"cylinder radius must be > 0; got {radius}")
    return _run_rigid(common, history, _cylinder_geometry, p, a, float(radius), bool(inside))
