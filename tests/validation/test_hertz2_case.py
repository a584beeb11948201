"""The two-sphere case (deformable-deformable contact both ways) against the sphere-on-plate case.

On a coarse contact mesh (h = 25 um ~ a/4 at the largest approach) the two models differ by the
faceting of the two curved surfaces (node-to-surface against a faceted sphere instead of a flat
plate): 3.0 % measured; at the default mesh (MR 0.08, h = a/8) the difference is 0.6 %. The
tolerance 4 % is that coarse-mesh difference plus margin; a sign, symmetry-factor or penalty
error would give tens of per cent (e.g. a missing symmetry factor 4, a factor 2^1.5 for an
approach counted per sphere instead of per contact).
"""

import fem_grains  # noqa: F401
from mpi4py import MPI

from fem_grains.validation.hertz2 import Hertz2Params, run_hertz2


def test_two_spheres_match_sphere_on_plate():
    rec = run_hertz2(Hertz2Params(mr=0.12, h_contact=25e-6), MPI.COMM_SELF, progress=False)
    assert rec["max_rel_error"] < 0.04, rec["max_rel_error"]
    sc = rec["scalars"]
    # energy balance (Eq. 3-6) closes to round-off plus the O(dt) error of opening contacts
    assert sc["energy_balance_residual"] < 0.01
    # quasi-static: deformation kinetic energy well below the strain energy
    assert sc["max_kinetic_to_internal"] < 0.01
