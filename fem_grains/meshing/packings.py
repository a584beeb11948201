"""Regular and random packings of uniform spheres, meshed by translating one sphere mesh (ch. 4.3.1).

* :func:`fcc_sites`, :func:`simple_cubic_sites`, :func:`random_dense_sites`: sphere centres (m);
* :func:`fcc_assembly`: the mesh arrays of an FCC array of ``n x m x k`` cubic cells, each sphere
  a copy of ONE hybrid mesh (fine surface at MR = 0.045, coarse core, ch. 4.3.1) with optional
  refinement at its 12 contact points;
* :func:`fcc_unit_cell`: the symmetric unit cell of the infinite FCC array -- 8 octant spheres
  at the corners and 6 half spheres at the face centres of one cube of side ``2 sqrt(2) R``,
  whose six faces are mirror planes of the array (the cut faces lie in them).

The FCC lattice constant is ``a = 2 sqrt(2) R``: nearest neighbours (distance 2R) lie along the
face diagonals, so a sphere touches 12 others at ``R (+-1, +-1, 0) / sqrt(2)`` and permutations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError

__all__ = [
    "fcc_lattice_constant", "fcc_sites", "simple_cubic_sites", "random_dense_sites", "fcc_contact_directions",
    "FccMesh", "fcc_sphere_spec", "fcc_assembly", "fcc_unit_cell", "fcc_octant_sample", "touching_pairs",
]


def fcc_lattice_constant(R: float) -> float:
    """Side of the cubic FCC cell of touching spheres of radius R: a = 2 sqrt(2) R (m)."""
    return 2.0 * math.sqrt(2.0) * R


def _cells(n: int, m: int, k: int) -> None:
    for name, v in (("n", n), ("m", m), ("k", k)):
        if int(v) != v or v < 1:
            raise InputError(f"number of cells {name} must be an integer >= 1, got {v}")


def fcc_sites(n: int, m: int, k: int, R: float) -> npt.NDArray[np.float64]:
    """Centres (m) of the spheres of an FCC array of ``n x m x k`` cubic cells, origin at a corner.

    Corners ``a (i, j, l)`` and face centres of every cell, without duplicates: ``(n+1)(m+1)(k+1)``
    corners plus ``n m (k+1) + n (m+1) k + (n+1) m k`` face centres.
    """
    _cells(n, m, k)
    if not (R > 0 and math.isfinite(R)):
        raise InputError(f"sphere radius R must be > 0, got {R}")
    # the FCC lattice in half-cell units: integer points whose coordinate sum is even
    h = 0.5 * fcc_lattice_constant(R)
    g = np.stack(np.meshgrid(np.arange(2 * n + 1), np.arange(2 * m + 1), np.arange(2 * k + 1), indexing="ij"), -1)
    g = g.reshape(-1, 3)
    return (g[g.sum(axis=1) % 2 == 0] * h).astype(np.float64)


def simple_cubic_sites(n: int, m: int, k: int, R: float) -> npt.NDArray[np.float64]:
    """Centres (m) of an ``n x m x k`` simple-cubic array of touching spheres (spacing 2R)."""
    _cells(n, m, k)
    if not (R > 0 and math.isfinite(R)):
        raise InputError(f"sphere radius R must be > 0, got {R}")
    g = np.stack(np.meshgrid(np.arange(n), np.arange(m), np.arange(k), indexing="ij"), -1).reshape(-1, 3)
    return (2.0 * R * g + R).astype(np.float64)


def random_dense_sites(n_spheres: int, R: float, solid_fraction: float = 0.55, gap: float = 0.0,
                       seed: int = 0) -> tuple[npt.NDArray[np.float64], float]:
    """A dense random packing of ``n_spheres`` uniform spheres in a periodic cube.

    Random centres, then the staged growth-and-overlap-removal relaxation of the synthetic image
    generator (:func:`fem_grains.imaging.synthetic.relax_centres`, Lubachevsky-Stillinger-like), with
    the pairs pushed at least ``gap`` (m) apart. Returns the centres (m) and the box side (m);
    the packing is periodic in the box (a sphere near a face continues on the opposite one).
    """
    from fem_grains.imaging.synthetic import relax_centres

    if int(n_spheres) != n_spheres or n_spheres < 2:
        raise InputError(f"need at least 2 spheres, got {n_spheres}")
    if not (0.05 <= solid_fraction <= 0.64):
        raise InputError(f"solid fraction must be in [0.05, 0.64] (random close packing), got {solid_fraction}")
    if not (R > 0 and gap >= 0):
        raise InputError(f"need R > 0 and gap >= 0, got R={R}, gap={gap}")
    rng = np.random.default_rng(seed)
    side = (n_spheres * 4.0 / 3.0 * math.pi * R**3 / solid_fraction) ** (1.0 / 3.0)
    box = np.full(3, side)
    rad = np.full(int(n_spheres), R)
    pos = rng.uniform(0.0, side, (int(n_spheres), 3))
    for sc in np.linspace(0.6, 1.0, 9):
        pos, _ = relax_centres(pos, rad * sc, box, 60, gap_min=gap * sc)
    pos, worst = relax_centres(pos, rad, box, 400, gap_min=gap, tol=1e-6 * R)
    if worst > 1e-3 * R:
        raise InputError(f"could not relax {n_spheres} spheres to solid fraction {solid_fraction} "
                         f"(overlap {worst:.3e} m left); lower it")
    return pos, side


def fcc_contact_directions() -> npt.NDArray[np.float64]:
    """The 12 unit vectors from a sphere's centre to its contacts in an FCC array."""
    d = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        for si in (1, -1):
            for sj in (1, -1):
                v = np.zeros(3)
                v[i], v[j] = si, sj
                d.append(v / math.sqrt(2.0))
    return np.array(d)


def touching_pairs(centres: npt.NDArray, R: float, body_ids: npt.ArrayLike | None = None,
                   tol: float = 1e-6) -> npt.NDArray[np.int64]:
    """Body-id pairs (p, 2), p[:, 0] < p[:, 1], of spheres whose centres are 2R apart (relative ``tol``)."""
    from scipy.spatial import cKDTree

    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    ids = np.arange(1, len(c) + 1) if body_ids is None else np.asarray(body_ids)
    pr = cKDTree(c).query_pairs(2.0 * R * (1 + tol), output_type="ndarray")
    if len(pr) == 0:
        return np.zeros((0, 2), np.int64)
    d = np.linalg.norm(c[pr[:, 0]] - c[pr[:, 1]], axis=1)
    pr = pr[d >= 2.0 * R * (1 - tol)]
    return np.sort(ids[pr], axis=1).astype(np.int64)


@dataclass
class FccMesh:
    """Mesh arrays of a packing of spheres and what it was built from.

    Attributes
    ----------
    x, cells, cell_body
        Node coordinates (m), positively oriented tetrahedra, body id of each cell.
    centres
        (b, 3) sphere centre of each body (m), ordered as ``body_ids``.
    body_ids
        Body ids (1..b).
    box
        (2, 3) lower and upper corner of the sample (m): the cube enclosing the centres, widened by
        R for whole spheres (rigid walls), or the unit cell itself (symmetric model).
    parts
        Part of each body: "full", "half", "quarter" or "octant".
    n_base_cells
        Cells of the one sphere mesh that was replicated (full sphere).
    """

    x: npt.NDArray[np.float64]
    cells: npt.NDArray[np.int64]
    cell_body: npt.NDArray[np.int32]
    centres: npt.NDArray[np.float64]
    body_ids: npt.NDArray[np.int32]
    box: npt.NDArray[np.float64]
    parts: list[str]
    n_base_cells: int


def fcc_sphere_spec(R: float, mr: float, core_mr: float | None, part: str, h_contact: float | None,
                    contact_radius: float, grading: float, walls: bool = False):
    """The :class:`~fem_grains.meshing.primitives.SphereSpec` of one FCC sphere (or its half or
    octant, centred at the origin): hybrid mesh, refined (``h_contact``, m) around those of its 12
    contact points that the part holds, and with ``walls`` also around its 6 poles (where the
    spheres of a boundary layer touch walls normal to the cube axes)."""
    from fem_grains.meshing.primitives import Refinement, SphereSpec

    refine = None
    if h_contact is not None:
        d = fcc_contact_directions()
        if walls:
            d = np.concatenate([d, np.eye(3), -np.eye(3)])
        keep = {"full": np.ones(len(d), bool), "half": d[:, 2] >= 0, "octant": np.all(d >= 0, axis=1)}[part]
        refine = Refinement(tuple(map(tuple, R * d[keep])), h_contact, contact_radius, grading)
    return SphereSpec(R, mr, (0.0, 0.0, 0.0), part=part, refine=refine, core_mr=core_mr)


def _mesh_one(spec):
    """Mesh one sphere (part) and check that its contact refinement was resolved.

    gmsh sizes the surface mesh from the background field sampled at its vertices, so a patch
    much smaller than the surface elements can be missed away from the geometry's curves (seen:
    MR 0.45 with grading 1.5 left contact points 0.2 mm from the nearest node). A contact point
    without a node within 2 h_contact is an InputError (the facet tilt there would bias Eq. 4-7).
    """
    from fem_grains.meshing.primitives import mesh_spheres

    x, cells, _ = mesh_spheres([spec])
    if spec.refine is not None:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(x).query(np.asarray(spec.refine.points))
        if np.max(d) > 2.0 * spec.refine.size:
            raise InputError(f"the {spec.part} sphere mesh (MR {spec.mr}) missed its contact refinement: a contact "
                             f"point is {np.max(d):.2e} m from the nearest node (h_contact {spec.refine.size:.1e} m); "
                             "use a smaller MR, a grading <= 1 or a larger contact radius")
    return x, cells


def _check_mesh_args(R, mr, core_mr, h_contact):
    if not (R > 0 and math.isfinite(R)):
        raise InputError(f"sphere radius R must be > 0, got {R}")
    if not (0 < mr < 1):
        raise InputError(f"MR = s/2R (Eq. 4-1) must be in (0, 1), got {mr}")
    if h_contact is not None and not (0 < h_contact < 2 * R * mr):
        raise InputError(f"contact element size must be in (0, 2 R MR) = (0, {2 * R * mr:.3e}) m, got {h_contact}")


def _placed_mesh(placed, box, n_cells_sphere: int) -> "FccMesh":
    """The :class:`FccMesh` of sphere pieces placed as ``[(nodes, cells, centre, part)]``, body
    ids 1..n in that order (cells positively oriented, node numbers offset piece by piece)."""
    from fem_grains.meshing.primitives import orient_positive

    offsets = np.cumsum([0] + [len(y) for y, _, _, _ in placed[:-1]])
    return FccMesh(np.concatenate([y for y, _, _, _ in placed]),
                   np.concatenate([orient_positive(y, cb) + o for (y, cb, _, _), o in zip(placed, offsets)]),
                   np.concatenate([np.full(len(cb), i, np.int32) for i, (_, cb, _, _) in enumerate(placed, start=1)]),
                   np.array([c for _, _, c, _ in placed]), np.arange(1, len(placed) + 1, dtype=np.int32), box,
                   [p for _, _, _, p in placed], n_cells_sphere)


def _check_array(n, m, k, R, mr, core_mr, h_contact, contact_radius) -> float | None:
    """Validate an FCC array of n x m x k cells with at least one interior sphere and its mesh
    arguments; returns the radius of the refined contact patches (default 4 h_contact)."""
    _cells(n, m, k)
    if min(n, m, k) < 2:
        raise InputError(f"an FCC array of {n} x {m} x {k} cells has no interior sphere (every sphere touches "
                         "the boundary); use at least 2 cells in every direction, or the symmetric unit cell")
    _check_mesh_args(R, mr, core_mr, h_contact)
    return 4.0 * h_contact if (h_contact is not None and contact_radius is None) else contact_radius


def fcc_assembly(n: int, m: int, k: int, R: float = 1.1e-3, mr: float = 0.045, core_mr: float | None = 0.25,
                 h_contact: float | None = None, contact_radius: float | None = None,
                 grading: float = 0.5) -> FccMesh:
    """An FCC array of ``n x m x k`` cells of whole spheres, each one a copy of one hybrid mesh.

    Parameters
    ----------
    n, m, k
        Cubic cells along x, y, z; every direction needs at least 2 so that the array has
        interior spheres (a sphere not touching the sample's boundary); 1 is an InputError.
    R
        Sphere radius (m); Table 4-1: 1.1 mm.
    mr, core_mr
        Meshing ratio of the surface (Eq. 4-1; ch. 4.3.1: 0.045) and of the core (hybrid mesh).
    h_contact, contact_radius, grading
        Optional refinement at the 12 contact points of the sphere and at its 6 poles (the wall
        contacts): element size (m), radius of the refined patch (m, default 4 h_contact) and
        growth rate beyond it.
    """
    r_c = _check_array(n, m, k, R, mr, core_mr, h_contact, contact_radius)
    from fem_grains.meshing.primitives import translate_copies

    x1, c1 = _mesh_one(fcc_sphere_spec(R, mr, core_mr, "full", h_contact, r_c or 0.0, grading, walls=True))
    sites = fcc_sites(n, m, k, R)
    x, cells, body = translate_copies(x1, c1, sites)
    ids = np.arange(1, len(sites) + 1, dtype=np.int32)
    a = fcc_lattice_constant(R)
    box = np.array([[-R, -R, -R], [n * a + R, m * a + R, k * a + R]])
    return FccMesh(x, cells, body, sites, ids, box, ["full"] * len(sites), len(c1))


def _signed_permutation(x: npt.NDArray, perm: tuple[int, int, int], sign: npt.ArrayLike) -> npt.NDArray:
    """x'[:, i] = sign[i] * x[:, perm[i]]."""
    return x[:, list(perm)] * np.asarray(sign, dtype=np.float64)[None, :]


def fcc_unit_cell(R: float = 1.1e-3, mr: float = 0.045, core_mr: float | None = 0.25,
                  h_contact: float | None = None, contact_radius: float | None = None,
                  grading: float = 0.5) -> FccMesh:
    """The symmetric unit cell of the infinite FCC array: a cube of side a = 2 sqrt(2) R.

    Eight octant spheres at the corners and six half spheres at the face centres (the material of
    four spheres). Each piece is a copy of one octant or half mesh, turned by a signed permutation
    of the axes (reflections re-oriented) so that its cut faces lie in the cube's faces, which are
    mirror planes of the array: with their normal displacement uniform on each face (symmetry
    planes that move), the cell represents the infinite array exactly, with no boundary effect.
    Contacts: 12 whole contacts inside the cell (face centre to face centre) and 24 halves in
    the faces (corner to face centre). Arguments as :func:`fcc_assembly`.
    """
    _check_mesh_args(R, mr, core_mr, h_contact)

    r_c = 4.0 * h_contact if (h_contact is not None and contact_radius is None) else contact_radius
    xo, co = _mesh_one(fcc_sphere_spec(R, mr, core_mr, "octant", h_contact, r_c or 0.0, grading))
    xh, ch = _mesh_one(fcc_sphere_spec(R, mr, core_mr, "half", h_contact, r_c or 0.0, grading))
    a = fcc_lattice_constant(R)
    pieces = []  # (centre, part, perm, sign)
    for c in np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), -1).reshape(-1, 3):
        pieces.append((a * c.astype(float), "octant", (0, 1, 2), 1 - 2 * c))
    # half spheres: the base half is z >= 0; (x, y, z) -> (z, x, y) puts the cut face at x = 0 etc.
    for axis, perm in ((0, (2, 0, 1)), (1, (1, 2, 0)), (2, (0, 1, 2))):
        for side in (0, 1):
            centre = np.full(3, 0.5 * a)
            centre[axis] = side * a
            sign = np.ones(3)
            sign[axis] = 1 - 2 * side
            pieces.append((centre, "half", perm, sign))
    placed = []  # (nodes, cells, centre, part) of every body, in body-id order
    for centre, part, perm, sign in pieces:
        xb, cb = (xo, co) if part == "octant" else (xh, ch)
        y = _signed_permutation(xb, perm, sign)
        # cut-face nodes exactly on the cube faces (gmsh leaves round-off)
        y[np.abs(y) < 1e-9 * R] = 0.0
        y = y + centre
        for ax in range(3):
            y[np.abs(y[:, ax] - a) < 1e-9 * R, ax] = a
        placed.append((y, cb, centre, part))
    return _placed_mesh(placed, np.array([[0.0, 0.0, 0.0], [a, a, a]]), 4 * len(co))


def fcc_octant_sample(n: int, m: int, k: int, R: float = 1.1e-3, mr: float = 0.045, core_mr: float | None = 0.25,
                      h_contact: float | None = None, contact_radius: float | None = None,
                      grading: float = 0.5) -> FccMesh:
    """One eighth of an FCC sample of ``n x m x k`` cells of whole spheres, cut by its mid-planes.

    The mid-planes of the sample (through its centre, normal to the cube axes) lie in lattice
    planes of the array (multiples of a/2) and are mirror planes of a sample loaded by walls along
    its axes: the eighth ``0 <= x_i <= n_i a / 2 + R`` with fixed symmetry planes at ``x_i = 0``
    (origin at the sample centre) and the walls at ``n_i a / 2 + R`` is the whole sample at an
    eighth of the cost. Spheres on one, two or three mid-planes are halves, quarters (an octant
    mesh joined to its mirror image) and octants, each a copy of one mesh turned into place.
    Arguments as :func:`fcc_assembly`; ``box`` is the eighth (lower corner at the origin).
    """
    from fem_grains.meshing.primitives import mirror_merge

    r_c = _check_array(n, m, k, R, mr, core_mr, h_contact, contact_radius)
    base = {}
    for part in ("full", "half", "octant"):
        x, c = _mesh_one(fcc_sphere_spec(R, mr, core_mr, part, h_contact, r_c or 0.0, grading, walls=True))
        base[part] = (x, c)
    xo, co = base["octant"]
    base["quarter"] = mirror_merge(xo, co, 0, 1e-9 * R)  # y, z >= 0, x free
    h = 0.5 * fcc_lattice_constant(R)
    g = np.stack(np.meshgrid(np.arange(n + 1), np.arange(m + 1), np.arange(k + 1), indexing="ij"), -1).reshape(-1, 3)
    # lattice sites (a/2) (i, j, l) of the whole sample with i + j + l even, shifted by its centre
    g = g[(g.sum(axis=1) + n + m + k) % 2 == 0]
    placed = []  # (nodes, cells, centre, part) of every body, in body-id order
    for site in g:
        cut = [ax for ax in range(3) if site[ax] == 0]
        free = [ax for ax in range(3) if site[ax] != 0]
        perm = np.zeros(3, dtype=int)
        if len(cut) == 0:
            part, perm = "full", np.arange(3)
        elif len(cut) == 1:  # base half: z >= 0
            part = "half"
            perm[cut[0]], perm[free[0]], perm[free[1]] = 2, 0, 1
        elif len(cut) == 2:  # base quarter: y, z >= 0
            part = "quarter"
            perm[free[0]], perm[cut[0]], perm[cut[1]] = 0, 1, 2
        else:
            part, perm = "octant", np.arange(3)
        xb, cb = base[part]
        y = _signed_permutation(xb, tuple(int(p) for p in perm), np.ones(3))
        y[np.abs(y) < 1e-9 * R] = 0.0
        centre = h * site.astype(float)
        y = y + centre
        placed.append((y, cb, centre, part))
    return _placed_mesh(placed, np.array([[0.0, 0.0, 0.0], [n * h + R, m * h + R, k * h + R]]), len(base["full"][1]))


def cylinder_dense_sites(n_spheres: int, R: float, solid_fraction: float = 0.5, aspect: float = 2.0,
                         gap: float = 0.0, seed: int = 0, iterations: int = 300
                         ) -> tuple[npt.NDArray[np.float64], float, float]:
    """A dense random packing of ``n_spheres`` uniform spheres filling a cylinder (axis z).

    The cylinder of height ``aspect`` x its diameter holds the spheres at ``solid_fraction``;
    random centres inside it are relaxed by staged growth (radii 0.6 -> 1) and pairwise overlap
    removal (each overlapping pair pushed apart along its centre line by half the overlap plus
    ``gap``), the centres clamped inside the cylinder after every sweep. Returns the centres (m),
    the cylinder's radius and height (m); every sphere lies inside it, ``gap`` from its wall.
    """
    if int(n_spheres) != n_spheres or n_spheres < 2:
        raise InputError(f"need at least 2 spheres, got {n_spheres}")
    if not (0.05 <= solid_fraction <= 0.6):
        raise InputError(f"solid fraction in a cylinder must be in [0.05, 0.6], got {solid_fraction}")
    if not (R > 0 and gap >= 0 and aspect > 0):
        raise InputError(f"need R > 0, gap >= 0 and aspect > 0, got R={R}, gap={gap}, aspect={aspect}")
    n = int(n_spheres)
    volume = n * 4.0 / 3.0 * math.pi * R ** 3 / solid_fraction
    rc = (volume / (2.0 * math.pi * aspect)) ** (1.0 / 3.0)
    hc = 2.0 * aspect * rc
    if rc < R + gap or hc < 2 * (R + gap):
        raise InputError(f"the cylinder (radius {rc:.3g} m) is too small for spheres of radius {R:.3g} m")
    rng = np.random.default_rng(seed)
    r = (rc - R - gap) * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * math.pi, n)
    pos = np.column_stack([r * np.cos(th), r * np.sin(th), rng.uniform(R + gap, hc - R - gap, n)])
    iu, ju = np.triu_indices(n, 1)

    def clamp(p, rad):
        rr = np.hypot(p[:, 0], p[:, 1])
        lim = rc - rad - gap
        s = np.where(rr > lim, lim / np.maximum(rr, 1e-300), 1.0)
        p[:, :2] *= s[:, None]
        p[:, 2] = np.clip(p[:, 2], rad + gap, hc - rad - gap)

    worst = np.inf
    for scale in list(np.linspace(0.6, 1.0, 9)) + [1.0] * 3:
        rad = R * scale
        for _ in range(iterations):
            d = pos[ju] - pos[iu]
            dist = np.linalg.norm(d, axis=1)
            over = 2 * rad + gap * scale - dist
            hit = over > 0
            worst = float(over[hit].max()) if hit.any() else 0.0
            if worst <= 1e-6 * R:
                break
            push = (0.5 * over[hit] / np.maximum(dist[hit], 1e-300))[:, None] * d[hit]
            np.subtract.at(pos, iu[hit], push)
            np.add.at(pos, ju[hit], push)
            clamp(pos, rad)
    if worst > 1e-3 * R:
        raise InputError(f"could not place {n} spheres in the cylinder at solid fraction {solid_fraction} "
                         f"(overlap {worst:.3e} m left); lower it")
    return pos, rc, hc


def cylinder_fcc_sites(n_spheres: int, R: float, aspect: float = 2.0, gap: float = 0.0
                       ) -> tuple[npt.NDArray[np.float64], float, float]:
    """The spheres of an FCC lattice (cubic axes along x, y, z; neighbours ``gap`` apart) that lie
    inside a cylinder (axis z, height ``aspect`` x its diameter), the cylinder the smallest that
    holds at least ``n_spheres``: a jammed sample (every sphere touches its neighbours once the
    gaps close). Returns the centres (m), the cylinder's radius and height (m)."""
    if int(n_spheres) != n_spheres or n_spheres < 2:
        raise InputError(f"need at least 2 spheres, got {n_spheres}")
    if not (R > 0 and gap >= 0 and aspect > 0):
        raise InputError(f"need R > 0, gap >= 0 and aspect > 0, got R={R}, gap={gap}, aspect={aspect}")
    scale = 1.0 + gap / (2.0 * R)
    h = 0.5 * fcc_lattice_constant(R) * scale
    rc = R * 1.5
    for _ in range(200):
        hc = 2.0 * aspect * rc
        nx, nz = int(math.ceil(rc / h)) + 1, int(math.ceil(hc / h)) + 1
        g = np.stack(np.meshgrid(np.arange(-nx, nx + 1), np.arange(-nx, nx + 1), np.arange(0, nz + 1),
                                 indexing="ij"), -1).reshape(-1, 3)
        g = g[g.sum(axis=1) % 2 == 0] * h
        g[:, 2] += R + gap
        keep = (np.hypot(g[:, 0], g[:, 1]) + R + gap <= rc) & (g[:, 2] + R + gap <= hc)
        if keep.sum() >= n_spheres:
            pos = g[keep]
            return pos, rc, hc
        rc *= 1.02
    raise InputError(f"could not fit {n_spheres} spheres in an FCC cylinder")
