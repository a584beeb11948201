"""Isotropic hardening curves for J2 plasticity: yield stress against equivalent plastic strain.

A curve is piecewise linear through the points ``(eps_p[k], sigma_y[k])``, starting at
``eps_p[0] = 0``, and perfectly plastic (flat) beyond its last point. This is the form of an
Abaqus ``*PLASTIC`` table, which the thesis used:

- thesis grains (ch. 3.3.1): yield 10 MPa, hardening to 110 MPa at 0.05 plastic strain, then
  perfectly plastic, i.e. ``HardeningCurve([0, 0.05], [10e6, 110e6])`` (the thesis's
  "hardening modulus E_t = 2 GPa" is the slope 100 MPa / 0.05 of this table, a plastic modulus);
- App. B.3 (Table B-2): yield 100 MPa, "hardening modulus" 20 GPa, see :func:`bilinear_hardening`
  (elastic-plastic tangent) and :func:`linear_hardening` (plastic modulus);
- ch. 4.3.3 and ch. 5: elastic-perfectly plastic, :func:`elastic_perfectly_plastic`.

All values are SI (Pa, dimensionless strain). Softening (yield stress falling with plastic
strain) is refused: it belongs to a damage model, where the mesh dependence it brings is handled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fem_grains.errors import InputError, check_positive
from fem_grains.solver.materials.base import material_label

__all__ = [
    "HardeningCurve",
    "as_hardening_curve",
    "bilinear_hardening",
    "linear_hardening",
    "elastic_perfectly_plastic",
]


def _where(name: str) -> str:
    return f"{material_label(name)}: "


def _check_hardening_modulus(value: Any, what: str, name: str) -> float:
    """A hardening slope (Pa) read as a finite number >= 0; a negative one is softening."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{_where(name)}{what} {value!r} is not a number") from None
    if not math.isfinite(value) or value < 0.0:
        raise InputError(
            f"{_where(name)}{what} must be finite and >= 0, got {value!r} Pa "
            "(softening belongs to a damage model)"
        )
    return value


@dataclass(frozen=True, eq=False)
class HardeningCurve:
    """Piecewise-linear yield stress ``sigma_y(alpha)`` of the equivalent plastic strain ``alpha``.

    Parameters
    ----------
    eps_p
        Equivalent plastic strains of the curve's points, shape (m,), ``eps_p[0] == 0``, strictly
        increasing.
    sigma_y
        Yield stresses at those points in Pa, shape (m,), ``sigma_y[0] > 0``, non-decreasing
        (flat, perfectly plastic segments are allowed). Beyond ``eps_p[-1]`` the yield stress
        stays at ``sigma_y[-1]``.
    name
        Name of the body the curve belongs to, used in error messages.

    Attributes
    ----------
    slopes : ndarray, shape (m,)
        Plastic modulus ``H_k = d sigma_y / d alpha`` of segment k (from point k to k+1); the
        last entry, for the unbounded segment beyond the last point, is 0.
    work : ndarray, shape (m,)
        ``int_0^{eps_p[k]} sigma_y d alpha`` in J/m^3: the plastic work per unit volume at the
        curve's points (the plastic dissipation of a material point that reached them).
    """

    eps_p: np.ndarray
    sigma_y: np.ndarray
    name: str = ""
    slopes: np.ndarray = field(init=False, repr=False)
    work: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = _where(self.name)
        a = _as_1d(self.eps_p, where + "hardening plastic strains")
        y = _as_1d(self.sigma_y, where + "hardening yield stresses")
        if a.size != y.size:
            raise InputError(
                f"{where}hardening curve has {a.size} plastic strains but {y.size} yield stresses"
            )
        if a[0] != 0.0:
            raise InputError(
                f"{where}hardening curve must start at plastic strain 0, got {float(a[0])!r}"
            )
        bad = np.flatnonzero(np.diff(a) <= 0.0)
        if bad.size:
            k = int(bad[0])
            raise InputError(
                f"{where}hardening plastic strains must be strictly increasing: "
                f"eps_p[{k}] = {float(a[k])!r} then eps_p[{k + 1}] = {float(a[k + 1])!r}"
            )
        if np.any(y < 0.0):
            k = int(np.flatnonzero(y < 0.0)[0])
            raise InputError(f"{where}negative yield stress sigma_y[{k}] = {float(y[k])!r} Pa")
        if y[0] <= 0.0:
            raise InputError(
                f"{where}initial yield stress must be positive, got {float(y[0])!r} Pa "
                "(a zero yield stress is a fluid, not a solid)"
            )
        bad = np.flatnonzero(np.diff(y) < 0.0)
        if bad.size:
            k = int(bad[0])
            raise InputError(
                f"{where}yield stress falls with plastic strain: sigma_y[{k}] = {float(y[k])!r} Pa "
                f"at eps_p = {float(a[k])!r}, then {float(y[k + 1])!r} Pa at eps_p = "
                f"{float(a[k + 1])!r}; softening belongs to a damage model (flat, perfectly "
                "plastic segments are fine)"
            )
        slopes = np.zeros_like(a)
        slopes[:-1] = np.diff(y) / np.diff(a)
        work = np.zeros_like(a)
        work[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(a))
        for attr, value in (("eps_p", a), ("sigma_y", y), ("slopes", slopes), ("work", work)):
            value.setflags(write=False)
            object.__setattr__(self, attr, value)

    @property
    def initial_yield(self) -> float:
        """Yield stress at zero plastic strain, Pa."""
        return float(self.sigma_y[0])

    @property
    def is_perfectly_plastic(self) -> bool:
        """True when the yield stress never changes (a single point, or only flat segments)."""
        return bool(np.all(self.sigma_y == self.sigma_y[0]))

    def yield_stress(self, alpha: np.ndarray | float) -> np.ndarray:
        """Yield stress at equivalent plastic strain ``alpha`` (Pa); flat beyond the last point.

        Parameters
        ----------
        alpha
            Equivalent plastic strain(s), >= 0.

        Returns
        -------
        ndarray
            ``sigma_y(alpha)``, same shape as ``alpha``.
        """
        alpha = np.asarray(alpha, dtype=np.float64)
        k = np.clip(np.searchsorted(self.eps_p, alpha, side="right") - 1, 0, self.eps_p.size - 1)
        return self.sigma_y[k] + self.slopes[k] * (alpha - self.eps_p[k])

    def plastic_work(self, alpha: np.ndarray | float) -> np.ndarray:
        """``int_0^alpha sigma_y(a) da`` in J/m^3: the plastic dissipation at ``alpha``.

        For isotropic J2 plasticity the dissipation rate is ``sigma : d eps_p = sigma_y d alpha``
        on every path, so this is the closed-form dissipation of a point whose equivalent
        plastic strain is ``alpha``.
        """
        alpha = np.asarray(alpha, dtype=np.float64)
        k = np.clip(np.searchsorted(self.eps_p, alpha, side="right") - 1, 0, self.eps_p.size - 1)
        da = alpha - self.eps_p[k]
        return self.work[k] + da * (self.sigma_y[k] + 0.5 * self.slopes[k] * da)

    def to_dict(self) -> dict[str, Any]:
        """The curve as plain lists (for a resolved scene file or a JSON record)."""
        return {"eps_p": self.eps_p.tolist(), "sigma_y": self.sigma_y.tolist()}


def _as_1d(values: Any, what: str) -> np.ndarray:
    try:
        arr = np.array(values, dtype=np.float64, ndmin=1)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {values!r} is not a list of numbers") from None
    if arr.ndim != 1:
        raise InputError(f"{what}: expected a 1-D list, got shape {arr.shape}")
    if arr.size == 0:
        raise InputError(f"{what}: empty")
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputError(f"{what}: entry {k} is not finite ({float(arr[k])!r})")
    return arr


def as_hardening_curve(hardening: Any, name: str = "") -> HardeningCurve:
    """Validate ``hardening`` and return it as a :class:`HardeningCurve`.

    Parameters
    ----------
    hardening
        A :class:`HardeningCurve`; a pair ``(eps_p, sigma_y)`` of equal-length sequences; or a
        mapping with keys ``"eps_p"`` and ``"sigma_y"``.
    name
        Name of the body, used in error messages.
    """
    where = _where(name)
    if isinstance(hardening, HardeningCurve):
        if hardening.name == name:
            return hardening
        return HardeningCurve(hardening.eps_p, hardening.sigma_y, name=name)
    if isinstance(hardening, dict):
        missing = {"eps_p", "sigma_y"} - set(hardening)
        if missing:
            raise InputError(f"{where}hardening table lacks {sorted(missing)}")
        return HardeningCurve(hardening["eps_p"], hardening["sigma_y"], name=name)
    try:
        eps_p, sigma_y = hardening
    except (TypeError, ValueError):
        raise InputError(
            f"{where}hardening must be a pair (eps_p, sigma_y) of arrays, got {hardening!r}"
        ) from None
    return HardeningCurve(eps_p, sigma_y, name=name)


def linear_hardening(
    sigma_y0: float, H: float, eps_p_max: float = 1.0, name: str = ""
) -> tuple[np.ndarray, np.ndarray]:
    """Linear isotropic hardening from the plastic modulus ``H = d sigma_y / d eps_p``.

    Parameters
    ----------
    sigma_y0
        Initial yield stress, Pa.
    H
        Plastic (hardening) modulus, Pa, >= 0: the slope of yield stress against *plastic* strain.
    eps_p_max
        Plastic strain beyond which the material is perfectly plastic (default 1, i.e. linear
        hardening over any small-strain range).
    name
        Name of the body, used in error messages.

    Returns
    -------
    (eps_p, sigma_y)
        The two-point curve ``([0, eps_p_max], [sigma_y0, sigma_y0 + H eps_p_max])``.
    """
    sigma_y0 = check_positive(sigma_y0, "initial yield stress", material_label(name))
    eps_p_max = check_positive(eps_p_max, "eps_p_max", material_label(name))
    H = _check_hardening_modulus(H, "plastic modulus", name)
    return np.array([0.0, eps_p_max]), np.array([sigma_y0, sigma_y0 + H * eps_p_max])


def bilinear_hardening(
    sigma_y0: float, E: float, E_t: float, eps_p_max: float = 1.0, name: str = ""
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear uniaxial stress-strain curve (slope E, then tangent E_t) as a hardening curve.

    ``E_t`` here is the **elastic-plastic tangent modulus**: the slope of the uniaxial
    stress-total strain curve after yield. The plastic modulus (slope of yield stress against
    plastic strain) is then ``H = E E_t / (E - E_t)``. If your source gives the slope against
    plastic strain instead (an Abaqus ``*PLASTIC`` table), use :func:`linear_hardening`.

    Parameters
    ----------
    sigma_y0
        Initial yield stress, Pa.
    E
        Young's modulus, Pa.
    E_t
        Elastic-plastic tangent modulus, Pa, ``0 <= E_t < E`` (``E_t = 0`` is perfectly
        plastic; ``E_t >= E`` would need a negative or infinite plastic modulus).
    eps_p_max
        Plastic strain beyond which the material is perfectly plastic (default 1).
    name
        Name of the body, used in error messages.

    Returns
    -------
    (eps_p, sigma_y)
        ``([0, eps_p_max], [sigma_y0, sigma_y0 + H eps_p_max])`` with ``H = E E_t / (E - E_t)``.

    Examples
    --------
    App. B.3 (Table B-2), read as a tangent: yield 100 MPa, E_t = 20 GPa, E = 63 GPa gives
    H = 29.3 GPa.

    >>> eps_p, sigma_y = bilinear_hardening(100e6, 63e9, 20e9)
    >>> round(float(sigma_y[1] - sigma_y[0]) / 1e9, 2)
    29.3
    """
    E = check_positive(E, "Young's modulus", material_label(name))
    E_t = _check_hardening_modulus(E_t, "tangent modulus E_t", name)
    if E_t >= E:
        raise InputError(
            f"{_where(name)}tangent modulus E_t = {E_t!r} Pa must be below Young's modulus "
            f"E = {E!r} Pa (plastic modulus E E_t/(E - E_t) would be negative or infinite)"
        )
    return linear_hardening(sigma_y0, E * E_t / (E - E_t), eps_p_max=eps_p_max, name=name)


def elastic_perfectly_plastic(sigma_y: float, name: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Perfectly plastic curve: a constant yield stress ``sigma_y`` (Pa).

    Returns
    -------
    (eps_p, sigma_y)
        The one-point curve ``([0], [sigma_y])``.
    """
    return np.array([0.0]), np.array([check_positive(sigma_y, "yield stress", material_label(name))])
