"""Surface height maps: read, level, characterise and synthesise rough surfaces (thesis ch. 6).

A height map is a 2-D array ``h[i, j]`` of heights in metres on a square grid of spacing
``dx`` (m): the first index runs along x, the second along y, positive heights stand out of the
surface, and the array is centred on the contact pole (node ``i`` sits at
``x_i = (i - (n_x - 1) / 2) dx``). The thesis measured two borosilicate beads with an optical
interferometer over 106 um x 106 um on a 0.184 um grid (rms 0.767 um rough, 0.096 um
semi-smooth; section 6.2.1).

Readers (:func:`read_height_map`): ``.npy`` (spacing from the caller or from a ``FILE.json``
side file ``{"spacing": ...}`` that :func:`write_height_map` writes), ``.npz`` (arrays
``heights`` and ``spacing``), plain text / CSV grids (``.txt``, ``.csv``, ``.dat``, ``.asc``; a
comment line ``# spacing = 1.84e-7`` gives the spacing) and TIFF (a JSON image description
``{"spacing": ...}``). A spacing given by the caller and one read from the file must agree
(relative difference below 1e-6), else an :class:`~fem_grains.errors.InputError`.

Characterisation (:func:`analyze_height_map`):

* form removal (:func:`remove_form`): ``"plane"`` is a least-squares plane
  ``c0 + c1 x + c2 y`` (tilt); ``"sphere"`` a least-squares paraboloid
  ``c0 + c1 x + c2 y + c3 (x^2 + y^2)``, the small-slope form of a spherical cap of radius
  ``R = -1 / (2 c3)`` (the bead's own curvature), subtracted with the tilt; ``"none"``
  removes only the mean;
* rms height ``h_rms = sqrt(<(h - <h>)^2>)``;
* rms slope ``g = sqrt(<|grad h|^2>)`` (the g of Pastewka & Robbins, Eq. 6-2, Fig. 6-10), by
  default from finite differences (``numpy.gradient``: second-order central differences inside,
  one-sided at the edges); ``slope_method="spectral"`` gives ``g^2 = sum q^2 C(q) / A``
  instead (the two agree for a surface resolved by several points per shortest wavelength);
* the power spectral density in the convention of Jacobs, Junge & Pastewka (2017),
  "Quantitative characterization of surface topography using spectral analysis", Surf. Topogr.
  Metrol. Prop. 5, 013001: ``C(q) = |h~(q)|^2 / A`` with ``h~(q) = dx^2 sum h e^{-i q.r}`` and
  ``A = L_x L_y``, so that ``<h^2> = int d^2q / (2 pi)^2 C(q)``; radially averaged in
  logarithmic bins (:func:`power_spectrum`). A measured (non-periodic) map is Hann-windowed
  first (``window=True``; the window's mean square is divided out);
* the Hurst exponent ``H`` from the self-affine law ``C(q) ~ q^(-2 (1 + H))``: a least-squares
  line through ``log C`` against ``log q`` between ``q_min`` and ``q_max`` (default from twice
  the lowest wavevector, or the roll-off, to a quarter of the Nyquist wavevector ``pi / dx``).

Synthesis (:func:`self_affine_surface`): a Gaussian random surface by Fourier filtering of white
noise (Persson et al. 2005, J. Phys.: Condens. Matter 17, R1; Jacobs et al. 2017 sec. 2):
``C(q) = C0`` below the roll-off wavevector ``q_r = 2 pi / lambda_r``,
``C0 (q / q_r)^(-2 (1 + H))`` up to the short-wavelength cut-off ``q_s = 2 pi / lambda_s`` and
zero beyond; random phases from a seeded generator; the result is periodic and rescaled to the
requested rms height exactly.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fem_grains.errors import InputError, check_input_file, check_positive, reading

__all__ = ["HeightMap", "SurfaceStats", "analyze_height_map", "grid_coordinates", "hurst_exponent",
           "plot_height_map", "power_spectrum", "read_height_map", "remove_form", "rms_height", "rms_slope",
           "self_affine_surface", "write_height_map"]

#: Smallest map (points per side) the statistics are defined on.
MIN_POINTS = 8
TEXT_SUFFIXES = (".txt", ".csv", ".dat", ".asc")
TIFF_SUFFIXES = (".tif", ".tiff")
FORMS = ("plane", "sphere", "none")
_SPACING_RE = re.compile(r"spacing\s*[=:]\s*([-+0-9.eE]+)")


@dataclass
class HeightMap:
    """Heights ``h[i, j]`` (m; i along x, j along y, positive out of the surface, centred on the
    contact pole) on a square grid of spacing ``spacing`` (m)."""

    heights: np.ndarray
    spacing: float
    source: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def size(self) -> tuple[float, float]:
        """Side lengths (m) of the map, ``n dx`` (the periodic length of its spectrum)."""
        return self.heights.shape[0] * self.spacing, self.heights.shape[1] * self.spacing


def _validate_heights(h, where: str) -> np.ndarray:
    """``h`` as a finite 2-D float64 array of at least MIN_POINTS x MIN_POINTS, else InputError."""
    a = np.asarray(h)
    if a.dtype.kind not in "iuf":
        raise InputError(f"{where}: heights must be real numbers, got dtype {a.dtype}")
    if a.ndim != 2:
        raise InputError(f"{where}: a height map is a 2-D array, got shape {a.shape}")
    if min(a.shape) < MIN_POINTS:
        raise InputError(f"{where}: a height map needs at least {MIN_POINTS} x {MIN_POINTS} points, got {a.shape}")
    a = a.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(f"{where}: {int(bad.sum())} of {a.size} heights are NaN or infinite (first at "
                         f"[{i}, {j}]); fill or crop the missing points first")
    return a


def _spacing(given, read, where: str) -> float:
    """The map spacing: the caller's and the file's must agree where both exist."""
    if given is not None:
        given = check_positive(given, "spacing (m)", where)
    if read is not None:
        read = check_positive(read, "spacing read from the file (m)", where)
    if given is not None and read is not None and abs(given - read) > 1e-6 * read:
        raise InputError(f"{where}: mismatched spacing: given {given:.6g} m, the file says {read:.6g} m")
    sp = given if given is not None else read
    if sp is None:
        raise InputError(f"{where}: the grid spacing is unknown; give it (--spacing, e.g. 0.184um)")
    return sp


def _sidecar(path: Path) -> Path:
    return path.with_suffix(".json")


def read_height_map(path, spacing: float | None = None) -> HeightMap:
    """Read a height map (``.npy``, ``.npz``, text/CSV grid or TIFF; see the module docstring).

    Parameters
    ----------
    path
        The file.
    spacing
        Grid spacing (m); optional where the file carries it (it must then agree).

    Raises
    ------
    InputError
        Missing, empty, corrupt or foreign file; not a 2-D real map; NaN heights; unknown or
        mismatched spacing.
    """
    p = check_input_file(path, "height map")
    suffix = p.suffix.lower()
    read_sp = None
    with reading(p, "height map"):
        if suffix == ".npy":
            h = np.load(p, allow_pickle=False)
            side = _sidecar(p)
            if side.is_file():
                read_sp = json.loads(side.read_text()).get("spacing")
        elif suffix == ".npz":
            with np.load(p, allow_pickle=False) as z:
                if "heights" not in z:
                    raise InputError(f"height map {p}: an .npz map holds arrays 'heights' and 'spacing', "
                                     f"got {sorted(z.files)}")
                h = z["heights"]
                read_sp = float(z["spacing"]) if "spacing" in z else None
        elif suffix in TEXT_SUFFIXES:
            text = p.read_text()
            for line in text.splitlines():
                m = _SPACING_RE.search(line) if line.lstrip().startswith("#") else None
                if m:
                    read_sp = float(m.group(1))
                    break
            delim = "," if "," in text else None
            h = np.loadtxt(p, delimiter=delim, comments="#", ndmin=2)
        elif suffix in TIFF_SUFFIXES:
            import tifffile

            with tifffile.TiffFile(p) as tf:
                h = tf.asarray()
                desc = tf.pages[0].description or ""
            if desc.strip().startswith("{"):
                try:
                    read_sp = json.loads(desc).get("spacing")
                except json.JSONDecodeError:
                    read_sp = None
        else:
            raise InputError(f"height map {p}: unknown format {suffix!r}; use .npy, .npz, "
                             f"{', '.join(TEXT_SUFFIXES)} or .tif")
    heights = _validate_heights(h, f"height map {p}")
    return HeightMap(heights, _spacing(spacing, read_sp, f"height map {p}"), str(p))


def write_height_map(hm: HeightMap, path, meta: dict | None = None) -> Path:
    """Write ``hm`` as ``.npy`` (with a ``FILE.json`` side file holding the spacing and
    ``meta``), ``.npz`` or ``.tif`` (spacing in the JSON description)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    info = {"spacing": hm.spacing, "units": "m", "axes": "x, y", **(meta or {})}
    suffix = p.suffix.lower()
    if suffix == ".npy":
        np.save(p, hm.heights)
        _sidecar(p).write_text(json.dumps(info, indent=1))
    elif suffix == ".npz":
        np.savez(p, heights=hm.heights, spacing=hm.spacing)
    elif suffix in TIFF_SUFFIXES:
        import tifffile

        tifffile.imwrite(p, hm.heights.astype(np.float64), description=json.dumps(info))
    else:
        raise InputError(f"height map {p}: write .npy, .npz or .tif")
    return p


def grid_coordinates(shape, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates (m) of a map centred on the pole: ``x[i] = (i - (n_x - 1) / 2) dx``."""
    nx, ny = shape
    return (np.arange(nx) - 0.5 * (nx - 1)) * spacing, (np.arange(ny) - 0.5 * (ny - 1)) * spacing


# ---------------------------------------------------------------------------------------------
# form removal and statistics
# ---------------------------------------------------------------------------------------------
def remove_form(heights, spacing: float, form: str = "plane") -> tuple[np.ndarray, dict]:
    """Subtract the least-squares form: ``"plane"`` (tilt), ``"sphere"`` (tilt and the cap's
    paraboloid ``c3 (x^2 + y^2)``, radius ``-1 / (2 c3)``) or ``"none"`` (the mean).

    Returns
    -------
    residual, info
        The levelled heights, and ``{"form", "coefficients", "sphere_radius"}`` (the fitted
        radius in m for ``"sphere"``, positive for a convex cap; else None).
    """
    if form not in FORMS:
        raise InputError(f"form must be one of {FORMS}, got {form!r}")
    h = _validate_heights(heights, "remove_form")
    x, y = grid_coordinates(h.shape, check_positive(spacing, "spacing (m)", "remove_form"))
    X, Y = np.meshgrid(x, y, indexing="ij")
    cols = [np.ones_like(X)]
    if form in ("plane", "sphere"):
        cols += [X, Y]
    if form == "sphere":
        cols.append(X**2 + Y**2)
    M = np.stack([c.ravel() for c in cols], axis=1)
    coef, *_ = np.linalg.lstsq(M, h.ravel(), rcond=None)
    resid = h - (M @ coef).reshape(h.shape)
    radius = None
    if form == "sphere" and coef[3] != 0.0:
        radius = float(-1.0 / (2.0 * coef[3]))
    return resid, {"form": form, "coefficients": [float(c) for c in coef], "sphere_radius": radius}


def rms_height(heights) -> float:
    """``sqrt(<(h - <h>)^2>)`` (m)."""
    h = np.asarray(heights, dtype=float)
    return float(np.sqrt(np.mean((h - h.mean()) ** 2)))


def rms_slope(heights, spacing: float, method: str = "fd") -> float:
    """Rms slope ``g = sqrt(<|grad h|^2>)``.

    ``method="fd"``: gradients by ``numpy.gradient`` (second-order central differences inside,
    first-order one-sided at the edges); ``"spectral"``: ``g^2 = sum_q q^2 C(q) / A`` over the
    (unwindowed, periodic) discrete spectrum, Jacobs et al. (2017) Eq. 21.
    """
    h = np.asarray(heights, dtype=float)
    dx = check_positive(spacing, "spacing (m)", "rms_slope")
    if method == "fd":
        gx, gy = np.gradient(h, dx, dx)
        return float(np.sqrt(np.mean(gx**2 + gy**2)))
    if method == "spectral":
        qx, qy, c2 = _psd_2d(h, dx, window=False)
        q2 = qx[:, None] ** 2 + qy[None, :] ** 2
        area = h.shape[0] * h.shape[1] * dx * dx
        return float(np.sqrt(np.sum(q2 * c2) / area))
    raise InputError(f"rms_slope: method must be 'fd' or 'spectral', got {method!r}")


def _psd_2d(h: np.ndarray, dx: float, window: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wavevectors (rad/m) and the 2-D PSD ``C(q) = dx^2 |FFT(h)|^2 / (n_x n_y)`` (m^4)."""
    h = h - h.mean()
    nx, ny = h.shape
    if window:
        w = np.outer(np.hanning(nx), np.hanning(ny))
        h = h * w / np.sqrt(np.mean(w**2))
    c2 = dx * dx * np.abs(np.fft.fft2(h)) ** 2 / (nx * ny)
    qx = 2.0 * np.pi * np.fft.fftfreq(nx, d=dx)
    qy = 2.0 * np.pi * np.fft.fftfreq(ny, d=dx)
    return qx, qy, c2


def power_spectrum(heights, spacing: float, *, window: bool = True, bins_per_decade: int = 10) -> dict:
    """Radially averaged PSD (Jacobs et al. 2017 convention, see the module docstring).

    Returns
    -------
    dict
        ``{"q": bin centres (rad/m), "C": mean C(q) in each bin (m^4), "count": wavevectors
        per bin}``; bins without wavevectors are dropped. q runs from ``2 pi / L`` to the
        Nyquist ``pi / dx``.
    """
    h = np.asarray(heights, dtype=float)
    dx = check_positive(spacing, "spacing (m)", "power_spectrum")
    qx, qy, c2 = _psd_2d(h, dx, window)
    q = np.sqrt(qx[:, None] ** 2 + qy[None, :] ** 2).ravel()
    c2 = c2.ravel()
    q_lo = 2.0 * np.pi / (max(h.shape) * dx)
    q_hi = np.pi / dx
    n_bins = max(2, int(math.ceil(bins_per_decade * math.log10(q_hi / q_lo))))
    edges = np.logspace(math.log10(q_lo) - 1e-9, math.log10(q_hi) + 1e-9, n_bins + 1)
    idx = np.digitize(q, edges) - 1
    ok = (idx >= 0) & (idx < n_bins)
    count = np.bincount(idx[ok], minlength=n_bins)
    total = np.bincount(idx[ok], weights=c2[ok], minlength=n_bins)
    qsum = np.bincount(idx[ok], weights=q[ok], minlength=n_bins)
    keep = count > 0
    return {"q": (qsum[keep] / count[keep]).tolist(), "C": (total[keep] / count[keep]).tolist(),
            "count": count[keep].tolist()}


def hurst_exponent(spectrum: dict, q_min: float | None = None, q_max: float | None = None) -> dict:
    """Hurst exponent from ``C ~ q^(-2 (1 + H))``: a least-squares line in log-log between
    ``q_min`` (default twice the lowest bin's q) and ``q_max`` (default a quarter of the
    highest, i.e. of Nyquist, where the grid's own smoothing has not set in).

    Returns
    -------
    dict
        ``{"hurst", "slope", "prefactor", "q_min", "q_max"}`` (``C = prefactor q^slope``).
    """
    q, c = np.asarray(spectrum["q"]), np.asarray(spectrum["C"])
    lo = 2.0 * q.min() if q_min is None else float(q_min)
    hi = 0.25 * q.max() if q_max is None else float(q_max)
    sel = (q >= lo) & (q <= hi) & (c > 0)
    if sel.sum() < 3:
        raise InputError(f"hurst_exponent: fewer than 3 spectrum bins with C > 0 between q = {lo:.3g} and "
                         f"{hi:.3g} rad/m; widen the range or use a larger map")
    slope, icpt = np.polyfit(np.log(q[sel]), np.log(c[sel]), 1)
    return {"hurst": float(-0.5 * slope - 1.0), "slope": float(slope), "prefactor": float(np.exp(icpt)),
            "q_min": float(lo), "q_max": float(hi)}


@dataclass
class SurfaceStats:
    """What :func:`analyze_height_map` reports (SI units)."""

    shape: tuple[int, int]
    spacing: float
    form: dict
    rms_height: float
    rms_slope: float
    rms_slope_spectral: float
    hurst: dict
    spectrum: dict = field(repr=False)

    def as_dict(self) -> dict:
        return {"shape": list(self.shape), "spacing": self.spacing, "form": self.form,
                "rms_height": self.rms_height, "rms_slope": self.rms_slope,
                "rms_slope_definition": "finite differences (numpy.gradient, central inside)",
                "rms_slope_spectral": self.rms_slope_spectral, "hurst": self.hurst, "spectrum": self.spectrum}


def analyze_height_map(hm: HeightMap, form: str = "plane", window: bool = True, q_min: float | None = None,
                       q_max: float | None = None) -> tuple[np.ndarray, SurfaceStats]:
    """Level ``hm`` (:func:`remove_form`) and characterise it; returns the levelled heights and
    the :class:`SurfaceStats`."""
    resid, info = remove_form(hm.heights, hm.spacing, form)
    spec = power_spectrum(resid, hm.spacing, window=window)
    stats = SurfaceStats(resid.shape, hm.spacing, info, rms_height(resid), rms_slope(resid, hm.spacing),
                         rms_slope(resid, hm.spacing, "spectral"), hurst_exponent(spec, q_min, q_max), spec)
    return resid, stats


# ---------------------------------------------------------------------------------------------
# synthesis
# ---------------------------------------------------------------------------------------------
def self_affine_surface(n, spacing: float, hurst: float, rms_height: float, *,
                        rolloff_wavelength: float | None = None, short_wavelength: float | None = None,
                        seed: int | None = 0) -> HeightMap:
    """A periodic self-affine Gaussian surface by Fourier filtering (Persson et al. 2005;
    Jacobs et al. 2017).

    Parameters
    ----------
    n
        Points per side (int) or ``(n_x, n_y)``.
    spacing
        Grid spacing dx (m).
    hurst
        Hurst exponent H in (0, 1]: ``C(q) ~ q^(-2 (1 + H))`` between the cut-offs.
    rms_height
        Rms height (m) of the result (imposed exactly).
    rolloff_wavelength
        lambda_r (m): C is flat for ``q < 2 pi / lambda_r``; default the map's side (no
        roll-off).
    short_wavelength
        lambda_s (m): C = 0 for ``q > 2 pi / lambda_s``; default ``4 dx`` (four points per
        shortest wavelength, so that finite-difference slopes are resolved).
    seed
        Seed of ``numpy.random.default_rng``.
    """
    nx, ny = (int(n), int(n)) if np.ndim(n) == 0 else (int(n[0]), int(n[1]))
    if min(nx, ny) < MIN_POINTS:
        raise InputError(f"self_affine_surface: at least {MIN_POINTS} points per side, got {(nx, ny)}")
    dx = check_positive(spacing, "spacing (m)", "self_affine_surface")
    if not 0.0 < float(hurst) <= 1.0:
        raise InputError(f"self_affine_surface: Hurst exponent must be in (0, 1], got {hurst}")
    h_rms = check_positive(rms_height, "rms height (m)", "self_affine_surface")
    side = max(nx, ny) * dx
    lam_r = side if rolloff_wavelength is None else check_positive(rolloff_wavelength, "roll-off wavelength (m)",
                                                                   "self_affine_surface")
    lam_s = 4.0 * dx if short_wavelength is None else check_positive(short_wavelength, "short-wavelength cut-off (m)",
                                                                     "self_affine_surface")
    if not (2.0 * dx <= lam_s < lam_r):
        raise InputError(f"self_affine_surface: need 2 dx <= short-wavelength cut-off < roll-off wavelength, got "
                         f"dx = {dx:.3g}, lambda_s = {lam_s:.3g}, lambda_r = {lam_r:.3g} m")
    qx = 2.0 * np.pi * np.fft.fftfreq(nx, d=dx)
    qy = 2.0 * np.pi * np.fft.fftfreq(ny, d=dx)
    q = np.sqrt(qx[:, None] ** 2 + qy[None, :] ** 2)
    q_r, q_s = 2.0 * np.pi / lam_r, 2.0 * np.pi / lam_s
    psd = np.where(q < q_r, 1.0, (np.maximum(q, q_r) / q_r) ** (-2.0 * (1.0 + float(hurst))))
    psd[(q > q_s) | (q == 0.0)] = 0.0
    rng = np.random.default_rng(seed)
    noise = np.fft.fft2(rng.standard_normal((nx, ny)))  # Hermitian: the filtered field is real
    h = np.real(np.fft.ifft2(noise * np.sqrt(psd)))
    h -= h.mean()
    h *= h_rms / np.sqrt(np.mean(h**2))  # the parameter rms_height shadows the function here
    return HeightMap(h, dx, f"self-affine H={hurst} seed={seed}")


# ---------------------------------------------------------------------------------------------
# chart
# ---------------------------------------------------------------------------------------------
def plot_height_map(heights, stats: SurfaceStats, path, title: str = "") -> Path:
    """Map (um) and its radially averaged PSD with the Hurst fit, side by side."""
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    h = np.asarray(heights)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.4))
    ext = 0.5 * np.array([-h.shape[0], h.shape[0], -h.shape[1], h.shape[1]]) * stats.spacing * 1e6
    im = ax.imshow(h.T * 1e6, origin="lower", extent=ext, cmap="viridis")
    fig.colorbar(im, ax=ax, label="height (um)")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_title(f"{title} form removed: {stats.form['form']}; rms height {stats.rms_height * 1e6:.3f} um, "
                 f"rms slope g {stats.rms_slope:.3f}", fontsize=8)
    q, c = np.asarray(stats.spectrum["q"]), np.asarray(stats.spectrum["C"])
    bx.loglog(q, c, "k.", ms=4, label="radially averaged C(q)")
    hu = stats.hurst
    qf = np.array([hu["q_min"], hu["q_max"]])
    bx.loglog(qf, hu["prefactor"] * qf ** hu["slope"], "r-", lw=1.5,
              label=f"fit q^{hu['slope']:.2f}: H = {hu['hurst']:.3f}")
    bx.set_xlabel("wavevector q (rad/m)")
    bx.set_ylabel("PSD C(q) (m^4)")
    bx.set_title("power spectrum (Jacobs et al. 2017 convention)", fontsize=8)
    bx.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
