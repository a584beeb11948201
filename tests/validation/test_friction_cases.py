"""Frictional contact + servo (``mindlin``) and twisting platen + rigid core (``torsion``), coarse.

Tolerances are issue 3's acceptance values for quantities that do not need a fine mesh:

* the sliding plateau mu F_N (1 %): once every contact node slides the tangential force is
  mu * (sum of the nodal normal forces) exactly, and the servo holds that sum at F_N (between
  two deformable bodies the normal forces of the block-side pass act along the sphere's facet
  normals, whose tilt costs 0.4-0.5 % of mu F_N at MR 0.2 to 0.023);
* the servo's normal force during shear (1 %): first-order relaxation toward the target;
* the full-slip twisting moment (3 %): (3 pi / 16) mu F_N a needs the pressure distribution
  sampled by the contact nodes, which at h ~ a/4 is still within 3 % (measured 2.6 %);
* the energy balance with friction (1 % of the external work, Eq. 3-6).

The stick branch of ``mindlin`` against Eq. 4-3 (issue 3: 5 % RMS of mu F_N at MR 0.023): on
the deformable flat (two identical bodies, Dundurs beta = 0, Mindlin's assumption) the measured
RMS is 0.3-0.8 % at every mesh tried (MR 0.2 to 0.023, h = a/4 to a/12; 0.28 % on this coarse
one, see docs/contact_cases.md), so the coarse test uses 2 %: far below the rigid flat's 5.6-6.9 % (beta = 0.36 at nu = 0.22, flat in MR), which the
second test checks is still there, with the same coarse mesh (> 3 %).
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing.primitives import Refinement, mesh_block
from fem_grains.meshing.quality import tet_volumes
from fem_grains.validation.mindlin import MindlinParams, run_mindlin, sphere_block_arrays
from fem_grains.validation.torsion import TorsionParams, run_torsion


def test_mindlin_block_mesh():
    """The deformable flat: a box meshed exactly (its volume to round-off, flat faces), refined
    to about h_contact at the contact point (gmsh's size field: mean edge within 2 h there),
    touching the sphere only at the pole (no node of either body inside the other)."""
    R, a, h = 1.1e-3, 50e-6, 12e-6
    x, cells, body = sphere_block_arrays(R, 0.2, h, a, 10.0)
    blk = body == 2
    L = 10 * a
    assert tet_volumes(x, cells[blk]).sum() == pytest.approx(2 * L * L * L, rel=1e-12)
    xb = x[np.unique(cells[blk])]
    assert xb[:, 2].min() >= R * (1 - 1e-12)
    xs = x[np.unique(cells[~blk])]
    assert xs[:, 2].max() <= R * (1 + 1e-12)
    near = np.linalg.norm(x[cells[blk]].mean(axis=1) - [0.0, 0.0, R], axis=1) < 1.5 * a
    c = cells[blk][near]
    edges = np.linalg.norm(x[c[:, [1, 2, 3, 2, 3, 3]]] - x[c[:, [0, 0, 0, 1, 1, 2]]], axis=2)
    assert near.sum() > 50 and edges.mean() < 2 * h
    with pytest.raises(InputError, match="upper > lower"):
        mesh_block((0, 0, 0), (1e-3, 0, 1e-3), 1e-4, Refinement(((0, 0, 0),), 1e-5, 1e-4))
    with pytest.raises(InputError, match="block_factor"):
        MindlinParams(block_factor=4.0).validate()


def test_mindlin_deformable_flat_meets_mindlin_deresiewicz():
    rec = run_mindlin(MindlinParams(mr=0.2, h_contact=12e-6, shear_periods=16), MPI.COMM_SELF, progress=False)
    assert rec["params"]["flat"] == "deformable"
    sc = rec["scalars"]
    assert sc["sliding_force_rel_error"] < 0.01, sc["sliding_force_rel_error"]
    assert sc["stick_rms_rel"] < 0.02, sc["stick_rms_rel"]
    assert sc["normal_force_rel_dev_max"] < 0.01, sc["normal_force_rel_dev_max"]
    assert sc["energy_balance_residual"] < 0.01
    assert sc["frictional_dissipation"] > 0


def test_mindlin_rigid_flat_sliding_plateau_and_coupling():
    rec = run_mindlin(MindlinParams(mr=0.2, h_contact=12e-6, shear_periods=16, flat="rigid"), MPI.COMM_SELF,
                      progress=False)
    sc = rec["scalars"]
    assert sc["sliding_force_rel_error"] < 0.01, sc["sliding_force_rel_error"]
    assert sc["normal_force_rel_dev_max"] < 0.01, sc["normal_force_rel_dev_max"]
    assert sc["energy_balance_residual"] < 0.01
    assert sc["stick_rms_rel"] > 0.03, sc["stick_rms_rel"]  # the Dundurs coupling of a rigid flat


def test_torsion_full_slip_moment():
    rec = run_torsion(TorsionParams(mr=0.15, h_contact=20e-6), MPI.COMM_SELF, progress=False)
    sc = rec["scalars"]
    assert sc["full_slip_rel_error"] < 0.03, sc["full_slip_rel_error"]
    assert sc["energy_balance_residual"] < 0.01
    assert sc["max_kinetic_to_internal"] < 0.01
