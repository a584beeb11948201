"""Helpers shared by the imaging tests."""

import numpy as np


def match_labels(true, seg):
    """seg -> true label map by majority overlap, and the per-true-grain match at overlap >= 0.9."""
    nt, ns = int(true.max()), int(seg.max())
    m = (true > 0) & (seg > 0)
    key = true[m].astype(np.int64) * (ns + 1) + seg[m]
    u, c = np.unique(key, return_counts=True)
    ti, si = u // (ns + 1), u % (ns + 1)
    vt = np.bincount(true.ravel(), minlength=nt + 1)
    vs = np.bincount(seg.ravel(), minlength=ns + 1)
    both = (c >= 0.9 * vt[ti]) & (c >= 0.9 * vs[si])
    s2t = np.zeros(ns + 1, np.int64)
    maj = c >= 0.5 * vs[si]
    s2t[si[maj]] = ti[maj]
    return s2t, np.unique(ti[both]), np.unique(si[both])


def sphere_pair_fractions(radius, direction, gap, shift=(0.0, 0.0, 0.0), n_sub=6, margin=3):
    """Exact partial-volume image of two equal spheres: each voxel's covered fraction of either.

    The spheres (radius in voxels) have their surfaces ``gap`` voxels apart (negative: they
    overlap, and the lens is split by the plane of the contact disc, half way between the
    centres) along ``direction`` (x, y, z); voxel ``[k, j, i]`` covers ``[i, i + 1) x [j, j + 1)
    x [k, k + 1)``, the first centre sits at ``margin + radius + shift``. The fraction of the
    voxels cut by a surface or by the contact plane is counted on ``n_sub^3`` sub-voxel points;
    the others are 0 or 1.

    Returns
    -------
    (2, nz, ny, nx) float array: the fraction of each voxel inside sphere 1 and sphere 2
    (their sum is at most 1).
    """
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    c1 = np.zeros(3)
    c2 = (2.0 * radius + gap) * d
    lo = np.minimum(c1, c2) - radius - margin
    n = np.ceil(np.maximum(c1, c2) + radius + margin - lo).astype(int)
    off = -lo + np.asarray(shift, float)
    c1, c2 = c1 + off, c2 + off
    mid = 0.5 * (c1 + c2)
    z, y, x = np.meshgrid(*(np.arange(m) + 0.5 for m in n[::-1]), indexing="ij")
    s = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    out = np.zeros((2,) + x.shape)
    hd = 0.5 * np.sqrt(3.0)  # half the voxel diagonal
    for g, (c, u) in enumerate(((c1, d), (c2, -d))):
        dist = np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2)
        side = (x - mid[0]) * u[0] + (y - mid[1]) * u[1] + (z - mid[2]) * u[2]  # < 0: own half
        f = ((dist < radius - hd) & (side < -hd)).astype(float)
        cut = np.flatnonzero((dist <= radius + hd) & (side <= hd) & (f == 0))
        ex, ey, ez = x.flat[cut], y.flat[cut], z.flat[cut]
        inside = np.zeros(cut.size)
        for dz in s:
            for dy in s:
                for dx in s:
                    px, py, pz = ex + dx, ey + dy, ez + dz
                    inside += (((px - c[0]) ** 2 + (py - c[1]) ** 2 + (pz - c[2]) ** 2 < radius * radius)
                               & ((px - mid[0]) * u[0] + (py - mid[1]) * u[1] + (pz - mid[2]) * u[2] < 0))
        f.flat[cut] = inside / n_sub**3
        out[g] = f
    return out


def fraction_labels(fractions):
    """Exact labels of a partial-volume image: a voxel belongs to the grain covering >= half of it."""
    lab = np.zeros(fractions.shape[1:], np.int32)
    for g in range(fractions.shape[0]):
        lab[fractions[g] >= 0.5] = g + 1  # fractions sum to <= 1: at most a tie at 0.5 (the later wins)
    return lab
