"""FE-level friction: blocks sliding under gravity on a rigid plane and on a deformable block.

A block on a plane inclined at theta under gravity g, sliding, has the centre-of-mass
acceleration g (sin theta - mu cos theta) whatever its deformation (the total friction is
mu times the total normal force once every contact node slides, and the normal force averages
M g cos theta). The inclination is modelled by tilting gravity. Gravity is ramped up smoothly so
that the penalty contact does not ring; the acceleration is fitted on the constant-gravity part.
"""

import math

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.boundaries import BodyForce, RigidCore, smoothstep
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane
from tests.conftest import box_arrays

G, THETA, MU = 9.81, math.radians(40.0), 0.3
E, NU, RHO = 1e8, 0.3, 2000.0
A_THEORY = G * (math.sin(THETA) - MU * math.cos(THETA))


def _gravity(t_ramp):
    g = G * np.array([math.sin(THETA), 0.0, -math.cos(THETA)])
    return lambda t: g * smoothstep(t / t_ramp)


def _com_velocity_recorder(solver, body, store):
    model = solver.model
    own = np.flatnonzero(model.node_body[: model.n_owned] == body)
    m = model.mass.reshape(-1, 3)[own, 0]

    def on_record(sol, rec):
        store.append((sol.t, float(m @ sol.v.array.reshape(-1, 3)[own, 0]) / float(m.sum())))

    return on_record


def _fit_acceleration(samples, t_from):
    t, v = np.array(samples).T
    sel = t >= t_from
    return np.polyfit(t[sel], v[sel], 1)[0]


def test_block_on_rigid_incline_reaches_coulomb_acceleration():
    x, c = box_arrays(3, 1e-3)
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    c_d = model.materials[0].wave_speed
    t_ramp = 10 * 1e-3 / c_d
    floor = RigidPlane("floor", (0, 0, 0), (0, 0, 1), mu=MU, penalty_scale=1.0)
    grav = BodyForce("gravity", _gravity(t_ramp))
    s = ExplicitSolver(model, [floor, grav], settings=Settings(contact_mass_ratio=None))
    samples = []
    s.run(3 * t_ramp, n_records=150, on_record=_com_velocity_recorder(s, 1, samples), progress=False)
    a = _fit_acceleration(samples, 1.5 * t_ramp)
    # 1 %: the acceptance tolerance of issue 3; the fit over the constant-gravity part is exact up
    # to the small normal-force oscillation of the penalty contact
    assert abs(a / A_THEORY - 1.0) < 0.01, (a, A_THEORY)
    en = s.energies
    # energy balance with friction (Eq. 3-6): residual within 1 % of the gravity work
    assert en.friction > 0.1 * en.external
    assert abs(en.residual()) < 0.01 * en.external, (en.residual(), en.external)


def _two_blocks(overlap=0.0):
    """A wide lower slab (z <= 0) and an upper block (z >= 0) standing on it.

    The slab (2.2 mm wide, node spacing 0.55 mm, centred under the 1 mm block) has no node on
    the lines of the block's vertical edges: its nearest top nodes lie 50 um beside the block's
    bottom edges, level with its bottom face (the edge/vertex sign case of the contact
    geometry). A slab node exactly at a block corner (the former 2 mm slab with 0.5 mm spacing)
    is pushed sideways through the block's side face by the block's Poisson bulge (~3e-13 m):
    that node-to-surface contact takes the nearest face, so its normal force is horizontal,
    carries friction mu f_n but no weight, and cost 1.5 % of the acceleration
    (see docs/contact.md, "slave node on a master's sharp edge").
    """
    xl, cl = box_arrays(4, 1e-3)
    xl = xl * np.array([2.2, 2.2, 0.5]) + np.array([-0.6e-3, -0.6e-3, -0.5e-3])  # wider lower slab
    xu, cu = box_arrays(3, 1e-3)
    xu = xu * np.array([1.0, 1.0, 0.5]) + np.array([0.0, 0.0, -overlap])
    x = np.concatenate([xl, xu])
    c = np.concatenate([cl, cu + len(xl)])
    b = np.concatenate([np.full(len(cl), 1, np.int32), np.full(len(cu), 2, np.int32)])
    return x, c, b


def test_block_sliding_on_deformable_block():
    """Deformable-deformable friction (BodyContact both ways): the same Coulomb acceleration,
    and the energy balance with frictional dissipation closes."""
    x, c, b = _two_blocks()
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, b)
    mat = LinearElastic(E, NU, RHO)
    model = build_model(mbm, {1: mat, 2: mat})
    t_ramp = 10 * 1e-3 / mat.wave_speed
    contact = BodyContact("contact", mu=MU, pairs=[(1, 2)])
    base = RigidCore("base", (0, 0, -0.5e-3), plane=(2, -0.5e-3), body=1)
    grav = BodyForce("gravity", _gravity(t_ramp), bodies=[2])
    s = ExplicitSolver(model, [contact, base, grav], settings=Settings(contact_mass_ratio=None))
    samples = []
    h = s.run(3 * t_ramp, n_records=150, on_record=_com_velocity_recorder(s, 2, samples), progress=False)
    a = _fit_acceleration(samples, 1.5 * t_ramp)
    # 1 %: as for the rigid plane; the lower block's own deformation does not change the total
    # friction mu * (total normal force) once all contacts slide
    assert abs(a / A_THEORY - 1.0) < 0.01, (a, A_THEORY)
    assert h.array("contact_n_active")[-1] > 0
    en = s.energies
    assert en.friction > 0.1 * en.external
    assert abs(en.residual()) < 0.01 * en.external, (en.residual(), en.external)


def test_initial_interpenetration_is_reported():
    x, c, b = _two_blocks(overlap=20e-6)
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, b)
    mat = LinearElastic(E, NU, RHO)
    model = build_model(mbm, {1: mat, 2: mat})
    with pytest.raises(InputError, match=r"bodies 1 and 2 overlap by 2\.0\d*e-05 m"):
        ExplicitSolver(model, [BodyContact("contact", mu=0.2)])


def test_bad_contact_input():
    with pytest.raises(InputError, match="mu"):
        BodyContact("c", mu=-0.1)
    with pytest.raises(InputError, match="mu"):
        RigidPlane("p", (0, 0, 0), (0, 0, 1), mu=-1.0)
    x, c, b = _two_blocks()
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, b)
    mat = LinearElastic(E, NU, RHO)
    model = build_model(mbm, {1: mat, 2: mat})
    with pytest.raises(InputError, match=r"bodies \[7\]"):
        ExplicitSolver(model, [BodyContact("c", mu=0.2, pairs=[(1, 7)])])
    with pytest.raises(InputError, match="r_core"):
        ExplicitSolver(model, [RigidCore("core", (0.5e-3, 0.5e-3, 0.25e-3), r_core=5e-3, body=2)])
