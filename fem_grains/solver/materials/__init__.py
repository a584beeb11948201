"""Small-strain constitutive models of the grains, evaluated at the quadrature points.

One P1 tetrahedron has one quadrature point, so ``n`` below is the number of cells of a body.
Strain and stress are float64 arrays of shape (n, 6) in the order ``[xx, yy, zz, yz, xz, xy]``,
as **tensor** components (shear entries are ``eps_ij``, not the engineering ``gamma_ij``).

Models (thesis parameters in brackets):

- :class:`LinearElastic`: isotropic Hooke law (ch. 3.3.1: E = 100 GPa, nu = 0.15, so
  K = 47.6 GPa, G = 43.5 GPa; ch. 4 / App. B: E = 63 GPa, nu = 0.22 / 0.3, rho = 2500 kg/m^3);
- :class:`J2Plastic`: von Mises plasticity with isotropic hardening given as a piecewise-linear
  curve of yield stress against equivalent plastic strain, perfectly plastic beyond its last
  point, integrated by the radial return (ch. 3.3.1 grains: 10 MPa hardening to 110 MPa at
  0.05; ch. 3.3.3: yield 10, 20, 30, 40 MPa; ch. 4.3.3 and ch. 5: 100 MPa; App. B.3: 100 MPa
  with a 20 GPa hardening modulus). See :mod:`fem_grains.solver.materials.hardening` for the curves and
  :mod:`fem_grains.solver.materials.return_mapping` for the compiled kernels and the exactness argument.

The state of a J2 body (:class:`MaterialState`) holds, per quadrature point, the plastic strain
tensor, the equivalent plastic strain ``alpha`` and the plastic dissipation per unit volume
``w_plastic`` (J/m^3; its volume integral is the plastic-dissipation term of the energy balance,
Eqs. 3-6 and 3-7): 64 bytes per point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from fem_grains.errors import InputError
from fem_grains.solver.materials.hardening import HardeningCurve, as_hardening_curve
from fem_grains.solver.materials.return_mapping import (
    elastic_energy_kernel,
    elastic_stress_kernel,
    j2_stress_kernel,
)

__all__ = [
    "MaterialState",
    "LinearElastic",
    "J2Plastic",
    "Material",
    "von_mises",
    "material_from_mapping",
]

_STATE_FIELDS = ("eps_p", "alpha", "w_plastic")


@dataclass(eq=False)
class MaterialState:
    """Internal variables at the quadrature points of one body.

    Attributes
    ----------
    eps_p : ndarray, shape (n, 6)
        Plastic strain, tensor components ``[xx, yy, zz, yz, xz, xy]`` (deviatoric).
    alpha : ndarray, shape (n,)
        Equivalent plastic strain ``int sqrt(2/3 d eps_p : d eps_p)``.
    w_plastic : ndarray, shape (n,)
        Accumulated plastic dissipation per unit volume, J/m^3.

    A purely elastic body has an empty state (n = 0).
    """

    eps_p: np.ndarray
    alpha: np.ndarray
    w_plastic: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> "MaterialState":
        """A virgin state (no plastic strain) for ``n`` points."""
        n = int(n)
        if n < 0:
            raise InputError(f"number of quadrature points must be >= 0, got {n}")
        return cls(np.zeros((n, 6)), np.zeros(n), np.zeros(n))

    @property
    def n(self) -> int:
        """Number of quadrature points."""
        return int(self.alpha.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes held by the state arrays."""
        return int(self.eps_p.nbytes + self.alpha.nbytes + self.w_plastic.nbytes)

    def copy(self) -> "MaterialState":
        """Deep copy (e.g. to try a step and roll it back)."""
        return MaterialState(self.eps_p.copy(), self.alpha.copy(), self.w_plastic.copy())

    def to_dict(self) -> dict[str, np.ndarray]:
        """The state as ``{"eps_p": (n, 6), "alpha": (n,), "w_plastic": (n,)}`` (for HDF5)."""
        return {f: getattr(self, f) for f in _STATE_FIELDS}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], name: str = "") -> "MaterialState":
        """Rebuild a state written by :meth:`to_dict` (arrays are copied and checked).

        Parameters
        ----------
        data
            Mapping with ``eps_p``, ``alpha`` and ``w_plastic`` (numpy arrays or h5py datasets).
        name
            Name of the body, used in error messages.
        """
        where = f"material {name!r} checkpoint: " if name else "material checkpoint: "
        missing = [f for f in _STATE_FIELDS if f not in data]
        if missing:
            raise InputError(f"{where}missing {missing}")
        eps_p, alpha, w = (np.array(data[f], dtype=np.float64) for f in _STATE_FIELDS)
        n = alpha.shape[0] if alpha.ndim == 1 else -1
        if alpha.ndim != 1 or eps_p.shape != (n, 6) or w.shape != (n,):
            raise InputError(
                f"{where}inconsistent shapes eps_p {eps_p.shape}, alpha {alpha.shape}, "
                f"w_plastic {w.shape} (expected (n, 6), (n,), (n,))"
            )
        for f, arr in zip(_STATE_FIELDS, (eps_p, alpha, w)):
            if not np.all(np.isfinite(arr)):
                raise InputError(f"{where}{f} holds non-finite values")
        if np.any(alpha < 0.0) or np.any(w < 0.0):
            raise InputError(f"{where}negative equivalent plastic strain or dissipation")
        return cls(eps_p, alpha, w)


def von_mises(sigma: np.ndarray) -> np.ndarray:
    """Von Mises equivalent stress ``sqrt(3/2 s:s)`` of stress rows (n, 6), tensor shear."""
    s = np.asarray(sigma, dtype=np.float64)
    mean = s[:, :3].sum(axis=1, keepdims=True) / 3.0
    d = s[:, :3] - mean
    return np.sqrt(1.5 * ((d * d).sum(axis=1) + 2.0 * (s[:, 3:] ** 2).sum(axis=1)))


def _where(name: str) -> str:
    return f"material {name!r}: " if name else "material: "


def _positive(value: Any, what: str, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{_where(name)}{what} {value!r} is not a number") from None
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(f"{_where(name)}{what} must be positive and finite, got {value!r}")
    return v


class LinearElastic:
    """Isotropic linear elasticity ``sigma = lam tr(eps) I + 2 mu eps``.

    Parameters
    ----------
    E
        Young's modulus, Pa (> 0).
    nu
        Poisson's ratio, -1 < nu < 0.5 (0.5 is refused: the explicit solver has no
        incompressible formulation, and the dilatational wave speed would be infinite).
    rho
        Density, kg/m^3 (> 0).
    name
        Name of the body, used in error messages.
    """

    is_elastic: bool = True

    def __init__(self, E: float, nu: float, rho: float, name: str = "") -> None:
        self.name = str(name)
        self._E = _positive(E, "Young's modulus E", self.name)
        try:
            nu_f = float(nu)
        except (TypeError, ValueError):
            raise InputError(f"{_where(self.name)}Poisson's ratio {nu!r} is not a number") from None
        if not (-1.0 < nu_f < 0.5):  # also refuses NaN
            raise InputError(
                f"{_where(self.name)}Poisson's ratio must lie in (-1, 0.5), got {nu!r} "
                "(0.5, incompressible, has no explicit formulation here)"
            )
        self._nu = nu_f
        self._rho = _positive(rho, "density rho", self.name)

    # --- elastic constants -------------------------------------------------------------------
    @property
    def E(self) -> float:
        """Young's modulus, Pa."""
        return self._E

    @property
    def nu(self) -> float:
        """Poisson's ratio."""
        return self._nu

    @property
    def rho(self) -> float:
        """Density, kg/m^3."""
        return self._rho

    @property
    def lam(self) -> float:
        """First Lame constant ``E nu / ((1 + nu)(1 - 2 nu))``, Pa."""
        return self._E * self._nu / ((1.0 + self._nu) * (1.0 - 2.0 * self._nu))

    @property
    def mu(self) -> float:
        """Shear modulus ``G = E / (2 (1 + nu))``, Pa."""
        return self._E / (2.0 * (1.0 + self._nu))

    @property
    def bulk(self) -> float:
        """Bulk modulus ``K = E / (3 (1 - 2 nu))``, Pa."""
        return self._E / (3.0 * (1.0 - 2.0 * self._nu))

    @property
    def wave_speed(self) -> float:
        """Dilatational wave speed ``sqrt((lam + 2 mu) / rho)``, m/s (stable step, Eq. 3-5)."""
        return math.sqrt((self.lam + 2.0 * self.mu) / self._rho)

    # --- state and stress ---------------------------------------------------------------------
    def new_state(self, n: int) -> MaterialState:
        """An empty state (an elastic body has no internal variables); ``n`` is checked only."""
        if int(n) < 0:
            raise InputError(f"{_where(self.name)}number of quadrature points must be >= 0")
        return MaterialState.zeros(0)

    def _check_eps(self, eps: np.ndarray) -> np.ndarray:
        if not isinstance(eps, np.ndarray) or eps.dtype != np.float64 or eps.ndim != 2 \
                or eps.shape[1] != 6:
            shape = getattr(eps, "shape", None)
            raise InputError(
                f"{_where(self.name)}strain must be a float64 array of shape (n, 6), "
                f"got {type(eps).__name__} of shape {shape}"
            )
        return eps

    def _out(self, eps: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        if out is None:
            return np.empty_like(eps)
        if out.shape != eps.shape or out.dtype != np.float64:
            raise InputError(
                f"{_where(self.name)}out has shape {out.shape} and dtype {out.dtype}, "
                f"expected {eps.shape} float64"
            )
        return out

    def stress(
        self, eps: np.ndarray, state: MaterialState | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Cauchy stress (n, 6) in Pa for strain ``eps`` (n, 6); ``state`` is ignored.

        Parameters
        ----------
        eps
            Total small strain, tensor components, float64 (n, 6) (C-contiguous is fastest).
        state
            Ignored (elastic bodies have no internal variables).
        out
            Optional (n, 6) float64 array to write the stress into.
        """
        eps = self._check_eps(eps)
        out = self._out(eps, out)
        elastic_stress_kernel(eps, self.lam, self.mu, out)
        return out

    def strain_energy_density(
        self, eps: np.ndarray, state: MaterialState | None = None
    ) -> np.ndarray:
        """Recoverable strain energy per unit volume ``1/2 eps : C : eps`` (n,), J/m^3."""
        eps = self._check_eps(eps)
        w = np.empty(eps.shape[0])
        elastic_energy_kernel(eps, np.zeros((0, 6)), self.lam, self.mu, w)
        return w

    def to_dict(self) -> dict[str, Any]:
        """Parameters as plain values (for a resolved scene file)."""
        return {"model": "elastic", "E": self._E, "nu": self._nu, "rho": self._rho}

    def __repr__(self) -> str:
        return (
            f"LinearElastic(E={self._E!r}, nu={self._nu!r}, rho={self._rho!r}, "
            f"name={self.name!r})"
        )


class J2Plastic(LinearElastic):
    """Small-strain von Mises plasticity with isotropic, piecewise-linear hardening.

    Parameters
    ----------
    E, nu, rho
        Elastic constants and density, as in :class:`LinearElastic`.
    hardening
        Yield stress (Pa) against equivalent plastic strain: a pair ``(eps_p, sigma_y)`` with
        ``eps_p[0] = 0``, strictly increasing plastic strains and non-decreasing yield stresses,
        perfectly plastic beyond the last point (or a
        :class:`~fem_grains.solver.materials.hardening.HardeningCurve`, or a mapping with those keys).
        Helpers: :func:`~fem_grains.solver.materials.hardening.bilinear_hardening`,
        :func:`~fem_grains.solver.materials.hardening.linear_hardening`,
        :func:`~fem_grains.solver.materials.hardening.elastic_perfectly_plastic`.
    name
        Name of the body, used in error messages.

    Notes
    -----
    :meth:`stress` performs the radial return of
    :func:`fem_grains.solver.materials.return_mapping.j2_point`: exact on each linear segment of the
    hardening curve (also across kinks within one increment) and exact for any increment of a
    proportional path under linear hardening.
    """

    is_elastic: bool = False

    def __init__(self, E: float, nu: float, rho: float, hardening: Any, name: str = "") -> None:
        super().__init__(E, nu, rho, name=name)
        self.hardening: HardeningCurve = as_hardening_curve(hardening, name=self.name)
        #: Number of points that yielded in the last :meth:`stress` call (a diagnostic).
        self.last_n_plastic = 0
        h = self.hardening
        # The compiled return map takes the curve as tuples of floats (no refcounted arrays).
        self._curve = (
            tuple(float(v) for v in h.eps_p), tuple(float(v) for v in h.sigma_y),
            tuple(float(v) for v in h.slopes),
        )
        limit = 3.0 * self.mu  # q = 3 G eps_eq: yielding at 3 G needs a von Mises strain of 1
        if h.sigma_y[0] >= limit:
            raise InputError(
                f"{_where(self.name)}initial yield stress {float(h.sigma_y[0])!r} Pa reaches "
                f"3 G = {limit!r} Pa: the material would first yield at a strain of order 1, "
                "outside small strain (check the units: yield stresses are in Pa)"
            )

    @property
    def initial_yield(self) -> float:
        """Yield stress at zero plastic strain, Pa."""
        return self.hardening.initial_yield

    @property
    def kernel_args(self) -> tuple:
        """``(lam, mu, curve_a, curve_y, curve_h)`` for a solver's own ``@njit`` loop calling
        :func:`fem_grains.solver.materials.return_mapping.j2_point` (the curve as tuples of floats)."""
        return (self.lam, self.mu) + self._curve

    def new_state(self, n: int) -> MaterialState:
        """A virgin state (no plastic strain) for ``n`` quadrature points."""
        if int(n) < 0:
            raise InputError(f"{_where(self.name)}number of quadrature points must be >= 0")
        return MaterialState.zeros(n)

    def _check_state(self, state: MaterialState, n: int) -> None:
        if not isinstance(state, MaterialState) or state.n != n or state.eps_p.shape != (n, 6) \
                or state.w_plastic.shape != (n,):
            got = state.n if isinstance(state, MaterialState) else type(state).__name__
            raise InputError(f"{_where(self.name)}state is for {got} points, strain for {n}")

    def stress(
        self, eps: np.ndarray, state: MaterialState, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Stress after the radial return from the trial state ``eps - eps_p``; updates ``state``.

        Parameters
        ----------
        eps
            Total small strain at the end of the increment, tensor components, float64 (n, 6).
        state
            The state at the start of the increment; ``eps_p``, ``alpha`` and ``w_plastic`` are
            updated in place (``w_plastic`` by ``int sigma_y d alpha`` over the increment,
            exact for the piecewise-linear curve).
        out
            Optional (n, 6) float64 array to write the stress into.

        Returns
        -------
        ndarray
            Cauchy stress (n, 6), Pa.
        """
        eps = self._check_eps(eps)
        self._check_state(state, eps.shape[0])
        out = self._out(eps, out)
        self.last_n_plastic = j2_stress_kernel(
            eps, state.eps_p, state.alpha, state.w_plastic, self.lam, self.mu, *self._curve, out
        )
        return out

    def strain_energy_density(self, eps: np.ndarray, state: MaterialState) -> np.ndarray:
        """Recoverable strain energy ``1/2 (eps - eps_p) : C : (eps - eps_p)`` (n,), J/m^3."""
        eps = self._check_eps(eps)
        self._check_state(state, eps.shape[0])
        w = np.empty(eps.shape[0])
        elastic_energy_kernel(eps, state.eps_p, self.lam, self.mu, w)
        return w

    def yield_stress(self, state: MaterialState) -> np.ndarray:
        """Current yield stress ``sigma_y(alpha)`` of every point (n,), Pa."""
        return self.hardening.yield_stress(state.alpha)

    def to_dict(self) -> dict[str, Any]:
        """Parameters as plain values (for a resolved scene file)."""
        d = super().to_dict()
        d.update(model="j2", hardening=self.hardening.to_dict())
        return d

    def __repr__(self) -> str:
        return (
            f"J2Plastic(E={self._E!r}, nu={self._nu!r}, rho={self._rho!r}, "
            f"hardening=({self.hardening.eps_p.tolist()}, {self.hardening.sigma_y.tolist()}), "
            f"name={self.name!r})"
        )


Material = LinearElastic  # every material is-a LinearElastic (J2Plastic derives from it)


def material_from_mapping(spec: Mapping[str, Any], name: str = "") -> LinearElastic:
    """Build a material from a scene-file table.

    Parameters
    ----------
    spec
        Keys: ``E`` and ``nu`` and ``rho`` (numbers in SI, or strings such as ``"63 GPa"`` for
        ``E``), and optionally ``model`` (``"elastic"``, default, or ``"j2"``). For ``"j2"`` give
        exactly one of

        - ``hardening = {eps_p = [...], sigma_y = [...]}`` (Pa; a ``*PLASTIC``-style table),
        - ``yield_stress`` with ``tangent_modulus`` (elastic-plastic tangent E_t of the uniaxial
          curve, see :func:`~fem_grains.solver.materials.hardening.bilinear_hardening`) or with
          ``plastic_modulus`` (H = d sigma_y / d eps_p) or with neither (perfectly plastic);
          ``eps_p_max`` (default 1) ends the linear hardening.
    name
        Name of the body, used in error messages.
    """
    from fem_grains.solver.materials import hardening as hd
    from fem_grains.units import to_si

    where = _where(name)
    spec = dict(spec)
    model = str(spec.pop("model", "elastic")).lower()
    known = {"E", "nu", "rho"}
    if model == "j2":
        known |= {"hardening", "yield_stress", "tangent_modulus", "plastic_modulus", "eps_p_max"}
    elif model != "elastic":
        raise InputError(f"{where}unknown material model {model!r}; use 'elastic' or 'j2'")
    unknown = set(spec) - known
    if unknown:
        raise InputError(f"{where}unknown keys {sorted(unknown)} for model {model!r}")
    for key in ("E", "nu", "rho"):
        if key not in spec:
            raise InputError(f"{where}missing {key}")
    E = to_si(spec["E"], "pressure", name=f"{name} E")
    if model == "elastic":
        return LinearElastic(E, spec["nu"], spec["rho"], name=name)
    if "hardening" in spec:
        if {"yield_stress", "tangent_modulus", "plastic_modulus"} & set(spec):
            raise InputError(f"{where}give either a hardening table or yield_stress, not both")
        curve = spec["hardening"]
    else:
        if "yield_stress" not in spec:
            raise InputError(f"{where}model 'j2' needs yield_stress or a hardening table")
        if "tangent_modulus" in spec and "plastic_modulus" in spec:
            raise InputError(f"{where}give tangent_modulus or plastic_modulus, not both")
        sy = to_si(spec["yield_stress"], "pressure", name=f"{name} yield_stress")
        eps_max = spec.get("eps_p_max", 1.0)
        if "tangent_modulus" in spec:
            Et = to_si(spec["tangent_modulus"], "pressure", name=f"{name} tangent_modulus")
            curve = hd.bilinear_hardening(sy, E, Et, eps_p_max=eps_max, name=name)
        elif "plastic_modulus" in spec:
            H = to_si(spec["plastic_modulus"], "pressure", name=f"{name} plastic_modulus")
            curve = hd.linear_hardening(sy, H, eps_p_max=eps_max, name=name)
        else:
            curve = hd.elastic_perfectly_plastic(sy, name=name)
    return J2Plastic(E, spec["nu"], spec["rho"], curve, name=name)
