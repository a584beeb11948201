"""Strain-free seating of a meshed sphere packing on its contacts, platens and confining wall.

A packing whose spheres touch (an FCC lattice, :func:`fem_grains.meshing.packings.cylinder_fcc_sites`)
does not touch once it is meshed: every surface node lies on its sphere, every facet inside it,
by up to the chord sag ``h^2 / (8 R)`` (h the element edge; about 15 um for a 0.25 mm sphere at
MR = 0.35), so two "touching" meshes are up to twice that apart at their facets, and a platen or
a membrane resting on the outermost node is as far from the others. A sample loaded from there
first closes those gaps by rattling (no skeleton carries the boundary stress), which is what
the ``triaxial`` scene measured before this module (averaged grain stress 0.1 % of the applied).

:func:`seat_sphere_packing` applies the strain-free adjustment of initial gaps that explicit
codes offer (the one :func:`fem_grains.meshing.adjust.seat_image_contacts` applies to the
image's contacts), to the contacts the packing defines instead of an image: in the reference
configuration (no displacement, hence no strain or stress)

* for every pair of spheres whose centres are ``2 R + gap`` apart (relative ``1e-6``), the
  surface nodes of the lower id (of the higher where none of the lower's qualifies) within ``sqrt(R tol)`` of the contact point (the patch where the
  sphere is within ``tol`` of its neighbour's) whose signed distance to the neighbour's surface
  is at most ``tol`` (gap or overlap) are moved to their closest point on it; then the neighbour's nodes there
  that the seated surface now overlaps are moved onto it (a chord of the curved neighbour cuts
  into it);
* a clean-up sweep over the pairs puts back onto the neighbour's surface any node that a later
  contact's pass left inside it;
* surface nodes within ``tol`` of a platen plane (``z_lo``, ``z_hi``) are moved onto it;
* surface nodes within ``tol`` of the confining cylinder of radius ``r_wall`` (axis z) are moved
  radially onto it.

``tol`` defaults, per contact, to the gap plus the two meshes' measured chord sags (the most a
node can be from a neighbouring facet at a contact the packing defines), and to the gap plus
twice a mesh's sag at a platen or the wall; so one coarser mesh (gmsh gives one sphere in 163 of
the FCC cylinder 115 tetrahedra and a 44 um sag against 21 um) widens only its own contacts'
patches (with the largest sag for every contact, the wider patches cut chords into the
neighbours: 0.3-5.6 um overlaps there). Checks: no tetrahedron
inverts, and each grain's volume change is reported. SI units (m).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.meshing.from_labels import boundary_triangles
from fem_grains.meshing.overlap import closest_on_surface
from fem_grains.meshing.packings import touching_pairs
from fem_grains.meshing.quality import tet_volumes

__all__ = ["seat_sphere_packing", "chord_sag"]


def chord_sag(x: npt.NDArray, tris: npt.NDArray, centre: npt.ArrayLike, R: float) -> float:
    """Largest depth of a sphere's facets below the sphere: R - min distance centre-facet plane (m)."""
    p0, p1, p2 = (x[tris[:, k]] for k in range(3))
    n = np.cross(p1 - p0, p2 - p0)
    n /= np.linalg.norm(n, axis=1)[:, None]
    d = np.einsum("ij,ij->i", p0 - np.asarray(centre, float), n)
    return float(R - d.min()) if len(d) else 0.0


def seat_sphere_packing(x: npt.NDArray, cells: npt.NDArray, body: npt.NDArray, centres: npt.NDArray, R: float,
                        gap: float = 0.0, z_lo: float | None = None, z_hi: float | None = None,
                        r_wall: float | None = None, tol: float | None = None) -> tuple[npt.NDArray, dict]:
    """Move surface nodes onto the neighbours, platens and wall they should touch (module docstring).

    Parameters
    ----------
    x, cells, body
        The packing's mesh (:func:`fem_grains.meshing.primitives.mesh_spheres`): nodes (n, 3) m,
        tetrahedra (m, 4), body id of each cell (ids 1..N in the order of ``centres``).
    centres, R, gap
        The spheres' centres (N, 3), radius and the gap between neighbours they were placed at (m).
    z_lo, z_hi, r_wall
        Platen planes and confining cylinder radius (axis through x = y = 0), m; None: not seated.
    tol
        Largest gap closed (m), the same at every contact; default per contact from the two
        meshes' chord sags (module docstring).

    Returns
    -------
    ndarray, dict
        The adjusted node coordinates (a new array) and a report: ``tolerance``, ``chord_sag``,
        ``pairs``, ``pairs_seated``, ``nodes_moved_contacts``, ``nodes_moved_platens``,
        ``nodes_moved_wall``, ``max_move``, ``max_grain_volume_change`` (relative).
    """
    x0 = np.asarray(x, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64)
    body = np.asarray(body)
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    if not (R > 0 and gap >= 0):
        raise InputError(f"seating: need R > 0 and gap >= 0, got R={R}, gap={gap}")
    vol0 = tet_volumes(x0, cells)
    cells = cells.copy()
    neg = vol0 < 0
    cells[neg, 0], cells[neg, 1] = cells[neg, 1], cells[neg, 0].copy()
    tris = boundary_triangles(cells)
    node_body = np.zeros(len(x0), dtype=body.dtype)
    node_body[cells.ravel()] = np.repeat(body, 4)
    tri_body = node_body[tris[:, 0]]
    ids = np.arange(1, len(c) + 1)
    tris_of = {int(b): tris[tri_body == b] for b in ids}
    surf_of = {int(b): np.unique(t) for b, t in tris_of.items()}
    sags = np.array([chord_sag(x0, tris_of[int(b)], c[int(b) - 1], R) for b in ids])
    sag = float(sags.max())
    if tol is None:
        # each mesh's own sag: a pair's facets are at most gap + sag_a + sag_b apart, a grain's
        # facets at most gap + 2 sag from a plane or wall its outermost node touches (one
        # coarser mesh must not widen every other contact's patch: wider patches cut chords
        # into the neighbours)
        tol_of = gap + 2.0 * sags
        tol_pair = lambda a, b: gap + sags[a - 1] + sags[b - 1]  # noqa: E731
    else:
        tol = float(tol)
        if not (math.isfinite(tol) and tol > 0):
            raise InputError(f"seating: tolerance must be > 0, got {tol}")
        tol_of = np.full(len(ids), tol)
        tol_pair = lambda a, b: tol  # noqa: E731
    tol = float(tol_of.max())
    xn = x0.copy()
    moved = np.zeros(len(x0), bool)
    pairs = touching_pairs(c, R + 0.5 * gap, tol=1e-6)
    n_seated = n_contact = 0
    for a, b in pairs:
        a, b = int(a), int(b)
        tol = float(tol_pair(a, b))
        radius = math.sqrt(R * tol) + gap
        cp = 0.5 * (c[a - 1] + c[b - 1])
        # the lower id's nodes seated first; where none of them is within tol of the neighbour
        # (its nearest node too far from the contact point: the curvature gap ~ rho^2 / R
        # exceeds tol), the other grain's nodes are seated instead
        for a, b in ((a, b), (b, a)):
            sa = surf_of[a]
            near = sa[(np.linalg.norm(xn[sa] - cp, axis=1) <= radius) & ~moved[sa]]
            if len(near) == 0:
                continue
            closest, dist = closest_on_surface(xn[near], xn, tris_of[b])
            ok = (np.abs(dist) <= tol) & (np.linalg.norm(closest - xn[near], axis=1) <= 1.01 * tol)
            if ok.any():
                break
        else:
            continue
        xn[near[ok]] = closest[ok]
        moved[near[ok]] = True
        n_contact += int(ok.sum())
        n_seated += 1
        sb = surf_of[b]
        near_b = sb[(np.linalg.norm(xn[sb] - cp, axis=1) <= radius) & ~moved[sb]]
        if len(near_b):
            cb, db = closest_on_surface(xn[near_b], xn, tris_of[a])
            inside = (db < 0.0) & (np.linalg.norm(cb - xn[near_b], axis=1) <= 1.01 * tol)
            xn[near_b[inside]] = cb[inside]
            moved[near_b[inside]] = True
            n_contact += int(inside.sum())
    # clean-up sweep: a node that a later contact's pass left inside a neighbour (a chord of a
    # coarser mesh cuts into it) goes back onto that neighbour's surface
    n_swept = 0
    for a, b in pairs:
        a, b = int(a), int(b)
        radius = math.sqrt(R * float(tol_pair(a, b))) + gap
        cp = 0.5 * (c[a - 1] + c[b - 1])
        for p, q in ((a, b), (b, a)):
            sp = surf_of[p]
            near = sp[np.linalg.norm(xn[sp] - cp, axis=1) <= radius]
            if len(near) == 0:
                continue
            closest, dist = closest_on_surface(xn[near], xn, tris_of[q])
            inside = dist < 0.0
            xn[near[inside]] = closest[inside]
            n_swept += int(inside.sum())
    surf = np.unique(tris)
    tol_node = tol_of[np.searchsorted(ids, node_body[surf])]
    n_platen = n_wall = 0
    for z, sign in ((z_lo, 1.0), (z_hi, -1.0)):
        if z is None:
            continue
        sel = surf[(sign * (xn[surf, 2] - z) <= tol_node)]
        xn[sel, 2] = z
        moved[sel] = True
        n_platen += len(sel)
    if r_wall is not None:
        r = np.hypot(xn[surf, 0], xn[surf, 1])
        sel = (r_wall - r <= tol_node) & (r > 0)
        xn[surf[sel], :2] *= (r_wall / r[sel])[:, None]
        moved[surf[sel]] = True
        n_wall = int(sel.sum())
    vol1 = tet_volumes(xn, cells)
    if np.any(vol1 <= 0):
        raise InputError(f"seating: moving nodes by up to {np.abs(xn - x0).max():.3g} m would invert "
                         f"{int(np.count_nonzero(vol1 <= 0))} tetrahedra; refine the grains' mesh (mesh.mr)")
    v0b = np.bincount(np.searchsorted(ids, body), np.abs(tet_volumes(x0, cells)), minlength=len(ids))
    v1b = np.bincount(np.searchsorted(ids, body), vol1, minlength=len(ids))
    report = {"tolerance": float(tol_of.max()), "chord_sag": sag, "chord_sag_median": float(np.median(sags)),
              "pairs": int(len(pairs)), "pairs_seated": n_seated,
              "nodes_moved_contacts": n_contact, "nodes_swept_back": n_swept, "nodes_moved_platens": int(n_platen), "nodes_moved_wall": n_wall,
              "max_move": float(np.linalg.norm(xn - x0, axis=1).max()),
              "max_grain_volume_change": float(np.max(np.abs(v1b - v0b) / v0b))}
    return xn, report
