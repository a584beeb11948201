"""Gaps and overlaps between neighbouring grain meshes at the contacts the image had.

The image says which grains touch: two grains whose voxels share a face (:func:`image_contacts`).
After smoothing and remeshing the two surfaces at such a contact no longer coincide; for each
image contact :func:`contact_gaps` measures, at every surface node of either grain near the
shared voxel faces, the signed distance to the other grain's surface (closest point on its
triangles, :func:`fem_grains.geometry.closest_points_on_triangles`; negative =
the node is inside the other grain, an overlap of that depth).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from fem_grains.errors import InputError
from fem_grains.geometry import closest_points_on_triangles


def image_contacts(labels: npt.NDArray[np.integer], voxel_size: float) -> dict:
    """Pairs of grains whose voxels share a face, with the faces' centres.

    Parameters
    ----------
    labels
        3-D labelled volume (0 = void).
    voxel_size
        Voxel edge (m).

    Returns
    -------
    dict
        ``pairs`` (p, 2) int (i < j), ``n_faces`` (p,) shared voxel faces (area in voxel-face
        units), ``face_pair`` (f,) index into ``pairs`` of every shared face and ``face_xyz``
        (f, 3) its centre (m).
    """
    lab = np.asarray(labels)
    if lab.ndim != 3:
        raise InputError(f"labels must be 3-D, got shape {lab.shape}")
    keys, centres = [], []
    big = np.int64(int(lab.max()) + 1)
    for a in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[a] = slice(0, -1)
        hi[a] = slice(1, None)
        A = lab[tuple(lo)].astype(np.int64)
        B = lab[tuple(hi)].astype(np.int64)
        m = (A != B) & (A > 0) & (B > 0)
        idx = np.argwhere(m).astype(np.float64)
        i, j = np.minimum(A[m], B[m]), np.maximum(A[m], B[m])
        keys.append(i * big + j)
        c = idx + 0.5
        c[:, a] += 0.5  # the shared face lies between voxel centres
        centres.append(c * voxel_size)
    key = np.concatenate(keys)
    xyz = np.concatenate(centres) if centres else np.zeros((0, 3))
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    pairs = np.stack([uniq // big, uniq % big], axis=1)
    return {"pairs": pairs, "n_faces": counts, "face_pair": inv, "face_xyz": xyz}


def closest_on_surface(points: npt.NDArray, x: npt.NDArray, tris: npt.NDArray,
                       k: int = 12) -> tuple[npt.NDArray, npt.NDArray]:
    """Closest point on a closed outward triangulation and the signed distance to it (negative
    inside) of each of ``points``.

    The closest point is searched among the ``k`` triangles whose centroids are nearest
    (exact for the meshes here, where triangles are small against the search radius).
    """
    cent = x[tris].mean(axis=1)
    k = min(k, len(tris))
    _, near = cKDTree(cent).query(points, k=k)
    near = near.reshape(len(points), k)
    pp = np.repeat(np.arange(len(points)), k)
    closest, _, dist, _ = closest_points_on_triangles(points, (x, tris), pp, near.ravel())
    dist = dist.reshape(len(points), k)
    best = np.argmin(np.abs(dist), axis=1)
    rows = np.arange(len(points))
    return closest.reshape(len(points), k, 3)[rows, best], dist[rows, best]


def _signed_distance(points: npt.NDArray, x: npt.NDArray, tris: npt.NDArray, k: int = 12) -> npt.NDArray:
    """Signed distance of ``points`` to a closed outward triangulation (negative inside)."""
    return closest_on_surface(points, x, tris, k)[1]


def contact_gaps(result, labels: npt.NDArray, radius_vox: float = 1.0, tol_vox: float = 0.1) -> dict:
    """Gap distribution at every image contact whose two grains were meshed.

    Parameters
    ----------
    result
        A :class:`fem_grains.meshing.from_labels.LabelMeshResult`.
    labels
        The labelled volume it was made from.
    radius_vox
        Surface nodes within this distance (voxels) of a shared voxel face are sampled.
    tol_vox
        Overlap tolerance (voxels): a contact whose deepest overlap exceeds it is listed in
        ``overlapping``.

    Returns
    -------
    dict
        ``tolerance_m``, ``per_contact`` (list of ``{"pair", "n_faces", "n_samples",
        "min_gap_m", "p05_gap_m", "median_gap_m", "max_gap_m", "overlap_fraction"}``),
        ``overlapping`` (pairs beyond the tolerance), ``max_overlap_m``, ``median_gap_m``.
    """
    v = result.voxel_size
    ic = image_contacts(labels, v)
    by_label = {g.label: g for g in result.grains}
    per = []
    all_min = []
    for p, (i, j) in enumerate(ic["pairs"].tolist()):
        if i not in by_label or j not in by_label:
            continue
        faces = ic["face_xyz"][ic["face_pair"] == p]
        tree = cKDTree(faces)
        gaps = []
        for a, b in ((by_label[i], by_label[j]), (by_label[j], by_label[i])):
            nodes = np.unique(a.tris)
            pts = a.x[nodes]
            d, _ = tree.query(pts, k=1, distance_upper_bound=radius_vox * v)
            pts = pts[np.isfinite(d)]
            if len(pts):
                gaps.append(_signed_distance(pts, b.x, b.tris))
        if not gaps:
            continue
        g = np.concatenate(gaps)
        per.append({
            "pair": [int(i), int(j)],
            "n_faces": int(ic["n_faces"][p]),
            "n_samples": int(g.size),
            "min_gap_m": float(g.min()),
            "p05_gap_m": float(np.percentile(g, 5)),
            "median_gap_m": float(np.median(g)),
            "max_gap_m": float(g.max()),
            "overlap_fraction": float(np.mean(g < 0)),
        })
        all_min.append(g.min())
    tol = tol_vox * v
    over = [c["pair"] for c in per if c["min_gap_m"] < -tol]
    return {
        "tolerance_m": tol,
        "radius_m": radius_vox * v,
        "n_image_contacts": int(len(ic["pairs"])),
        "n_measured": len(per),
        "max_overlap_m": float(max(0.0, -min(all_min))) if all_min else 0.0,
        "median_gap_m": float(np.median([c["median_gap_m"] for c in per])) if per else None,
        "overlapping": over,
        "per_contact": per,
    }
