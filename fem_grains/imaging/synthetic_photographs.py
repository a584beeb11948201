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

An irregular grain (:func:`irregular_grain`) is a union of overlapping ellipsoids (a body with
bumps, flat-ish faces and re-entrant corners, unlike any ellipsoid); its photographs
(:func:`render_union_photographs`) are the union of the parts' ellipses, each pixel's coverage
counted on ``supersample x supersample`` sub-pixels. Its volume (:func:`union_volume`) is
counted on a fine grid.
"""

from __future__ import annotations

import math

import numpy as np

from fem_grains.errors import InputError, check_positive

__all__ = ["rotation_z", "ellipse_on_image", "render_photographs", "tilted_rotation", "irregular_grain",
           "render_union_photographs", "union_volume"]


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


def _validate_camera(pixel_size: float, shape, supersample: int, where: str) -> tuple[float, int, int, int]:
    """``(pixel_size, H, W, supersample)`` checked: a positive pixel, at least 8 x 8 pixels."""
    s = check_positive(pixel_size, "pixel size (m)", where)
    h, w = (int(v) for v in shape)
    if h < 8 or w < 8:
        raise InputError(f"{where}: image shape {shape} too small")
    ss = int(supersample)
    if ss < 1:
        raise InputError(f"supersample must be >= 1, got {supersample}")
    return s, h, w, ss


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
    s, h, w, ss = _validate_camera(pixel_size, shape, supersample, "render_photographs")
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


def irregular_grain(diameter: float = 0.8e-3, n_bumps: int = 4, seed: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    """An irregular grain of about ``diameter`` (m, its longest dimension): a tilted
    ellipsoid of semi-axes ``(0.5, 0.37, 0.3) diameter`` and ``n_bumps`` smaller tilted ellipsoids
    (semi-axes 0.18-0.3 of the diameter) centred just inside its surface, placed at random
    (``seed``). Returns ``[(A, centre), ...]`` (A in m^-2, centre in m, the body's centre near
    the origin)."""
    from fem_grains.theory import ellipsoid_matrix

    d = check_positive(diameter, "diameter (m)", "irregular_grain")
    if not (isinstance(n_bumps, (int, np.integer)) and 0 <= n_bumps <= 20):
        raise InputError(f"irregular_grain: n_bumps must be an integer in [0, 20], got {n_bumps!r}")
    rng = np.random.default_rng(seed)
    main = np.array([0.5, 0.37, 0.3]) * d
    R0 = tilted_rotation(25.0, 40.0)
    parts = [(ellipsoid_matrix(main, R0), np.zeros(3))]
    for _ in range(int(n_bumps)):
        v = rng.standard_normal(3)
        v /= np.linalg.norm(v)
        # the point of the main ellipsoid's surface in direction v, pulled 35 % inward
        A0 = parts[0][0]
        p = 0.65 * v / math.sqrt(v @ A0 @ v)
        axes = d * rng.uniform(0.18, 0.3, size=3)
        q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        parts.append((ellipsoid_matrix(axes, q * np.sign(np.linalg.det(q))), p))
    return parts


def render_union_photographs(parts, angles, pixel_size: float, shape: tuple[int, int], axis_column: float | None = None,
                             background: float = 40.0, grain: float = 200.0, noise: float = 4.0, supersample: int = 4,
                             quantise: bool = True, seed: int | None = 0) -> np.ndarray:
    """Grey photographs ``(N, H, W)`` of the union of ellipsoids ``parts`` (``[(A, centre)]``,
    :func:`irregular_grain`; the grain frame's origin at the rotation axis, mid-height), turned by
    ``angles`` (radians). Other parameters as :func:`render_photographs`."""
    s, h, w, ss = _validate_camera(pixel_size, shape, supersample, "render_union_photographs")
    if not parts:
        raise InputError("render_union_photographs: no ellipsoids")
    c0 = (w - 1) / 2.0 if axis_column is None else float(axis_column)
    rng = np.random.default_rng(seed)
    z = (h - (np.arange(h * ss) + 0.5) / ss) * s - 0.5 * h * s  # sub-pixel centres, m, from mid-height
    u = ((np.arange(w * ss) + 0.5) / ss - 0.5 - c0) * s
    out = np.empty((len(np.atleast_1d(angles)), h, w))
    for i, t in enumerate(np.atleast_1d(angles)):
        inside = np.zeros((h * ss, w * ss), dtype=bool)
        for A, centre in parts:
            M, qc = ellipse_on_image(np.asarray(A, dtype=np.float64), centre, float(t))
            du = u[None, :] - qc[0]
            dz = z[:, None] - qc[1]
            inside |= M[0, 0] * du**2 + 2.0 * M[0, 1] * du * dz + M[1, 1] * dz**2 <= 1.0
        cover = inside.reshape(h, ss, w, ss).mean(axis=(1, 3))
        img = background + (grain - background) * cover + noise * rng.standard_normal((h, w))
        out[i] = np.clip(np.round(img), 0, 255) if quantise else img
    return out


def union_volume(parts, spacing: float) -> float:
    """Volume (m^3) of the union of ellipsoids ``parts``, counted on a grid of ``spacing`` (m)."""
    h = check_positive(spacing, "spacing (m)", "union_volume")
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for A, c in parts:
        ext = np.sqrt(np.diag(np.linalg.inv(A)))
        lo, hi = np.minimum(lo, c - ext), np.maximum(hi, c + ext)
    axes = [np.arange(a + 0.5 * h, b, h) for a, b in zip(lo, hi)]
    X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
    count = 0
    for zc in axes[2]:
        p = np.stack([X, Y, np.full_like(X, zc)], axis=-1)
        inside = np.zeros(X.shape, dtype=bool)
        for A, c in parts:
            q = p - c
            inside |= np.einsum("...i,ij,...j->...", q, A, q) <= 1.0
        count += int(np.count_nonzero(inside))
    return count * h**3
