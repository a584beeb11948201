"""The stable resting position of a rigid grain on a flat platen: its convex hull's stable face.

A rigid body at rest on a horizontal plane under gravity touches it with its convex hull; it is
stable on a hull face when the vertical through its centroid (the centre of mass of a uniform
grain) meets the face (Routh; Varkonyi & Domokos 2006, "Static equilibria of rigid bodies: dice,
pebbles and the Poincare-Hopf theorem"). Which of the stable faces a grain put down on a platen
ends on depends on where it starts: lowered in its given orientation it first touches with its
lowest hull vertex and, slowly, *rolls downhill*: from a face whose centroid projection lies
outside it, it tips over the edge the projection lies beyond onto the neighbouring face, which
brings the centroid closer to the plane (its distance to the face plane decreases strictly: the
projection beyond the edge puts the centroid on the neighbour's side of the edge's bisecting
plane), until a face holds the projection. :func:`resting_face` follows that path on the hull's
vertices (``scipy.spatial.ConvexHull``): from the first contact (the lowest vertex) it tips the
grain about the point of the support (vertex, edge or face polygon) nearest to the centroid's
vertical, about the horizontal axis that lowers the centroid, by the smallest angle that brings
another vertex down to the platen, until the vertical falls inside the support polygon.

This is the quasi-static limit of the gravity settling the thesis's experiment relies on
(ch. 5.3.2: the grain is placed in "a stable position"): it needs no dynamic run (a sub-mm grain
settling under gravity takes milliseconds, 10^6 explicit steps of ~1 ns), is deterministic, and
says how far the grain turned (``rotation_deg``: the angle between the given "down" and the
resting face's outward normal). Inertia (a grain that rocks past a shallow face) is not modelled.
Lengths in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = ["RestingFace", "resting_face"]


@dataclass(frozen=True)
class RestingFace:
    """Where the grain rests.

    Attributes
    ----------
    normal
        Outward unit normal of the resting face in the grain's frame (points down, into the platen).
    point
        A point of the face plane (the platen's plane), m.
    up
        ``-normal``: the loading axis, pointing from the lower platen into the grain.
    rotation_deg
        Angle between the given "down" and ``normal``: how far the grain turned while seating.
    rolls
        Number of tipping steps (about a vertex or an edge) from the first contact.
    heights
        Distance of the centroid from the plane of each face visited (m), decreasing.
    stable_margin
        Distance (m) of the centroid's vertical from the edge of the support polygon (> 0
        inside; near 0: the grain rests close to tipping).
    """

    normal: npt.NDArray[np.float64]
    point: npt.NDArray[np.float64]
    up: npt.NDArray[np.float64]
    rotation_deg: float
    rolls: int
    heights: list[float] = field(default_factory=list)
    stable_margin: float = 0.0


def _support_pivot(xs: npt.NDArray, c: npt.NDArray, g: npt.NDArray, tol: float):
    """For the contact points ``xs`` (all at the lowest level along ``g``) and the centroid ``c``:
    ``None`` if the centroid's vertical falls inside their convex polygon (stable), else the
    pivot ``(point, axis)``: the nearest point of the support's boundary (a vertex or an edge) and
    the horizontal unit axis about which the grain tips, turning so that the centroid descends;
    also the margin (distance of the vertical inside the polygon, m, < 0 outside)."""
    e1 = np.cross(g, np.eye(3)[int(np.argmin(abs(g)))])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(g, e1)
    P = np.column_stack([xs @ e1, xs @ e2])
    q = np.array([c @ e1, c @ e2])
    if len(P) >= 3:
        from scipy.spatial import ConvexHull, QhullError

        try:
            ring = P[ConvexHull(P).vertices]
        except QhullError:  # collinear contact points: a segment
            order = np.argsort((P - P[0]) @ (P[-1] - P[0]))
            ring = P[[order[0], order[-1]]]
    else:
        ring = P
    # nearest point of the polygon's boundary (or of the segment / the point)
    best, best_d, best_seg = None, np.inf, None
    n = len(ring)
    segs = [(ring[i], ring[(i + 1) % n]) for i in range(n)] if n >= 3 else ([(ring[0], ring[1])] if n == 2 else [])
    for a, b in segs:
        ab = b - a
        t = float(np.clip((q - a) @ ab / (ab @ ab), 0.0, 1.0))
        pt = a + t * ab
        d = float(np.linalg.norm(q - pt))
        if d < best_d:
            best, best_d, best_seg = pt, d, (a, b, t)
    if n == 1:
        best, best_d = ring[0], float(np.linalg.norm(q - ring[0]))
    inside = False
    if n >= 3:
        cross = [(b - a)[0] * (q - a)[1] - (b - a)[1] * (q - a)[0] for a, b in segs]
        inside = all(v >= 0 for v in cross) or all(v <= 0 for v in cross)
    margin = best_d if inside else -best_d
    if inside or best_d <= tol:
        return None, margin
    level = float(xs[0] @ g)
    point = best[0] * e1 + best[1] * e2 + level * g
    if best_seg is not None and 1e-9 < best_seg[2] < 1 - 1e-9:  # an edge: tip about it
        a, b, _ = best_seg
        axis = (b - a)[0] * e1 + (b - a)[1] * e2
    else:  # a vertex: tip about the horizontal perpendicular to the centroid's offset
        off = (q - best)[0] * e1 + (q - best)[1] * e2
        axis = np.cross(off, g)
    axis = axis / np.linalg.norm(axis)
    if np.cross(c - point, g) @ axis < 0:
        axis = -axis
    return (point, axis), margin


def resting_face(points: npt.ArrayLike, centroid: npt.ArrayLike, down: npt.ArrayLike = (0.0, 0.0, -1.0)) -> RestingFace:
    """The hull face a grain rolls onto when put down on a platen (module docstring).

    The grain is lowered in its given orientation until its lowest hull vertex touches, then
    tipped quasi-statically: about the support's boundary point nearest to the centroid's vertical
    (a vertex, an edge), by the smallest angle that brings a further hull vertex down to the plane,
    until the vertical falls inside the support polygon.

    Parameters
    ----------
    points
        (n, 3) surface points of the grain (mesh nodes), m; at least 4, not coplanar.
    centroid
        Centre of mass, m (inside the hull).
    down
        Direction of gravity in the grain's frame for the given orientation.

    Returns
    -------
    RestingFace
    """
    from scipy.spatial import ConvexHull, QhullError

    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centroid, dtype=np.float64).reshape(3)
    g0 = np.asarray(down, dtype=np.float64).reshape(3)
    if len(x) < 4 or not np.all(np.isfinite(x)) or not np.all(np.isfinite(c)):
        raise InputError(f"resting position: need at least 4 finite surface points and a finite centroid, got {len(x)}")
    if not np.linalg.norm(g0) > 0:
        raise InputError("resting position: 'down' must be a non-zero vector")
    g0 = g0 / np.linalg.norm(g0)
    try:
        hull = ConvexHull(x)
    except QhullError:
        raise InputError("resting position: the grain's surface points are flat (no convex hull)") from None
    size = float(np.ptp(x, axis=0).max())
    eq = hull.equations
    if np.any(eq[:, :3] @ c + eq[:, 3] > 1e-9 * size):
        raise InputError("resting position: the centroid lies outside the grain's convex hull")
    v = x[hull.vertices]
    tol = 1e-9 * size
    g = g0.copy()
    heights, rolls, margin = [], 0, 0.0
    for _ in range(4 * len(v) + 8):
        level = v @ g
        low = level >= level.max() - tol
        heights.append(float(level.max() - c @ g))
        pivot, margin = _support_pivot(v[low], c, g, 1e-7 * size)
        if pivot is None:
            break
        p, a = pivot
        b = np.cross(a, g)  # g turns by -theta about a: g(theta) = g cos(theta) - b sin(theta)
        e = v - p
        pe, qe = e @ g, e @ b
        ok = qe < -1e-12 * size
        if not ok.any():
            raise InputError("resting position: no vertex to tip onto (degenerate hull)")
        theta = float(np.min(np.arctan2(-pe[ok], -qe[ok])))
        theta = max(theta, 0.0)
        g = g * math.cos(theta) - b * math.sin(theta)
        g /= np.linalg.norm(g)
        rolls += 1
    else:
        raise InputError("resting position: no stable face found (degenerate hull)")
    level = v @ g
    point = v[int(np.argmax(level))].copy()
    rot = math.degrees(math.acos(float(np.clip(g @ g0, -1.0, 1.0))))
    return RestingFace(normal=g.copy(), point=point, up=-g, rotation_deg=rot, rolls=rolls, heights=heights,
                       stable_margin=float(margin))
