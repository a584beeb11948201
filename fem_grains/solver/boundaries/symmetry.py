"""Symmetry planes of a model (thesis ch. 4.2.2: the octant of the Hertz sphere).

A plane x_axis = value through which the model is mirrored: the normal displacement component of
every node on it is zero, and forces on the plane are reported for the full model by the cases
that use it. Lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Symmetry:
    """Symmetry plane x_axis = value: the normal displacement component is zero there."""

    axis: int
    value: float = 0.0
    tol: float = 1e-9  # relative to the model size
