"""Compiled (numba) kernels of the explicit time step on P1 tetrahedra.

Node arrays are flat, interleaved (x0, y0, z0, x1, ...), the layout of a blocked dolfinx vector
of a vector P1 space; ``cells`` holds local node (block) indices of the owned cells; ``gv`` holds
the volume-weighted shape-function gradients V_e dN_a/dx_j, shape (m, 4, 3), of the reference
configuration (small strain). Strain and stress are Voigt-ordered (xx, yy, zz, yz, xz, xy) tensor
components.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fem_grains.solver.materials.return_mapping import j2_point



@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _volume_strain(cells, gv, c, u):  # pragma: no cover - compiled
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
def _subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f):  # pragma: no cover - compiled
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
def internal_force_elastic(cells, gv, inv_vol, mat, lam_tab, mu_tab, u, f):  # pragma: no cover - compiled
    """Subtract the internal force of linear-elastic cells from ``f`` and return the strain energy.

    f_a -= int_e sigma . dN_a dV, with eps = sym(grad u) of the P1 field and
    sigma = lam tr(eps) I + 2 mu eps; ``mat[c]`` indexes the Lame constants ``lam_tab``/``mu_tab``.
    Since ``gv`` carries the factor V_e, sum_a u_a (x) gv_a = V_e eps, and the nodal force is
    sigma . gv_a. The returned value is sum_e 1/2 V_e sigma : eps (J).
    """
    energy = 0.0
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = _volume_strain(cells, gv, c, u)
        k = mat[c]
        lam = lam_tab[k]
        mu = mu_tab[k]
        s = inv_vol[c]
        tr = lam * (e00 + e11 + e22)
        s00 = (tr + 2.0 * mu * e00) * s
        s11 = (tr + 2.0 * mu * e11) * s
        s22 = (tr + 2.0 * mu * e22) * s
        s01 = mu * g01 * s
        s02 = mu * g02 * s
        s12 = mu * g12 * s
        # (V eps) : sigma / 2 with engineering shears g = 2 V eps_ij
        energy += 0.5 * (s00 * e00 + s11 * e11 + s22 * e22 + s01 * g01 + s02 * g02 + s12 * g12)
        _subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f)
    return energy


@njit(cache=True, fastmath=True, nogil=True)
def cell_strain(cells, gv, inv_vol, u, eps):  # pragma: no cover - compiled
    """Small strain of every cell into ``eps`` (m, 6), Voigt order xx, yy, zz, yz, xz, xy."""
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = _volume_strain(cells, gv, c, u)
        s = inv_vol[c]
        eps[c, 0] = e00 * s
        eps[c, 1] = e11 * s
        eps[c, 2] = e22 * s
        eps[c, 3] = 0.5 * g12 * s
        eps[c, 4] = 0.5 * g02 * s
        eps[c, 5] = 0.5 * g01 * s


@njit(cache=True, fastmath=True, nogil=True)
def stress_divergence(cells, gv, sigma, f):  # pragma: no cover - compiled
    """Subtract the internal force of a given cell stress (m, 6) from ``f``: f_a -= V sigma . dN_a."""
    for c in range(cells.shape[0]):
        s00 = sigma[c, 0]
        s11 = sigma[c, 1]
        s22 = sigma[c, 2]
        s12 = sigma[c, 3]
        s02 = sigma[c, 4]
        s01 = sigma[c, 5]
        _subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f)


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


@njit(cache=True, fastmath=False, nogil=True)
def internal_force_j2(cells, gv, inv_vol, vol, eps_p, alpha, w_plastic, lam, mu, curve_a, curve_y, curve_h, u, f):  # pragma: no cover
    """Subtract the internal force of J2-plastic cells from ``f``, updating their state.

    Per cell: small strain from u, radial return (:func:`~fem_grains.solver.materials.return_mapping.j2_point`,
    exact on each linear segment of the hardening curve) from the trial strain eps - eps_p, state
    update, nodal forces sigma . V dN_a. Returns (recoverable strain energy sum V 1/2 eps_e:C:eps_e,
    plastic dissipation sum V w_plastic) in J.
    """
    e_rec = 0.0
    w_pl = 0.0
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = _volume_strain(cells, gv, c, u)
        s = inv_vol[c]
        x0 = e00 * s - eps_p[c, 0]
        x1 = e11 * s - eps_p[c, 1]
        x2 = e22 * s - eps_p[c, 2]
        x3 = 0.5 * g12 * s - eps_p[c, 3]
        x4 = 0.5 * g02 * s - eps_p[c, 4]
        x5 = 0.5 * g01 * s - eps_p[c, 5]
        r = j2_point(x0, x1, x2, x3, x4, x5, alpha[c], lam, mu, curve_a, curve_y, curve_h)
        if r[12] > 0.0:
            eps_p[c, 0] += r[6]
            eps_p[c, 1] += r[7]
            eps_p[c, 2] += r[8]
            eps_p[c, 3] += r[9]
            eps_p[c, 4] += r[10]
            eps_p[c, 5] += r[11]
            alpha[c] += r[12]
            w_plastic[c] += r[13]
            x0 -= r[6]
            x1 -= r[7]
            x2 -= r[8]
            x3 -= r[9]
            x4 -= r[10]
            x5 -= r[11]
        s00, s11, s22, s12, s02, s01 = r[0], r[1], r[2], r[3], r[4], r[5]
        e_rec += 0.5 * vol[c] * (s00 * x0 + s11 * x1 + s22 * x2 + 2.0 * (s12 * x3 + s02 * x4 + s01 * x5))
        w_pl += vol[c] * w_plastic[c]
        _subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f)
    return e_rec, w_pl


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
        f00 = 1.0
        f01 = 0.0
        f02 = 0.0
        f10 = 0.0
        f11 = 1.0
        f12 = 0.0
        f20 = 0.0
        f21 = 0.0
        f22 = 1.0
        for a in range(4):
            n = 3 * cells[c, a]
            gx = gv[c, a, 0] * s
            gy = gv[c, a, 1] * s
            gz = gv[c, a, 2] * s
            f00 += u[n] * gx
            f01 += u[n] * gy
            f02 += u[n] * gz
            f10 += u[n + 1] * gx
            f11 += u[n + 1] * gy
            f12 += u[n + 1] * gz
            f20 += u[n + 2] * gx
            f21 += u[n + 2] * gy
            f22 += u[n + 2] * gz
        j = f00 * (f11 * f22 - f12 * f21) - f01 * (f10 * f22 - f12 * f20) + f02 * (f10 * f21 - f11 * f20)
        if j < jmin:
            jmin = j
            cmin = c
    return jmin, cmin
