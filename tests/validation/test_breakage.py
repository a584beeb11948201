"""The ``breakage`` case: inputs refused before meshing; fragments of an octant counted with their mirror images."""

import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.validation.breakage import BreakageParams


@pytest.mark.parametrize("kw, msg", [({"chi": 0.0}, "chi"), ({"chi": -1.0}, "chi"), ({"sigma_c": 0.0}, "sigma_c"),
                                     ({"erosion_limit": 0.0}, "erosion_limit"), ({"erosion_limit": 1.2}, "erosion_limit"),
                                     ({"mr": 0.3}, "snap-back"), ({"material_length": 0.05e-3}, "snap-back"),
                                     ({"fracture_energy": 1.0}, "snap-back")])
def test_bad_inputs_are_refused_before_meshing(kw, msg):
    with pytest.raises(InputError, match=msg):
        BreakageParams(**kw).validate()


def test_sweep_runs_the_five_chi_of_table_c2():
    assert BreakageParams(sweep=True).chis() == (9.0, 19.0, 49.0, 99.0, 199.0)
    BreakageParams(sweep=True).validate()


def test_fragments_of_an_octant_count_their_mirror_images():
    """A cube [0, 1]^3 as the octant of [-1, 1]^3 with its middle layer in x eroded: the piece at
    x < 1/3 touches the three planes (one piece of the whole: itself and its images join), the
    piece at x > 2/3 touches y = 0 and z = 0 only (two pieces of the whole, at x > 0 and x < 0)."""
    from fem_grains.analysis.fragments import count_fragments
    from fem_grains.meshing import assembly
    from fem_grains.solver import build_model
    from fem_grains.solver.materials import LinearElastic
    from tests.conftest import box_arrays

    x, c = box_arrays(3, size=1.0)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(1.0, 0.3, 1.0)})
    cen = model.x0.reshape(-1, 3)[model.cells].mean(axis=1)
    eroded = ((cen[:, 0] > 1 / 3) & (cen[:, 0] < 2 / 3)).astype(float)
    out = count_fragments(model, eroded, planes=(0, 1, 2))
    assert out["octant_pieces"] == 2 and out["fragments"] == 1 + 2 and out["sizes"] == [54, 54]
    assert count_fragments(model, eroded)["fragments"] == 2  # no symmetry: the two pieces themselves
    assert count_fragments(model, np.zeros(len(model.cells)), planes=(0, 1, 2))["fragments"] == 1
