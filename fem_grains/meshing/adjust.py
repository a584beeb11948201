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

__all__ = ["seat_image_contacts", "MAX_TOLERANCE_VOXELS", "seat_on_walls", "adjustment_change"]

#: Largest adjustment tolerance accepted, voxels (the image's resolution).
MAX_TOLERANCE_VOXELS = 1.0
_CLEAN_SWEEPS = 3


def _volume_change(g, x_new: np.ndarray, v: float, chord_tol_vox: float, what: str, hint: str) -> tuple[float, float]:
    """Relative volume change of grain ``g`` moved to ``x_new`` and its meshing tolerance (the chord
    tolerance times the surface over the volume); an InputError, naming ``what`` and ``hint``, when
    the move inverts a tetrahedron."""
    vol0, vol1 = _volumes(g.x, g.cells), _volumes(x_new, g.cells)
    if np.any(vol1 <= 0.0):
        raise InputError(f"{what} would invert {int(np.count_nonzero(vol1 <= 0.0))} tetrahedra; {hint}")
    V0 = float(vol0.sum())
    return abs(float(vol1.sum()) - V0) / V0, chord_tol_vox * v * _surface_area(g.x, g.tris) / V0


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


def _close_overlaps(by_label: dict, x_new: dict, moved: dict, surf: dict, trees: dict, seated: list,
                    v: float) -> None:
    """Up to ``_CLEAN_SWEEPS`` sweeps over ``seated`` ((a, b, centre, radius): the surface nodes
    within the radius, ``trees`` of the meshed positions; centre None: the whole surfaces, the
    nodes of one grain inside the other's bounding box, an overlap up to a voxel), both ways:
    every node that overlaps the neighbour is put back onto its surface (in place)."""
    for _ in range(_CLEAN_SWEEPS):
        n_fixed = 0
        for a, b, c, radius in seated:
            for p, q in ((a, b), (b, a)):
                if c is None:
                    xs = x_new[p][surf[p]]
                    lo, hi = x_new[q][surf[q]].min(axis=0), x_new[q][surf[q]].max(axis=0)
                    near = surf[p][np.all((xs >= lo) & (xs <= hi), axis=1)]
                else:
                    near = surf[p][trees[p].query_ball_point(c, radius)]
                if len(near) == 0:
                    continue
                cq, dq = closest_on_surface(x_new[p][near], x_new[q], by_label[q].tris)
                if c is None:  # far from the contact a deeper "overlap" is no seat to close
                    inside = (dq < 0.0) & (dq >= -MAX_TOLERANCE_VOXELS * v)
                else:
                    _check_overlap(dq, p, q, v)
                    inside = dq < 0.0
                x_new[p][near[inside]] = cq[inside]
                moved[p][near[inside]] = True
                n_fixed += int(inside.sum())
        if n_fixed == 0:
            break


def seat_image_contacts(grains: list, contacts, voxel_size: float, tolerance_vox: float = 1.0,
                        chord_tol_vox: float = 0.15, relative: bool = False) -> tuple[list, dict]:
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
    relative
        Measure the tolerance from each contact's own smallest gap ``d_min`` (its slave nodes
        near the contact): the nodes with ``d <= max(d_min, 0) + tolerance`` move, but never by
        more than :data:`MAX_TOLERANCE_VOXELS` (a contact with ``d_min`` above it stays open).
        This closes the small image contacts (radius below the mesh's ``size_min``) whose
        smoothed surfaces recede by more than the tolerance, moving only the few nodes nearest
        the contact, while a contact already touching moves its nodes up to the tolerance as
        without it.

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
        limit = tol
        if relative:  # from this contact's own smallest gap, a node moving a voxel at most
            limit = min(max(float(dist.min()), 0.0) + tol, MAX_TOLERANCE_VOXELS * v)
        ok = dist <= limit  # gaps up to the tolerance, and every overlap (up to a voxel)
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
    _close_overlaps(by_label, x_new, moved, surf, trees, seated, v)
    # the whole surfaces of every image pair: an overlap just outside a contact's radius (a
    # patch cut by the image border, whose centroid is off the patch, or a master chord of the
    # seated surface) is closed too (the shipped oedometer scene: one node of grain 8, 9.1
    # voxels from the centre of its contact with grain 2 (radius 8.8), 0.057 voxel inside it)
    pairs = sorted({(int(a), int(b)) for a, b in zip(contacts.a, contacts.b) if a in by_label and b in by_label})
    _close_overlaps(by_label, x_new, moved, surf, trees, [(a, b, None, None) for a, b in pairs], v)
    for lab, g in by_label.items():  # the move of each node from its meshed position
        move[lab] = np.linalg.norm(x_new[lab] - g.x, axis=1)
    out, change, limit = [], {}, {}
    for g in grains:
        lab = int(g.label)
        change[lab], limit[lab] = _volume_change(
            g, x_new[lab], v, chord_tol_vox,
            f"initial adjustment: grain {lab}: moving its contact nodes by up to {move[lab].max() / v:.2f} voxel",
            "lower the tolerance or refine the mesh near the contacts (meshing.size_min)")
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
        "relative": bool(relative),
    }
    return out, report


#: Margin (voxels) around a grain's patch on the image border within which its nodes may be
#: seated on the wall (as the ``+ 2`` voxels of the radius at a grain contact).
_WALL_PATCH_MARGIN = 2.0


def seat_on_walls(grains: list, labels: npt.ArrayLike, voxel_size: float, tolerance_vox: float = 0.5,
                  chord_tol_vox: float = 0.15, relative: bool = False) -> tuple[list, dict]:
    """Move the surface nodes of the grains the image border cuts onto the border's planes.

    The walls of the sample box stand on the image's faces (``[0, shape * v]``, as
    :func:`~fem_grains.meshing.from_labels.sample_walls` puts them), and a grain whose voxels
    lie on a face touches that wall in the image: the grain-wall contacts of a cropped sample
    are the specimen ring's contacts in the laboratory. Meshing pins the surface to the face
    where a grain meets it over an area, but a grain that only grazes it (a patch of a few
    voxels) is smoothed off the wall like a small grain contact. Here, in the reference
    configuration (no strain), each such grain's surface nodes that lie within
    ``tolerance_vox`` of the face and over its patch on the face (grown by
    ``_WALL_PATCH_MARGIN`` voxels) are projected onto the face; a node already beyond the face
    (it cannot be: meshing clamps them) is projected too. Nodes of grains that do not reach the
    face, and gaps wider than the tolerance, stay (a sphere packing's platens and wall:
    :mod:`fem_grains.meshing.seat_packing`); a node seated on one face is not moved to
    another (a grain in a corner), so no node moves more than the tolerance (or a voxel).

    Parameters
    ----------
    grains
        :class:`~fem_grains.meshing.from_labels.GrainMesh` list (mesh frame: array axis k is
        coordinate k, metres).
    labels
        The labelled volume the grains were meshed from (its border faces hold the patches).
    voxel_size
        Voxel edge (m).
    tolerance_vox
        Largest gap closed, voxels (0 < tolerance <= 1).
    chord_tol_vox
        The meshing's chord tolerance (voxels), for the volume tolerance.
    relative
        As in :func:`seat_image_contacts`: the tolerance counts from the grain's own smallest
        gap to the face over its patch, a node moving a voxel at most.

    Returns
    -------
    list, dict
        The grains (new objects where nodes moved) and a report: ``nodes_moved``,
        ``max_move_voxels``, ``max_grain_volume_change``, ``volume_tolerance``,
        ``image_wall_contacts`` (grain-face pairs of the image, meshed grains),
        ``wall_contacts_adjusted`` (of those, the ones with a node moved), ``per_wall``
        ({face: [image grains, adjusted]}), ``tolerance_voxels``.

    Raises
    ------
    InputError
        A tolerance outside (0, 1] voxel, labels that are not a 3-D array, or a move that
        would invert a tetrahedron.
    """
    from scipy import ndimage as ndi

    v = float(voxel_size)
    if not (math.isfinite(tolerance_vox) and 0.0 < tolerance_vox <= MAX_TOLERANCE_VOXELS):
        raise InputError(f"wall adjustment: tolerance {tolerance_vox!r} voxel would move nodes by more than a "
                         f"voxel or not at all; give 0 < tolerance <= {MAX_TOLERANCE_VOXELS:g} voxel")
    lab = np.asarray(labels)
    if lab.ndim != 3:
        raise InputError(f"wall adjustment: labels must be a 3-D array, got shape {lab.shape}")
    tol = tolerance_vox * v
    hi = np.asarray(lab.shape, dtype=np.float64) * v
    by_label = {int(g.label): g for g in grains}
    x_new = {k: g.x.copy() for k, g in by_label.items()}
    surf = {k: np.unique(g.tris) for k, g in by_label.items()}
    names = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")
    per_wall, n_pairs, n_adjusted = {}, 0, 0
    seated = {k: np.zeros(len(g.x), bool) for k, g in by_label.items()}  # one wall per node (a corner)
    for a in range(3):
        others = [k for k in range(3) if k != a]
        for side in (0, 1):
            face = np.take(lab, 0 if side == 0 else -1, axis=a)
            plane = 0.0 if side == 0 else float(hi[a])
            present = [int(g) for g in np.unique(face[face > 0]) if int(g) in by_label]
            adjusted = 0
            for g in present:
                patch = ndi.distance_transform_edt(face != g) <= _WALL_PATCH_MARGIN
                nodes = surf[g]
                xs = x_new[g][nodes]
                gap = xs[:, a] - plane if side == 0 else plane - xs[:, a]
                ij = np.clip(np.floor(xs[:, others] / v).astype(np.int64), 0, np.asarray(face.shape) - 1)
                over = patch[ij[:, 0], ij[:, 1]]
                if not over.any():
                    continue
                limit = tol
                if relative:
                    limit = min(max(float(gap[over].min()), 0.0) + tol, MAX_TOLERANCE_VOXELS * v)
                sel = nodes[(gap <= limit) & over & (gap != 0.0) & ~seated[g][nodes]]
                if len(sel):
                    x_new[g][sel, a] = plane
                    seated[g][sel] = True
                    adjusted += 1
            per_wall[names[2 * a + side]] = [len(present), adjusted]
            n_pairs += len(present)
            n_adjusted += adjusted
    out, change, limit, n_moved, max_move = [], {}, {}, 0, 0.0
    for g in grains:
        lab_g = int(g.label)
        d = np.linalg.norm(x_new[lab_g] - g.x, axis=1)
        change[lab_g], limit[lab_g] = _volume_change(
            g, x_new[lab_g], v, chord_tol_vox,
            f"wall adjustment: grain {lab_g}: moving its nodes onto the wall by up to {d.max() / v:.2f} voxel",
            "lower meshing.adjust_tolerance or refine the mesh (meshing.size_min)")
        n_moved += int(np.count_nonzero(d > 0.0))
        max_move = max(max_move, float(d.max()) if len(d) else 0.0)
        out.append(dataclasses.replace(g, x=x_new[lab_g]) if np.any(d > 0.0) else g)
    report = {
        "nodes_moved": n_moved,
        "max_move_voxels": max_move / v,
        "max_grain_volume_change": float(max(change.values(), default=0.0)),
        "volume_tolerance": float(min(limit.values(), default=0.0)),
        "image_wall_contacts": int(n_pairs),
        "wall_contacts_adjusted": int(n_adjusted),
        "per_wall": per_wall,
        "tolerance_voxels": float(tolerance_vox),
        "relative": bool(relative),
    }
    return out, report


def adjustment_change(before: list, after: list, voxel_size: float) -> dict:
    """What the adjustments together did to the meshes ``before`` -> ``after`` (same grains, same
    order): ``nodes_moved``, ``max_move_voxels`` and ``max_grain_volume_change`` (relative)."""
    v = float(voxel_size)
    n, mv, dv = 0, 0.0, 0.0
    for g0, g1 in zip(before, after):
        d = np.linalg.norm(g1.x - g0.x, axis=1)
        n += int(np.count_nonzero(d > 0.0))
        mv = max(mv, float(d.max()) if len(d) else 0.0)
        V0 = float(_volumes(g0.x, g0.cells).sum())
        dv = max(dv, abs(float(_volumes(g1.x, g1.cells).sum()) - V0) / V0)
    return {"nodes_moved": n, "max_move_voxels": mv / v, "max_grain_volume_change": dv}
