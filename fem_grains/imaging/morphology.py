"""Per-grain morphology of a labelled volume (thesis ch. 2.3.3 and 3.5.2).

Volume (voxel count), centroid, principal axes by PCA of the voxel cloud and elongation index
``EI = b / a`` (Eq. 2-2), surface area by marching cubes and sphericity
``S = (36 pi V^2)^(1/3) / SA`` (Eq. 2-3), inertia tensor with its eigenvalues and eigenvectors
(Eq. 3-8), and whether the grain touches the image border (then its size and shape are those of
the visible part only).

Axis lengths: the PCA variances ``lambda`` of the voxel cloud give full axis lengths
``2 sqrt(5 lambda)``, exact for a solid ellipsoid. Moments are accumulated in one compiled
pass, so memory stays at the label volume whatever its size.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fem_grains.errors import InputError
from fem_grains.imaging.contacts import check_labels
from fem_grains.imaging.segment import check_voxel_size

__all__ = ["GrainTable", "moments", "centroids", "surface_areas", "grain_properties", "border_labels"]


def moments(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroth, first and second raw moments of each label's voxel centres (voxel units).

    One compiled pass over the volume (:func:`fem_grains.imaging._kernels.label_moments`).

    Returns
    -------
    count : (N,) voxel counts of labels 1..N
    first : (N, 3) sums of (x, y, z)
    second : (N, 3, 3) sums of the outer products of (x, y, z)
    """
    from fem_grains.imaging._kernels import label_moments

    lab = np.ascontiguousarray(labels, dtype=np.int32)
    n = int(lab.max())
    cnt, ref, r1, r2 = label_moments(lab, n)
    cnt, ref, r1, r2 = cnt[1:], ref[1:], r1[1:], r2[1:]
    ref = np.where(cnt[:, None] > 0, ref, 0.0)
    # shift back: sum (r + c)(r + c)^T = S2 + S1 c^T + c S1^T + n c c^T
    m2 = np.zeros((cnt.size, 3, 3))
    idx = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
    for k, (i, j) in enumerate(idx):
        m2[:, i, j] = m2[:, j, i] = r2[:, k]
    s1 = r1 + cnt[:, None] * ref
    s2 = (m2 + r1[:, :, None] * ref[:, None, :] + ref[:, :, None] * r1[:, None, :]
          + cnt[:, None, None] * ref[:, :, None] * ref[:, None, :])
    return cnt, s1, s2


def centroids(labels: np.ndarray, voxel_size: float) -> np.ndarray:
    """Centroids (N, 3) of labels 1..N in metres, (x, y, z); NaN for absent labels."""
    v = check_voxel_size(voxel_size)
    cnt, s1, _ = moments(labels)
    with np.errstate(invalid="ignore", divide="ignore"):
        return s1 / cnt[:, None] * v


def border_labels(labels: np.ndarray) -> np.ndarray:
    """Boolean (N,) array: label ``i + 1`` has a voxel on a face of the image."""
    lab = np.asarray(labels)
    n = int(lab.max())
    faces = [lab[0], lab[-1], lab[:, 0], lab[:, -1], lab[:, :, 0], lab[:, :, -1]]
    hit = np.zeros(n + 1, bool)
    for f in faces:
        hit[np.unique(f)] = True
    return hit[1:]


def surface_areas(labels: np.ndarray, voxel_size: float, smooth_sigma: float = 1.0,
                  progress: bool = False) -> np.ndarray:
    """Surface area of each grain by marching cubes (m^2).

    Each grain's mask is cropped with a margin, smoothed by a Gaussian of ``smooth_sigma``
    voxels (removing the staircase, which otherwise over-estimates the area of a sphere by
    ~ 9 %), and triangulated at the 0.5 iso-level. Faces on the image border are not closed:
    the area is that of the visible surface plus the cut section.
    """
    from skimage.measure import marching_cubes, mesh_surface_area

    from fem_grains.imaging.progress import Progress

    v = check_voxel_size(voxel_size)
    lab = np.asarray(labels)
    n = int(lab.max())
    out = np.full(n, np.nan)
    objs = ndimage.find_objects(lab)
    pad = int(np.ceil(3 * smooth_sigma)) + 2
    bar = Progress(n, "surface areas", enabled=progress)
    for i, sl in enumerate(objs):
        bar.update(i + 1)
        if sl is None:
            continue
        crop = lab[sl] == i + 1
        m = np.pad(crop, pad).astype(np.float32)
        if smooth_sigma > 0:
            m = ndimage.gaussian_filter(m, smooth_sigma)
        if m.max() <= 0.5 or m.min() >= 0.5:
            out[i] = 0.0
            continue
        with warnings.catch_warnings():  # skimage 0.26 + numpy 2.5: shape-setting deprecation
            warnings.simplefilter("ignore", DeprecationWarning)
            verts, faces, _, _ = marching_cubes(m, 0.5)
            out[i] = mesh_surface_area(verts, faces) * v * v
    bar.close()
    return out


@dataclass
class GrainTable:
    """Per-grain properties, row ``i`` for label ``i + 1`` (SI units, coordinates (x, y, z)).

    Attributes
    ----------
    label : (N,) int
    volume_voxels : (N,) int
    volume_m3 : (N,)
    centroid : (N, 3) metres
    surface_m2 : (N,) marching-cubes surface area
    sphericity : (N,) Eq. 2-3
    axes : (N, 3, 3) principal axes as columns, major, intermediate, minor
    axis_lengths : (N, 3) full lengths (m) of the major, intermediate, minor axes
    ei : (N,) elongation index b / a, Eq. 2-2
    inertia : (N, 3, 3) inertia tensor about the centroid, kg m^2 (Eq. 3-8)
    inertia_eigvals : (N, 3) I1 >= I2 >= I3
    inertia_eigvecs : (N, 3, 3) matching eigenvectors as columns
    touches_border : (N,) bool
    density : kg/m^3 used for the inertia
    """

    label: np.ndarray
    volume_voxels: np.ndarray
    volume_m3: np.ndarray
    centroid: np.ndarray
    surface_m2: np.ndarray
    sphericity: np.ndarray
    axes: np.ndarray
    axis_lengths: np.ndarray
    ei: np.ndarray
    inertia: np.ndarray
    inertia_eigvals: np.ndarray
    inertia_eigvecs: np.ndarray
    touches_border: np.ndarray
    density: float

    def __len__(self) -> int:
        return int(self.label.shape[0])


def grain_properties(
    labels: np.ndarray,
    voxel_size: float,
    density: float = 2650.0,
    surface: bool = True,
    smooth_sigma: float = 1.0,
    progress: bool = False,
) -> GrainTable:
    """Morphology of every grain of a labelled volume.

    Parameters
    ----------
    labels
        3D int labels 1..N (no gaps), 0 void.
    voxel_size
        Voxel edge, metres.
    density
        Grain density for the inertia tensor, kg/m^3 (quartz 2650).
    surface
        Compute surface areas and sphericity (marching cubes; the slow part).
    smooth_sigma
        Gaussian smoothing of each grain mask before marching cubes, voxels.
    progress
        Progress bar on stderr for the surface step.

    Returns
    -------
    GrainTable
    """
    v = check_voxel_size(voxel_size)
    if not density > 0:
        raise InputError(f"density must be positive, got {density}")
    lab = check_labels(labels)
    cnt, s1, s2 = moments(lab)
    n = cnt.size
    mean = s1 / cnt[:, None]
    # covariance of voxel centres plus the variance of a uniform unit voxel (1/12 per axis)
    cov = s2 / cnt[:, None, None] - mean[:, :, None] * mean[:, None, :] + np.eye(3) / 12.0
    w, vec = np.linalg.eigh(cov)
    w, vec = w[:, ::-1], vec[:, :, ::-1]  # major first
    lengths = 2.0 * np.sqrt(5.0 * np.maximum(w, 0)) * v
    ei = lengths[:, 1] / lengths[:, 0]  # Eq. 2-2: EI = b / a
    mass = cnt * v**3 * density
    c = cov * v * v  # m^2, includes each voxel's own extent
    tr = np.trace(c, axis1=1, axis2=2)
    inertia = mass[:, None, None] * (tr[:, None, None] * np.eye(3) - c)  # Eq. 3-8
    iw, ivec = np.linalg.eigh(inertia)
    iw, ivec = iw[:, ::-1], ivec[:, :, ::-1]
    vol = cnt * v**3
    if surface:
        sa = surface_areas(lab, v, smooth_sigma, progress)
        sph = np.cbrt(36 * np.pi * vol**2) / sa  # Eq. 2-3
    else:
        sa = np.full(n, np.nan)
        sph = np.full(n, np.nan)
    return GrainTable(
        label=np.arange(1, n + 1), volume_voxels=cnt.astype(np.int64), volume_m3=vol,
        centroid=mean * v, surface_m2=sa, sphericity=sph, axes=vec, axis_lengths=lengths, ei=ei,
        inertia=inertia, inertia_eigvals=iw, inertia_eigvecs=ivec,
        touches_border=border_labels(lab), density=float(density),
    )
