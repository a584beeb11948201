"""Grain-to-grain contacts of a labelled volume (thesis ch. 2.2.3, 2.3, 2.3.3).

Two voxels of different non-zero labels that are neighbours (6-connectivity: sharing a face,
as in the thesis; 26-connectivity: sharing a face, an edge or a corner, the thesis's own
suggested fix of the directional bias, ch. 2.3.1) form a *link*; both voxels are contact voxels.
Links of one pair of labels that are connected (through 26-connected contact voxels) form one
contact region: several separate regions between the same pair are separate contacts.

For each contact:

* ``n_links``: number of voxel links of the connectivity in use (at 6 a link is a shared voxel
  face; at 26 any face, edge or corner neighbour pair); ``area_voxels``: number of voxel faces
  shared by the two grains (the thesis's "area in voxels", 0 for a contact made only of edge
  or corner links);
* ``area_m2``: ``n_links * v^2 / sum_o |o . n|`` over the half-neighbourhood offsets ``o`` of
  the connectivity: a flat interface of unit normal ``n`` is crossed by ``|o . n|`` links of
  offset ``o`` per unit area (one voxel per unit volume), so the estimate is unbiased for a flat
  contact of any orientation. At 6-connectivity it is ``area_voxels * v^2 / |n|_1``, the
  staircase correction of the face count; at 26 the sum is 9 (<100>), 8.49 (<110>) or
  8.66 (<111>). Small contacts between curved grains are over-estimated, because the links
  also bridge the sub-voxel gap around the neck: measured bias in ``docs/imaging.md``;
* normal: least-squares plane through the link midpoints (the eigenvector of their covariance
  with the smallest eigenvalue), oriented from grain ``a`` to ``b``; contacts too small for a
  plane (fewer than 3 links or collinear) fall back to the mean link direction, which is where
  the 6-connectivity bias towards the axes comes from;
* branch vector: unit vector from the centroid of ``a`` to that of ``b``;
* ``alpha_deg``: the angle between normal and branch vector as orientations, in [0, 90].

The filter counts links of the connectivity in use, so it means the same at 6 and 26: a link
exists only where the two grains' voxels are neighbours, i.e. where the binary gap is below the
link length (1, sqrt 2, sqrt 3 voxels). Two spheres of radius ``R`` (voxels) whose surfaces are
``g`` voxels apart along ``n`` are joined by about

    N(g) = (pi R / 2) sum_o max(0, |o . n| - g)^2

links (the gap at a distance ``rho`` from the axis is ``g + rho^2 / R``; offset ``o`` bridges
it over ``|o . n| - gap`` per unit area), i.e. an area ``N(g) / sum_o |o . n|`` that grows
with ``R``. A region is kept when it has at least ``min_links`` links (default 4: noise
fragments) and an area of at least ``min_area_per_radius * R`` voxel^2 (default 0.12: the area
of a sphere pair at a gap of 0.72 voxel along <100>, 0.95 along <110>, 0.98 along <111> at 26;
at 6 the same 0.72 along <100>, 0.37 along <111> where face links bridge at most 0.58 voxel),
with ``R = 2 r_a r_b / (r_a + r_b)`` from the grains' equivalent-sphere radii (the gap between
two spheres is ``rho^2 / R`` above its minimum). Scaled by ``R``, the cut-off sits at a gap of
about one voxel for every grain size; a fixed count does not (measured on exact partial-volume
pairs along <111> at a 1.5 voxel gap: up to 3 links at R = 10, 9 at R = 20, 15 at R = 30; at a
0.5 voxel gap at least 6 links at R = 5 and 25 at R = 10;
``tests/imaging/test_contact_filter.py`` checks the cut-off at R = 5 to 30). The point contacts
along <111> that only 26-connectivity sees (0 shared faces) are kept. After a partial-volume
blur a gap of 1.5 voxels can look like one of a voxel: on the blurred sphere packings of
``tests/imaging`` 2-3 of ~235 pairs at a 1.5 voxel gap are kept (precision 98.7-99.2 %; with a
face count, 100 %, but none of the <111> point contacts).

Coordinates are ``(x, y, z)`` with voxel ``[k, j, i]`` at ``(i, j, k) * voxel_size``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fem_grains.errors import InputError
from fem_grains.imaging.segment import check_voxel_size, shifted_views, check_volume

__all__ = ["Contacts", "find_contacts", "neighbour_offsets", "check_labels"]


def neighbour_offsets(connectivity: int) -> list[tuple[int, int, int]]:
    """Half of the neighbourhood (one of each +-pair), ``(dz, dy, dx)`` offsets."""
    if connectivity == 6:
        return [(1, 0, 0), (0, 1, 0), (0, 0, 1)]
    if connectivity == 26:
        out = []
        for dz in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    o = (dz, dy, dx)
                    if o > (0, 0, 0):
                        out.append(o)
        return out
    raise InputError(f"connectivity must be 6 or 26, got {connectivity}")


def check_labels(labels: np.ndarray, allow_gaps: bool = False) -> np.ndarray:
    """Check a labelled volume: 3D, integer, non-negative, labels 1..N without gaps.

    Returns the labels as a contiguous int32 array.
    """
    lab = check_volume(labels, "labels")
    if not np.issubdtype(lab.dtype, np.integer):
        if np.issubdtype(lab.dtype, np.floating) and np.all(np.mod(lab, 1) == 0):
            lab = lab.astype(np.int64)
        else:
            raise InputError(f"labels must be integers, got dtype {lab.dtype}")
    if lab.min() < 0:
        raise InputError(f"labels must be >= 0 (0 = void), found {int(lab.min())}")
    n = int(lab.max())
    if n > np.iinfo(np.int32).max:
        raise InputError(f"too many labels ({n})")
    if n == 0:
        raise InputError("labelled volume has no grains (all zero)")
    lab = np.ascontiguousarray(lab, dtype=np.int32)
    if not allow_gaps:
        present = np.bincount(lab.ravel(), minlength=n + 1)[1:] > 0
        if not present.all():
            miss = np.flatnonzero(~present) + 1
            raise InputError(
                f"labels have gaps: {miss.size} of 1..{n} are missing (first: {miss[:5].tolist()}); "
                "relabel them 1..N (e.g. skimage.segmentation.relabel_sequential)"
            )
    return lab


@dataclass
class Contacts:
    """Contacts of a labelled volume, one entry per contact region (all arrays length M).

    Attributes
    ----------
    a, b : int arrays, labels with ``a < b``
    region : int array, index of the separate contact region of that pair (0, 1, ...)
    area_voxels : int array, voxel faces shared (0 for edge/corner-only contacts)
    area_m2 : float array, ``n_links`` converted to an area for a flat contact of this normal
    normal : (M, 3) unit normal (x, y, z), from a to b
    point : (M, 3) contact centre (mean of the link midpoints), metres
    n_links : int array, number of voxel links of the contact
    branch : (M, 3) unit branch vector a -> b (NaN when centroids were not given)
    alpha_deg : float array, angle between normal and branch vector, degrees in [0, 90]
    connectivity : 6 or 26
    voxel_size : metres
    """

    a: np.ndarray
    b: np.ndarray
    region: np.ndarray
    area_voxels: np.ndarray
    area_m2: np.ndarray
    normal: np.ndarray
    point: np.ndarray
    n_links: np.ndarray
    branch: np.ndarray
    alpha_deg: np.ndarray
    connectivity: int
    voxel_size: float

    def __len__(self) -> int:
        return int(self.a.shape[0])

    @property
    def area_vox2(self) -> np.ndarray:
        """Contact areas in voxel units (``area_m2 / voxel_size^2``): the "area in voxels" of
        the plots and the vectorial volume, counted from the links of the connectivity in use
        (a point contact along <111> has 0 shared faces but a non-zero area)."""
        return self.area_m2 / (self.voxel_size * self.voxel_size)

    @property
    def pairs(self) -> np.ndarray:
        """Unique contacting label pairs (K, 2), ``a < b``, sorted."""
        if len(self) == 0:
            return np.zeros((0, 2), np.int64)
        return np.unique(np.stack([self.a, self.b], 1), axis=0)

    def select(self, mask: np.ndarray) -> "Contacts":
        """A new Contacts with the entries where ``mask`` is True."""
        kw = {k: getattr(self, k)[mask] for k in ("a", "b", "region", "area_voxels", "area_m2", "normal",
                                                   "point", "n_links", "branch", "alpha_deg")}
        return Contacts(connectivity=self.connectivity, voxel_size=self.voxel_size, **kw)


def find_contacts(
    labels: np.ndarray,
    voxel_size: float,
    connectivity: int = 26,
    centroids: np.ndarray | None = None,
    min_links: int = 4,
    min_area_per_radius: float = 0.12,
) -> Contacts:
    """Find grain-to-grain contacts, their areas and least-squares-plane normals.

    Parameters
    ----------
    labels
        3D int labels, 1..N grains, 0 void.
    voxel_size
        Voxel edge, metres.
    connectivity
        6 (thesis) or 26 (less directional bias).
    centroids
        (N, 3) grain centroids (x, y, z) in metres, row ``i`` for label ``i + 1``; used for the
        branch vectors and alpha (computed from ``labels`` when None).
    min_links, min_area_per_radius
        A contact region is kept when it has at least ``min_links`` voxel links of this
        connectivity (at 6 a link is a shared face) and an area (``area_m2 / v^2``, from the
        links) of at least ``min_area_per_radius * R`` voxel^2, with ``R = 2 r_a r_b / (r_a + r_b)``
        from the grains' equivalent-sphere radii in voxels (both >= 0; 0 and 0 keep every
        region). The defaults drop noise fragments and pairs across gaps above about one voxel
        (the area of a sphere pair is 0.12 R at a gap of 0.72 voxel along <100> to 0.98 voxel
        along <111>), and keep every contact that the image resolves at a gap up to 0.5 voxel;
        see the module docstring.

    Returns
    -------
    Contacts
    """
    v = check_voxel_size(voxel_size)
    lab = check_labels(labels, allow_gaps=True)
    offs = neighbour_offsets(connectivity)
    if int(min_links) < 0:
        raise InputError(f"min_links (smallest contact kept, voxel links) must be >= 0, got {min_links}")
    if not float(min_area_per_radius) >= 0:
        raise InputError(f"min_area_per_radius must be >= 0, got {min_area_per_radius}")
    n = int(lab.max())
    shape = lab.shape
    contact_vox = np.zeros(shape, bool)
    parts = []  # per offset: (flat index of p, label p, label q, offset id)
    for k, off in enumerate(offs):
        A, B = shifted_views(lab, off)
        m = (A != B) & (A > 0) & (B > 0)
        if not m.any():
            continue
        idx = np.flatnonzero(m)
        sub = np.unravel_index(idx, m.shape)
        # coordinates of p in the full volume
        p = [sub[d] + (0 if off[d] >= 0 else -off[d]) for d in range(3)]
        la, lb = A[m], B[m]
        pf = np.ravel_multi_index(p, shape)
        qf = np.ravel_multi_index([p[d] + off[d] for d in range(3)], shape)
        contact_vox.flat[pf] = True
        contact_vox.flat[qf] = True
        parts.append((pf, la, lb, np.full(pf.size, k, np.int8)))
        del A, B, m
    if not parts:
        return _empty(connectivity, v)
    pf = np.concatenate([p[0] for p in parts])
    la = np.concatenate([p[1] for p in parts]).astype(np.int64)
    lb = np.concatenate([p[2] for p in parts]).astype(np.int64)
    ok = np.concatenate([p[3] for p in parts])
    del parts
    blobs, _ = ndimage.label(contact_vox, structure=np.ones((3, 3, 3)))
    del contact_vox
    blob = blobs.flat[pf].astype(np.int64)
    del blobs
    lo, hi = np.minimum(la, lb), np.maximum(la, lb)
    key = (lo * (n + 1) + hi) * (blob.max() + 1) + blob
    ukey, inv = np.unique(key, return_inverse=True)
    nreg = ukey.size
    # link geometry in voxel units, (x, y, z)
    offs_arr = np.array(offs, float)  # (dz, dy, dx)
    off_xyz = offs_arr[:, ::-1]
    pz, py, px = np.unravel_index(pf, shape)
    mid = np.stack([px, py, pz], 1).astype(np.float64) + 0.5 * off_xyz[ok]
    sgn = np.where(la < lb, 1.0, -1.0)  # orient every link from the lower label to the higher
    unit = off_xyz[ok] / np.linalg.norm(off_xyz[ok], axis=1)[:, None] * sgn[:, None]
    is_face = (np.abs(offs_arr).sum(1) == 1)[ok]
    cnt = np.bincount(inv, minlength=nreg).astype(np.float64)
    faces = np.bincount(inv, weights=is_face.astype(float), minlength=nreg)
    mean = np.stack([np.bincount(inv, weights=mid[:, d], minlength=nreg) for d in range(3)], 1) / cnt[:, None]
    dvec = np.stack([np.bincount(inv, weights=unit[:, d], minlength=nreg) for d in range(3)], 1)
    rel = mid - mean[inv]
    cov = np.zeros((nreg, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = np.bincount(inv, weights=rel[:, i] * rel[:, j], minlength=nreg)
    cov /= cnt[:, None, None]
    w, vec = np.linalg.eigh(cov)  # ascending eigenvalues
    normal = vec[:, :, 0]
    dnorm = np.linalg.norm(dvec, axis=1)
    dunit = dvec / np.maximum(dnorm, 1e-300)[:, None]
    # degenerate: too few links, or points on a line (middle eigenvalue ~ 0)
    degenerate = (cnt < 3) | (w[:, 1] < 1e-3)
    normal = np.where(degenerate[:, None], dunit, normal)
    flip = np.sum(normal * dunit, axis=1) < 0
    normal[flip] *= -1
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    ra = ukey // (blob.max() + 1)
    a_lab, b_lab = ra // (n + 1), ra % (n + 1)
    # region index within the pair (regions sorted by key, so pairs are contiguous)
    pair_key = ra
    first = np.r_[True, pair_key[1:] != pair_key[:-1]]
    start = np.maximum.accumulate(np.where(first, np.arange(nreg), 0))
    region = np.arange(nreg) - start
    area_vox2 = cnt / np.abs(normal @ off_xyz.T).sum(1)  # links per unit area of a flat contact
    area_m2 = area_vox2 * v * v
    # the filter: links of the connectivity in use, and area per voxel of the pair's radius
    r_eq = np.cbrt(3.0 * np.bincount(lab.ravel(), minlength=n + 1) / (4.0 * np.pi))
    r_pair = 2.0 * r_eq[a_lab] * r_eq[b_lab] / np.maximum(r_eq[a_lab] + r_eq[b_lab], 1e-300)
    keep = (cnt >= int(min_links)) & (area_vox2 >= float(min_area_per_radius) * r_pair)
    point = mean * v
    if centroids is None:
        from fem_grains.imaging.morphology import centroids as _centroids

        centroids = _centroids(lab, v)
    cen = np.asarray(centroids, float)
    if cen.shape != (n, 3):
        raise InputError(f"centroids must have shape ({n}, 3), got {cen.shape}")
    br = cen[b_lab - 1] - cen[a_lab - 1]
    brn = np.linalg.norm(br, axis=1)
    branch = br / np.where(brn > 0, brn, np.nan)[:, None]
    alpha = np.degrees(np.arccos(np.clip(np.abs(np.sum(branch * normal, axis=1)), 0, 1)))
    c = Contacts(
        a=a_lab, b=b_lab, region=region, area_voxels=faces.astype(np.int64), area_m2=area_m2,
        normal=normal, point=point, n_links=cnt.astype(np.int64), branch=branch, alpha_deg=alpha,
        connectivity=connectivity, voxel_size=v,
    )
    if not keep.all():
        c = c.select(keep)
        # renumber regions within pairs after dropping
        pk = c.a * (n + 1) + c.b
        first = np.r_[True, pk[1:] != pk[:-1]] if len(c) else np.zeros(0, bool)
        start = np.maximum.accumulate(np.where(first, np.arange(len(c)), 0)) if len(c) else first
        c.region = np.arange(len(c)) - start
    return c


def _empty(connectivity, v):
    z = np.zeros(0, np.int64)
    f = np.zeros(0)
    e3 = np.zeros((0, 3))
    return Contacts(z, z, z, z, f, e3, e3, z, e3, f, connectivity, v)
