"""How far a sheared sample is from quasi-static: the kinetic energy of the grains' motion
relative to the platens' affine field, and the inertial number.

**Fluctuating kinetic energy.** In a triaxial test the top platen moves at v_top and the bottom
one at v_bot; a sample that follows them quasi-statically moves with the affine field

    v_affine(z) = v_bot + (v_top - v_bot) (z - z_bot) / (z_top - z_bot)  e_z,

which carries kinetic energy even in a perfectly slow test (its share grows with the rate
squared, not with any dynamics). The grains' kinetic energy relative to that field,

    E_K' = 1/2 sum_i m_i |v_i - v_affine(z_i)|^2

(lumped nodal masses m_i, the explicit solver's, thesis Eq. 3-7 with the affine part taken
out), is the part that the loading's inertia and the grains' vibration and rearrangement carry.
Only the axial affine field is taken out; the lateral one of a barrelling sample (radial speed
~ eps_dot R / 2 for a dilatancy-free sample) is left in, its energy a fraction ~ (R / H)^2 / 4 of
the axial one. Fluctuating velocity as in granular kinetic theory and the micromechanics of
sheared packings (e.g. Radjai & Roux 2002, Phys. Rev. Lett. 89, 064302).

**Inertial number** (GDR MiDi 2004, Eur. Phys. J. E 14, 341; da Cruz et al. 2005, Phys. Rev. E
72, 021309):

    I = eps_dot d sqrt(rho / p'),

the ratio of the grains' inertial time d sqrt(rho / p') to the shear time 1 / eps_dot (strain
rate eps_dot in 1/s, grain diameter d in m, solid density rho in kg/m^3, mean effective stress
p' in Pa). Quasi-static flow: I below about 1e-3; dense inertial flow from about 1e-2.

Functions: :func:`fluctuating_kinetic_energy` (array in, float out: a compiled reduction over a
rank's owned nodes; sum the ranks' values for the global one) and :func:`inertial_number`.
SI units throughout.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from fem_grains.errors import InputError

__all__ = ["fluctuating_kinetic_energy", "inertial_number"]


@njit(cache=True, fastmath=True, nogil=True)
def _fluctuating_ke(mass, v, x, z_bot, z_top, v_bot, v_top):  # pragma: no cover - compiled
    inv_h = 1.0 / (z_top - z_bot)
    e = 0.0
    for i in range(x.shape[0] // 3):
        va = v_bot + (v_top - v_bot) * (x[3 * i + 2] - z_bot) * inv_h
        dz = v[3 * i + 2] - va
        e += mass[3 * i] * v[3 * i] ** 2 + mass[3 * i + 1] * v[3 * i + 1] ** 2 + mass[3 * i + 2] * dz * dz
    return 0.5 * e


def fluctuating_kinetic_energy(mass: npt.ArrayLike, velocity: npt.ArrayLike, position: npt.ArrayLike,
                               z_bottom: float, z_top: float, v_bottom: float, v_top: float) -> float:
    """Kinetic energy (J) of the nodes' velocity relative to the platens' axial affine field.

    Parameters
    ----------
    mass, velocity, position : array_like, shape (3 n,)
        Lumped mass (kg) per degree of freedom, velocity (m/s) and current position (m) of n
        nodes, interleaved x, y, z (the explicit solver's layout; pass a rank's owned part).
    z_bottom, z_top : float
        Axial positions (m) of the bottom and top platens, ``z_top > z_bottom``.
    v_bottom, v_top : float
        Their axial velocities (m/s, positive upward).

    Returns
    -------
    float
        ``1/2 sum m |v - v_affine(z)|^2`` with ``v_affine`` the linear interpolation of the
        platens' velocities in z (module docstring).
    """
    m = np.ascontiguousarray(mass, dtype=np.float64).ravel()
    v = np.ascontiguousarray(velocity, dtype=np.float64).ravel()
    x = np.ascontiguousarray(position, dtype=np.float64).ravel()
    if not (m.shape == v.shape == x.shape) or m.size % 3:
        raise InputError(f"mass, velocity and position need the same length 3 n, got {m.size}, {v.size}, {x.size}")
    if not (math.isfinite(z_bottom) and math.isfinite(z_top) and z_top > z_bottom):
        raise InputError(f"the platens need z_top > z_bottom, got {z_bottom} and {z_top}")
    if not (math.isfinite(v_bottom) and math.isfinite(v_top)):
        raise InputError(f"the platens' velocities must be finite, got {v_bottom} and {v_top}")
    return float(_fluctuating_ke(m, v, x, float(z_bottom), float(z_top), float(v_bottom), float(v_top)))


def inertial_number(strain_rate: float, diameter: float, density: float, pressure: float) -> float:
    """Inertial number ``I = |eps_dot| d sqrt(rho / p')`` (GDR MiDi 2004; da Cruz et al. 2005).

    Parameters
    ----------
    strain_rate : float
        Shear (here axial) strain rate (1/s); its magnitude is used.
    diameter : float
        Grain diameter (m), e.g. d50; > 0.
    density : float
        Solid density of the grains (kg/m^3); > 0.
    pressure : float
        Mean effective stress p' (Pa); NaN when not > 0 (no confinement, no inertial number).

    Returns
    -------
    float
        The dimensionless inertial number (quasi-static below about 1e-3).
    """
    if not (diameter > 0 and density > 0):
        raise InputError(f"the inertial number needs a grain diameter and density > 0, got {diameter} and {density}")
    if not math.isfinite(strain_rate):
        raise InputError(f"the strain rate must be finite, got {strain_rate}")
    if not pressure > 0:
        return math.nan
    return abs(strain_rate) * diameter * math.sqrt(density / pressure)
