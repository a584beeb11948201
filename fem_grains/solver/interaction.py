"""What the explicit solver needs from anything that adds forces besides the bodies' stiffness.

Rigid platens, deformable-deformable contact, rigid cores and servo-controlled walls are all
:class:`Interaction` objects. Each one adds its nodal forces to the force vector every step and
keeps local (this rank's) energy accumulators, which the solver sums across ranks at checks:

* ``stored``: energy held now in its penalty springs (J),
* ``dissipated``: cumulative frictional dissipation (J),
* ``work``: cumulative work done on the system by its prescribed motion (J).

With these the solver closes the energy balance (Eq. 3-6):
E_K + E_U + sum(stored) + sum(dissipated) + damping = sum(work).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

_ACCUMULATORS = ("stored", "dissipated", "work")


class Interaction:
    """Base class; subclasses override what they need.

    Attributes
    ----------
    name
        Unique label (prefix of its history columns).
    stored, dissipated, work
        Local energy accumulators described in the module docstring.
    state_fields
        Names of the other attributes that change during a run (set by :meth:`attach`, updated
        by :meth:`apply` / :meth:`prescribe`); :meth:`state` and :meth:`load_state` save and
        restore them with the accumulators, so that a resumed run continues bitwise.
    """

    name: str = "interaction"
    state_fields: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.stored = 0.0
        self.dissipated = 0.0
        self.work = 0.0

    def attach(self, solver) -> None:
        """Called once by the solver before the first step (select nodes, size penalties)."""

    def penalty_nodes(self) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.float64]]:
        """Owned local nodes carrying penalty springs and their stiffness (N/m), for the stable
        step and for contact mass scaling. Default: none."""
        return np.zeros(0, np.int32), np.zeros(0)

    def stiffness_action(self, x: npt.NDArray, y: npt.NDArray) -> None:
        """y -= K_c x for all its penalty springs closed (for the stable-step estimate)."""

    def apply(self, u: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Add the forces at time t (displacement u, flat local arrays) to ``f``."""

    def prescribe(self, v: npt.NDArray, f: npt.NDArray, t: float, dt: float) -> None:
        """Before the update from t to t + dt: set the velocity of dofs this interaction drives
        (``f`` is the complete force at t, ghosts accumulated)."""

    def record(self, comm) -> dict[str, float]:
        """Global values for the history at a record step (collective)."""
        return {}

    def n_active(self) -> int:
        """Local number of active contacts (nodes in contact)."""
        return 0

    def state(self) -> dict[str, npt.NDArray | float]:
        """This rank's evolving state, for a checkpoint: the energy accumulators and copies of
        the attributes named in ``state_fields`` (friction history, last positions, servo
        integrators...)."""
        out = {}
        for key in _ACCUMULATORS + self.state_fields:
            val = getattr(self, key)
            out[key] = np.array(val) if isinstance(val, np.ndarray) else val
        return out

    def load_state(self, d: Mapping[str, npt.NDArray | float]) -> None:
        """Restore what :meth:`state` returned, after :meth:`attach` of an identical set-up.

        Raises
        ------
        InputError
            A field missing, or an array whose shape differs from this run's (another mesh or
            another node selection).
        """
        from fem_grains.errors import InputError

        keys = _ACCUMULATORS + self.state_fields
        missing = [k for k in keys if k not in d]
        if missing:
            raise InputError(f"interaction {self.name!r}: the checkpoint lacks its state {missing}")
        for key in keys:
            cur, val = getattr(self, key), np.asarray(d[key])
            if isinstance(cur, np.ndarray):
                if val.shape != cur.shape:
                    raise InputError(f"interaction {self.name!r}: checkpoint state {key!r} has shape {val.shape}, "
                                     f"this run has {cur.shape} (a different mesh or scene?)")
                setattr(self, key, val.astype(cur.dtype, copy=True))
            else:
                if val.shape != ():
                    raise InputError(f"interaction {self.name!r}: checkpoint state {key!r} should be a number, "
                                     f"got shape {val.shape}")
                setattr(self, key, type(cur)(val.item()))
