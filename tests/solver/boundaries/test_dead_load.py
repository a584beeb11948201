"""The dead-load piston: on a block on a fixed base it comes to rest pressing with its load, its
energy splits as W_load = W_platen + E_K,piston + its damping, and bad loads are refused."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import DeadLoadPiston, RigidPlane
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L, E, NU, RHO = 1e-3, 1e8, 0.25, 2500.0
F = 1e-4 * E * L * L  # a vertical strain of 1e-4


def _solver(mass, damping_transits=0.4):
    x, c = box_arrays(2, size=L)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    transit = L / model.materials[0].wave_speed
    alpha = damping_transits / transit
    base = RigidPlane("base", [0, 0, 0], [0, 0, 1])
    piston = DeadLoadPiston("piston", [0, 0, L], [0, 0, -1], load=F, mass=mass, damping=alpha)
    return ExplicitSolver(model, [base, piston], settings=Settings(damping=alpha)), transit


def test_piston_comes_to_rest_with_its_load():
    """Piston mass 10x the block's (its mode on the block ~0.28 / transit time; damping 0.4 / transit
    time keeps it underdamped, decay ~0.2 / transit time): the motion dies and both reactions equal the load to
    round-off (1e-9: the decay e^{-t/tau} over the run is far below); the piston sits lower by the
    block's compression F L / (E A) plus the two penalty penetrations (checked within their size)."""
    s, transit = _solver(mass=10 * RHO * L**3)
    h = s.run(300 * transit, n_records=20, progress=False)
    assert h.array("piston_force")[-1] == pytest.approx(F, rel=1e-9)
    assert h.array("base_force")[-1] == pytest.approx(F, rel=1e-9)
    squeeze = F * L / (E * L * L)
    assert h.array("piston_disp")[-1] > squeeze  # advanced by at least the block's compression
    assert h.array("piston_disp")[-1] < 3 * squeeze  # penetrations of order the compression
    assert h.array("piston_position")[-1] == pytest.approx(-(L - h.array("piston_disp")[-1]), rel=1e-12)
    assert h.array("piston_kinetic")[-1] < 1e-18 * h.array("piston_load_work")[-1]
    # the dead load worked F times the travel; the platen passed part of it to the block
    assert h.array("piston_load_work")[-1] == pytest.approx(F * h.array("piston_disp")[-1], rel=1e-12)
    assert 0 < s.energies.external < h.array("piston_load_work")[-1]
    assert abs(s.energies.residual()) < 1e-4 * s.energies.external


def test_piston_too_light_for_the_step_is_refused_before_stepping():
    s, _ = _solver(mass=1e-12)
    with pytest.raises(InputError, match=r"give it a mass of at least"):
        s.run(1e-6, progress=False)
    assert s.step_count == 0


@pytest.mark.parametrize("kw, msg", [({"load": 0.0}, "load must be > 0"), ({"load": -1.0}, "load must be > 0"),
                                     ({"mass": 0.0}, "mass must be > 0"), ({"damping": -1.0}, "damping")])
def test_bad_piston_inputs(kw, msg):
    args = dict(load=1.0, mass=1.0)
    args.update(kw)
    with pytest.raises(InputError, match=msg):
        DeadLoadPiston("p", [0, 0, 1], [0, 0, -1], **args)
