"""Platen motion that holds the sample's kinetic energy at a set fraction of the work done on it.

Why (measured on the default scene, 43 grains, ``ramp = "quasi_static"``, 700 transit times):
a sample that follows its platen quasi-statically at the speed ``v`` carries the kinetic energy
of its own velocity field, linear over the height (the oedometer's affine field),

    E_K ~ m v^2 / 6                                               (m the sample's mass),

so ``E_K / E_U ~ m v^2 / (6 E_U)``. With ``E_U ~ M_s eps^2 A H / 2`` (``M_s`` the packing's
secant constrained modulus) and ``v = eps_dot H`` this is ``(1/3) (T_p / t_eps)^2``:
``T_p = H sqrt(rho_b / M_s)`` is the *packing's* transit time and ``t_eps = eps / eps_dot``.
A packing of grains is far softer than its solid (the default sample: ``M_s`` 8 GPa at the
seated state, 1.6 GPa at eps = 0.0023 once the contacts yield, 0.6 GPa at 0.05, against
106 GPa for quartz), so ``T_p`` is 3 to 11 solid transit times ``H / c_d`` and grows with the
strain; an exponential ramp of a fixed time constant (25 ``H / c_d``) therefore ends with
``E_K / E_U = (T_p / tau)^2 / 3`` = 0.022 at its switch (eps = 0.003) and 0.029 just after it,
while at the end of the loading the ratio is 40 x below the bound (2.6e-4): too fast early,
too slow late.

The law here makes the platen as fast as the bound allows, from the work actually done:

    v = min(v_c, sqrt(6 R W / m)),    W = W_0 + int F dd,          (Eq. [this module] 1)

``R`` the target ratio (``loading.kinetic_ratio``), ``F`` the platen's measured compressive force
(the servo wall's per-step reduction, the same on every rank), ``W_0`` the internal energy of the
seated sample and ``v_c`` the cap (the constant speed of the scene's ``transit_times``:
``v_c = distance / (transit_times * H / c_d)``). In a linear range it is an exponential ramp of
time constant ``T_p / sqrt(3 R)`` set by the sample's own stiffness; where the packing softens
it slows down, where it stiffens it speeds up. Its acceleration ``dv/dt = 3 R F / m`` is
continuous (no stop wave) and the switch to ``v_c`` only drops it by ``3 R F / m`` (a velocity
disturbance of ``3 R F / (m omega_1)``, ~3 % of ``v_c`` on the default scene: 1e-3 of ``E_K``).
The speed starts from rest (a smoothstep in speed over ``t_start``: no start wave). Once ``v_c``
is reached, or once the remaining travel is what a deceleration from the current
speed needs, the rest of the motion is explicit (constant speed, then a constant deceleration
over ``t_dec`` to rest at ``distance``) and its end time is known: :attr:`t_end`.

The measured ``E_K`` exceeds the affine ``m v^2 / 6`` by up to ~1.3 x while the contacts yield
(grains sliding and rotating) and ``E_U`` (the solver's internal energy) leaves out the friction
work that ``W`` contains (~10 %), so ``R`` is set below the quasi-static bound (default 0.005
for the bound 0.01). SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fem_grains.errors import InputError

__all__ = ["KineticBoundRamp"]


class KineticBoundRamp:
    """The platen motion of the module docstring (stateful: it integrates its own work).

    Parameters
    ----------
    direction
        Direction of motion (3,), normalised here.
    distance
        Travel to reach, m (> 0).
    speed
        Cap speed ``v_c``, m/s (> 0).
    ratio
        Target ``E_K / E_U`` of the affine field, ``R`` (0 < R < 1).
    mass
        The sample's mass ``m``, kg.
    work0
        ``W_0``: the seated sample's internal energy, J (> 0).
    force
        ``force() -> float``: the platen's compressive force at the previous step, N (the same
        on every rank).
    t_dec
        Duration of the final deceleration, s (shortened when less travel is left).
    t_max
        Longest loading, s: a sample that does not stiffen (no force builds up) is an error, not
        an endless run.
    t_start
        The speed rises from rest to the law's over this time, s (a smoothstep: the acceleration
        is continuous, so no start wave).

    Attributes
    ----------
    t_end
        End of the motion (s from its start), NaN while the energy-bound phase lasts.
    t_switch, d_switch, v_switch
        End of the energy-bound phase: time (s), travel (m), speed (m/s); NaN before.
    """

    #: The evolving state (a checkpoint holds it; its first four entries are finite once stepped).
    STATE = ("t", "d", "v", "work", "t_switch", "d_switch", "v_switch", "t_const_end", "t_end", "t_dec", "W0")

    def __init__(self, direction, distance: float, speed: float, ratio: float, mass: float, work0: float,
                 force: Callable[[], float], t_dec: float, t_max: float, t_start: float = 0.0):
        n = np.asarray(direction, dtype=np.float64).reshape(3)
        for name, v in (("distance", distance), ("speed", speed), ("mass", mass), ("work0", work0),
                        ("t_dec", t_dec), ("t_max", t_max)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"kinetic-bound ramp: {name} must be finite and > 0, got {v}")
        if not (math.isfinite(t_start) and t_start >= 0):
            raise InputError(f"kinetic-bound ramp: t_start must be finite and >= 0, got {t_start}")
        if not (0.0 < ratio < 1.0):
            raise InputError(f"kinetic-bound ramp: ratio (loading.kinetic_ratio) must be in (0, 1), got {ratio}")
        self.n = n / np.linalg.norm(n)
        self.D, self.v_c, self.R, self.m, self.W0 = float(distance), float(speed), float(ratio), float(mass), float(work0)
        self.force, self.t_max, self.t_start = force, float(t_max), float(t_start)
        self.t = self.d = self.work = 0.0
        self.v = self._v_energy()
        self.t_switch = self.d_switch = self.v_switch = self.t_const_end = self.t_end = math.nan
        self.t_dec = float(t_dec)

    # -- state (checkpointed by the owning platen)
    @property
    def state(self) -> np.ndarray:
        return np.array([getattr(self, k) for k in self.STATE], dtype=np.float64)

    @state.setter
    def state(self, value) -> None:
        for k, x in zip(self.STATE, np.asarray(value, dtype=np.float64)):
            setattr(self, k, float(x))

    @property
    def planned(self) -> bool:
        """True once the motion to the end is explicit (:attr:`t_end` known)."""
        return math.isfinite(self.t_end)

    @property
    def reads_force(self) -> bool:
        """True while the next step reads the platen's measured force (until the plan is explicit):
        the platen keeps its per-step force reduction only that long."""
        return not self.planned

    def _v_energy(self) -> float:
        return math.sqrt(6.0 * self.R * max(self.W0 + self.work, 0.0) / self.m)

    def _plan(self) -> None:
        """From (t, d, v): constant speed, then a constant deceleration to rest at D."""
        ts, ds, vs = self.t, self.d, max(self.v, 1e-300)
        t_dec = min(self.t_dec, 2.0 * max(self.D - ds, 0.0) / vs)
        self.t_switch, self.d_switch, self.v_switch, self.t_dec = ts, ds, vs, t_dec
        self.t_const_end = ts + (self.D - ds) / vs - 0.5 * t_dec
        self.t_end = self.t_const_end + t_dec

    def _planned_position(self, t: float) -> float:
        ts, ds, vs, te = self.t_switch, self.d_switch, self.v_switch, self.t_const_end
        if t <= te:
            return ds + vs * (t - ts)
        s = min(t, self.t_end) - te
        dec = 0.5 * vs / self.t_dec * s * s if self.t_dec > 0 else 0.0
        return min(ds + vs * (te - ts) + vs * s - dec, self.D)

    def advance_to(self, t: float) -> float:
        """The travel (m) at time ``t`` (s from the start of the motion). A later time steps the
        energy-bound law on from the last one with the force measured there (one call per
        solver step); an earlier or equal time answers the travel without changing the state."""
        if t <= 0.0:
            return 0.0
        if self.planned:
            return self._planned_position(t)
        if t <= self.t:
            return self.d
        if t > self.t_max:
            raise InputError(f"loading (ramp = \"kinetic_bound\"): the platen travelled {self.d:.3g} m of "
                             f"{self.D:.3g} m in {self.t_max:.3g} s and the work done on the sample ({self.W0 + self.work:.3g} J) "
                             "still allows no faster loading: the sample carries no load (check the walls and "
                             "the seating) or raise loading.kinetic_ratio")
        v_e = self._v_energy()
        x = min(t / self.t_start, 1.0) if self.t_start > 0 else 1.0
        v = min(v_e, self.v_c) * x * x * (3.0 - 2.0 * x)  # smoothstep start in speed: no start wave
        if (v_e >= self.v_c and x >= 1.0) or self.d + 0.5 * v * self.t_dec >= self.D:
            self.v = v
            self._plan()
            return self._planned_position(t)
        d_new = self.d + v * (t - self.t)
        self.work += max(float(self.force()), 0.0) * (d_new - self.d)
        self.t, self.d, self.v = float(t), d_new, v
        return d_new

    def __call__(self, t: float) -> np.ndarray:
        """The platen's displacement vector at ``t`` (m)."""
        return self.advance_to(float(t)) * self.n

    def info(self) -> dict:
        """The ramp's figures for ``summary.json`` (seating.loading_ramp)."""
        return {"kind": "kinetic_bound", "kinetic_ratio": self.R, "mass_kg": self.m, "work0_J": self.W0,
                "cap_speed_m_per_s": self.v_c, "switch_s": self.t_switch, "switch_m": self.d_switch,
                "speed_m_per_s": self.v_switch, "deceleration_s": self.t_dec, "end_s": self.t_end,
                "work_at_switch_J": self.W0 + self.work}
