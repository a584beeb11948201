"""Closed-form contact and packing theories used to validate fem-grains (SI units throughout).

Every function is vectorised over numpy arrays (inputs broadcast) and carries the thesis
equation it implements (grep ``Eq. 4-2`` etc.).

Conventions (read this before comparing with a simulation)
----------------------------------------------------------
* **Sphere on a rigid flat** (the thesis's set-up, Eq. 4-2, App. B): ``E* = E / (1 - nu^2)``,
  ``R_eff = R`` and ``delta`` is the approach of the sphere's centre toward the flat. A sphere
  squeezed between two rigid plates, each approaching the centre by ``delta``, has this
  ``delta`` at each contact.
* **Two bodies** (``E2``/``nu2`` and ``R2`` given): ``1/E* = (1-nu^2)/E + (1-nu2^2)/E2``,
  ``1/R_eff = 1/R + 1/R2`` and ``delta`` is the *mutual* approach of the two centres. Two
  identical spheres (``E2 = E, R2 = R``) give ``E* = E / (2 (1-nu^2))``, ``R_eff = R / 2``; the
  same force as the sphere on a rigid flat at half the mutual approach (each sphere's centre
  moves ``delta/2`` toward the contact plane), which is why the thesis can use the flat.
* Tangential (Eq. 4-3), torsional (Eqs. 4-4, B-1 to B-4) and creep (Eqs. 4-5, 4-6) formulas use
  the shear modulus ``G`` of a sphere against a *rigid* plane, as App. B does; for two identical
  elastic spheres the relative displacement / twist is twice the one given here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.special import ellipe, ellipk, erf

from fem_grains.errors import InputError

ArrayLike = Any

__all__ = [
    "effective_modulus",
    "effective_radius",
    "shear_modulus",
    "hertz_force",
    "hertz_approach",
    "hertz_energy",
    "hertz_contact_radius",
    "hertz_peak_pressure",
    "hertz_axis_stresses",
    "hertz_max_subsurface_stress",
    "hertz_first_yield_pressure",
    "hertz_first_yield_approach",
    "mindlin_delta_t_max",
    "mindlin_deresiewicz_force",
    "deresiewicz_twist",
    "deresiewicz_moment",
    "deresiewicz_torsional_stiffness",
    "full_slip_moment",
    "lubkin_twist",
    "lubkin_moment",
    "lubkin_moment_from_twist",
    "lubkin_moment_eq_b2_as_printed",
    "lubkin_stick_traction",
    "johnson_creep",
    "johnson_creep_force",
    "thornton_fcc_sigma1",
    "fcc_contact_force",
    "fcc_face_stiffness",
    "pastewka_robbins_area",
    "thornton_plastic_force",
    "jackson_green_force",
    "jackson_green_contact_radius",
    "THESIS_HARDENING_RISE",
    "THESIS_HARDENING_STRAIN",
    "thesis_hardening_curve",
    "visual_hull_sphere_ratio",
    "visual_hull_sphere_volume",
    "supporting_polygon_area",
    "visual_hull_ellipsoid_volume",
    "ellipsoid_matrix",
    "christensen_strengths",
    "christensen_criterion",
    "russell_muir_wood_a",
    "contact_angle_eq_c8",
    "russell_muir_wood_force",
    "TABLE_C2",
]


# ---------------------------------------------------------------------------------------------
# input checking
# ---------------------------------------------------------------------------------------------
def _arr(x: ArrayLike, name: str, *, positive: bool = False, nonneg: bool = False) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        raise InputError(f"{name} is empty")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite, got {x!r}")
    if positive and np.any(a <= 0.0):
        raise InputError(f"{name} must be > 0, got {x!r}")
    if nonneg and np.any(a < 0.0):
        raise InputError(f"{name} must be >= 0, got {x!r}")
    return a


def _nu(nu: ArrayLike, name: str = "nu") -> np.ndarray:
    a = _arr(nu, name)
    if np.any((a <= -1.0) | (a >= 0.5)):
        raise InputError(f"Poisson ratio {name} must lie in (-1, 0.5), got {nu!r}")
    return a


def _mu(mu: ArrayLike) -> np.ndarray:
    a = _arr(mu, "mu")
    if np.any(a <= 0.0):
        raise InputError(f"friction coefficient mu must be > 0 for this formula, got {mu!r}")
    return a


def _unit(a: np.ndarray, name: str) -> np.ndarray:
    if np.any((a < 0.0) | (a > 1.0)):
        raise InputError(f"{name} must lie in [0, 1], got values in [{a.min()}, {a.max()}]")
    return a


# ---------------------------------------------------------------------------------------------
# elastic constants and Hertz
# ---------------------------------------------------------------------------------------------
def effective_modulus(
    E: ArrayLike, nu: ArrayLike, E2: ArrayLike | None = None, nu2: ArrayLike | None = None
) -> np.ndarray:
    """Hertz effective contact modulus ``E*`` (Pa), as used in Eq. 4-2 and Eq. 6-1.

    Parameters
    ----------
    E, nu
        Young's modulus (Pa) and Poisson ratio of the first body.
    E2, nu2
        Second body. ``E2 = None``: a rigid flat, ``E* = E / (1 - nu^2)`` (the thesis's form).
        Otherwise ``1/E* = (1-nu^2)/E + (1-nu2^2)/E2`` (``nu2`` defaults to ``nu``).

    Returns
    -------
    numpy.ndarray
        ``E*`` in Pa.
    """
    E = _arr(E, "E", positive=True)
    nu = _nu(nu)
    if E2 is None:
        if nu2 is not None:
            raise InputError("nu2 given without E2 (a rigid flat has no Poisson ratio)")
        return E / (1.0 - nu**2)
    E2 = _arr(E2, "E2", positive=True)
    nu2 = nu if nu2 is None else _nu(nu2, "nu2")
    return 1.0 / ((1.0 - nu**2) / E + (1.0 - nu2**2) / E2)


def effective_radius(R: ArrayLike, R2: ArrayLike | None = None) -> np.ndarray:
    """Effective radius ``R_eff`` (m): ``R`` against a flat (``R2 = None``), else ``R R2/(R+R2)``.

    Two identical spheres give ``R / 2``.
    """
    R = _arr(R, "R", positive=True)
    if R2 is None:
        return R
    R2 = _arr(R2, "R2", positive=True)
    return R * R2 / (R + R2)


def shear_modulus(E: ArrayLike, nu: ArrayLike) -> np.ndarray:
    """Shear modulus ``G = E / (2 (1 + nu))`` (Pa)."""
    return _arr(E, "E", positive=True) / (2.0 * (1.0 + _nu(nu)))


def hertz_force(
    delta: ArrayLike,
    R: ArrayLike,
    E: ArrayLike,
    nu: ArrayLike,
    E2: ArrayLike | None = None,
    nu2: ArrayLike | None = None,
    *,
    R2: ArrayLike | None = None,
) -> np.ndarray:
    """Hertz normal force ``F = 4/3 E* sqrt(R_eff) delta^(3/2)`` (N), thesis Eq. 4-2.

    Parameters
    ----------
    delta
        Normal approach (m), >= 0. Sphere on a rigid flat (default): approach of the sphere's
        centre to the flat, i.e. the approach per contact of a sphere between two plates. Two
        bodies (``E2``/``R2`` given): mutual approach of the two centres.
    R, E, nu
        Radius (m), Young's modulus (Pa), Poisson ratio of the sphere.
    E2, nu2, R2
        Optional second body (see :func:`effective_modulus`, :func:`effective_radius`);
        ``R2 = None`` means a flat, ``E2 = None`` a rigid one. Two identical spheres:
        ``E2=E, nu2=nu, R2=R``.

    Returns
    -------
    numpy.ndarray
        Normal force in N.
    """
    d = _arr(delta, "delta", nonneg=True)
    e_star = effective_modulus(E, nu, E2, nu2)
    r_eff = effective_radius(R, R2)
    return 4.0 / 3.0 * e_star * np.sqrt(r_eff) * d**1.5  # Eq. 4-2


def hertz_approach(
    force: ArrayLike,
    R: ArrayLike,
    E: ArrayLike,
    nu: ArrayLike,
    E2: ArrayLike | None = None,
    nu2: ArrayLike | None = None,
    *,
    R2: ArrayLike | None = None,
) -> np.ndarray:
    """Inverse of Eq. 4-2: approach (m) giving normal force ``force`` (N), same conventions."""
    f = _arr(force, "force", nonneg=True)
    e_star = effective_modulus(E, nu, E2, nu2)
    r_eff = effective_radius(R, R2)
    return (3.0 * f / (4.0 * e_star * np.sqrt(r_eff))) ** (2.0 / 3.0)


def hertz_energy(
    delta: ArrayLike,
    R: ArrayLike,
    E: ArrayLike,
    nu: ArrayLike,
    E2: ArrayLike | None = None,
    nu2: ArrayLike | None = None,
    *,
    R2: ArrayLike | None = None,
) -> np.ndarray:
    """Elastic energy stored in a Hertz contact, ``8/15 E* sqrt(R_eff) delta^(5/2)`` (J).

    The integral of Eq. 4-2 over the approach (work of the normal force).
    """
    d = _arr(delta, "delta", nonneg=True)
    e_star = effective_modulus(E, nu, E2, nu2)
    r_eff = effective_radius(R, R2)
    return 8.0 / 15.0 * e_star * np.sqrt(r_eff) * d**2.5


def hertz_contact_radius(
    force: ArrayLike,
    R: ArrayLike,
    E: ArrayLike,
    nu: ArrayLike,
    E2: ArrayLike | None = None,
    nu2: ArrayLike | None = None,
    *,
    R2: ArrayLike | None = None,
) -> np.ndarray:
    """Hertz contact radius ``a = (3 F R_eff / (4 E*))^(1/3)`` (m), thesis Eq. 6-1.

    Equivalently ``a = sqrt(R_eff delta)`` with ``delta`` from Eq. 4-2.
    """
    f = _arr(force, "force", nonneg=True)
    e_star = effective_modulus(E, nu, E2, nu2)
    r_eff = effective_radius(R, R2)
    return np.cbrt(3.0 * f * r_eff / (4.0 * e_star))  # Eq. 6-1


def hertz_peak_pressure(force: ArrayLike, a: ArrayLike) -> np.ndarray:
    """Hertz peak (central) pressure ``p0 = 3 F / (2 pi a^2)`` (Pa); mean pressure is 2/3 p0."""
    f = _arr(force, "force", nonneg=True)
    a = _arr(a, "a", positive=True)
    return 3.0 * f / (2.0 * np.pi * a**2)


def hertz_axis_stresses(z: ArrayLike, a: ArrayLike, p0: ArrayLike, nu: ArrayLike) -> dict:
    """Hertz stress field along the contact axis (Huber 1904; Johnson 1985, Eq. 3.45).

    Parameters
    ----------
    z
        Depth below the surface (m), >= 0.
    a, p0, nu
        Contact radius (m), peak pressure (Pa), Poisson ratio.

    Returns
    -------
    dict
        ``sigma_r`` (= ``sigma_theta``), ``sigma_z`` (Pa, compressive negative), ``tau1``
        (principal shear ``|sigma_z - sigma_r| / 2``) and ``von_mises`` (``|sigma_z - sigma_r|``).
    """
    z = _arr(z, "z", nonneg=True)
    a = _arr(a, "a", positive=True)
    p0 = _arr(p0, "p0", nonneg=True)
    nu = _nu(nu)
    zeta = z / a
    with np.errstate(divide="ignore", invalid="ignore"):
        zat = np.where(zeta > 0.0, zeta * np.arctan(1.0 / np.where(zeta > 0, zeta, 1.0)), 0.0)
    s_r = p0 * (-(1.0 + nu) * (1.0 - zat) + 0.5 / (1.0 + zeta**2))
    s_z = -p0 / (1.0 + zeta**2)
    vm = np.abs(s_z - s_r)
    return {"sigma_r": s_r, "sigma_z": s_z, "tau1": 0.5 * vm, "von_mises": vm}


def hertz_max_subsurface_stress(nu: ArrayLike) -> dict:
    """Depth and size of the largest von Mises / principal shear stress under a Hertz contact.

    Found on the axis by a vectorised golden-section search on :func:`hertz_axis_stresses`.
    The axis maximum is the global one for ``0 <= nu < 0.5``: it exceeds the largest surface
    value, ``sqrt(3) (1 - 2 nu) / 3 p0`` at the contact edge (0.77 vs 0.58 p0 at nu = 0,
    0.66 vs 0.32 p0 at nu = 0.22); for ``nu = 0.3`` it gives the
    textbook ``z = 0.48 a``, ``tau1 = 0.31 p0`` (Johnson 1985, Sec. 3.4). Used by issue 7 to
    check where first yield appears.

    Parameters
    ----------
    nu
        Poisson ratio (array allowed).

    Returns
    -------
    dict
        ``depth_over_a``, ``tau1_over_p0`` and ``von_mises_over_p0`` (all arrays shaped like nu).
    """
    nu = _nu(nu)
    lo = np.zeros_like(nu) + 0.05
    hi = np.zeros_like(nu) + 2.0
    g = (np.sqrt(5.0) - 1.0) / 2.0

    def f(zz):
        return -hertz_axis_stresses(zz, 1.0, 1.0, nu)["von_mises"]

    x1 = hi - g * (hi - lo)
    x2 = lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(80):  # the bracket shrinks by 0.618^80 ~ 1e-17
        left = f1 < f2  # minimum of f (maximum of von Mises) lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        new = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        fnew = f(new)
        x1, x2 = np.where(left, new, x2), np.where(left, x1, new)
        f1, f2 = np.where(left, fnew, f2), np.where(left, f1, fnew)
    z = 0.5 * (lo + hi)
    vm = -f(z)
    return {"depth_over_a": z, "tau1_over_p0": 0.5 * vm, "von_mises_over_p0": vm}


def hertz_first_yield_pressure(sigma_y: ArrayLike, nu: ArrayLike) -> np.ndarray:
    """Hertz peak pressure at which von Mises yield first occurs (below the surface), Pa.

    ``p0_y = sigma_y / max(sigma_vm / p0)``; ``1.61 sigma_y`` for ``nu = 0.3``.
    """
    sy = _arr(sigma_y, "sigma_y", positive=True)
    return sy / hertz_max_subsurface_stress(nu)["von_mises_over_p0"]


def hertz_first_yield_approach(
    sigma_y: ArrayLike,
    R: ArrayLike,
    E: ArrayLike,
    nu: ArrayLike,
    E2: ArrayLike | None = None,
    nu2: ArrayLike | None = None,
    *,
    R2: ArrayLike | None = None,
) -> np.ndarray:
    """Approach (m) at which a Hertz contact (Eq. 4-2) first yields (von Mises, below the surface).

    With ``p0 = 2 E* a / (pi R_eff)`` and ``a^2 = R_eff delta``:
    ``delta_y = (pi p0_y / (2 E*))^2 R_eff``, ``p0_y`` from :func:`hertz_first_yield_pressure`
    (the yielding body's ``nu``). Same ``delta`` conventions as :func:`hertz_force`.
    """
    e_star = effective_modulus(E, nu, E2, nu2)
    r_eff = effective_radius(R, R2)
    p0y = hertz_first_yield_pressure(sigma_y, nu)
    return (np.pi * p0y / (2.0 * e_star)) ** 2 * r_eff


# ---------------------------------------------------------------------------------------------
# tangential loading: Mindlin & Deresiewicz
# ---------------------------------------------------------------------------------------------
def mindlin_delta_t_max(delta_n: ArrayLike, mu: ArrayLike, nu: ArrayLike) -> np.ndarray:
    """Tangential displacement at the onset of sliding, ``0.5 mu delta_n (2-nu)/(1-nu)`` (m).

    As defined under thesis Eq. 4-3 (sphere on a rigid flat, ``delta_n`` the Hertz approach);
    equal to Mindlin's ``3 mu F_N (2-nu) / (16 G a)`` when ``F_N``, ``a`` follow Hertz. Also for
    two identical elastic bodies with ``delta_n`` their mutual approach (then it is the relative
    tangential displacement of their distant points, ``3 mu F_N (2-nu) / (8 G a)``).
    """
    dn = _arr(delta_n, "delta_n", nonneg=True)
    return 0.5 * _mu(mu) * dn * (2.0 - _nu(nu)) / (1.0 - _nu(nu))


def mindlin_deresiewicz_force(
    delta_t: ArrayLike, F_N: ArrayLike, delta_n: ArrayLike, mu: ArrayLike, nu: ArrayLike
) -> np.ndarray:
    """Tangential force on monotonic loading, thesis Eq. 4-3 (Mindlin & Deresiewicz 1953).

    ``F = mu F_N [1 - (1 - min(|delta_t|, delta_t_max) / delta_t_max)^(3/2)]``, signed like
    ``delta_t``; ``delta_t_max`` from :func:`mindlin_delta_t_max`.

    Parameters
    ----------
    delta_t
        Tangential displacement (m), any sign.
    F_N, delta_n
        Constant normal force (N) and the normal approach (m) it produces.
    mu, nu
        Friction coefficient and Poisson ratio.

    Returns
    -------
    numpy.ndarray
        Tangential force (N); ``|F| = mu F_N`` once ``|delta_t| >= delta_t_max``.
    """
    dt = _arr(delta_t, "delta_t")
    fn = _arr(F_N, "F_N", nonneg=True)
    dmax = mindlin_delta_t_max(delta_n, mu, nu)
    if np.any(dmax <= 0.0):
        raise InputError("delta_n must be > 0 (no contact gives no tangential stiffness)")
    ratio = np.minimum(np.abs(dt), dmax) / dmax
    return np.sign(dt) * _mu(mu) * fn * (1.0 - (1.0 - ratio) ** 1.5)  # Eq. 4-3


# ---------------------------------------------------------------------------------------------
# torsion: Deresiewicz (Eq. 4-4 / B-3, B-4) and Lubkin (Eqs. B-1, B-2)
# ---------------------------------------------------------------------------------------------
def deresiewicz_twist(
    M_T: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike
) -> np.ndarray:
    """Twist angle ``beta`` (rad) for moment ``M_T`` (N m), Deresiewicz (1954), Eq. 4-4 = Eq. B-3.

    ``G a^2 beta / (mu F_N) = 1/8 [1 - s] [3 - s]``, ``s = sqrt(1 - 3/2 M_T / (mu F_N a))``.
    Defined for ``0 <= M_T / (mu F_N a) <= 2/3`` (the approximation's own limit; the exact
    full-slip moment is ``3 pi / 16 = 0.589`` times ``mu F_N a``, see :func:`full_slip_moment`).
    """
    m = _arr(M_T, "M_T", nonneg=True) / (_mu(mu) * _arr(F_N, "F_N", positive=True) * _arr(a, "a", positive=True))
    if np.any(m > 2.0 / 3.0 + 1e-12):
        raise InputError(f"M_T / (mu F_N a) = {np.max(m):.4g} > 2/3: outside Eq. 4-4")
    s = np.sqrt(np.clip(1.0 - 1.5 * m, 0.0, None))
    scale = _mu(mu) * np.asarray(F_N, dtype=float) / (_arr(G, "G", positive=True) * np.asarray(a, dtype=float) ** 2)
    return scale * (1.0 - s) * (3.0 - s) / 8.0  # Eq. 4-4 / B-3


def deresiewicz_moment(
    beta: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike
) -> np.ndarray:
    """Inverse of Eq. 4-4 / B-3: twisting moment (N m) at twist ``beta`` (rad).

    With ``b = G a^2 beta / (mu F_N)``, Eq. B-3 is a quadratic in ``s``: ``s = 2 - sqrt(1 + 8 b)``
    (the root with ``s <= 1``), ``M_T = 2/3 mu F_N a (1 - s^2)``. Beyond
    ``beta_max = 3 mu F_N / (8 G a^2)`` (``s = 0``) the formula is undefined; the moment is held at
    its limit ``2/3 mu F_N a`` there (flagged in the docs; use :func:`lubkin_moment_from_twist`
    for large twists).
    """
    b = (
        _arr(G, "G", positive=True)
        * _arr(a, "a", positive=True) ** 2
        * _arr(beta, "beta", nonneg=True)
        / (_mu(mu) * _arr(F_N, "F_N", positive=True))
    )
    s = np.clip(2.0 - np.sqrt(1.0 + 8.0 * b), 0.0, 1.0)
    return 2.0 / 3.0 * mu * F_N * a * (1.0 - s**2)  # Eq. 4-4 / B-3 inverted


def deresiewicz_torsional_stiffness(
    M_T: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike
) -> np.ndarray:
    """Tangent torsional stiffness ``k_t = dM_T/dbeta`` (N m / rad), thesis Eq. B-4.

    ``k_t = 16 G a^3 / 3 [2 (1 - 3/2 M_T/(mu F_N a))^(-1/2) - 1]^(-1)``; ``16 G a^3 / 3`` at zero
    moment, zero at ``M_T = 2/3 mu F_N a``.
    """
    m = _arr(M_T, "M_T", nonneg=True) / (_mu(mu) * _arr(F_N, "F_N", positive=True) * _arr(a, "a", positive=True))
    if np.any(m > 2.0 / 3.0 + 1e-12):
        raise InputError(f"M_T / (mu F_N a) = {np.max(m):.4g} > 2/3: outside Eq. B-4")
    s = np.sqrt(np.clip(1.0 - 1.5 * m, 0.0, None))
    with np.errstate(divide="ignore"):
        return 16.0 * _arr(G, "G", positive=True) * np.asarray(a) ** 3 / 3.0 * s / (2.0 - s)  # Eq. B-4


def full_slip_moment(F_N: ArrayLike, a: ArrayLike, mu: ArrayLike) -> np.ndarray:
    """Twisting moment at full slip, ``(3 pi / 16) mu F_N a`` (N m): Eq. B-1 with ``q = mu p(r)``
    and the Hertz pressure ``p = p0 sqrt(1 - r^2/a^2)`` over the whole contact."""
    return 3.0 * np.pi / 16.0 * _mu(mu) * _arr(F_N, "F_N", nonneg=True) * _arr(a, "a", positive=True)


def _lubkin_J(s: np.ndarray) -> np.ndarray:
    """``J(s) = K(m) - E(m)`` with parameter ``m = 1 - s^2`` (modulus ``k = sqrt(1 - s^2)``)."""
    m = 1.0 - s**2
    return ellipk(m) - ellipe(m)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(96)


def lubkin_twist(
    c_over_a: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike
) -> np.ndarray:
    """Twist angle (rad) of Lubkin's (1951) exact solution for stick radius ``c``.

    ``beta = 3 mu F_N / (4 pi G a^2) [K(k) - E(k)]`` with Lubkin's modulus ``k = sqrt(1-(c/a)^2)``
    (``k' = c/a``), complete elliptic integrals of the first and second kind. Derived (see
    docs/theory.md) by superposing rigid torsional punches of radius ``t`` in ``c <= t <= a``
    (each contributes a rigid rotation inside ``r < t``, so the stick zone ``r < c`` turns
    rigidly by ``beta``) with the density fixed by an Abel equation so that the traction in the
    slip annulus equals ``mu p(r)``. Limits: ``beta -> 0`` like ``3 mu F_N k^2 / (16 G a^2)`` as
    ``c -> a`` and ``beta -> infinity`` (logarithmically) as ``c -> 0``: full slip is reached only
    at infinite twist.
    """
    s = _unit(_arr(c_over_a, "c_over_a"), "c_over_a")
    pref = 3.0 * _mu(mu) * _arr(F_N, "F_N", nonneg=True) / (
        4.0 * np.pi * _arr(G, "G", positive=True) * _arr(a, "a", positive=True) ** 2
    )
    with np.errstate(divide="ignore"):
        return pref * _lubkin_J(s)


def lubkin_moment(c_over_a: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike) -> np.ndarray:
    """Twisting moment (N m) of Lubkin's exact solution for stick radius ``c``, Eq. B-1.

    From the same punch superposition as :func:`lubkin_twist` (each punch of radius ``t`` and
    twist ``dbeta`` carries ``16 G t^3 dbeta / 3``), integrating by parts::

        M_T / (mu F_N a) = 4/pi [ s_c^3 J(s_c) + 3 int_{s_c}^1 s^2 J(s) ds ],  s_c = c/a,

    ``J(s) = K(k) - E(k)``, ``k = sqrt(1 - s^2)``; the integral by 96-point Gauss-Legendre
    quadrature (vectorised). Limits: ``(3 pi/16) mu F_N a`` at ``c = 0`` (= Eq. B-1 with
    ``q = mu p`` everywhere, i.e. Eq. B-2's ``k' = 0`` value) and 0 at ``c = a``; the small-twist
    stiffness is ``16 G a^3 / 3``, as Eq. B-4.
    """
    s = _unit(_arr(c_over_a, "c_over_a"), "c_over_a")
    x = 0.5 * (_GL_X + 1.0)  # nodes on [0, 1]
    sc = s[..., None]
    nodes = sc + (1.0 - sc) * x
    integral = 0.5 * (1.0 - s) * np.sum(_GL_W * nodes**2 * _lubkin_J(nodes), axis=-1)
    with np.errstate(invalid="ignore"):
        edge = np.where(s > 0.0, s**3 * _lubkin_J(np.where(s > 0.0, s, 1.0)), 0.0)
    m = 4.0 / np.pi * (edge + 3.0 * integral)
    return m * _mu(mu) * _arr(F_N, "F_N", nonneg=True) * _arr(a, "a", positive=True)


def lubkin_moment_from_twist(
    beta: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike
) -> dict:
    """Lubkin's exact moment-twist curve: ``M_T(beta)`` by inverting :func:`lubkin_twist`.

    ``J(c/a) = 4 pi G a^2 beta / (3 mu F_N)`` is solved for ``c/a`` by vectorised bisection
    (``J`` decreases monotonically from infinity at 0 to 0 at 1), then
    :func:`lubkin_moment` gives ``M_T``.

    Returns
    -------
    dict
        ``moment`` (N m) and ``c_over_a`` (stick radius / contact radius), shaped like beta.
    """
    beta = _arr(beta, "beta", nonneg=True)
    target = (
        4.0 * np.pi * _arr(G, "G", positive=True) * _arr(a, "a", positive=True) ** 2 * beta
        / (3.0 * _mu(mu) * _arr(F_N, "F_N", positive=True))
    )
    target = np.broadcast_to(target, np.broadcast(target, a, F_N, mu, G).shape)
    lo = np.zeros(target.shape)
    hi = np.ones(target.shape)
    for _ in range(64):  # bisection to ~1e-19 in c/a
        mid = 0.5 * (lo + hi)
        too_small_c = _lubkin_J(np.maximum(mid, 1e-300)) > target  # J too big -> c larger
        lo = np.where(too_small_c, mid, lo)
        hi = np.where(too_small_c, hi, mid)
    s = np.where(target > 0.0, 0.5 * (lo + hi), 1.0)
    return {"moment": lubkin_moment(s, F_N, a, mu), "c_over_a": s}


def lubkin_stick_traction(
    r_over_a: ArrayLike, c_over_a: float, F_N: float, a: float, mu: float
) -> np.ndarray:
    """Torsional shear traction ``q(r)`` (Pa) of Lubkin's solution (Eq. B-1 integrand).

    Evaluated from the punch superposition everywhere:
    ``q = (4 G / pi) r int_{max(r, c)}^a phi(t) / sqrt(t^2 - r^2) dt`` with
    ``phi(t) = mu p0 E(k_t) / (2 G t)``, ``k_t = sqrt(1 - t^2/a^2)`` (``G`` cancels), by
    96-point Gauss-Legendre quadrature after ``t^2 = r^2 + w^2``. In the slip annulus
    ``c <= r <= a`` this reproduces ``mu p(r)`` (the Abel inversion that defines ``phi``; the
    tests check it); in the stick zone it stays below ``mu p(r)`` (Coulomb).
    """
    rr = _unit(_arr(r_over_a, "r_over_a"), "r_over_a")
    sc = float(_unit(_arr(c_over_a, "c_over_a"), "c_over_a"))
    p0 = 3.0 * F_N / (2.0 * np.pi * a**2)
    x = 0.5 * (_GL_X + 1.0)
    r = rr[..., None]
    # dt / sqrt(t^2 - r^2) = dw / t with t^2 = r^2 + w^2, w in [sqrt(max(c, r)^2 - r^2), sqrt(1 - r^2)]
    w0 = np.sqrt(np.clip(np.maximum(sc, r) ** 2 - r**2, 0.0, None))
    w1 = np.sqrt(np.clip(1.0 - r**2, 0.0, None))
    w = w0 + (w1 - w0) * x
    t2 = np.maximum(r**2 + w**2, 1e-300)
    integ = 0.5 * (w1 - w0)[..., 0] * np.sum(_GL_W * ellipe(np.clip(1.0 - t2, 0.0, 1.0)) / t2, axis=-1)
    return (2.0 / np.pi) * rr * integ * mu * p0


def lubkin_moment_eq_b2_as_printed(c_over_a: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike) -> np.ndarray:
    """Thesis Eq. B-2 evaluated literally as printed (for the record; do not validate against it).

    ``M_T = mu F_N a / (4 pi) {3 pi^2/4 + k'^2 [6 K + (4 k'^2 - 3) D] - 3 k K asin k'
    - 3 k^2 [K I_3/2 - D I_1/2]}``, ``k = sqrt(1 - (c/a)^2)``, ``k' = c/a``, ``D = (K - E)/k^2``,
    ``I_n = int_0^{pi/2} asin(k' sin alpha) / (1 - k'^2 sin^2 alpha)^n d alpha`` by quadrature.

    It reproduces the full-slip limit ``(3 pi/16) mu F_N a`` at ``k' = 0``, but as printed it
    does *not* vanish as ``c -> a`` (about ``0.81 mu F_N a``), so a term was lost in
    transcription; :func:`lubkin_moment` is the verified form used everywhere else.
    """
    kp = _unit(_arr(c_over_a, "c_over_a"), "c_over_a")
    k2 = 1.0 - kp**2
    K = ellipk(k2)
    E = ellipe(k2)
    with np.errstate(invalid="ignore", divide="ignore"):
        D = np.where(k2 > 0.0, (K - E) / np.where(k2 > 0, k2, 1.0), np.pi / 4.0)
    al = 0.25 * np.pi * (_GL_X + 1.0)
    sa = np.sin(al)
    kk = kp[..., None]
    num = np.arcsin(kk * sa)
    den = np.clip(1.0 - kk**2 * sa**2, 1e-300, None)
    i32 = 0.25 * np.pi * np.sum(_GL_W * num / den**1.5, axis=-1)
    i12 = 0.25 * np.pi * np.sum(_GL_W * num / den**0.5, axis=-1)
    k = np.sqrt(k2)
    with np.errstate(invalid="ignore"):
        brace = (
            3.0 * np.pi**2 / 4.0
            + kp**2 * (6.0 * K + (4.0 * kp**2 - 3.0) * D)
            - 3.0 * k * np.where(k2 < 1.0, K, 0.0) * np.arcsin(kp)
            - 3.0 * k2 * (np.where(kp > 0, K, 0.0) * i32 - D * i12)
        )
    return _mu(mu) * _arr(F_N, "F_N", nonneg=True) * _arr(a, "a", positive=True) / (4.0 * np.pi) * brace  # Eq. B-2


# ---------------------------------------------------------------------------------------------
# rolling creep (Johnson 1985)
# ---------------------------------------------------------------------------------------------
def _creep_scale(F_N, a, mu, G, nu, direction):
    if direction not in ("x", "y"):
        raise InputError(f"direction must be 'x' (Eq. 4-5) or 'y' (Eq. 4-6), got {direction!r}")
    nu = _nu(nu)
    factor = 4.0 - 3.0 * nu if direction == "x" else 4.0 - nu
    return (
        3.0 * _mu(mu) * _arr(F_N, "F_N", positive=True) * factor
        / (16.0 * _arr(G, "G", positive=True) * _arr(a, "a", positive=True) ** 2)
    )


def johnson_creep(
    Q: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike, nu: ArrayLike,
    direction: str = "x",
) -> np.ndarray:
    """Creep ratio of a rolling circular contact transmitting traction ``Q``, Johnson (1985).

    ``direction='x'`` (traction along the rolling direction), thesis Eq. 4-5:
    ``eps_x = -3 mu F_N (4 - 3 nu) / (16 G a^2) {1 - (1 - Q/(mu F_N))^(1/3)}``;
    ``direction='y'`` (transverse), Eq. 4-6, with ``(4 - nu)``. ``|Q| <= mu F_N`` (full slip
    at equality); the result has the sign of ``-Q``.
    """
    scale = _creep_scale(F_N, a, mu, G, nu, direction)
    q = _arr(Q, "Q") / (mu * np.asarray(F_N, dtype=float))
    if np.any(np.abs(q) > 1.0 + 1e-12):
        raise InputError(f"|Q| / (mu F_N) = {np.max(np.abs(q)):.4g} > 1: beyond full slip")
    return -np.sign(q) * scale * (1.0 - np.cbrt(1.0 - np.minimum(np.abs(q), 1.0)))  # Eqs. 4-5/4-6


def johnson_creep_force(
    creep: ArrayLike, F_N: ArrayLike, a: ArrayLike, mu: ArrayLike, G: ArrayLike, nu: ArrayLike,
    direction: str = "x",
) -> np.ndarray:
    """Inverse of Eqs. 4-5 / 4-6: traction ``Q`` (N) for a creep ratio.

    ``Q = mu F_N [1 - (1 - |eps| / eps0)^3]`` signed like ``-eps`` for ``|eps| < eps0 =
    3 mu F_N (4 - 3nu or 4 - nu) / (16 G a^2)``, and ``mu F_N`` (full slip) beyond.
    As printed, with G, this is Johnson's result for two identical elastic bodies (both surfaces
    strain; Dundurs beta = 0); one elastic body on a rigid flat creeps half as much at the same
    traction: pass 2 G (the ``rolling`` case, docs/contact_cases.md).
    """
    scale = _creep_scale(F_N, a, mu, G, nu, direction)
    e = _arr(creep, "creep")
    ratio = np.minimum(np.abs(e) / scale, 1.0)
    return -np.sign(e) * mu * np.asarray(F_N, dtype=float) * (1.0 - (1.0 - ratio) ** 3)


# ---------------------------------------------------------------------------------------------
# assemblies and rough contact
# ---------------------------------------------------------------------------------------------
def thornton_fcc_sigma1(sigma3: ArrayLike, mu: ArrayLike, sigma2: ArrayLike | None = None) -> np.ndarray:
    """Major principal stress at failure of an FCC array of rigid spheres, Thornton (1979), Eq. 4-7.

    ``2 sigma1 / (sigma2 + sigma3) = 2 (1 + mu) / (1 - mu)``, i.e.
    ``sigma1 = (sigma2 + sigma3) (1 + mu) / (1 - mu)``; ``sigma2`` defaults to ``sigma3``
    (triaxial compression), giving ``sigma1 / sigma3 = 2 (1 + mu)/(1 - mu)``: 156.4 kPa for
    ``mu = 0.22`` at 50 kPa, as in ch. 4.3.2.
    """
    s3 = _arr(sigma3, "sigma3", positive=True)
    s2 = s3 if sigma2 is None else _arr(sigma2, "sigma2", positive=True)
    mu = _arr(mu, "mu", nonneg=True)
    if np.any(mu >= 1.0):
        raise InputError(f"mu must be < 1 in Eq. 4-7, got {mu!r}")
    return (s2 + s3) * (1.0 + mu) / (1.0 - mu)  # Eq. 4-7


def fcc_contact_force(sigma: float, R: float) -> float:
    """Normal force (N) of every contact of an FCC array of spheres under isotropic stress sigma (Pa).

    Love-Weber average over one sphere (volume ``a^3 / 4 = 4 sqrt(2) R^3``, 12 contacts of branch
    ``R n``): ``sigma V = sum N R n_x^2 = 4 N R`` gives ``N = sqrt(2) sigma R^2``.
    """
    return math.sqrt(2.0) * sigma * R * R


def fcc_face_stiffness(sigma: float, R: float, E: float, nu: float, length: float) -> float:
    """Stiffness dF/dd (N/m) of one face of an FCC sample of side ``length`` at isotropic stress sigma.

    Moving one face by d strains the sample by d / L along its normal; the 8 contacts of a
    sphere with a component along it close by ``R d / L`` each, so ``d sigma = k_c d / (sqrt(2) R L)``
    and ``dF/dd = L k_c / (sqrt(2) R)`` (``F = sigma L^2``), with ``k_c = 3 N / (2 delta)`` the
    Hertz stiffness (Eq. 4-2, two spheres) at the contact force :func:`fcc_contact_force`.
    For the unit cell (L = 2 sqrt(2) R) this is ``2 k_c``.
    """
    if not sigma > 0:
        raise InputError(f"FCC stress must be > 0 (compressive), got {sigma}")
    n = fcc_contact_force(sigma, R)
    delta = float(hertz_approach(n, R, E, nu, E, nu, R2=R))
    k_c = 1.5 * n / delta
    return length * k_c / (math.sqrt(2.0) * R)


def pastewka_robbins_area(
    F_N: ArrayLike, R: ArrayLike, E_star: ArrayLike, g: ArrayLike, kappa: ArrayLike = 2.0
) -> np.ndarray:
    """Real contact area of a rough sphere, Pastewka & Robbins (2016), thesis Eq. 6-2 (m^2).

    ``A = pi a0^2 erf(kappa F_N / (2 sqrt(pi) E* g a0^2))`` with the smooth Hertz radius
    ``a0 = (3 F_N R / (4 E*))^(1/3)`` (Eq. 6-1), ``g`` the rms surface slope, ``kappa ~ 2``
    (Mueser 2016). Limits: ``pi a0^2`` (Hertz) for a smooth surface (``g -> 0``), and the
    linear rough-contact law ``A = kappa F_N / (g E*)`` at light load.
    """
    f = _arr(F_N, "F_N", positive=True)
    e_star = _arr(E_star, "E_star", positive=True)
    g = _arr(g, "g", positive=True)
    a0 = np.cbrt(3.0 * f * _arr(R, "R", positive=True) / (4.0 * e_star))  # Eq. 6-1
    return np.pi * a0**2 * erf(kappa * f / (2.0 * np.sqrt(np.pi) * e_star * g * a0**2))  # Eq. 6-2


# ---------------------------------------------------------------------------------------------
# elastic-plastic sphere contact (issue 7)
# ---------------------------------------------------------------------------------------------
def thornton_plastic_force(
    delta: ArrayLike, R_eff: ArrayLike, E_star: ArrayLike, p_y: ArrayLike
) -> np.ndarray:
    """Loading branch of Thornton's (1997) elastic-perfectly plastic sphere contact (N).

    C. Thornton, "Coefficient of restitution for collinear collisions of elastic-perfectly
    plastic spheres", J. Appl. Mech. 64 (1997) 383-386. The Hertz pressure is truncated at the
    limiting contact pressure ``p_y``: Hertz (Eq. 4-2) up to ``delta_y = (pi p_y / (2 E*))^2
    R_eff``, then ``F = F_y + pi p_y R_eff (delta - delta_y)``. ``p_y`` is a model parameter;
    :func:`hertz_first_yield_pressure` gives the Hertz pressure at first yield.
    """
    d = _arr(delta, "delta", nonneg=True)
    r = _arr(R_eff, "R_eff", positive=True)
    es = _arr(E_star, "E_star", positive=True)
    py = _arr(p_y, "p_y", positive=True)
    d_y = (np.pi * py / (2.0 * es)) ** 2 * r
    f_y = 4.0 / 3.0 * es * np.sqrt(r) * d_y**1.5
    hertz = 4.0 / 3.0 * es * np.sqrt(r) * d**1.5  # Eq. 4-2
    return np.where(d <= d_y, hertz, f_y + np.pi * py * r * (d - d_y))


def _jg_constants(R, E, nu, sigma_y):
    R = _arr(R, "R", positive=True)
    nu = _nu(nu)
    sy = _arr(sigma_y, "sigma_y", positive=True)
    e_star = effective_modulus(E, nu)
    C = 1.295 * np.exp(0.736 * nu)
    w_c = (np.pi * C * sy / (2.0 * e_star)) ** 2 * R
    a_c = np.sqrt(R * w_c)
    P_c = 4.0 / 3.0 * (R / e_star) ** 2 * (C * np.pi * sy / 2.0) ** 3
    B = 0.14 * np.exp(23.0 * sy / e_star)
    return R, sy, e_star, C, w_c, a_c, P_c, B


def jackson_green_contact_radius(
    delta: ArrayLike, R: ArrayLike, E: ArrayLike, nu: ArrayLike, sigma_y: ArrayLike
) -> np.ndarray:
    """Contact radius (m) of an elastic-perfectly plastic sphere on a rigid flat, Jackson & Green 2005.

    R. L. Jackson, I. Green, "A finite element study of elasto-plastic hemispherical contact
    against a rigid flat", J. Tribol. 127 (2005) 343-354, doi:10.1115/1.1866166:
    ``a = sqrt(R delta)`` (Hertz) for ``delta/delta_c < 1.9``, else
    ``a = a_c sqrt(w) (w / 1.9)^(B/2)``, ``w = delta/delta_c``, ``B = 0.14 exp(23 sigma_y/E*)``.
    Critical interference ``delta_c = (pi C sigma_y / (2 E*))^2 R``, ``C = 1.295 exp(0.736 nu)``.
    """
    d = _arr(delta, "delta", nonneg=True)
    R, sy, e_star, C, w_c, a_c, P_c, B = _jg_constants(R, E, nu, sigma_y)
    w = d / w_c
    return np.where(w < 1.9, np.sqrt(R * d), a_c * np.sqrt(w) * (np.maximum(w, 1.9) / 1.9) ** (B / 2.0))


def jackson_green_force(
    delta: ArrayLike, R: ArrayLike, E: ArrayLike, nu: ArrayLike, sigma_y: ArrayLike
) -> np.ndarray:
    """Normal force (N) of an elastic-perfectly plastic sphere on a rigid flat, Jackson & Green 2005.

    (Reference as in :func:`jackson_green_contact_radius`.) With ``w = delta/delta_c`` and the
    critical force ``P_c = 4/3 (R/E*)^2 (C pi sigma_y / 2)^3``: ``P = P_c w^(3/2)`` (Hertz,
    Eq. 4-2) for ``w < 1.9``; beyond,
    ``P/P_c = exp(-w^(5/12)/4) w^(3/2) + 4 H_G/(C sigma_y) [1 - exp(-w^(5/9)/25)] w`` with the
    geometric hardness ``H_G / sigma_y = 2.84 [1 - exp(-0.82 (a/R)^(-0.7))]``. The fit was
    made for ``w`` up to about 110 (and ``a/R <= 0.41``); at the ``w`` of a 100 MPa quartz-like
    grain at 10 um approach (``w`` of several hundred) it is an extrapolation toward the
    flat-punch hardness limit ``P -> pi a^2 H_G``. The sphere between two plates has this
    force at each contact while ``delta << R``.
    """
    d = _arr(delta, "delta", nonneg=True)
    R, sy, e_star, C, w_c, a_c, P_c, B = _jg_constants(R, E, nu, sigma_y)
    w = d / w_c
    a = jackson_green_contact_radius(d, R, E, nu, sigma_y)
    with np.errstate(divide="ignore", over="ignore"):
        hg = sy * 2.84 * (1.0 - np.exp(-0.82 * np.maximum(a / R, 1e-300) ** (-0.7)))
    plastic = np.exp(-0.25 * w ** (5.0 / 12.0)) * w**1.5 + 4.0 * hg / (C * sy) * (
        1.0 - np.exp(-(w ** (5.0 / 9.0)) / 25.0)
    ) * w
    return P_c * np.where(w < 1.9, w**1.5, plastic)


# ---------------------------------------------------------------------------------------------
# the thesis's grain material (ch. 3.3.1)
# ---------------------------------------------------------------------------------------------
#: Ch. 3.3.1 thesis grain: yield 10 MPa, 110 MPa at 0.05 plastic strain (plastic modulus 2 GPa).
THESIS_HARDENING_RISE = 100e6
THESIS_HARDENING_STRAIN = 0.05


def thesis_hardening_curve(sigma_y0: float) -> tuple[list[float], list[float]]:
    """Hardening table ``(eps_p, sigma_y)`` of ch. 3.3.1 started at the initial yield stress
    ``sigma_y0`` (Pa): ``sigma_y0`` to ``sigma_y0 + 100 MPa`` at a plastic strain of 0.05 (plastic
    modulus 2 GPa), perfectly plastic beyond. At 10 MPa it is the thesis's grain."""
    sy = float(sigma_y0)
    if not (math.isfinite(sy) and sy > 0):
        raise InputError(f"initial yield stress must be finite and > 0, got {sigma_y0!r} Pa")
    return [0.0, THESIS_HARDENING_STRAIN], [sy, sy + THESIS_HARDENING_RISE]


# ---------------------------------------------------------------------------------------------
# visual hull of silhouettes (thesis ch. 5.2.3, Figs. 5-5 to 5-7)
# ---------------------------------------------------------------------------------------------
def visual_hull_sphere_ratio(n_views: ArrayLike) -> np.ndarray:
    """``V_grain / V_hull`` of a sphere seen in ``N`` orthographic views ``180 / N`` degrees apart.

    The views turn about a vertical axis through the centre, so every horizontal slice of the
    visual hull (Laurentini 1994) is the intersection of the ``N`` strips that the slice's
    circle casts: the regular ``2N``-gon circumscribing the circle, of area
    ``2N r^2 tan(pi / 2N)``. The ratio is the same for every slice:
    ``V_grain / V_hull = pi / (2N tan(pi / 2N))`` (0.785 for N = 2, 0.948 for N = 4, 0.9987
    for N = 25: the thesis's Fig. 5-7 finds 0.95 for four projections).

    A. Laurentini, "The visual hull concept for silhouette-based image understanding", IEEE
    Trans. PAMI 16 (1994) 150-162, doi:10.1109/34.273735.
    """
    n = _arr(n_views, "n_views")
    if np.any((n < 2) | (n != np.round(n))):
        raise InputError(f"n_views must be integers >= 2, got {n_views!r}")
    return np.pi / (2.0 * n * np.tan(np.pi / (2.0 * n)))


def visual_hull_sphere_volume(diameter: ArrayLike, n_views: ArrayLike) -> np.ndarray:
    """Volume (m^3) of the visual hull of a sphere of ``diameter`` (m) in ``N`` views ``180 / N``
    degrees apart: ``pi D^3 / 6`` divided by :func:`visual_hull_sphere_ratio`."""
    d = _arr(diameter, "diameter", positive=True)
    return np.pi * d**3 / 6.0 / visual_hull_sphere_ratio(n_views)


def supporting_polygon_area(Q: ArrayLike, angles: ArrayLike) -> float:
    """Area of the polygon cut out by the pairs of supporting lines of an ellipse in given views.

    The ellipse is ``{q : q^T Q q <= 1}`` (``Q`` symmetric positive definite, 2 x 2); view
    ``theta`` (radians) projects the plane onto the direction ``n = (cos theta, -sin theta)``
    (the image column of a grain turned by ``theta`` counter-clockwise seen from above), so its
    strip is ``|n . q| <= h(n)`` with the support ``h(n) = sqrt(n^T Q^-1 n)``. Every supporting
    line touches the ellipse, so each of the ``2N`` half-planes (normals ``+-n``) gives one edge:
    sorted by angle, consecutive lines meet at the polygon's vertices (exact half-plane
    intersection; area by the shoelace formula).

    Returns
    -------
    float
        The area, in the units of ``Q^(-1/2)`` squared; ``inf`` when the view directions leave a
        gap of 180 degrees or more (an unbounded strip intersection).
    """
    Q = np.asarray(Q, dtype=float)
    if Q.shape != (2, 2) or not np.all(np.isfinite(Q)) or abs(Q[0, 1] - Q[1, 0]) > 1e-12 * np.abs(Q).max():
        raise InputError(f"Q must be a symmetric 2 x 2 matrix, got {Q!r}")
    if np.any(np.linalg.eigvalsh(Q) <= 0):
        raise InputError("Q must be positive definite (an ellipse)")
    th = _arr(angles, "angles").ravel()
    phi = np.concatenate([-th, np.pi - th]) % (2.0 * np.pi)  # normal directions of the 2N lines
    phi = np.sort(phi)
    keep = np.concatenate([[True], np.diff(phi) > 1e-12])  # a view and its opposite give one strip
    phi = phi[keep]
    if phi.size > 1 and (2.0 * np.pi + phi[0] - phi[-1]) < 1e-12:
        phi = phi[:-1]
    gaps = np.diff(np.concatenate([phi, [phi[0] + 2.0 * np.pi]]))
    if phi.size < 3 or gaps.max() >= np.pi - 1e-12:
        return float("inf")
    n = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    h = np.sqrt(np.einsum("ki,ij,kj->k", n, np.linalg.inv(Q), n))
    n2, h2 = np.roll(n, -1, axis=0), np.roll(h, -1)
    det = n[:, 0] * n2[:, 1] - n[:, 1] * n2[:, 0]
    vx = (h * n2[:, 1] - h2 * n[:, 1]) / det  # Cramer's rule for n . v = h, n2 . v = h2
    vy = (n[:, 0] * h2 - n2[:, 0] * h) / det
    return float(0.5 * np.sum(vx * np.roll(vy, -1) - np.roll(vx, -1) * vy))


def ellipsoid_matrix(semi_axes: ArrayLike, rotation: ArrayLike | None = None) -> np.ndarray:
    """``A = R diag(1 / a_i^2) R^T``: the ellipsoid ``{p : p^T A p <= 1}`` of semi-axes
    ``a_i`` (m) along the columns of the rotation matrix ``R`` (identity if None)."""
    a = _arr(semi_axes, "semi_axes", positive=True)
    if a.shape != (3,):
        raise InputError(f"semi_axes must hold three lengths, got {semi_axes!r}")
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-10):
        raise InputError("rotation must be a 3 x 3 orthogonal matrix")
    return R @ np.diag(1.0 / a**2) @ R.T


def visual_hull_ellipsoid_volume(A: ArrayLike, angles: ArrayLike) -> float:
    """Exact volume (m^3) of the visual hull of the ellipsoid ``{p : p^T A p <= 1}`` in
    orthographic views turned by ``angles`` (radians) about the vertical axis ``z``.

    A horizontal view sees each slice ``z = const`` on its own image row, so the hull is the
    stack of the 2D hulls of the slices. Writing ``A = [[A2, b], [b^T, c]]``, the slice at
    height ``z`` is the ellipse ``(q - q0)^T A2 (q - q0) <= s(z)^2`` with
    ``s^2 = 1 - z^2 / z_max^2`` and ``z_max^2 = (A^-1)_zz``: every slice is the same ellipse
    ``A2`` scaled by ``s`` (and shifted), so its hull is the same polygon scaled by ``s``
    (:func:`supporting_polygon_area`) and ``V_hull = P(A2) * integral s^2 dz = (4/3) z_max P(A2)``.
    A sphere in views ``180 / N`` apart gives :func:`visual_hull_sphere_volume`.
    """
    A = np.asarray(A, dtype=float)
    if A.shape != (3, 3) or np.any(np.linalg.eigvalsh(0.5 * (A + A.T)) <= 0):
        raise InputError("A must be a symmetric positive definite 3 x 3 matrix")
    z_max = math.sqrt(np.linalg.inv(A)[2, 2])
    return 4.0 / 3.0 * z_max * supporting_polygon_area(A[:2, :2], angles)


# ---------------------------------------------------------------------------------------------
# App. C: tensile strength of a grain in Hertzian response (Christensen; Russell & Muir Wood)
# ---------------------------------------------------------------------------------------------
#: Table C-2 (App. C): chi, sigma_c (Pa), sigma_t (Pa), normal force at the onset of breakage
#: (N) of the thesis's sphere (D = 2.2 mm, E = 63 GPa, nu = 0.3; Table C-1).
TABLE_C2 = ((9.0, 2000e6, 200e6, 942.0), (19.0, 2000e6, 100e6, 589.0), (49.0, 2000e6, 40e6, 263.0),
            (99.0, 2000e6, 20e6, 138.0), (199.0, 2000e6, 10e6, 65.0))


def christensen_strengths(sigma_c: ArrayLike, chi: ArrayLike) -> dict:
    """Christensen's intrinsic strength and the uniaxial strengths (Eqs. C-3, C-4 corrected).

    ``chi = |sigma_c| / sigma_t - 1`` and ``kappa = (1 + chi) |sigma_c| / sqrt(3)`` (Eq. C-3).
    Eq. C-4 as printed gives ``sigma_t = -sqrt(3) kappa / (1 + chi)^2``: its minus sign makes
    the tensile strength negative (a compressive stress). The corrected Eq. C-4, returned here,
    is ``sigma_c = -sqrt(3) kappa / (1 + chi)`` (compression negative) and
    ``sigma_t = +sqrt(3) kappa / (1 + chi)^2 = |sigma_c| / (1 + chi)``, consistent with Eq. C-3
    and with the polynomial criterion Eq. C-1 in uniaxial tension (:func:`christensen_criterion`).

    Returns
    -------
    dict
        ``kappa`` (Pa), ``sigma_c`` (Pa, negative), ``sigma_t`` (Pa, positive).
    """
    sc = np.abs(_arr(sigma_c, "sigma_c", positive=False))
    if np.any(~(sc > 0)):
        raise InputError(f"sigma_c must be non-zero, got {sigma_c!r}")
    chi = _arr(chi, "chi", positive=True)
    kappa = (1.0 + chi) * sc / math.sqrt(3.0)  # Eq. C-3
    return {"kappa": kappa, "sigma_c": -math.sqrt(3.0) * kappa / (1.0 + chi),  # Eq. C-4
            "sigma_t": math.sqrt(3.0) * kappa / (1.0 + chi) ** 2}  # Eq. C-4, sign corrected


def christensen_criterion(stress: ArrayLike, sigma_c: float, chi: float) -> np.ndarray:
    """Left minus right side of Eq. C-1 over ``kappa^2 / (1 + chi)``: < 0 inside, 0 on the surface.

    ``stress`` is (..., 6) ``[xx, yy, zz, yz, xz, xy]`` (Pa, tension positive);
    ``chi kappa / sqrt(3) I1 + (1 + chi)^2 J2 < kappa^2 / (1 + chi)`` (Eq. C-1) with
    ``J2 = I1^2 / 3 - I2`` (Eq. C-2, ``I2`` the second invariant of the stress).
    """
    s = np.asarray(stress, dtype=float)
    kappa = float(christensen_strengths(sigma_c, chi)["kappa"])
    i1 = s[..., 0] + s[..., 1] + s[..., 2]
    i2 = s[..., 0] * s[..., 1] + s[..., 1] * s[..., 2] + s[..., 2] * s[..., 0] - (s[..., 3:] ** 2).sum(axis=-1)
    j2 = i1 ** 2 / 3.0 - i2  # Eq. C-2
    rhs = kappa ** 2 / (1.0 + chi)
    return (chi * kappa / math.sqrt(3.0) * i1 + (1.0 + chi) ** 2 * j2) / rhs - 1.0  # Eq. C-1


def russell_muir_wood_a(mu: ArrayLike = 0.0) -> np.ndarray:
    """Russell & Muir Wood's factor ``a(mu)`` of the sphere's critical stress (Eq. C-6)."""
    mu = _arr(mu, "mu", nonneg=True)
    r2 = math.sqrt(2.0)
    return 3.0 * (3.0 / 32.0 + r2 / 24.0 + (r2 / 12.0 - 0.25) * mu + (0.5 - r2 / 3.0) * mu ** 2) / (
        (2.0 - r2) * (1.0 + mu))  # Eq. C-6


def contact_angle_eq_c8(force: ArrayLike, R: ArrayLike, E: ArrayLike, nu: ArrayLike) -> np.ndarray:
    """Eq. C-8 with its typesetting corrected: ``theta = 2 acos(1 - (3 F (1 - nu^2) / (4 E R^2))^(2/3))`` (rad).

    As printed Eq. C-8 has ``R`` where ``R^2`` belongs (``3 F (1 - nu^2) / (4 E R)`` is a length,
    not a number); with ``R^2`` the bracket is ``(a / R)^2 = delta / R`` of Hertz (Eq. C-7, whose
    corrected form is ``F = 4/3 E / (1 - nu^2) sqrt(R) delta^(3/2)``, i.e. :func:`hertz_force`;
    as printed it reads ``sqrt(R delta^(3/2))``, whose delta^(3/4) is not Hertz's power). Note
    that this angle is about ``2 sqrt(2) a / R``,
    twice the angle at which the contact circle is seen from the centre: see
    :func:`russell_muir_wood_force`.
    """
    q = 3.0 * _arr(force, "force", nonneg=True) * (1.0 - _nu(nu) ** 2) / (
        4.0 * _arr(E, "E", positive=True) * _arr(R, "R", positive=True) ** 2)
    return 2.0 * np.arccos(1.0 - q ** (2.0 / 3.0))  # Eq. C-8 (R^2)


def russell_muir_wood_force(sigma_t: ArrayLike, chi: ArrayLike, R: ArrayLike, E: ArrayLike, nu: ArrayLike,
                            mu: ArrayLike = 0.0, angle: str = "hertz") -> np.ndarray:
    """Normal force (N) at which Russell & Muir Wood's sphere fails in tension (Eq. C-5).

    Eq. C-5, ``sigma_t = a F / (chi pi R^2 sin^2 theta)`` (magnitudes; App. C prints it with the
    soil-mechanics minus sign of tension), is solved for F with ``a(mu)`` of Eq. C-6 and the
    contact angle theta from Hertz (Eq. C-7 corrected). ``angle = "hertz"`` (default):
    ``sin theta = a_H / R``, the half-angle of the Hertz contact circle, with which
    ``pi R^2 sin^2 theta`` is the contact area and ``F = (chi sigma_t pi R^2 / a)^3
    (3 (1 - nu^2) / (4 E R^2))^2`` in closed form. ``angle = "eq_c8"``: theta of Eq. C-8
    (:func:`contact_angle_eq_c8`, about 2 sqrt(2) a_H / R), solved numerically; the force is
    then larger, 8^3 = 512 times at small angles (F = 512 k^3 c^2) and 117 to 137 times at
    the values of Table C-2 (7.3 to 8.5 kN, where the angle is no longer small). Either way the force hardly depends on chi at fixed
    sigma_c (``chi sigma_t = sigma_c chi / (1 + chi)``), which App. C states ("sigma_c is
    unaffected by chi") and which is the opposite of Table C-2's trend.
    """
    st = _arr(sigma_t, "sigma_t", positive=True)
    chi = _arr(chi, "chi", positive=True)
    R = _arr(R, "R", positive=True)
    E = _arr(E, "E", positive=True)
    nu = _nu(nu)
    a = russell_muir_wood_a(mu)
    k = chi * st * np.pi * R ** 2 / a  # F / sin^2 theta at failure (Eq. C-5)
    c = 3.0 * (1.0 - nu ** 2) / (4.0 * E * R ** 2)
    if angle == "hertz":
        return k ** 3 * c ** 2
    if angle != "eq_c8":
        raise InputError(f"angle must be 'hertz' or 'eq_c8', got {angle!r}")
    from scipy.optimize import brentq

    def one(kk, cc):
        g = lambda F: F - kk * np.sin(2.0 * np.arccos(1.0 - (cc * F) ** (2.0 / 3.0))) ** 2  # noqa: E731
        hi = 0.5 / cc  # (c F)^(2/3) < 1: theta < pi
        lo = min(1e-3 * (8.0 * kk) ** 3 * cc ** 2, 1e-3 * hi)  # small-angle root (8 k)^3 c^2, below it g < 0
        return brentq(g, lo, hi, xtol=1e-15 * lo, rtol=1e-13)

    return np.vectorize(one)(k, c)
