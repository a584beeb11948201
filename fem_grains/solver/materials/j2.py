"""Small-strain von Mises (J2) plasticity with isotropic, piecewise-linear hardening.

The yield stress is a piecewise-linear curve of the equivalent plastic strain, perfectly plastic
beyond its last point (:mod:`fem_grains.solver.materials.hardening`), integrated by the radial
return of :func:`fem_grains.solver.materials.return_mapping.j2_point` (exact on each linear
segment). Thesis parameters: ch. 3.3.1 grains 10 MPa hardening to 110 MPa at 0.05; ch. 3.3.3
yield 10, 20, 30, 40 MPa; ch. 4.3.3 and ch. 5 100 MPa; App. B.3 100 MPa with a 20 GPa hardening
modulus.

State per quadrature point (:attr:`J2Plastic.state_fields`): the plastic strain tensor
``eps_p`` (6), the equivalent plastic strain ``alpha`` and the plastic dissipation per unit
volume ``w_plastic`` (J/m^3; its volume integral is the plastic-dissipation term of the energy
balance, Eqs. 3-6 and 3-7): 64 bytes per point. SI units.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from fem_grains.errors import InputError
from fem_grains.solver.kernels import subtract_divergence, volume_strain
from fem_grains.solver.materials import hardening as hd
from fem_grains.solver.materials.base import (
    CellGroup,
    Material,
    MaterialState,
    StateField,
    check_spec_keys,
    material_label,
    register_material,
)
from fem_grains.solver.materials.elastic import LinearElastic
from fem_grains.solver.materials.hardening import HardeningCurve, as_hardening_curve
from fem_grains.solver.materials.return_mapping import elastic_energy_kernel, j2_point, j2_stress_kernel
from fem_grains.units import to_si

__all__ = ["J2Plastic", "internal_force_j2"]


# Floating-point licence of the solver kernel: fused multiply-adds ("contract"), reciprocal
# multiplication ("arcp") and no signed zeros ("nsz"), as the elastic kernel's fastmath has; not
# "nnan"/"ninf" (the yield check must see a non-finite trial state as such) nor "reassoc" (the
# energy sums keep their order). Each licence changes a result by round-off only; the measured
# gain is ~1.5x on the oedometer mesh (benchmarks/materials.py, issue 19), the strain gather and
# force scatter, inlined here, having been compiled without FMA. tests/solver/materials/
# test_j2_kernel.py checks the kernel against the full return map to round-off.
_KERNEL_FASTMATH = {"contract", "arcp", "nsz"}


@njit(cache=True, fastmath=_KERNEL_FASTMATH, nogil=True)
def internal_force_j2(cells, gv, inv_vol, vol, eps_p, alpha, w_plastic, lam, mu, curve_a, curve_y, curve_h, u, f):  # pragma: no cover
    """Subtract the internal force of J2-plastic cells from ``f``, updating their state.

    Per cell: small strain from u, the elastic predictor (trial strain eps - eps_p checked
    against the current yield stress: most cells of a step stay elastic and leave their state
    untouched) and, where it yields, the radial return
    (:func:`~fem_grains.solver.materials.return_mapping.j2_point`, exact on each linear segment of
    the hardening curve), state update, nodal forces sigma . V dN_a. Returns (recoverable strain energy sum V 1/2 eps_e:C:eps_e,
    plastic dissipation sum V w_plastic) in J.
    """
    e_rec = 0.0
    w_pl = 0.0
    for c in range(cells.shape[0]):
        e00, e11, e22, g01, g02, g12 = volume_strain(cells, gv, c, u)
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
        subtract_divergence(cells, gv, c, s00, s11, s22, s12, s02, s01, f)
    return e_rec, w_pl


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

    model_name = "j2"
    # the plastic strain is deviatoric and the yield pressure-independent: an isotropic
    # eigenstrain leaves the return map alone and shifts the pressure by -3 K alpha dT exactly
    thermal_pressure_shift = True
    state_fields = (
        StateField("eps_p", (6,)),                 # plastic strain, tensor components (deviatoric)
        StateField("alpha", (), minimum=0.0),      # equivalent plastic strain int sqrt(2/3 deps_p:deps_p)
        StateField("w_plastic", (), minimum=0.0),  # plastic dissipation per unit volume, J/m^3
    )
    state_names = tuple(f.name for f in state_fields)

    def __init__(self, E: float, nu: float, rho: float, hardening: Any, name: str = "",
                 thermal_expansion: float = 0.0) -> None:
        super().__init__(E, nu, rho, name=name, thermal_expansion=thermal_expansion)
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
                f"{material_label(self.name)}: initial yield stress {float(h.sigma_y[0])!r} Pa reaches "
                f"3 G = {limit!r} Pa: the material would first yield at a strain of order 1, "
                "outside small strain (check the units: yield stresses are in Pa)"
            )

    @classmethod
    def from_mapping(cls, spec: dict[str, Any], name: str = "") -> "J2Plastic":
        """From a scene table: ``E``, ``nu``, ``rho`` and exactly one of

        - ``hardening = {eps_p = [...], sigma_y = [...]}`` (Pa; a ``*PLASTIC``-style table),
        - ``yield_stress`` with ``tangent_modulus`` (elastic-plastic tangent E_t of the uniaxial
          curve, see :func:`~fem_grains.solver.materials.hardening.bilinear_hardening`) or with
          ``plastic_modulus`` (H = d sigma_y / d eps_p) or with neither (perfectly plastic);
          ``eps_p_max`` (default 1) ends the linear hardening.

        Pressures may be strings with units ("100 MPa").
        """
        where = material_label(name)
        check_spec_keys(spec, cls.model_name, name, required=("E", "nu", "rho"),
                        optional=("hardening", "yield_stress", "tangent_modulus", "plastic_modulus", "eps_p_max",
                                  "thermal_expansion"))
        E = to_si(spec["E"], "pressure", name=f"{name} E")
        if "hardening" in spec:
            if {"yield_stress", "tangent_modulus", "plastic_modulus"} & set(spec):
                raise InputError(f"{where}: give either a hardening table or yield_stress, not both")
            curve = spec["hardening"]
        else:
            if "yield_stress" not in spec:
                raise InputError(f"{where}: model 'j2' needs yield_stress or a hardening table")
            if "tangent_modulus" in spec and "plastic_modulus" in spec:
                raise InputError(f"{where}: give tangent_modulus or plastic_modulus, not both")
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
        return cls(E, spec["nu"], spec["rho"], curve, name=name,
                   thermal_expansion=spec.get("thermal_expansion", 0.0))

    @property
    def initial_yield(self) -> float:
        """Yield stress at zero plastic strain, Pa."""
        return self.hardening.initial_yield

    @property
    def kernel_args(self) -> tuple:
        """``(lam, mu, curve_a, curve_y, curve_h)`` for a solver's own ``@njit`` loop calling
        :func:`fem_grains.solver.materials.return_mapping.j2_point` (the curve as tuples of floats)."""
        return (self.lam, self.mu) + self._curve

    # --- solver hooks ------------------------------------------------------------------------
    def batch_key(self) -> Hashable:
        """One group per J2 material (its curve is compiled into the call's arguments)."""
        return Material.batch_key(self)

    def kernel_params(self, members: tuple) -> tuple:
        """:attr:`kernel_args`."""
        return self.kernel_args

    def internal_force(self, group: CellGroup, u: npt.NDArray, f: npt.NDArray) -> tuple[float, float]:
        """:func:`internal_force_j2` over the group: (recoverable energy, plastic dissipation), J."""
        st = group.state
        return internal_force_j2(group.cells, group.gv, group.inv_vol, group.vol, st.eps_p, st.alpha, st.w_plastic,
                                 *group.params, u, f)

    cell_stress = Material.cell_stress  # the radial return on a copy of the state

    # --- point-level law ---------------------------------------------------------------------
    def _check_state(self, state: MaterialState, n: int) -> None:
        if not isinstance(state, MaterialState) or state.n != n or state.names != self.state_names:
            got = state.n if isinstance(state, MaterialState) else type(state).__name__
            raise InputError(f"{material_label(self.name)}: state is for {got} points, strain for {n}")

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
        d.update(hardening=self.hardening.to_dict())
        return d

    def __repr__(self) -> str:
        return (
            f"J2Plastic(E={self._E!r}, nu={self._nu!r}, rho={self._rho!r}, "
            f"hardening=({self.hardening.eps_p.tolist()}, {self.hardening.sigma_y.tolist()}), "
            f"name={self.name!r})"
        )


register_material(J2Plastic.model_name, J2Plastic.from_mapping)
