"""Small-strain constitutive models of the grains, evaluated at the quadrature points.

One P1 tetrahedron has one quadrature point, so ``n`` below is the number of cells of a body.
Strain and stress are float64 arrays of shape (n, 6) in the order ``[xx, yy, zz, yz, xz, xy]``,
as **tensor** components (shear entries are ``eps_ij``, not the engineering ``gamma_ij``).

One concept per module:

- :mod:`~fem_grains.solver.materials.base`: the :class:`Material` protocol the explicit solver
  calls for every model (parameters, per-point state, internal-force kernel, output stress,
  energies, wave speed), the per-point :class:`MaterialState` of named arrays, the
  :class:`CellGroup` a kernel call evaluates, and the registry behind
  :func:`material_from_mapping` (:func:`register_material`);
- :mod:`~fem_grains.solver.materials.elastic`: :class:`LinearElastic`, isotropic Hooke law
  (ch. 3.3.1: E = 100 GPa, nu = 0.15, so K = 47.6 GPa, G = 43.5 GPa; ch. 4 / App. B:
  E = 63 GPa, nu = 0.22 / 0.3, rho = 2500 kg/m^3);
- :mod:`~fem_grains.solver.materials.j2`: :class:`J2Plastic`, von Mises plasticity with
  piecewise-linear isotropic hardening, radial return (ch. 3.3.1, 3.3.3, 4.3.3, 5, App. B.3);
- :mod:`~fem_grains.solver.materials.damage`: :class:`DamageMaterial`, isotropic elastic-damage
  with tensile cracking and compressive crushing, Christensen strengths, crack band (App. C);
- :mod:`~fem_grains.solver.materials.hardening` (the curves) and
  :mod:`~fem_grains.solver.materials.return_mapping` (the compiled point kernels);
- :mod:`~fem_grains.solver.materials.invariants`: I1, J2 and the von Mises stress.

A new model is a new module with a :class:`Material` subclass and a
``register_material("name", factory)`` call (docs/materials.md, "How to add a material").
"""

from fem_grains.solver.materials.base import (
    CellGroup,
    Material,
    MaterialState,
    StateField,
    check_spec_keys,
    group_cells,
    material_from_mapping,
    material_label,
    register_material,
    registered_materials,
)
from fem_grains.solver.materials.elastic import LinearElastic, initial_stiffness_action, internal_force_elastic
from fem_grains.solver.materials.invariants import stress_invariants, von_mises
from fem_grains.solver.materials.j2 import J2Plastic, internal_force_j2
from fem_grains.solver.materials.damage import DamageMaterial, internal_force_damage

__all__ = [
    "CellGroup",
    "DamageMaterial",
    "J2Plastic",
    "LinearElastic",
    "Material",
    "MaterialState",
    "StateField",
    "check_spec_keys",
    "group_cells",
    "initial_stiffness_action",
    "internal_force_damage",
    "internal_force_elastic",
    "internal_force_j2",
    "material_from_mapping",
    "material_label",
    "register_material",
    "registered_materials",
    "stress_invariants",
    "von_mises",
]
