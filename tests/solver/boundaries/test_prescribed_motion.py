"""Prescribed displacement on a node set: a bar in uniaxial stress gives F = E A delta / L."""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.boundaries import Symmetry
from fem_grains.solver.boundaries import PrescribedMotion
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import smooth_ramp
from tests.conftest import box_arrays

L, E, NU, RHO, DELTA = 1e-3, 63e9, 0.22, 2500.0, 1e-6


def test_uniaxial_bar_reaction_and_energy():
    """Symmetry planes x=0, y=0, z=0 and a prescribed u_z on z = L make a homogeneous uniaxial
    stress state, which P1 tetrahedra represent exactly (patch test); the smooth ramp over 60
    transit times L/c leaves a dynamic error of order (T_1/T)^2 < 1e-3, so the reaction must be
    E A delta / L within 0.5 % and the strain energy 1/2 F delta within 0.5 %."""
    x, c = box_arrays(4, size=L, seed=5)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    t_load = 60 * L / model.materials[0].wave_speed
    pull = PrescribedMotion("top", lambda x0: x0[:, 2] > L * (1 - 1e-9), smooth_ramp((0, 0, 1), DELTA, t_load),
                            components=(2,))
    s = ExplicitSolver(model, [pull], [Symmetry(0), Symmetry(1), Symmetry(2)], Settings())
    h = s.run(1.2 * t_load, progress=False)
    f_expect = E * L * L * DELTA / L
    assert h.array("top_disp_z")[-1] == pytest.approx(DELTA, rel=1e-12)
    assert h.array("top_reaction_z")[-1] == pytest.approx(f_expect, rel=5e-3)  # the support pulls: +z
    assert s.energies.internal == pytest.approx(0.5 * f_expect * DELTA, rel=5e-3)
    # the work of the support closes the balance (Eq. 3-6)
    assert abs(s.energies.residual()) < 1e-3 * s.energies.external


def test_prescribed_motion_selecting_nothing_is_an_error():
    x, c = box_arrays(2, size=L)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    with pytest.raises(InputError, match="selects no node"):
        ExplicitSolver(model, [PrescribedMotion("none", lambda x0: x0[:, 2] > 2 * L, lambda t: np.zeros(3))])


def test_loading_path_that_inverts_an_element_stops_naming_it(tmp_path):
    """The middle node of the top face driven two element heights into its block turns the cells
    around it inside out (det F < 0): the run stops with the step, the grain and the element named, and the last
    good state on disk, instead of going on with meaningless small-strain results."""
    from fem_grains.errors import InstabilityError

    x, c = box_arrays(4, size=L, seed=3)
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, np.full(len(c), 7, np.int32))
    model = build_model(mbm, {7: LinearElastic(E, NU, RHO)})
    t_load = 20 * L / model.materials[0].wave_speed
    corner = PrescribedMotion("poke", lambda x0: np.all(np.abs(x0 - [L / 2, L / 2, L]) < 1e-9 * L, axis=1),
                              smooth_ramp((0, 0, -1), 0.5 * L, t_load))
    s = ExplicitSolver(model, [corner], [Symmetry(2)], Settings())
    with pytest.raises(InstabilityError, match=r"element inverted at step \d+ .*cell \d+ of the input mesh, grain 7"):
        s.run(t_load, progress=False, out_dir=tmp_path)
    assert (tmp_path / "last_good_state.h5").is_file()
