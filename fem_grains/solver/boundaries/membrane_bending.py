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
* **The angle without atan2** (the kernel's cost: atan2 was more than half of it; measured in one
  run on the default scene, 294 us without it against 646 us with it for 4,950 hinges).
  With Y = (n1 x n2) . e and X = |e| n1 . n2 (so that theta = atan2(Y, X)) and the rest angle's
  sine and cosine kept per hinge, the angle's offset from rest is
  d = theta - theta0 = atan2(S, C), S = Y cos theta0 - X sin theta0, C = X cos theta0 + Y sin theta0
  (the sine and cosine of the difference; d in (-pi, pi], the wrap of the old difference). While
  |S| < C / 8 (|d| < 7.1 degrees; measured in the default scene: |d| <= 0.004 rad) d is the odd
  Taylor series of atan(S / C) to t^17, whose truncation t^18 / 19 <= 2^-54 / 19 is below half
  an ulp, in Estrin's form (short dependency chains); otherwise atan2(S, C) itself. The same
  angle as before to round-off (tested against an extended-precision evaluation of the atan2
  form), one division instead of two and the sqrt once. The gradient's three divisions
  (|e| / |n1|^2, |e| / |n2|^2, 1 / |e|^2) share one reciprocal. Compiled with the floating-point
  contractions and reassociation of fastmath but not its no-NaN / no-inf assumptions, so that a
  degenerate hinge still gives NaN (which the solver's energy check stops on) rather than an
  arbitrary value.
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


#: fastmath without its no-NaN / no-inf assumptions (module docstring: a NaN must stay a NaN)
_SAFE_FASTMATH = {"nsz", "arcp", "contract", "reassoc"}

#: the series' range: |S| < C / 8, i.e. |d| < atan(1/8) (module docstring)
_SERIES_RANGE = 0.125


@njit(cache=True, fastmath=_SAFE_FASTMATH, nogil=True)
def _angles(x, hinges, out):  # pragma: no cover - compiled
    for h in range(hinges.shape[0]):
        fr = _hinge_frame(x, hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3])
        le2, cdot, ndot = fr[15], fr[16], fr[17]
        out[h] = math.atan2(cdot / math.sqrt(le2), ndot)


@njit(cache=True, fastmath=_SAFE_FASTMATH, nogil=True, inline="always")
def _hinge_frame(x, i0, i1, i2, i3):  # pragma: no cover - compiled
    """Edge e = x1 - x0, a = x2 - x0, b = x3 - x0, the normals n1 = e x a (triangle v0 v1 v2) and
    n2 = b x e (triangle v1 v0 v3), |e|^2, (n1 x n2) . e and n1 . n2: the signed bending angle is
    atan2((n1 x n2) . e / |e|, n1 . n2)."""
    ex, ey, ez = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
    ax, ay, az = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
    bx, by, bz = x[i3, 0] - x[i0, 0], x[i3, 1] - x[i0, 1], x[i3, 2] - x[i0, 2]
    n1x, n1y, n1z = ey * az - ez * ay, ez * ax - ex * az, ex * ay - ey * ax
    n2x, n2y, n2z = by * ez - bz * ey, bz * ex - bx * ez, bx * ey - by * ex
    cx, cy, cz = n1y * n2z - n1z * n2y, n1z * n2x - n1x * n2z, n1x * n2y - n1y * n2x
    le2 = ex * ex + ey * ey + ez * ez
    return (ex, ey, ez, ax, ay, az, bx, by, bz, n1x, n1y, n1z, n2x, n2y, n2z, le2, cx * ex + cy * ey + cz * ez,
            n1x * n2x + n1y * n2y + n1z * n2z)


@njit(cache=True, fastmath=_SAFE_FASTMATH, nogil=True, inline="always")
def _angle_of(s, c):  # pragma: no cover - compiled
    """atan2(s, c) (rad), by the odd series of atan(s / c) to t^17 while |s| < c / 8 (module
    docstring), and a flag: True where atan2 itself was called. NaN in, NaN out."""
    if abs(s) < _SERIES_RANGE * c:
        t = s / c
        t2 = t * t
        t4 = t2 * t2
        t8 = t4 * t4
        # sum_k (-1)^k t^(2k+1) / (2k+1), k = 0..8, grouped by Estrin
        p = ((1.0 - 0.3333333333333333 * t2) + t4 * (0.2 - 0.14285714285714285 * t2)) \
            + t8 * ((0.1111111111111111 - 0.09090909090909091 * t2)
                    + t4 * (0.07692307692307693 - 0.06666666666666667 * t2) + 0.058823529411764705 * t8)
        return t * p, False
    return math.atan2(s, c), True


@njit(cache=True, fastmath=_SAFE_FASTMATH, nogil=True)
def _hinge_forces(x, hinges, hc, lo, hi, f):  # pragma: no cover - compiled
    """Hinge energy of the hinges lo..hi-1 (J) and its forces added to ``f`` (n, 3); ``hinges``
    (h, 4) uint32, ``hc`` (h, 3): k, sin theta0, cos theta0 (:attr:`HingeBending.hinge_consts`);
    ``lo``, ``hi`` uint64 (unsigned ids: no wrap-around test of each index). Returns (energy,
    the number of hinges whose angle took atan2 instead of the series)."""
    energy = 0.0
    n_atan2 = 0
    for h in range(lo, hi):
        i0, i1, i2, i3 = hinges[h, 0], hinges[h, 1], hinges[h, 2], hinges[h, 3]
        (ex, ey, ez, ax, ay, az, bx, by, bz, n1x, n1y, n1z, n2x, n2y, n2z, le2, cdot,
         ndot) = _hinge_frame(x, i0, i1, i2, i3)
        le = math.sqrt(le2)
        kh, s0, c0 = hc[h, 0], hc[h, 1], hc[h, 2]
        # theta = atan2(Y, X), Y = (n1 x n2) . e, X = |e| n1 . n2: d = theta - theta0 from the
        # sine and cosine of the difference (module docstring)
        xx = le * ndot
        d, slow = _angle_of(cdot * c0 - xx * s0, xx * c0 + cdot * s0)
        if slow:
            n_atan2 += 1
        energy += kh * d * d
        # d theta / d x2 = -|e| n1 / |n1|^2, d theta / d x3 = -|e| n2 / |n2|^2 (g2, g3 with
        # the force's factor c = -2 k d and the sign), s_k = (x_k - x0) . e / |e|^2
        w1 = n1x * n1x + n1y * n1y + n1z * n1z
        w2 = n2x * n2x + n2y * n2y + n2z * n2z
        w12 = w1 * w2
        r = 1.0 / (w12 * le2)
        cl = 2.0 * kh * d * le * le2 * r
        q1, q2 = cl * w2, cl * w1
        s2 = (ax * ex + ay * ey + az * ez) * w12 * r
        s3 = (bx * ex + by * ey + bz * ez) * w12 * r
        g2x, g2y, g2z = q1 * n1x, q1 * n1y, q1 * n1z
        g3x, g3y, g3z = q2 * n2x, q2 * n2y, q2 * n2z
        add_to_row(f, i2, g2x, g2y, g2z)
        add_to_row(f, i3, g3x, g3y, g3z)
        add_to_row(f, i0, -((1.0 - s2) * g2x + (1.0 - s3) * g3x), -((1.0 - s2) * g2y + (1.0 - s3) * g3y),
                   -((1.0 - s2) * g2z + (1.0 - s3) * g3z))
        add_to_row(f, i1, -(s2 * g2x + s3 * g3x), -(s2 * g2y + s3 * g3y), -(s2 * g2z + s3 * g3z))
    return energy, n_atan2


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
        (h,) rest angles (rad) and hinge stiffnesses k_e (J / rad^2); read-only arrays (replace
        them, e.g. ``hb.theta0 = np.zeros(hb.n_hinges)``: the kernel's packed constants
        :attr:`hinge_consts` follow a replaced array, not one written in place).
    n_atan2
        Hinges whose angle took atan2 rather than the series (module docstring) at the last
        :meth:`add_forces`.
    """

    def __init__(self, x_ref: npt.NDArray, tri: npt.NDArray, rigidity: float):
        self.rigidity = check_positive(rigidity, "bending rigidity D (N m)", "membrane bending")
        self.tri = np.ascontiguousarray(tri, dtype=np.int64)
        self.hinges, self.faces = hinges_of(self.tri)
        self.n_nodes = int(np.asarray(x_ref).shape[0])
        self._hc_of = None
        self.n_atan2 = 0
        self.set_reference(x_ref)

    @property
    def n_hinges(self) -> int:
        return len(self.hinges)

    @property
    def theta0(self) -> npt.NDArray[np.float64]:
        return self._theta0

    @theta0.setter
    def theta0(self, value: npt.ArrayLike) -> None:
        self._theta0 = self._frozen(value, "rest angles theta0")

    @property
    def k(self) -> npt.NDArray[np.float64]:
        return self._k

    @k.setter
    def k(self, value: npt.ArrayLike) -> None:
        self._k = self._frozen(value, "hinge stiffnesses k")

    def _frozen(self, value, what: str) -> npt.NDArray[np.float64]:
        a = np.array(value, dtype=np.float64, copy=True).reshape(-1)
        if a.shape != (self.n_hinges,):
            raise InputError(f"membrane bending: {what} of shape {a.shape}, the sheet has {self.n_hinges} hinges")
        a.setflags(write=False)
        return a

    @property
    def hinge_consts(self) -> npt.NDArray[np.float64]:
        """(h, 3) the kernel's per-hinge constants: k, sin theta0, cos theta0 (repacked when
        ``k``, ``theta0`` or ``hinges`` is replaced)."""
        of = self._hc_of
        if of is None or of[0] is not self._k or of[1] is not self._theta0 or of[2] is not self.hinges:
            if self.n_nodes >= 2 ** 32:
                raise InputError(f"membrane bending: {self.n_nodes} nodes do not fit the kernel's uint32 node ids")
            self._hc = np.ascontiguousarray(np.stack([self._k, np.sin(self._theta0), np.cos(self._theta0)], axis=1))
            self._h32 = np.ascontiguousarray(self.hinges, dtype=np.uint32)
            self._hc_of = (self._k, self._theta0, self.hinges)
        return self._hc

    def set_reference(self, x_ref: npt.NDArray) -> None:
        """Rest angles and stiffnesses k_e = D |e0|^2 / (2 (A0_1 + A0_2)) from the positions
        ``x_ref`` (n, 3), m (the membrane's :meth:`~fem_grains.solver.boundaries.membrane.Membrane.set_reference`)."""
        x = np.ascontiguousarray(x_ref, dtype=np.float64)
        if x.shape != (self.n_nodes, 3):
            raise InputError(f"membrane bending: a reference of shape {x.shape}, the sheet has {(self.n_nodes, 3)}")
        p = x[self.tri]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        e2 = np.sum((x[self.hinges[:, 1]] - x[self.hinges[:, 0]]) ** 2, axis=1)
        self.k = self.rigidity * e2 / (2.0 * area[self.faces].sum(axis=1))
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
        hc = self.hinge_consts
        energy, self.n_atan2 = _hinge_forces(x, self._h32, hc, np.uint64(lo), np.uint64(hi), f)
        return float(energy)

    def energy(self, x: npt.NDArray) -> float:
        """Bending energy (J) of all the hinges at the positions ``x`` (n, 3)."""
        d = dihedral_angles(x, self.hinges) - self.theta0
        d = (d + math.pi) % (2.0 * math.pi) - math.pi
        return float(np.sum(self.k * d * d))
