"""Isotropic elastic-damage with separate tensile and compressive damage (thesis App. C, Eq. C-9).

The thesis (App. C.2.1) breaks its spheres with Abaqus's concrete damaged plasticity (Lubliner
et al. 1989, Lee & Fenves 1998): scalar damage elasticity ``sigma = (1 - d) D0 : (eps - eps_pl)``
(Eq. C-9) with tensile cracking and compressive crushing as two mechanisms. This module keeps
the two mechanisms, each with its own damage, and leaves the plastic strain out (a
*damage-only* member of that family, eps_pl = 0 in Eq. C-9). The elastic energy is split into a
tensile and a compressive part by the spectral strain split of Miehe, Hofacker & Welschinger
(2010, CMAME 199: 2765-2778, Eq. 2.15), each part degraded by its own damage, and the stress is
the derivative of that degraded energy:

    psi0+-(eps) = lam/2 <tr eps>+-^2 + mu sum_i <e_i>+-^2   (e_i the principal strains;
                                                            <x>+ = max(x, 0), <x>- = min(x, 0))
    psi(eps, d_t, d_c) = (1 - d_t) psi0+(eps) + (1 - d_c) psi0-(eps)
    sigma = d psi / d eps = (1 - d_t) sigma0+ + (1 - d_c) sigma0-,
    sigma0+- = lam <tr eps>+- 1 + 2 mu sum_i <e_i>+- n_i (x) n_i     (Eq. C-9 with eps_pl = 0)

Why a split with a potential: the ledger's damage dissipation is the energy released by damage
growth at fixed strain, ``-d psi / d d . dd = psi0+ dd_t + psi0- dd_c``, and it accounts for
all of ``W = int sigma : d eps - psi`` only where ``sigma = d psi / d eps``. The Lee-Fenves split
of the *effective stress* used before (``sigma = (1 - d_t) sigma_bar+ + (1 - d_c) sigma_bar-``,
``sigma_bar+-`` the positive / negative principal parts of ``C0 : eps``, with Wu, Li & Faria
2006's ``Y+- = 1/2 sigma_bar+- : eps``) has no potential: ``sigma - d psi / d eps`` is
``(d_c - d_t) (sigma_bar+ - d psi0+ / d eps)``, zero on proportional paths only, and at one
damaged point the ledger missed by +12 % (tension after compression) and -41 % (compression
after tensile softening; energy created), which the crushed sphere showed as 2-5 % misses for
chi >= 49 (``benchmarks/damage_energy_paths.py``, both splits side by side; it is kept as
``split = "stress"`` for that comparison only). Why Miehe's split and not Amor, Marigo & Maurini
(2009, JMPS 57: 1209-1229)'s volumetric-deviatoric one: Amor's degrades all the shear energy with
the tensile damage and only the volumetric compression with the compressive damage, so a
crushed point (d_c -> 1) would keep its full shear stiffness, and in the splitting zone of a
crushed sphere (one tensile and one compressive principal strain, tr eps < 0 there) the crack's
opening stiffness would sit in the undamaged bulk part. The spectral strain split is the strain
counterpart of Lee-Fenves's spectral stress split: a crack opens along the positive principal
strains and still carries compression across it (unilateral effect), a crushed point loses the
stiffness of its negative principal strains.

What changes against the stress split. The damage *drivers* below are unchanged (they act on
the effective stress ``sigma_bar = C0 : eps``), so damage starts at the same loads. On the strain
path of uniaxial stress, ``eps = [e, -nu e, -nu e]``, the axial stress is unchanged,
``(1 - d) E e`` (the closed-form softening curve), but the lateral strains have the other sign and
keep their part of the energy: the lateral stress is ``-d 2 mu nu e`` and the damage releases
the share ``psi0+ / (E e^2 / 2) = (1 + 2 nu)(1 - nu)/(1 + nu)`` (0.86 for nu = 0.3) of the area
``G_f / l`` under the axial curve. Why damage-only: a grain breaks by tensile cracking (App.
C.4), whose post-peak branch is the softening that the crack band regularises; the thesis does
not give the plastic parameters (dilatancy, hardening in compression, the ratio of biaxial to
uniaxial strength) and an elastic-damage model needs none of them.

Strengths from sigma_c and chi (Christensen 2000; Eqs. C-1 to C-4)
------------------------------------------------------------------
``chi = |sigma_c| / sigma_t - 1`` and ``kappa = (1 + chi) |sigma_c| / sqrt(3)`` (Eq. C-3), so the
uniaxial tensile strength is ``sigma_t = |sigma_c| / (1 + chi)``. The two damage drivers are

* **tensile cracking**: Christensen's fracture criterion, which his theory adds to the
  polynomial criterion for brittle materials (T/C < 1/2, i.e. chi > 1): the largest principal
  effective stress ``tau_t = max(sigma_bar_1, 0)`` against ``sigma_t`` (Rankine);
* **compressive crushing**: the polynomial criterion Eq. C-1 evaluated on the compressive part
  ``sigma_bar-``, written as an equivalent uniaxial compressive stress (degree one in stress):
  ``tau_c = (chi I1 + sqrt(chi^2 I1^2 + 12 (1 + chi) J2)) / 2`` (the positive root of Eq. C-1
  scaled to reach the surface; uniaxial compression ``-s`` gives ``tau_c = s``, hydrostatic
  compression gives 0), against ``|sigma_c|``. Applied to the whole ``sigma_bar`` the same
  formula gives ``(1 + chi) s`` in uniaxial tension ``s``: Eq. C-1 and Eq. C-3 agree on
  ``sigma_t`` (:func:`fem_grains.theory.christensen_strengths`).

Eq. C-4 as printed, ``sigma_t = -sqrt(3) kappa / (1 + chi)^2``, has the wrong sign: with
kappa > 0 it is negative, a compressive strength. From Eq. C-3, ``|sigma_c| = sqrt(3) kappa /
(1 + chi)``, so the corrected forms, used here, are ``sigma_c = -sqrt(3) kappa / (1 + chi)``
(compression negative, as printed) and ``sigma_t = +sqrt(3) kappa / (1 + chi)^2 = |sigma_c| /
(1 + chi)``; :func:`fem_grains.theory.christensen_strengths` gives the numbers (Table C-2:
sigma_c = 2000 MPa and chi = 9, 19, 49, 99, 199 give sigma_t = 200, 100, 40, 20, 10 MPa).

Softening and the crack band (Bazant & Oh 1983; Oliver 1989)
------------------------------------------------------------
Each mechanism has a history threshold ``r = max(r0, max_t tau)`` and the exponential law

    d(r) = 1 - (r0 / r) exp(A (1 - r / r0)),   A = 1 / (G_f E / (l r0^2) - 1/2),

so that the area under the uniaxial stress-strain curve is ``r0^2 / (2E) + r0^2 / (E A) = G_f / l``
and a band of elements of width ``l`` takes the work ``G_f`` per unit crack area whatever the mesh
(of which the split releases its share as damage, above; the rest stays in the lateral strains).
``l`` is the element's width across the crack (Oliver's projection,
``l = 2 / sum_a |grad N_a . n|`` with ``n`` the principal direction of the mechanism at onset:
exact for a crack normal to an edge-aligned cube of Kuhn tetrahedra, never larger than the
element's extent along ``n``), frozen at onset. ``A > 0`` needs ``l < 2 E G_f / r0^2`` (beyond,
the element's post-peak curve snaps back); the solver refuses a mesh with an element longer
than this (:meth:`DamageMaterial.check_group`), with the largest admissible size in the message.

Parameters the thesis does not give (scene keys, with the reason for each default)
----------------------------------------------------------------------------------
``fracture_energy`` (G_ft, J/m^2) and ``crushing_energy`` (G_fc, J/m^2): by default both come
from one material length, Hillerborg's ``l_ch = E G_f / f^2`` = ``material_length``
(default 0.25 mm), i.e. ``G_ft = sigma_t^2 l_ch / E`` and ``G_fc = sigma_c^2 l_ch / E``. The
reason: a material length is one parameter for all the strengths of Table C-2 (the sweep
changes sigma_t at fixed sigma_c), it keeps the softening of every chi equally brittle relative
to the grain (l_ch / D = 0.11 for D = 2.2 mm) and it admits meshes up to 2 l_ch = 0.5 mm.
Compression then dissipates (1 + chi)^2 times more than tension, as crushing does in rock
(concrete: 50-100 times; Lee & Fenves 1998). ``erosion_limit`` (default 0.99): a cell whose
compressive damage reaches it, or whose tensile damage reaches it while its crack is open
(volumetric strain > 0), stops carrying stress (``eroded`` = 1); the rest of its strain energy
is counted as dissipated. A fully cracked cell under compression stays: its closed crack still
carries compression (the unilateral split above), as the ring cracks under a contact do. Softening shape: exponential (``softening = "exponential"``), the
smooth law with no stress jump at full damage.

State per quadrature point: ``d_t``, ``d_c``, their thresholds ``r_t``, ``r_c`` (Pa), the crack
band widths ``l_t``, ``l_c`` (m, 0 before onset), the driving forces of the last step ``y_t``,
``y_c`` (J/m^3, for the trapezoidal dissipation), the dissipated energy per unit volume
``w_damage`` (J/m^3) and ``eroded`` (0/1): 80 bytes. Dissipation:
``dw = (Y_t^n + Y_t^n+1)/2 (d_t^n+1 - d_t^n) + (same for c)`` with ``Y_t = psi0+(eps)``,
``Y_c = psi0-(eps)`` (the trapezoid of the exact release rate; with ``split = "stress"``,
``Y = 1/2 sigma_bar+- : eps``, exact in proportional loading only). It enters the energy ledger as the
material dissipation term (the ``plastic`` column of the solver's ledger, which holds every
material's dissipation; :func:`damage_dissipation` reports it alone). SI units.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from fem_grains.errors import InputError, check_positive
from fem_grains.solver.kernels import subtract_divergence, volume_strain
from fem_grains.solver.materials.base import (CellGroup, Material, MaterialState, StateField, check_spec_keys,
                                              material_label, register_material)
from fem_grains.solver.materials.elastic import LinearElastic
from fem_grains.units import to_si

__all__ = ["DamageMaterial", "damage_dissipation", "damage_law", "internal_force_damage",
           "max_admissible_element_size"]

#: Default Hillerborg length l_ch = E G_f / f^2 of both mechanisms (m).
DEFAULT_MATERIAL_LENGTH = 0.25e-3
#: Default damage at which a cell is eroded.
DEFAULT_EROSION_LIMIT = 0.99
#: The splits of the elastic energy into tensile and compressive parts (module docstring):
#: ``"strain"`` (Miehe et al. 2010, with a potential: the default) and ``"stress"`` (Lee & Fenves
#: 1998, no potential: its ledger misses on non-proportional paths; kept for that comparison).
SPLITS = ("strain", "stress")


# ----------------------------------------------------------------------------- compiled kernels
@njit(cache=True, fastmath=False, nogil=True, inline="always")
def _add_dyad(s, w, x, y, z):  # pragma: no cover - compiled
    """``s += w n (x) n`` for n = (x, y, z), Voigt [xx, yy, zz, yz, xz, xy]."""
    s[0] += w * x * x
    s[1] += w * y * y
    s[2] += w * z * z
    s[3] += w * y * z
    s[4] += w * x * z
    s[5] += w * x * y


@njit(cache=True, fastmath=False, nogil=True, inline="always")
def _rotate_columns(m, p, q, cs, sn):  # pragma: no cover - compiled
    """Columns p, q of the 3 x 3 ``m`` turned by the plane rotation (cs, sn), in place."""
    for k in range(3):
        mkp = m[k, p]
        mkq = m[k, q]
        m[k, p] = cs * mkp - sn * mkq
        m[k, q] = sn * mkp + cs * mkq


@njit(cache=True, fastmath=False, nogil=True)
def _eigh3(a, w, v):  # pragma: no cover - compiled
    """Cyclic Jacobi eigen-decomposition of the symmetric 3x3 ``a`` (destroyed): values ``w``
    (3,), vectors in the columns of ``v`` (3, 3)."""
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    for sweep in range(30):
        off = abs(a[0, 1]) + abs(a[0, 2]) + abs(a[1, 2])
        scale = abs(a[0, 0]) + abs(a[1, 1]) + abs(a[2, 2]) + off
        if off <= 1e-15 * scale or off == 0.0:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * cs
                _rotate_columns(a, p, q, cs, sn)  # a J
                _rotate_columns(a.T, p, q, cs, sn)  # J^T (a J): the rows, through the transposed view
                _rotate_columns(v, p, q, cs, sn)
    for i in range(3):
        w[i] = a[i, i]


@njit(cache=True, fastmath=False, nogil=True, inline="always")
def damage_law(r, r0, E, G_f, l):  # pragma: no cover - compiled
    """Exponential softening ``d = 1 - r0/r exp(A (1 - r/r0))``, ``A = 1/(G_f E/(l r0^2) - 1/2)``
    (0 for ``r <= r0``; 1 where the band cannot hold the elastic energy, a refused input)."""
    if r <= r0:
        return 0.0
    den = G_f * E / (l * r0 * r0) - 0.5
    if den <= 0.0:
        return 1.0
    return 1.0 - (r0 / r) * math.exp((1.0 - r / r0) / den)


@njit(cache=True, fastmath=False, nogil=True, inline="always")
def _grow(c, tau, r, l, d, f0, E, G_f, l_fixed, gvc, inv_vol_c, v, i):  # pragma: no cover - compiled
    """One mechanism of point ``c``: raise its threshold ``r`` to ``tau`` and its damage ``d`` by the
    law; at onset freeze its band width ``l`` across the principal direction ``v[:, i]``
    (``2 / sum_a |grad N_a . n|``), or ``l_fixed`` where that is > 0."""
    if tau <= r[c]:
        return
    if l[c] <= 0.0:
        if l_fixed > 0.0:
            l[c] = l_fixed
        else:
            s = 0.0
            for b in range(4):
                s += abs(gvc[b, 0] * v[0, i] + gvc[b, 1] * v[1, i] + gvc[b, 2] * v[2, i])
            l[c] = 2.0 / (s * inv_vol_c)
    r[c] = tau
    dn = damage_law(tau, f0, E, G_f, l[c])
    if dn > d[c]:
        d[c] = dn


@njit(cache=True, fastmath=False, nogil=True)
def _damage_point(c, eps, st, gvc, inv_vol_c, l_fixed, prm, a, w, v, sig, sp, sm):  # pragma: no cover - compiled
    """Update the state of point ``c`` for the strain ``eps`` (6, tensor components) and write its
    stress into ``sig`` (6). ``st`` = (d_t, d_c, r_t, r_c, l_t, l_c, y_t, y_c, w_damage, eroded).
    The crack band width at onset comes from the gradients ``gvc * inv_vol_c`` (4, 3) or, where
    ``l_fixed > 0``, is ``l_fixed``. ``prm[9]`` picks the split: 0 the spectral strain split with
    its potential (Miehe et al. 2010, the default), 1 the Lee-Fenves spectral stress split (no
    potential; kept to show its ledger error). Returns the recoverable energy density (J/m^3)."""
    lam, mu, E, f_t, f_c, chi, G_ft, G_fc, limit = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7], prm[8]
    stress_split = prm[9] != 0.0
    d_t, d_c, r_t, r_c, l_t, l_c, y_t, y_c, w_d, er = st
    if er[c] > 0.0:
        for k in range(6):
            sig[k] = 0.0
        return 0.0
    tr = eps[0] + eps[1] + eps[2]
    a[0, 0] = lam * tr + 2.0 * mu * eps[0]
    a[1, 1] = lam * tr + 2.0 * mu * eps[1]
    a[2, 2] = lam * tr + 2.0 * mu * eps[2]
    a[1, 2] = a[2, 1] = 2.0 * mu * eps[3]
    a[0, 2] = a[2, 0] = 2.0 * mu * eps[4]
    a[0, 1] = a[1, 0] = 2.0 * mu * eps[5]
    _eigh3(a, w, v)
    # principal values of sigma_bar = C0 : eps (the same axes as eps: sigma_i = lam tr + 2 mu e_i)
    imax = 0
    imin = 0
    for i in range(3):
        if w[i] > w[imax]:
            imax = i
        if w[i] < w[imin]:
            imin = i
    # tensile (+) and compressive (-) parts of the stress and their energies Y_t, Y_c
    for k in range(6):
        sp[k] = 0.0
        sm[k] = 0.0
    yt_new = 0.0
    yc_new = 0.0
    i1m = 0.0
    tr_p = tr if tr > 0.0 else 0.0
    tr_m = tr - tr_p
    if not stress_split:  # psi0+- = lam/2 <tr eps>+-^2 + mu sum <e_i>+-^2
        yt_new = 0.5 * lam * tr_p * tr_p
        yc_new = 0.5 * lam * tr_m * tr_m
    for i in range(3):
        e_i = (w[i] - lam * tr) / (2.0 * mu)
        wp = w[i] if w[i] > 0.0 else 0.0
        wm = w[i] - wp
        i1m += wm
        x, y, z = v[0, i], v[1, i], v[2, i]
        if stress_split:  # sigma_bar+- (Lee & Fenves 1998), Y = 1/2 sigma_bar+- : eps (Wu et al. 2006)
            yt_new += 0.5 * wp * e_i
            yc_new += 0.5 * wm * e_i
            _add_dyad(sp, wp, x, y, z)
            _add_dyad(sm, wm, x, y, z)
        else:  # d psi0+- / d eps = lam <tr>+- 1 + 2 mu sum <e_i>+- n_i n_i (Miehe et al. 2010)
            ep = e_i if e_i > 0.0 else 0.0
            em = e_i - ep
            yt_new += mu * ep * ep
            yc_new += mu * em * em
            _add_dyad(sp, lam * tr_p + 2.0 * mu * ep, x, y, z)
            _add_dyad(sm, lam * tr_m + 2.0 * mu * em, x, y, z)
    # J2 of the compressive part of sigma_bar from its principal values (the crushing driver)
    w0 = w[0] if w[0] < 0.0 else 0.0
    w1 = w[1] if w[1] < 0.0 else 0.0
    w2 = w[2] if w[2] < 0.0 else 0.0
    j2m = ((w0 - w1) ** 2 + (w1 - w2) ** 2 + (w2 - w0) ** 2) / 6.0
    tau_t = w[imax] if w[imax] > 0.0 else 0.0
    tau_c = 0.5 * (chi * i1m + math.sqrt(chi * chi * i1m * i1m + 12.0 * (1.0 + chi) * j2m))
    dt_old = d_t[c]
    dc_old = d_c[c]
    _grow(c, tau_t, r_t, l_t, d_t, f_t, E, G_ft, l_fixed, gvc, inv_vol_c, v, imax)
    _grow(c, tau_c, r_c, l_c, d_c, f_c, E, G_fc, l_fixed, gvc, inv_vol_c, v, imin)
    # energy released at fixed strain: -d psi/d d = Y (exact for the strain split), trapezoid in d
    w_d[c] += 0.5 * (y_t[c] + yt_new) * (d_t[c] - dt_old) + 0.5 * (y_c[c] + yc_new) * (d_c[c] - dc_old)
    y_t[c] = yt_new
    y_c[c] = yc_new
    psi = (1.0 - d_t[c]) * yt_new + (1.0 - d_c[c]) * yc_new
    # erosion: a crushed cell, or a cracked one whose crack is open (tr eps > 0; a closed crack
    # still carries compression, the split's unilateral effect); the rest of its energy is lost
    if d_c[c] >= limit or (d_t[c] >= limit and tr > 0.0):
        er[c] = 1.0
        w_d[c] += psi
        for k in range(6):
            sig[k] = 0.0
        return 0.0
    for k in range(6):
        sig[k] = (1.0 - d_t[c]) * sp[k] + (1.0 - d_c[c]) * sm[k]
    return psi


@njit(cache=True, fastmath=False, nogil=True)
def _scratch():  # pragma: no cover - compiled
    """Work arrays of :func:`_damage_point`: the 3 x 3 tensor, its eigenvalues and vectors, the
    strain, the stress and its positive and negative parts (Voigt)."""
    return (np.empty((3, 3)), np.empty(3), np.empty((3, 3)), np.empty(6), np.empty(6), np.empty(6),
            np.empty(6))


@njit(cache=True, fastmath=False, nogil=True)
def internal_force_damage(cells, gv, inv_vol, vol, d_t, d_c, r_t, r_c, l_t, l_c, y_t, y_c, w_damage, eroded,
                          prm, u, f, sig_out, update_force):  # pragma: no cover - compiled
    """Subtract the internal force of the damage cells from ``f`` (if ``update_force``), updating
    their state; the stress of every cell goes to ``sig_out`` (k, 6; [xx, yy, zz, yz, xz, xy]).

    Returns (recoverable strain energy sum V psi, damage dissipation sum V w_damage), J.
    """
    a, w, v, eps, sig, sp, sm = _scratch()
    st = (d_t, d_c, r_t, r_c, l_t, l_c, y_t, y_c, w_damage, eroded)
    e_rec = 0.0
    w_tot = 0.0
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = volume_strain(cells, gv, c, u)
        s = inv_vol[c]
        eps[0] = e00 * s
        eps[1] = e11 * s
        eps[2] = e22 * s
        eps[3] = 0.5 * g12 * s
        eps[4] = 0.5 * g02 * s
        eps[5] = 0.5 * g01 * s
        psi = _damage_point(c, eps, st, gv[c], s, 0.0, prm, a, w, v, sig, sp, sm)
        e_rec += vol[c] * psi
        w_tot += vol[c] * w_damage[c]
        for k in range(6):
            sig_out[c, k] = sig[k]
        if update_force and eroded[c] == 0.0:
            subtract_divergence(cells, gv, c, sig[0], sig[1], sig[2], sig[3], sig[4], sig[5], f)
    return e_rec, w_tot


@njit(cache=True, fastmath=False, nogil=True)
def _damage_stress_points(eps_all, d_t, d_c, r_t, r_c, l_t, l_c, y_t, y_c, w_damage, eroded, prm, length,
                          out, psi_out):  # pragma: no cover - compiled
    a, w, v, eps, sig, sp, sm = _scratch()
    dummy = np.zeros((4, 3))
    st = (d_t, d_c, r_t, r_c, l_t, l_c, y_t, y_c, w_damage, eroded)
    for c in range(eps_all.shape[0]):
        for k in range(6):
            eps[k] = eps_all[c, k]
        psi_out[c] = _damage_point(c, eps, st, dummy, 1.0, length[c], prm, a, w, v, sig, sp, sm)
        for k in range(6):
            out[c, k] = sig[k]


# ----------------------------------------------------------------------------- geometry helpers
def longest_edges(gv: npt.NDArray, inv_vol: npt.NDArray) -> npt.NDArray:
    """Longest edge (m) of each tetrahedron from its gradients ``gv * inv_vol`` (k, 4, 3).

    The rows grad N_1..3 form the inverse of the matrix of the edges x_a - x_0; the other three
    edges are their differences. The crack band width of a cell is never above this length.
    """
    g = np.asarray(gv, float)[:, 1:, :] * np.asarray(inv_vol, float)[:, None, None]
    if len(g) == 0:
        return np.zeros(0)
    e = np.linalg.inv(g)  # columns: x_a - x_0, a = 1..3
    edges = np.stack([e[:, :, 0], e[:, :, 1], e[:, :, 2], e[:, :, 1] - e[:, :, 0], e[:, :, 2] - e[:, :, 0],
                      e[:, :, 2] - e[:, :, 1]], axis=1)
    return np.linalg.norm(edges, axis=2).max(axis=1)


def max_admissible_element_size(E: float, strength: float, fracture_energy: float) -> float:
    """Largest crack band width (m) without snap-back: ``2 E G_f / f^2`` (the exponential law's
    ``A > 0``)."""
    return 2.0 * E * fracture_energy / strength ** 2


def damage_dissipation(group: CellGroup) -> float:
    """Damage dissipation of a group's cells (J, this rank): ``sum V w_damage``."""
    return float(np.dot(group.vol, group.state.w_damage))


# ----------------------------------------------------------------------------- the material
class DamageMaterial(LinearElastic):
    """Isotropic elastic-damage with tensile cracking and compressive crushing (module docstring).

    Parameters
    ----------
    E, nu, rho
        Initial elastic constants and density, as in :class:`LinearElastic`.
    sigma_c
        Uniaxial compressive strength |sigma_c| (Pa, > 0; a negative value is read as its size).
    chi
        Christensen's microstructure factor (> 0): ``sigma_t = |sigma_c| / (1 + chi)`` (Eq. C-3).
    fracture_energy, crushing_energy
        G_ft and G_fc (J/m^2, > 0); default ``f^2 l_ch / E`` with ``l_ch = material_length``.
    material_length
        Hillerborg length ``l_ch`` of the defaults (m, > 0).
    erosion_limit
        Damage at which a cell is eroded, in (0, 1] (1: never, exponential softening only
        approaches 1).
    split
        ``"strain"`` (default): the spectral strain split of the energy (Miehe et al. 2010), the
        stress its derivative; ``"stress"``: the Lee-Fenves spectral split of the effective
        stress, which has no potential (kept to measure its ledger error, module docstring).
    name
        Name of the body, used in error messages.
    """

    model_name = "damage"
    state_fields = (
        StateField("d_t", (), minimum=0.0),          # tensile damage
        StateField("d_c", (), minimum=0.0),          # compressive damage
        StateField("r_t", (), minimum=0.0),          # tensile threshold, Pa (0: set on restore below)
        StateField("r_c", (), minimum=0.0),          # compressive threshold, Pa
        StateField("l_t", (), minimum=0.0),          # crack band width at tensile onset, m (0: none)
        StateField("l_c", (), minimum=0.0),          # band width at compressive onset, m
        StateField("y_t", (), minimum=0.0),          # driving force of the last step, J/m^3
        StateField("y_c", (), minimum=0.0),
        StateField("w_damage", (), minimum=0.0),     # damage dissipation per unit volume, J/m^3
        StateField("eroded", (), minimum=0.0),       # 1: the cell carries no stress
    )
    state_names = tuple(f.name for f in state_fields)

    def __init__(self, E: float, nu: float, rho: float, sigma_c: float, chi: float, *,
                 fracture_energy: float | None = None, crushing_energy: float | None = None,
                 material_length: float = DEFAULT_MATERIAL_LENGTH, erosion_limit: float = DEFAULT_EROSION_LIMIT,
                 split: str = "strain", name: str = "") -> None:
        super().__init__(E, nu, rho, name=name)
        where = material_label(self.name)
        try:
            sc = abs(float(sigma_c))
        except (TypeError, ValueError):
            raise InputError(f"{where}: sigma_c {sigma_c!r} is not a number") from None
        if not (math.isfinite(sc) and sc > 0.0):
            raise InputError(f"{where}: compressive strength sigma_c must be a non-zero finite stress, got {sigma_c!r}")
        self.sigma_c = sc
        self.chi = check_positive(chi, "Christensen's microstructure factor chi (Eq. C-3)", where)
        self.sigma_t = sc / (1.0 + self.chi)
        if self.sigma_c >= self.E:
            raise InputError(f"{where}: sigma_c = {sc!r} Pa reaches E: check the units (strengths are in Pa)")
        self.material_length = check_positive(material_length, "material length l_ch (m)", where)
        self.fracture_energy = (check_positive(fracture_energy, "fracture energy G_ft (J/m^2)", where)
                                if fracture_energy is not None else self.sigma_t ** 2 * self.material_length / self.E)
        self.crushing_energy = (check_positive(crushing_energy, "crushing energy G_fc (J/m^2)", where)
                                if crushing_energy is not None else self.sigma_c ** 2 * self.material_length / self.E)
        try:
            lim = float(erosion_limit)
        except (TypeError, ValueError):
            raise InputError(f"{where}: erosion_limit {erosion_limit!r} is not a number") from None
        if not (0.0 < lim <= 1.0):
            raise InputError(f"{where}: erosion_limit must lie in (0, 1], got {erosion_limit!r}")
        self.erosion_limit = lim
        if split not in SPLITS:
            raise InputError(f"{where}: split must be one of {', '.join(map(repr, SPLITS))}, got {split!r}")
        self.split = split
        self.last_n_damaged = 0

    @classmethod
    def from_mapping(cls, spec: dict[str, Any], name: str = "") -> "DamageMaterial":
        """From a scene table: ``E``, ``nu``, ``rho``, ``sigma_c``, ``chi`` and optionally
        ``fracture_energy``, ``crushing_energy`` (J/m^2), ``material_length`` (m or "0.25mm"),
        ``erosion_limit``, ``split`` ("strain" or "stress"). Pressures may be strings with units
        ("2000 MPa")."""
        check_spec_keys(spec, cls.model_name, name, required=("E", "nu", "rho", "sigma_c", "chi"),
                        optional=("fracture_energy", "crushing_energy", "material_length", "erosion_limit", "split"))
        kw = {k: spec[k] for k in ("fracture_energy", "crushing_energy", "erosion_limit", "split") if k in spec}
        if "material_length" in spec:
            kw["material_length"] = to_si(spec["material_length"], "length", name=f"{name} material_length")
        return cls(to_si(spec["E"], "pressure", name=f"{name} E"), spec["nu"], spec["rho"],
                   to_si(spec["sigma_c"], "pressure", name=f"{name} sigma_c"), spec["chi"], name=name, **kw)

    # --- derived -----------------------------------------------------------------------------
    @property
    def kernel_args(self) -> npt.NDArray:
        """(lam, mu, E, sigma_t, sigma_c, chi, G_ft, G_fc, erosion_limit, split: 0 strain, 1 stress)
        for the kernels."""
        return np.array([self.lam, self.mu, self.E, self.sigma_t, self.sigma_c, self.chi, self.fracture_energy,
                         self.crushing_energy, self.erosion_limit, float(SPLITS.index(self.split))])

    @property
    def max_element_size(self) -> float:
        """Largest crack band width (m) both mechanisms admit without snap-back."""
        return min(max_admissible_element_size(self.E, self.sigma_t, self.fracture_energy),
                   max_admissible_element_size(self.E, self.sigma_c, self.crushing_energy))

    # --- state -------------------------------------------------------------------------------
    def new_state(self, n: int) -> MaterialState:
        """A virgin state: thresholds at the strengths, no damage."""
        st = super().new_state(n)
        st.r_t[:] = self.sigma_t
        st.r_c[:] = self.sigma_c
        return st

    # --- solver hooks ------------------------------------------------------------------------
    def batch_key(self) -> Hashable:
        """One group per damage material (its constants are the kernel's arguments)."""
        return Material.batch_key(self)

    def kernel_params(self, members: tuple) -> tuple:
        return (self.kernel_args,)

    def check_group(self, group: CellGroup) -> None:
        """InputError when a cell is longer than the crack band admits (snap-back), before stepping."""
        if group.n == 0:
            return
        h = longest_edges(group.gv, group.inv_vol)
        worst = int(np.argmax(h))
        if h[worst] >= self.max_element_size:
            lt = max_admissible_element_size(self.E, self.sigma_t, self.fracture_energy)
            lc = max_admissible_element_size(self.E, self.sigma_c, self.crushing_energy)
            raise InputError(
                f"{material_label(self.name)}: element {int(group.index[worst])} is {h[worst]:.3g} m long, but the "
                f"fracture energies hold the elastic energy of a crack band only up to {self.max_element_size:.3g} m "
                f"(tension 2 E G_ft / sigma_t^2 = {lt:.3g} m, compression 2 E G_fc / sigma_c^2 = {lc:.3g} m): "
                "refine the mesh below that size or raise fracture_energy / crushing_energy / material_length")

    def inactive_cells(self, group: CellGroup) -> npt.NDArray[np.bool_]:
        """The eroded cells (they carry no stress and are not checked for inversion)."""
        return group.state.eroded > 0.0

    def describe_cell(self, group: CellGroup, i: int) -> str:
        """Damage of cell ``i`` and what to change when a damaged cell inverts (docs/materials.md)."""
        st = group.state
        if st.d_t[i] == 0.0 and st.d_c[i] == 0.0:
            return ""
        return (f"a damaged cell: d_t = {st.d_t[i]:.3f}, d_c = {st.d_c[i]:.3f}, erosion at {self.erosion_limit:g}; "
                "lower erosion_limit so that it leaves the model before it inverts, or raise the fracture energy")

    def internal_force(self, group: CellGroup, u: npt.NDArray, f: npt.NDArray) -> tuple[float, float]:
        """:func:`internal_force_damage` over the group: (recoverable energy, damage dissipation), J."""
        st = group.state
        sig = np.empty((group.n, 6))
        return internal_force_damage(group.cells, group.gv, group.inv_vol, group.vol, *(st[k] for k in self.state_names),
                                     group.params[0], u, f, sig, True)

    def cell_stress(self, group: CellGroup, u: npt.NDArray) -> npt.NDArray:
        """Stress (k, 6) of the cells at ``u`` (kernel on a copy of the state)."""
        st = group.state.copy()
        sig = np.empty((group.n, 6))
        internal_force_damage(group.cells, group.gv, group.inv_vol, group.vol, *(st[k] for k in self.state_names),
                              group.params[0], u, np.zeros(0), sig, False)
        return sig

    # --- point-level law ---------------------------------------------------------------------
    def _check_state(self, state: MaterialState, n: int) -> None:
        if not isinstance(state, MaterialState) or state.n != n or state.names != self.state_names:
            got = state.n if isinstance(state, MaterialState) else type(state).__name__
            raise InputError(f"{material_label(self.name)}: state is for {got} points, strain for {n}")

    def stress(self, eps: np.ndarray, state: MaterialState, out: np.ndarray | None = None,
               length: float | npt.ArrayLike = 1e-4) -> np.ndarray:
        """Stress (n, 6), Pa, for the total strain ``eps`` (n, 6); updates ``state``.

        ``length`` is the crack band width (m) of points whose damage starts now (a point has
        no element; the solver takes it from the element's gradients).
        """
        eps = self._check_eps(eps)
        self._check_state(state, eps.shape[0])
        out = self._out(eps, out)
        n = eps.shape[0]
        lengths = np.broadcast_to(np.asarray(length, float), (n,)).copy()
        if np.any(~(lengths > 0)):
            raise InputError(f"{material_label(self.name)}: crack band length must be > 0")
        psi = np.empty(n)
        _damage_stress_points(np.ascontiguousarray(eps), *(state[k] for k in self.state_names), self.kernel_args,
                              lengths, out, psi)
        self.last_n_damaged = int(np.count_nonzero((state.d_t > 0) | (state.d_c > 0)))
        return out

    def strain_energy_density(self, eps: np.ndarray, state: MaterialState) -> np.ndarray:
        """Recoverable energy ``(1 - d_t) Y_t + (1 - d_c) Y_c`` (n,), J/m^3, at the current damage."""
        eps = self._check_eps(eps)
        self._check_state(state, eps.shape[0])
        st = state.copy()
        st.r_t[:] = np.inf  # no damage growth: evaluate only
        st.r_c[:] = np.inf
        out = np.empty_like(eps)
        psi = np.empty(eps.shape[0])
        _damage_stress_points(np.ascontiguousarray(eps), *(st[k] for k in self.state_names), self.kernel_args,
                              np.ones(eps.shape[0]), out, psi)
        return psi

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d.update(sigma_c=self.sigma_c, chi=self.chi, fracture_energy=self.fracture_energy,
                 crushing_energy=self.crushing_energy, material_length=self.material_length,
                 erosion_limit=self.erosion_limit, split=self.split)
        return d

    def __repr__(self) -> str:
        return (f"DamageMaterial(E={self._E!r}, nu={self._nu!r}, rho={self._rho!r}, sigma_c={self.sigma_c!r}, "
                f"chi={self.chi!r}, fracture_energy={self.fracture_energy!r}, crushing_energy={self.crushing_energy!r}, "
                f"erosion_limit={self.erosion_limit!r}, split={self.split!r}, name={self.name!r})")


register_material(DamageMaterial.model_name, DamageMaterial.from_mapping)
