"""The interaction protocol (fem_grains.solver.interaction) and the one servo law (ServoControl).

The solver hands interactions a read-only view, calls only the hooks they declare, builds its
free-dof mask from their declared constraints, and lists every collective of a step. The servo
law is checked on a quasi-static plant F = k (d - d_c) - r t (a contact of stiffness k whose
force relaxes at the rate r at a held position: a yielding grain), where its behaviour follows
from the law of fem_grains.solver.boundaries.servo (a critically damped control mass with an
integral of the force error).
"""

import math

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import PrescribedMotion, RigidPlane, ServoControl, ServoPlane
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.interaction import Interaction
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from tests.conftest import box_arrays

L, E, NU, RHO = 1e-3, 1e8, 0.3, 2000.0


def _model(comm=MPI.COMM_SELF):
    x, c = box_arrays(2, L, seed=1)
    mbm = assembly.from_arrays(comm, x, c, np.ones(len(c), np.int32))
    return build_model(mbm, {1: LinearElastic(E, NU, RHO)})


class _Writer(Interaction):
    """Tries to write the solver's arrays through the view."""

    name = "writer"

    def attach(self, view):
        self.view = view


def test_view_is_read_only_and_follows_the_solver():
    w = _Writer()
    solver = ExplicitSolver(_model(), [w, RigidPlane("bottom", (0, 0, 0), (0, 0, 1))], [], Settings())
    for name in ("x0", "u", "v", "mass", "node_body", "cells", "cell_volume"):
        arr = getattr(w.view, name)
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    solver.u.array[3] = 2.5e-9
    assert w.view.u[3] == 2.5e-9  # a view of the solver's own vector, not a copy
    assert w.view.dt is None
    solver.prepare()
    assert w.view.dt == solver.dt and w.view.t == solver.t == 0.0


class _Undeclared(Interaction):
    name = "undeclared"

    def apply(self, u, f, t, dt):
        pass


class _Unimplemented(Interaction):
    name = "unimplemented"
    hooks = ("apply", "record")

    def apply(self, u, f, t, dt):
        pass


def test_hooks_must_match_the_overridden_methods():
    with pytest.raises(InputError, match=r"declares hooks \[\] but implements \['apply'\]"):
        ExplicitSolver(_model(), [_Undeclared()])
    with pytest.raises(InputError, match=r"declares hooks \['apply', 'record'\] but implements \['apply'\]"):
        ExplicitSolver(_model(), [_Unimplemented()])


def test_constraints_build_free_and_may_not_overlap():
    top = lambda x: x[:, 2] > L * (1 - 1e-9)  # noqa: E731
    a = PrescribedMotion("a", top, lambda t: np.zeros(3), components=(2,))
    solver = ExplicitSolver(_model(), [a], [], Settings())
    free = solver.free.reshape(-1, 3)[: solver.model.n_owned]
    x0 = solver.model.x0.reshape(-1, 3)[: solver.model.n_owned]
    assert np.array_equal(free[:, 2] == 0, top(x0)) and np.all(free[:, :2] == 1)
    b = PrescribedMotion("b", top, lambda t: np.zeros(3), components=(1, 2))
    with pytest.raises(InputError, match="prescribe the same dofs"):
        ExplicitSolver(_model(), [a, b], [], Settings())


def test_step_collectives_are_listed_in_order():
    servo = ServoPlane("top", (0, 0, L), (0, 0, -1), approach=1e-6, t_approach=1e-6, normal_force=1.0,
                       k_servo=E * L, tau=1e-6)
    solver = ExplicitSolver(_model(), [RigidPlane("bottom", (0, 0, 0), (0, 0, 1)), servo, BodyContact("contact")])
    got = solver.step_collectives()
    assert got[0].startswith("forward scatter") and got[-1].startswith("reverse scatter")
    # the contact: the halo's positions (with the rebuild flags: no reduction of their own) and forces
    assert [c.split(":")[0] for c in got[1:-1]] == ["top", "contact", "contact"]


def _servo_run(k_true, k_servo, r, tau=1.0, dt=1e-3, t_end=40.0, F_t=95.0, F0=20.0, t_drift=5.0,
               integral=True):
    """Discrete loop on the plant F = k_true d - r (t - t_drift)+ : an approach under displacement
    control has brought the force to F0 (the servo has observed it), then the servo holds F_t,
    the force relaxing at the rate r from t_drift on (the twist of a yielding grain). The force
    is measured at the previous step, as in the boundaries. Returns times and forces."""
    sv = ServoControl(lambda t: F_t, None, k_servo, tau, t_check=0.0)
    for d in np.linspace(0.0, F0 / k_true, 50):  # the approach
        sv.observe(k_true * d if d > 0 else 1e-12, d)
    d, F, ts, fs = F0 / k_true, F0, [], []
    n = int(t_end / dt)
    for i in range(n):
        t = i * dt
        dd, _ = sv.step(F, t, dt)
        if not integral:
            sv.integral = 0.0
        d += dd
        F = k_true * d - r * max(t + dt - t_drift, 0.0)
        sv.observe(F, d)
        ts.append(t + dt)
        fs.append(F)
    return np.array(ts), np.array(fs)


def test_servo_holds_the_target_of_a_yielding_contact():
    F_t, tau, r = 95.0, 1.0, 10.0  # the force relaxes by 10 N per tau at a held position
    # exact gain: the control mass is critically damped with time constant tau, the integral
    # (from 2 tau on) takes up the relaxation that starts at 5 tau: within 1e-3 of F* 25 tau later
    t, F = _servo_run(k_true=1e6, k_servo=1e6, r=r, tau=tau, F_t=F_t)
    assert np.max(np.abs(F[t > 30 * tau] / F_t - 1)) < 1e-3
    assert np.max(F) < 1.05 * F_t  # no wind-up overshoot from the first transient
    # without the integral the law lags behind the relaxation by about r tau (the old
    # proportional servo's failure)
    t, F = _servo_run(k_true=1e6, k_servo=1e6, r=r, tau=tau, F_t=F_t, integral=False)
    assert F[-1] < F_t - 0.5 * r * tau
    # an elastic estimate 7 times the yielding contact's stiffness: the measured secant of the
    # loading envelope lowers the gain to 1.5 k_true (underdamped by that factor), and the
    # target is held within the 1 % 20 tau after the relaxation starts
    t, F = _servo_run(k_true=1e6, k_servo=7e6, r=r, tau=tau, F_t=F_t)
    assert np.max(np.abs(F[t > 25 * tau] / F_t - 1)) < 1e-2


def test_servo_speed_bound_and_no_windup():
    sv = ServoControl(lambda t: 1.0, None, 1.0, 1.0, max_speed=1e-3, t_check=0.0)
    dd, target = sv.step(0.99, 0.0, 1.0)  # within 25 % of the target, but clipped by the speed bound
    assert target == 1.0 and dd == pytest.approx(1e-3) and sv.integral == 0.0
    dd, _ = sv.step(0.0, 1.0, 1e-3)  # far from the target: no integration either
    assert sv.integral == 0.0
    with pytest.raises(InputError, match="> 0"):
        ServoControl(lambda t: 0.0, None, 1.0, 1.0, t_check=0.0)
    assert math.isinf(sv.k_secant)
