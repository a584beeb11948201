"""Contact: closest points and broad phase (geometry), the node-to-surface penalty law with
Coulomb friction, rigid surfaces, contact between deformable bodies in the solver and its halo
exchange across MPI ranks."""

from fem_grains.solver.contact.body_contact import BodyContact
from fem_grains.solver.contact.friction import coulomb_update, tangential_energy, transport_tangential
from fem_grains.solver.contact.geometry import (
    SkinTracker,
    body_boxes,
    body_pair_gaps,
    candidate_pairs,
    closest_points_on_triangles,
    nearest_triangles,
)
from fem_grains.solver.contact.halo import SurfaceHalo
from fem_grains.solver.contact.node_to_surface import (
    ContactStep,
    RigidContactResult,
    SurfaceContact,
    node_areas,
    penalty_stiffness,
    rigid_cylinder_contact,
    rigid_plane_contact,
)

__all__ = [
    "BodyContact",
    "ContactStep",
    "RigidContactResult",
    "SkinTracker",
    "SurfaceContact",
    "SurfaceHalo",
    "body_boxes",
    "body_pair_gaps",
    "candidate_pairs",
    "closest_points_on_triangles",
    "coulomb_update",
    "nearest_triangles",
    "node_areas",
    "penalty_stiffness",
    "rigid_cylinder_contact",
    "rigid_plane_contact",
    "tangential_energy",
    "transport_tangential",
]
