"""Strain-free initial adjustment: the meshed grains seated on the contacts the image shows.

Meshing smooths each grain's indicator and lets the surfaces recede at the image's contacts
(``MeshParams.contact_shrink``) so that no two meshes overlap; that leaves a gap of a fraction
of a voxel at every contact, and a sample loaded from there first closes the gaps, rattling,
and then loads a rearranged fabric, not the imaged one. Explicit codes offer a strain-free
adjustment of initial gaps and overclosures for this: before the first step the slave nodes of
a contact are moved onto the master surface *in the reference configuration* (the nodes'
coordinates change, no displacement and hence no strain or stress is created).

:func:`seat_image_contacts` does it for every contact of the image's contact list
(:func:`fem_grains.imaging.contacts.find_contacts`, the list ``image analyze`` writes): for a
contact between grains ``a < b`` the slave is ``a``; its surface nodes within
``sqrt(A / pi) + 2`` voxels of the contact centre (``A`` the contact's area) whose signed
distance ``d`` to the surface of ``b`` (closest point on its triangles,
:func:`fem_grains.geometry.closest_points_on_triangles`) is a gap up to the tolerance
(``0 <= d <= tolerance``) or any overlap (``d < 0``; one deeper than a voxel is an error) are
moved to that closest point. Then the master's nodes there that the seated slave surface still
overlaps (a chord of the curved master cuts into it) are moved onto the slave's surface. Nodes
of pairs the image does not list, and gaps wider than the tolerance, stay as they are. A
tolerance above one voxel is refused: the image cannot say where a surface lies to better than
a voxel, so a larger move would invent contacts the image does not show. A later contact's
pass can move a surface that an earlier pass seated a node on; up to three sweeps over the
adjusted contacts then put every node that overlaps its neighbour back onto its surface
(without them a 0.9-voxel tolerance left overlaps of up to 0.11 voxel on the default scene,
which the contact refuses as initial interpenetrations).

Checks after the move: no tetrahedron may invert (its signed volume stays > 0), and each
grain's volume change ``|V' - V| / V`` is reported against the meshing tolerance, the volume
of a layer of the chord tolerance over the grain's surface, ``chord_tol * v * S / V``
(:class:`~fem_grains.meshing.from_labels.MeshParams`). SI units (m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from fem_grains.errors import InputError
from fem_grains.meshing.overlap import closest_on_surface

__all__ = ["seat_image_contacts", "MAX_TOLERANCE_VOXELS"]

#: Largest adjustment tolerance accepted, voxels (the image's resolution).
MAX_TOLERANCE_VOXELS = 1.0
_CLEAN_SWEEPS = 3


def _volumes(x: npt.NDArray, cells: npt.NDArray) -> npt.NDArray[np.float64]:
    """Signed volumes of tetrahedra (positive for the positively oriented cells of the meshes)."""
    a, b, c, d = (x[cells[:, k]] for k in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def _surface_area(x: npt.NDArray, tris: npt.NDArray) -> float:
    return float(0.5 * np.linalg.norm(np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]]),
                                      axis=1).sum())


def _check_overlap(dist: npt.NDArray, a: int, b: int, v: float) -> None:
    if len(dist) and dist.min() < -MAX_TOLERANCE_VOXELS * v:
        raise InputError(f"initial adjustment: grain {a} overlaps grain {b} by {-dist.min() / v:.2f} voxel at their "
                         f"image contact: closing it would move nodes by more than {MAX_TOLERANCE_VOXELS:g} voxel "
                         "(meshing.contact_shrink too small for this image?)")


def seat_image_contacts(grains: list, contacts, voxel_size: float, tolerance_vox: float = 1.0,
                        chord_tol_vox: float = 0.15) -> tuple[list, dict]:
    """Move the slave surface nodes of every image contact onto the neighbouring grain's surface.

    Parameters
    ----------
    grains
        :class:`~fem_grains.meshing.from_labels.GrainMesh` list (node coordinates in the mesh
        frame: array axis k is coordinate k, metres).
    contacts
        :class:`~fem_grains.imaging.contacts.Contacts` of the labelled volume the grains were
        meshed from (its ``point`` is ``(x, y, z)`` with voxel ``[k, j, i]`` at ``(i, j, k) v``).
    voxel_size
        Voxel edge (m).
    tolerance_vox
        Largest gap closed, voxels (0 < tolerance <= 1); overlaps are closed up to a voxel.
    chord_tol_vox
        The meshing's chord tolerance (voxels), for the volume tolerance.

    Returns
    -------
    list, dict
        The grains with adjusted node coordinates (new objects; the input is not changed) and a
        report: ``nodes_moved``, ``max_move_voxels``, ``max_grain_volume_change`` (relative),
        ``volume_tolerance`` (the smallest per-grain meshing tolerance, relative),
        ``grain_volume_change`` ({label: relative change}), ``contacts_adjusted`` (image
        contacts with at least one node moved), ``n_image_contacts``, ``contacts_unmeshed``
        (a grain of the pair was not meshed), ``tolerance_voxels``.

    Raises
    ------
    InputError
        A tolerance outside (0, 1] voxel, an empty contact list, or a move that would invert a
        tetrahedron.
    """
    v = float(voxel_size)
    if not (math.isfinite(tolerance_vox) and 0.0 < tolerance_vox <= MAX_TOLERANCE_VOXELS):
        raise InputError(f"initial adjustment: tolerance {tolerance_vox!r} voxel would move nodes by more than a "
                         f"voxel or not at all; give 0 < tolerance <= {MAX_TOLERANCE_VOXELS:g} voxel")
    if len(contacts) == 0:
        raise InputError("initial adjustment: the image has no contacts between grains: nothing holds the sample "
                         "together (check the segmentation, or the image: grains that do not touch)")
    tol = tolerance_vox * v
    by_label = {int(g.label): g for g in grains}
    x_new = {lab: g.x.copy() for lab, g in by_label.items()}
    moved = {lab: np.zeros(len(g.x), bool) for lab, g in by_label.items()}
    move = {lab: np.zeros(len(g.x)) for lab, g in by_label.items()}
    surf = {lab: np.unique(g.tris) for lab, g in by_label.items()}
    trees = {}
    n_adjusted = n_unmeshed = 0
    seated = []  # (a, b, centre, radius) of the contacts adjusted, for the clean-up sweeps
    centres = np.asarray(contacts.point, dtype=np.float64)[:, ::-1]  # (x, y, z) of the image -> mesh frame
    for k in range(len(contacts)):
        a, b = int(contacts.a[k]), int(contacts.b[k])
        if a not in by_label or b not in by_label:
            n_unmeshed += 1
            continue
        ga, gb = by_label[a], by_label[b]
        if a not in trees:
            trees[a] = cKDTree(ga.x[surf[a]])
        radius = math.sqrt(max(float(contacts.area_m2[k]), 0.0) / math.pi) + 2.0 * v
        near = surf[a][trees[a].query_ball_point(centres[k], radius)]
        near = near[~moved[a][near]]  # a node already seated on another contact keeps that seat
        if len(near) == 0:
            continue
        closest, dist = closest_on_surface(x_new[a][near], x_new[b], gb.tris)
        _check_overlap(dist, a, b, v)
        ok = dist <= tol  # gaps up to the tolerance, and every overlap (up to a voxel)
        if not ok.any():
            continue
        sel = near[ok]
        x_new[a][sel] = closest[ok]
        moved[a][sel] = True
        move[a][sel] = np.abs(dist[ok])
        n_adjusted += 1
        # the master's nodes that the seated slave surface now overlaps (a chord of a curved
        # master cuts into it; a master node inside the slave): onto the slave's surface
        if b not in trees:
            trees[b] = cKDTree(gb.x[surf[b]])
        near_b = surf[b][trees[b].query_ball_point(centres[k], radius)]
        near_b = near_b[~moved[b][near_b]]
        if len(near_b):
            cb, db = closest_on_surface(x_new[b][near_b], x_new[a], ga.tris)
            _check_overlap(db, b, a, v)
            inside = db < 0.0
            x_new[b][near_b[inside]] = cb[inside]
            moved[b][near_b[inside]] = True
            move[b][near_b[inside]] = -db[inside]
        seated.append((a, b, centres[k], radius))
    # a later contact's pass can move a surface that an earlier pass seated a node on (a grain
    # with several image contacts): sweep the seated contacts again, both ways, and put every
    # node that now overlaps the neighbour back onto its surface (measured on the default scene
    # at a 0.9-voxel tolerance: overlaps of up to 0.11 voxel after the passes, 1e-8 voxel after
    # three sweeps; the contact refuses an initial overlap beyond 1e-3 of a mean edge)
    for _ in range(_CLEAN_SWEEPS):
        n_fixed = 0
        for a, b, c, radius in seated:
            for p, q in ((a, b), (b, a)):
                near = surf[p][trees[p].query_ball_point(c, radius)]
                if len(near) == 0:
                    continue
                cq, dq = closest_on_surface(x_new[p][near], x_new[q], by_label[q].tris)
                _check_overlap(dq, p, q, v)
                inside = dq < 0.0
                x_new[p][near[inside]] = cq[inside]
                moved[p][near[inside]] = True
                n_fixed += int(inside.sum())
        if n_fixed == 0:
            break
    for lab, g in by_label.items():  # the move of each node from its meshed position
        move[lab] = np.linalg.norm(x_new[lab] - g.x, axis=1)
    out, change, limit = [], {}, {}
    for g in grains:
        lab = int(g.label)
        vol0, vol1 = _volumes(g.x, g.cells), _volumes(x_new[lab], g.cells)
        if np.any(vol1 <= 0.0):
            bad = int(np.count_nonzero(vol1 <= 0.0))
            raise InputError(f"initial adjustment: grain {lab}: moving its contact nodes by up to "
                             f"{move[lab].max() / v:.2f} voxel would invert {bad} tetrahedra; lower the tolerance "
                             "or refine the mesh near the contacts (meshing.size_min)")
        V0 = float(vol0.sum())
        change[lab] = abs(float(vol1.sum()) - V0) / V0
        limit[lab] = chord_tol_vox * v * _surface_area(g.x, g.tris) / V0
        out.append(dataclasses.replace(g, x=x_new[lab]) if moved[lab].any() else g)
    n_moved = int(sum(int(m.sum()) for m in moved.values()))
    report = {
        "nodes_moved": n_moved,
        "max_move_voxels": float(max((m.max() for m in move.values() if len(m)), default=0.0)) / v,
        "max_grain_volume_change": float(max(change.values(), default=0.0)),
        "volume_tolerance": float(min(limit.values(), default=0.0)),
        "grain_volume_change": {str(k): float(c) for k, c in change.items()},
        "n_image_contacts": int(len(contacts)),
        "contacts_adjusted": int(n_adjusted),
        "contacts_unmeshed": int(n_unmeshed),
        "tolerance_voxels": float(tolerance_vox),
    }
    return out, report
