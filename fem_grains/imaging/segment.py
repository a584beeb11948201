"""Segmentation of a grey micro-CT volume into labelled grains (thesis ch. 2.2.3 and 3.2.1).

Pipeline: solid phase by a global threshold (Otsu and the thesis's two-Gaussian histogram fit,
both reported) -> Euclidean distance map D of the solid -> watershed of the inverse distance
map (the height function ``-D``) with the thesis's two over-segmentation controls:

threshold ``T`` (default 0.04)
    catchment basins whose total depth (the peak value of D in the basin) is below
    ``T * Dmax`` get no watershed line: they are attached to the adjacent basin (or, when
    isolated, removed as noise);
level ``l`` (default 0.2)
    every basin is flooded to ``l * Dmax``: a basin whose watershed depth ``De`` (its
    dynamic: peak of D minus the highest pass to a deeper basin) is below ``l * Dmax`` is
    merged into the neighbour it overflows into.

``Dmax`` is the largest value of the distance map. Mapping to ITK:

* ``itk::MorphologicalWatershedImageFilter`` on the inverse distance map with
  ``Level = l * Dmax`` (in the distance map's units, here voxels) floods from the h-minima of
  depth ``l * Dmax``, which is exactly our dynamic-based merge; ``FullyConnected`` is our
  ``connectivity == 26``; ``MarkWatershedLine`` is off (every solid voxel gets a grain).
* ``itk::WatershedImageFilter`` (the one in Ibanez et al. 2005, used by the thesis) takes
  ``Threshold = T`` and ``Level = l`` as fractions of the height range ``Dmax``; its level
  floods the merge tree exactly as above; its threshold clips the shallowest part of the
  height function, which removes basins of total depth below ``T * Dmax`` - our marker rule.

The implementation floods all regional maxima of D (compiled priority flood with a bucket
queue, :func:`fem_grains.imaging._kernels.flood`) and then merges basins along a merge tree built from the basins' passes (saddles), processed from
the highest pass down with a union-find; this equals flooding from the filtered markers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, asdict

import numpy as np
from numba import njit
from scipy import ndimage

from fem_grains.errors import InputError

__all__ = [
    "ThresholdResult",
    "threshold_otsu",
    "threshold_two_gaussian",
    "solid_threshold",
    "solid_phase",
    "distance_map",
    "watershed",
    "segment",
    "check_volume",
]


def check_volume(image: np.ndarray, name: str = "image") -> np.ndarray:
    """Check that ``image`` is a non-empty finite 3D numeric array; return it as an ndarray."""
    arr = np.asarray(image)
    if arr.ndim != 3:
        raise InputError(f"{name} must be a 3D array (nz, ny, nx), got {arr.ndim}D shape {arr.shape}")
    if arr.size == 0 or min(arr.shape) == 0:
        raise InputError(f"{name} is empty (shape {arr.shape})")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InputError(f"{name} must be numeric, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    return arr


def check_voxel_size(voxel_size: float) -> float:
    try:
        v = float(voxel_size)
    except (TypeError, ValueError):
        raise InputError(f"voxel size must be a number in metres, got {voxel_size!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise InputError(f"voxel size must be positive and finite, got {voxel_size!r}")
    return v


def _sample(image: np.ndarray, n: int = 4_000_000) -> np.ndarray:
    flat = image.reshape(-1)
    step = max(1, flat.size // n)
    return flat[::step].astype(np.float64)


def threshold_otsu(image: np.ndarray, bins: int = 256) -> float:
    """Otsu's threshold (Otsu 1979): maximises the between-class variance of the histogram.

    Parameters
    ----------
    image
        3D grey image.
    bins
        Histogram bins.

    Returns
    -------
    float
        Threshold in image units (solid if above, for bright solid).
    """
    s = _sample(check_volume(image))
    lo, hi = float(s.min()), float(s.max())
    if not hi > lo:
        raise InputError(f"image is constant (value {lo}): no threshold separates solid from void")
    hist, edges = np.histogram(s, bins=bins, range=(lo, hi))
    c = 0.5 * (edges[1:] + edges[:-1])
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * c)
    mu0 = m0 / np.maximum(w0, 1)
    mu1 = (m0[-1] - m0) / np.maximum(w1, 1)
    var_b = w0 * w1 * (mu0 - mu1) ** 2
    k = int(np.argmax(var_b[:-1]))
    return float(edges[k + 1])


def threshold_two_gaussian(image: np.ndarray, bins: int = 256) -> tuple[float, dict]:
    """The thesis's threshold: fit a Gaussian to each of the two histogram peaks, take the minimum
    of the fitted two-Gaussian density between the two means.

    The fit starts from Otsu's split (weights, means, standard deviations of the two classes)
    and refines the six parameters by least squares on the histogram. ``image`` and ``bins`` are
    as for :func:`threshold_otsu`.

    Returns
    -------
    threshold : float
        Threshold in image units.
    fit : dict
        ``weights``, ``means``, ``sigmas`` of the two Gaussians (dark first) and ``ok`` (False
        when the least-squares fit failed and the start values were used).
    """
    from scipy.optimize import curve_fit

    s = _sample(check_volume(image))
    t0 = threshold_otsu(image, bins)
    lo, hi = float(s.min()), float(s.max())
    hist, edges = np.histogram(s, bins=bins, range=(lo, hi), density=True)
    c = 0.5 * (edges[1:] + edges[:-1])
    a, b = s[s <= t0], s[s > t0]
    if a.size < 2 or b.size < 2:
        raise InputError("image histogram has a single peak: no threshold separates solid from void")
    p0 = [a.size / s.size, a.mean(), max(a.std(), 1e-12), b.size / s.size, b.mean(), max(b.std(), 1e-12)]

    def mix(x, w1, m1, s1, w2, m2, s2):
        return w1 * np.exp(-0.5 * ((x - m1) / s1) ** 2) / (s1 * math.sqrt(2 * math.pi)) + w2 * np.exp(
            -0.5 * ((x - m2) / s2) ** 2
        ) / (s2 * math.sqrt(2 * math.pi))

    ok = True
    try:
        p, _ = curve_fit(mix, c, hist, p0=p0, maxfev=4000)
        if not (p[1] < p[4] and abs(p[2]) > 0 and abs(p[5]) > 0 and lo <= p[1] <= hi and lo <= p[4] <= hi):
            raise RuntimeError("fit left the data range")
    except (RuntimeError, ValueError):
        p, ok = np.array(p0), False
    p[2], p[5] = abs(p[2]), abs(p[5])
    x = np.linspace(p[1], p[4], 2001)
    t = float(x[np.argmin(mix(x, *p))])
    return t, dict(weights=[float(p[0]), float(p[3])], means=[float(p[1]), float(p[4])],
                   sigmas=[float(p[2]), float(p[5])], ok=ok)


@dataclass
class ThresholdResult:
    """Both thresholds of the solid phase and the one used."""

    otsu: float
    gaussian: float
    used: float
    method: str
    gaussian_fit: dict

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        return asdict(self)


def solid_threshold(image: np.ndarray, method: str = "gaussian") -> ThresholdResult:
    """Compute Otsu's and the two-Gaussian threshold; use ``method`` ("gaussian" or "otsu").

    When the two-Gaussian fit fails, Otsu's value is used and ``method`` reads
    ``"otsu (gaussian fit failed)"``.
    """
    if method not in ("gaussian", "otsu"):
        raise InputError(f"threshold method must be 'gaussian' or 'otsu', got {method!r}")
    to = threshold_otsu(image)
    tg, fit = threshold_two_gaussian(image)
    if method == "gaussian" and fit["ok"]:
        return ThresholdResult(to, tg, tg, "gaussian", fit)
    used_method = "otsu" if method == "otsu" else "otsu (gaussian fit failed)"
    return ThresholdResult(to, tg, to, used_method, fit)


def solid_phase(
    image: np.ndarray, threshold: float, bright_solid: bool = True, min_size_voxels: int = 27
) -> np.ndarray:
    """Binary solid phase; solid islands and enclosed pores under ``min_size_voxels`` are removed.

    Parameters
    ----------
    image
        3D grey image.
    threshold
        Intensity threshold.
    bright_solid
        Solid is above the threshold (True, x-ray attenuation) or below it.
    min_size_voxels
        Connected solid specks and void pockets smaller than this (voxels) are flipped (noise).

    Returns
    -------
    numpy.ndarray
        bool solid mask.
    """
    img = check_volume(image)
    solid = img > threshold if bright_solid else img < threshold
    if min_size_voxels > 1:
        for phase in (True, False):
            m = solid if phase else ~solid
            lab, n = ndimage.label(m)
            if n:
                size = np.bincount(lab.ravel(), minlength=n + 1)
                small = size < min_size_voxels
                small[0] = False
                flip = small[lab]
                solid[flip] = not phase
            del lab
    if not solid.any():
        raise InputError(f"no solid voxels at threshold {threshold:g}: empty solid phase")
    return solid


def distance_map(solid: np.ndarray, voxel_size: float = 1.0) -> np.ndarray:
    """Euclidean distance from each solid voxel to the nearest void voxel (float32, metres).

    Voxels on the image border are not treated as next to void (the solid continues outside).
    With ``voxel_size = 1`` the result is in voxels.
    """
    from fem_grains.imaging._kernels import edt

    v = check_voxel_size(voxel_size)
    m = np.ascontiguousarray(check_volume(solid, "solid"), dtype=bool)
    out = edt(m)  # exact (Felzenszwalb-Huttenlocher lower envelopes, compiled), voxels
    if v != 1.0:
        out *= np.float32(v)
    return out


def _pairs_with_max(la, lb, val, n):
    """Unique (la, lb) pairs, la < lb, with the max of ``val`` for each."""
    lo, hi = np.minimum(la, lb).astype(np.int64), np.maximum(la, lb).astype(np.int64)
    key = lo * (n + 1) + hi
    order = np.argsort(key, kind="stable")
    key, val = key[order], val[order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    vmax = np.maximum.reduceat(val, start)
    k = key[start]
    return (k // (n + 1)), (k % (n + 1)), vmax


@njit(cache=True)
def _merge_tree(n, ea, eb, es, peak, h, tmin):
    """Dynamics-based merging of basins along edges sorted by decreasing pass height.

    Returns the final basin id of each basin (0 for removed isolated shallow basins).
    """
    parent = np.arange(n + 1)  # union-find over components
    rep = np.arange(n + 1)  # basin with the highest peak in each component
    target = np.arange(n + 1)  # basin each basin is merged into (itself if kept)
    for k in range(ea.shape[0]):
        a0 = ea[k]
        b0 = eb[k]
        a = a0
        b = b0
        ra = a
        while parent[ra] != ra:
            ra = parent[ra]
        rb = b
        while parent[rb] != rb:
            rb = parent[rb]
        # path compression
        while parent[a] != ra:
            nxt = parent[a]
            parent[a] = ra
            a = nxt
        while parent[b] != rb:
            nxt = parent[b]
            parent[b] = rb
            b = nxt
        if ra == rb:
            continue
        pa = peak[rep[ra]]
        pb = peak[rep[rb]]
        if pa < pb or (pa == pb and rep[ra] > rep[rb]):
            low, high = ra, rb
        else:
            low, high = rb, ra
        dyn = peak[rep[low]] - es[k]
        if dyn < h or peak[rep[low]] < tmin:
            # flooded through this pass: into the basin on the other side of it
            target[rep[low]] = b0 if low == ra else a0
        parent[low] = high
        # rep[high] keeps the highest peak of the union
    # isolated components whose deepest basin is shallower than tmin are removed
    for i in range(1, n + 1):
        r = i
        while parent[r] != r:
            r = parent[r]
        if peak[rep[r]] < tmin:
            target[rep[r]] = 0
    # resolve chains
    final = np.zeros(n + 1, np.int64)
    for i in range(1, n + 1):
        t = i
        while t != 0 and target[t] != t:
            t = target[t]
        final[i] = t
    return final


def _face_offsets():
    return [(1, 0, 0), (0, 1, 0), (0, 0, 1)]


def shifted_views(arr, off):
    """Views ``arr[p]`` and ``arr[p + off]`` over all p where both exist."""
    src = tuple(slice(0, arr.shape[i] - o) if o >= 0 else slice(-o, None) for i, o in enumerate(off))
    dst = tuple(slice(o, None) if o >= 0 else slice(0, arr.shape[i] + o) for i, o in enumerate(off))
    return arr[src], arr[dst]


def watershed(
    distance: np.ndarray,
    solid: np.ndarray | None = None,
    T: float = 0.04,
    level: float = 0.2,
    connectivity: int = 26,
) -> np.ndarray:
    """Watershed of the inverse distance map with the threshold ``T`` and level ``l`` controls.

    Parameters
    ----------
    distance
        Distance map D (any length unit; ``T`` and ``level`` are relative to ``D.max()``).
    solid
        Solid mask (default ``distance > 0``).
    T
        Threshold: basins of total depth below ``T * Dmax`` are attached to neighbours, in [0, 1).
    level
        Level: basins of watershed depth (dynamic) below ``level * Dmax`` are merged, in [0, 1).
    connectivity
        6 or 26, the neighbourhood of the flooding (ITK ``FullyConnected`` = 26).

    Returns
    -------
    numpy.ndarray
        int32 labels 1..N, 0 for void.
    """
    from fem_grains.imaging._kernels import flood, label_max

    D = check_volume(distance, "distance map")
    if not 0 <= T < 1 or not 0 <= level < 1:
        raise InputError(f"watershed T and level must be in [0, 1), got T={T}, level={level}")
    if connectivity not in (6, 26):
        raise InputError(f"connectivity must be 6 or 26, got {connectivity}")
    D = np.ascontiguousarray(D, dtype=np.float32)
    mask = np.ascontiguousarray(D > 0 if solid is None else np.asarray(solid, bool))
    dmax = float(D.max())
    if not dmax > 0:
        raise InputError("distance map is zero everywhere: no solid phase to segment")
    if D.size >= 2**31 - 1:
        raise InputError(f"volume of {D.size} voxels is too large (limit 2^31): crop or bin it")
    fp = ndimage.generate_binary_structure(3, 1 if connectivity == 6 else 3)
    # regional-maximum plateaus of D (over-complete markers; shallow ones are merged below)
    mx = ndimage.maximum_filter(D, footprint=fp, mode="nearest")
    peaks = (D >= mx) & mask
    del mx
    basins, n = ndimage.label(peaks, structure=np.ones((3, 3, 3)))
    del peaks
    basins = np.ascontiguousarray(basins, dtype=np.int32)
    # flooding priority: the inverse distance map quantised to 2^16 levels (resolution
    # Dmax / 65535, far below the spacing of distinct EDT values, ~1 / (2 Dmax) voxel)
    tmp = np.float32(dmax) - D
    tmp *= np.float32(65535.0 / dmax)
    np.rint(tmp, out=tmp)
    lev = tmp.astype(np.uint16)
    del tmp
    offs = np.array([o for o in np.argwhere(fp) - 1 if tuple(o) != (0, 0, 0)], np.int64)
    flood(lev, basins, mask, offs)
    del lev
    peak = label_max(basins, D, n)
    peak[0] = 0.0
    # passes between adjacent basins: highest min(D_p, D_q) over touching voxel pairs
    la_all, lb_all, s_all = [], [], []
    for off in _face_offsets() + ([] if connectivity == 6 else [(1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1), (0, 1, -1)]):
        A, B = shifted_views(basins, off)
        m = (A != B) & (A > 0) & (B > 0)
        if not m.any():
            continue
        DA, DB = shifted_views(D, off)
        la, lb, sv = _pairs_with_max(A[m], B[m], np.minimum(DA[m], DB[m]).astype(np.float64), n)
        la_all.append(la), lb_all.append(lb), s_all.append(sv)
    if la_all:
        la, lb, sv = _pairs_with_max(np.concatenate(la_all), np.concatenate(lb_all), np.concatenate(s_all), n)
        order = np.argsort(-sv, kind="stable")
        ea, eb, es = la[order], lb[order], sv[order]
    else:
        ea = eb = np.zeros(0, np.int64)
        es = np.zeros(0)
    final = _merge_tree(n, ea, eb, es, peak, level * dmax, T * dmax)
    # relabel 1..N
    keep = np.unique(final[final > 0])
    lut = np.zeros(n + 1, np.int32)
    remap = np.zeros(final.max() + 1 if final.size else 1, np.int32)
    remap[keep] = np.arange(1, keep.size + 1, dtype=np.int32)
    lut[:] = remap[final]
    return lut[basins]


def segment(
    image: np.ndarray,
    voxel_size: float,
    T: float = 0.04,
    level: float = 0.2,
    method: str = "gaussian",
    bright_solid: bool = True,
    min_size_voxels: int = 27,
    connectivity: int = 26,
) -> tuple[np.ndarray, ThresholdResult]:
    """Threshold, distance map and watershed in one call (thesis ch. 3.2.1).

    Parameters
    ----------
    image
        3D grey image ``(nz, ny, nx)``.
    voxel_size
        Voxel edge, metres (checked; the watershed itself is scale-free).
    T, level
        Watershed threshold and level, fractions of ``Dmax`` (defaults 0.04 and 0.2).
    method
        ``"gaussian"`` (thesis) or ``"otsu"``.
    bright_solid
        Solid brighter than void.
    min_size_voxels
        Specks and pores below this size are flipped before the distance map.
    connectivity
        Watershed neighbourhood, 6 or 26.

    Returns
    -------
    labels : numpy.ndarray
        int32, 1..N grains, 0 void.
    threshold : ThresholdResult
        Both thresholds and the one used.
    """
    check_voxel_size(voxel_size)
    img = check_volume(image)
    if not 0 <= T < 1 or not 0 <= level < 1:
        raise InputError(f"watershed T and level must be in [0, 1), got T={T}, level={level}")
    th = solid_threshold(img, method)
    solid = solid_phase(img, th.used, bright_solid, min_size_voxels)
    D = distance_map(solid, 1.0)
    labels = watershed(D, solid, T, level, connectivity)
    return labels, th
