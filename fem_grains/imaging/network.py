"""Networks of stress-transmitting grains from geometry alone (thesis ch. 2.4).

* contact network: grains (nodes) linked by contacts;
* truss network: grains in at least one 3-cycle (three grains in mutual contact), the
  stability criterion (Tordesillas et al. 2010);
* force chains: truss grains satisfying the load-transmission criterion: among their truss
  contacts (contacts of a 3-cycle) whose normal lies within ``max_angle_deg`` (35 degrees) of the
  major principal direction, at least one contact lies below and one above the grain's centroid
  (along that direction), i.e. the grain is in a quasi-linear column of >= 3 grains;
* the vectorial volume of ch. 2.4.4: the qualifying contacts drawn as segments between the
  grains' centroids, intensity = contact area; maximum-intensity projections; low-pass filter;
  watershed that discards short lines; density of columns per planar section.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse

from fem_grains.errors import InputError
from fem_grains.imaging.contacts import Contacts

__all__ = ["Network", "contact_network", "vectorial_volume", "max_intensity_projection",
           "filter_projection", "column_density"]


@dataclass
class Network:
    """Result of :func:`contact_network`; per-grain arrays are indexed by ``label - 1``.

    Attributes
    ----------
    coordination : (N,) number of distinct contacting grains
    triangles : (N,) number of 3-cycles the grain is in
    in_contact, in_truss, in_chain : (N,) bool memberships of the three networks
    contact_truss : (M,) bool, contact (region) belongs to a 3-cycle
    contact_vertical : (M,) bool, normal within ``max_angle_deg`` of ``direction``
    contact_chain : (M,) bool, truss + vertical contact between two force-chain grains
    chains : (N,) int, force-chain cluster id (connected components of the chain contacts), 0 if none
    direction : (3,) unit major principal direction
    max_angle_deg : float
    """

    coordination: np.ndarray
    triangles: np.ndarray
    in_contact: np.ndarray
    in_truss: np.ndarray
    in_chain: np.ndarray
    contact_truss: np.ndarray
    contact_vertical: np.ndarray
    contact_chain: np.ndarray
    chains: np.ndarray
    direction: np.ndarray
    max_angle_deg: float

    def table_row(self) -> dict:
        """The Table 2-4 row: grains per network and percentages of the contact network."""
        nc = int(self.in_contact.sum())
        nt = int(self.in_truss.sum())
        nf = int(self.in_chain.sum())
        pct = (lambda k: 100.0 * k / nc if nc else 0.0)
        sizes = np.bincount(self.chains)[1:] if self.chains.max() > 0 else np.zeros(0, int)
        return dict(contact_network=nc, truss_network=nt, force_chains=nf,
                    truss_pct=pct(nt), force_chains_pct=pct(nf),
                    n_chain_clusters=int((sizes > 0).sum()),
                    n_truss_triangles=int(self.triangles.sum() // 3))


def contact_network(
    contacts: Contacts,
    centroids: np.ndarray,
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0),
    max_angle_deg: float = 35.0,
) -> Network:
    """Contact, truss and force-chain networks (stability and load-transmission criteria).

    Parameters
    ----------
    contacts
        Contacts of the labelled volume (one entry per contact region).
    centroids
        (N, 3) grain centroids in metres, row ``i`` for label ``i + 1``.
    direction
        Major principal (loading) direction; vertical ``z`` by default.
    max_angle_deg
        Largest angle between a contact normal and ``direction`` (thesis: 35 degrees).

    Returns
    -------
    Network
    """
    cen = np.asarray(centroids, float)
    if cen.ndim != 2 or cen.shape[1] != 3:
        raise InputError(f"centroids must have shape (N, 3), got {cen.shape}")
    if not 0 < max_angle_deg <= 90:
        raise InputError(f"max_angle_deg must be in (0, 90], got {max_angle_deg}")
    d = np.asarray(direction, float)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise InputError(f"direction must be a non-zero 3-vector, got {direction}")
    d = d / np.linalg.norm(d)
    n = cen.shape[0]
    a, b = contacts.a - 1, contacts.b - 1
    if len(contacts) and (a.max() >= n or b.max() >= n):
        raise InputError("contacts refer to labels beyond the centroid table")
    A = sparse.coo_matrix((np.ones(a.size), (a, b)), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64)  # symmetric, one link per contacting pair
    coord = np.asarray(A.sum(axis=1)).ravel().astype(int)
    common = A.multiply(A @ A).tocsr()  # common neighbours per linked pair = triangles on it
    tri = (np.asarray(common.sum(axis=1)).ravel() / 2).astype(int)
    in_contact = coord > 0
    in_truss = tri > 0
    ctri = np.asarray(common[a, b]).ravel() > 0 if len(contacts) else np.zeros(0, bool)
    cosang = np.abs(contacts.normal @ d) if len(contacts) else np.zeros(0)
    vert = cosang >= np.cos(np.radians(max_angle_deg))
    qual = ctri & vert
    # contact position relative to each grain's centroid along the direction
    pa = (contacts.point - cen[a]) @ d if len(contacts) else np.zeros(0)
    pb = (contacts.point - cen[b]) @ d if len(contacts) else np.zeros(0)
    below = np.bincount(a[qual & (pa < 0)], minlength=n) + np.bincount(b[qual & (pb < 0)], minlength=n)
    above = np.bincount(a[qual & (pa > 0)], minlength=n) + np.bincount(b[qual & (pb > 0)], minlength=n)
    in_chain = in_truss & (below > 0) & (above > 0)
    cchain = qual & in_chain[a] & in_chain[b] if len(contacts) else np.zeros(0, bool)
    chains = np.zeros(n, int)
    if cchain.any():
        G = sparse.coo_matrix((np.ones(cchain.sum()), (a[cchain], b[cchain])), shape=(n, n))
        _, comp = sparse.csgraph.connected_components(G, directed=False)
        ids = np.where(in_chain, comp + 1, 0)
        _, chains = np.unique(ids, return_inverse=True)
        if not (ids == 0).any():
            chains = chains + 1
    return Network(coord, tri, in_contact, in_truss, in_chain, ctri, vert, cchain, chains, d,
                   float(max_angle_deg))


def vectorial_volume(
    shape: tuple[int, int, int],
    centroids: np.ndarray,
    contacts: Contacts,
    select: np.ndarray,
    voxel_size: float,
) -> np.ndarray:
    """The vectorial volume (ch. 2.4.4): segments between the centroids of the grains of each
    selected contact, drawn into a volume of ``shape`` with intensity = contact area (voxel^2,
    :attr:`Contacts.area_vox2`); where segments cross, the larger area wins.

    Parameters
    ----------
    shape
        Image shape ``(nz, ny, nx)``.
    centroids
        (N, 3) centroids, metres.
    contacts
        Contacts.
    select
        (M,) bool, the contacts to draw (thesis: truss and near-vertical contacts).
    voxel_size
        Voxel edge, metres.

    Returns
    -------
    numpy.ndarray
        float32 volume.
    """
    vv = np.zeros(shape, np.float32)
    sel = np.flatnonzero(np.asarray(select, bool))
    if sel.size == 0:
        return vv
    p0 = centroids[contacts.a[sel] - 1] / voxel_size
    p1 = centroids[contacts.b[sel] - 1] / voxel_size
    val = contacts.area_vox2[sel].astype(np.float32)
    nstep = np.maximum(np.ceil(2 * np.linalg.norm(p1 - p0, axis=1)).astype(int), 1) + 1
    seg = np.repeat(np.arange(sel.size), nstep)
    t = np.arange(seg.size) - np.repeat(np.cumsum(nstep) - nstep, nstep)
    t = t / np.repeat(nstep - 1, nstep)
    pts = p0[seg] + (p1 - p0)[seg] * t[:, None]
    ijk = np.rint(pts[:, ::-1]).astype(int)  # (z, y, x)
    ok = np.all((ijk >= 0) & (ijk < np.array(shape)), axis=1)
    flat = np.ravel_multi_index(ijk[ok].T, shape)
    np.maximum.at(vv.reshape(-1), flat, val[seg][ok])
    return vv


def max_intensity_projection(volume: np.ndarray, axis: int = 1, start: int = 0,
                             thickness: int | None = None) -> np.ndarray:
    """Maximum-intensity projection of a slab ``[start, start + thickness)`` along ``axis``."""
    vol = np.asarray(volume)
    if vol.ndim != 3:
        raise InputError(f"volume must be 3D, got shape {vol.shape}")
    n = vol.shape[axis]
    th = n if thickness is None else int(thickness)
    if not 0 <= start < n or th < 1:
        raise InputError(f"slab start={start}, thickness={thickness} outside the {n} slices")
    sl = [slice(None)] * 3
    sl[axis] = slice(start, min(n, start + th))
    return vol[tuple(sl)].max(axis=axis)


def filter_projection(mip: np.ndarray, sigma_vox: float = 2.0, min_length_vox: float = 60.0,
                      vertical_axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Low-pass filter a projection, then keep the bright line networks at least
    ``min_length_vox`` long along the vertical (shorter, unconnected lines are discarded).

    The filtered image is thresholded (Otsu over its non-background values) and split into
    catchment basins of ``-filtered`` flooded from the connected bright regions (a marker
    watershed confined to the bright mask, which separates the line networks); a basin is kept
    when its vertical extent reaches ``min_length_vox``.

    Returns
    -------
    filtered : the Gaussian low-pass filtered projection
    kept : int labels of the kept line networks (0 elsewhere)
    """
    from skimage.filters import threshold_otsu
    from skimage.segmentation import watershed

    m = np.asarray(mip, np.float32)
    if m.ndim != 2:
        raise InputError(f"projection must be 2D, got shape {m.shape}")
    f = ndimage.gaussian_filter(m, sigma_vox)
    if not f.max() > 0:
        return f, np.zeros(m.shape, np.int32)
    nz = f[f > 0.01 * f.max()]
    thr = threshold_otsu(nz) if nz.size > 1 and np.ptp(nz) > 0 else 0.5 * f.max()
    mask = f > thr
    markers, _ = ndimage.label(mask, structure=np.ones((3, 3)))
    regions = watershed(-f, markers, mask=mask)
    objs = ndimage.find_objects(regions)
    keep = np.zeros(regions.max() + 1, bool)
    for i, sl in enumerate(objs):
        if sl is not None and sl[vertical_axis].stop - sl[vertical_axis].start >= min_length_vox:
            keep[i + 1] = True
    kept = np.where(keep[regions], regions, 0).astype(np.int32)
    return f, kept


def column_density(volume: np.ndarray, section_vox: int = 60, sigma_vox: float = 2.0) -> float:
    """Mean number of columns crossing a horizontal planar section of ``section_vox^2`` voxels.

    The vectorial volume is low-pass filtered, thresholded (Otsu), and in every horizontal slice
    the 2D connected components (column cross-sections) are counted; the count per slice is
    scaled to a ``section_vox x section_vox`` section (thesis: 60^2 voxels, about d50^2) and
    averaged over the slices.
    """
    from skimage.filters import threshold_otsu

    vol = np.asarray(volume, np.float32)
    if vol.ndim != 3:
        raise InputError(f"volume must be 3D, got shape {vol.shape}")
    if not vol.max() > 0:
        return 0.0
    f = ndimage.gaussian_filter(vol, sigma_vox)
    nz = f[f > 0.01 * f.max()]
    thr = threshold_otsu(nz) if nz.size > 1 and np.ptp(nz) > 0 else 0.5 * f.max()
    mask = f > thr
    counts = np.array([ndimage.label(mask[k])[1] for k in range(mask.shape[0])], float)
    area = mask.shape[1] * mask.shape[2]
    return float(counts.mean() * section_vox**2 / area)
