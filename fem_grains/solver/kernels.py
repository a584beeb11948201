"""Compiled (numba) P1-tetrahedron primitives of the explicit time step.

- :func:`volume_strain` and :func:`subtract_divergence` (inlined into the materials'
  internal-force kernels, :mod:`fem_grains.solver.materials`): V_e eps of one cell from the
  nodal displacements, and the nodal forces sigma . V_e dN_a of one cell's stress;
- :func:`cell_strain` (the strain of every cell, for output) and :func:`min_jacobian` (the
  inverted-element check);
- :func:`central_difference_update` (Eqs. 3-2 to 3-4) and :func:`kinetic_energy`;
- :func:`node_position_increment` (inlined into the node-to-rigid-surface contact kernels): a
  node's current position and its change since the last step.

Node arrays are flat, interleaved (x0, y0, z0, x1, ...), the layout of a blocked dolfinx vector
of a vector P1 space; ``cells`` holds local node (block) indices of the owned cells; ``gv`` holds
the volume-weighted shape-function gradients V_e dN_a/dx_j, shape (m, 4, 3), of the reference
configuration (small strain). Strain and stress are Voigt-ordered (xx, yy, zz, yz, xz, xy) tensor
components.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["add_to_row", "cell_strain", "central_difference_update", "kinetic_energy", "min_jacobian", "subtract_divergence",
           "node_position_increment", "volume_gradient", "volume_strain"]


@njit(cache=True, nogil=True, inline="always")
def node_position_increment(x0, u, x_last, i, j):  # pragma: no cover - compiled
    """Position ``x0 + u`` of the node whose dofs start at ``j`` and its increment since
    ``x_last[i]``, which is set to it: ``(x_0, x_1, x_2, du_0, du_1, du_2)``, m."""
    x_0 = x0[j] + u[j]
    x_1 = x0[j + 1] + u[j + 1]
    x_2 = x0[j + 2] + u[j + 2]
    du0 = x_0 - x_last[i, 0]
    du1 = x_1 - x_last[i, 1]
    du2 = x_2 - x_last[i, 2]
    x_last[i, 0] = x_0
    x_last[i, 1] = x_1
    x_last[i, 2] = x_2
    return x_0, x_1, x_2, du0, du1, du2


@njit(cache=True, nogil=True, inline="always")
def add_to_row(f, i, x, y, z):  # pragma: no cover - compiled
    """f[i] += (x, y, z): a node's force (or any 3-vector) scattered into an (n, 3) array."""
    f[i, 0] += x
    f[i, 1] += y
    f[i, 2] += z


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def volume_gradient(cells, gv, c, u):  # pragma: no cover - compiled
    """V_e times the displacement gradient du_i/dx_j of cell c, row by row (i = x, y, z)."""
    h00 = h01 = h02 = h10 = h11 = h12 = h20 = h21 = h22 = 0.0
    for a in range(4):
        n = 3 * cells[c, a]
        gx, gy, gz = gv[c, a, 0], gv[c, a, 1], gv[c, a, 2]
        ux, uy, uz = u[n], u[n + 1], u[n + 2]
        h00 += ux * gx
        h01 += ux * gy
        h02 += ux * gz
        h10 += uy * gx
        h11 += uy * gy
        h12 += uy * gz
        h20 += uz * gx
        h21 += uz * gy
        h22 += uz * gz
    return h00, h01, h02, h10, h11, h12, h20, h21, h22


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def volume_strain(cells, gv, c, u):  # pragma: no cover - compiled
    """V_e times the strain of cell c: (xx, yy, zz) and the engineering shears (xy, xz, yz)."""
    e00 = 0.0
    e11 = 0.0
    e22 = 0.0
    g01 = 0.0
    g02 = 0.0
    g12 = 0.0
    for a in range(4):
        n = 3 * cells[c, a]
        gx = gv[c, a, 0]
        gy = gv[c, a, 1]
        gz = gv[c, a, 2]
        ux = u[n]
        uy = u[n + 1]
        uz = u[n + 2]
        e00 += gx * ux
        e11 += gy * uy
        e22 += gz * uz
        g01 += gy * ux + gx * uy
        g02 += gz * ux + gx * uz
        g12 += gz * uy + gy * uz
    return e00, e11, e22, g01, g02, g12


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f):  # pragma: no cover - compiled
    """f_a -= sigma . (V dN_a) for the four nodes of cell c."""
    for a in range(4):
        n = 3 * cells[c, a]
        gx = gv[c, a, 0]
        gy = gv[c, a, 1]
        gz = gv[c, a, 2]
        f[n] -= s00 * gx + s01 * gy + s02 * gz
        f[n + 1] -= s01 * gx + s11 * gy + s12 * gz
        f[n + 2] -= s02 * gx + s12 * gy + s22 * gz


@njit(cache=True, fastmath=True, nogil=True)
def cell_strain(cells, gv, inv_vol, u, eps):  # pragma: no cover - compiled
    """Small strain of every cell into ``eps`` (m, 6), Voigt order xx, yy, zz, yz, xz, xy."""
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = volume_strain(cells, gv, c, u)
        s = inv_vol[c]
        eps[c, 0] = e00 * s
        eps[c, 1] = e11 * s
        eps[c, 2] = e22 * s
        eps[c, 3] = 0.5 * g12 * s
        eps[c, 4] = 0.5 * g02 * s
        eps[c, 5] = 0.5 * g01 * s


@njit(cache=True, fastmath=True, nogil=True)
def central_difference_update(u, v, f, inv_m, free, dt, damp):  # pragma: no cover - compiled
    """Eqs. 3-2 to 3-4 with constant step and mass-proportional damping, on owned dofs.

    a = M^-1 F (Eq. 3-4, F = external + contact - internal), then
    v^{i+1/2} = ((1 - damp dt/2) v^{i-1/2} + dt a) / (1 + damp dt/2) (Eq. 3-2),
    u^{i+1} = u^i + dt v^{i+1/2} (Eq. 3-3). ``free`` is 0 on constrained dofs (their velocity is
    set by the caller), 1 elsewhere. Returns the damping work of this step.
    """
    c1 = 1.0 - 0.5 * damp * dt
    c2 = 1.0 / (1.0 + 0.5 * damp * dt)
    w_damp = 0.0
    for i in range(inv_m.shape[0]):
        if free[i]:
            a = f[i] * inv_m[i]
            v_old = v[i]
            v_new = (c1 * v_old + dt * a) * c2
            # damping force -damp m v_mid does work -damp m v_mid^2 dt
            v_mid = 0.5 * (v_old + v_new)
            w_damp += damp * v_mid * v_mid * dt / inv_m[i]
            v[i] = v_new
        u[i] += dt * v[i]
    return w_damp


@njit(cache=True, fastmath=True, nogil=True)
def kinetic_energy(mass, v):  # pragma: no cover - compiled
    """1/2 sum m_i v_i^2 over the given dofs (a compiled reduction: no BLAS threads)."""
    e = 0.0
    for i in range(v.shape[0]):
        e += mass[i] * v[i] * v[i]
    return 0.5 * e


@njit(cache=True, fastmath=True, nogil=True)
def min_jacobian(cells, gv, inv_vol, u):  # pragma: no cover - compiled
    """Smallest det(F) of the cells, F = I + grad u (P1, reference gradients), and its cell.

    det F <= 0 means the cell is inverted in the current configuration x0 + u: the small-strain
    model has been driven past what the mesh can take (or the step diverged).
    """
    jmin = np.inf
    cmin = -1
    for c in range(cells.shape[0]):
        s = inv_vol[c]
        h00, h01, h02, h10, h11, h12, h20, h21, h22 = volume_gradient(cells, gv, c, u)
        f00 = 1.0 + h00 * s
        f01 = h01 * s
        f02 = h02 * s
        f10 = h10 * s
        f11 = 1.0 + h11 * s
        f12 = h12 * s
        f20 = h20 * s
        f21 = h21 * s
        f22 = 1.0 + h22 * s
        j = f00 * (f11 * f22 - f12 * f21) - f01 * (f10 * f22 - f12 * f20) + f02 * (f10 * f21 - f11 * f20)
        if j < jmin:
            jmin = j
            cmin = c
    return jmin, cmin
