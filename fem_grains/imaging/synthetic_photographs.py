"""Synthetic photographs of an ellipsoidal grain on a rotating stage, with a known visual hull.

The set-up of :mod:`fem_grains.imaging.silhouette` (thesis ch. 5.2.1): orthographic views along
a horizontal direction, the grain turned by ``angles`` (radians, counter-clockwise seen from
above) about the vertical axis through image column ``axis_column``; image row ``r`` has its
centre at height ``z = (H - 1/2 - r) s`` (``s`` the pixel size, m) and column ``c`` at
``u = (c - C) s``.

An ellipsoid ``(p - c)^T A (p - c) <= 1`` turned by ``t`` casts the ellipse
``(q - q_c)^T M (q - q_c) <= 1`` on the image plane ``q = (u, z)``, with
``M = (P R_t A^-1 R_t^T P^T)^-1`` (``P`` keeps ``x`` and ``z``). Each pixel's grey value is the
fraction of it the ellipse covers (partial pixels: exact along a row, ``supersample`` sub-rows
in height), mapped between ``background`` and ``grain`` grey values, plus Gaussian noise, and
optionally rounded to 8-bit grey levels. The exact hull volume of such views is
:func:`fem_grains.theory.visual_hull_ellipsoid_volume`.
"""

from __future__ import annotations

import math

import numpy as np

from fem_grains.errors import InputError, check_positive

__all__ = ["rotation_z", "ellipse_on_image", "render_photographs", "tilted_rotation"]


def rotation_z(t: float) -> np.ndarray:
    """Rotation by ``t`` (radians) about ``z``, counter-clockwise seen from above."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tilted_rotation(tilt_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """A rotation tilting ``z`` by ``tilt_deg`` about ``x``, then turning by ``azimuth_deg``
    about ``z`` (so a spheroid's axis leans away from the rotation axis)."""
    t = math.radians(tilt_deg)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(t), -math.sin(t)], [0.0, math.sin(t), math.cos(t)]])
    return rotation_z(math.radians(azimuth_deg)) @ rx


def ellipse_on_image(A: np.ndarray, centre, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(M, q_c)``: the ellipse ``(q - q_c)^T M (q - q_c) <= 1`` on the image plane ``q = (u, z)``
    that the ellipsoid ``(p - centre)^T A (p - centre) <= 1`` casts when turned by ``t``."""
    R = rotation_z(t)
    cov = R @ np.linalg.inv(A) @ R.T
    P = cov[np.ix_([0, 2], [0, 2])]
    c = R @ np.asarray(centre, dtype=np.float64)
    return np.linalg.inv(P), np.array([c[0], c[2]])


def render_photographs(A, angles, pixel_size: float, shape: tuple[int, int], centre=(0.0, 0.0, None),
                       axis_column: float | None = None, background: float = 40.0, grain: float = 200.0,
                       noise: float = 4.0, supersample: int = 8, quantise: bool = True,
                       seed: int | None = 0) -> np.ndarray:
    """Grey photographs ``(N, H, W)`` of the ellipsoid ``A`` (m^-2) in views turned by ``angles``.

    Parameters
    ----------
    A
        ``(3, 3)`` ellipsoid matrix (:func:`fem_grains.theory.ellipsoid_matrix`), grain frame.
    angles
        Turns, radians.
    pixel_size
        Pixel edge in the object plane, m.
    shape
        ``(H, W)`` pixels.
    centre
        Grain centre ``(x, y, z)`` in the grain frame, m (``x, y`` from the rotation axis);
        ``z = None`` puts it at mid-height.
    axis_column
        Column of the rotation axis; default ``(W - 1) / 2``.
    background, grain
        Grey values of the background and of the grain (a dark grain: ``grain < background``).
    noise
        Standard deviation of the Gaussian noise, grey values.
    supersample
        Sub-rows per pixel row (coverage along a row is exact).
    quantise
        Round and clip to 0..255 (8-bit photographs).
    seed
        Noise seed.
    """
    s = check_positive(pixel_size, "pixel size (m)", "render_photographs")
    h, w = (int(v) for v in shape)
    if h < 8 or w < 8:
        raise InputError(f"render_photographs: image shape {shape} too small")
    ss = int(supersample)
    if ss < 1:
        raise InputError(f"supersample must be >= 1, got {supersample}")
    c0 = (w - 1) / 2.0 if axis_column is None else float(axis_column)
    cx, cy, cz = centre
    cz = 0.5 * h * s if cz is None else float(cz)
    A = np.asarray(A, dtype=np.float64)
    rng = np.random.default_rng(seed)
    z = (h - (np.arange(h * ss) + 0.5) / ss) * s  # sub-row centres, m (rows top to bottom)
    left = (np.arange(w) - 0.5 - c0) * s  # pixel edges in u, m
    right = left + s
    out = np.empty((len(np.atleast_1d(angles)), h, w))
    for i, t in enumerate(np.atleast_1d(angles)):
        M, qc = ellipse_on_image(A, (cx, cy, cz), float(t))
        dz = z - qc[1]
        # M_uu du^2 + 2 M_uz du dz + M_zz dz^2 <= 1 -> du in [mid - half, mid + half]
        disc = M[0, 1] ** 2 * dz**2 - M[0, 0] * (M[1, 1] * dz**2 - 1.0)
        half = np.sqrt(np.maximum(disc, 0.0)) / M[0, 0]
        mid = qc[0] - M[0, 1] * dz / M[0, 0]
        u1 = np.where(disc > 0, mid - half, 0.0)[:, None]
        u2 = np.where(disc > 0, mid + half, 0.0)[:, None]
        cover = np.clip(np.minimum(u2, right[None]) - np.maximum(u1, left[None]), 0.0, s) / s
        cover = cover.reshape(h, ss, w).mean(axis=1)
        img = background + (grain - background) * cover + noise * rng.standard_normal((h, w))
        out[i] = np.clip(np.round(img), 0, 255) if quantise else img
    return out
