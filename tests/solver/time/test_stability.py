"""Stable step (Eq. 3-5) and what happens past it: detection, message, last good state."""

import math

import fem_grains  # noqa: F401
import h5py
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError, InstabilityError
from fem_grains.meshing import assembly
from fem_grains.meshing.primitives import SphereSpec, mesh_spheres
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.boundaries import Symmetry
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane, smooth_ramp
from fem_grains.solver.time import critical_time_step

R, E, NU, RHO = 1.1e-3, 63e9, 0.22, 2500.0
DELTA = 10e-6


@pytest.fixture(scope="module")
def octant_arrays():
    return mesh_spheres([SphereSpec(R, 0.15, part="octant")])


def _solver(arrays, settings, penalty_scale=4.0):
    x, c, b = arrays
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, b)
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    t_load = 24 * 2 * R / model.materials[0].wave_speed
    top = RigidPlane("top", (0, 0, R), (0, 0, -1), motion=smooth_ramp((0, 0, -1), DELTA, t_load),
                     penalty_scale=penalty_scale)
    s = ExplicitSolver(model, [top], [Symmetry(0), Symmetry(1), Symmetry(2)], settings, travel=DELTA)
    return s, t_load


def test_power_iteration_matches_dense_eigenvalue():
    """The matrix-free estimate of omega_max equals the largest generalized eigenvalue of the
    assembled (K, M) pair; the Rayleigh quotient converges from below, and the residual guard
    keeps the estimate within 1% of the exact value. The element bound is below the global step
    (it is a bound: Eq. 3-5 per element)."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("serial test")
    import scipy.linalg

    from tests.conftest import box_arrays
    from fem_grains.solver.materials import internal_force_elastic

    x, c = box_arrays(3, seed=1)
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, np.ones(len(c), np.int32))
    m = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    n = len(m.x0)
    lam, mu = m.lam_mu
    K = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        y = np.zeros(n)
        internal_force_elastic(m.cells, m.gv, 1 / m.vol, m.mat, lam, mu, e, y)
        K[:, j] = -y
    free = np.ones(n, dtype=np.uint8)
    w2 = scipy.linalg.eigh(K, np.diag(m.mass), eigvals_only=True)[-1]
    st = critical_time_step(m, free, iterations=2000, tol=1e-9)
    assert st.omega_max == pytest.approx(math.sqrt(w2), rel=1e-2)
    assert st.omega_max >= math.sqrt(w2) * (1 - 1e-6)  # guarded: not an underestimate
    assert st.dt_element_min <= st.dt_mesh


def test_time_step_above_limit_is_detected(octant_arrays, tmp_path):
    """dt = 1.5 x critical: the highest mode grows by |lambda| ~ 6.9 per step (central difference,
    omega dt = 3), so the energy check (every 10 steps) must stop it within a few hundred steps,
    name the cause with the stable value, and write the last good state."""
    s, t_load = _solver(octant_arrays, Settings())
    st = s.prepare()
    s.dt = 1.5 * st.dt_contact
    with pytest.raises(InstabilityError) as err:
        s.run(t_load, out_dir=tmp_path, progress=False)
    msg = str(err.value)
    assert "above the stable limit" in msg and f"{st.dt_mesh:.4e}" in msg
    assert s.step_count <= 500
    path = err.value.last_good
    assert path is not None
    with h5py.File(path) as h:
        assert np.all(np.isfinite(h["u"][...])) and h.attrs["step"] < s.step_count


def test_penalty_too_stiff_is_detected(octant_arrays, tmp_path):
    """Penalty 1000x the default with the step NOT reduced for it (and no contact mass scaling):
    k/m of the contact nodes exceeds (2/dt)^2 and the run diverges once contact is made; the
    message blames the penalty and gives the stable step with it."""
    s, t_load = _solver(octant_arrays, Settings(reduce_dt_for_contact=False, contact_mass_ratio=None),
                        penalty_scale=4000.0)
    st = s.prepare()
    assert st.dt_contact < s.dt  # the step was not reduced
    with pytest.raises(InstabilityError) as err:
        s.run(t_load, out_dir=tmp_path, progress=False)
    msg = str(err.value)
    assert "penalty is too stiff" in msg and f"{st.dt_contact:.4e}" in msg
    assert err.value.last_good is not None


def test_stable_run_closes_energy_balance(octant_arrays):
    """At 0.9 x critical the run is stable and the discrete energy balance (Eq. 3-6) closes to
    well below 1 % of the external work (central difference conserves energy to O(dt^2))."""
    s, t_load = _solver(octant_arrays, Settings())
    s.run(t_load, progress=False)
    en = s.energies
    assert abs(en.residual()) < 1e-3 * en.external
    assert en.kinetic < 0.01 * en.internal  # quasi-static at the end of the smooth ramp


def test_bad_inputs_fail_before_stepping(octant_arrays):
    x, c, b = octant_arrays
    with pytest.raises(InputError, match="Poisson"):
        LinearElastic(E, 0.5, RHO)
    with pytest.raises(InputError, match="MR"):
        SphereSpec(R, 0.0)
    with pytest.raises(InputError, match="MR"):
        SphereSpec(R, 1.0)
    with pytest.raises(InputError, match="radius"):
        SphereSpec(-R, 0.1)
    bad = c.copy()
    bad[0, [1, 2]] = bad[0, [2, 1]]  # invert one cell
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, bad, b)
    with pytest.raises(InputError, match="inverted"):
        build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    mbm = assembly.from_arrays(MPI.COMM_WORLD, x, c, b)
    with pytest.raises(InputError, match="no material"):
        build_model(mbm, {2: LinearElastic(E, NU, RHO)})
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    with pytest.raises(InputError, match="starts inside"):
        ExplicitSolver(model, [RigidPlane("top", (0, 0, 0.9 * R), (0, 0, -1))], [], Settings())
