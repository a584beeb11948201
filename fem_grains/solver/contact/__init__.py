"""Contact: broad and narrow phase of the contact search, the one penalty law with Coulomb
friction, node-to-surface contact between deformable bodies, rigid analytic surfaces, contact
in the solver (:class:`BodyContact`) and its halo exchange across MPI ranks.

Modules: ``broad_phase`` (spatial hash, body boxes, skin tracker), ``narrow_phase`` (closest
master triangle per slave node and body, pseudo-normal signs), ``penalty`` (the law on one
contact, penalty stiffness, node areas), ``friction`` (Coulomb return mapping), ``rigid``
(planes and cylinders), ``node_to_surface`` (:class:`SurfaceContact`), ``body_contact``,
``halo``.  Closest points on triangles are neutral geometry (:mod:`fem_grains.geometry`); the
name is re-exported here.
"""

from fem_grains.geometry import closest_points_on_triangles
from fem_grains.solver.contact.body_contact import BodyContact
from fem_grains.solver.contact.broad_phase import SkinTracker, body_boxes, candidate_pairs
from fem_grains.solver.contact.friction import coulomb_update, tangential_energy, transport_tangential
from fem_grains.solver.contact.halo import SurfaceHalo
from fem_grains.solver.contact.narrow_phase import body_pair_gaps, nearest_triangles
from fem_grains.solver.contact.node_to_surface import ContactStep, SurfaceContact
from fem_grains.solver.contact.penalty import node_areas, penalty_stiffness
from fem_grains.solver.contact.rigid import (
    RigidContactResult,
    plane_contact_nodes,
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
    "plane_contact_nodes",
    "rigid_cylinder_contact",
    "rigid_plane_contact",
    "tangential_energy",
    "transport_tangential",
]
