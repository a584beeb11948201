"""The membrane in the explicit solver: it confines a cylindrical grain through contact (both
ways), its step enters the global one, energy closes; folds and grains through it stop the run."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError, InstabilityError
from fem_grains.meshing import assembly
from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.solver import build_model
from fem_grains.solver.boundaries.membrane import Membrane, MembraneInteraction
from fem_grains.solver.boundaries.platens import smoothstep
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

RG, H = 1.5e-3, 2e-3


def _cylinder_grain(n=6, nz=3):
    """A cylinder of radius RG, height H: a box's square mapped onto the disc (boundary nodes
    exactly on the circle)."""
    x, c = box_arrays(n, 2.0)
    x[:, :2] -= 1.0
    u, v = x[:, 0].copy(), x[:, 1].copy()
    x[:, 0] = RG * u * np.sqrt(1 - v ** 2 / 2)
    x[:, 1] = RG * v * np.sqrt(1 - u ** 2 / 2)
    x[:, 2] *= H / 2.0
    return x, c


def _solver(pressure, contact=True, E_m=1e6, t_m=0.1e-3, grain_scale=1.0, ends="fixed"):
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("membrane contact runs on one rank")
    x, c = _cylinder_grain()
    x[:, :2] *= grain_scale
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(1e9, 0.3, 2500.0)})
    h = 0.25e-3
    n = math.ceil(2 * math.pi * RG / h)
    surf = cylinder_surface(RG / math.cos(math.pi / n) * 1.0002, H, h)
    mem = Membrane(surf, t_m, E_m, 0.49, 930.0, ends=ends)
    omega = math.sqrt(E_m / (930.0 * (1 - 0.49 ** 2))) / RG
    mem.damping = 2 * omega
    inter = MembraneInteraction(mem, pressure, mu=0.0, contact=contact)
    return ExplicitSolver(model, [inter], settings=Settings(damping=2e4)), inter, mem


def test_membrane_confines_a_grain_isotropically():
    t_load = 2e-4
    solver, inter, mem = _solver(lambda t: 1e5 * smoothstep(t / t_load))
    st = solver.prepare()
    # the membrane's own step (with its contact springs) enters the global one
    assert math.isfinite(st.dt_interactions) and st.limiting_interaction == "membrane"
    assert solver.dt <= 0.9 * min(st.dt_contact, st.dt_interactions) * (1 + 1e-12)
    solver.run(1.6 * t_load, n_records=10, progress=False)
    s = solver.cell_stress()
    vol = solver.model.vol
    avg = (s * vol[:, None]).sum(axis=0) / vol.sum()
    # the rims (fixed to the platens' edges) take the pressure of half a row of triangles at
    # each end; the rest reaches the grain, less the membrane's hoop share ((t/R)^2 / s and the
    # faceting gap closed: below 1 %)
    row = H / (mem.surface.n_rings - 1)
    lateral = -1e5 * (1.0 - row / H)
    assert avg[0] == pytest.approx(lateral, rel=0.02)
    assert avg[1] == pytest.approx(lateral, rel=0.02)
    assert abs(avg[2]) < 0.03e5  # free ends, no friction: no axial stress
    # the boundary side of the same average: the membrane's contact forces on the grain,
    # (1/V) sym(sum f (x) x); equal at equilibrium up to the kinetic terms and the contact
    # point taken at the slave node (O(penetration / R))
    m = inter.grain_force_moment()
    b = 0.5 * (m + m.T) / vol.sum()
    assert b[0, 0] == pytest.approx(avg[0], rel=0.01) and b[1, 1] == pytest.approx(avg[1], rel=0.01)
    assert abs(avg[3:]).max() < 0.01e5
    last = inter.last
    assert last.n_active > 0
    # both ways: grain nodes on membrane triangles and membrane nodes on grain triangles
    n_g = len(inter.grain_nodes)
    assert np.any(last.slave < n_g) and np.any(last.slave >= n_g)
    en = solver.energies
    assert abs(en.residual()) < 1e-3 * en.external


def test_fold_and_passage_stop_the_run():
    # no contact and a pressure far beyond what the unsupported membrane carries: it folds
    solver, inter, mem = _solver(lambda t: 2e6 * smoothstep(t / 1e-4), contact=False)
    with pytest.raises(InstabilityError, match=r"membrane element \d+ inverted"):
        solver.run(1e-3, n_records=2, progress=False)


def test_grain_outside_the_membrane_is_refused():
    with pytest.raises(InputError, match="outside the membrane"):
        _solver(lambda t: 1e5, grain_scale=1.01)


def test_a_grain_through_the_membrane_is_named():
    solver, inter, mem = _solver(lambda t: 1e5)
    solver.run(20 * solver.prepare().dt_mesh * 0.5, n_records=1, progress=False)
    n_g = len(inter.grain_nodes)
    k = int(np.argmax(np.hypot(*inter._xc[:n_g, :2].T)))
    # carry one grain surface node a millimetre beyond the membrane (what a too-soft penalty lets happen)
    inter._xc[k, :2] *= 1.0 + 1e-3 / RG
    with pytest.raises(InstabilityError, match=r"grain 1 passed through the membrane"):
        inter._check(solver.t)


def test_sliding_rims_hand_the_grain_the_whole_pressure():
    """ends="sliding": the rims are free in radius (and contact slaves), so they take no radial
    load and the grain gets the whole lateral pressure (the fixed rims of the test above keep
    the pressure of half a row of triangles at each end, 1 / (n_rings - 1) = 11 % here: this
    test fails if the rims kept it)."""
    t_load = 2e-4
    solver, inter, mem = _solver(lambda t: 1e5 * smoothstep(t / t_load), ends="sliding")
    solver.run(1.6 * t_load, n_records=10, progress=False)
    s = solver.cell_stress()
    vol = solver.model.vol
    avg = (s * vol[:, None]).sum(axis=0) / vol.sum()
    assert 1.0 / (mem.surface.n_rings - 1) > 0.1
    # left to the membrane: its hoop share and the facets' gap closed (below 1 %, as above)
    assert avg[0] == pytest.approx(-1e5, rel=0.02) and avg[1] == pytest.approx(-1e5, rel=0.02)
    x = mem.x
    for ring in (mem.bottom, mem.top):
        # they slid in from the facets' radius on average (a plain membrane's rim, in hoop
        # compression with no bending stiffness, zig-zags in its plane) and stayed on their
        # platens' planes
        assert np.hypot(x[ring, 0], x[ring, 1]).mean() < mem.surface.radius - 1e-6
        assert np.ptp(x[ring, 2]) < 1e-12
    # (a rim on the plane of a grain face that lies on the same platen can slide under that
    # face, contact there being edge-on, and press its edge axially: measured -3.9 kPa here;
    # docs/triaxial.md)
