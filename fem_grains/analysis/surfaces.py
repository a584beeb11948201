"""The grains' surfaces coloured by a per-grain value, in 3-D (the view of Fig. 3-13).

:func:`plot_grain_surfaces` draws the exterior triangles of every grain (matplotlib's
``Poly3DCollection``, depth-sorted by matplotlib, shaded by a fixed light so that the grains'
shapes read), each coloured by its grain's value (the grain's volume-mean von Mises stress,
Pa, in the runs), with a colour bar in MPa. Lengths in m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = ["plot_grain_surfaces"]


def plot_grain_surfaces(
    triangles: npt.ArrayLike, triangle_grain: npt.ArrayLike, grain_ids: npt.ArrayLike, values: npt.ArrayLike,
    path: str | Path, title: str = "", label: str = "grain's mean von Mises stress (MPa)",
    length_unit: tuple[str, float] = ("mm", 1e3), view: tuple[float, float] = (20.0, -60.0),
) -> Path:
    """Grain surfaces coloured by a per-grain value (Pa, shown in MPa).

    Parameters
    ----------
    triangles : (t, 3, 3) array
        Corner coordinates of the surface triangles, m (e.g. the deformed configuration).
    triangle_grain : (t,) int array
        Grain of each triangle.
    grain_ids, values : (g,) arrays
        Every grain and its value, Pa.
    path
        The PNG written.
    view
        Elevation and azimuth of the camera, degrees.
    """
    from matplotlib.colors import LightSource
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    tri = np.asarray(triangles, dtype=np.float64)
    tg = np.asarray(triangle_grain)
    ids = np.asarray(grain_ids)
    v = np.asarray(values, dtype=np.float64)
    if tri.ndim != 3 or tri.shape[1:] != (3, 3) or len(tri) == 0:
        raise InputError(f"triangles must be a non-empty (t, 3, 3) array, got {tri.shape}")
    if tg.shape != (len(tri),) or ids.shape != v.shape or ids.ndim != 1:
        raise InputError("one grain per triangle and one value per grain are needed")
    order = np.argsort(ids)
    pos = np.searchsorted(ids[order], tg)
    if np.any(pos >= len(ids)) or np.any(ids[order][np.minimum(pos, len(ids) - 1)] != tg):
        raise InputError("triangles name grains that are not in grain_ids")
    tv = v[order][pos] / 1e6
    unit, scale = length_unit
    p = tri * scale
    vmax = max(float(np.max(v)) / 1e6, 1e-12)
    cmap = plt.get_cmap("jet")
    norm = plt.Normalize(0.0, vmax)
    rgb = cmap(norm(tv))
    # Lambert shading by a light from the viewer's upper left (normals need not be oriented)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    ls = LightSource(azdeg=view[1] + 135.0, altdeg=45.0)
    light = np.array([np.cos(np.radians(ls.altdeg)) * np.cos(np.radians(ls.azdeg)),
                      np.cos(np.radians(ls.altdeg)) * np.sin(np.radians(ls.azdeg)), np.sin(np.radians(ls.altdeg))])
    shade = 0.45 + 0.55 * np.abs(n @ light)
    rgb[:, :3] *= shade[:, None]
    fig = plt.figure(figsize=(8.2, 6.6))
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(p, facecolors=rgb, edgecolors="none", linewidths=0))
    lo, hi = p.reshape(-1, 3).min(axis=0), p.reshape(-1, 3).max(axis=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(np.maximum(hi - lo, 1e-12))
    ax.view_init(elev=view[0], azim=view[1])
    for lab, setter in zip("xyz", (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)):
        setter(f"{lab} ({unit})", fontsize=8)
    ax.tick_params(labelsize=7)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, ax=ax, shrink=0.65, pad=0.1)
    cb.set_label(label, fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.94)
    return save_figure(fig, path)
