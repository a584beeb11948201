"""Validation case ``visual_hull``: the reconstruction of a grain from N photographs (thesis ch. 5.2.3, Figs. 5-5 to 5-7).

Synthetic photographs of a sphere or a tilted ellipsoid, ``N`` views ``180 / N`` degrees apart
(:mod:`fem_grains.imaging.synthetic_photographs`: partial pixels, Gaussian noise, 8-bit grey
levels), are reconstructed by :func:`fem_grains.imaging.silhouette.reconstruct` (Otsu
silhouettes, voxel carving). The hull volume is compared with

(a) the exact volume of the visual hull of those N silhouettes: for the sphere every slice is
    the regular 2N-gon around the circle, ``V_grain / V_hull = pi / (2N tan(pi / 2N))``
    (:func:`fem_grains.theory.visual_hull_sphere_ratio`); for the ellipsoid every slice is the
    polygon of the N pairs of supporting lines of the slice's ellipse, intersected exactly
    (:func:`fem_grains.theory.visual_hull_ellipsoid_volume`), and
(b) the true volume of the shape (the thesis's ``V_R / V_M``: 0.95 for 4 projections, no
    measurable difference from 20-25 on).

``max_rel_error`` is the worst ``|V_rec / V_hull_exact - 1|`` over the N given (target 1 % at
about 150 pixels across the grain, for every N from 2 to 30).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from fem_grains.errors import InputError
from fem_grains.validation.framework import Curve, Case, curve_chart, make_record, param, params_record, validate_fields

#: Semi-axes of the ellipsoid as fractions of half the diameter, and its tilt (degrees) of the
#: long axis away from the horizontal and azimuth: a scalene grain not aligned with the stage.
ELLIPSOID_RATIOS = (1.0, 0.7, 0.55)
ELLIPSOID_TILT = (30.0, 20.0)


@dataclass
class VisualHullParams:
    """Inputs of the ``visual_hull`` case (SI units).

    Attributes
    ----------
    shape
        ``sphere`` or ``ellipsoid`` (semi-axes :data:`ELLIPSOID_RATIOS` x D/2, tilted by
        :data:`ELLIPSOID_TILT`).
    diameter
        Sphere diameter / ellipsoid's longest axis, m.
    pixel_size
        Pixel edge, m (default: 150 pixels across the grain).
    projections
        The photograph counts N (views 180 / N degrees apart).
    noise
        Gaussian noise, fraction of the grain-background contrast.
    margin
        Background around the grain, fraction of the diameter on each side.
    seed
        Noise seed.
    """

    shape: str = param("sphere", "sphere or ellipsoid", choices=("sphere", "ellipsoid"))
    diameter: float = param(0.75e-3, "grain diameter (longest axis)", unit="length", check="positive")
    pixel_size: float = param(5e-6, "pixel size in the object plane", unit="length", check="positive")
    projections: tuple = param(tuple(range(2, 31)), "photograph counts N (views 180/N deg apart)")
    noise: float = param(0.03, "noise standard deviation, fraction of the contrast", check="nonneg")
    margin: float = param(0.12, "background on each side, fraction of the diameter", check="positive")
    seed: int = 0
    extra: dict = field(default_factory=dict)

    def validate(self) -> None:
        validate_fields(self, "visual_hull")
        if not self.projections or any(int(n) != n or n < 2 for n in self.projections):
            raise InputError(f"visual_hull: --projections must be integers >= 2, got {list(self.projections)}")
        across = self.diameter / self.pixel_size
        if not 8 <= across <= 1000:
            raise InputError(f"visual_hull: the grain is {across:.0f} pixels across (diameter / pixel size); "
                             "use 8 to 1000")

    def ellipsoid(self) -> np.ndarray:
        """The shape's matrix ``A`` (m^-2): ``p^T A p <= 1``."""
        from fem_grains import theory
        from fem_grains.imaging.synthetic_photographs import tilted_rotation

        r = 0.5 * self.diameter
        if self.shape == "sphere":
            return theory.ellipsoid_matrix([r, r, r])
        return theory.ellipsoid_matrix([r * f for f in ELLIPSOID_RATIOS], tilted_rotation(*ELLIPSOID_TILT))


def run_visual_hull(p: VisualHullParams, comm=None, out_dir=None, progress: bool = True) -> dict:
    """Render, reconstruct and compare for every N of ``p.projections``; returns the record."""
    import sys

    from fem_grains import theory
    from fem_grains.imaging.silhouette import reconstruct
    from fem_grains.imaging.synthetic_photographs import render_photographs

    p.validate()
    t0 = time.perf_counter()
    A = p.ellipsoid()
    half_extent = np.sqrt(np.diag(np.linalg.inv(A)))  # the ellipsoid's half extents along x, y, z
    size = int(math.ceil((2.0 * max(half_extent) + 2.0 * p.margin * p.diameter) / p.pixel_size)) | 1
    v_true = 4.0 / 3.0 * math.pi / math.sqrt(np.linalg.det(A))
    counts, v_rec, v_exact, walls, thresholds = [], [], [], [], []
    for n in sorted(set(int(k) for k in p.projections)):
        t1 = time.perf_counter()
        angles = np.arange(n) * math.pi / n
        images = render_photographs(A, angles, p.pixel_size, (size, size), background=40.0, grain=200.0,
                                    noise=p.noise * 160.0, seed=p.seed + n)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # N = 2 is "too few photographs" on purpose here
            rec = reconstruct(images, p.pixel_size, angles, counts=(), properties=False)
        exact = (theory.visual_hull_sphere_volume(p.diameter, n).item() if p.shape == "sphere"
                 else theory.visual_hull_ellipsoid_volume(A, angles))
        counts.append(n)
        v_rec.append(rec.volume)
        v_exact.append(float(exact))
        thresholds.append(float(np.mean([s.threshold for s in rec.silhouettes])))
        walls.append(time.perf_counter() - t1)
        if progress:
            sys.stderr.write(f"\rvisual_hull: N = {n:3d}  V/V_hull_exact - 1 = {100 * (rec.volume / exact - 1):+.3f} %  "
                             f"({walls[-1]:.1f} s)")
            sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
    v_rec, v_exact = np.asarray(v_rec), np.asarray(v_exact)
    err = v_rec / v_exact - 1.0
    return make_record(
        "visual_hull", params_record(p, pixels_across=p.diameter / p.pixel_size, image_size=size),
        float(np.max(np.abs(err))), time.perf_counter() - t0,
        series={"n_projections": counts, "volume_reconstructed": v_rec.tolist(), "volume_hull_exact": v_exact.tolist(),
                "rel_error": err.tolist(), "ratio_true_to_hull_exact": (v_true / v_exact).tolist(),
                "ratio_true_to_reconstructed": (v_true / v_rec).tolist(), "threshold_mean": thresholds,
                "wall_s": walls},
        scalars={"volume_true": v_true, "max_rel_error_vs_true_last": float(v_rec[-1] / v_true - 1.0),
                 "n_first": counts[0], "n_last": counts[-1], "wall_per_reconstruction_s": float(np.mean(walls))})


def plot(record: dict, path) -> object:
    """``V_true / V_hull`` against N (Fig. 5-7), exact and reconstructed, with the errors."""
    s, prm = record["series"], record["params"]
    n = np.asarray(s["n_projections"])
    exact = np.asarray(s["ratio_true_to_hull_exact"])
    rec = np.asarray(s["ratio_true_to_reconstructed"])
    return curve_chart(
        path, n, [Curve(exact, "k-", "exact visual hull of N silhouettes"),
                  Curve(rec, "ro", "reconstructed (Otsu + carving)", {"ms": 4})],
        [Curve(np.asarray(s["rel_error"]), "r.-", "V_rec / V_hull_exact - 1")],
        xlabel="number of photographs N (180/N deg apart)", ylabel="V_true / V_hull",
        title=f"Visual hull of a {prm['shape']}, {prm['pixels_across']:.0f} pixels across (cf. Fig. 5-7)",
        hlines=[(1.0, "true volume"), (0.95, "thesis: 0.95 at N = 4")],
        error_title=f"max |error| {100 * record['max_rel_error']:.2f} % (target 1 %), wall {record['wall_s']:.1f} s")


CASE = Case(
    "visual_hull", VisualHullParams, run_visual_hull,
    options=("shape", "diameter", "pixel_size", "projections", "noise", "margin"),
    plot=plot, help="grain volume from N photographs (visual hull) vs its exact hull (Figs. 5-5 to 5-7)",
    summary="visual_hull ({shape}): max |V_rec/V_hull_exact - 1| {max_rel_error:.2f %} over N = "
            "{n_first}..{n_last}; V_rec/V_true - 1 at N = {n_last}: {max_rel_error_vs_true_last:.2f %}; wall {wall_s:.1f} s",
    description=__doc__)
