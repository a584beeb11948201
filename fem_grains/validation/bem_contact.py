"""Boundary-element reference for the frictionless contact of an elastic rough surface with a
rigid flat (issue 16 item 2; the independent check of :mod:`fem_grains.validation.rough_contact`).

The elastic body is a half-space of contact modulus ``E* = E / (1 - nu^2)`` (the rigid platen
contributes nothing; Eq. 6-1). Its surface is a grid of square cells of side ``dx`` carrying a
uniform pressure each; the normal displacement at a cell centre is the sum of Love's (1929)
closed-form Boussinesq influence coefficients of uniformly loaded rectangles (Johnson,
*Contact Mechanics* 1985, Eq. 3.25; Stanley & Kato 1997, J. Tribol. 119, 481), evaluated as a
convolution by FFT on a grid zero-padded to twice the size, so the surface is *not* periodic
(an isolated contact, as on a sphere).

The contact problem (gap ``g = g0 + u - delta >= 0``, pressure ``p >= 0``, ``p g = 0``,
``dx^2 sum p = F``) is solved by the constrained conjugate-gradient method of Polonsky & Keer
(1999), "A numerical method for solving rough contact problems based on the multi-level
multi-summation and conjugate gradient techniques", Wear 231, 206, with the load imposed
exactly at every iterate; :func:`solve_flat_contact` takes the elastic operator as a function,
so the same algorithm serves any symmetric positive-definite compliance (the finite-element
one of the ``rough_contact`` case included).

Contact area: the number of cells with ``p > 0`` times ``dx^2``. Approach ``delta``: the
rigid-flat displacement from first touch, relative to the half-space at infinity.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fem_grains.errors import InputError, check_positive

__all__ = ["BemResult", "boussinesq_influence", "half_space_operator", "rough_sphere_bem", "solve_flat_contact"]


def boussinesq_influence(nx: int, ny: int, dx: float, e_star: float) -> np.ndarray:
    """Normal surface displacement (m per Pa) at cell-centre offsets ``(i dx, j dx)`` from a
    uniform unit pressure on one ``dx x dx`` cell of a half-space of modulus ``E*`` (Love 1929),
    on the zero-padded ``(2 nx, 2 ny)`` grid in FFT order (negative offsets wrapped)."""
    ix = np.arange(2 * nx)
    iy = np.arange(2 * ny)
    x = np.where(ix < nx, ix, ix - 2 * nx)[:, None] * dx
    y = np.where(iy < ny, iy, iy - 2 * ny)[None, :] * dx
    a = b = 0.5 * dx

    def term(xx, yy1, yy2):
        # xx ln((yy1 + r1) / (yy2 + r2)) with r = sqrt(yy^2 + xx^2)
        return xx * np.log((yy1 + np.hypot(yy1, xx)) / (yy2 + np.hypot(yy2, xx)))

    k = (term(x + a, y + b, y - b) + term(y + b, x + a, x - a) + term(x - a, y - b, y + b)
         + term(y - b, x - a, x + a))
    return k / (math.pi * e_star)


def half_space_operator(shape, dx: float, e_star: float) -> Callable[[np.ndarray], np.ndarray]:
    """``u = apply(p)``: surface displacements (m) of the cells from their pressures (Pa)."""
    nx, ny = shape
    k_hat = np.fft.rfft2(boussinesq_influence(nx, ny, dx, e_star))

    def apply(p: np.ndarray) -> np.ndarray:
        return np.fft.irfft2(np.fft.rfft2(p, s=(2 * nx, 2 * ny)) * k_hat, s=(2 * nx, 2 * ny))[:nx, :ny]

    return apply


def solve_flat_contact(apply: Callable[[np.ndarray], np.ndarray], gap0: np.ndarray, load: float,
                       weight: float | np.ndarray = 1.0, tol: float = 1e-9, max_iter: int = 5000,
                       p0: np.ndarray | None = None) -> tuple[np.ndarray, float, int]:
    """Polonsky & Keer (1999) constrained conjugate gradients for a rigid flat.

    Parameters
    ----------
    apply
        The compliance: displacement (into the body) from the contact unknowns (symmetric
        positive definite in the ``weight``-free sense: nodal forces, or cell pressures).
    gap0
        Initial gap of each unknown (m), >= 0 where the body is first touched.
    load
        Total normal load ``sum weight * p`` (N), imposed at every iterate.
    weight
        Area per unknown (``dx^2`` for pressures; 1 for nodal forces).
    tol
        Stop when the relative change of the load distribution ``sum w |p - p_old| / load`` is
        below ``tol``.
    p0
        Starting distribution (e.g. the solution of the previous load), else uniform.

    Returns
    -------
    p, delta, iterations
        The contact unknowns (>= 0), the approach (m), the iterations used.
    """
    gap0 = np.asarray(gap0, dtype=float)
    load = check_positive(load, "normal load (N)", "solve_flat_contact")
    w = np.broadcast_to(np.asarray(weight, dtype=float), gap0.shape)
    if p0 is not None and np.any(p0 > 0):
        p = np.maximum(np.asarray(p0, dtype=float), 0.0).copy()
    else:
        p = np.ones_like(gap0)
    p *= load / np.sum(w * p)
    t = np.zeros_like(gap0)
    g_old, conj, g_mean = 1.0, 0.0, 0.0
    for it in range(1, max_iter + 1):
        g = apply(p) + gap0
        s = p > 0
        g_mean = float(np.mean(g[s]))
        g -= g_mean
        g_norm = float(np.sum(g[s] ** 2))
        t[s] = g[s] + conj * (g_norm / g_old) * t[s]
        t[~s] = 0.0
        g_old = max(g_norm, 1e-300)
        r = apply(t)
        r -= np.mean(r[s])
        den = float(np.sum(r[s] * t[s]))
        tau = float(np.sum(g[s] * t[s])) / den if den != 0.0 else 0.0
        p_old = p.copy()
        p[s] -= tau * t[s]
        p[p < 0.0] = 0.0
        overlap = (p == 0.0) & (g < 0.0)
        if overlap.any():
            conj = 0.0
            p[overlap] -= tau * g[overlap]
        else:
            conj = 1.0
        p *= load / np.sum(w * p)
        if np.sum(w * np.abs(p - p_old)) / load < tol:
            break
    else:
        raise InputError(f"solve_flat_contact: no convergence in {max_iter} iterations (load {load} N)")
    return p, g_mean, it


@dataclass
class BemResult:
    """Per load: contact area (m^2), approach (m), peak pressure (Pa), iterations; the last
    pressure field (Pa) on the map's grid."""

    force: np.ndarray
    contact_area: np.ndarray
    approach: np.ndarray
    max_pressure: np.ndarray
    iterations: list
    pressure: np.ndarray


def rough_sphere_bem(heights: np.ndarray | None, shape, spacing: float, R: float, E: float, nu: float,
                     forces, taper: np.ndarray | None = None, tol: float = 1e-9) -> BemResult:
    """Frictionless contact of a sphere of radius ``R`` carrying ``heights`` (m, on the grid
    centred on the pole; None: smooth) with a rigid flat, at each of ``forces`` (N).

    The undeformed surface is ``-r^2 / (2 R) + taper * heights`` (the paraboloid of the cap,
    the small-slope form the half-space solution assumes); ``taper`` (same shape, default 1)
    is the window's taper applied to the heights.
    """
    nx, ny = shape
    dx = check_positive(spacing, "spacing (m)", "rough_sphere_bem")
    check_positive(R, "radius R (m)", "rough_sphere_bem")
    e_star = check_positive(E, "E (Pa)", "rough_sphere_bem") / (1.0 - nu**2)
    x = (np.arange(nx) - 0.5 * (nx - 1)) * dx
    y = (np.arange(ny) - 0.5 * (ny - 1)) * dx
    surf = -(x[:, None] ** 2 + y[None, :] ** 2) / (2.0 * R)
    if heights is not None:
        surf = surf + (np.asarray(heights) if taper is None else taper * np.asarray(heights))
    gap0 = surf.max() - surf
    apply = half_space_operator((nx, ny), dx, e_star)
    area, appr, pmax, its = [], [], [], []
    p = None
    for f in np.asarray(forces, dtype=float):
        p, delta, it = solve_flat_contact(apply, gap0, f, dx * dx, tol=tol, p0=p)
        edge = np.concatenate([p[0], p[-1], p[:, 0], p[:, -1]])
        if np.any(edge > 0):
            raise InputError(f"rough_sphere_bem: the contact at {f} N reaches the edge of the "
                             f"{nx * dx * 1e6:.1f} um grid; use a larger map")
        area.append(float(np.count_nonzero(p > 0)) * dx * dx)
        appr.append(delta)
        pmax.append(float(p.max()))
        its.append(it)
    return BemResult(np.asarray(forces, dtype=float), np.array(area), np.array(appr), np.array(pmax), its, p)
