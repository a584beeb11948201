"""The flexible membrane of a triaxial test (thesis ch. 7.2): a body of its own, outside the
grains' dolfinx mesh, that carries the confining pressure and touches the grains.

Method
------
* **Elements.** Constant-strain triangles in a total-Lagrangian **Green-strain** formulation
  (large rotations, small strains): per triangle the in-plane deformation gradient
  F = sum_a x_a (grad_0 N_a)^T (3 x 2, gradients in an orthonormal frame of the reference
  triangle), Green strain E = (F^T F - I) / 2, plane-stress St Venant-Kirchhoff stress
  S = E_m / (1 - nu^2) [(1 - nu) E + nu tr(E) I], nodal forces f_a = -A_0 t F S grad_0 N_a,
  strain energy A_0 t S : E / 2. Green strain was chosen over a co-rotational CST because it
  needs no polar decomposition and its energy is exact (the work check of the ``membrane``
  validation case closes to round-off); under uniform strain it reproduces the thin-cylinder
  closed form to O(strain) (the difference is reported by that case). Bending
  (``bending=True``, the ``triaxial`` scene's ``membrane.bending``): a thin shell, the
  rotation-free hinge energy of :mod:`~fem_grains.solver.boundaries.membrane_bending`
  (Discrete Shells, D = E t^3 / (12 (1 - nu^2)), rest angles those of the reference), added to
  the forces and to the strain energy, and to the power iteration of the critical step. Without
  it the triangles fold where the membrane spans a void between grains or where it would
  wrinkle, which the inversion check below stops (measured: 17 MPa at 8.4 % axial strain,
  latex at 2.6 %, docs/triaxial.md).
* **Wrinkling** (``wrinkling=True``, the ``triaxial`` scene's ``membrane.wrinkling``). A
  membrane without bending stiffness cannot carry compression: a real one wrinkles at a
  vanishing compressive stress (tension-field theory, Wagner; Roddeman et al. 1987). Without
  it, a membrane pushed inward onto a sample of a few grains across stays a stiff tube that
  carries the pressure in hoop compression (measured: 3-17 % of it reached the grains). The
  wrinkling membrane takes the spectral tension-only energy
  W+ = k/2 [(1 - nu)(<e_1>^2 + <e_2>^2) + nu <tr E>^2] (<.> the positive part, e_i the principal
  Green strains, k = E_m / (1 - nu^2)), S = dW+/dE = k [(1 - nu) sum <e_i> v_i v_i^T + nu <tr E> I]:
  equal to the St Venant-Kirchhoff law when both principal strains are tensile, zero when both
  are compressive, and a hyperelastic (conservative, C^1) law in between, so the energy
  balance still closes.
* **Pressure.** A follower pressure p(t) on the outer side: each triangle's current area vector
  N = (x_b - x_a) x (x_c - x_a) / 2 (outward) gives -p N / 3 to each of its nodes, so the load
  acts on the deformed area along the deformed normal. Its work is accumulated by the
  trapezoidal rule; the enclosed volume follows from the divergence theorem over the membrane
  and the two flat platens, V = (1/2) sum_t (c_x N_x + c_y N_y) (c the triangle's centroid: the
  platens, normal to z, add nothing to this form).
* **Ends.** The first and the last ring follow the platens' rims: ``ends="fixed"`` ties all
  three displacement components to the platen (the rubber clamped by O-rings),
  ``ends="sliding"`` only the axial one (the rims slide radially on frictionless platens: the
  ``membrane`` validation case). The work of the rims on the membrane is accumulated.
* **Dynamics.** Lumped mass rho t A / 3 per node, the solver's central-difference update
  (Eqs. 3-2 to 3-4, as :func:`~fem_grains.solver.kernels.central_difference_update`, fused
  here with the rims' motion and the step's work in compiled array-in/array-out kernels) with
  the membrane's own mass-proportional damping (reported). The membrane nodes are not dofs of the
  dolfinx mesh: :class:`MembraneInteraction` owns them and advances them inside its ``apply``
  hook, from the force at the previous step, exactly as the solver advances its own, so both
  move from t to t + dt on the forces at t. Its critical step (power iteration on its own
  lumped system, the contact springs on its nodes closed) enters the global step through the
  interaction's ``time_step`` hook (:func:`~fem_grains.solver.time.stability.interaction_time_step`).
* **Contact with the grains**, both ways, with the one penalty law and Coulomb friction of
  grain-grain contact (:class:`~fem_grains.solver.contact.node_to_surface.SurfaceContact`):
  grain surface nodes against membrane triangles and membrane nodes against grain surface
  triangles. Penalties from :func:`~fem_grains.solver.contact.penalty.penalty_stiffness`:
  a membrane node k = s E_m A^2 / (A t) (the column of membrane under it); a grain node the
  smaller of its own segment stiffness and that of the membrane column under its area (the
  softer side bounds the penalty, so the light membrane nodes do not shorten the step).

* **Ranks** (MPI). The membrane is small against the grains (10^3-10^4 nodes), so every rank
  holds all of it and advances it identically. The contact works on one *contact node array*,
  the same on every rank and for any number of ranks: the grain surface nodes near the
  membrane, ordered by their partition-independent input index
  (:func:`~fem_grains.solver.active_surface.node_input_index`), then the membrane's nodes; the
  grain triangles among them are rotated and sorted canonically
  (:func:`~fem_grains.solver.contact.halo.canonical_triangles`, ``triangle_ranks``). Each step
  one allgatherv brings every rank the grain rows' displacements, each rank applies the law to
  its own slaves (its owned grain nodes; its share of the membrane's nodes, in contiguous
  blocks) against all the masters, and one allreduce sums the contact forces on the array:
  the membrane takes its rows (every rank the same forces, so the replicated membrane stays
  identical), each rank adds the rows of the grain nodes it owns. Every contact is found once,
  by the rank of its slave, against the same candidates in the same order as on one rank: 1
  and 2 ranks agree to the round-off of the order in which forces are summed. The membrane's
  own energies are booked on rank 0, the contacts' on the rank of their slave. Each rank
  evaluates the membrane's own forces on its block of triangles only; they ride on the same
  allreduce (with the pressure forces, strain energy and enclosed volume).

Energy (Eq. 3-6): ``stored`` = membrane strain (with the bending energy of a shell) + kinetic
energy + contact springs,
``dissipated`` = membrane damping + friction, ``work`` = pressure work + work of the rims.

Checks: thickness, E, rho > 0 and -1 < nu < 0.5 before anything (InputError); grains that
start outside the membrane are an InputError naming them; during the run an inverted membrane
triangle (its normal turned by more than 90 degrees, a fold) or a grain node beyond the membrane
stops the run (:class:`~fem_grains.errors.InstabilityError` naming the step, the element and
the grain). SI units throughout.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import dolfinx.la
import numpy as np
import numpy.typing as npt
from mpi4py import MPI
from numba import njit

from fem_grains.errors import InputError, InstabilityError, check_positive
from fem_grains.meshing.membrane import CylinderSurface
from fem_grains.solver.boundaries.membrane_bending import _SAFE_FASTMATH, HingeBending, _hinge_forces, bending_rigidity
from fem_grains.solver.contact.broad_phase import _max_move_sq, prune_pairs
from fem_grains.solver.contact.narrow_phase import nearest_triangles_kernel
from fem_grains.solver.contact.node_to_surface import ContactStep, SurfaceContact, _deformable_kernel
from fem_grains.solver.interaction import Interaction
from fem_grains.solver.kernels import add_to_row

__all__ = ["Membrane", "MembraneInteraction", "MEMBRANE_BODY_OFFSET"]

#: The membrane's body id in contact is the largest grain id plus this.
MEMBRANE_BODY_OFFSET = 1

#: The friction history of a SurfaceContact that a checkpoint keeps (attribute: dtype).
_CONTACT_HISTORY = {"hist_key": np.int64, "hist_ft": np.float64, "hist_f": np.float64, "hist_slave": np.int64,
                    "hist_m": np.int64, "hist_w": np.float64}


#: Columns of the packed per-triangle constants (``Membrane.tri_consts``, (m, 9) float64): the
#: reference gradients g_1 and g_2 (2 components each; g_0 = -(g_1 + g_2), as
#: :func:`reference_gradients` forms it, is recomputed bitwise in the kernel), A_0 t, the
#: reference unit normal and A_0: one 72-byte row per triangle instead of five arrays.
_TC_WIDTH = 9


def _pack_triangle_constants(grad: npt.NDArray, a0t: npt.NDArray, n_ref: npt.NDArray, a0: npt.NDArray
                             ) -> npt.NDArray[np.float64]:
    """The force kernel's per-triangle constants as one C-contiguous (m, 9) array
    (:data:`_TC_WIDTH`): g_1, g_2 of ``grad`` (m, 3, 2), ``a0t``, ``n_ref`` (m, 3), ``a0``. A
    ``grad`` whose g_0 is not -(g_1 + g_2) is refused (the kernel recomputes it)."""
    grad = np.asarray(grad, dtype=np.float64)
    if not np.array_equal(grad[:, 0], -(grad[:, 1] + grad[:, 2])):
        raise InputError("membrane: reference gradients whose g_0 is not -(g_1 + g_2)")
    m = len(a0)
    tc = np.empty((m, _TC_WIDTH))
    tc[:, 0:4] = grad[:, 1:].reshape(m, 4)
    tc[:, 4] = a0t
    tc[:, 5:8] = n_ref
    tc[:, 8] = a0
    return tc


def _membrane_forces(x, tri, grad, a0t, k_plane, nu, pressure, n_ref, a0, f, fp,
                     tension_only=False):
    """Internal (Green strain, plane-stress St Venant-Kirchhoff) and follower-pressure forces of
    every triangle, added to ``f``; the pressure forces alone written to ``fp`` (zeroed here).
    ``tension_only``: the wrinkling membrane's energy, the compressive principal strains and
    trace dropped (module docstring). The compiled work is :func:`_membrane_forces_kernel`.

    Returns (strain energy, enclosed volume, smallest N . n_ref / A_0, its triangle).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    tc = _pack_triangle_constants(grad, a0t, n_ref, a0)
    return _membrane_forces_kernel(x, np.zeros_like(x), np.empty_like(x), np.ascontiguousarray(tri, dtype=np.uint32),
                                   tc, np.uint64(0), np.uint64(len(tc)), k_plane, nu, pressure, f, fp,
                                   bool(tension_only), False)


@njit(cache=True, fastmath=_SAFE_FASTMATH, nogil=True)
def _membrane_forces_kernel(x0, u, x, tri, tc, lo, hi, k_plane, nu, pressure, f, fp, tension_only,
                            zero_f):  # pragma: no cover - compiled
    """The membrane's forces at x = x0 + u (written to ``x``) from the triangles ``lo:hi``:
    internal (Green strain, plane-stress St Venant-Kirchhoff; ``tension_only``: the wrinkling
    energy) added to ``f`` (zeroed first when ``zero_f``), the follower pressure written to
    ``fp`` and added to ``f``. ``tc``: :func:`_pack_triangle_constants`.

    Returns (strain energy, enclosed volume, smallest N . n_ref / A_0 (NaN where a triangle's
    is: a state gone non-finite), its triangle, -1 when the range is empty). Compiled with
    fastmath's contractions but not its no-NaN / no-inf assumptions (measured: bitwise the same
    forces and time as full fastmath on the default scene's state), so that the NaN test holds.
    Unsigned node ids (``tri`` uint32) and range (``lo``, ``hi`` uint64)
    spare the compiled code the wrap-around test of every negative index (17 % of its time,
    measured)."""
    n = x0.shape[0]
    for i in range(n):
        for c in range(3):
            x[i, c] = x0[i, c] + u[i, c]
            fp[i, c] = 0.0
            if zero_f:
                f[i, c] = 0.0
    energy = 0.0
    vol = 0.0
    worst = np.inf
    worst_e = -1
    c_shear = k_plane * (1.0 - nu)
    for e in range(lo, hi):
        a, b, c = tri[e, 0], tri[e, 1], tri[e, 2]
        g10, g11 = tc[e, 0], tc[e, 1]
        g20, g21 = tc[e, 2], tc[e, 3]
        g00, g01 = -(g10 + g20), -(g11 + g21)
        xa0, xa1, xa2 = x[a, 0], x[a, 1], x[a, 2]
        xb0, xb1, xb2 = x[b, 0], x[b, 1], x[b, 2]
        xc0, xc1, xc2 = x[c, 0], x[c, 1], x[c, 2]
        # F = sum_a x_a grad_a^T (3 x 2)
        f00 = xa0 * g00 + xb0 * g10 + xc0 * g20
        f10 = xa1 * g00 + xb1 * g10 + xc1 * g20
        f20 = xa2 * g00 + xb2 * g10 + xc2 * g20
        f01 = xa0 * g01 + xb0 * g11 + xc0 * g21
        f11 = xa1 * g01 + xb1 * g11 + xc1 * g21
        f21 = xa2 * g01 + xb2 * g11 + xc2 * g21
        e11 = 0.5 * (f00 * f00 + f10 * f10 + f20 * f20 - 1.0)
        e22 = 0.5 * (f01 * f01 + f11 * f11 + f21 * f21 - 1.0)
        e12 = 0.5 * (f00 * f01 + f10 * f11 + f20 * f21)
        w = tc[e, 4]
        if tension_only:
            # W+ = k/2 [(1 - nu)(<e1>+^2 + <e2>+^2) + nu <tr E>+^2], S = dW+/dE
            em = 0.5 * (e11 + e22)
            rr = math.sqrt(0.25 * (e11 - e22) ** 2 + e12 * e12)
            ep1, ep2 = em + rr, em - rr
            if ep2 >= 0.0:
                q11, q22, q12 = e11, e22, e12
            elif ep1 <= 0.0:
                q11, q22, q12 = 0.0, 0.0, 0.0
            else:
                # <e1> v1 v1^T, v1 v1^T = (E - e2 I) / (e1 - e2)
                cc = ep1 / (2.0 * rr)
                q11, q22, q12 = cc * (e11 - ep2), cc * (e22 - ep2), cc * e12
            tr = max(e11 + e22, 0.0)
            s11 = k_plane * ((1.0 - nu) * q11 + nu * tr)
            s22 = k_plane * ((1.0 - nu) * q22 + nu * tr)
            s12 = k_plane * (1.0 - nu) * q12
            energy += 0.5 * w * k_plane * ((1.0 - nu) * (max(ep1, 0.0) ** 2 + max(ep2, 0.0) ** 2) + nu * tr * tr)
        else:
            s11 = k_plane * (e11 + nu * e22)
            s22 = k_plane * (e22 + nu * e11)
            s12 = c_shear * e12
            energy += 0.5 * w * (s11 * e11 + s22 * e22 + 2.0 * s12 * e12)
        # first Piola-Kirchhoff P = F S (3 x 2)
        p00 = f00 * s11 + f01 * s12
        p10 = f10 * s11 + f11 * s12
        p20 = f20 * s11 + f21 * s12
        p01 = f00 * s12 + f01 * s22
        p11 = f10 * s12 + f11 * s22
        p21 = f20 * s12 + f21 * s22
        f[a, 0] -= w * (p00 * g00 + p01 * g01)
        f[a, 1] -= w * (p10 * g00 + p11 * g01)
        f[a, 2] -= w * (p20 * g00 + p21 * g01)
        f[b, 0] -= w * (p00 * g10 + p01 * g11)
        f[b, 1] -= w * (p10 * g10 + p11 * g11)
        f[b, 2] -= w * (p20 * g10 + p21 * g11)
        f[c, 0] -= w * (p00 * g20 + p01 * g21)
        f[c, 1] -= w * (p10 * g20 + p11 * g21)
        f[c, 2] -= w * (p20 * g20 + p21 * g21)
        # follower pressure on the outer side, area vector of the deformed triangle
        ux, uy, uz = xb0 - xa0, xb1 - xa1, xb2 - xa2
        vx, vy, vz = xc0 - xa0, xc1 - xa1, xc2 - xa2
        nx = 0.5 * (uy * vz - uz * vy)
        ny = 0.5 * (uz * vx - ux * vz)
        nz = 0.5 * (ux * vy - uy * vx)
        cx = (xa0 + xb0 + xc0) / 3.0
        cy = (xa1 + xb1 + xc1) / 3.0
        vol += 0.5 * (cx * nx + cy * ny)
        px, py, pz = -pressure * nx / 3.0, -pressure * ny / 3.0, -pressure * nz / 3.0
        add_to_row(fp, a, px, py, pz)
        add_to_row(fp, b, px, py, pz)
        add_to_row(fp, c, px, py, pz)
        turn = (nx * tc[e, 5] + ny * tc[e, 6] + nz * tc[e, 7]) / tc[e, 8]
        if worst == worst and not turn >= worst:  # turn < worst, or the first NaN (kept: the check stops on it)
            worst = turn
            worst_e = np.int64(e)
    for i in range(n):
        f[i, 0] += fp[i, 0]
        f[i, 1] += fp[i, 1]
        f[i, 2] += fp[i, 2]
    return energy, vol, worst, worst_e


@njit(cache=True, nogil=True)
def _shell_forces_kernel(x0, u, x, tri, tc, lo, hi, k_plane, nu, pressure, f, fp, tension_only, hinges, hc, h_lo,
                         h_hi):  # pragma: no cover - compiled
    """:func:`_membrane_forces_kernel` (``f`` zeroed first) then the hinges ``h_lo:h_hi`` of
    :func:`~fem_grains.solver.boundaries.membrane_bending._hinge_forces` at the same x, in one
    call (``hinges`` (h, 4) uint32, ``hc`` (h, 3); none: h_lo = h_hi). Returns the membrane
    kernel's (energy with the hinges', volume, worst turn, its triangle) and the hinges'
    count of atan2 calls."""
    e, vol, worst, we = _membrane_forces_kernel(x0, u, x, tri, tc, lo, hi, k_plane, nu, pressure, f, fp,
                                                tension_only, True)
    n_atan2 = 0
    if h_hi > h_lo:
        e_b, n_atan2 = _hinge_forces(x, hinges, hc, h_lo, h_hi, f)
        e += e_b
    return e, vol, worst, we, n_atan2


@njit(cache=True, fastmath=True, nogil=True)
def _advance_kernel(u, v, f, fp, inv_m, drive_ring, drive_comp, rims, dt, damp, fp_old, f_driven_old, driven,
                    du):  # pragma: no cover - compiled
    """One central-difference step of the membrane (flat (3n,) arrays): Eqs. 3-2 to 3-4 with
    mass-proportional damping on the free dofs (as
    :func:`~fem_grains.solver.kernels.central_difference_update`); a driven dof (``drive_ring``
    0 / 1: bottom / top rim, -1: free) takes the rim's displacement ``rims[ring, drive_comp]``
    and the velocity of that move. Keeps the pressure forces and the driven dofs' forces of the
    old state (``fp_old``, ``f_driven_old``) and the increment ``du`` for the work of the step.
    Returns the damping work."""
    for k in range(driven.shape[0]):
        f_driven_old[k] = f[driven[k]]
    c1 = 1.0 - 0.5 * damp * dt
    c2 = 1.0 / (1.0 + 0.5 * damp * dt)
    w_damp = 0.0
    for i in range(u.shape[0]):
        fp_old[i] = fp[i]
        u_old = u[i]
        ring = drive_ring[i]
        if ring >= 0:
            u[i] = rims[ring, drive_comp[i]]
            du[i] = u[i] - u_old
            v[i] = du[i] / dt
        else:
            v_old = v[i]
            v_new = (c1 * v_old + dt * f[i] * inv_m[i]) * c2
            v_mid = 0.5 * (v_old + v_new)
            w_damp += damp * v_mid * v_mid * dt / inv_m[i]
            v[i] = v_new
            u[i] = u_old + dt * v_new
            du[i] = u[i] - u_old
    return w_damp


@njit(cache=True, fastmath=True, nogil=True)
def _close_kernel(fp_old, fp, du, f_driven_old, f, driven, mass, free, v):  # pragma: no cover - compiled
    """The step's pressure work and rim work (trapezoidal rule) and the kinetic energy of the
    free dofs (flat (3n,) arrays)."""
    w_p = 0.0
    for i in range(du.shape[0]):
        w_p += (fp_old[i] + fp[i]) * du[i]
    w_r = 0.0
    for k in range(driven.shape[0]):
        d = driven[k]
        w_r += (f_driven_old[k] + f[d]) * du[d]
    ke = 0.0
    for i in range(v.shape[0]):
        if free[i]:
            ke += mass[i] * v[i] * v[i]
    return 0.5 * w_p, -0.5 * w_r, 0.5 * ke


@njit(cache=True, nogil=True)
def _pack_rows(u, nodes, out):  # pragma: no cover - compiled
    """out[k] = the (3,) displacement of local node ``nodes[k]`` in the flat ``u``."""
    for k in range(nodes.shape[0]):
        for c in range(3):
            out[k, c] = u[3 * nodes[k] + c]


@njit(cache=True, nogil=True)
def _place_rows(rows_in, rows, out):  # pragma: no cover - compiled
    """out[rows[k]] = rows_in[k] (the received rows into the contact array's order)."""
    for k in range(rows.shape[0]):
        for c in range(3):
            out[rows[k], c] = rows_in[k, c]


@njit(cache=True, nogil=True)
def _gather_contact_u(x0c, u, grain_nodes, mx, xc, xc_prev, duc, fc):  # pragma: no cover - compiled
    """The contact node array: grain row k at its reference ``x0c[k]`` plus the displacement of
    node ``grain_nodes[k]`` of the flat ``u`` (one rank: the model's own u and the rows' nodes;
    under MPI the gathered rows, flat, and 0, 1, 2, ...), then the membrane's current positions
    ``mx``; its increment since the last call; the contact force buffer zeroed. Returns the
    largest squared increment of a row, m^2 (the live contact's drift bound,
    :meth:`_LiveListContact.step_lean`)."""
    big = 0.0
    n_g = grain_nodes.shape[0]
    for k in range(xc.shape[0]):
        mv = 0.0
        for c in range(3):
            if k < n_g:
                xk = x0c[k, c] + u[3 * grain_nodes[k] + c]
            else:
                xk = mx[k - n_g, c]
            xc[k, c] = xk
            d = xk - xc_prev[k, c]
            duc[k, c] = d
            mv += d * d
            xc_prev[k, c] = xk
            fc[k, c] = 0.0
        if mv > big:
            big = mv
    return big


@njit(cache=True, nogil=True)
def _scatter_contact(fc, grain_nodes, rows, f, mf):  # pragma: no cover - compiled
    """Contact forces of the rows ``rows`` to the owned local nodes ``grain_nodes`` of the flat
    force ``f``, and of the membrane rows (the last ones) to the membrane's ``mf`` (n, 3)."""
    for k in range(grain_nodes.shape[0]):
        for c in range(3):
            f[3 * grain_nodes[k] + c] += fc[rows[k], c]
    n_g = fc.shape[0] - mf.shape[0]
    for i in range(mf.shape[0]):
        for c in range(3):
            mf[i, c] += fc[n_g + i, c]


@njit(cache=True, nogil=True)
def _ring_area(x0, u, ring):  # pragma: no cover - compiled
    """Area inside the closed polygon of the nodes ``ring`` at x0 + u, projected on z (shoelace
    formula, the x y-terms and the y x-terms summed apart as np.dot did)."""
    n = ring.shape[0]
    s1 = 0.0
    s2 = 0.0
    for k in range(n):
        a = ring[k]
        b = ring[(k + 1) % n]
        xa, ya = x0[a, 0] + u[a, 0], x0[a, 1] + u[a, 1]
        xb, yb = x0[b, 0] + u[b, 0], x0[b, 1] + u[b, 1]
        s1 += xa * yb
        s2 += ya * xb
    return 0.5 * abs(s1 - s2)


@njit(cache=True, nogil=True)
def _ring_areas(x0, u, bottom, top):  # pragma: no cover - compiled
    """(:func:`_ring_area` of ``bottom``, of ``top``) in one call."""
    return _ring_area(x0, u, bottom), _ring_area(x0, u, top)


@njit(cache=True, fastmath=True, nogil=True)
def _dot(a, b):  # pragma: no cover - compiled
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


def reference_gradients(x: npt.NDArray, tri: npt.NDArray) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray]:
    """Shape-function gradients of every reference triangle in an orthonormal in-plane frame
    (m, 3, 2), its area A_0 (m,) and unit normal (m, 3). InputError for a degenerate triangle."""
    p = x[tri]
    d1 = p[:, 1] - p[:, 0]
    d2 = p[:, 2] - p[:, 0]
    n = np.cross(d1, d2)
    nn = np.linalg.norm(n, axis=1)
    l1 = np.linalg.norm(d1, axis=1)
    if np.any(nn <= 1e-12 * l1 ** 2):
        raise InputError(f"membrane: {int(np.count_nonzero(nn <= 1e-12 * l1 ** 2))} degenerate triangle(s)")
    n_hat = n / nn[:, None]
    e1 = d1 / l1[:, None]
    e2 = np.cross(n_hat, e1)
    # local coordinates of the corners: (0, 0), (l1, 0), (d2.e1, d2.e2)
    a2, b2 = np.einsum("ij,ij->i", d2, e1), np.einsum("ij,ij->i", d2, e2)
    det = l1 * b2
    # inverse of D0 = [[l1, a2], [0, b2]]
    inv = np.zeros((len(tri), 2, 2))
    inv[:, 0, 0] = 1.0 / l1
    inv[:, 0, 1] = -a2 / det
    inv[:, 1, 1] = l1 / det
    grad = np.empty((len(tri), 3, 2))
    grad[:, 1] = inv[:, 0, :]
    grad[:, 2] = inv[:, 1, :]
    grad[:, 0] = -(grad[:, 1] + grad[:, 2])
    # gradients with respect to the in-plane reference coordinates along (e1, e2): the kernel's
    # F = sum_a x_a grad_a^T (3 x 2) maps them to the current 3D positions
    return np.ascontiguousarray(grad), 0.5 * nn, np.ascontiguousarray(n_hat)


@njit(cache=True, nogil=True)
def _live_contact_kernel(x, du, forces, slaves, xs, live_points, check, track, skin_ref, skin_lim2, live_ref,
                         live_lim2, node_body, tri, tri_body, pp, pt, radius, n_point, n_tri, n_body, n_bary, n_dist,
                         n_region, n_normal, k_n, k_t, nbody, all_pairs, mu_all, pkeys, pmus, h_key, h_ft, h_f,
                         h_slave, h_m, h_w, node_area, o_slave, o_tri, o_body, o_gap, o_fn, o_ft, o_f, o_normal,
                         o_bary, o_slip, o_key, pressure, g_key, g_ft, g_f, g_slave, g_m, g_w
                         ):  # pragma: no cover - compiled
    """One step of :class:`_LiveListContact` in one compiled call, when neither list is stale.

    With ``check``, the skin rule (some tracked row ``track[i]`` moved more than sqrt(skin_lim2)
    from ``skin_ref[i]``) and the live list's rule (sqrt(live_lim2) from ``live_ref[i]``) are
    evaluated exactly; without it the caller's bound says neither can hold. Then the rows of
    the live pairs' slaves (``live_points``, the only ones the narrow phase reads) are gathered
    into ``xs``, the same narrow phase
    (:func:`~fem_grains.solver.contact.narrow_phase.nearest_triangles_kernel`) runs on the live
    pairs ``pp, pt`` and the same law
    (:func:`~fem_grains.solver.contact.node_to_surface._deformable_kernel`) as
    :meth:`SurfaceContact.step`, and the friction history of the new active contacts is sorted
    by key (stably, as there) into the ``g_*`` buffers.

    Returns (stale, n_active, dissipation, stored energy, work, largest squared move since the
    skin's list, since the live list; -1 without ``check``); ``stale``: nothing was done (the
    caller takes the full path, which rebuilds or refreshes)."""
    mv_skin = -1.0
    mv_live = -1.0
    if check:
        mv_skin = 0.0
        mv_live = 0.0
        for i in range(track.shape[0]):
            j = track[i]
            d = (x[j, 0] - skin_ref[i, 0]) ** 2 + (x[j, 1] - skin_ref[i, 1]) ** 2 + (x[j, 2] - skin_ref[i, 2]) ** 2
            mv_skin = max(mv_skin, d)
            d = (x[j, 0] - live_ref[i, 0]) ** 2 + (x[j, 1] - live_ref[i, 1]) ** 2 + (x[j, 2] - live_ref[i, 2]) ** 2
            mv_live = max(mv_live, d)
        if mv_skin > skin_lim2 or mv_live > live_lim2:
            return True, 0, 0.0, 0.0, 0.0, mv_skin, mv_live
    for k in range(live_points.shape[0]):
        i = live_points[k]
        j = slaves[i]
        xs[i, 0], xs[i, 1], xs[i, 2] = x[j, 0], x[j, 1], x[j, 2]
    nc = nearest_triangles_kernel(xs, node_body, x, tri, tri_body, pp, pt, radius, n_point, n_tri, n_body, n_bary,
                                  n_dist, n_region, n_normal)
    na, diss, stored, work = _deformable_kernel(
        nc, n_point, n_tri, n_body, n_bary, n_dist, n_normal, slaves, node_body, tri, du, k_n, k_t, nbody,
        all_pairs, mu_all, pkeys, pmus, h_key, h_ft, h_f, h_slave, h_m, h_w, forces, node_area,
        o_slave, o_tri, o_body, o_gap, o_fn, o_ft, o_f, o_normal, o_bary, o_slip, o_key, pressure)
    order = np.argsort(o_key[:na], kind="mergesort")
    for q in range(na):
        r = order[q]
        g_key[q] = o_key[r]
        g_slave[q] = o_slave[r]
        for c in range(3):
            g_ft[q, c] = o_ft[r, c]
            g_f[q, c] = o_f[r, c]
            g_m[q, c] = tri[o_tri[r], c]
            g_w[q, c] = o_bary[r, c]
    return False, na, diss, stored, work, mv_skin, mv_live


class _LiveListContact(SurfaceContact):
    """:class:`~fem_grains.solver.contact.node_to_surface.SurfaceContact` whose narrow phase meets
    only the *live* candidates: a second Verlet level inside the skin's list. At a refresh (a new
    list, or some watched node moved more than ``margin / 2`` since the last refresh) the pairs
    whose exact distance exceeds ``search_radius + margin`` are left out; until the next one no
    point and no triangle has moved by ``margin / 2``, so their distance stays above the search
    radius and the narrow phase would have ignored them: the same contacts, in the same order,
    bitwise (the membrane hugs the grains, so about half the list is live)."""

    def __init__(self, *args, margin: float, **kwargs):
        super().__init__(*args, **kwargs)
        self.margin = check_positive(margin, "live-list margin (m)", "membrane contact")
        self._x_live = None
        self._live = (self._pp, self._pt)
        self.n_refresh = 0
        self._lean_bufs = None
        self._lean_flip = 0
        self._lean_last = None
        self._lean_scalars = None
        self._xs_lean = None
        self._lean_args = None
        self._drift = [math.inf, math.inf]
        self.n_exact_checks = 0
        self.n_full_steps = 0

    def _narrow_candidates(self, x, xs, xt, rebuilt):
        if xt is None:  # the caller decided the rebuild: nothing watched, the whole list
            return self._pp, self._pt
        if rebuilt or self._x_live is None or self._x_live.shape != xt.shape or \
                _max_move_sq(xt, self._x_live) > (0.5 * self.margin) ** 2:
            self._live = prune_pairs(xs, x, self.triangles, self._pp, self._pt, self.search_radius + self.margin)
            self._x_live = np.array(xt, dtype=np.float64, copy=True)
            self.n_refresh += 1
        return self._live

    # ------------------------------------------------------------------ lean step
    def step_lean(self, x: npt.NDArray, du: npt.NDArray, forces: npt.NDArray,
                  max_move_sq: float | None = None) -> tuple[float, float]:
        """:meth:`step` (the skin rule deciding) without building its :class:`ContactStep`: the
        same contacts, forces, energies and friction history, bitwise. While neither the skin's
        list nor the live list is stale (nearly every step) it is one compiled call
        (:func:`_live_contact_kernel`), with the history written into reused buffers; otherwise
        the full :meth:`step`. The step's record, when someone asks, is :meth:`last_step`.

        ``max_move_sq``: the largest squared increment ``|du|^2`` of a row of ``x`` since the
        last call (the caller's gather computes it for free). Summed as a bound on how far any
        row has moved since each list was made, it spares the exact check of both rules until
        the bound comes within 1e-6 of one of them (then the check is :meth:`step`'s, so the
        lists are rebuilt and refreshed at the same steps). None: checked every call.

        Returns (stored penalty energy, frictional dissipation of the step), J."""
        self._lean_last = None
        drift = self._drift
        if max_move_sq is None:
            drift[0] = drift[1] = math.inf
        else:
            step_move = math.sqrt(max_move_sq)
            drift[0] += step_move
            drift[1] += step_move
        args = self._lean_args
        if args is None or args[0] is not self._live or args[1] is not self.tracker._x_ref or \
                args[2] is not self._x_live or args[3] is not self._out or args[4] is not self._near:
            args = self._lean_prepare(x, du, forces)
        if args is not None:
            # the history is read from the current arrays and written into the other buffer
            self._lean_flip ^= 1
            g = self._lean_bufs[self._lean_flip]
            check = drift[0] > args[5] or drift[1] > args[6]
            stale, na, diss, stored, work, mv_skin, mv_live = _live_contact_kernel(
                x, du, forces, *args[7], check, *args[8], self.hist_key, self.hist_ft, self.hist_f, self.hist_slave,
                self.hist_m, self.hist_w, *args[9], *g)
            if check:  # the exact moves: the bounds start again from them
                self.n_exact_checks += 1
                drift[0], drift[1] = math.sqrt(mv_skin) * (1.0 + 1e-12), math.sqrt(mv_live) * (1.0 + 1e-12)
            if not stale:
                self.hist_key, self.hist_ft, self.hist_f, self.hist_slave, self.hist_m, self.hist_w = (
                    a[:na] for a in g)
                self.n_steps += 1
                self._lean_scalars = (na, diss, stored, work)
                return stored, diss
        builds, refreshes = self.tracker.n_builds, self.n_refresh
        self.n_full_steps += 1
        st = self.step(x, du, forces)
        if self.tracker.n_builds != builds:
            drift[0] = 0.0
        if self.n_refresh != refreshes:
            drift[1] = 0.0
        self._lean_last = st
        self._lean_scalars = (st.n_active, st.dissipation, st.stored_energy, st.work)
        return st.stored_energy, st.dissipation

    def _lean_prepare(self, x, du, forces):
        """The lean kernel's arguments for the current lists (None while :meth:`step` has not made
        both yet): the work buffers grown to one contact per live pair, the live pairs' slaves,
        the two reused history buffers."""
        self._lean_args = None
        if self.tracker._x_ref is None or self._x_live is None or not self._tracking_set or self._out is None \
                or self._x_live.shape != self.tracker._x_ref.shape:
            self._drift[0] = self._drift[1] = math.inf
            return None
        self._check_arrays(x, du, forces)
        k = self._live[0].shape[0]  # at most one contact per live pair
        if self._out[0].shape[0] < k:  # step's work buffers, grown as step grows them
            cap = max(16, int(1.5 * k))
            self._out = (np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64),
                         np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap),
                         np.empty((cap, 3)), np.empty((cap, 3)), np.empty((cap, 3)),
                         np.empty((cap, 3)), np.empty(cap, dtype=np.bool_), np.empty(cap, dtype=np.int64))
        cap = self._out[0].shape[0]
        if self._lean_bufs is None or self._lean_bufs[0][0].shape[0] < cap:
            self._lean_bufs = [(np.empty(cap, np.int64), np.empty((cap, 3)), np.empty((cap, 3)),
                                np.empty(cap, np.int64), np.empty((cap, 3), np.int64), np.empty((cap, 3)))
                               for _ in range(2)]
        if self._xs_lean is None:
            self._xs_lean = np.zeros((self.surface_nodes.size, 3))
        track = self._track_idx if self._track_idx is not None else self.surface_nodes
        half_skin, half_margin = 0.5 * self.tracker.skin, 0.5 * self.margin
        pp, pt = self._live
        # a bound within 1e-6 of a limit: the exact check (round-off of the summed bound)
        self._lean_args = (
            self._live, self.tracker._x_ref, self._x_live, self._out, self._near,
            (1.0 - 1e-6) * half_skin, (1.0 - 1e-6) * half_margin,
            (self.surface_nodes, self._xs_lean, np.unique(pp)),
            (track, self.tracker._x_ref, half_skin ** 2, self._x_live, half_margin ** 2, self._node_body,
             self.triangles, self._tri_body, pp, pt, self.search_radius, *self._near, self.k_n, self.k_t,
             self.nbody, self._all_pairs, self._mu_all, self._pkeys, self._pmus),
            (self.node_area, *self._out, self._pressure))
        return self._lean_args

    def reset_drift(self) -> None:
        """Forget the drift bounds of :meth:`step_lean` (after the positions were replaced, e.g.
        a checkpoint loaded): the next call checks both rules exactly."""
        self._drift = [math.inf, math.inf]

    def last_step(self) -> ContactStep | None:
        """The :class:`ContactStep` of the last :meth:`step_lean` (built from its buffers, copied:
        as :meth:`step` returns it), None before the first."""
        if self._lean_last is None and self._lean_scalars is not None:
            na, diss, stored, work = self._lean_scalars
            slave, mtri, mbody, gap, fn, ft, f, normal, bary, slip, _ = (a[:na].copy() for a in self._out)
            self._lean_last = ContactStep(
                n_active=na, slave=slave, master_tri=mtri, master_body=self.body_ids[mbody], gap=gap, fn=fn, ft=ft,
                force=f, normal=normal, bary=bary, slipping=slip, pressure=self._pressure, dissipation=diss,
                stored_energy=stored, work=work, rebuilt=False, n_candidates=int(self._pp.shape[0]))
        return self._lean_last

    @property
    def n_active_last(self) -> int:
        """Active contacts at the last :meth:`step_lean`."""
        return 0 if self._lean_scalars is None else self._lean_scalars[0]


class Membrane:
    """The membrane body: reference mesh, material, mass, state and energy ledger.

    Parameters
    ----------
    surface
        The triangulated cylinder (:func:`~fem_grains.meshing.membrane.cylinder_surface`).
    thickness
        Wall thickness t, m (> 0; scene default 0.3 mm).
    E, nu
        Young's modulus (Pa, > 0) and Poisson's ratio (-1 < nu < 0.5); the thesis's latex
        membrane: 125 MPa, 0.49.
    rho
        Density, kg/m^3 (> 0; natural latex about 930).
    ends
        ``"fixed"`` (the rims follow the platens in every component) or ``"sliding"`` (axial
        component only).
    damping
        Mass-proportional damping of the membrane nodes, 1/s (>= 0).
    wrinkling
        Tension-only membrane energy (module docstring).
    bending
        A thin shell: the hinge bending energy of
        :class:`~fem_grains.solver.boundaries.membrane_bending.HingeBending` with
        D = E t^3 / (12 (1 - nu^2)) on top of the membrane (``bending``: that object, or None).

    Attributes
    ----------
    u, v, f
        (n, 3) displacement (m), half-step velocity (m/s), total force at the current time (N).
    strain_energy, kinetic, damping_work, pressure_work, rim_work
        Energy ledger, J.
    volume
        Enclosed volume at the last force evaluation (membrane + platens), m^3.
    worst_turn, worst_element
        Smallest N . n_ref / A_0 over the triangles (< 0: turned inside out) and its triangle.
    """

    def __init__(self, surface: CylinderSurface, thickness: float, E: float, nu: float, rho: float = 930.0,
                 ends: str = "fixed", damping: float = 0.0, wrinkling: bool = False, bending: bool = False):
        where = "membrane"
        if not isinstance(bending, (bool, np.bool_)):
            raise InputError(f"membrane: bending must be true or false, got {bending!r}")
        self.wrinkling = bool(wrinkling)
        self.thickness = check_positive(thickness, "thickness (m)", where)
        self.E = check_positive(E, "Young's modulus E (Pa)", where)
        self.rho = check_positive(rho, "density rho (kg/m^3)", where)
        self.damping = check_positive(damping, "damping (1/s)", where, allow_zero=True)
        try:
            nu = float(nu)
        except (TypeError, ValueError):
            raise InputError(f"membrane: Poisson's ratio nu {nu!r} is not a number") from None
        if not (-1.0 < nu < 0.5):
            raise InputError(f"membrane: Poisson's ratio nu must be in (-1, 0.5), got {nu}")
        if ends not in ("fixed", "sliding"):
            raise InputError(f"membrane: ends must be 'fixed' or 'sliding', got {ends!r}")
        self.nu, self.ends, self.surface = nu, ends, surface
        self.x0 = np.ascontiguousarray(surface.x, dtype=np.float64)
        self.tri = np.ascontiguousarray(surface.triangles, dtype=np.int64)
        self.grad, self.a0, self.n_ref = reference_gradients(self.x0, self.tri)
        self.a0t = self.a0 * self.thickness
        self._tc_of = None  # what tri_consts was packed from (see tri_consts)
        self.k_plane = self.E / (1.0 - self.nu ** 2)
        n = len(self.x0)
        self.n = n
        self.node_area = np.bincount(self.tri.ravel(), np.repeat(self.a0 / 3.0, 3), minlength=n)
        self.node_mass = self.rho * self.thickness * self.node_area
        self.mass = np.repeat(self.node_mass, 3)
        self.bottom, self.top = surface.bottom, surface.top
        self._bottom_ring = np.ascontiguousarray(self.bottom, dtype=np.int64)
        self._top_ring = np.ascontiguousarray(self.top, dtype=np.int64)
        self.free = np.ones(3 * n, dtype=np.uint8)
        ends_nodes = np.concatenate([self.bottom, self.top])
        comps = (0, 1, 2) if ends == "fixed" else (2,)
        for c in comps:
            self.free[3 * ends_nodes + c] = 0
        self.driven = np.flatnonzero(self.free == 0)
        # which rim drives each dof (-1: free) and along which component
        # (int8: the update streams them every step; 14 bytes a dof fewer than int64)
        self._drive_ring = np.full(3 * n, -1, np.int8)
        self._drive_comp = np.tile(np.arange(3, dtype=np.int8), n)
        for ring, nodes in ((0, self.bottom), (1, self.top)):
            for c in comps:
                self._drive_ring[3 * np.asarray(nodes, dtype=np.int64) + c] = ring
        self._rims = np.zeros((2, 3))
        self.inv_m = np.where(self.free > 0, 1.0 / self.mass, 0.0)
        self.u = np.zeros((n, 3))
        self.v = np.zeros((n, 3))
        self.f = np.zeros((n, 3))
        self.fp = np.zeros((n, 3))
        self._x = self.x0.copy()
        self._du = np.zeros((n, 3))
        self._fp_old = np.zeros((n, 3))
        self._f_driven_old = np.zeros(len(self.driven))
        self.strain_energy = 0.0
        self.kinetic = 0.0
        self.damping_work = 0.0
        self.pressure_work = 0.0
        self.rim_work = 0.0
        self.volume = self.enclosed_volume()
        self.worst_turn, self.worst_element = 1.0, -1
        self.pressure = 0.0
        #: the thin shell's hinge bending (None: a membrane alone); rest angles from x0
        self.bending = HingeBending(self.x0, self.tri, bending_rigidity(self.E, self.thickness, self.nu)) \
            if bending else None
        # the fused force kernel's empty hinge arguments of a membrane alone
        self._no_hinges = (np.zeros((0, 4), np.uint32), np.zeros((0, 3)), 0, 0)

    # ------------------------------------------------------------------ geometry
    @property
    def tri_consts(self) -> npt.NDArray[np.float64]:
        """(m, 9) per-triangle constants of the force kernel (:func:`_pack_triangle_constants` of
        ``grad``, ``a0t``, ``n_ref``, ``a0``), repacked whenever one of those arrays is replaced
        (e.g. by :meth:`set_reference`)."""
        of = self._tc_of
        if of is None or of[0] is not self.grad or of[1] is not self.a0t or of[2] is not self.n_ref or \
                of[3] is not self.a0 or of[4] is not self.tri:
            if len(self.x0) >= 2 ** 32:
                raise InputError(f"membrane: {len(self.x0)} nodes do not fit the kernel's uint32 node ids")
            self._tc = _pack_triangle_constants(self.grad, self.a0t, self.n_ref, self.a0)
            self._tri32 = np.ascontiguousarray(self.tri, dtype=np.uint32)
            self._tc_of = (self.grad, self.a0t, self.n_ref, self.a0, self.tri)
        return self._tc

    @property
    def x(self) -> npt.NDArray[np.float64]:
        """(n, 3) current positions, m."""
        return self.x0 + self.u

    def enclosed_volume(self, x: npt.NDArray | None = None) -> float:
        """Volume enclosed by the membrane and the two platens (normal to z), m^3: the divergence
        theorem V = (1/2) sum_t (c_x N_x + c_y N_y) over the membrane triangles."""
        x = self.x if x is None else x
        p = x[self.tri]
        n = 0.5 * np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        c = p.mean(axis=1)
        return float(0.5 * np.sum(c[:, 0] * n[:, 0] + c[:, 1] * n[:, 1]))

    def end_areas(self, x: npt.NDArray | None = None) -> tuple[float, float]:
        """Areas (m^2) enclosed by the bottom and the top rim (their current polygons, shoelace
        formula): the platen discs that close the membrane's surface, on which a fluid at the
        confining pressure would act (the lab's cap area)."""
        if x is None:  # the current state, without forming x (each servo asks every step): one call
            return _ring_areas(self.x0, self.u, self._bottom_ring, self._top_ring)
        zero = np.zeros_like(x)
        return (_ring_area(x, zero, self._bottom_ring), _ring_area(x, zero, self._top_ring))

    def radius_profile(self) -> tuple[npt.NDArray, npt.NDArray]:
        """Mean radius (m) of every ring against its mean height (m): the barrelling profile."""
        s = self.surface
        x = self.x.reshape(s.n_rings, s.n_theta, 3)
        r = np.hypot(x[..., 0] - s.center[0], x[..., 1] - s.center[1]).mean(axis=1)
        return x[..., 2].mean(axis=1), r

    def set_reference(self, x: npt.NDArray | None = None) -> float:
        """Make the shape ``x`` ((n, 3) positions, m; default the current one) the membrane's
        stress-free reference (a membrane fitted on its sample: ``membrane_fit``).

        Each triangle's reference gradients, area A_0 and normal are recomputed on ``x``; its
        rubber volume A_0 t is kept (an incompressible sheet that was stretched is thinner), and
        so are the nodal masses and the displacement bookkeeping (``x0``, ``u``, the rims).
        Returns the strain energy this releases (J): that of ``x`` under the old reference
        minus that under the new one (zero up to round-off).
        """
        x = np.ascontiguousarray(self.x if x is None else x, dtype=np.float64)
        if x.shape != self.x0.shape:
            raise InputError(f"membrane: a reference of shape {x.shape}, the membrane has {self.x0.shape}")
        f, fp = np.zeros_like(x), np.zeros_like(x)
        before = _membrane_forces(x, self.tri, self.grad, self.a0t, self.k_plane, self.nu, 0.0, self.n_ref,
                                  self.a0, f, fp, self.wrinkling)[0]
        self.grad, self.a0, self.n_ref = reference_gradients(x, self.tri)
        f[:] = 0.0
        after = _membrane_forces(x, self.tri, self.grad, self.a0t, self.k_plane, self.nu, 0.0, self.n_ref,
                                 self.a0, f, fp, self.wrinkling)[0]
        if self.bending is not None:  # the rest angles (and hinge stiffnesses) too
            before += self.bending.energy(x)
            self.bending.set_reference(x)
            after += self.bending.energy(x)
        return float(before - after)

    # ------------------------------------------------------------------ stepping
    def compute_forces(self, pressure: float, triangles: slice | None = None) -> None:
        """Total force at the current state: internal + follower pressure (outer side) in ``f``;
        pressure part in ``fp``; energy, volume and the inversion measure updated.
        ``triangles``: only these (a contiguous range; the share of one MPI rank, whose
        forces, energy and volume the caller sums over the ranks)."""
        self.pressure = float(pressure)
        if triangles is None:
            lo, hi = 0, len(self.tri)
        else:
            lo, hi = triangles.indices(len(self.tri))[:2]
        # one compiled call: x = x0 + u, f zeroed, the triangles' forces (packed constants), then
        # the shell's hinges in proportion to this block of triangles (the same order of sums as
        # the triangles' kernel followed by HingeBending.add_forces: bitwise the same)
        tc = self.tri_consts
        hb = self.bending
        if hb is None:
            hinges, hc, h_lo, h_hi = self._no_hinges
        else:
            hc = hb.hinge_consts
            hinges = hb._h32
            h_lo, h_hi = hb.block(triangles, len(self.tri))
        e, vol, worst, we, n_atan2 = _shell_forces_kernel(
            self.x0, self.u, self._x, self._tri32, tc, np.uint64(lo), np.uint64(hi), self.k_plane, self.nu,
            self.pressure, self.f, self.fp, self.wrinkling, hinges, hc, np.uint64(h_lo), np.uint64(h_hi))
        if hb is not None:
            hb.n_atan2 = n_atan2
        self.strain_energy, self.volume, self.worst_turn, self.worst_element = e, vol, worst, we

    def advance(self, dt: float, rim_bottom: npt.NDArray, rim_top: npt.NDArray) -> None:
        """Central-difference update t -> t + dt from the force ``f`` at t (Eqs. 3-2 to 3-4);
        the rims take the displacements ``rim_bottom`` / ``rim_top`` (3-vectors, m; only z is
        used with sliding ends)."""
        self._rims[0], self._rims[1] = rim_bottom, rim_top
        self.damping_work += _advance_kernel(self.u.reshape(-1), self.v.reshape(-1), self.f.reshape(-1),
                                             self.fp.reshape(-1), self.inv_m, self._drive_ring, self._drive_comp,
                                             self._rims, dt, self.damping, self._fp_old.reshape(-1),
                                             self._f_driven_old, self.driven, self._du.reshape(-1))
        self._stepped = True

    def close_step(self) -> None:
        """After the forces at the new state are complete (contact added): the pressure and rim
        work of the step (trapezoidal rule) and the kinetic energy."""
        w_p, w_r, self.kinetic = _close_kernel(self._fp_old.reshape(-1), self.fp.reshape(-1), self._du.reshape(-1),
                                               self._f_driven_old, self.f.reshape(-1), self.driven, self.mass,
                                               self.free, self.v.reshape(-1))
        if getattr(self, "_stepped", False):
            self.pressure_work += w_p
            self.rim_work += w_r
            self._stepped = False

    def stable_time_step(self, node_springs: npt.NDArray | None = None, iterations: int = 200) -> float:
        """Critical step 2 / omega_max of the membrane's lumped system (Eq. 3-5) by power iteration
        on the stiffness linearised at the reference state, with ``node_springs`` (N/m, per
        node, all directions) closed; the Rayleigh quotient guarded by its residual as in
        :func:`~fem_grains.solver.time.stability.critical_time_step`."""
        n = self.n
        springs = np.zeros(n) if node_springs is None else np.asarray(node_springs, dtype=np.float64)
        k3 = np.repeat(springs, 3)
        free = self.free.astype(np.float64)
        scale = 1e-7 * self.surface.radius
        f = np.zeros((n, 3))
        fp = np.zeros((n, 3))
        xs = np.sin(np.arange(3 * n) * 12.9898 + 0.3) * free
        theta, theta_old, res = 0.0, 0.0, np.inf
        f_bend0 = np.zeros((n, 3))
        if self.bending is not None:  # linearised at x0: the difference from the force there
            self.bending.add_forces(self.x0, f_bend0)
        for it in range(1, iterations + 1):
            xs /= math.sqrt(float(np.dot(xs * xs, self.mass)))
            f[:] = 0.0
            _membrane_forces(self.x0 + scale * xs.reshape(-1, 3), self.tri, self.grad, self.a0t, self.k_plane,
                             self.nu, 0.0, self.n_ref, self.a0, f, fp)
            if self.bending is not None:
                self.bending.add_forces(self.x0 + scale * xs.reshape(-1, 3), f)
                f -= f_bend0
            kx = (-f.reshape(-1) / scale + k3 * xs) * free
            theta = float(np.dot(xs, kx))
            ax = kx / self.mass
            r = ax - theta * xs
            res = math.sqrt(float(np.dot(r * r, self.mass))) / max(theta, 1e-300)
            xs = ax
            if it % 10 == 0:
                if abs(theta - theta_old) <= 1e-4 * theta:
                    break
                theta_old = theta
        lam = theta * (1.0 + min(res, 0.05))
        return 2.0 / math.sqrt(lam)

    def ledger(self) -> dict[str, float]:
        """The membrane's energies, J."""
        return {"strain": self.strain_energy, "kinetic": self.kinetic, "damping": self.damping_work,
                "pressure_work": self.pressure_work, "rim_work": self.rim_work}

    # ------------------------------------------------------------------ checkpoint
    def state(self) -> dict[str, npt.NDArray | float]:
        return {"u": self.u.copy(), "v": self.v.copy(), "f": self.f.copy(), "fp": self.fp.copy(),
                "damping_work": self.damping_work, "pressure_work": self.pressure_work, "rim_work": self.rim_work,
                "strain_energy": self.strain_energy, "volume": self.volume, "pressure": self.pressure,
                "worst_turn": self.worst_turn, "worst_element": float(self.worst_element)}

    def load_state(self, d) -> None:
        for key in ("u", "v", "f", "fp"):
            a = np.asarray(d[key], dtype=np.float64)
            if a.shape != (self.n, 3):
                raise InputError(f"membrane: checkpoint state {key!r} has shape {a.shape}, this membrane "
                                 f"has {(self.n, 3)} (another element size?)")
            getattr(self, key)[:] = a
        self.damping_work, self.pressure_work, self.rim_work = (float(d[k]) for k in
                                                                ("damping_work", "pressure_work", "rim_work"))
        # what the last force evaluation left (the enclosed volume is read before the next one,
        # e.g. by a servo's area); older checkpoints without them: recomputed from u
        if "volume" in d:
            self.strain_energy, self.volume, self.pressure, self.worst_turn = (
                float(d[k]) for k in ("strain_energy", "volume", "pressure", "worst_turn"))
            self.worst_element = int(d["worst_element"])
        else:
            self.volume = self.enclosed_volume()
        self.close_step()


class MembraneInteraction(Interaction):
    """The membrane in the explicit solver: it owns and advances its nodes, applies the
    confining pressure and touches the grains (module docstring).

    Parameters
    ----------
    membrane
        The :class:`Membrane` body.
    pressure
        ``pressure(t)``: confining pressure on the outer side, Pa.
    rims
        ``rims(t) -> (bottom, top)``: displacements (3-vectors, m) of the platens' rims at t
        (e.g. from the platens' positions); default: fixed.
    mu
        Coulomb coefficient of grain-membrane contact (the scene's grain-grain mu).
    penalty_scale, tangential_scale
        As :class:`~fem_grains.solver.contact.body_contact.BodyContact`: the scale s of the one
        law k = s E A^2 / V on both sides. Default 10: the membrane's column E_m A / t is soft,
        and with s = 1 the penetration p t / (s E_m) lets the membrane's own hoop stiffness
        (E_m t / R^2 against s E_m / t) carry about (t / R)^2 / s of the confining pressure
        (4 % for t / R = 0.2); at s = 10 it is 0.4 %, and the membrane's step with these springs
        (s E_m / (rho t^2)) stays above the grains' in the shipped scenes (reported).
    contact
        False: no contact with the grains (a membrane alone).
    reach
        Grain surface nodes whose initial distance from the membrane is below ``reach`` (m) take
        part in the contact; default a third of the radius.
    check_every
        Interval (steps) of the inversion and pass-through checks.
    name
        Label (prefix of the history columns).
    """

    hooks = ("apply", "stiffness", "record", "time_step")
    step_collectives = ()

    def __init__(self, membrane: Membrane, pressure: Callable[[float], float],
                 rims: Callable[[float], tuple[npt.NDArray, npt.NDArray]] | None = None, *, mu: float = 0.0,
                 penalty_scale: float = 10.0, tangential_scale: float = 1.0, contact: bool = True,
                 reach: float | None = None, check_every: int = 50, name: str = "membrane"):
        super().__init__()
        self.name = name
        self.membrane = membrane
        self.pressure = pressure
        self.rims = rims if rims is not None else (lambda t: (np.zeros(3), np.zeros(3)))
        self.mu = check_positive(mu, "friction coefficient mu", f"interaction {name!r}", allow_zero=True)
        self.penalty_scale = check_positive(penalty_scale, "penalty_scale", f"interaction {name!r}")
        self.tangential_scale = check_positive(tangential_scale, "tangential_scale", f"interaction {name!r}")
        self.with_contact = bool(contact)
        self.reach = reach
        self.check_every = int(check_every)
        self.contact = None
        self._contact_on = False
        self._comm = None
        self._tri_share = None
        self._last = None
        self._last_lean = False
        self._t_last = None
        self._calls = 0
        self._friction = 0.0
        self._penalty = 0.0
        #: wall time spent in :meth:`apply` (membrane update, forces and its contact), s
        self.time_s = 0.0

    # ------------------------------------------------------------------ set-up
    def attach(self, view) -> None:
        """Pick the grain surface near the membrane, size the penalties, check that every grain
        starts inside the membrane, build the contact (collective).

        Under MPI (module docstring, "Ranks") every rank holds the whole membrane and the
        positions of every grain surface node near it (the *contact node array*, grain rows in
        the order of their partition-independent input index, then the membrane's nodes); each
        rank treats as slaves its owned grain nodes and its share of the membrane's nodes."""
        from fem_grains.solver.active_surface import node_input_index
        from fem_grains.solver.contact.body_contact import oriented_surface_triangles
        from fem_grains.solver.contact.halo import canonical_triangles, triangle_ranks
        from fem_grains.solver.contact.penalty import penalty_stiffness

        mem = self.membrane
        s = mem.surface
        comm = view.comm
        self._comm = comm
        self._t_last = view.t
        self._view = view
        mem.compute_forces(self.pressure(view.t))
        mem.close_step()
        self._k_membrane = np.zeros(mem.n)
        self.grain_nodes = np.zeros(0, np.int64)
        self._rows = np.zeros(0, np.int64)
        self._k_grain = np.zeros(0)
        if not self.with_contact:
            return
        x0 = view.x0.reshape(-1, 3)
        # the owned nodes on an exterior triangle of any rank (a node's triangles may all lie in
        # cells of another rank), as BodyContact's slaves
        tris = oriented_surface_triangles(view)
        flag = view.new_vector()
        f3 = flag.array.reshape(-1, 3)
        f3[np.unique(tris), 0] = 1.0
        flag.scatter_reverse(dolfinx.la.InsertMode.add)
        nodes = np.flatnonzero(f3[: view.n_owned, 0] > 0).astype(np.int64)
        xn = x0[nodes]
        r = np.hypot(xn[:, 0] - s.center[0], xn[:, 1] - s.center[1])
        # every grain must start inside the membrane and between its ends
        z_lo, z_hi = s.z0, s.z0 + s.height
        r_in = s.radius * math.cos(math.pi / s.n_theta)  # the facets' inscribed radius
        tol = 1e-9 * s.height
        out = (r >= r_in) | (xn[:, 2] < z_lo - tol) | (xn[:, 2] > z_hi + tol)
        n_out = comm.allreduce(int(out.sum()))
        if n_out:
            beyond = -np.inf
            if np.any(out):
                beyond = max(float(np.max(r[out] - r_in)), float(np.max(z_lo - xn[out, 2])),
                             float(np.max(xn[out, 2] - z_hi)))
            beyond = comm.allreduce(beyond, op=MPI.MAX)
            bodies = np.unique(np.concatenate(comm.allgather(np.unique(view.node_body[nodes[out]]))))
            raise InputError(f"interaction {self.name!r}: {n_out} surface node(s) of grain(s) "
                             f"{bodies[:10].tolist()}{' ...' if len(bodies) > 10 else ''} start outside the membrane "
                             f"(inscribed radius of its facets {r_in:.4g} m, z in [{z_lo:.4g}, {z_hi:.4g}] m; up to "
                             f"{beyond:.3e} m outside)")
        reach = self.reach if self.reach is not None else s.radius / 3.0
        nin = node_input_index(view)
        own = nodes[r > s.radius - reach]
        own = own[np.argsort(nin[own], kind="stable")]
        # the contact node array's grain rows: every rank's near-membrane nodes by input index
        key = np.concatenate(comm.allgather(nin[own])) if comm.size > 1 else nin[own]
        order = np.argsort(key, kind="stable")
        g_key = key[order]
        n_g = len(g_key)
        self._rows = np.searchsorted(g_key, nin[own]).astype(np.int64)
        self.grain_nodes = own
        parts = comm.allgather((self._rows, x0[own], view.node_body[own].astype(np.int64))) if comm.size > 1 else \
            [(self._rows, x0[own], view.node_body[own].astype(np.int64))]
        x_g = np.zeros((n_g, 3))
        body_g = np.zeros(n_g, np.int64)
        for rows, xr, br in parts:
            x_g[rows], body_g[rows] = xr, br
        self._recv_rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
        self._recv_counts = np.array([3 * len(p[0]) for p in parts], dtype=np.int64)
        self._recv_displs = np.concatenate([[0], np.cumsum(self._recv_counts)[:-1]]).astype(np.int64)
        self._ug = np.zeros((n_g, 3))
        self._ug_rows = np.arange(n_g, dtype=np.int64)
        self._u_send = np.zeros((len(own), 3))
        self._u_recv = np.zeros((n_g, 3))
        self.grain_keys = g_key
        # the grain triangles whose corners are all contact rows (each exterior triangle lives
        # on one rank), as rows, rotated and sorted canonically (partition-independent)
        pos = np.minimum(np.searchsorted(g_key, nin), max(n_g - 1, 0))
        in_g = g_key[pos] == nin if n_g else np.zeros(len(x0), bool)
        tris = tris[np.all(in_g[tris], axis=1)]
        t_rows = pos[tris].astype(np.int64).reshape(-1, 3)
        t_body = view.node_body[tris[:, 0]].astype(np.int64) if len(tris) else np.zeros(0, np.int64)
        if comm.size > 1:
            t_rows = np.concatenate(comm.allgather(t_rows)).reshape(-1, 3)
            t_body = np.concatenate(comm.allgather(t_body))
        t_rows = canonical_triangles(t_rows, g_key)
        t_order = np.argsort(triangle_ranks(g_key[t_rows]), kind="stable") if len(t_rows) else np.zeros(0, np.int64)
        t_rows, t_body = t_rows[t_order], t_body[t_order]
        body_ids = sorted(int(b) for b in view.body_ids)
        self.body = body_ids[-1] + MEMBRANE_BODY_OFFSET
        # penalties: the one law; the softer side (the membrane column) bounds a grain node's
        e_g, a_g, v_g = view.penalty_geometry(own.astype(np.int32))
        k_g = penalty_stiffness(e_g, a_g, v_g, self.penalty_scale)
        k_cap = penalty_stiffness(mem.E, a_g, np.maximum(a_g, 1e-300) * mem.thickness, self.penalty_scale)
        self._k_grain = np.minimum(k_g, k_cap)
        self._k_membrane = penalty_stiffness(mem.E, mem.node_area, mem.node_area * mem.thickness, self.penalty_scale)
        xc0 = np.concatenate([x_g, mem.x0])
        # as a contact master the membrane faces the grains: its triangles turned inward
        tri_all = np.concatenate([t_rows, mem.tri[:, [0, 2, 1]] + n_g])
        tri_body = np.concatenate([t_body, np.full(len(mem.tri), self.body)])
        grains = sorted(set(int(b) for b in body_g))
        edges = np.linalg.norm(xc0[t_rows[:, [1, 2, 0]]] - xc0[t_rows], axis=2).ravel() if len(t_rows) else \
            np.zeros(0)
        fine = min(float(np.percentile(edges, 5)) if edges.size else s.element_size, s.element_size)
        self._radius = 0.25 * fine
        self._x0c = xc0
        self._xc = xc0.copy()
        self._xc_prev = xc0.copy()
        self._duc = np.zeros_like(xc0)
        # the contact forces, under MPI the first rows of the one reduced buffer (then the
        # membrane's own forces and pressure forces, and a row of its energy and volume)
        self._reduce = np.zeros((len(xc0) + (2 * mem.n + 1 if comm.size > 1 else 0), 3))
        self._fc = self._reduce[: len(xc0)]
        # slaves: this rank's grain nodes and its share of the membrane's nodes off the rims (a
        # fixed rim sits on the platen's edge, where the platen holds the grains; it would push
        # on their corners); a sliding rim is one too: free in radius, it must meet the grains
        # it slides onto (off contact, the pressure would draw it in under them)
        rim = np.zeros(mem.n, bool)
        if mem.ends == "fixed":
            rim[mem.bottom] = rim[mem.top] = True
        m_free = np.flatnonzero(~rim)
        m_mine = m_free[comm.rank * len(m_free) // comm.size:(comm.rank + 1) * len(m_free) // comm.size]
        slaves = np.concatenate([self._rows, n_g + m_mine])
        self._slaves = slaves
        k = np.concatenate([self._k_grain, self._k_membrane[m_mine]])
        area = np.concatenate([a_g, mem.node_area[m_mine]])
        node_body = np.concatenate([view.node_body[own].astype(np.int64), np.full(len(m_mine), self.body)])
        err = None
        if grains and len(slaves):
            # the live list's margin: a quarter of the skin (measured on the shipped scene: half
            # of the list live, a refresh every few hundred steps)
            self.contact = _LiveListContact(
                xc0, slaves, tri_all, node_body, tri_body, k, mu=self.mu,
                k_t=self.tangential_scale * k, pairs=[(b, self.body) for b in grains],
                search_radius=self._radius, skin=self._radius, body_ids=body_ids + [self.body],
                node_area=area, margin=0.25 * self._radius)
            try:
                self.contact.check_initial_penetration(xc0, 1e-3 * s.element_size)
            except InputError as e:
                err = str(e)
        errs = [e for e in comm.allgather(err) if e] if comm.size > 1 else [err] if err else []
        if errs:
            raise InputError("; ".join(dict.fromkeys(errs)))
        self._grain_of_node = body_g
        self._contact_on = bool(grains)
        if self._contact_on and comm.size > 1:  # each rank the forces of its block of triangles
            m = len(mem.tri)
            self._tri_share = slice(comm.rank * m // comm.size, (comm.rank + 1) * m // comm.size)
        self.step_collectives = () if comm.size == 1 else (
            "allgatherv of the displacements of the grain surface nodes near the membrane",
            "allreduce (sum) of the membrane-grain contact forces on the contact node array, with the "
            "membrane's own forces, pressure forces, strain energy and volume of each rank's triangles")

    # ------------------------------------------------------------------ stable step
    def stable_time_step(self) -> float:
        """The membrane's critical step with its contact springs closed: on each membrane node
        its own spring and that of the grain nodes facing it, both passes (4 k as
        :class:`~fem_grains.solver.contact.body_contact.BodyContact`, twice)."""
        springs = 8.0 * np.maximum(self._k_membrane, self.tangential_scale * self._k_membrane) if self.with_contact \
            else None
        return self.membrane.stable_time_step(springs)

    def penalty_nodes(self) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.float64]]:
        """Grain nodes in contact with the membrane and the bound 4 k of their penalty."""
        return self.grain_nodes.astype(np.int32), 4.0 * np.maximum(self._k_grain, self.tangential_scale * self._k_grain)

    def stiffness_action(self, x: npt.NDArray, y: npt.NDArray) -> None:
        """y -= 4 k x at the grain nodes that touch the membrane."""
        if len(self.grain_nodes) == 0:
            return
        _, k = self.penalty_nodes()
        y.reshape(-1, 3)[self.grain_nodes] -= k[:, None] * x.reshape(-1, 3)[self.grain_nodes]

    # ------------------------------------------------------------------ stepping
    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Advance the membrane to t (when t is a new time), its forces at t, the contact with
        the grains at t (forces into ``f`` and the membrane's). Under MPI: one allgatherv of the
        grain rows' displacements and one allreduce of the contact forces (module docstring)."""
        t_wall = time.perf_counter()
        mem = self.membrane
        if t > self._t_last:
            bottom, top = self.rims(t)
            mem.advance(t - self._t_last, np.asarray(bottom, dtype=np.float64), np.asarray(top, dtype=np.float64))
            self._t_last = t
        mem.compute_forces(self.pressure(t), self._tri_share)
        if self._contact_on:
            fc = self._fc
            comm = self._comm
            if comm.size == 1:  # the rows are the owned nodes, in order: straight from u
                mv = _gather_contact_u(self._x0c, u, self.grain_nodes, mem._x, self._xc, self._xc_prev, self._duc,
                                       fc)
            else:
                _pack_rows(u, self.grain_nodes, self._u_send)
                comm.Allgatherv(self._u_send, [self._u_recv, self._recv_counts, self._recv_displs, MPI.DOUBLE])
                _place_rows(self._u_recv, self._recv_rows, self._ug)
                mv = _gather_contact_u(self._x0c, self._ug.reshape(-1), self._ug_rows, mem._x, self._xc,
                                       self._xc_prev, self._duc, fc)
            if self.contact is not None:
                # the lean step: the same contacts, its ContactStep built only when asked (last)
                self._penalty, diss = self.contact.step_lean(self._xc, self._duc, fc, mv)
                self._friction += diss
                self._last = None
                self._last_lean = True
            if comm.size > 1:
                # one allreduce: the contact forces, and the membrane's own forces, pressure
                # forces, strain energy and volume of this rank's triangles
                n_c, n_m = fc.shape[0], mem.n
                red = self._reduce
                red[n_c:n_c + n_m] = mem.f
                red[n_c + n_m:n_c + 2 * n_m] = mem.fp
                red[-1, 0], red[-1, 1] = mem.strain_energy, mem.volume
                comm.Allreduce(MPI.IN_PLACE, red, op=MPI.SUM)
                mem.f[:] = red[n_c:n_c + n_m]
                mem.fp[:] = red[n_c + n_m:n_c + 2 * n_m]
                mem.strain_energy, mem.volume = float(red[-1, 0]), float(red[-1, 1])
            _scatter_contact(fc, self.grain_nodes, self._rows, f, mem.f)
        mem.close_step()
        # the membrane is replicated: its own energies are booked on rank 0 (the solver sums
        # the ranks' accumulators), the contact's on the rank of each slave
        lead = self._comm is None or self._comm.rank == 0
        self.stored = (mem.strain_energy + mem.kinetic if lead else 0.0) + self._penalty
        self.dissipated = (mem.damping_work if lead else 0.0) + self._friction
        self.work = mem.pressure_work + mem.rim_work if lead else 0.0
        self._calls += 1
        if self._calls % self.check_every == 0:
            self._check(t)
        self.time_s += time.perf_counter() - t_wall

    def _check(self, t: float) -> None:
        """Stop on an inverted (folded) membrane triangle or a grain node beyond the membrane
        (on every rank alike: the membrane and the contact node array are replicated)."""
        mem = self.membrane
        worst, element = mem.worst_turn, mem.worst_element
        if self._tri_share is not None:  # each rank measured its own triangles
            worst, element = self._comm.allreduce((worst, element), op=MPI.MIN)
            mem.worst_turn, mem.worst_element = worst, element
        if not worst > 0.0:  # <= 0: a fold; NaN: a state gone non-finite
            why = "inverted" if worst <= 0.0 else "not finite (NaN)"
            how = "its normal turned by more than 90 degrees (a fold)" if worst <= 0.0 else "the state diverged"
            raise InstabilityError(f"membrane element {element} {why} at t = {t:.4e} s (step "
                                   f"{self._calls}): {how}; reduce the load rate or refine the membrane")
        n_g = self._xc.shape[0] - mem.n if getattr(self, "_xc", None) is not None else 0
        if n_g == 0:
            return
        s = mem.surface
        x = self._xc[:n_g]
        xm = mem.x0 + mem.u
        z_b, z_t = xm[mem.bottom, 2].mean(), xm[mem.top, 2].mean()
        ring = np.clip(np.rint((x[:, 2] - z_b) / max(z_t - z_b, 1e-300) * (s.n_rings - 1)), 0, s.n_rings - 1)
        th = np.arctan2(x[:, 1] - s.center[1], x[:, 0] - s.center[0]) % (2 * np.pi)
        col = np.rint(th / (2 * np.pi) * s.n_theta - 0.5 * (ring % 2)).astype(np.int64) % s.n_theta
        near = ring.astype(np.int64) * s.n_theta + col
        rm = np.hypot(xm[near, 0] - s.center[0], xm[near, 1] - s.center[1])
        rg = np.hypot(x[:, 0] - s.center[0], x[:, 1] - s.center[1])
        beyond = rg - rm > 0.5 * s.element_size + 4.0 * self._radius
        if np.any(beyond):
            i = int(np.argmax(rg - rm))
            raise InstabilityError(f"grain {int(self._grain_of_node[i])} passed through the membrane at t = {t:.4e} s "
                                   f"(step {self._calls}): its surface node (input index {int(self.grain_keys[i])}) "
                                   f"is {rg[i] - rm[i]:.3e} m outside membrane node {int(near[i])}; stiffen the "
                                   "contact penalty or refine the membrane")

    def grain_force_moment(self) -> npt.NDArray[np.float64]:
        """sum f (x) x (3 x 3, N m) of the membrane's contact forces on the grains at the last
        step, x the slave node's position, summed over the ranks (collective): with the other
        boundary forces, (1/V) times the symmetric part is the boundary side of the volume average of the grains' stress
        (sum_grains int sigma dV = sum f (x) x at equilibrium)."""
        st = self.last
        out = np.zeros((3, 3))
        if st is not None and st.n_active:
            n_g = self._xc.shape[0] - self.membrane.n
            x = self._xc[st.slave]
            on_grain = np.where((st.slave < n_g)[:, None], st.force, -st.force)
            out = np.einsum("ki,kj->ij", on_grain, x)
        comm = getattr(self, "_comm", None)
        if comm is not None and comm.size > 1:  # every rank's slaves (collective)
            comm.Allreduce(MPI.IN_PLACE, out, op=MPI.SUM)
        return out

    def force_moments(self) -> dict[str, npt.NDArray[np.float64]]:
        """Where the confining pressure goes: sum f (x) x (3 x 3, N m, x the current node
        positions) of the membrane's nodal forces at the last step, split into ``pressure``
        (the follower load; -p V in xx and yy for the closed surface), ``internal`` (its own
        membrane stresses: minus their volume integral), ``rim`` (the platens' reactions on the
        two rims, -f at the driven rim dofs) and ``contact`` (the grains' forces on it).
        Quasi-statically they sum to zero, so the grains receive
        -contact = pressure + internal + rim: with the pressure's -p V what the membrane keeps
        is ``internal + rim`` (e.g. the meridional tension that carries the pressure on the
        membrane spanning a void next to a rim into that rim)."""
        mem = self.membrane
        x = mem.x0 + mem.u
        fc = getattr(self, "_fc", None)
        f_c = fc[fc.shape[0] - mem.n:] if fc is not None else np.zeros_like(mem.f)
        f_int = mem.f - mem.fp - f_c
        f_rim = np.zeros_like(mem.f)
        f_rim.reshape(-1)[mem.driven] = -mem.f.reshape(-1)[mem.driven]
        return {"pressure": np.einsum("ki,kj->ij", mem.fp, x), "internal": np.einsum("ki,kj->ij", f_int, x),
                "rim": np.einsum("ki,kj->ij", f_rim, x), "contact": np.einsum("ki,kj->ij", f_c, x)}

    @property
    def last(self):
        """The :class:`~fem_grains.solver.contact.node_to_surface.ContactStep` of the membrane's
        contact at the last step (None before it): built on demand from the lean step's buffers
        (:meth:`_LiveListContact.last_step`)."""
        if self._last is None and self._last_lean and self.contact is not None:
            self._last = self.contact.last_step()
        return self._last

    @last.setter
    def last(self, st) -> None:
        self._last = st
        self._last_lean = False

    def n_active(self) -> int:
        if self._last is None and self._last_lean and self.contact is not None:
            return int(self.contact.n_active_last)
        return 0 if self.last is None else int(self.last.n_active)

    def record(self, comm) -> dict[str, float]:
        mem = self.membrane
        z, r = mem.radius_profile()
        return {f"{self.name}_volume": mem.volume, f"{self.name}_pressure": mem.pressure,
                f"{self.name}_mean_radius": float(r.mean()), f"{self.name}_max_radius": float(r.max()),
                f"{self.name}_strain_energy": mem.strain_energy, f"{self.name}_kinetic": mem.kinetic,
                **({f"{self.name}_bending_energy": mem.bending.energy(mem.x)} if mem.bending is not None else {}),
                f"{self.name}_n_active": float(comm.allreduce(self.n_active()) if comm.size > 1 else self.n_active())}

    # ------------------------------------------------------------------ checkpoint
    def state(self) -> dict[str, npt.NDArray | float]:
        out = {"stored": self.stored, "dissipated": self.dissipated, "work": self.work, "t_last": self._t_last,
               "friction": self._friction, "calls": float(self._calls)}
        out.update({f"m_{k}": v for k, v in self.membrane.state().items()})
        if self.contact is not None:
            c = self.contact
            out["xc_prev"] = self._xc_prev.copy()
            out["penalty"] = self._penalty
            # the friction history of this rank's membrane contacts (row ids of the contact
            # node array: the same on every rank and fixed for the run, no halo)
            out.update({f"c_{k}": np.array(getattr(c, k)) for k in _CONTACT_HISTORY})
        return out

    def load_state(self, d) -> None:
        """Restore :meth:`state` after :meth:`attach` of the same set-up: the membrane, the
        energy ledger and the friction history of its contacts (the candidate lists are rebuilt
        at the next step, in the same canonical order)."""
        self.stored, self.dissipated, self.work = float(d["stored"]), float(d["dissipated"]), float(d["work"])
        self._t_last, self._friction, self._calls = float(d["t_last"]), float(d["friction"]), int(d["calls"])
        self.membrane.load_state({k[2:]: v for k, v in d.items() if k.startswith("m_")})
        if self.contact is not None:
            xc_prev = np.asarray(d["xc_prev"], dtype=np.float64)
            if xc_prev.shape != self._xc_prev.shape:
                raise InputError(f"interaction {self.name!r}: checkpoint holds {xc_prev.shape[0]} contact nodes, "
                                 f"this run {self._xc_prev.shape[0]} (another mesh or membrane?)")
            self._xc_prev[:] = xc_prev
            self._xc[:] = xc_prev
            self._penalty = float(d.get("penalty", 0.0))
            c = self.contact
            c.reset_drift()
            for k, dtype in _CONTACT_HISTORY.items():
                if f"c_{k}" in d:
                    val = np.ascontiguousarray(np.asarray(d[f"c_{k}"]), dtype=dtype)
                    setattr(c, k, val.reshape(-1, 3) if getattr(c, k).ndim == 2 else val.reshape(-1))
