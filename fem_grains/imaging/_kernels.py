"""Compiled kernels of the segmentation (numba): exact Euclidean distance transform,
marker-based priority flooding (watershed) with a bucket queue, per-label maxima; and the
silhouette carving of the visual hull (:func:`carve_hull`, used by :mod:`~.silhouette`).

They work on whole volumes without Python loops and with little extra memory (one or two int32
arrays of the volume's size), which is what keeps a 600^3 volume within budget.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_BIG = np.int32(1) << 30


@njit(cache=True)
def _envelope_1d(f, out, v, z):
    """Lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012): out[q] = min_p f[p] + (q-p)^2."""
    n = f.shape[0]
    k = 0
    v[0] = 0
    z[0] = -1e300
    z[1] = 1e300
    for q in range(1, n):
        while True:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
            if s <= z[k]:
                k -= 1
                if k < 0:
                    k = 0
                    v[0] = q
                    z[0] = -1e300
                    z[1] = 1e300
                    break
            else:
                k += 1
                v[k] = q
                z[k] = s
                z[k + 1] = 1e300
                break
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        p = v[k]
        out[q] = f[p] + (q - p) * (q - p)


@njit(parallel=True, cache=True)
def edt(mask):
    """Euclidean distance (voxels, float32) from each True voxel to the nearest False one.

    Exact: squared distances are integers, kept in an int32 work array (volumes up to ~30,000
    voxels across). Voxels outside the array are not False (the solid continues); a volume
    without any False voxel returns 2^15 everywhere.
    """
    nz, ny, nx = mask.shape
    d = np.empty((nz, ny, nx), np.int32)
    res = np.empty((nz, ny, nx), np.float32)
    # pass 1: along x, 1D distance to the nearest void voxel
    for t in prange(nz * ny):
        kz = t // ny
        jy = t % ny
        last = -1
        for i in range(nx):
            if not mask[kz, jy, i]:
                last = i
                d[kz, jy, i] = 0
            elif last >= 0:
                d[kz, jy, i] = (i - last) * (i - last)
            else:
                d[kz, jy, i] = _BIG
        last = -1
        for i in range(nx - 1, -1, -1):
            if not mask[kz, jy, i]:
                last = i
            elif last >= 0:
                e = (last - i) * (last - i)
                if e < d[kz, jy, i]:
                    d[kz, jy, i] = e
    # pass 2: along y
    for t in prange(nz * nx):
        kz = t // nx
        i = t % nx
        f = np.empty(ny, np.float64)
        out = np.empty(ny, np.float64)
        v = np.empty(ny, np.int64)
        z = np.empty(ny + 1, np.float64)
        for j in range(ny):
            f[j] = d[kz, j, i]
        _envelope_1d(f, out, v, z)
        for j in range(ny):
            d[kz, j, i] = np.int32(min(out[j], 1073741824.0))
    # pass 3: along z
    for t in prange(ny * nx):
        jy = t // nx
        i = t % nx
        f = np.empty(nz, np.float64)
        out = np.empty(nz, np.float64)
        v = np.empty(nz, np.int64)
        z = np.empty(nz + 1, np.float64)
        for k in range(nz):
            f[k] = d[k, jy, i]
        _envelope_1d(f, out, v, z)
        for k in range(nz):
            res[k, jy, i] = np.float32(np.sqrt(min(out[k], 1073741824.0)))
    return res


@njit(cache=True)
def flood(level, labels, mask, offsets):
    """Marker-based watershed by priority flooding with a bucket queue (FIFO within a bucket).

    Parameters
    ----------
    level : uint16 (nz, ny, nx), flooding priority (0 floods first)
    labels : int32 (nz, ny, nx), markers > 0, others 0; filled in place
    mask : bool (nz, ny, nx), voxels that may be flooded
    offsets : int64 (K, 3) neighbour offsets (dz, dy, dx)

    A voxel takes the label of the first flooded neighbour that reaches it; a voxel whose level
    is below the current one is queued at the current level (no going back).
    """
    nz, ny, nx = labels.shape
    n = nz * ny * nx
    nb = 65536
    head = np.full(nb, -1, np.int64)
    tail = np.full(nb, -1, np.int64)
    nxt = np.full(n, -1, np.int32)  # volumes below 2^31 voxels (checked by the caller)
    lab = labels.reshape(n)
    lev = level.reshape(n)
    msk = mask.reshape(n)
    for p in range(n):
        if lab[p] > 0:
            b = lev[p]
            if tail[b] < 0:
                head[b] = p
            else:
                nxt[tail[b]] = p
            tail[b] = p
    cur = 0
    noff = offsets.shape[0]
    doff = np.empty(noff, np.int64)  # flat offsets for voxels away from the border
    for o in range(noff):
        doff[o] = (offsets[o, 0] * ny + offsets[o, 1]) * nx + offsets[o, 2]
    while cur < nb:
        p = head[cur]
        if p < 0:
            cur += 1
            continue
        head[cur] = nxt[p]
        if head[cur] < 0:
            tail[cur] = -1
        kz = p // (ny * nx)
        r = p - kz * ny * nx
        jy = r // nx
        i = r - jy * nx
        lp = lab[p]
        inner = 0 < kz < nz - 1 and 0 < jy < ny - 1 and 0 < i < nx - 1
        for o in range(noff):
            if inner:
                q = p + doff[o]
            else:
                z2 = kz + offsets[o, 0]
                y2 = jy + offsets[o, 1]
                x2 = i + offsets[o, 2]
                if z2 < 0 or z2 >= nz or y2 < 0 or y2 >= ny or x2 < 0 or x2 >= nx:
                    continue
                q = (z2 * ny + y2) * nx + x2
            if lab[q] != 0 or not msk[q]:
                continue
            lab[q] = lp
            b = lev[q]
            if b < cur:
                b = cur
            nxt[q] = -1
            if tail[b] < 0:
                head[b] = q
            else:
                nxt[tail[b]] = q
            tail[b] = q
    return labels


@njit(cache=True)
def label_max(labels, values, n):
    """Largest value of each label 1..n (index 0 unused), -inf for absent labels."""
    out = np.full(n + 1, -np.inf)
    lab = labels.ravel()
    val = values.ravel()
    for p in range(lab.shape[0]):
        k = lab[p]
        if k > 0 and val[p] > out[k]:
            out[k] = val[p]
    return out


@njit(cache=True)
def label_moments(labels, n):
    """Voxel count, sums of (x, y, z) and of their products (xx, yy, zz, xy, xz, yz) per label.

    Coordinates are voxel indices ``(x, y, z) = (i, j, k)`` relative to the label's first voxel
    seen, to keep the float64 sums exact-ish; the returned first/second moments are converted
    back to absolute coordinates.
    """
    nz, ny, nx = labels.shape
    cnt = np.zeros(n + 1)
    ref = np.full((n + 1, 3), -1.0)
    s1 = np.zeros((n + 1, 3))
    s2 = np.zeros((n + 1, 6))
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                lab = labels[k, j, i]
                if lab <= 0:
                    continue
                if cnt[lab] == 0:
                    ref[lab, 0] = i
                    ref[lab, 1] = j
                    ref[lab, 2] = k
                x = i - ref[lab, 0]
                y = j - ref[lab, 1]
                z = k - ref[lab, 2]
                cnt[lab] += 1
                s1[lab, 0] += x
                s1[lab, 1] += y
                s1[lab, 2] += z
                s2[lab, 0] += x * x
                s2[lab, 1] += y * y
                s2[lab, 2] += z * z
                s2[lab, 3] += x * y
                s2[lab, 4] += x * z
                s2[lab, 5] += y * z
    return cnt, ref, s1, s2


@njit(parallel=True, cache=True)
def carve_hull(levels, cos_t, sin_t, coords, axis_column):
    """Visual hull by carving: every voxel projected into every silhouette (orthographic views).

    Parameters
    ----------
    levels : float32 (N, nz, W), silhouette of view v on the hull's rows (row k is voxel layer
        k) as a level, > 0 inside and < 0 outside, interpolated linearly between pixel centres
    cos_t, sin_t : float64 (N,), cosine and sine of the turn of view v
    coords : float64 (n,), voxel-centre offsets from the rotation axis, pixels (x and y alike)
    axis_column : float, image column of the rotation axis (pixel centres are integers)

    Returns
    -------
    bool (nz, n, n): voxel ``[k, j, i]`` at ``(x, y) = (coords[i], coords[j])`` lies in every
    silhouette: the level at its image column ``axis_column + x cos - y sin`` is > 0 (a voxel
    projected beyond the outer pixel centres is carved).
    """
    nv, nz, w = levels.shape
    n = coords.shape[0]
    out = np.zeros((nz, n, n), np.bool_)
    for t in prange(nz * n):
        k = t // n
        j = t % n
        y = coords[j]
        for i in range(n):
            x = coords[i]
            inside = True
            for v in range(nv):
                c = axis_column + x * cos_t[v] - y * sin_t[v]
                c0 = int(np.floor(c))
                if c0 < 0 or c0 >= w - 1:
                    inside = False
                    break
                f = c - c0
                if not (1.0 - f) * levels[v, k, c0] + f * levels[v, k, c0 + 1] > 0.0:
                    inside = False
                    break
            out[k, j, i] = inside
    return out
