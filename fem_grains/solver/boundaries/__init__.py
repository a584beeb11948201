"""Boundaries of a scene: rigid platens and walls, servo control, prescribed motion, rigid cores,
symmetry planes and body forces. Each is an :class:`~fem_grains.solver.interaction.Interaction`
(symmetry planes are constraints read by the solver)."""

from fem_grains.solver.boundaries.drivers import BodyForce, RigidCore, RollingPlane, ServoPlane, rotation_matrix, smoothstep
from fem_grains.solver.boundaries.platens import RigidPlane, linear_ramp, smooth_ramp
from fem_grains.solver.boundaries.prescribed import PrescribedMotion
from fem_grains.solver.boundaries.servo import MovingMirrorPlane, ServoControl, ServoWall
from fem_grains.solver.boundaries.symmetry import Symmetry

__all__ = [
    "BodyForce",
    "MovingMirrorPlane",
    "PrescribedMotion",
    "RigidCore",
    "RigidPlane",
    "RollingPlane",
    "ServoControl",
    "ServoPlane",
    "ServoWall",
    "Symmetry",
    "linear_ramp",
    "rotation_matrix",
    "smooth_ramp",
    "smoothstep",
]
