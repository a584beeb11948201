"""A grain's visual hull from its photographs on a rotating stage (thesis ch. 5.2, Figs. 5-3 to 5-7).

The thesis photographs a grain glued on a pedestal turned by a stepper motor (N = 25
photographs 7.2 degrees apart, 180 degrees in all, pixel 4-5 um), binarises each photograph
with Otsu's threshold, extrudes every silhouette through the grain and intersects the prisms,
each turned by the angle of its photograph: the *visual hull* (Laurentini 1994), the largest
solid with those silhouettes. This module does the same:

1. :func:`read_photographs`: a folder of grey photographs (PNG, TIFF or JPEG; colour is turned
   to luminance), sorted by file name; photograph ``i`` was taken after turning the grain by
   ``i x step`` (:func:`view_angles`; positive = counter-clockwise seen from above) about the
   image's vertical axis through column ``C`` (default the centre column). Orthographic
   projection (a telecentric lens, or a macro lens far from the grain): image row ``r`` is the
   height ``z``, column ``c`` is ``u = (c - C) s`` with ``s`` the pixel size (m).
2. :func:`find_silhouette`: Otsu's threshold of each photograph (Otsu 1979,
   ``skimage.filters.threshold_otsu``), grain brighter or darker than the background decided
   from the image border, the largest connected region, its holes filled; rows from
   ``pedestal_row`` down (the pedestal or holder) are left out.
3. :func:`carve`: the hull on a voxel grid of the pixel size, every voxel projected into every
   silhouette (:func:`fem_grains.imaging._kernels.carve_hull`): voxel ``(x, y, z)`` of the grain
   frame is seen by photograph ``i`` at column ``C + (x cos t_i - y sin t_i) / s`` of row
   ``z``. Because every view is horizontal, each horizontal slice of the hull is the 2D hull of
   the grain's slice, which is what :func:`fem_grains.theory.visual_hull_ellipsoid_volume`
   computes exactly for the validation case ``visual_hull``.
4. :func:`reconstruct`: the above, the hull's volume, surface area (marching cubes), equivalent
   diameter, sphericity ``(36 pi V^2)^(1/3) / SA`` (Eq. 2-3) and principal axes
   (:func:`fem_grains.imaging.morphology.grain_properties`), and the volume against the number
   of photographs used (evenly spread subsets, Fig. 5-7): a change of more than 2 % between the
   last two counts is warned about (too few photographs).

Lengths are in metres, angles in radians unless a name ends in ``_deg``.

References
----------
N. Otsu, "A threshold selection method from gray-level histograms", IEEE Trans. SMC 9 (1979)
62-66, doi:10.1109/TSMC.1979.4310076.
A. Laurentini, "The visual hull concept for silhouette-based image understanding", IEEE Trans.
PAMI 16 (1994) 150-162, doi:10.1109/34.273735.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from fem_grains.errors import InputError, check_positive

__all__ = ["PHOTO_SUFFIXES", "Photographs", "Silhouette", "Hull", "Reconstruction", "read_photographs",
           "read_angles", "view_angles", "grain_is_bright", "find_silhouette", "find_silhouettes", "carve", "subset_indices",
           "volume_by_count", "silhouette_coverage", "hull_properties", "reconstruct", "CONVERGENCE_TOL"]

#: File endings read as photographs (case-insensitive).
PHOTO_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg")
#: Smallest silhouette (pixels) taken for a grain rather than noise.
MIN_AREA_PX = 16
#: Largest fraction of a photograph a silhouette may cover (above: no background left).
MAX_FILL = 0.95
#: Relative volume change between the last two photograph counts above which a warning is given.
CONVERGENCE_TOL = 0.02
#: Smallest fraction of a silhouette the hull must project back onto (:func:`silhouette_coverage`).
MIN_COVERAGE = 0.97
#: Tolerance on ``N x step`` = 180 or 360 degrees, as a fraction of one step (the thesis's
#: stepper: +-5 % per step).
STEP_TOL = 0.05


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
@dataclass
class Photographs:
    """Grey photographs of one grain, in turning order.

    Attributes
    ----------
    images
        ``(N, H, W)`` float64 grey values (the files' own scale).
    names
        File names (or labels), one per photograph.
    """

    images: np.ndarray
    names: list[str]


def _to_grey(a: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim == 3 and a.shape[-1] in (3, 4):  # RGB(A): luminance (ITU-R 709), alpha dropped
        a = np.tensordot(a[..., :3].astype(np.float64), [0.2125, 0.7154, 0.0721], axes=([-1], [0]))
    elif a.ndim == 3 and a.shape[-1] in (1, 2):  # grey (+ alpha)
        a = a[..., 0]
    if a.ndim != 2:
        raise InputError(f"photograph {name}: expected a 2D grey or colour image, got shape {a.shape}")
    if not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise InputError(f"photograph {name}: not a numeric image (dtype {a.dtype})")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise InputError(f"photograph {name}: holds NaN or infinite values")
    return a


def _read_one(path: Path) -> np.ndarray:
    try:
        if path.suffix.lower() in (".tif", ".tiff"):
            import tifffile

            with tifffile.TiffFile(path) as tf:
                if len(tf.pages) != 1:
                    raise InputError(f"photograph {path.name}: a TIFF of {len(tf.pages)} pages; one photograph per file")
                a = tf.pages[0].asarray()
        else:
            import imageio.v3 as iio

            a = iio.imread(path)
    except InputError:
        raise
    except Exception as err:  # noqa: BLE001  (any reader failure is a bad file)
        raise InputError(f"photograph {path.name}: cannot be read ({type(err).__name__}: {err})") from None
    return _to_grey(a, path.name)


def read_photographs(folder: str | Path) -> Photographs:
    """Read every photograph (:data:`PHOTO_SUFFIXES`) of ``folder`` in sorted file-name order.

    Raises
    ------
    InputError
        A missing folder, fewer than 2 photographs, an unreadable file or photographs of
        different sizes (each named).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"photographs: {folder} is not a folder")
    paths = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    if len(paths) < 2:
        raise InputError(f"photographs: {folder} holds {len(paths)} photograph(s) ({', '.join(PHOTO_SUFFIXES)}); "
                         "a visual hull needs at least 2")
    images = []
    for p in paths:
        a = _read_one(p)
        if images and a.shape != images[0].shape:
            raise InputError(f"photograph {p.name}: size {a.shape[1]} x {a.shape[0]} pixels differs from "
                             f"{paths[0].name} ({images[0].shape[1]} x {images[0].shape[0]})")
        images.append(a)
    return Photographs(np.stack(images), [p.name for p in paths])


def read_angles(path: str | Path) -> np.ndarray:
    """Turning angles in degrees from a text file: numbers separated by white space or commas,
    ``#`` starts a comment."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise InputError(f"angles file {path}: cannot be read ({err.strerror})") from None
    values = []
    for line in text.splitlines():
        for tok in line.split("#", 1)[0].replace(",", " ").split():
            try:
                values.append(float(tok))
            except ValueError:
                raise InputError(f"angles file {path}: {tok!r} is not a number") from None
    return np.asarray(values, dtype=np.float64)


def _largest_gap(angles: np.ndarray) -> float:
    """Largest angle (radians) between consecutive view directions, a view and its opposite alike."""
    d = np.sort(np.concatenate([angles % np.pi, angles % np.pi + np.pi]))
    return float(np.max(np.diff(np.concatenate([d, [d[0] + 2.0 * np.pi]]))))


def view_angles(n: int, step_deg: float | None = None, angles_deg=None) -> np.ndarray:
    """The turn (radians) of each of ``n`` photographs: ``i x step`` or a list of angles.

    Parameters
    ----------
    n
        Number of photographs (>= 2).
    step_deg
        Turn between consecutive photographs, degrees (negative: clockwise seen from above);
        ``n x |step|`` must be a half turn (views ``180 / n`` apart, the thesis's set-up) or a
        full turn, within :data:`STEP_TOL` of a step. Default ``180 / n``.
    angles_deg
        The turns themselves (``n`` of them), degrees; overrides ``step_deg``.

    Raises
    ------
    InputError
        Fewer than 2 photographs, a step that does not match the count, a wrong number of
        angles, or views leaving a gap of more than 90 degrees (the hull would be unbounded in
        that direction).
    """
    if int(n) < 2:
        raise InputError(f"{n} photograph(s): a visual hull needs at least 2")
    if angles_deg is not None:
        a = np.asarray(angles_deg, dtype=np.float64).ravel()
        if a.size != n:
            raise InputError(f"{a.size} angles for {n} photographs: give one angle per photograph")
        if not np.all(np.isfinite(a)):
            raise InputError("angles must be finite numbers (degrees)")
    else:
        step = 180.0 / n if step_deg is None else float(step_deg)
        if not math.isfinite(step) or step == 0.0:
            raise InputError(f"--step-deg must be a finite non-zero angle, got {step_deg!r}")
        total = n * abs(step)
        if min(abs(total - 180.0), abs(total - 360.0)) > STEP_TOL * abs(step):
            raise InputError(f"{n} photographs x step {step:g} deg = {total:g} deg: the step does not match the "
                             f"count (expected a half turn, step {180.0 / n:g} deg, or a full turn, "
                             f"{360.0 / n:g} deg); give --step-deg or --angles")
        a = np.arange(n) * step
    rad = np.deg2rad(a)
    gap = _largest_gap(rad)
    if gap > 0.5 * np.pi + 1e-9:
        raise InputError(f"the views leave a gap of {np.rad2deg(gap):.1f} deg between directions (more than 90): "
                         "spread the photographs over a half turn")
    return rad


# ---------------------------------------------------------------------------------------------
# silhouettes
# ---------------------------------------------------------------------------------------------
@dataclass
class Silhouette:
    """One photograph's silhouette.

    Attributes
    ----------
    mask
        ``(H, W)`` bool, the grain (rows from the pedestal row down are False).
    level
        ``(H, W)`` float32, the grey value's distance past the threshold on the grain's side,
        ``> 0`` on the mask and ``< 0`` off it: interpolated linearly between pixel centres, its
        zero line is the silhouette's edge to a fraction of a pixel (partial pixels), see
        :func:`carve`.
    threshold
        Otsu's threshold, in the photograph's grey values.
    bright
        The grain is brighter than the background (decided from the image border).
    area_px
        Pixels of the silhouette.
    """

    mask: np.ndarray
    level: np.ndarray
    threshold: float
    bright: bool
    area_px: int


def _region(image: np.ndarray, name: str, pedestal_row: int | None) -> np.ndarray:
    """The rows of ``image`` above the pedestal row."""
    img = np.asarray(image, dtype=np.float64)
    h = img.shape[0]
    rows = h if pedestal_row is None else int(pedestal_row)
    if not 2 < rows <= h:
        raise InputError(f"photograph {name}: pedestal row {pedestal_row} is outside the image's rows (3..{h})")
    return img[:rows]


def _otsu(region: np.ndarray, name: str) -> float:
    from skimage.filters import threshold_otsu

    if float(region.max()) == float(region.min()):
        raise InputError(f"photograph {name}: uniform grey value {region.min():g}: empty silhouette (no grain)")
    return float(threshold_otsu(region))


def _border(region: np.ndarray, pedestal_row: int | None) -> np.ndarray:
    """The region's border pixels (without the cut at the pedestal row)."""
    return np.concatenate([region[0], region[:, 0], region[:, -1]] + ([region[-1]] if pedestal_row is None else []))


def grain_is_bright(image: np.ndarray, name: str = "photograph", pedestal_row: int | None = None) -> bool:
    """The image border's median grey value is below Otsu's threshold: a dark background, so a
    bright grain."""
    region = _region(image, name, pedestal_row)
    return bool(np.median(_border(region, pedestal_row)) <= _otsu(region, name))


def find_silhouette(image: np.ndarray, name: str = "photograph", pedestal_row: int | None = None,
                    bright: bool | None = None) -> Silhouette:
    """Otsu's silhouette of one grey photograph (Otsu 1979, ``skimage.filters.threshold_otsu``).

    Parameters
    ----------
    image
        ``(H, W)`` grey values.
    name
        Named in error messages.
    pedestal_row
        First row (0 = top) of the pedestal or holder: that row and the ones below are left out
        of the threshold and of the silhouette (which may then touch that row).
    bright
        The grain is brighter than the background; default :func:`grain_is_bright` (from the
        image border).

    Returns
    -------
    Silhouette
        The largest connected region (8-connected) on the grain's side of the threshold, its
        holes filled.

    Raises
    ------
    InputError
        An empty silhouette (a uniform photograph or no grain), a full one (no background), or a
        silhouette touching the image border (the grain is cut off), naming the photograph.
    """
    region = _region(image, name, pedestal_row)
    h, w = np.shape(image)
    t = _otsu(region, name)
    if bright is None:
        bright = bool(np.median(_border(region, pedestal_row)) <= t)
    raw = region > t if bright else region <= t
    lab, n = ndimage.label(raw, structure=np.ones((3, 3), bool))
    if n == 0:
        raise InputError(f"photograph {name}: empty silhouette at Otsu threshold {t:g}")
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    grain = ndimage.binary_fill_holes(lab == int(np.argmax(sizes)))
    area = int(grain.sum())
    if area < MIN_AREA_PX:
        raise InputError(f"photograph {name}: empty silhouette ({area} pixels at Otsu threshold {t:g})")
    if area > MAX_FILL * grain.size:
        raise InputError(f"photograph {name}: full silhouette ({100.0 * area / grain.size:.0f} % of the image at "
                         f"Otsu threshold {t:g}): no background around the grain")
    edges = {"top": grain[0].any(), "left": grain[:, 0].any(), "right": grain[:, -1].any(),
             "bottom": pedestal_row is None and grain[-1].any()}
    touching = [k for k, v in edges.items() if v]
    if touching:
        raise InputError(f"photograph {name}: the silhouette touches the image border ({', '.join(touching)}): "
                         "the grain is cut off" + ("" if pedestal_row is not None else
                                                   " (or stands on a pedestal: give --pedestal-row)"))
    mask = np.zeros((h, w), bool)
    mask[:region.shape[0]] = grain
    g = np.full((h, w), -1.0)
    g[:region.shape[0]] = (region - t) if bright else (t - region)
    tiny = 1e-3 * max(float(np.abs(g).max()), 1e-30)
    # a pixel keeps its side of the edge: holes filled and specks dropped count as grain / background
    level = np.where(mask, np.maximum(g, tiny), np.minimum(g, -tiny)).astype(np.float32)
    return Silhouette(mask, level, t, bool(bright), area)


def find_silhouettes(images: np.ndarray, names: list[str], pedestal_row: int | None = None) -> tuple[list[Silhouette], bool]:
    """:func:`find_silhouette` of every photograph, and whether the grain is bright.

    The grain's side of the threshold is the majority of the photographs' borders
    (:func:`grain_is_bright`; a uniform photograph has no vote and fails in
    :func:`find_silhouette`), the same for every photograph: one whose grain fills the frame
    or reaches the border is then reported as such.
    """
    votes = []
    for im, nm in zip(images, names):
        try:
            votes.append(grain_is_bright(im, nm, pedestal_row))
        except InputError:
            pass
    bright = bool(sum(votes) * 2 >= len(votes)) if votes else True
    return [find_silhouette(im, nm, pedestal_row, bright) for im, nm in zip(images, names)], bright


# ---------------------------------------------------------------------------------------------
# carving
# ---------------------------------------------------------------------------------------------
@dataclass
class Hull:
    """The visual hull on a voxel grid of the pixel size.

    Attributes
    ----------
    voxels
        ``(nz, ny, nx)`` bool; ``z`` (axis 0) points up along the rotation axis, with a margin of
        empty voxels on every side.
    origin
        ``(x, y, z)`` of the lower corner of voxel ``[0, 0, 0]`` in pixels: ``x, y`` from the
        rotation axis, ``z`` from the photographs' bottom edge.
    """

    voxels: np.ndarray
    origin: np.ndarray

    @property
    def n_voxels(self) -> int:
        return int(np.count_nonzero(self.voxels))


def _grid(masks: np.ndarray, angles: np.ndarray, axis_column: float) -> np.ndarray:
    """Voxel-centre offsets (pixels) from the axis covering the hull of ``masks``: the grain's
    radius about the axis divided by ``cos(gap / 2)`` (the corner of the polygon of supporting
    lines that the largest gap between view directions leaves)."""
    cols = np.flatnonzero(masks.any(axis=(0, 1)))
    r = max(abs(cols[0] - axis_column), abs(cols[-1] - axis_column)) + 0.5
    half = r / math.cos(0.5 * _largest_gap(angles)) + 2.0
    c = np.arange(math.floor(axis_column - half), math.ceil(axis_column + half) + 1, dtype=np.float64)
    return c - axis_column


def carve(silhouettes: np.ndarray, angles: np.ndarray, axis_column: float | None = None, margin: int = 2) -> Hull:
    """The visual hull of the silhouettes (Laurentini 1994), by vectorised carving.

    Parameters
    ----------
    silhouettes
        ``(N, H, W)``: bool masks, or float levels (:attr:`Silhouette.level`, > 0 inside).
    angles
        ``(N,)`` turn of each photograph, radians (:func:`view_angles`).
    axis_column
        Image column of the rotation axis (pixel centres are integers); default ``(W - 1) / 2``.
    margin
        Empty voxel layers added on every side (for meshing).

    Returns
    -------
    Hull
        Voxel ``(x, y, z)`` is kept when, in every photograph, the level interpolated linearly
        at its image column ``C + x cos t - y sin t`` of row ``z`` is positive. A bool mask is
        taken as levels +-1 (its edge then lies half-way between pixel centres, the pixel edge);
        grey levels place it where the partial pixels put it (to ~0.1 pixel instead of +-0.5:
        without that, each view's rounding error, independent from view to view, would bias the
        intersection of many views inward by a fraction of a pixel).
    """
    from fem_grains.imaging._kernels import carve_hull

    m = np.asarray(silhouettes)
    a = np.asarray(angles, dtype=np.float64).ravel()
    if m.ndim != 3 or m.shape[0] != a.size:
        raise InputError(f"carve: silhouettes (N, H, W) and N angles expected, got {m.shape} and {a.size}")
    lev = np.where(m, 1.0, -1.0) if m.dtype == bool else m
    n, h, w = m.shape
    c0 = (w - 1) / 2.0 if axis_column is None else float(axis_column)
    inside = lev > 0
    rows = np.flatnonzero(inside.any(axis=(0, 2)))
    if rows.size == 0:
        raise InputError("carve: every silhouette is empty")
    r_lo, r_hi = int(rows[0]), int(rows[-1])
    coords = _grid(inside, a, c0)
    sub = np.ascontiguousarray(lev[:, r_lo:r_hi + 1][:, ::-1], dtype=np.float32)  # layer 0 = lowest row: z up
    vox = carve_hull(sub, np.cos(a), np.sin(a), coords, c0)
    vox = np.pad(vox, margin)
    origin = np.array([coords[0] - 0.5 - margin, coords[0] - 0.5 - margin, h - 1 - r_hi - margin], dtype=np.float64)
    return Hull(vox, origin)


def subset_indices(n: int, k: int) -> np.ndarray:
    """``k`` of ``n`` photographs spread evenly through the turning order (``round(i n / k)``)."""
    if not 1 <= k <= n:
        raise InputError(f"cannot choose {k} of {n} photographs")
    return np.floor(np.arange(k) * (n / k) + 0.5).astype(np.int64)


def volume_by_count(silhouettes: np.ndarray, angles: np.ndarray, axis_column: float | None, counts) -> np.ndarray:
    """Hull volume (voxels) from ``k`` evenly spread photographs (:func:`subset_indices`), for
    each ``k`` of ``counts`` (Fig. 5-7); ``silhouettes`` as for :func:`carve`."""
    masks = np.asarray(silhouettes)
    n = len(masks)
    out = []
    for k in counts:
        idx = subset_indices(n, int(k))
        if _largest_gap(np.asarray(angles)[idx]) > 0.5 * np.pi + 1e-9:
            out.append(np.nan)  # an unbounded hull: no volume
            continue
        out.append(float(carve(masks[idx], np.asarray(angles)[idx], axis_column, margin=0).n_voxels))
    return np.asarray(out)


def default_counts(n: int, n_points: int = 10) -> list[int]:
    """Photograph counts of the convergence curve: about ``n_points`` from 2 to ``n`` spread
    geometrically, always with ``n - 1`` and ``n``."""
    ks = set(np.unique(np.round(np.geomspace(2, n, n_points)).astype(int)).tolist()) | {max(2, n - 1), n}
    return sorted(k for k in ks if 2 <= k <= n)


def silhouette_coverage(hull: Hull, masks: np.ndarray, angles: np.ndarray, axis_column: float) -> np.ndarray:
    """Fraction of each silhouette (eroded by one pixel, which the sub-pixel edges may leave
    out) that the hull projects back onto.

    A visual hull reprojects onto its silhouettes by construction when the views are
    consistent; a wrong rotation axis or wrong angles leave part of the silhouettes
    unexplained (a hull that is too small): :func:`reconstruct` warns below
    :data:`MIN_COVERAGE`.
    """
    k, j, i = np.nonzero(hull.voxels)
    n, h, w = masks.shape
    x = hull.origin[0] + 0.5 + i
    y = hull.origin[1] + 0.5 + j
    row = (h - 1) - np.round(hull.origin[2] + k).astype(np.int64)  # layer k's row (z up, rows down)
    out = np.zeros(n)
    for v, t in enumerate(np.asarray(angles, dtype=np.float64)):
        col = np.floor(axis_column + x * math.cos(t) - y * math.sin(t) + 0.5).astype(np.int64)
        ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        seen = np.zeros(h * w, bool)
        seen[row[ok] * w + col[ok]] = True
        core = ndimage.binary_erosion(masks[v])
        out[v] = float(np.count_nonzero(seen.reshape(h, w) & core)) / max(int(np.count_nonzero(core)), 1)
    return out


# ---------------------------------------------------------------------------------------------
# the whole reconstruction
# ---------------------------------------------------------------------------------------------
def hull_properties(voxels: np.ndarray, pixel_size: float, surface_sigma: float = 1.0) -> dict:
    """Volume (m^3), surface area (m^2, marching cubes), equivalent diameter, sphericity
    (Eq. 2-3), principal lengths (m, major first; full axes ``2 sqrt(5 lambda)``, exact for an
    ellipsoid) and axes of a voxel solid (:func:`fem_grains.imaging.morphology.grain_properties`)."""
    from fem_grains.imaging.morphology import grain_properties

    g = grain_properties(np.asarray(voxels, dtype=np.int32), pixel_size, smooth_sigma=surface_sigma)
    vol = float(g.volume_m3[0])
    return {"volume": vol, "surface_area": float(g.surface_m2[0]),
            "diameter_equivalent": float((6.0 * vol / np.pi) ** (1.0 / 3.0)),
            "sphericity": float(g.sphericity[0]), "principal_lengths": g.axis_lengths[0].tolist(),
            "principal_axes": g.axes[0].T.tolist()}


@dataclass
class Reconstruction:
    """A grain reconstructed from its photographs (:func:`reconstruct`).

    Attributes
    ----------
    hull
        The visual hull (:class:`Hull`).
    pixel_size
        Pixel (and voxel) edge, m.
    angles
        Turn of each photograph used, radians.
    names
        The photographs used.
    axis_column
        Image column of the rotation axis.
    bright
        The grain is brighter than the background.
    silhouettes
        One :class:`Silhouette` per photograph used.
    properties
        :func:`hull_properties` of the hull.
    counts, volumes
        The convergence curve: hull volume (m^3) from ``counts[i]`` evenly spread photographs.
    coverage
        :func:`silhouette_coverage` of each photograph.
    warnings
        Messages also given as :class:`UserWarning`.
    """

    hull: Hull
    pixel_size: float
    angles: np.ndarray
    names: list[str]
    axis_column: float
    bright: bool
    silhouettes: list[Silhouette]
    properties: dict
    counts: list[int] = field(default_factory=list)
    volumes: list[float] = field(default_factory=list)
    coverage: list[float] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def volume(self) -> float:
        """Hull volume, m^3 (voxel count x pixel size^3)."""
        return self.hull.n_voxels * self.pixel_size**3


def reconstruct(images: np.ndarray, pixel_size: float, angles: np.ndarray, names: list[str] | None = None,
                axis_column: float | None = None, pedestal_row: int | None = None, n_max: int | None = None,
                counts=None, surface_sigma: float = 1.0, properties: bool = True) -> Reconstruction:
    """Silhouettes, visual hull and its properties from grey photographs (see the module).

    Parameters
    ----------
    images
        ``(N, H, W)`` grey photographs in turning order.
    pixel_size
        Pixel edge in the object plane, m (> 0).
    angles
        ``(N,)`` turns, radians (:func:`view_angles`).
    names
        Photograph names for the messages (default ``photo 0`` ...).
    axis_column
        Image column of the rotation axis; default the centre column ``(W - 1) / 2``.
    pedestal_row
        First row of the pedestal (left out of the silhouettes), if any.
    n_max
        Use at most this many photographs, spread evenly (:func:`subset_indices`).
    counts
        Photograph counts of the convergence curve (default :func:`default_counts`; ``()``
        for none).
    surface_sigma
        Smoothing (voxels) of the hull before marching cubes for its surface area.
    properties
        Compute :func:`hull_properties` (else ``properties`` holds the volume only).
    """
    px = check_positive(pixel_size, "pixel size (m)", "virtualise")
    ims = np.asarray(images, dtype=np.float64)
    if ims.ndim != 3:
        raise InputError(f"virtualise: photographs must be an (N, H, W) stack, got shape {ims.shape}")
    n, h, w = ims.shape
    names = list(names) if names is not None else [f"photo {i}" for i in range(n)]
    a = np.asarray(angles, dtype=np.float64).ravel()
    if n < 2:
        raise InputError(f"{n} photograph(s): a visual hull needs at least 2")
    if a.size != n:
        raise InputError(f"{a.size} angles for {n} photographs")
    c0 = (w - 1) / 2.0 if axis_column is None else float(axis_column)
    if not (math.isfinite(c0) and 0.0 <= c0 <= w - 1):
        raise InputError(f"--axis-column must be a column of the photographs (0..{w - 1}), got {axis_column!r}")
    if n_max is not None:
        if int(n_max) < 2:
            raise InputError(f"--n-max must be >= 2, got {n_max}")
        if int(n_max) < n:
            idx = subset_indices(n, int(n_max))
            ims, a, names = ims[idx], a[idx], [names[i] for i in idx]
            n = ims.shape[0]
            if _largest_gap(a) > 0.5 * np.pi + 1e-9:
                raise InputError(f"--n-max {n_max}: the photographs kept leave a gap of more than 90 deg")
    sils, bright = find_silhouettes(ims, names, pedestal_row)
    masks = np.stack([s.level for s in sils])
    hull = carve(masks, a, c0)
    if hull.n_voxels == 0:
        raise InputError("virtualise: the silhouettes have no voxel in common (wrong --axis-column or angles?)")
    props = hull_properties(hull.voxels, px, surface_sigma) if properties else {"volume": hull.n_voxels * px**3}
    rec = Reconstruction(hull, px, a, names, c0, bright, sils, props)
    counts = default_counts(n) if counts is None else [int(k) for k in counts if 2 <= int(k) <= n]
    msgs = []
    cov = silhouette_coverage(hull, np.stack([s.mask for s in sils]), a, c0)
    rec.coverage = cov.tolist()
    if cov.min() < MIN_COVERAGE:
        worst = int(np.argmin(cov))
        msgs.append(f"the hull projects onto only {100 * cov[worst]:.0f} % of the silhouette of photograph "
                    f"{names[worst]}: check the rotation axis (--axis-column) and the angles")
    msg = None
    if counts:
        v = volume_by_count(masks, a, c0, counts) * px**3
        rec.counts, rec.volumes = list(counts), v.tolist()
        if len(counts) >= 2 and np.isfinite(v[-2]) and abs(v[-1] / v[-2] - 1.0) > CONVERGENCE_TOL:
            msg = (f"the hull volume changes by {100.0 * abs(v[-1] / v[-2] - 1.0):.1f} % between {counts[-2]} and "
                   f"{counts[-1]} photographs (more than {100 * CONVERGENCE_TOL:.0f} %): too few photographs")
    if n == 2:
        msg = ("2 photographs: the volume's convergence cannot be checked (a sphere's hull from 2 views is "
               "27 % too large): too few photographs")
    for m in msgs + ([msg] if msg else []):
        rec.warnings.append(m)
        warnings.warn(m, stacklevel=2)
    return rec
