"""Compiled constitutive kernels: isotropic elasticity and the J2 radial return at a point.

Strain and stress are rows of six float64 values in the order ``[xx, yy, zz, yz, xz, xy]``, as
*tensor* components (shear entries are ``eps_ij``, not the engineering ``gamma_ij = 2 eps_ij``).
The inner product of two such symmetric tensors is therefore
``a0 b0 + a1 b1 + a2 b2 + 2 (a3 b3 + a4 b4 + a5 b5)``.

Two layers are provided:

- point functions (:func:`elastic_point`, :func:`j2_point`) taking the six strain components as
  scalars (and the hardening curve as tuples) and returning the stress components (and the
  state increments), so that an explicit solver's fused internal-force kernel (gather
  displacements, strain, stress, scatter forces) can call them from its own ``@njit`` loop
  without a temporary strain array. They take no array arguments and are compiled with
  ``inline="always"``: an array argument costs a reference-count update per call, which was
  measured to make the J2 loop 5 to 10 times slower;
- array kernels (:func:`elastic_stress_kernel`, :func:`j2_stress_kernel`,
  :func:`elastic_energy_kernel`) looping over the quadrature points.

The J2 return (von Mises yield surface, associative flow, isotropic hardening, backward Euler):

- trial elastic strain ``eps_e* = eps - eps_p_n``; trial deviatoric stress
  ``s* = 2 mu dev(eps_e*)``; trial equivalent stress ``q* = sqrt(3/2 s*:s*)``;
- elastic if ``q* <= sigma_y(alpha_n)``; otherwise find ``d_alpha > 0`` with
  ``q* - 3 mu d_alpha = sigma_y(alpha_n + d_alpha)`` (the consistency condition), then
  ``s = (1 - 3 mu d_alpha / q*) s*`` and ``d eps_p = 3/2 d_alpha s* / q*`` (radial return);
- ``sigma_y`` is piecewise linear, so the consistency equation is piecewise linear in
  ``d_alpha`` and strictly decreasing: the kernel walks the curve's segments from the one holding
  ``alpha_n`` until the residual changes sign, then solves the linear equation on that segment.
  The result is exact (to round-off) for each linear segment, also when one increment crosses
  one or several kinks of the curve; no Newton iteration, no tolerance.
- plastic dissipation increment ``d w = int_{alpha_n}^{alpha_n + d_alpha} sigma_y(a) da``, summed
  exactly piece by piece (trapezoid per linear piece), so that ``w_plastic`` equals the
  closed-form plastic work ``int_0^alpha sigma_y da`` of the curve at every point.

For linear hardening the radial return is exact for any strain increment along which the flow
direction does not change (proportional loading: uniaxial, pure shear, reversal along the same
axis): the backward-Euler solution then *is* the solution of the rate equations.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = [
    "YIELD_TOL",
    "elastic_point",
    "j2_point",
    "elastic_stress_kernel",
    "j2_stress_kernel",
    "elastic_energy_kernel",
]

#: Relative tolerance on ``q*^2 > sigma_y^2`` before a point is treated as yielding: a point
#: returned to the yield surface and evaluated again with the same strain stays elastic instead
#: of taking a round-off-sized plastic step (5e-14 relative on the equivalent stress).
YIELD_TOL = 1e-13

_JIT = dict(cache=True, fastmath=False, error_model="numpy")
_JIT_INLINE = dict(_JIT, inline="always")


@njit(**_JIT_INLINE)
def elastic_point(e0, e1, e2, e3, e4, e5, lam, mu):
    """Isotropic Hooke law ``sigma = lam tr(eps) I + 2 mu eps`` (tensor shear components).

    Returns the six stress components as a tuple.
    """
    p = lam * (e0 + e1 + e2)
    m2 = 2.0 * mu
    return p + m2 * e0, p + m2 * e1, p + m2 * e2, m2 * e3, m2 * e4, m2 * e5


@njit(**_JIT_INLINE)
def j2_point(x0, x1, x2, x3, x4, x5, alpha_n, lam, mu, curve_a, curve_y, curve_h):
    """J2 radial return at one point, from the trial elastic strain ``x = eps - eps_p_n``.

    Pure function of scalars and tuples (no arrays, so that numba inlines it into the caller's
    loop without reference-counting overhead): the caller owns the state and applies the
    returned increments.

    Parameters
    ----------
    x0, x1, x2, x3, x4, x5
        Trial elastic strain ``eps_{n+1} - eps_p_n`` (tensor components).
    alpha_n
        Equivalent plastic strain at the start of the increment.
    lam, mu
        Lame constants, Pa.
    curve_a, curve_y, curve_h
        Hardening curve as equal-length **tuples** of floats: plastic strains, yield stresses
        (Pa) and segment slopes (Pa; last entry 0), e.g. :attr:`J2Plastic.kernel_args`.

    Returns
    -------
    tuple of 14 floats
        ``(s0..s5, dp0..dp5, d_alpha, d_w)``: stress (Pa), plastic-strain increment (tensor
        components; add it to ``eps_p``), equivalent plastic strain increment (add to
        ``alpha``) and plastic dissipation increment ``int sigma_y d alpha`` (J/m^3; add to
        ``w_plastic``). All increments are exactly 0.0 on the elastic branch.
    """
    tr = x0 + x1 + x2
    mean = tr / 3.0
    d0 = x0 - mean
    d1 = x1 - mean
    d2 = x2 - mean
    dd = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (x3 * x3 + x4 * x4 + x5 * x5)
    q2 = 6.0 * mu * mu * dd  # q*^2 = 3/2 (2 mu)^2 dev:dev
    m = len(curve_a)
    k = 0
    while k + 1 < m and curve_a[k + 1] <= alpha_n:  # segment holding alpha_n
        k += 1
    sy = curve_y[k] + curve_h[k] * (alpha_n - curve_a[k])
    m2 = 2.0 * mu
    p = (lam + m2 / 3.0) * tr  # bulk modulus times tr(eps_e)
    if q2 <= sy * sy * (1.0 + YIELD_TOL):
        return (p + m2 * d0, p + m2 * d1, p + m2 * d2, m2 * x3, m2 * x4, m2 * x5,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # Plastic: solve q* - 3 mu d_alpha = sigma_y(alpha_n + d_alpha) segment by segment.
    # The two divisions are issued beside the square root rather than after it: a yielding
    # point's cost is mostly this sqrt/divide latency chain.
    three_mu = 3.0 * mu
    r = 1.0 / (three_mu + curve_h[k])
    q = math.sqrt(q2)
    iq = 1.0 / q
    a_s = alpha_n  # start of the current piece
    sy_s = sy
    g_s = q - sy  # consistency residual at a_s (> 0)
    dw = 0.0
    while k + 1 < m:
        a_e = curve_a[k + 1]
        g_e = q - three_mu * (a_e - alpha_n) - curve_y[k + 1]
        if g_e <= 0.0:
            break
        dw += (a_e - a_s) * 0.5 * (sy_s + curve_y[k + 1])  # whole segment crossed
        a_s = a_e
        sy_s = curve_y[k + 1]
        g_s = g_e
        k += 1
        r = 1.0 / (three_mu + curve_h[k])
    step = g_s * r  # linear consistency equation on segment k
    sy_new = sy_s + curve_h[k] * step
    dw += step * 0.5 * (sy_s + sy_new)
    d_alpha = (a_s - alpha_n) + step
    c = three_mu * d_alpha * iq  # d eps_p = c dev(x);  s = 2 mu (1 - c) dev(x)
    b = m2 * (1.0 - c)
    return (p + b * d0, p + b * d1, p + b * d2, b * x3, b * x4, b * x5,
            c * d0, c * d1, c * d2, c * x3, c * x4, c * x5, d_alpha, dw)


@njit(**_JIT_INLINE)
def store_row(out, i, s0, s1, s2, s3, s4, s5):  # pragma: no cover - compiled
    """``out[i, :] = (s0, ..., s5)`` (a Voigt row)."""
    out[i, 0] = s0
    out[i, 1] = s1
    out[i, 2] = s2
    out[i, 3] = s3
    out[i, 4] = s4
    out[i, 5] = s5


@njit(**_JIT)
def elastic_stress_kernel(eps, lam, mu, out):
    """``out[i] = C : eps[i]`` for every row (isotropic, tensor shear components)."""
    for i in range(eps.shape[0]):
        s0, s1, s2, s3, s4, s5 = elastic_point(
            eps[i, 0], eps[i, 1], eps[i, 2], eps[i, 3], eps[i, 4], eps[i, 5], lam, mu
        )
        store_row(out, i, s0, s1, s2, s3, s4, s5)


@njit(**_JIT)
def j2_stress_kernel(eps, eps_p, alpha, w_plastic, lam, mu, curve_a, curve_y, curve_h, out):
    """Radial return at every row; state arrays updated in place; stress into ``out``.

    ``curve_a, curve_y, curve_h`` are tuples (see :func:`j2_point`). Returns the number of
    points that yielded in this call.
    """
    n_plastic = 0
    for i in range(eps.shape[0]):
        (s0, s1, s2, s3, s4, s5, p0, p1, p2, p3, p4, p5, da, dw) = j2_point(
            eps[i, 0] - eps_p[i, 0], eps[i, 1] - eps_p[i, 1], eps[i, 2] - eps_p[i, 2],
            eps[i, 3] - eps_p[i, 3], eps[i, 4] - eps_p[i, 4], eps[i, 5] - eps_p[i, 5],
            alpha[i], lam, mu, curve_a, curve_y, curve_h,
        )
        if da > 0.0:
            n_plastic += 1
            eps_p[i, 0] += p0
            eps_p[i, 1] += p1
            eps_p[i, 2] += p2
            eps_p[i, 3] += p3
            eps_p[i, 4] += p4
            eps_p[i, 5] += p5
            alpha[i] += da
            w_plastic[i] += dw
        store_row(out, i, s0, s1, s2, s3, s4, s5)
    return n_plastic


@njit(**_JIT)
def elastic_energy_kernel(eps, eps_p, lam, mu, out):
    """``out[i] = 1/2 (eps - eps_p) : C : (eps - eps_p)`` in J/m^3.

    ``eps_p`` may have zero rows (a purely elastic body): then ``eps`` is the elastic strain.
    """
    has_p = eps_p.shape[0] > 0
    for i in range(eps.shape[0]):
        x0 = eps[i, 0]
        x1 = eps[i, 1]
        x2 = eps[i, 2]
        x3 = eps[i, 3]
        x4 = eps[i, 4]
        x5 = eps[i, 5]
        if has_p:
            x0 -= eps_p[i, 0]
            x1 -= eps_p[i, 1]
            x2 -= eps_p[i, 2]
            x3 -= eps_p[i, 3]
            x4 -= eps_p[i, 4]
            x5 -= eps_p[i, 5]
        tr = x0 + x1 + x2
        ee = x0 * x0 + x1 * x1 + x2 * x2 + 2.0 * (x3 * x3 + x4 * x4 + x5 * x5)
        out[i] = 0.5 * lam * tr * tr + mu * ee
