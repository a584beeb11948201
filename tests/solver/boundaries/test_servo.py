"""The servo law (solver.boundaries.servo): the largest advance of a step, and a servo wall that
starts touching the body does not hang on the last bit of the initial gap."""

import math
from types import SimpleNamespace

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.meshing import assembly
from fem_grains.meshing.primitives import SphereSpec, mesh_spheres
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane, ServoControl, ServoWall
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.workflow.seating import Seating


def test_reach_bounds_the_advance_of_the_next_step():
    """Whatever compressive force is measured (F >= 0), the step moves the plate at most
    ``reach`` toward the sample: the servo counts the springs within it (states at random,
    including a wound-up integral, a plate moving either way, the speed bound)."""
    rng = np.random.default_rng(4)
    dt = 1e-9
    for _ in range(300):
        sv = ServoControl(lambda t: 1e3, lambda: 2e-8, k_servo=10 ** rng.uniform(3, 7), tau=10 ** rng.uniform(-8, -6),
                          max_speed=math.inf if rng.random() < 0.5 else 10 ** rng.uniform(-3, 0))
        sv.speed = rng.normal() * 10 ** rng.uniform(-4, 0)
        sv.speed = min(max(sv.speed, -sv.max_speed), sv.max_speed)
        sv.integral = rng.normal() * 1e-5
        sv.t_on = 0.0
        t = rng.uniform(0, 1e-6)
        reach = sv.reach(t, dt)
        force = rng.choice([0.0, rng.uniform(0, 2e-5)])
        dd, _ = sv.step(force, t, dt, k_contact=rng.choice([0.0, 10 ** rng.uniform(5, 8)]))
        assert dd <= reach * (1 + 1e-12)
    # with F = 0, no contact mass and v = 0 the bound is reached: it is the advance, not a margin
    sv = ServoControl(lambda t: 1e3, lambda: 2e-8, k_servo=1e5, tau=1e-7)
    reach = sv.reach(0.0, dt)
    assert sv.step(0.0, 0.0, dt)[0] == reach


@pytest.fixture(scope="module")
def sphere_arrays():
    """The 60-cell sphere of radius 0.1 mm of the seating tests (tests/workflow/test_seating.py)."""
    return mesh_spheres([SphereSpec(R=1e-4, mr=0.35)])


def _seat(arrays, inset: float):
    """The sphere on a fixed base, seated at 5 kPa by a servo wall whose plane is ``inset`` into
    the highest node (gap -inset; 0: touching), with the seating's servo and damping
    (:class:`~fem_grains.workflow.seating.Seating` on the sphere's box)."""
    x, cells, body = arrays
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, cells, body)
    model = build_model(mbm, {1: LinearElastic(1e11, 0.15, 2650.0)})
    lo, hi = model.bounding_box()
    h, area = float(hi[2] - lo[2]), float(np.prod((hi - lo)[:2]))
    transit = h / model.materials[0].wave_speed
    seat = Seating(SimpleNamespace(seating_stress=5e3, seating_travel=0.05, seating_transit_times=600), h, area,
                   transit, model.materials[0])
    ctl = ServoControl(lambda t: seat.stress, lambda: area, seat.k_servo, seat.tau, max_speed=1.0)
    top = ServoWall("top", [0, 0, hi[2] - inset], [0, 0, -1], servo=ctl, displacement=lambda t: 0.0)
    base = RigidPlane("base", lo, [0, 0, 1])
    s = ExplicitSolver(model, [base, top], settings=Settings(damping=seat.damping))
    s.prepare()
    s.run(20 * transit, n_records=20, progress=False)
    return s


def test_a_wall_touching_the_body_does_not_hang_on_the_last_bit_of_the_gap(sphere_arrays):
    """At gap 0 the highest node's spring is open, 1 ulp (1.4e-20 m) into it closed: the servo's
    control mass used to count only the closed springs (K_p dt^2 = 3.4 k_g tau^2 / 4 here), so the
    two walls moved apart from the first step (the force histories differed by 3.3 times the
    force's scale). Now both count the springs the step can close. What remains is the ulp's own
    force, K_p * 1.4e-20 m = 1.6e-13 N, 7e-10 of the force's scale (measured: at most 3e-9);
    1e-7 of each column's scale is far above that and far below the fault."""
    z_top = float(np.max(sphere_arrays[0][:, 2]))
    at, into = _seat(sphere_arrays, 0.0), _seat(sphere_arrays, z_top - np.nextafter(z_top, 0.0))
    for key in ("top_force", "top_disp", "kinetic", "internal", "external"):
        a, b = at.history.array(key), into.history.array(key)
        scale = np.max(np.abs(b))
        assert scale > 0, key
        assert np.max(np.abs(a - b)) <= 1e-7 * scale, (key, np.max(np.abs(a - b)) / scale)
    assert abs(at.energies.residual()) < 1e-2 * at.energies.external
