"""Synthetic micro-CT volumes of granular packings with known truth.

The thesis's tomograms are not available, so tests, demos and benchmarks make their own ground
truth. Every generator returns a :class:`SyntheticSample`:

``image``
    float32 grey image, shape ``(nz, ny, nx)`` (axis 0 is the vertical ``z``), solid bright
    (void ~ 0, solid ~ ``contrast``), with partial-volume blur and Gaussian noise.
``labels``
    int32 true labels, 1..N for grains, 0 for void (grains cut by the image border are kept).
``voxel_size``
    voxel edge length in metres.
``pairs``
    (M, 2) int array of true contacting label pairs, ``a < b``.
``normals``
    (M, 3) unit contact normals in ``(x, y, z)`` order, pointing from grain ``a`` to ``b``.
``areas``
    (M,) true contact areas in m^2.
``points``
    (M, 3) contact centres in metres, ``(x, y, z)``.
``centres``, ``radii``
    (N, 3) grain centres (m, ``(x, y, z)``) and (N,) nominal radii (m) of label ``i + 1``
    (the sphere radius; for ellipsoids and irregular grains the radius of the sphere they
    replace).
``kind``
    the generator's name.

Coordinates: voxel ``[k, j, i]`` has its centre at ``(x, y, z) = (i, j, k) * voxel_size``.

Spheres are split along the radical (power) plane, so the contact of two overlapping spheres is
a flat disc with a closed-form area and normal. Ellipsoids and irregular grains (perturbed by
random low-order harmonics, with optional concave dents) are split by the smaller normalised
implicit function; their truth (normal and area) is integrated from the implicit functions with
a smeared delta function, accurate to a few percent at 30 voxels per diameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from fem_grains.errors import InputError

__all__ = [
    "SyntheticSample",
    "sphere_packing",
    "lattice_packing",
    "ellipsoid_packing",
    "irregular_packing",
    "render_image",
]


@dataclass
class SyntheticSample:
    """A synthetic micro-CT sample with its true labels and contacts (see module docstring)."""

    image: np.ndarray
    labels: np.ndarray
    voxel_size: float
    pairs: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    points: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    kind: str = "spheres"
    params: dict = field(default_factory=dict)

    @property
    def n_grains(self) -> int:
        """Number of grain labels."""
        return int(self.radii.shape[0])


# --------------------------------------------------------------------------------------------
# packing of sphere centres
# --------------------------------------------------------------------------------------------


def _pair_geometry(pos, box, i, j):
    d = pos[j] - pos[i]
    d -= box * np.round(d / box)
    dist = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    return d, dist


def relax_centres(pos: np.ndarray, rad: np.ndarray, box: np.ndarray, iters: int, gap_min: float = 0.0,
                  bonds: np.ndarray | None = None, overlap: np.ndarray | None = None, step: float = 0.5,
                  tol: float = 1e-3) -> tuple[np.ndarray, float]:
    """Move spheres (periodic box) until pair separations meet their targets.

    Without ``bonds`` overlaps are removed (pairs pushed to ``rad_i + rad_j + gap_min``). With a
    fixed ``bonds`` array (K, 2) and their ``overlap`` range (K, 2), bonded pairs are pulled or
    pushed until their overlap is in range and every other pair is pushed ``gap_min`` apart.
    Vectorised over pairs. Used by the synthetic images here and by
    :func:`fem_grains.meshing.packings.random_dense_sites`.

    Parameters
    ----------
    pos : (n, 3) float array
        Centres, in any length unit (voxels here, metres in packings); moved in place.
    rad : (n,) float array
        Radii, same unit.
    box : (3,) float array
        Periodic box size, same unit.
    iters : int
        Largest number of relaxation sweeps.
    gap_min, bonds, overlap, step, tol
        Target gap, bonded pairs and their overlap range, relaxation factor, stop tolerance
        (largest violation, same unit).

    Returns
    -------
    pos : (n, 3) float array
    worst : float
        Largest remaining violation.
    """
    rmax = rad.max()
    bond_key = None
    if bonds is not None and len(bonds):
        bond_key = np.sort(bonds[:, 0].astype(np.int64) * len(rad) + bonds[:, 1])
    worst = 0.0
    for _ in range(iters):
        pos %= box
        tree = cKDTree(pos, boxsize=box)
        pr = tree.query_pairs(2 * rmax + gap_min + 1e-9, output_type="ndarray")
        if bond_key is not None:
            key = pr[:, 0].astype(np.int64) * len(rad) + pr[:, 1]
            pr = pr[~np.isin(key, bond_key)]
            pr = np.concatenate([pr, bonds]) if pr.size else bonds
        if pr.size == 0:
            break
        i, j = pr[:, 0], pr[:, 1]
        d, dist = _pair_geometry(pos, box, i, j)
        push = np.maximum(rad[i] + rad[j] + gap_min - dist, 0.0)
        if bond_key is not None:
            nb = len(bonds)
            # bonded pairs: overlap within [overlap[:, 0], overlap[:, 1]] (slack keeps it feasible)
            cb = rad[i[-nb:]] + rad[j[-nb:]] - dist[-nb:]
            push[-nb:] = cb - np.clip(cb, overlap[:, 0], overlap[:, 1])
        worst = float(np.abs(push).max())
        if worst < tol:
            break
        u = d / dist[:, None] * (step * 0.5 * push)[:, None]
        disp = np.zeros_like(pos)
        np.add.at(disp, i, -u)
        np.add.at(disp, j, u)
        pos += disp
    return pos % box, worst


def _sphere_centres(shape, diameter_vox, polydispersity, solid_fraction, rng, overlap_frac, gap_min):
    """Dense random polydisperse packing: overlap removal, then bonding to a chosen overlap."""
    box = np.array(shape[::-1], dtype=float)  # (x, y, z) extents in voxels
    r_mean = diameter_vox / 2.0
    vol = float(np.prod(box))
    # radii uniform in [1 - p, 1 + p] * r_mean; number from the target solid fraction
    mean_r3 = r_mean**3 * (1 + polydispersity**2)  # E[(1+u)^3] ~ 1 + 3 var for uniform u
    n = max(2, int(round(solid_fraction * vol / (4.0 / 3.0 * math.pi * mean_r3))))
    rad = r_mean * (1 + polydispersity * rng.uniform(-1, 1, n))
    pos = rng.uniform(0, 1, (n, 3)) * box
    # grow the radii in stages while removing overlaps (a Lubachevsky-Stillinger-like compression)
    for sc in np.linspace(0.6, 1.0, 9):
        pos, _ = relax_centres(pos, rad * sc, box, 60)
    pos, _ = relax_centres(pos, rad, box, 200)
    # near-contacts (gap < gap_min) become contacts with a small overlap whose contact disc has
    # radius ~ overlap_frac * r_min (+-25 %); all other pairs are pushed at least gap_min apart. Pairs
    # that fall into the ambiguous range while the bonds tighten are bonded too (outer loop).
    bonds = np.zeros((0, 2), np.int64)
    for _ in range(6):
        tree = cKDTree(pos, boxsize=box)
        pr = tree.query_pairs(2 * rad.max() + gap_min, output_type="ndarray")
        _, dist = _pair_geometry(pos, box, pr[:, 0], pr[:, 1])
        near = pr[dist < rad[pr[:, 0]] + rad[pr[:, 1]] + gap_min - 0.05]
        new = np.unique(np.concatenate([bonds, near]), axis=0)
        if len(new) == len(bonds) and len(bonds):
            break
        bonds = new
        ri, rj = rad[bonds[:, 0]], rad[bonds[:, 1]]
        a = overlap_frac * np.minimum(ri, rj)
        lens = a * a * (ri + rj) / (2 * ri * rj)  # small-overlap lens: a^2 = 2 R* delta
        overlap = np.stack([0.5 * lens, 1.5 * lens], 1)  # disc radius within ~ +-25 %
        pos, _ = relax_centres(pos, rad, box, 300, gap_min=gap_min, bonds=bonds, overlap=overlap, tol=0.05)
    return pos, rad


# --------------------------------------------------------------------------------------------
# rendering
# --------------------------------------------------------------------------------------------


def _grid(lo, hi):
    z, y, x = np.ogrid[lo[2] : hi[2], lo[1] : hi[1], lo[0] : hi[0]]
    return x.astype(np.float32), y.astype(np.float32), z.astype(np.float32)


def _bbox(c, r, shape):
    lo = np.maximum(np.floor(c - r - 2).astype(int), 0)
    hi = np.minimum(np.ceil(c + r + 3).astype(int), np.array(shape[::-1]))
    return lo, hi


def _render_spheres(shape, pos, rad):
    """Labels by the smallest power distance |x-c|^2 - R^2 (radical-plane split), signed distance."""
    labels = np.zeros(shape, np.int32)
    best = np.zeros(shape, np.float32)  # power distance of the current owner (<= 0 inside)
    sd = np.full(shape, 4.0, np.float32)  # signed distance to the union, clipped at 4 voxels
    for k in range(pos.shape[0]):
        lo, hi = _bbox(pos[k], rad[k], shape)
        if np.any(hi <= lo):
            continue
        x, y, z = _grid(lo, hi)
        c = pos[k].astype(np.float32)
        d2 = (x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2
        p = d2 - np.float32(rad[k] ** 2)
        sl = (slice(lo[2], hi[2]), slice(lo[1], hi[1]), slice(lo[0], hi[0]))
        own = p < best[sl]
        best[sl][own] = p[own]
        labels[sl][own] = k + 1
        np.minimum(sd[sl], np.sqrt(d2) - np.float32(rad[k]), out=sd[sl])
    return labels, sd


def _render_implicit(shape, pos, rad, funcs):
    """Labels by the smallest normalised implicit function s_i(x) (< 0 inside), signed distance."""
    labels = np.zeros(shape, np.int32)
    best = np.zeros(shape, np.float32)
    sd = np.full(shape, 4.0, np.float32)
    for k in range(pos.shape[0]):
        lo, hi = _bbox(pos[k], rad[k] * funcs[k].extent, shape)
        if np.any(hi <= lo):
            continue
        x, y, z = _grid(lo, hi)
        s = funcs[k](x, y, z)
        sl = (slice(lo[2], hi[2]), slice(lo[1], hi[1]), slice(lo[0], hi[0]))
        own = s < best[sl]
        best[sl][own] = s[own]
        labels[sl][own] = k + 1
        np.minimum(sd[sl], s * np.float32(rad[k]), out=sd[sl])
    return labels, sd


def render_image(
    signed_distance: np.ndarray,
    blur_sigma: float = 0.8,
    contrast: float = 1.0,
    noise: float = 0.125,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Grey image from a signed distance to the solid (voxel units, < 0 inside).

    Partial volume: the solid fraction of a voxel is ``clip(0.5 - sd, 0, 1)``; then a Gaussian
    point-spread function of ``blur_sigma`` voxels, then additive Gaussian noise of standard
    deviation ``noise`` (so the contrast-to-noise ratio is ``contrast / noise``).

    Parameters
    ----------
    signed_distance
        3D float array, voxel units.
    blur_sigma
        PSF standard deviation in voxels (>= 0).
    contrast
        Solid minus void intensity (> 0).
    noise
        Noise standard deviation (>= 0), same units as ``contrast``.
    rng
        Random generator (default: seeded 0).

    Returns
    -------
    numpy.ndarray
        float32 image.
    """
    if blur_sigma < 0 or noise < 0 or not contrast > 0:
        raise InputError("render_image: need blur_sigma >= 0, noise >= 0, contrast > 0")
    rng = np.random.default_rng(0) if rng is None else rng
    img = np.clip(np.float32(0.5) - signed_distance, 0, 1).astype(np.float32)
    if blur_sigma > 0:
        img = ndimage.gaussian_filter(img, blur_sigma, output=np.float32)
    img *= np.float32(contrast)
    if noise > 0:
        img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(noise)
    return img


# --------------------------------------------------------------------------------------------
# truth
# --------------------------------------------------------------------------------------------


def _sphere_truth(pos, rad, shape, touch_tol=0.0):
    """Sphere pairs in contact: radical-plane disc normal, area pi a^2 and centre (voxel units).

    Pairs closer than ``Ri + Rj + touch_tol`` count (``touch_tol`` > 0: touching at the image
    resolution; a pair that does not overlap has area 0 and its point midway across the gap).
    Contacts are kept when their disc reaches into the image (centre within ``a / 2`` of it).
    """
    tree = cKDTree(pos)
    pr = tree.query_pairs(2 * rad.max() + touch_tol, output_type="ndarray")
    if pr.size == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
    i, j = pr[:, 0], pr[:, 1]
    d = pos[j] - pos[i]
    dist = np.linalg.norm(d, axis=1)
    keep = dist < rad[i] + rad[j] + touch_tol
    i, j, d, dist = i[keep], j[keep], d[keep], dist[keep]
    n = d / dist[:, None]
    over = dist < rad[i] + rad[j]
    # radical plane at distance t from centre i: t = (d^2 + Ri^2 - Rj^2) / (2 d)
    t = np.where(over, (dist**2 + rad[i] ** 2 - rad[j] ** 2) / (2 * dist), rad[i] + 0.5 * (dist - rad[i] - rad[j]))
    a2 = np.where(over, np.maximum(rad[i] ** 2 - t**2, 0.0), 0.0)
    pts = pos[i] + n * t[:, None]
    ext = np.array(shape[::-1], float) - 1
    m = 0.5 * np.sqrt(a2)[:, None]
    inside = np.all((pts >= -m) & (pts <= ext + m), axis=1)
    i, j, n, a2, pts = i[inside], j[inside], n[inside], a2[inside], pts[inside]
    return np.stack([i + 1, j + 1], 1), n, math.pi * a2, pts


def _implicit_truth(labels, pos, rad, funcs, tree_r):
    """Truth for implicit grains: pairs whose interiors overlap; normal and area by a smeared delta.

    For each overlapping pair the interface is g = s_j - s_i = 0 inside both grains; the area is
    the integral of delta(h) |grad h| dV with h = g * R (length units), the normal the normalised
    integral of delta(h) grad h dV (the area-weighted mean normal).
    """
    shape = labels.shape
    tree = cKDTree(pos)
    ext = max(f.extent for f in funcs)
    pr = tree.query_pairs(tree_r * ext, output_type="ndarray")
    out_p, out_n, out_a, out_c = [], [], [], []
    ra = np.array([rad[k] * funcs[k].extent for k in range(len(funcs))])
    if pr.size:
        dist = np.linalg.norm(pos[pr[:, 1]] - pos[pr[:, 0]], axis=1)
        pr = pr[dist < ra[pr[:, 0]] + ra[pr[:, 1]]]
    for a, b in pr:
        # the interface lies in the intersection of the two bounding boxes
        lo = np.maximum(np.floor(np.maximum(pos[a] - ra[a], pos[b] - ra[b]) - 2).astype(int), 0)
        hi = np.minimum(np.ceil(np.minimum(pos[a] + ra[a], pos[b] + ra[b]) + 3).astype(int), np.array(shape[::-1]))
        if np.any(hi - lo < 3):
            continue
        x, y, z = _grid(lo, hi)
        sa = funcs[a](x, y, z)
        sb = funcs[b](x, y, z)
        both = (sa < 0) & (sb < 0)
        if not both.any():
            continue
        rs = 0.5 * (rad[a] + rad[b])
        h = (sb - sa) * rs  # > 0 on a's side
        gz, gy, gx = np.gradient(h)
        gnorm = np.sqrt(gx * gx + gy * gy + gz * gz) + 1e-12
        w = 1.5  # half-width of the cosine delta, voxels
        band = (np.abs(h) < w) & (sa + sb < 0.0)  # near g = 0 and inside both (s_a ~ s_b there)
        delta = np.where(band, (1 + np.cos(np.pi * h / w)) / (2 * w), 0.0)
        area = float(np.sum(delta * gnorm))
        if area <= 0.5:
            continue
        nv = -np.array([np.sum(delta * gx), np.sum(delta * gy), np.sum(delta * gz)])  # a -> b
        nv /= np.linalg.norm(nv)
        wsum = delta.sum()
        zz, yy, xx = np.broadcast_arrays(z, y, x)
        c = np.array([np.sum(delta * xx), np.sum(delta * yy), np.sum(delta * zz)]) / wsum
        out_p.append((a + 1, b + 1))
        out_n.append(nv)
        out_a.append(area)
        out_c.append(c)
    if not out_p:
        return np.zeros((0, 2), int), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
    return np.array(out_p), np.array(out_n), np.array(out_a), np.array(out_c)


def _check(shape, voxel_size, **positive):
    if len(shape) != 3 or min(shape) < 8:
        raise InputError(f"shape must be three sizes >= 8 voxels, got {shape}")
    if not voxel_size > 0 or not math.isfinite(voxel_size):
        raise InputError(f"voxel_size must be a positive length in metres, got {voxel_size}")
    for k, v in positive.items():
        if not (v > 0 and math.isfinite(v)):
            raise InputError(f"{k} must be positive, got {v}")


def _finish(kind, labels, sd, pos, rad, truth, voxel_size, image_kw, rng, params):
    image = render_image(sd, rng=rng, **image_kw)
    pairs, normals, areas, pts = truth
    return SyntheticSample(
        image=image,
        labels=labels,
        voxel_size=float(voxel_size),
        pairs=pairs.astype(np.int64).reshape(-1, 2),
        normals=np.asarray(normals, float).reshape(-1, 3),
        areas=np.asarray(areas, float) * voxel_size**2,
        points=np.asarray(pts, float).reshape(-1, 3) * voxel_size,
        centres=pos * voxel_size,
        radii=rad * voxel_size,
        kind=kind,
        params=params,
    )


# --------------------------------------------------------------------------------------------
# public generators
# --------------------------------------------------------------------------------------------


def sphere_packing(
    shape: tuple[int, int, int] = (120, 120, 120),
    diameter_vox: float = 30.0,
    polydispersity: float = 0.15,
    solid_fraction: float = 0.50,
    contact_radius_frac: float = 0.3,
    gap_min_vox: float = 1.5,
    voxel_size: float = 5e-6,
    blur_sigma: float = 0.8,
    contrast: float = 1.0,
    noise: float = 0.125,
    seed: int = 0,
) -> SyntheticSample:
    """Dense random packing of polydisperse touching spheres.

    Radii are uniform in ``[1 - p, 1 + p] * diameter_vox / 2``; centres come from overlap removal
    while the radii grow (periodic box), then near-contacts (gap < ``gap_min_vox``) are bonded
    to a small overlap whose contact disc has radius ~ ``contact_radius_frac * min(Ri, Rj)``
    (+-25 %) and other pairs are pushed ``gap_min_vox`` apart (to within ~0.5 voxel), so that
    contacts are unambiguous at the image resolution. A few bonded pairs may stay up to half a
    voxel apart; they touch at the image resolution and are true (point, area 0) contacts. The
    default gives a mean coordination
    number of about 5.5 and a rendered solid fraction of about 0.5 (the overlaps add a little). Grains are cut by the image border (no wrap-around).

    Parameters
    ----------
    shape
        Image shape ``(nz, ny, nx)`` in voxels.
    diameter_vox
        Mean grain diameter in voxels.
    polydispersity
        Half-width ``p`` of the radius distribution relative to the mean, in [0, 0.5).
    solid_fraction
        Solid fraction of the non-overlapping packing before bonding (0.3 to 0.62; above ~0.55
        the gap constraint can no longer be met everywhere).
    contact_radius_frac
        Contact disc radius over the smaller sphere radius, in (0, 0.6].
    gap_min_vox
        Minimum gap between non-contacting spheres, voxels.
    voxel_size
        Voxel edge in metres.
    blur_sigma, contrast, noise
        Image formation, see :func:`render_image`.
    seed
        Random seed.

    Returns
    -------
    SyntheticSample
    """
    _check(shape, voxel_size, diameter_vox=diameter_vox, solid_fraction=solid_fraction)
    if not 0 <= polydispersity < 0.5:
        raise InputError(f"polydispersity must be in [0, 0.5), got {polydispersity}")
    if not 0.3 <= solid_fraction <= 0.62:
        raise InputError(f"solid_fraction must be in [0.3, 0.62], got {solid_fraction}")
    if not 0 < contact_radius_frac <= 0.6:
        raise InputError(f"contact_radius_frac must be in (0, 0.6], got {contact_radius_frac}")
    rng = np.random.default_rng(seed)
    pos, rad = _sphere_centres(shape, diameter_vox, polydispersity, solid_fraction, rng, contact_radius_frac,
                               gap_min_vox)
    labels, sd = _render_spheres(shape, pos, rad)
    # the relaxation leaves a few intended contacts a fraction of a voxel apart (none between
    # 0.5 and ~1 voxel): they touch at the image resolution and count as (point) contacts
    truth = _sphere_truth(pos, rad, shape, touch_tol=0.5)
    return _finish(
        "spheres", labels, sd, pos, rad, truth, voxel_size,
        dict(blur_sigma=blur_sigma, contrast=contrast, noise=noise), rng,
        dict(diameter_vox=diameter_vox, polydispersity=polydispersity, solid_fraction=solid_fraction, seed=seed),
    )


def lattice_packing(
    lattice: str = "fcc",
    cells: int = 3,
    diameter_vox: float = 30.0,
    overlap_frac: float = 0.3,
    voxel_size: float = 5e-6,
    blur_sigma: float = 0.8,
    contrast: float = 1.0,
    noise: float = 0.125,
    seed: int = 0,
    gap_vox: float = 0.0,
    vertical: str = "001",
) -> SyntheticSample:
    """FCC or BCC array of equal spheres, axes aligned with the voxel grid, slightly overlapping.

    The contacts are the 12 (FCC, along <110>) or 8 (BCC, along <111>) nearest neighbours; the
    contact disc radius is ``overlap_frac * R``. The image holds ``cells`` unit cells per side
    plus half a sphere of margin, so the lattice is centred and border grains are cut.

    Parameters
    ----------
    lattice
        ``"fcc"`` or ``"bcc"``.
    cells
        Number of unit cells per side (>= 1).
    diameter_vox
        Sphere diameter in voxels.
    overlap_frac
        Contact disc radius over the sphere radius, in (0, 0.6].
    voxel_size, blur_sigma, contrast, noise, seed
        As in :func:`sphere_packing`.
    gap_vox
        If > 0, neighbours do not overlap but are ``gap_vox`` voxels apart (point contacts at
        the image resolution: true pairs are the nearest neighbours, areas 0). This is the
        case where 6-connectivity misses oblique contacts (ch. 2.3.1).
    vertical
        Lattice direction along the image's z: ``"001"`` (axes aligned with the voxel grid) or
        ``"110"`` (rotated 45 degrees about x; an FCC array then has one contact straight above
        and one below every grain plus 3-cycles: every interior grain is in a force chain).

    Returns
    -------
    SyntheticSample
    """
    if vertical not in ("001", "110"):
        raise InputError(f"vertical must be '001' or '110', got {vertical!r}")
    if lattice not in ("fcc", "bcc"):
        raise InputError(f"lattice must be 'fcc' or 'bcc', got {lattice!r}")
    if int(cells) < 1:
        raise InputError(f"cells must be >= 1, got {cells}")
    if not 0 < overlap_frac <= 0.6:
        raise InputError(f"overlap_frac must be in (0, 0.6], got {overlap_frac}")
    R = diameter_vox / 2.0
    a_c = overlap_frac * R
    d_nn = 2 * math.sqrt(R * R - a_c * a_c)  # centre distance giving disc radius a_c
    if gap_vox > 0:
        d_nn = 2 * R + gap_vox
    if lattice == "fcc":
        a = d_nn * math.sqrt(2.0)
        basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    else:
        a = d_nn * 2 / math.sqrt(3.0)
        basis = np.array([[0, 0, 0], [0.5, 0.5, 0.5]])
    cells = int(cells)
    margin = 0.5 * R
    n = int(math.ceil(cells * a + 2 * margin)) + 1
    shape = (n, n, n)
    _check(shape, voxel_size, diameter_vox=diameter_vox)
    if vertical == "001":
        g = np.arange(cells + 1)
        cell = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        pts = (cell[:, None, :] + basis[None]).reshape(-1, 3)
        pts = pts[np.all(pts <= cells + 1e-9, axis=1)]
        pos = pts * a + margin
    else:
        # lattice rotated 45 degrees about x so that [0 1 1] is vertical; keep the centres in the box
        g = np.arange(-cells, 2 * cells + 1)
        cell = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        pts = (cell[:, None, :] + basis[None]).reshape(-1, 3) * a
        c, s_ = math.cos(math.pi / 4), math.sin(math.pi / 4)
        rot = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]])
        ctr = 0.5 * cells * a
        pos = (pts - ctr) @ rot.T + margin + ctr
        pos = pos[np.all((pos >= margin - 1e-9) & (pos <= margin + cells * a + 1e-9), axis=1)]
    rad = np.full(pos.shape[0], R)
    rng = np.random.default_rng(seed)
    labels, sd = _render_spheres(shape, pos, rad)
    truth = _sphere_truth(pos, rad, shape, touch_tol=gap_vox + 1e-6 if gap_vox > 0 else 0.0)
    return _finish(
        lattice, labels, sd, pos, rad, truth, voxel_size,
        dict(blur_sigma=blur_sigma, contrast=contrast, noise=noise), rng,
        dict(lattice=lattice, cells=cells, diameter_vox=diameter_vox, lattice_constant_vox=a, vertical=vertical),
    )


class _Ellipsoid:
    """s(x) = |A (x - c)| - 1, A = R^T diag(1/semi-axes)."""

    def __init__(self, c, semi, rot):
        self.c = np.asarray(c, np.float32)
        self.m = (np.diag(1.0 / np.asarray(semi)) @ rot.T).astype(np.float32)
        self.extent = float(max(semi) / (np.prod(semi) ** (1 / 3)))

    def __call__(self, x, y, z):
        dx, dy, dz = x - self.c[0], y - self.c[1], z - self.c[2]
        m = self.m
        u = m[0, 0] * dx + m[0, 1] * dy + m[0, 2] * dz
        v = m[1, 0] * dx + m[1, 1] * dy + m[1, 2] * dz
        w = m[2, 0] * dx + m[2, 1] * dy + m[2, 2] * dz
        return np.sqrt(u * u + v * v + w * w) - np.float32(1.0)


class _Perturbed:
    """s(x) = |x - c| / (R0 r(dir)) - 1, r(dir) = 1 + sum of random low-order harmonics - dents."""

    def __init__(self, c, r0, rng, roughness, dents):
        self.c = np.asarray(c, np.float32)
        self.r0 = float(r0)
        # random smooth radial function: sum over a few random directions of cos-lobes
        k = 6
        self.dirs = rng.normal(size=(k, 3))
        self.dirs /= np.linalg.norm(self.dirs, axis=1)[:, None]
        self.amp = rng.normal(scale=roughness, size=k)
        self.pw = rng.integers(2, 5, size=k)
        self.dent_dirs = rng.normal(size=(dents, 3))
        self.dent_dirs /= np.linalg.norm(self.dent_dirs, axis=1)[:, None] + 1e-12
        self.dent_depth = 0.4 * np.ones(dents)
        self.extent = float(1 + 2.5 * np.abs(self.amp).sum() / k + 0.2)

    def radius(self, ux, uy, uz):
        r = np.ones_like(ux)
        for d, a, p in zip(self.dirs, self.amp, self.pw):
            c = ux * np.float32(d[0]) + uy * np.float32(d[1]) + uz * np.float32(d[2])
            c2 = c * c
            cp = c2 if p == 2 else (c2 * c if p == 3 else c2 * c2)  # cos^p, p in 2..4
            r += np.float32(a) * (cp - np.float32(1.0 / (p + 1) if p % 2 == 0 else 0.0))
        for d, h in zip(self.dent_dirs, self.dent_depth):
            c = np.maximum(ux * np.float32(d[0]) + uy * np.float32(d[1]) + uz * np.float32(d[2]), np.float32(0))
            c *= c
            c *= c
            c *= c  # max(cos, 0)^8: a concave pit ~ 30 degrees in radius
            r -= np.float32(h) * c
        return np.maximum(r, np.float32(0.3))

    def __call__(self, x, y, z):
        dx, dy, dz = x - self.c[0], y - self.c[1], z - self.c[2]
        dist = np.sqrt(dx * dx + dy * dy + dz * dz) + np.float32(1e-6)
        r = self.radius(dx / dist, dy / dist, dz / dist)
        return dist / (np.float32(self.r0) * r) - np.float32(1.0)


def _random_rotations(n, rng):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        1,
    )


def ellipsoid_packing(
    shape: tuple[int, int, int] = (120, 120, 120),
    diameter_vox: float = 30.0,
    aspect: tuple[float, float, float] = (1.3, 1.0, 0.8),
    solid_fraction: float = 0.55,
    voxel_size: float = 5e-6,
    blur_sigma: float = 0.8,
    contrast: float = 1.0,
    noise: float = 0.125,
    seed: int = 0,
) -> SyntheticSample:
    """Randomly oriented ellipsoids placed at the centres of a dense sphere packing.

    The semi-axes are proportional to ``aspect`` with the volume of the sphere they replace;
    contacts are wherever neighbours' interiors overlap (truth by a smeared-delta integral).

    Parameters
    ----------
    shape, diameter_vox, solid_fraction, voxel_size, blur_sigma, contrast, noise, seed
        As in :func:`sphere_packing`.
    aspect
        Relative semi-axes (three positive numbers).

    Returns
    -------
    SyntheticSample
    """
    _check(shape, voxel_size, diameter_vox=diameter_vox)
    asp = np.asarray(aspect, float)
    if asp.shape != (3,) or np.any(asp <= 0):
        raise InputError(f"aspect must be three positive numbers, got {aspect}")
    rng = np.random.default_rng(seed)
    pos, rad = _sphere_centres(shape, diameter_vox, 0.1, solid_fraction, rng, 0.3, 1.0)
    asp = asp / np.prod(asp) ** (1 / 3)
    rots = _random_rotations(pos.shape[0], rng)
    funcs = [_Ellipsoid(pos[k], rad[k] * asp, rots[k]) for k in range(pos.shape[0])]
    labels, sd = _render_implicit(shape, pos, rad, funcs)
    truth = _implicit_truth(labels, pos, rad, funcs, 2 * rad.max())
    return _finish(
        "ellipsoids", labels, sd, pos, rad, truth, voxel_size,
        dict(blur_sigma=blur_sigma, contrast=contrast, noise=noise), rng,
        dict(diameter_vox=diameter_vox, aspect=list(map(float, aspect)), seed=seed),
    )


def irregular_packing(
    shape: tuple[int, int, int] = (120, 120, 120),
    diameter_vox: float = 30.0,
    roughness: float = 0.15,
    dents: int = 2,
    solid_fraction: float = 0.55,
    voxel_size: float = 5e-6,
    blur_sigma: float = 0.8,
    contrast: float = 1.0,
    noise: float = 0.125,
    seed: int = 0,
) -> SyntheticSample:
    """Irregular sand-like grains: spheres with random smooth radial perturbations and dents.

    Each grain's radius in direction ``u`` is ``R0 (1 + sum_k a_k ((u.d_k)^p_k - m_k)
    - sum_dents 0.4 max(u.e, 0)^8)`` with random directions ``d_k, e``, amplitudes
    ``a_k ~ N(0, roughness)`` and powers ``p_k`` in 2..4; the dents make the grains concave.
    Grains sit at the centres of a dense sphere packing; contacts are wherever neighbours'
    interiors overlap (truth by a smeared-delta integral, one entry per pair).

    Parameters
    ----------
    shape, diameter_vox, solid_fraction, voxel_size, blur_sigma, contrast, noise, seed
        As in :func:`sphere_packing`.
    roughness
        Standard deviation of the harmonic amplitudes (0 gives spheres), in [0, 0.4].
    dents
        Number of concave dimples per grain (>= 0).

    Returns
    -------
    SyntheticSample
    """
    _check(shape, voxel_size, diameter_vox=diameter_vox)
    if not 0 <= roughness <= 0.4 or int(dents) < 0:
        raise InputError(f"need 0 <= roughness <= 0.4 and dents >= 0, got {roughness}, {dents}")
    rng = np.random.default_rng(seed)
    pos, rad = _sphere_centres(shape, diameter_vox, 0.1, solid_fraction, rng, 0.3, 1.0)
    funcs = [_Perturbed(pos[k], rad[k], rng, roughness, int(dents)) for k in range(pos.shape[0])]
    labels, sd = _render_implicit(shape, pos, rad, funcs)
    truth = _implicit_truth(labels, pos, rad, funcs, 2 * rad.max())
    return _finish(
        "irregular", labels, sd, pos, rad, truth, voxel_size,
        dict(blur_sigma=blur_sigma, contrast=contrast, noise=noise), rng,
        dict(diameter_vox=diameter_vox, roughness=roughness, dents=int(dents), seed=seed),
    )
