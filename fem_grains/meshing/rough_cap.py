"""Volume of interest under a rough contact (issue 16 item 2; thesis section 6.2.2, Fig. 6-4).

Instead of the whole grain, a spherical cap is meshed: the part of the sphere of radius ``R``
(centred at the origin, contact pole at ``(0, 0, R)``) above the plane ``z = R - depth``. Its
flat base stands for the rest of the grain (a clamped distant boundary, the static form of the
rigid "equator" plate of :mod:`fem_grains.solver.boundaries.rigid_core`); the error this adds is
measured by the ``rough_contact`` case against Hertz and between two depths.

Mesh sizes (gmsh background fields, Delaunay 3D): ``h_patch`` at the surface inside the square
window ``|x|, |y| <= window / 2`` about the pole (about the height map's spacing), graded
linearly (``grading`` = size increase per unit distance) to ``h_far`` beneath and away from it.

Roughness (:func:`apply_heights`): each node of the window is moved along the sphere's outward
normal by ``taper(x, y) * h(x, y) * max(0, 1 - d / decay)``: ``h`` bilinearly interpolated from
the map (grid centred on the pole, :func:`fem_grains.imaging.surface.grid_coordinates`),
``taper`` 1 inside and a cosine roll-down to 0 over the outer ``taper_fraction`` of the
window's half-width (so the map joins the smooth cap without a step), ``d`` the node's depth
below the sphere and ``decay`` a few patch elements (so the first element layer is not crushed).
"""

from __future__ import annotations

import math

import numpy as np

from fem_grains.errors import InputError, check_positive

__all__ = ["apply_heights", "boundary_faces", "check_window_fits", "mesh_cap", "window_taper"]


def mesh_cap(R: float, depth: float, window: float, h_patch: float, h_far: float, grading: float = 0.35,
             fine_depth: float | None = None, verbose: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedral mesh ``(x (n, 3) m, cells (m, 4))`` of the cap ``|X| <= R, z >= R - depth``.

    ``fine_depth`` (m): depth below the pole down to which the window keeps ``h_patch``
    (default 1.5 ``h_patch``: one layer), before the grading starts.

    Raises
    ------
    InputError
        ``depth`` not in (0, R]; the window's half-diagonal beyond the cap's rim radius; sizes
        not positive or ``h_patch > h_far``.
    """
    import gmsh

    from fem_grains.meshing.primitives import _set_mesh_options, _volume_arrays, gmsh_session

    R = check_positive(R, "radius R (m)", "mesh_cap")
    depth = check_positive(depth, "cap depth (m)", "mesh_cap")
    window = check_positive(window, "window side (m)", "mesh_cap")
    h_patch = check_positive(h_patch, "patch element size (m)", "mesh_cap")
    h_far = check_positive(h_far, "far element size (m)", "mesh_cap")
    if depth > R:
        raise InputError(f"mesh_cap: cap depth {depth:.4g} m must not exceed R = {R:.4g} m")
    check_window_fits(R, depth, window, "mesh_cap")
    if h_patch > h_far:
        raise InputError(f"mesh_cap: patch element size {h_patch:.3g} m exceeds the far size {h_far:.3g} m")
    with gmsh_session():
        gmsh.model.add("rough_cap")
        gmsh.option.setNumber("General.Verbosity", 2 if verbose else 0)
        occ = gmsh.model.occ
        ball = occ.addSphere(0.0, 0.0, 0.0, R)
        box = occ.addBox(-R, -R, R - depth, 2 * R, 2 * R, depth + 0.1 * R)
        occ.intersect([(3, ball)], [(3, box)])
        occ.synchronize()
        _set_mesh_options(gmsh, h_far, "delaunay", True)
        f = gmsh.model.mesh.field
        b = f.add("Box")
        half = 0.5 * window
        f.setNumber(b, "VIn", h_patch)
        f.setNumber(b, "VOut", h_far)
        f.setNumber(b, "XMin", -half)
        f.setNumber(b, "XMax", half)
        f.setNumber(b, "YMin", -half)
        f.setNumber(b, "YMax", half)
        f.setNumber(b, "ZMin", R - (1.5 * h_patch if fine_depth is None else fine_depth))
        f.setNumber(b, "ZMax", R + 0.1 * R)
        f.setNumber(b, "Thickness", (h_far - h_patch) / grading)
        f.setAsBackgroundMesh(b)
        gmsh.model.mesh.generate(3)
        x, cells = _volume_arrays(gmsh)
        gmsh.model.remove()
    return x, cells


def check_window_fits(R: float, depth: float, window: float, where: str) -> None:
    """InputError unless the square window's half-diagonal stays inside 0.9 of the cap's rim
    radius ``sqrt(R^2 - (R - depth)^2)``."""
    rim = math.sqrt(R**2 - (R - depth) ** 2)
    if window / math.sqrt(2.0) >= 0.9 * rim:
        raise InputError(f"{where}: the window ({window * 1e6:.1f} um square) is larger than the cap (rim radius "
                         f"{rim * 1e6:.1f} um at depth {depth * 1e6:.1f} um); use a smaller --window or a deeper "
                         "cap (--depth)")


def boundary_faces(cells: np.ndarray) -> np.ndarray:
    """Triangles (k, 3) on the boundary of a tetrahedral mesh (faces of exactly one cell)."""
    faces = np.concatenate([cells[:, [1, 2, 3]], cells[:, [0, 3, 2]], cells[:, [0, 1, 3]], cells[:, [0, 2, 1]]])
    key = np.sort(faces, axis=1)
    _, idx, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    return faces[idx[counts == 1]]


def window_taper(x, y, window: float, taper_fraction: float = 0.2) -> np.ndarray:
    """1 inside, a cosine roll-down to 0 over the outer ``taper_fraction`` of the half-width,
    0 outside the square window (a product of the x and y ramps)."""
    half = 0.5 * window
    w = taper_fraction * half

    def ramp(s):
        s = np.abs(np.asarray(s, dtype=float))
        t = np.clip((half - s) / w, 0.0, 1.0) if w > 0 else (s <= half).astype(float)
        return 0.5 - 0.5 * np.cos(np.pi * t)

    return ramp(x) * ramp(y)


def apply_heights(x: np.ndarray, R: float, heights: np.ndarray, spacing: float, window: float,
                  taper_fraction: float = 0.2, decay: float | None = None) -> np.ndarray:
    """Nodes ``x`` moved along the sphere's normal by the tapered map (see the module docstring).

    ``decay`` (m): depth over which the displacement fades (default 4 map spacings).
    """
    from scipy.interpolate import RegularGridInterpolator

    from fem_grains.imaging.surface import grid_coordinates

    gx, gy = grid_coordinates(heights.shape, spacing)
    half = 0.5 * window
    if half > min(gx[-1], gy[-1]) + 1e-12 * window:
        raise InputError(f"the window ({window * 1e6:.2f} um) is larger than the height map "
                         f"({(gx[-1] - gx[0]) * 1e6:.2f} x {(gy[-1] - gy[0]) * 1e6:.2f} um)")
    decay = 4.0 * spacing if decay is None else decay
    r = np.linalg.norm(x, axis=1)
    depth_below = np.maximum(R - r, 0.0)
    sel = (np.abs(x[:, 0]) <= half) & (np.abs(x[:, 1]) <= half) & (depth_below < decay) & (x[:, 2] > 0)
    interp = RegularGridInterpolator((gx, gy), heights, method="linear")
    amount = (interp(x[sel, :2]) * window_taper(x[sel, 0], x[sel, 1], window, taper_fraction)
              * (1.0 - depth_below[sel] / decay))
    out = x.copy()
    out[sel] += (x[sel] / r[sel, None]) * amount[:, None]
    return out
