"""The triangulated cylindrical surface of a triaxial membrane (thesis ch. 7.2: a membrane of
triangular elements, smaller than the grain elements, around the specimen).

:func:`cylinder_surface` builds it from the radius, the height and its own element size:
``n_theta = ceil(2 pi R / h)`` nodes on each ring, rings ``sqrt(3)/2 h`` apart (rounded so that
they fill the height exactly), every other ring turned by half a spacing, so that the triangles
are nearly equilateral (edges h around, about h along the axis). The triangles are oriented
outward (normal ``(b - a) x (c - a)`` away from the axis); the first and the last ring are the
ends that the platens' rims hold. The axis is z (the axial direction of the triaxial test).
SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError, check_positive

__all__ = ["CylinderSurface", "cylinder_surface"]


@dataclass(frozen=True)
class CylinderSurface:
    """A triangulated cylinder (no end caps).

    Attributes
    ----------
    x
        (n, 3) node coordinates, m; node ``k * n_theta + j`` is node j of ring k.
    triangles
        (m, 3) node ids, oriented outward.
    n_theta, n_rings
        Nodes per ring and number of rings (n = n_theta n_rings).
    radius, height, z0, center
        The cylinder: axis parallel to z through ``center`` (x, y), from z0 to z0 + height.
    """

    x: npt.NDArray[np.float64]
    triangles: npt.NDArray[np.int64]
    n_theta: int
    n_rings: int
    radius: float
    height: float
    z0: float
    center: tuple[float, float]

    @property
    def bottom(self) -> npt.NDArray[np.int64]:
        """Node ids of the lowest ring."""
        return np.arange(self.n_theta, dtype=np.int64)

    @property
    def top(self) -> npt.NDArray[np.int64]:
        """Node ids of the highest ring."""
        return np.arange((self.n_rings - 1) * self.n_theta, self.n_rings * self.n_theta, dtype=np.int64)

    @property
    def element_size(self) -> float:
        """Edge length around the rings, m."""
        return 2.0 * math.pi * self.radius / self.n_theta


def cylinder_surface(radius: float, height: float, element_size: float, z0: float = 0.0,
                     center: tuple[float, float] = (0.0, 0.0)) -> CylinderSurface:
    """The membrane surface of a cylindrical specimen (module docstring).

    Parameters
    ----------
    radius, height
        Of the cylinder, m (> 0).
    element_size
        Target edge length h, m (> 0, at most the radius: at least 7 nodes per ring).
    z0
        Height of the lower end, m.
    center
        Axis position (x, y), m.
    """
    R = check_positive(radius, "membrane radius (m)", "membrane")
    H = check_positive(height, "membrane height (m)", "membrane")
    h = check_positive(element_size, "membrane element size (m)", "membrane")
    if h > R:
        raise InputError(f"membrane: element size {h:.3g} m is larger than the radius {R:.3g} m "
                         "(fewer than 7 nodes per ring)")
    n_theta = max(8, int(math.ceil(2.0 * math.pi * R / h)))
    n_gaps = max(1, int(round(H / (0.5 * math.sqrt(3.0) * 2.0 * math.pi * R / n_theta))))
    n_rings = n_gaps + 1
    k = np.arange(n_rings)[:, None]
    j = np.arange(n_theta)[None, :]
    theta = 2.0 * math.pi * (j + 0.5 * (k % 2)) / n_theta
    z = np.broadcast_to(z0 + H * k / n_gaps, theta.shape)
    x = np.stack([center[0] + R * np.cos(theta), center[1] + R * np.sin(theta), z], axis=-1).reshape(-1, 3)
    tris = []
    jj = np.arange(n_theta)
    jn = (jj + 1) % n_theta
    for ring in range(n_gaps):
        lo, hi = ring * n_theta, (ring + 1) * n_theta
        if ring % 2 == 0:  # the upper ring is turned by +half a spacing
            tris.append(np.stack([lo + jj, lo + jn, hi + jj], axis=1))
            tris.append(np.stack([hi + jj, lo + jn, hi + jn], axis=1))
        else:  # the lower ring is turned by +half a spacing
            tris.append(np.stack([lo + jj, hi + jn, hi + jj], axis=1))
            tris.append(np.stack([lo + jj, lo + jn, hi + jn], axis=1))
    tri = np.concatenate(tris).astype(np.int64)
    # outward orientation: the normal points away from the axis
    p = x[tri]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    radial = p.mean(axis=1)
    radial[:, 0] -= center[0]
    radial[:, 1] -= center[1]
    radial[:, 2] = 0.0
    flip = np.einsum("ij,ij->i", n, radial) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return CylinderSurface(x=x, triangles=tri, n_theta=n_theta, n_rings=n_rings, radius=R, height=H,
                           z0=float(z0), center=(float(center[0]), float(center[1])))
