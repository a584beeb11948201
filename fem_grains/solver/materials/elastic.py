"""Isotropic linear elasticity ``sigma = lam tr(eps) I + 2 mu eps`` (thesis ch. 3.3.1, ch. 4, App. B).

Thesis parameters: ch. 3.3.1 grains E = 100 GPa, nu = 0.15 (K = 47.6 GPa, G = 43.5 GPa);
ch. 4 / App. B E = 63 GPa, nu = 0.22 / 0.3, rho = 2500 kg/m^3. SI units.

The internal-force kernel :func:`internal_force_elastic` evaluates all the linear-elastic cells
of a model in one pass, each cell's Lame constants read from per-cell tables, so that several
elastic bodies of different constants cost one call (:meth:`LinearElastic.batch_key`). An
elastic material has no internal variables.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from fem_grains.errors import InputError, check_positive
from fem_grains.solver.kernels import subtract_divergence, volume_strain
from fem_grains.solver.materials.base import (
    CellGroup,
    Material,
    MaterialState,
    check_spec_keys,
    material_label,
    register_material,
)
from fem_grains.solver.materials.return_mapping import elastic_energy_kernel, elastic_stress_kernel
from fem_grains.units import to_si

__all__ = ["LinearElastic", "initial_stiffness_action", "internal_force_elastic"]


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
        e00, e11, e22, g01, g02, g12 = volume_strain(cells, gv, c, u)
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
        subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f)
    return energy


def initial_stiffness_action(materials, mat: npt.NDArray, cells: npt.NDArray, gv: npt.NDArray,
                             inv_vol: npt.NDArray) -> Callable[[npt.NDArray, npt.NDArray], None]:
    """``action(x, y)``: ``y -= K_0 x``, the stiffness of the initial elastic moduli.

    ``K_0`` is assembled matrix-free by :func:`internal_force_elastic` with every material's
    initial Lame constants (the protocol's ``lam`` and ``mu``; ``mat[c]`` indexes
    ``materials``), whatever its model: the operator whose largest eigenvalue bounds the stable
    step (Eq. 3-5).
    """
    lam = np.array([m.lam for m in materials])
    mu = np.array([m.mu for m in materials])

    def action(x: npt.NDArray, y: npt.NDArray) -> None:
        internal_force_elastic(cells, gv, inv_vol, mat, lam, mu, x, y)

    return action


class LinearElastic(Material):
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
    thermal_expansion
        Linear thermal expansion coefficient alpha, 1/K (finite; default 0): the isotropic eigenstrain
        alpha dT I of :class:`~fem_grains.solver.materials.thermal.ThermalStrain`, which for
        this model is exactly the pressure shift -3 K alpha dT (``thermal_pressure_shift``).
    """

    model_name = "elastic"
    thermal_pressure_shift = True

    def __init__(self, E: float, nu: float, rho: float, name: str = "", thermal_expansion: float = 0.0) -> None:
        self.name = str(name)
        where = material_label(self.name)
        try:
            self.thermal_expansion = float(thermal_expansion)
        except (TypeError, ValueError):
            raise InputError(f"{where}: thermal_expansion {thermal_expansion!r} is not a number") from None
        if not (math.isfinite(self.thermal_expansion) and abs(self.thermal_expansion) < 1e-2):
            raise InputError(f"{where}: thermal_expansion (alpha, 1/K) must be finite and below 1e-2 in size "
                             f"(solids: 1e-6 to 1e-4), got {thermal_expansion!r}")
        self._E = check_positive(E, "Young's modulus E", where)
        try:
            nu_f = float(nu)
        except (TypeError, ValueError):
            raise InputError(f"{where}: Poisson's ratio {nu!r} is not a number") from None
        if not (-1.0 < nu_f < 0.5):  # also refuses NaN
            raise InputError(
                f"{where}: Poisson's ratio must lie in (-1, 0.5), got {nu!r} "
                "(0.5, incompressible, has no explicit formulation here)"
            )
        self._nu = nu_f
        self._rho = check_positive(rho, "density rho", where)

    @classmethod
    def from_mapping(cls, spec: dict[str, Any], name: str = "") -> "LinearElastic":
        """From a scene table ``{E, nu, rho}`` and optionally ``thermal_expansion`` (alpha, 1/K);
        ``E`` may be a string with a unit, "63 GPa"."""
        check_spec_keys(spec, cls.model_name, name, required=("E", "nu", "rho"), optional=("thermal_expansion",))
        return cls(to_si(spec["E"], "pressure", name=f"{name} E"), spec["nu"], spec["rho"], name=name,
                   thermal_expansion=spec.get("thermal_expansion", 0.0))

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

    # --- solver hooks ------------------------------------------------------------------------
    def batch_key(self) -> Hashable:
        """Every material running this class's kernel unchanged shares one call (per-cell tables)."""
        cls = type(self)
        if cls.internal_force is LinearElastic.internal_force and cls.cell_stress is LinearElastic.cell_stress:
            return LinearElastic
        return super().batch_key()

    def kernel_params(self, members: tuple) -> tuple:
        """Per-member Lame tables ``(lam_tab, mu_tab)`` of a group (indexed by ``CellGroup.member``)."""
        return (np.array([m.lam for m in members]), np.array([m.mu for m in members]))

    def internal_force(self, group: CellGroup, u: npt.NDArray, f: npt.NDArray) -> tuple[float, float]:
        """:func:`internal_force_elastic` over the group: (strain energy, 0.0), J."""
        lam_tab, mu_tab = group.params
        return internal_force_elastic(group.cells, group.gv, group.inv_vol, group.member, lam_tab, mu_tab, u, f), 0.0

    def cell_stress(self, group: CellGroup, u: npt.NDArray) -> npt.NDArray:
        """Hooke's law on the strain of every cell of the group (its own member's constants)."""
        eps = group.strain(u)
        lam_tab, mu_tab = group.params
        lam_c, mu_c = lam_tab[group.member], mu_tab[group.member]
        tr = eps[:, :3].sum(axis=1)
        sigma = 2.0 * mu_c[:, None] * eps
        sigma[:, :3] += (lam_c * tr)[:, None]
        return sigma

    # --- point-level law ---------------------------------------------------------------------
    def _check_eps(self, eps: np.ndarray) -> np.ndarray:
        if not isinstance(eps, np.ndarray) or eps.dtype != np.float64 or eps.ndim != 2 \
                or eps.shape[1] != 6:
            shape = getattr(eps, "shape", None)
            raise InputError(
                f"{material_label(self.name)}: strain must be a float64 array of shape (n, 6), "
                f"got {type(eps).__name__} of shape {shape}"
            )
        return eps

    def _out(self, eps: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        if out is None:
            return np.empty_like(eps)
        if out.shape != eps.shape or out.dtype != np.float64:
            raise InputError(
                f"{material_label(self.name)}: out has shape {out.shape} and dtype {out.dtype}, "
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
        d = {"model": self.model_name, "E": self._E, "nu": self._nu, "rho": self._rho}
        if self.thermal_expansion != 0.0:
            d["thermal_expansion"] = self.thermal_expansion
        return d

    def __repr__(self) -> str:
        return (
            f"LinearElastic(E={self._E!r}, nu={self._nu!r}, rho={self._rho!r}, "
            f"name={self.name!r})"
        )


register_material(LinearElastic.model_name, LinearElastic.from_mapping)
