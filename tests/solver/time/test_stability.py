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


def test_contact_mass_scaling_adds_the_mass_it_reports():
    """k_i / m_i <= beta omega^2 after scaling, the added mass is max(k/(beta omega^2) - m, 0) at
    each node (the largest penalty of the interactions sharing a node), reported as a fraction of
    the total; with a limit, beta is the smallest 3-digit ratio that keeps the added mass within
    it (one digit step below adds more)."""
    from fem_grains.solver.time import contact_mass_scaling

    rng = np.random.default_rng(3)
    n, omega = 200, 2.0e9
    m = rng.uniform(1e-9, 3e-9, n)
    nodes_a, nodes_b = rng.choice(n, 60, replace=False), rng.choice(n, 40, replace=False)
    k_a = m[nodes_a] * omega**2 * rng.uniform(0.0, 2.0, 60)
    k_b = m[nodes_b] * omega**2 * rng.uniform(0.0, 2.0, 40)
    cs = contact_mass_scaling(m, [(nodes_a, k_a), (nodes_b, k_b)], omega, 0.25, n, MPI.COMM_SELF)
    k = np.zeros(n)
    np.maximum.at(k, nodes_a, k_a)
    np.maximum.at(k, nodes_b, k_b)
    want = np.maximum(k / (0.25 * omega**2) - m, 0.0)
    np.testing.assert_allclose(cs.extra, want, rtol=1e-14, atol=0)
    assert cs.added_mass_fraction == pytest.approx(want.sum() / m.sum(), rel=1e-13)
    assert cs.n_scaled_nodes == np.count_nonzero(want)
    assert np.all(k / (m + cs.extra) <= 0.25 * omega**2 * (1 + 1e-12))
    limit = 0.3 * cs.added_mass_fraction
    cl = contact_mass_scaling(m, [(nodes_a, k_a), (nodes_b, k_b)], omega, 0.25, n, MPI.COMM_SELF,
                              added_mass_limit=limit)
    assert cl.beta > 0.25 and cl.added_mass_fraction <= limit
    e = 10.0 ** (math.floor(math.log10(cl.beta)) - 2)
    below = contact_mass_scaling(m, [(nodes_a, k_a), (nodes_b, k_b)], omega, cl.beta - e, n, MPI.COMM_SELF)
    assert below.added_mass_fraction > limit
    with pytest.raises(InputError, match="beta"):
        contact_mass_scaling(m, [], omega, 0.0, n, MPI.COMM_SELF)


def test_contact_mass_scaling_keeps_the_result(octant_arrays):
    """The octant pressed by the smooth ramp with and without contact mass scaling: the scaled run
    takes a longer step, its report's added mass is the mass the update divides by, and the platen
    force agrees with the unscaled run's within the added mass's own effect.

    Tolerance: the difference e = u_s - u_u of the two runs obeys M_s e'' + K e = -dM u_u'' (the
    added mass dM carries the acceleration of the unscaled motion); the added mass sits at the
    contact nodes, which follow the platen, so at quasi-static loading the reaction differs by the
    inertial force of dM at the platen's largest acceleration, 6 delta / T^2 (smoothstep), x 8
    octants; a factor 3 for the transient (the impulse of dM u'' excites the modes once, amplitude
    <= twice the static response) and the stepping's own difference (dt^2 omega^2 / 24 on the
    resolved modes, < 1e-6 here). Measured: 1.5e-4 of the force at 0.99 % added mass, the
    bound 1.4e-3."""
    with pytest.raises(InputError, match="added_mass_limit"):
        _solver(octant_arrays, Settings(added_mass_limit=-0.1))
    s_u, t_load = _solver(octant_arrays, Settings(contact_mass_ratio=None))
    s_s, _ = _solver(octant_arrays, Settings(contact_mass_ratio=0.25, added_mass_limit=0.01))
    s_u.run(t_load, n_records=20, progress=False)
    s_s.run(t_load, n_records=20, progress=False)
    assert s_s.dt > 1.3 * s_u.dt  # the scaling buys a step (else the test compares nothing)
    rep, m = s_s.report(), s_s.model
    own = slice(0, 3 * m.n_owned, 3)
    total = MPI.COMM_WORLD.allreduce(float(m.mass[own].sum()))
    added = MPI.COMM_WORLD.allreduce(float((s_s.mass[own] - m.mass[own]).sum()))
    assert rep["total_added_mass_fraction"] == pytest.approx(added / total, rel=1e-9)
    assert 0.0 < rep["total_added_mass_fraction"] <= 0.01
    assert rep["dt_over_mesh_critical_unscaled"] == pytest.approx(s_s.dt / s_s.stable.dt_mesh_unscaled)
    f_u, f_s = s_u.history.array("top_force")[-1], s_s.history.array("top_force")[-1]
    tol = 3.0 * 8.0 * added * 6.0 * DELTA / t_load**2
    assert abs(f_s - f_u) <= tol, (f_s, f_u, tol)
    assert tol < 0.01 * f_u  # a tolerance that still says something
