"""Bending stiffness of the triaxial membrane (thesis ch. 7.2: "triangular thin-shell elements"):
a rotation-free hinge energy on the membrane's triangles, so that the membrane is a thin shell.

Method
------
* **Discrete Shells** (Grinspun, Hirani, Desbrun & Schroeder 2003, "Discrete shells", SCA'03;
  forces as Bridson, Marino & Fedkiw 2003, "Simulation of clothing with folds and wrinkles";
  gradients as Tamstorf & Grinspun 2013, "Discrete bending forces and their Jacobians"). Every
  interior edge e (a *hinge*: edge v0 v1 shared by the triangles (v0, v1, v2) and (v1, v0, v3))
  carries

      W_e = k_e (theta_e - theta0_e)^2,      k_e = D |e0|^2 / (2 (A0_1 + A0_2)),

  theta_e the signed angle between the two triangles' normals (the bending angle, 0 for a flat
  pair), theta0_e its value in the reference (the curved cylinder the membrane is made as: the
  reference is bending-free), |e0| the reference edge length and A0_1 + A0_2 the reference areas
  of the two triangles; D = E t^3 / (12 (1 - nu^2)) the plate's bending rigidity (N m). Forces
  f_i = -2 k_e (theta_e - theta0_e) d theta_e / d x_i with the exact gradient

      d theta / d x2 = -|e| n1 / |n1|^2,   d theta / d x3 = -|e| n2 / |n2|^2,
      d theta / d x0 = -(1 - s2) d theta / d x2 - (1 - s3) d theta / d x3,
      d theta / d x1 = -s2 d theta / d x2 - s3 d theta / d x3,

  n1, n2 the triangles' (area-weighted) outward normals and s_k = (x_k - x0) . e / |e|^2 where
  the opposite vertex projects on the edge. The force is minus the gradient of the energy
  (conservative: the energy enters the membrane's strain energy and the ledger closes), it is
  zero for rigid motions (theta depends on the shape only) and on the reference.
* **Constant.** Grinspun et al.'s form k_B 3 |e|^2 / A_e (A_e the two triangles' area) leaves
  k_B open. It is fixed here on the cylinder, the shape this membrane has: on a near-equilateral
  mesh with one edge family along the hoop (:func:`~fem_grains.meshing.membrane.cylinder_surface`'s)
  wrapped on radius R, a ring edge kinks by -h / (2 sqrt(3) R) (a valley: the chord lies
  inside the cylinder, both its triangles rise outward from it) and a diagonal one by
  h / (sqrt(3) R) (to O((h/R)^3)), so sum_e theta_e^2 = (sqrt(3)/2) A / R^2 (the triangular
  lattice's result of Seung & Nelson 1988, Phys. Rev. A 38, 1005) and sum_e theta_e^2
  |e|^2 / A_e = A / R^2: the choice k_e above (k_B = D / 6) gives W = D A / (2 R^2), the thin
  plate's energy of a cylindrical bend (D / 2) (1 / R)^2 A, to O((h / R)^2) (tested). The hinge
  energy is that of a lattice, not of an isotropic plate: on the same mesh its response to a
  doubly curved bend (the Gaussian-curvature term, D (1 - nu) in a plate) is the lattice's,
  not the material's nu; bends across the axis of the sample (barrelling, folds between grains)
  are the ones that matter here.
* **Why hinges, not the BST triangle** (Onate & Zarate 2000, "Rotation-free triangular plate and
  shell elements", IJNME 47): both are rotation-free and need only the nodal positions that the
  membrane already has. The hinge energy is one number per interior edge, its exact gradient is
  closed form and a conservative force by construction, it has no patch-boundary special
  cases (a rim edge has no hinge: the rims are simply supported, their displacement tied, their
  rotation free), and it splits over MPI ranks by edge like the triangles by element. BST's
  constant-curvature triangle is consistent on irregular meshes, which the membrane's regular
  mesh does not need.
* **Ranks.** Every rank holds the whole (replicated) membrane; each evaluates the hinges of its
  block (:meth:`HingeBending.block`, in proportion to its block of triangles) and the forces
  and energy ride on the membrane's existing allreduce
  (:class:`~fem_grains.solver.boundaries.membrane.MembraneInteraction`).
* **Critical step.** The hinge stiffness, about D / h^2 per node against the membrane's E t,
  is (t / h)^2 / 12 of it: the membrane's power iteration
  (:meth:`~fem_grains.solver.boundaries.membrane.Membrane.stable_time_step`) includes it.

SI units throughout (m, N, J; D in N m).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from fem_grains.errors import InputError, check_positive
from fem_grains.solver.kernels import add_to_row

__all__ = ["HingeBending", "bending_rigidity", "dihedral_angles", "hinges_of"]


def bending_rigidity(E: float, thickness: float, nu: float) -> float:
    """Plate bending rigidity D = E t^3 / (12 (1 - nu^2)) (N m) of a sheet of Young's modulus E
    (Pa), thickness t (m) and Poisson's ratio nu (-1 < nu < 0.5)."""
    E = check_positive(E, "Young's modulus E (Pa)", "membrane bending")
    t = check_positive(thickness, "thickness (m)", "membrane bending")
    if not (-1.0 < float(nu) < 0.5):
        raise InputError(f"membrane bending: Poisson's ratio nu must be in (-1, 0.5), got {nu}")
    return E * t ** 3 / (12.0 * (1.0 - float(nu) ** 2))


def hinges_of(tri: npt.NDArray) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The interior edges of a consistently oriented triangle mesh.

    Returns ``hinges`` (h, 4): v0, v1 (the edge, as it runs in the first triangle), v2 (opposite
    in the first triangle (v0, v1, v2)), v3 (opposite in the second (v1, v0, v3)), sorted by the
    edge's node ids (deterministic), and ``faces`` (h, 2): the two triangles. InputError for an
    edge with more than two triangles or two triangles of opposite orientation."""
    tri = np.ascontiguousarray(tri, dtype=np.int64)
    m = len(tri)
    # directed half-edges (a -> b) of every triangle, with the opposite vertex
    a = tri[:, [0, 1, 2]].ravel()
    b = tri[:, [1, 2, 0]].ravel()
    c = tri[:, [2, 0, 1]].ravel()
    face = np.repeat(np.arange(m, dtype=np.int64), 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n_max = int(tri.max()) + 1 if m else 1
    key = lo * n_max + hi
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    uniq, start, count = np.unique(key_s, return_index=True, return_counts=True)
    if np.any(count > 2):
        raise InputError(f"membrane bending: {int(np.count_nonzero(count > 2))} edge(s) shared by more than two "
                         "triangles (not a surface)")
    pair = start[count == 2]
    h1, h2 = order[pair], order[pair + 1]
    # the half-edge whose direction is lo -> hi goes first (a deterministic choice)
    swap = a[h1] > b[h1]
    h1, h2 = np.where(swap, h2, h1), np.where(swap, h1, h2)
    if np.any(a[h1] != b[h2]) or np.any(b[h1] != a[h2]):
        raise InputError("membrane bending: neighbouring triangles of opposite orientation")
    hinges = np.stack([a[h1], b[h1], c[h1], c[h2]], axis=1).astype(np.int64)
    faces = np.stack([face[h1], face[h2]], axis=1)
    return np.ascontiguousarray(hinges), np.ascontiguousarray(faces)


@njit(cache=True, fastmath=True, nogil=True)
def _angles(x, hinges, out):  # pragma: no cover - compiled
    for h in range(hinges.shape[0]):
        out[h] = _hinge_frame(x, hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3])[16]


@njit(cache=True, fastmath=True, nogil=True, inline="always")
def _hinge_frame(x, i0, i1, i2, i3):  # pragma: no cover - compiled
    """Edge e = x1 - x0, a = x2 - x0, b = x3 - x0, the normals n1 = e x a (triangle v0 v1 v2) and
    n2 = b x e (triangle v1 v0 v3), |e|^2 and the signed bending angle."""
    ex, ey, ez = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
    ax, ay, az = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
    bx, by, bz = x[i3, 0] - x[i0, 0], x[i3, 1] - x[i0, 1], x[i3, 2] - x[i0, 2]
    n1x, n1y, n1z = ey * az - ez * ay, ez * ax - ex * az, ex * ay - ey * ax
    n2x, n2y, n2z = by * ez - bz * ey, bz * ex - bx * ez, bx * ey - by * ex
    cx, cy, cz = n1y * n2z - n1z * n2y, n1z * n2x - n1x * n2z, n1x * n2y - n1y * n2x
    le2 = ex * ex + ey * ey + ez * ez
    theta = math.atan2((cx * ex + cy * ey + cz * ez) / math.sqrt(le2), n1x * n2x + n1y * n2y + n1z * n2z)
    return ex, ey, ez, ax, ay, az, bx, by, bz, n1x, n1y, n1z, n2x, n2y, n2z, le2, theta


@njit(cache=True, fastmath=True, nogil=True)
def _hinge_forces(x, hinges, k, theta0, lo, hi, f):  # pragma: no cover - compiled
    """Hinge energy of the hinges lo..hi-1 (returned, J) and its forces added to ``f`` (n, 3)."""
    energy = 0.0
    for h in range(lo, hi):
        (ex, ey, ez, ax, ay, az, bx, by, bz, n1x, n1y, n1z, n2x, n2y, n2z, le2,
         theta) = _hinge_frame(x, hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3])
        le = math.sqrt(le2)
        d = theta - theta0[h]
        if d > math.pi:
            d -= 2.0 * math.pi
        elif d < -math.pi:
            d += 2.0 * math.pi
        energy += k[h] * d * d
        # d theta / d x2 = -|e| n1 / |n1|^2, d theta / d x3 = -|e| n2 / |n2|^2 (g2, g3 without
        # the sign, which c carries)
        q1 = le / (n1x * n1x + n1y * n1y + n1z * n1z)
        q2 = le / (n2x * n2x + n2y * n2y + n2z * n2z)
        g2x, g2y, g2z = q1 * n1x, q1 * n1y, q1 * n1z
        g3x, g3y, g3z = q2 * n2x, q2 * n2y, q2 * n2z
        s2 = (ax * ex + ay * ey + az * ez) / le2
        s3 = (bx * ex + by * ey + bz * ez) / le2
        c = 2.0 * k[h] * d  # f = -2 k d grad(theta)
        i0, i1, i2, i3 = hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3]
        add_to_row(f, i2, c * g2x, c * g2y, c * g2z)
        add_to_row(f, i3, c * g3x, c * g3y, c * g3z)
        add_to_row(f, i0, -(c * ((1.0 - s2) * g2x + (1.0 - s3) * g3x)), -(c * ((1.0 - s2) * g2y + (1.0 - s3) * g3y)),
                   -(c * ((1.0 - s2) * g2z + (1.0 - s3) * g3z)))
        add_to_row(f, i1, -(c * (s2 * g2x + s3 * g3x)), -(c * (s2 * g2y + s3 * g3y)), -(c * (s2 * g2z + s3 * g3z)))
    return energy


def dihedral_angles(x: npt.NDArray, hinges: npt.NDArray) -> npt.NDArray[np.float64]:
    """Signed bending angle (rad, in (-pi, pi]; 0 for a flat pair, > 0 for a convex one with
    outward normals) of every hinge (:func:`hinges_of`) at the positions ``x`` (n, 3), m."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    hinges = np.ascontiguousarray(hinges, dtype=np.int64)
    out = np.empty(len(hinges))
    _angles(x, hinges, out)
    return out


class HingeBending:
    """The hinge bending energy of a triangulated sheet (module docstring).

    Parameters
    ----------
    x_ref
        (n, 3) reference positions, m: the rest angles and the hinge stiffnesses are taken here
        (a curved reference is bending-free).
    tri
        (m, 3) consistently oriented triangles.
    rigidity
        Bending rigidity D, N m (> 0; :func:`bending_rigidity`).

    Attributes
    ----------
    hinges, faces
        (h, 4) hinge nodes v0 v1 v2 v3 and (h, 2) their two triangles (:func:`hinges_of`).
    theta0, k
        (h,) rest angles (rad) and hinge stiffnesses k_e (J / rad^2).
    """

    def __init__(self, x_ref: npt.NDArray, tri: npt.NDArray, rigidity: float):
        self.rigidity = check_positive(rigidity, "bending rigidity D (N m)", "membrane bending")
        self.tri = np.ascontiguousarray(tri, dtype=np.int64)
        self.hinges, self.faces = hinges_of(self.tri)
        self.n_nodes = int(np.asarray(x_ref).shape[0])
        self.set_reference(x_ref)

    @property
    def n_hinges(self) -> int:
        return len(self.hinges)

    def set_reference(self, x_ref: npt.NDArray) -> None:
        """Rest angles and stiffnesses k_e = D |e0|^2 / (2 (A0_1 + A0_2)) from the positions
        ``x_ref`` (n, 3), m (the membrane's :meth:`~fem_grains.solver.boundaries.membrane.Membrane.set_reference`)."""
        x = np.ascontiguousarray(x_ref, dtype=np.float64)
        if x.shape != (self.n_nodes, 3):
            raise InputError(f"membrane bending: a reference of shape {x.shape}, the sheet has {(self.n_nodes, 3)}")
        p = x[self.tri]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        e2 = np.sum((x[self.hinges[:, 1]] - x[self.hinges[:, 0]]) ** 2, axis=1)
        self.k = np.ascontiguousarray(self.rigidity * e2 / (2.0 * area[self.faces].sum(axis=1)))
        self.theta0 = dihedral_angles(x, self.hinges)

    def block(self, triangles: slice | None, n_triangles: int) -> tuple[int, int]:
        """The hinges lo..hi of the rank whose block of triangles is ``triangles`` (a contiguous
        range of ``n_triangles``; None: all): in proportion, so that the ranks' blocks of
        triangles (r m // P ...) give blocks of hinges that tile them exactly."""
        nh = self.n_hinges
        if triangles is None:
            return 0, nh
        start = triangles.start or 0
        stop = n_triangles if triangles.stop is None else triangles.stop
        return start * nh // max(n_triangles, 1), stop * nh // max(n_triangles, 1)

    def add_forces(self, x: npt.NDArray, f: npt.NDArray, hinges: tuple[int, int] | None = None) -> float:
        """Add the bending forces (N) at the positions ``x`` (n, 3) to ``f`` (n, 3) for the hinges
        ``lo..hi`` (default all); returns their energy, J."""
        lo, hi = (0, self.n_hinges) if hinges is None else hinges
        return float(_hinge_forces(x, self.hinges, self.k, self.theta0, int(lo), int(hi), f))

    def energy(self, x: npt.NDArray) -> float:
        """Bending energy (J) of all the hinges at the positions ``x`` (n, 3)."""
        d = dihedral_angles(x, self.hinges) - self.theta0
        d = (d + math.pi) % (2.0 * math.pi) - math.pi
        return float(np.sum(self.k * d * d))
