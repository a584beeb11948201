"""Meshes of ideal grains with gmsh: spheres sized by the meshing ratio MR = s / 2R (Eq. 4-1).

Options that keep a scene no larger than it needs to be:

* ``part="octant"`` (or ``"half"``) meshes only the part of the sphere that symmetry requires;
* ``refine`` adds a size field around contact points (contact needs elements of about a/10,
  a = contact radius, only there);
* ``core_mr`` gives the hybrid mesh of ch. 4.3.1: fine surface shell, coarse core.

:func:`mesh_block` meshes a box with the same local refinement (a deformable flat under a
sphere, e.g. the ``mindlin`` validation case).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError


@contextlib.contextmanager
def gmsh_session():
    """gmsh, initialised for the ``with`` block and finalised after it unless the caller had
    initialised it already (so that meshing functions nest inside a caller's own session)."""
    import gmsh

    initialized = gmsh.isInitialized()
    if not initialized:
        gmsh.initialize(interruptible=False)
    try:
        yield gmsh
    finally:
        if not initialized:
            gmsh.finalize()


@dataclass(frozen=True)
class Refinement:
    """Local refinement around points on the surface.

    Attributes
    ----------
    points
        (k, 3) points (m) around which elements are refined (e.g. expected contact points).
    size
        Element size at the points, m (about a/10 for a contact of radius a).
    radius
        Distance from the points (m) within which ``size`` holds.
    grading
        Beyond ``radius`` the size grows linearly with the distance, by ``grading`` metres per
        metre, up to the global size (the Hertz stresses decay like 1/r^2 away from the contact,
        so the element size may grow in proportion to the distance).
    """

    points: tuple[tuple[float, float, float], ...]
    size: float
    radius: float
    grading: float = 0.25

    def __post_init__(self) -> None:
        if not self.points:
            raise InputError("refinement needs at least one point")
        if not (self.size > 0 and self.radius > 0 and self.grading > 0):
            raise InputError(
                f"refinement size, radius and grading must be > 0, got {self.size}, {self.radius}, {self.grading}"
            )


@dataclass(frozen=True)
class SphereSpec:
    """A sphere to mesh.

    Attributes
    ----------
    R
        Radius, m.
    mr
        Meshing ratio MR = s / 2R of Eq. 4-1 (s = seeding distance = element size), 0 < MR < 1.
    center
        Centre, m.
    part
        ``"full"``, ``"half"`` (z >= z_c) or ``"octant"`` (x, y, z >= centre).
    refine
        Optional local refinement.
    core_mr
        Hybrid mesh (ch. 4.3.1): the element size grows from ``mr`` at the surface to ``core_mr``
        at the centre.
    """

    R: float
    mr: float
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    part: str = "full"
    refine: Refinement | None = None
    core_mr: float | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.R) and self.R > 0):
            raise InputError(f"sphere radius R must be > 0, got {self.R}")
        if not (0 < self.mr < 1):
            raise InputError(f"meshing ratio MR = s/2R (Eq. 4-1) must be in (0, 1), got {self.mr}")
        if self.core_mr is not None and not (self.mr <= self.core_mr < 1):
            raise InputError(f"hybrid core MR must be in [MR, 1), got {self.core_mr} with MR {self.mr}")
        if self.part not in ("full", "half", "octant"):
            raise InputError(f"sphere part must be 'full', 'half' or 'octant', got {self.part!r}")

    @property
    def size(self) -> float:
        """Seeding distance s = 2 R MR (Eq. 4-1), m."""
        return 2.0 * self.R * self.mr  # Eq. 4-1


def _add_sphere_geometry(occ, spec: SphereSpec) -> int:
    cx, cy, cz = spec.center
    if spec.part == "full":
        return occ.addSphere(cx, cy, cz, spec.R)
    if spec.part == "half":
        return occ.addSphere(cx, cy, cz, spec.R, angle1=0.0, angle2=math.pi / 2)
    return occ.addSphere(cx, cy, cz, spec.R, angle1=0.0, angle2=math.pi / 2, angle3=math.pi / 2)


def _size_fields(model, spec: SphereSpec, sphere_surfaces: list[int]) -> None:
    """Background size field: MR size, optional fine contact patches and hybrid core."""
    fields = []
    h = spec.size
    if spec.core_mr is not None:
        # Hybrid (ch. 4.3.1): size mr*2R at the spherical surface growing to core_mr*2R inside.
        d = model.mesh.field.add("Distance")
        model.mesh.field.setNumbers(d, "SurfacesList", sphere_surfaces)
        model.mesh.field.setNumber(d, "Sampling", 60)
        t = model.mesh.field.add("Threshold")
        model.mesh.field.setNumber(t, "InField", d)
        model.mesh.field.setNumber(t, "SizeMin", h)
        model.mesh.field.setNumber(t, "SizeMax", 2.0 * spec.R * spec.core_mr)
        model.mesh.field.setNumber(t, "DistMin", h)
        model.mesh.field.setNumber(t, "DistMax", 0.6 * spec.R)
        fields.append(t)
    else:
        c = model.mesh.field.add("MathEval")
        model.mesh.field.setString(c, "F", repr(h))
        fields.append(c)
    if spec.refine is not None:
        h_far = h if spec.core_mr is None else 2.0 * spec.R * spec.core_mr
        fields.append(_refinement_field(model, spec.refine, min(spec.refine.size, h), h_far))
    m = model.mesh.field.add("Min")
    model.mesh.field.setNumbers(m, "FieldsList", fields)
    model.mesh.field.setAsBackgroundMesh(m)


def _refinement_field(model, r: Refinement, h_near: float, h_far: float) -> int:
    """gmsh Threshold field: size ``h_near`` within ``r.radius`` of ``r.points``, growing
    linearly by ``r.grading`` per metre up to ``h_far``; returns the field tag."""
    pts = [model.occ.addPoint(*p) for p in r.points]
    model.occ.synchronize()
    d = model.mesh.field.add("Distance")
    model.mesh.field.setNumbers(d, "PointsList", pts)
    t = model.mesh.field.add("Threshold")
    model.mesh.field.setNumber(t, "InField", d)
    model.mesh.field.setNumber(t, "SizeMin", h_near)
    model.mesh.field.setNumber(t, "SizeMax", h_far)
    model.mesh.field.setNumber(t, "DistMin", r.radius)
    # linear growth (Threshold interpolates linearly between DistMin and DistMax)
    model.mesh.field.setNumber(t, "DistMax", r.radius + (h_far - h_near) / r.grading)
    return t


def _set_mesh_options(gmsh, size_max: float, algorithm: str, optimize: bool) -> None:
    """Sizes from the background field only, Delaunay 2D, HXT or Delaunay 3D, optional optimiser."""
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.Algorithm", 6)
    gmsh.option.setNumber("Mesh.Algorithm3D", 10 if algorithm == "hxt" else 1)
    gmsh.option.setNumber("Mesh.Optimize", 1 if optimize else 0)
    gmsh.option.setNumber("Mesh.MeshSizeMax", size_max)


def mesh_spheres(
    specs: list[SphereSpec],
    body_ids: list[int] | None = None,
    *,
    algorithm: str = "hxt",
    optimize: bool = True,
    verbose: bool = False,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """Mesh spheres with gmsh (serially) and return plain arrays.

    Parameters
    ----------
    specs
        The spheres.
    body_ids
        Body id of each sphere (default 1..n).
    algorithm
        gmsh 3D algorithm: ``"hxt"`` (about 3.5x faster here) or ``"delaunay"``.
    optimize
        Run gmsh's tetrahedral optimiser (removes most slivers).

    Returns
    -------
    x : (n, 3) node coordinates, m
    cells : (m, 4) positively oriented tetrahedra
    cell_body : (m,) body id of each cell
    """
    import gmsh

    if body_ids is None:
        body_ids = list(range(1, len(specs) + 1))
    if len(body_ids) != len(specs) or len(set(body_ids)) != len(body_ids):
        raise InputError("need one distinct body id per sphere")
    xs, cs, bs = [], [], []
    offset = 0
    with gmsh_session():
        for spec, bid in zip(specs, body_ids):
            gmsh.model.add(f"sphere{bid}")
            gmsh.option.setNumber("General.Verbosity", 2 if verbose else 0)
            vol = _add_sphere_geometry(gmsh.model.occ, spec)
            gmsh.model.occ.synchronize()
            boundary = gmsh.model.getBoundary([(3, vol)], oriented=False)
            curved = [t for (d, t) in boundary if gmsh.model.getType(d, t) == "Sphere"]
            _set_mesh_options(gmsh, spec.size if spec.core_mr is None else 2 * spec.R * spec.core_mr,
                              algorithm, optimize)
            _size_fields(gmsh.model, spec, curved)
            gmsh.model.mesh.generate(3)
            if optimize:
                gmsh.model.mesh.optimize("Netgen")
            x, cells = _volume_arrays(gmsh)
            gmsh.model.remove()
            xs.append(x)
            cs.append(cells + offset)
            bs.append(np.full(len(cells), bid, dtype=np.int32))
            offset += len(x)
    return np.concatenate(xs), np.concatenate(cs), np.concatenate(bs)


def mesh_block(
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    size: float,
    refine: Refinement | None = None,
    *,
    algorithm: str = "hxt",
    optimize: bool = True,
    verbose: bool = False,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Mesh the box ``lower <= x <= upper`` with gmsh (serially), graded around refinement points.

    Parameters
    ----------
    lower, upper
        Opposite corners (3,), m.
    size
        Element size away from the refinement, m.
    refine
        Optional local refinement (the same size field as :class:`SphereSpec`'s): size
        ``refine.size`` within ``refine.radius`` of its points, growing linearly to ``size``.
    algorithm, optimize, verbose
        As for :func:`mesh_spheres`.

    Returns
    -------
    x : (n, 3) node coordinates, m
    cells : (m, 4) positively oriented tetrahedra
    """
    import gmsh

    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    if lo.shape != (3,) or hi.shape != (3,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InputError(f"block corners must be finite 3-vectors, got {lower} and {upper}")
    if not np.all(hi > lo):
        raise InputError(f"block needs upper > lower in every coordinate, got {lower} and {upper}")
    if not (math.isfinite(size) and size > 0):
        raise InputError(f"block element size must be > 0, got {size}")
    with gmsh_session():
        gmsh.model.add("block")
        gmsh.option.setNumber("General.Verbosity", 2 if verbose else 0)
        gmsh.model.occ.addBox(*lo, *(hi - lo))
        gmsh.model.occ.synchronize()
        _set_mesh_options(gmsh, size, algorithm, optimize)
        fields = [gmsh.model.mesh.field.add("MathEval")]
        gmsh.model.mesh.field.setString(fields[0], "F", repr(size))
        if refine is not None:
            fields.append(_refinement_field(gmsh.model, refine, min(refine.size, size), size))
        m = gmsh.model.mesh.field.add("Min")
        gmsh.model.mesh.field.setNumbers(m, "FieldsList", fields)
        gmsh.model.mesh.field.setAsBackgroundMesh(m)
        gmsh.model.mesh.generate(3)
        if optimize:
            gmsh.model.mesh.optimize("Netgen")
        x, cells = _volume_arrays(gmsh)
        gmsh.model.remove()
    return x, cells


def _volume_arrays(gmsh) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Nodes used by the tetrahedra of the current model, and the tetrahedra (0-based)."""
    tags, coords, _ = gmsh.model.mesh.getNodes()
    x_all = coords.reshape(-1, 3)
    _, elem_nodes = gmsh.model.mesh.getElementsByType(4)
    conn = np.asarray(elem_nodes, dtype=np.int64).reshape(-1, 4)
    lookup = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    lookup[tags] = np.arange(len(tags))
    conn = lookup[conn]
    used, inverse = np.unique(conn, return_inverse=True)
    cells = inverse.reshape(-1, 4)
    x = x_all[used]
    return x, orient_positive(x, cells)


def orient_positive(x: npt.NDArray, cells: npt.NDArray) -> npt.NDArray[np.int64]:
    """Swap two nodes of every negatively oriented tetrahedron."""
    from fem_grains.meshing.quality import tet_volumes

    cells = np.array(cells, dtype=np.int64)
    neg = tet_volumes(x, cells) < 0
    cells[neg, 1], cells[neg, 2] = cells[neg, 2].copy(), cells[neg, 1].copy()
    return cells


def translate_copies(
    x: npt.NDArray, cells: npt.NDArray, offsets: npt.ArrayLike, body_ids: npt.ArrayLike | None = None
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """Replicate one meshed body at several positions (FCC arrays reuse one sphere mesh).

    Returns the concatenated ``x``, ``cells`` and ``cell_body`` (ids 1..k unless given).
    """
    offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    k = len(offsets)
    ids = np.arange(1, k + 1, dtype=np.int32) if body_ids is None else np.asarray(body_ids, np.int32)
    n = len(x)
    x_all = (x[None, :, :] + offsets[:, None, :]).reshape(-1, 3)
    cells_all = (cells[None, :, :] + (n * np.arange(k))[:, None, None]).reshape(-1, 4)
    body = np.repeat(ids, len(cells))
    return x_all, cells_all, body


def mirror_merge(x: npt.NDArray, cells: npt.NDArray, axis: int, tol: float) -> tuple[npt.NDArray, npt.NDArray]:
    """Join a mesh lying on the side x[axis] >= 0 with its mirror image across x[axis] = 0.

    Nodes on the mirror plane (|x[axis]| <= tol) are shared; the result has positively oriented
    cells. Used to make a quarter sphere (y >= 0, z >= 0) from an octant.
    """
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    on = np.abs(x[:, axis]) <= tol
    y = x.copy()
    y[:, axis] = -y[:, axis]
    # mirrored nodes off the plane get new ids; on-plane nodes map to themselves
    new_id = np.arange(n)
    off = np.flatnonzero(~on)
    new_id[off] = n + np.arange(len(off))
    x = x.copy()
    x[on, axis] = 0.0
    x_all = np.concatenate([x, y[off]])
    cells_all = np.concatenate([np.asarray(cells), new_id[np.asarray(cells)]])
    return x_all, orient_positive(x_all, cells_all)
