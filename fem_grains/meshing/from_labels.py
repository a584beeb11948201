"""Image-based meshing (thesis ch. 3.2.2): labelled volume -> a quality tetrahedral mesh per grain.

Per grain (:func:`mesh_grain`):

1. crop the grain with a margin, smooth its indicator (Gaussian, ``sigma`` voxels) and pick the
   iso-level so that the enclosed volume equals the voxel volume plus the volume the remeshing
   will cut off (:func:`fem_grains.meshing.surface.volume_matching_level`); near other grains
   the surface is pulled back by ``contact_shrink`` (see :mod:`fem_grains.meshing.surface`);
2. marching cubes on that level field, in metres;
3. a size field from the principal curvatures: ``h = sqrt(8 chord_tol / kappa_max)`` clipped to
   ``[size_min, size_max]`` on the surface (small triangles on angular features, large ones on
   flat faces, thesis Fig. 3-2), growing by ``grading`` per unit distance inside;
4. gmsh: the triangulation as a discrete surface, ``classifySurfaces`` / ``createGeometry``
   (patches that can be reparametrised: concave grains and through-holes work), a
   Frontal-Delaunay remesh of the surface (the quality triangulation of the Postscript 3.5.1),
   HXT tetrahedra, Netgen/Relocate3D optimisation until the minimum dihedral angle reaches
   ``min_angle`` (or the passes run out: the grain is then flagged).

:func:`mesh_labels` meshes many grains in parallel processes (gmsh is not thread-safe); a grain
that fails is reported by label and skipped. :func:`write_outputs` writes ``grains.msh`` (one
physical volume and one physical surface per grain, tag = label, metres), ``grains.xdmf`` and
``quality.json``. The assembly convention is that of :mod:`fem_grains.meshing.assembly`.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy import ndimage as ndi

from fem_grains.errors import InputError
from fem_grains.meshing import surface as srf

#: Thesis ch. 3.3.1 material (quartz): used only for the stable time step in the quality report.
DEFAULT_E = 100e9
DEFAULT_NU = 0.15
DEFAULT_RHO = 2650.0


@dataclass
class MeshParams:
    """Parameters of the per-grain meshing (lengths in voxels unless said otherwise).

    Attributes
    ----------
    size_max
        Largest element edge (on flat faces), in voxels. The thesis's "density" (ch. 3.2.2):
        5 voxels (25 um at 5 um) gives about 700 nodes and 2,500 tetrahedra for an irregular
        60-voxel grain (the thesis: ~1,100 nodes, 3,100 tetrahedra).
    size_min
        Smallest edge (on angular features), voxels.
    chord_tol
        Largest distance between the remeshed surface and the smooth one, voxels; sets the
        curvature-adapted size ``h = sqrt(8 chord_tol / kappa)``.
    grading
        Growth of the element size per unit distance into the grain.
    min_angle
        Minimum dihedral angle (degrees) the optimisation aims for; a grain below it is flagged.
    sigma
        Gaussian smoothing of the indicator, voxels.
    contact_shrink
        Weight ``s`` of the neighbour term: each surface recedes by about
        ``1.25 sigma s / (1 + s)`` voxels where it touches another grain (0 disables).
    min_voxels
        Grains with fewer voxels are dropped (with a warning naming them).
    match_volume
        Pick the iso-level so that the mesh volume matches the voxel volume.
    opt_passes
        Extra optimisation passes allowed to reach ``min_angle``.
    """

    size_max: float = 5.0
    size_min: float = 1.5
    chord_tol: float = 0.15
    grading: float = 0.4
    min_angle: float = 5.0
    sigma: float = 0.8
    contact_shrink: float = 0.5
    min_voxels: int = 64
    match_volume: bool = True
    opt_passes: int = 3

    def validate(self) -> "MeshParams":
        """Raise :class:`InputError` on a parameter out of range; return self."""
        checks = [
            ("size_max", self.size_max, 0.5, 200.0),
            ("size_min", self.size_min, 0.2, 200.0),
            ("chord_tol", self.chord_tol, 0.01, 5.0),
            ("grading", self.grading, 0.0, 5.0),
            ("min_angle", self.min_angle, 0.0, 30.0),
            ("sigma", self.sigma, 0.3, 3.0),
            ("contact_shrink", self.contact_shrink, 0.0, 2.0),
            ("min_voxels", self.min_voxels, 1, 1e12),
            ("opt_passes", self.opt_passes, 0, 20),
        ]
        for name, val, lo, hi in checks:
            if not np.isfinite(val) or not lo <= val <= hi:
                raise InputError(f"mesh parameter {name} = {val} is outside [{lo}, {hi}]")
        if self.size_min > self.size_max:
            raise InputError(f"size_min ({self.size_min}) exceeds size_max ({self.size_max})")
        return self


@dataclass
class GrainMesh:
    """Tetrahedral mesh of one grain (or the reason it failed).

    Attributes
    ----------
    label
        The grain's label in the image.
    x
        (n, 3) node coordinates, metres.
    cells
        (m, 4) tetrahedra, positively oriented.
    tris
        (k, 3) boundary triangles, outward (normal ``(b-a) x (c-a)``).
    stats
        Quality and fidelity figures (see :func:`grain_stats`).
    error
        None, or why the grain could not be meshed.
    """

    label: int
    x: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    cells: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 4), np.int64))
    tris: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    stats: dict = field(default_factory=dict)
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass
class LabelMeshResult:
    """All grains of a labelled volume.

    Attributes
    ----------
    grains
        Successfully meshed grains, by increasing label.
    failed
        ``{label: reason}`` of grains that could not be meshed (missing from the model).
    dropped
        Labels below ``min_voxels``, dropped.
    border
        Labels cut by the image border (meshed with a flat side there; flagged).
    shape, voxel_size
        Of the image.
    params
        The :class:`MeshParams` used.
    wall_s
        Wall time of the meshing (s).
    """

    grains: list[GrainMesh]
    failed: dict[int, str]
    dropped: list[int]
    border: list[int]
    shape: tuple[int, int, int]
    voxel_size: float
    params: MeshParams
    wall_s: float = 0.0


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------
def check_labels(labels: npt.ArrayLike, voxel_size: float) -> npt.NDArray:
    """Validate a labelled volume and voxel size; returns the labels as an integer array."""
    lab = np.asarray(labels)
    if lab.ndim != 3:
        raise InputError(f"labels must be a 3-D array, got shape {lab.shape}")
    if lab.size == 0:
        raise InputError("labels volume is empty")
    if not np.issubdtype(lab.dtype, np.integer):
        if not np.all(np.isfinite(lab)) or np.any(lab != np.round(lab)):
            raise InputError("labels must be integers (0 = void); got non-integer or NaN values")
        lab = lab.astype(np.int64)
    if lab.min() < 0:
        raise InputError(f"labels must be >= 0 (0 = void), got minimum {lab.min()}")
    if not (np.isfinite(voxel_size) and voxel_size > 0):
        raise InputError(f"voxel size must be a positive length in metres, got {voxel_size}")
    if lab.max() == 0:
        raise InputError("labels volume holds no grain (every voxel is 0)")
    return lab


def sample_walls(shape: tuple[int, int, int], voxel_size: float, vertical_axis: int = 2) -> list[dict]:
    """Rigid boundaries of the oedometer (thesis ch. 3.3.1) from the image bounding box.

    Four fixed lateral walls and a bottom, plus a top platen that moves along ``-vertical_axis``;
    each wall is a plane given by a point on it and its unit normal pointing into the sample.

    Returns
    -------
    list of dict
        ``{"name", "point" (m), "normal", "motion"}`` with motion ``"fixed"`` or ``"prescribed"``.
    """
    if vertical_axis not in (0, 1, 2):
        raise InputError(f"vertical_axis must be 0, 1 or 2, got {vertical_axis}")
    hi = np.asarray(shape, dtype=np.float64) * voxel_size
    walls = []
    names = "xyz"
    for a in range(3):
        for side, (pos, sign) in enumerate(((0.0, 1.0), (hi[a], -1.0))):
            normal = [0.0, 0.0, 0.0]
            normal[a] = sign
            point = [0.0, 0.0, 0.0]
            point[a] = float(pos)
            if a == vertical_axis:
                name = "bottom" if side == 0 else "top_platen"
                motion = "fixed" if side == 0 else "prescribed"
            else:
                name = f"{names[a]}_{'min' if side == 0 else 'max'}"
                motion = "fixed"
            walls.append({"name": name, "point": point, "normal": normal, "motion": motion})
    return walls


# --------------------------------------------------------------------------------------------
# one grain
# --------------------------------------------------------------------------------------------
def _size_grid(
    shape: tuple[int, ...], verts: npt.NDArray, sizes: npt.NDArray, origin: npt.NDArray, voxel: float,
    grading: float, size_max: float,
) -> npt.NDArray[np.float64]:
    """Element size (m) on the crop's voxels: surface size of the nearest vertex, graded inward."""
    idx = np.clip(np.rint((verts - origin) / voxel - 0.5).astype(np.int64), 0, np.array(shape) - 1)
    grid = np.full(shape, np.inf)
    np.minimum.at(grid, tuple(idx.T), sizes)
    seed = np.isfinite(grid)
    dist, near = ndi.distance_transform_edt(~seed, return_indices=True)
    h = grid[tuple(near)] + grading * dist * voxel
    return np.minimum(h, size_max)


def _gmsh_tets(
    verts: npt.NDArray, tris: npt.NDArray, size_grid: npt.NDArray, origin: npt.NDArray, voxel: float,
    params: MeshParams, label: int,
) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray, int]:
    """Remesh a closed triangulation with gmsh and fill it with tetrahedra."""
    import gmsh

    from fem_grains.meshing.quality import dihedral_angles

    shape = np.array(size_grid.shape)
    own_init = not gmsh.isInitialized()
    if own_init:
        gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add(f"grain{label}")
        s = gmsh.model.addDiscreteEntity(2)
        gmsh.model.mesh.addNodes(2, s, np.arange(1, len(verts) + 1), verts.ravel())
        gmsh.model.mesh.addElementsByType(s, 2, [], (tris + 1).ravel())
        # Sharp-feature angle 50 deg: the smoothed surfaces have none sharper, so the
        # classification only splits the surface into patches that can be reparametrised.
        gmsh.model.mesh.classifySurfaces(np.radians(50.0), True, True, np.pi)
        gmsh.model.mesh.createGeometry()
        surfs = [t for _, t in gmsh.model.getEntities(2)]
        loop = gmsh.model.geo.addSurfaceLoop(surfs)
        gmsh.model.geo.addVolume([loop])
        gmsh.model.geo.synchronize()

        lo = origin

        def size_at(dim, tag, x, y, z, lc):  # noqa: ARG001  (gmsh callback signature)
            i = min(max(int((x - lo[0]) / voxel), 0), shape[0] - 1)
            j = min(max(int((y - lo[1]) / voxel), 0), shape[1] - 1)
            k = min(max(int((z - lo[2]) / voxel), 0), shape[2] - 1)
            return float(size_grid[i, j, k])

        gmsh.model.mesh.setSizeCallback(size_at)
        for name, val in (
            ("Mesh.MeshSizeFromPoints", 0), ("Mesh.MeshSizeFromCurvature", 0),
            ("Mesh.MeshSizeExtendFromBoundary", 0), ("Mesh.MeshSizeMax", params.size_max * voxel),
            ("Mesh.MeshSizeMin", params.size_min * voxel), ("Mesh.Algorithm", 6),
            ("Mesh.Algorithm3D", 10), ("Mesh.Optimize", 1), ("Mesh.OptimizeNetgen", 1),
        ):
            gmsh.option.setNumber(name, val)
        gmsh.model.mesh.generate(3)
        passes = 0

        def extract():
            tags, coord, _ = gmsh.model.mesh.getNodes()
            _, tet_nodes = gmsh.model.mesh.getElementsByType(4)
            _, tri_nodes = gmsh.model.mesh.getElementsByType(2)
            return tags.astype(np.int64), coord.reshape(-1, 3), tet_nodes.astype(np.int64), tri_nodes.astype(np.int64)

        tags, coord, tet_nodes, tri_nodes = extract()
        if tet_nodes.size == 0:
            raise RuntimeError("gmsh produced no tetrahedra (surface not closed?)")
        lookup = np.zeros(tags.max() + 1, dtype=np.int64)
        lookup[tags] = np.arange(len(tags))
        cells = lookup[tet_nodes].reshape(-1, 4)
        while passes < params.opt_passes and dihedral_angles(coord, cells).min() < params.min_angle:
            gmsh.model.mesh.optimize("Relocate3D")
            gmsh.model.mesh.optimize("Netgen")
            passes += 1
            tags, coord, tet_nodes, tri_nodes = extract()
            lookup = np.zeros(tags.max() + 1, dtype=np.int64)
            lookup[tags] = np.arange(len(tags))
            cells = lookup[tet_nodes].reshape(-1, 4)
        tri = lookup[tri_nodes].reshape(-1, 3)
    finally:
        if own_init:
            gmsh.finalize()
        else:
            gmsh.model.remove()
    used = np.unique(cells)
    renum = np.full(len(coord), -1, dtype=np.int64)
    renum[used] = np.arange(len(used))
    x = coord[used]
    cells = renum[cells]
    tri = renum[tri]
    return x, cells, tri, passes


def _clamp_to_walls(
    x: npt.NDArray, crop_shape: tuple[int, ...], origin: npt.NDArray, voxel: float, walls: npt.ArrayLike
) -> npt.NDArray:
    """Project nodes beyond the image-border faces of the crop onto them (moves << 1 voxel)."""
    w = np.asarray(walls, dtype=bool).reshape(3, 2)
    lo = np.where(w[:, 0], origin, -np.inf)
    hi = np.where(w[:, 1], origin + np.asarray(crop_shape) * voxel, np.inf)
    return np.clip(x, lo, hi)


def boundary_triangles(cells: npt.NDArray) -> npt.NDArray[np.int64]:
    """Boundary faces of positively oriented tetrahedra, outward (normal ``(b-a) x (c-a)``)."""
    faces = cells[:, [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inv.ravel()] == 1]


def _orient(x: npt.NDArray, cells: npt.NDArray) -> tuple[npt.NDArray, npt.NDArray]:
    """Positively oriented cells and their outward boundary triangles."""
    from fem_grains.meshing.quality import tet_volumes

    vol = tet_volumes(x, cells)
    neg = vol < 0
    cells = cells.copy()
    cells[neg, 0], cells[neg, 1] = cells[neg, 1], cells[neg, 0].copy()
    return cells, boundary_triangles(cells)


def grain_stats(
    gm: GrainMesh, n_voxels: int, voxel_size: float, area_mc: float, E: float, nu: float, rho: float,
) -> dict:
    """Quality and fidelity of one grain mesh.

    Keys: label, n_cells, n_nodes, n_surface_nodes, volume_mesh_m3, volume_voxels_m3,
    volume_rel_error, area_mesh_m2, area_mc_m2, area_rel_error, min_dihedral_deg,
    max_dihedral_deg, min_radius_ratio, mean_radius_ratio, worst_cells, stable_dt_s (Eq. 3-5,
    the worst element's ``2 / omega_max``), equivalent_diameter_m.
    """
    from fem_grains.meshing.quality import element_stable_dt, quality_summary

    q = quality_summary(gm.x, gm.cells)
    vvox = n_voxels * voxel_size**3
    area = float(srf.triangle_areas(gm.x, gm.tris).sum())
    dt = element_stable_dt(gm.x, gm.cells, E, nu, rho)  # Eq. 3-5 per element
    return {
        "label": int(gm.label),
        "n_cells": q["n_cells"],
        "n_nodes": q["n_nodes"],
        "n_surface_nodes": int(np.unique(gm.tris).size),
        "volume_mesh_m3": q["volume_m3"],
        "volume_voxels_m3": vvox,
        "volume_rel_error": q["volume_m3"] / vvox - 1.0,
        "area_mesh_m2": area,
        "area_mc_m2": area_mc,
        "area_rel_error": area / area_mc - 1.0,
        "min_dihedral_deg": q["min_dihedral_deg"],
        "max_dihedral_deg": q["max_dihedral_deg"],
        "min_radius_ratio": q["min_radius_ratio"],
        "mean_radius_ratio": q["mean_radius_ratio"],
        "worst_cells": q["worst_cells"],
        "stable_dt_s": float(dt.min()),
        "equivalent_diameter_m": float((6.0 * vvox / np.pi) ** (1.0 / 3.0)),
    }


def mesh_grain(
    crop: npt.NDArray[np.integer],
    label: int,
    voxel_size: float,
    origin: npt.ArrayLike = (0.0, 0.0, 0.0),
    params: MeshParams | None = None,
    E: float = DEFAULT_E,
    nu: float = DEFAULT_NU,
    rho: float = DEFAULT_RHO,
    walls: npt.ArrayLike | None = None,
) -> GrainMesh:
    """Tetrahedral mesh of grain ``label`` of a labelled crop (raises on failure).

    Parameters
    ----------
    crop
        Labelled sub-volume holding the grain and a margin (its neighbours there shape the
        contact shrink).
    label
        The grain.
    voxel_size
        Voxel edge (m).
    origin
        Physical position (m) of the lower corner of ``crop[0, 0, 0]``.
    params
        :class:`MeshParams` (defaults if None).
    E, nu, rho
        Material for the stable time step of the report (Pa, -, kg/m^3).
    walls
        Six booleans: crop sides on the image border (rigid walls of the sample box); the
        surface is pinned to them and recedes by the contact shrink, so no node starts outside
        the box (see :func:`fem_grains.meshing.surface.grain_field`).

    Returns
    -------
    GrainMesh
        With ``stats`` from :func:`grain_stats` plus ``level``, ``opt_passes``,
        ``below_min_angle`` and ``timings_s``.
    """
    p = (params or MeshParams()).validate()
    v = float(voxel_size)
    t0 = time.perf_counter()
    c0 = time.process_time()
    gf = srf.grain_field(crop, label, v, origin, p.sigma, walls=walls)
    if gf.n_voxels < 2:
        raise InputError(f"grain {label} has {gf.n_voxels} voxel: too small to mesh")
    step = 2 if gf.n_voxels > 15000 else 1  # ~30 voxels across: a 2-voxel support is ample
    # curvature from a smoother field (sigma 1.5 voxel more), sizes on the level-0.5 surface
    x0, t0s = srf.marching_cubes_surface(gf.grain - 0.5, gf.origin, v, step)
    smooth = ndi.gaussian_filter(gf.grain, 1.5)
    k1, k2 = srf.principal_curvatures(smooth, x0, gf.origin, v)
    h0 = srf.curvature_sizes(k1, k2, p.chord_tol * v, p.size_min * v, p.size_max * v)
    target = gf.n_voxels * v**3
    # Near other grains (w -> 1) the level is pinned at 0.5, the voxel face the two grains
    # share, and the neighbour term pulls the surface back from it; elsewhere (w = 0) the level
    # c is free and chosen so that the enclosed volume equals the voxel volume plus what the
    # remeshing's chords will cut off.
    # The image border (rigid walls of the sample box) pins the level too, without the shrink:
    # the nodes that remeshing leaves beyond the box face are projected onto it afterwards.
    w = np.minimum(1.0, 2.0 * (gf.others + gf.wall))
    base = gf.grain - p.contact_shrink * gf.others - 0.5 * w
    free = 1.0 - w
    if p.match_volume:
        target += srf.predicted_chord_volume(srf.vertex_areas(x0, t0s), h0, k1, k2)
        level, x1, t1 = srf.volume_matching_level(base, target, gf.origin, v, step, free=free)
    else:
        level = 0.5
        x1, t1 = srf.marching_cubes_surface(base - level * free, gf.origin, v, step)
    x1 = srf.relax_tangential(x1, t1)
    area_mc = float(srf.triangle_areas(x1, t1).sum())
    grid = _size_grid(gf.grain.shape, x0, h0, gf.origin, v, p.grading, p.size_max * v)
    t_surf = time.perf_counter()
    # gmsh works in voxel units: its geometric tolerances are absolute (metres would make every
    # triangle "too small" for the reparametrisation)
    x, cells, tris, passes = _gmsh_tets(x1 / v, t1, grid / v, gf.origin / v, 1.0, p, label)
    x *= v
    cells, tris = _orient(x, cells)  # the surface is the tets' boundary, outward by construction
    if walls is not None and any(walls):
        from fem_grains.meshing.quality import tet_volumes

        xc = _clamp_to_walls(x, crop.shape, np.asarray(origin, dtype=np.float64), v, walls)
        if np.all(tet_volumes(xc, cells) > 0):  # keep the projection only if no cell inverts
            x = xc
    t_gmsh = time.perf_counter()
    gm = GrainMesh(int(label), x, cells, tris)
    st = grain_stats(gm, gf.n_voxels, v, area_mc, E, nu, rho)
    st["n_voxels"] = gf.n_voxels
    st["level"] = level
    st["opt_passes"] = passes
    st["below_min_angle"] = bool(st["min_dihedral_deg"] < p.min_angle)
    st["timings_s"] = {"surface": t_surf - t0, "gmsh": t_gmsh - t_surf, "report": time.perf_counter() - t_gmsh,
                       "wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}
    gm.stats = st
    return gm


def _task(args: tuple) -> GrainMesh:
    """Worker: mesh one grain, never raise (the error goes into the result)."""
    crop, label, voxel, origin, params, mat, walls = args
    try:
        return mesh_grain(crop, label, voxel, origin, params, *mat, walls=walls)
    except Exception as err:  # noqa: BLE001  (a failing grain must not stop the others)
        return GrainMesh(int(label), error=f"{type(err).__name__}: {err}")


# --------------------------------------------------------------------------------------------
# all grains
# --------------------------------------------------------------------------------------------
def grain_crops(
    labels: npt.NDArray, voxel_size: float, margin: int, select: npt.ArrayLike | None = None
) -> tuple[dict[int, tuple[npt.NDArray, npt.NDArray, int]], list[int]]:
    """Crop every grain with ``margin`` voxels.

    Returns
    -------
    crops
        ``{label: (crop, origin_m, n_voxels, walls)}``, ``walls`` the six crop sides
        ``(lo0, hi0, lo1, hi1, lo2, hi2)`` that are the image border.
    border
        Labels whose voxels touch the image border.
    """
    present = np.unique(labels)
    present = present[present > 0]
    if select is not None:
        sel = np.unique(np.asarray(select, dtype=np.int64))
        missing = np.setdiff1d(sel, present)
        if missing.size:
            raise InputError(f"label(s) {missing.tolist()} absent from the volume")
        present = sel
    counts = np.bincount(labels.ravel(), minlength=int(labels.max()) + 1)
    slices = ndi.find_objects(labels)
    crops, border = {}, []
    shape = np.array(labels.shape)
    for lab in present.tolist():
        sl = slices[lab - 1]
        lo = np.array([s.start for s in sl])
        hi = np.array([s.stop for s in sl])
        if np.any(lo == 0) or np.any(hi == shape):
            border.append(int(lab))
        lo = np.maximum(lo - margin, 0)
        hi = np.minimum(hi + margin, shape)
        crop = labels[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        walls = tuple(bool(b) for pair in zip(lo == 0, hi == shape) for b in pair)
        crops[int(lab)] = (np.ascontiguousarray(crop), lo * voxel_size, int(counts[lab]), walls)
    return crops, border


def _progress(done: int, total: int, t0: float, enabled: bool) -> None:
    if not enabled:
        return
    frac = done / max(total, 1)
    bar = "#" * int(30 * frac)
    sys.stderr.write(f"\rmeshing grains [{bar:<30}] {done}/{total}  {time.perf_counter() - t0:6.1f} s")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def mesh_labels(
    labels: npt.ArrayLike,
    voxel_size: float,
    params: MeshParams | None = None,
    select: npt.ArrayLike | None = None,
    jobs: int = 1,
    progress: bool = False,
    E: float = DEFAULT_E,
    nu: float = DEFAULT_NU,
    rho: float = DEFAULT_RHO,
) -> LabelMeshResult:
    """Mesh every grain (or the ``select``-ed labels) of a labelled volume.

    Parameters
    ----------
    labels
        3-D integer array, 0 = void, grain ``k`` = voxels of value ``k``.
    voxel_size
        Voxel edge (m).
    params
        :class:`MeshParams`.
    select
        Labels to mesh (all if None); an absent label raises :class:`InputError`.
    jobs
        Worker processes (gmsh is not thread-safe); 1 meshes in this process.
    progress
        Print a progress bar on stderr.
    E, nu, rho
        Material for the stable time step of the report.

    Returns
    -------
    LabelMeshResult
        A grain that fails is listed in ``failed`` with its reason; small grains in ``dropped``.
    """
    p = (params or MeshParams()).validate()
    lab = check_labels(labels, voxel_size)
    if int(jobs) < 1:
        raise InputError(f"jobs must be >= 1, got {jobs}")
    t0 = time.perf_counter()
    margin = int(np.ceil(3 * p.sigma)) + 2
    crops, border = grain_crops(lab, voxel_size, margin, select)
    dropped = sorted(k for k, c in crops.items() if c[2] < p.min_voxels)
    if dropped:
        warnings.warn(
            f"{len(dropped)} grain(s) below {p.min_voxels} voxels dropped: labels {dropped[:50]}"
            + (" ..." if len(dropped) > 50 else ""), stacklevel=2)
    todo = [k for k in sorted(crops) if k not in set(dropped)]
    # largest first: better load balance across workers
    todo.sort(key=lambda k: -crops[k][2])
    mat = (E, nu, rho)
    tasks = {k: (crops[k][0], k, float(voxel_size), crops[k][1], p, mat, crops[k][3]) for k in todo}
    results: dict[int, GrainMesh] = {}
    _progress(0, len(todo), t0, progress)
    if int(jobs) == 1 or len(todo) <= 1:
        for k in todo:
            results[k] = _task(tasks[k])
            _progress(len(results), len(todo), t0, progress)
    else:
        crashed = _run_pool(tasks, todo, int(jobs), results, t0, progress)
        for k in crashed:  # a worker died (e.g. a gmsh segfault): retry each alone
            _run_pool(tasks, [k], 1, results, t0, progress)
            if k not in results:
                results[k] = GrainMesh(k, error="worker process crashed while meshing this grain")
    grains = [results[k] for k in sorted(results) if results[k].ok]
    failed = {k: results[k].error for k in sorted(results) if not results[k].ok}
    if failed:
        warnings.warn(f"{len(failed)} grain(s) failed to mesh and are missing: {sorted(failed)[:50]}", stacklevel=2)
    return LabelMeshResult(grains, failed, dropped, sorted(border), tuple(lab.shape), float(voxel_size), p,
                           time.perf_counter() - t0)


def _run_pool(tasks: dict, keys: list[int], jobs: int, results: dict, t0: float, progress: bool) -> list[int]:
    """Run ``keys`` in a process pool; returns the keys lost to a crashed worker."""
    lost = []
    # fork (Linux): workers need no re-import of the caller's script (spawn would require an
    # ``if __name__ == "__main__"`` guard in every script); the parent never holds a gmsh
    # session while meshing, and the workers use no MPI.
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(_task, tasks[k]): k for k in keys}
        for fut in as_completed(futures):
            k = futures[fut]
            try:
                results[k] = fut.result()
            except BrokenProcessPool:
                lost.append(k)
                continue
            _progress(len(results), len(tasks), t0, progress)
    return lost


# --------------------------------------------------------------------------------------------
# model, files, report
# --------------------------------------------------------------------------------------------
def add_to_gmsh_model(grains: list[GrainMesh]) -> None:
    """Add grain meshes to the current gmsh model following the assembly convention.

    Each grain becomes a discrete volume and a discrete surface whose entity tags and
    physical-group tags equal its label (physical VOLUME = body, physical SURFACE = its skin).
    """
    import gmsh

    node0 = 1 + int(gmsh.model.mesh.getMaxNodeTag())
    elem0 = 1 + int(gmsh.model.mesh.getMaxElementTag())
    for g in grains:
        lab = int(g.label)
        gmsh.model.addDiscreteEntity(2, lab)
        gmsh.model.addDiscreteEntity(3, lab, [lab])
        ntags = np.arange(node0, node0 + len(g.x))
        gmsh.model.mesh.addNodes(3, lab, ntags, g.x.ravel())
        gmsh.model.mesh.addElementsByType(lab, 4, np.arange(elem0, elem0 + len(g.cells)), (g.cells + node0).ravel())
        elem0 += len(g.cells)
        # surface triangles live on the surface entity (nodes stay on the volume)
        gmsh.model.mesh.addElements(2, lab, [2], [np.arange(elem0, elem0 + len(g.tris))], [(g.tris + node0).ravel()])
        elem0 += len(g.tris)
        node0 += len(g.x)
        gmsh.model.addPhysicalGroup(3, [lab], lab, name=f"grain_{lab}")
        gmsh.model.addPhysicalGroup(2, [lab], lab, name=f"grain_{lab}_surface")


def quality_report(
    result: LabelMeshResult, contacts: dict | None = None, vertical_axis: int = 2
) -> dict:
    """The ``quality.json`` content: per-grain rows, totals, failures, walls, contact gaps."""
    rows = [g.stats for g in result.grains]
    totals: dict = {"n_grains": len(rows)}
    if rows:
        dt = np.array([r["stable_dt_s"] for r in rows])
        order = np.argsort(dt)[:5]
        vol_err = np.array([r["volume_rel_error"] for r in rows])
        eqd = np.array([r["equivalent_diameter_m"] for r in rows]) / result.voxel_size
        big = eqd >= 20.0
        totals.update({
            "n_cells": int(sum(r["n_cells"] for r in rows)),
            "n_nodes": int(sum(r["n_nodes"] for r in rows)),
            "mean_cells_per_grain": float(np.mean([r["n_cells"] for r in rows])),
            "mean_nodes_per_grain": float(np.mean([r["n_nodes"] for r in rows])),
            "volume_mesh_m3": float(sum(r["volume_mesh_m3"] for r in rows)),
            "volume_voxels_m3": float(sum(r["volume_voxels_m3"] for r in rows)),
            "max_abs_volume_rel_error": float(np.abs(vol_err).max()),
            "max_abs_volume_rel_error_20vox": float(np.abs(vol_err[big]).max()) if big.any() else None,
            "min_dihedral_deg": float(min(r["min_dihedral_deg"] for r in rows)),
            "min_radius_ratio": float(min(r["min_radius_ratio"] for r in rows)),
            "grains_below_min_angle": [r["label"] for r in rows if r["below_min_angle"]],
            "stable_dt_s": float(dt.min()),
            "time_step_limiting_grains": [
                {"label": rows[i]["label"], "stable_dt_s": float(dt[i])} for i in order],
        })
    if rows:
        hi = np.asarray(result.shape, dtype=np.float64) * result.voxel_size
        beyond = [float(max(0.0, (g.x - hi).max(), (-g.x).max())) for g in result.grains]
        totals["max_wall_overlap_m"] = max(beyond)  # nodes outside the sample box (walls)
    report = {
        "voxel_size_m": result.voxel_size,
        "shape": list(result.shape),
        "params": asdict(result.params),
        "material_for_dt": {"E_Pa": DEFAULT_E, "nu": DEFAULT_NU, "rho_kg_m3": DEFAULT_RHO},
        "wall_s": result.wall_s,
        "grains": rows,
        "totals": totals,
        "missing": {str(k): v for k, v in result.failed.items()},
        "dropped_small": result.dropped,
        "border_grains": result.border,
        "walls": sample_walls(result.shape, result.voxel_size, vertical_axis),
    }
    if contacts is not None:
        report["contacts"] = contacts
    return report


def plot_histograms(report: dict, path: str | Path) -> Path:
    """Histograms of the minimum dihedral angle, volume error and stable step per grain (PNG)."""
    from fem_grains.plotting import pyplot

    plt = pyplot()

    rows = report["grains"]
    fig, ax = plt.subplots(1, 4, figsize=(16, 3.6))
    ax[0].hist([r["min_dihedral_deg"] for r in rows], bins=30, color="C0")
    ax[0].axvline(report["params"]["min_angle"], color="k", ls="--", label="min_angle")
    ax[0].set_xlabel("min dihedral angle per grain (deg)")
    ax[0].legend()
    ax[1].hist([100 * r["volume_rel_error"] for r in rows], bins=30, color="C1")
    ax[1].set_xlabel("mesh volume / voxel volume - 1 (%)")
    ax[2].hist([r["stable_dt_s"] * 1e9 for r in rows], bins=30, color="C2")
    ax[2].set_xlabel("stable dt of worst element (ns), Eq. 3-5")
    gaps = report.get("contacts", {}).get("per_contact", [])
    if gaps:
        ax[3].hist([c["min_gap_m"] * 1e6 for c in gaps], bins=30, color="C3", label="min gap")
        ax[3].hist([c["median_gap_m"] * 1e6 for c in gaps], bins=30, color="C4", alpha=0.6, label="median gap")
        ax[3].legend()
    ax[3].set_xlabel("gap at image contacts (um), < 0 = overlap")
    for a in ax:
        a.set_ylabel("count")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(
    result: LabelMeshResult,
    out_dir: str | Path,
    labels: npt.NDArray | None = None,
    xdmf: bool = True,
    binary: bool = True,
    vertical_axis: int = 2,
    stem: str = "grains",
) -> dict:
    """Write ``grains.msh``, ``grains.xdmf`` (+ .h5), ``quality.json`` and ``quality.png``.

    Parameters
    ----------
    result
        From :func:`mesh_labels`.
    out_dir
        Output folder (created).
    labels
        The labelled volume; when given, the gap distribution of every image contact is
        computed (:func:`fem_grains.meshing.overlap.contact_gaps`) and stored in the report.
    xdmf
        Also write XDMF through dolfinx (cell tags "body", facet tags "surface").
    binary
        Binary ``.msh`` (4.1).
    vertical_axis
        Axis of the oedometer's moving platen, for the walls in the report.
    stem
        Name of the mesh files (``<stem>.msh``, ``<stem>.xdmf``).

    Returns
    -------
    dict
        The report written to ``quality.json``.
    """
    import gmsh

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not result.grains:
        raise InputError("no grain could be meshed; nothing to write (see the failures above)")
    contacts = None
    if labels is not None:
        from fem_grains.meshing.overlap import contact_gaps

        contacts = contact_gaps(result, labels)
    report = quality_report(result, contacts, vertical_axis)
    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(["-noenv"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("grains")
        add_to_gmsh_model(result.grains)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", int(binary))
        gmsh.write(str(out / f"{stem}.msh"))
        if xdmf:
            from mpi4py import MPI

            from fem_grains.meshing import assembly

            mbm = assembly.from_gmsh_model(MPI.COMM_SELF, 0, 3)
            assembly.write_xdmf(mbm, out / f"{stem}.xdmf")
    finally:
        if own:
            gmsh.finalize()
        else:
            gmsh.model.remove()
    (out / "quality.json").write_text(json.dumps(report, indent=1))
    plot_histograms(report, out / "quality.png")
    return report
