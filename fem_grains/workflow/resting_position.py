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
plane), until a face holds the projection. :func:`resting_face` follows that path on the
triangulated hull (``scipy.spatial.ConvexHull``, coplanar triangles are crossed at no cost),
starting from the triangle at the lowest vertex whose outward normal is closest to "down".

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
        Number of edges the grain tipped over (coplanar triangles not counted).
    heights
        Distance of the centroid from the plane of each face visited (m), decreasing.
    stable_margin
        Smallest barycentric coordinate of the centroid's projection in the final triangle of
        its face (>= 0 inside; near 0: the grain rests close to an edge).
    """

    normal: npt.NDArray[np.float64]
    point: npt.NDArray[np.float64]
    up: npt.NDArray[np.float64]
    rotation_deg: float
    rolls: int
    heights: list[float] = field(default_factory=list)
    stable_margin: float = 0.0


def _barycentric(tri: npt.NDArray, q: npt.NDArray) -> npt.NDArray:
    """Barycentric coordinates of ``q`` (in the triangle's plane) in the triangle ``tri`` (3, 3)."""
    a, b, c = tri
    v0, v1, v2 = b - a, c - a, q - a
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d20, d21 = v2 @ v0, v2 @ v1
    den = d00 * d11 - d01 * d01
    beta = (d11 * d20 - d01 * d21) / den
    gamma = (d00 * d21 - d01 * d20) / den
    return np.array([1.0 - beta - gamma, beta, gamma])


def resting_face(points: npt.ArrayLike, centroid: npt.ArrayLike, down: npt.ArrayLike = (0.0, 0.0, -1.0)) -> RestingFace:
    """The hull face a grain rolls onto when put down on a platen (module docstring).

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
    g = np.asarray(down, dtype=np.float64).reshape(3)
    if len(x) < 4 or not np.all(np.isfinite(x)) or not np.all(np.isfinite(c)):
        raise InputError(f"resting position: need at least 4 finite surface points and a finite centroid, got {len(x)}")
    if not np.linalg.norm(g) > 0:
        raise InputError("resting position: 'down' must be a non-zero vector")
    g = g / np.linalg.norm(g)
    try:
        hull = ConvexHull(x)
    except QhullError:
        raise InputError("resting position: the grain's surface points are flat (no convex hull)") from None
    eq = hull.equations  # n . p + d = 0, n outward
    dist = -(eq[:, :3] @ c + eq[:, 3])
    if np.any(dist < -1e-9 * np.ptp(x, axis=0).max()):
        raise InputError("resting position: the centroid lies outside the grain's convex hull")
    simp, nbr = hull.simplices, hull.neighbors
    low = int(np.argmax(x @ g))
    cand = np.flatnonzero((simp == low).any(axis=1))
    if len(cand) == 0:  # the lowest point is not a hull vertex only with ties: take any lowest vertex
        low = hull.vertices[int(np.argmax(x[hull.vertices] @ g))]
        cand = np.flatnonzero((simp == low).any(axis=1))
    f = int(cand[np.argmax(eq[cand, :3] @ g)])
    heights = [float(dist[f])]
    rolls = 0
    coplanar_tol = 1e-9
    for _ in range(2 * len(simp) + 1):
        n = eq[f, :3]
        q = c - (n @ c + eq[f, 3]) * n
        bary = _barycentric(x[simp[f]], q)
        k = int(np.argmin(bary))
        if bary[k] >= -1e-9:
            break
        nxt = int(nbr[f, k])
        if 1.0 - float(eq[nxt, :3] @ n) > coplanar_tol:
            rolls += 1
            heights.append(float(dist[nxt]))
        f = nxt
    else:  # cannot happen for a convex hull (each roll lowers the centroid); guard all the same
        raise InputError("resting position: no stable face found (degenerate hull)")
    n = eq[f, :3].copy()
    rot = math.degrees(math.acos(float(np.clip(n @ g, -1.0, 1.0))))
    return RestingFace(normal=n, point=x[simp[f][0]].copy(), up=-n, rotation_deg=rot, rolls=rolls,
                       heights=heights, stable_margin=float(bary.min()))
