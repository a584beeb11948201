"""The discrete model shared by every solver piece: P1 space, ghosted vectors, lumped mass.

Displacement, velocity and force are dolfinx vectors of one vector P1 space (their PETSc
vectors, with ghosts, are ``.petsc_vec``). Local node (block) ``i`` owns entries ``3i..3i+2``;
nodes ``< n_owned`` are owned by this rank, the rest are ghosts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fem_grains  # noqa: F401
import dolfinx
import dolfinx.fem
import dolfinx.la
import numpy as np
import numpy.typing as npt
import ufl
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing.assembly import MultiBodyMesh
from fem_grains.meshing.quality import check_cells, p1_gradients
from fem_grains.solver.materials.base import Material


@dataclass
class DiscreteModel:
    """Vector P1 discretisation of a :class:`MultiBodyMesh` with per-body materials.

    Attributes
    ----------
    mbm
        The multi-body mesh.
    V
        Vector P1 function space.
    cells
        (m, 4) local node indices of the owned cells.
    gv
        (m, 4, 3) volume-weighted gradients V_e dN_a/dx of the owned cells (reference state).
    vol
        (m,) cell volumes.
    cell_body
        (m,) body id of each owned cell.
    mat
        (m,) index into ``materials`` of each owned cell.
    materials
        One :class:`~fem_grains.solver.materials.Material` per body (ordered as ``body_ids``).
    x0
        (n_local * 3,) reference coordinates of local nodes (owned then ghosts), flat.
    mass
        (n_local * 3,) lumped (row-sum) mass of every dof, ghosts updated.
    """

    mbm: MultiBodyMesh
    V: dolfinx.fem.FunctionSpace
    cells: npt.NDArray[np.int32]
    gv: npt.NDArray[np.float64]
    vol: npt.NDArray[np.float64]
    cell_body: npt.NDArray[np.int32]
    mat: npt.NDArray[np.int32]
    materials: list
    x0: npt.NDArray[np.float64]
    mass: npt.NDArray[np.float64] = field(repr=False)
    n_owned: int = 0
    node_body: npt.NDArray[np.int32] = field(default=None, repr=False)
    v2n: npt.NDArray[np.int32] = field(default=None, repr=False)
    #: (m,) True for the owned cells that have left the model (:meth:`remove_cells`); None: none
    removed: npt.NDArray[np.bool_] | None = field(default=None, repr=False)
    #: (local facets, their owned cell) of the surface rebuilt by :meth:`remove_cells`
    _rebuilt: tuple | None = field(default=None, repr=False)
    #: (n_local,) contact label of every local node (body id, or a piece split off it)
    node_piece: npt.NDArray[np.int64] | None = field(default=None, repr=False)

    @property
    def comm(self) -> MPI.Comm:
        return self.mbm.comm

    @property
    def lam_mu(self) -> tuple[npt.NDArray, npt.NDArray]:
        """Initial Lame constants (``lam``, ``mu`` of each material), tables indexed by ``mat``:
        the stiffness of the stable-step estimate (Eq. 3-5)."""
        return np.array([m.lam for m in self.materials]), np.array([m.mu for m in self.materials])

    def new_vector(self) -> dolfinx.la.Vector:
        """A zeroed ghosted vector of the space (a PETSc vector through ``.petsc_vec``)."""
        return dolfinx.fem.Function(self.V).x

    def bounding_box(self) -> tuple[npt.NDArray, npt.NDArray]:
        """Global (lower, upper) corners of the reference configuration, m."""
        x = self.x0.reshape(-1, 3)
        lo = x.min(axis=0) if len(x) else np.full(3, np.inf)
        hi = x.max(axis=0) if len(x) else np.full(3, -np.inf)
        glo, ghi = np.empty(3), np.empty(3)
        self.comm.Allreduce(np.ascontiguousarray(lo, dtype=np.float64), glo, op=MPI.MIN)
        self.comm.Allreduce(np.ascontiguousarray(hi, dtype=np.float64), ghi, op=MPI.MAX)
        return glo, ghi

    def size(self) -> float:
        """Largest global extent of the model, m."""
        lo, hi = self.bounding_box()
        return float((hi - lo).max())

    def n_global_cells(self) -> int:
        return self.comm.allreduce(len(self.cells))

    def remove_cells(self, removed: npt.NDArray[np.bool_]) -> None:
        """Take the given owned cells out of the model's surface (collective): the exterior
        surface becomes the faces of the remaining cells that no remaining cell shares
        (:func:`~fem_grains.solver.active_surface.exterior_facets`) and every node gets the
        label of its piece (:attr:`node_piece`). The cells' own stress is their material's
        (an eroded ``damage`` cell carries none); the mesh, the mass and the dofs are unchanged.
        """
        from fem_grains.solver.active_surface import exterior_facets, piece_labels

        removed = np.asarray(removed, dtype=bool)
        if removed.shape != (len(self.cells),):
            raise InputError(f"remove_cells: expected a mask of the {len(self.cells)} owned cells, got {removed.shape}")
        self.removed = removed.copy()
        self._rebuilt = exterior_facets(self.mbm.mesh, len(self.cells), removed)
        self.node_piece = piece_labels(self, removed, int(max(self.mbm.body_ids)) + 1)

    def surface_facets(self, bodies: list[int] | None = None) -> tuple[npt.NDArray, npt.NDArray]:
        """(local facets, the owned local cell each bounds) of the exterior surface of the given
        bodies (default all): the facet tags, or the surface rebuilt by :meth:`remove_cells`."""
        if self._rebuilt is None:
            ft = self.mbm.facet_tags
            keep = ft.values >= 0 if bodies is None else np.isin(ft.values, bodies)
            facets = ft.indices[keep]
            mesh = self.mbm.mesh
            mesh.topology.create_connectivity(2, 3)
            f2c = mesh.topology.connectivity(2, 3)
            return facets, f2c.array[f2c.offsets[facets]]
        facets, cells = self._rebuilt
        if bodies is not None:
            keep = np.isin(self.cell_body[cells], bodies)
            facets, cells = facets[keep], cells[keep]
        return facets, cells

    def _surface_vertices(self, bodies: list[int] | None) -> npt.NDArray:
        """(k, 3) local node indices of the exterior triangles of the given bodies (all: None)."""
        mesh = self.mbm.mesh
        mesh.topology.create_connectivity(2, 0)
        f2v = mesh.topology.connectivity(2, 0)
        if self._rebuilt is None:
            ft = self.mbm.facet_tags
            keep = ft.values >= 0 if bodies is None else np.isin(ft.values, bodies)
            facets = ft.indices[keep]
        else:
            facets = self.surface_facets(bodies)[0]
        verts = f2v.array[(f2v.offsets[facets][:, None] + np.arange(3)).ravel()]
        return self._vertex_to_node(verts).reshape(-1, 3)

    def surface_nodes(self, bodies: list[int] | None = None) -> npt.NDArray[np.int32]:
        """Local indices of owned nodes on the exterior surface of the given bodies (default all)."""
        nodes = np.unique(self._surface_vertices(bodies))
        return nodes[nodes < self.n_owned].astype(np.int32)

    def surface_triangles(self, bodies: list[int] | None = None) -> npt.NDArray[np.int32]:
        """(k, 3) local node indices of the exterior triangles of the given bodies."""
        return self._surface_vertices(bodies).astype(np.int32)

    def _vertex_to_node(self, verts: npt.NDArray) -> npt.NDArray:
        return self.v2n[verts]


def build_model(mbm: MultiBodyMesh, materials: dict[int, object]) -> DiscreteModel:
    """Discretise a multi-body mesh: P1 space, reference gradients, lumped mass.

    Parameters
    ----------
    mbm
        The mesh.
    materials
        Body id -> :class:`~fem_grains.solver.materials.Material` (which validated its own
        parameters when it was built). A body without one is an error.

    Raises
    ------
    InputError
        A body without a material or with an object that is not one, an inverted or
        zero-volume cell.
    """
    missing = [int(b) for b in mbm.body_ids if int(b) not in materials]
    if missing:
        raise InputError(f"no material given for body/bodies {missing}")
    unknown = sorted(set(int(k) for k in materials) - set(int(b) for b in mbm.body_ids))
    if unknown:
        raise InputError(f"materials given for bodies {unknown} that are not in the mesh")
    bad = {int(b): type(m).__name__ for b, m in materials.items() if not isinstance(m, Material)}
    if bad:
        raise InputError(f"materials must be fem_grains.solver.materials.Material objects, got {bad} "
                         "(build them with LinearElastic, J2Plastic or material_from_mapping)")
    mesh = mbm.mesh
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1, (3,)))
    imap = V.dofmap.index_map
    n_owned = imap.size_local
    n_local = n_owned + imap.num_ghosts
    n_cells = mesh.topology.index_map(3).size_local
    # a writable copy of the dofmap's rows: a read-only view would save 16 B a cell, but numba's
    # read-only specialisation of the J2 kernel measured 1-4 % slower (issue 19 item 4)
    cells = V.dofmap.list[:n_cells].astype(np.int32)
    x_nodes = V.tabulate_dof_coordinates()[:n_local]
    body_all = mbm.cell_body()
    cell_body = body_all[:n_cells]
    check_cells(x_nodes, cells, cell_body)
    grads, vol = p1_gradients(x_nodes, cells)
    gv = np.ascontiguousarray(grads * vol[:, None, None])
    order = [int(b) for b in mbm.body_ids]
    mats = [materials[b] for b in order]
    mat = np.searchsorted(np.array(order), cell_body).astype(np.int32)

    # Lumped mass: the mass action on a vector of ones (row sums of the consistent mass), which for
    # P1 equals rho V_e / 4 per node; assembled by dolfinx with ghost accumulation.
    Q = dolfinx.fem.functionspace(mesh, ("DG", 0))
    rho = dolfinx.fem.Function(Q)
    rho.x.array[:n_cells] = np.array([m.rho for m in mats])[mat]
    rho.x.scatter_forward()
    v = ufl.TestFunction(V)
    form = dolfinx.fem.form(rho * ufl.inner(ufl.as_vector((1.0, 1.0, 1.0)), v) * ufl.dx)
    mvec = dolfinx.fem.assemble_vector(form)
    mvec.scatter_reverse(dolfinx.la.InsertMode.add)
    mvec.scatter_forward()
    mass = mvec.array.copy()

    # vertex -> dof-node map (P1: one node per vertex)
    mesh.topology.create_connectivity(3, 0)
    verts = mesh.topology.connectivity(3, 0).array.reshape(-1, 4)[:n_cells]
    n_verts = mesh.topology.index_map(0).size_local + mesh.topology.index_map(0).num_ghosts
    v2n = np.full(n_verts, -1, dtype=np.int32)
    v2n[verts.ravel()] = cells.ravel()
    node_body = np.full(n_local, -1, dtype=np.int32)
    node_body[cells.ravel()] = np.repeat(cell_body, 4)

    model = DiscreteModel(
        mbm=mbm, V=V, cells=cells, gv=gv, vol=vol, cell_body=cell_body, mat=mat, materials=mats,
        x0=x_nodes.ravel().copy(), mass=mass, n_owned=n_owned, node_body=node_body, v2n=v2n,
    )
    return model
