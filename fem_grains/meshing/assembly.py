"""Several bodies in ONE dolfinx mesh: cell tag = body id, facet tag = body id of its surface.

Convention for gmsh models (used by :mod:`fem_grains.meshing.primitives` and
:mod:`fem_grains.meshing.from_labels`): each body is one or more gmsh volumes gathered in a
physical VOLUME group whose tag is the body id (for grains: the label of the image), and its
boundary surfaces in a physical SURFACE group with the same tag. Bodies share no nodes; they
interact only through contact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import fem_grains  # noqa: F401  (MPI before dolfinx)
import dolfinx
import dolfinx.graph
import dolfinx.io
import dolfinx.mesh
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError, check_input_file, one_line, reading


@dataclass
class MultiBodyMesh:
    """One dolfinx mesh holding every deformable body.

    Attributes
    ----------
    mesh
        The dolfinx mesh (tetrahedra, coordinates in metres).
    cell_tags
        Body id of every local cell.
    facet_tags
        Body id of every exterior (surface) facet.
    body_ids
        Sorted ids of all bodies (global, the same on every rank).
    """

    mesh: dolfinx.mesh.Mesh
    cell_tags: dolfinx.mesh.MeshTags
    facet_tags: dolfinx.mesh.MeshTags
    body_ids: npt.NDArray[np.int32]

    @property
    def comm(self) -> MPI.Comm:
        return self.mesh.comm

    def cell_body(self) -> npt.NDArray[np.int32]:
        """Body id of each local cell (owned and ghost), indexed by cell."""
        n = self.mesh.topology.index_map(3).size_local + self.mesh.topology.index_map(3).num_ghosts
        out = np.full(n, -1, dtype=np.int32)
        out[self.cell_tags.indices] = self.cell_tags.values
        return out


#: The partitions :func:`from_arrays` and :func:`read_msh` know.
PARTITIONS = ("graph", "body", "grains")


def _surface_tags(mesh: dolfinx.mesh.Mesh, cell_tags: dolfinx.mesh.MeshTags) -> dolfinx.mesh.MeshTags:
    """Tag every exterior facet with the body id of the cell it bounds."""
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim - 1, tdim)
    facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
    f2c = mesh.topology.connectivity(tdim - 1, tdim)
    body = np.full(mesh.topology.index_map(tdim).size_local + mesh.topology.index_map(tdim).num_ghosts, -1, np.int32)
    body[cell_tags.indices] = cell_tags.values
    first_cell = f2c.array[f2c.offsets[facets]]
    return dolfinx.mesh.meshtags(mesh, tdim - 1, facets.astype(np.int32), body[first_cell])


def _finish(mesh: dolfinx.mesh.Mesh, cell_tags: dolfinx.mesh.MeshTags | None, source: str) -> MultiBodyMesh:
    if mesh.topology.cell_type != dolfinx.mesh.CellType.tetrahedron:
        raise InputError(f"{source}: expected tetrahedra, got {mesh.topology.cell_type.name}")
    n_local = mesh.topology.index_map(3).size_local
    if cell_tags is None or cell_tags.indices.size < n_local:
        n_tagged = 0 if cell_tags is None else cell_tags.indices.size
        raise InputError(
            f"{source}: {n_local - n_tagged} cell(s) belong to no physical volume group; "
            "every body must be a physical volume whose tag is the body id"
        )
    local_ids = np.unique(cell_tags.values)
    all_ids = np.unique(np.concatenate(mesh.comm.allgather(local_ids))).astype(np.int32)
    facet_tags = _surface_tags(mesh, cell_tags)
    mesh.name = "grains"
    cell_tags.name = "body"
    facet_tags.name = "surface"
    return MultiBodyMesh(mesh, cell_tags, facet_tags, all_ids)


def from_arrays(
    comm: MPI.Comm,
    x: npt.ArrayLike,
    cells: npt.ArrayLike,
    cell_body: npt.ArrayLike,
    root: int = 0,
    partition: str = "graph",
) -> MultiBodyMesh:
    """Build the multi-body mesh from node coordinates, tetrahedra and the body id of each cell.

    Only ``root`` needs the data (other ranks may pass empty arrays); the mesh is partitioned
    across ``comm`` by dolfinx's graph partitioner (``partition="graph"``), or whole bodies go
    to ranks (``partition="body"``: bodies in id order, cut into ``comm.size`` blocks of about
    equal cell counts; every contact between blocks then crosses a rank boundary), or whole
    bodies in compact blocks of equal step cost (``partition="grains"``:
    :func:`fem_grains.meshing.partition.grain_partition`, cells plus contact surface; falls
    back to ``"graph"`` when the bodies are too few or too unequal to balance). With the
    graph partition the root first scatters contiguous blocks of its arrays to the ranks
    (:func:`from_local_bodies` takes it from there), so dolfinx never partitions or distributes
    the whole mesh from one rank; the root's extra memory is its input arrays, about 45 bytes
    per cell. Where the ranks can build their own bodies, :func:`from_local_bodies` avoids even
    that.

    Parameters
    ----------
    comm
        Communicator of the mesh.
    x
        (n, 3) node coordinates, m.
    cells
        (m, 4) node indices of each tetrahedron, positively oriented.
    cell_body
        (m,) body id of each cell.
    partition
        ``"graph"``, ``"body"`` or ``"grains"``.
    """
    import basix.ufl
    import ufl

    if partition not in PARTITIONS:
        raise InputError(f"partition must be one of {list(PARTITIONS)}, got {partition!r}")

    if comm.rank == root:
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
        cell_body = np.asarray(cell_body, dtype=np.int32).reshape(-1)
        if cells.shape[0] != cell_body.shape[0]:
            raise InputError(f"{cells.shape[0]} cells but {cell_body.shape[0]} body ids")
        if cells.size and (cells.min() < 0 or cells.max() >= x.shape[0]):
            raise InputError("cells refer to nodes that do not exist")
    else:
        x, cells, cell_body = np.zeros((0, 3)), np.zeros((0, 4), np.int64), np.zeros(0, np.int32)
    if partition == "graph" and comm.size > 1:
        # each rank gets a block of the cells and of the nodes before dolfinx partitions them,
        # so that neither the partitioner nor the distribution runs on one rank's whole mesh
        x, cells, cell_body = _scatter_blocks(comm, root, x, cells, cell_body)
        return from_local_bodies(comm, x, cells, cell_body, node_offset=False)
    domain = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
    partitioner = None
    if partition == "body" and comm.size > 1:
        partitioner = _body_partitioner(cell_body if comm.rank == root else np.zeros(0, np.int32), comm.size)
    elif partition == "grains" and comm.size > 1:
        from fem_grains.meshing.partition import grain_partition

        dest = grain_partition(x, cells, cell_body, comm.size) if comm.rank == root else np.zeros(0, np.int32)
        if comm.bcast(dest is not None, root=root):  # else: too few or unequal bodies, graph partition
            partitioner = _dest_partitioner(dest)
    mesh = dolfinx.mesh.create_mesh(comm, cells, domain, x, partitioner=partitioner)
    # The body id of each local cell, fetched from the root by the cells' original indices.
    original = mesh.topology.original_cell_index
    all_body = comm.bcast(cell_body if comm.rank == root else None, root=root)
    n_local = mesh.topology.index_map(3).size_local
    local = np.arange(n_local, dtype=np.int32)
    tags = dolfinx.mesh.meshtags(mesh, 3, local, all_body[original[:n_local]])
    return _finish(mesh, tags, "arrays")


def from_local_bodies(
    comm: MPI.Comm,
    x: npt.ArrayLike,
    cells: npt.ArrayLike,
    cell_body: npt.ArrayLike,
    node_offset: bool = True,
) -> MultiBodyMesh:
    """Build the multi-body mesh from every rank's own piece, without gathering it anywhere.

    Each rank passes the nodes, tetrahedra and body ids of the bodies it built (for example the
    grains it meshed or read); dolfinx's graph partitioner then distributes the cells (whole
    bodies stay whole: bodies share no cells' faces, so the dual graph has no edge between
    them), and the body id of every cell follows it by a point-to-point lookup of its input
    index. No rank ever holds more than its own piece and dolfinx's share, which is what lets
    the mesh grow with the number of ranks (issue 19 item 4; ``benchmarks/memory.py``).

    Parameters
    ----------
    comm
        Communicator of the mesh (collective).
    x
        (n_r, 3) coordinates of this rank's nodes, m.
    cells
        (m_r, 4) positively oriented tetrahedra of this rank: indices into its own ``x``
        (``node_offset=True``), or global node numbers of the nodes of all ranks in rank order
        (``node_offset=False``).
    cell_body
        (m_r,) body id of each of them. A body's cells and nodes belong to one rank.
    """
    import basix.ufl
    import ufl

    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
    cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 4)
    cell_body = np.ascontiguousarray(cell_body, dtype=np.int32).reshape(-1)
    if cells.shape[0] != cell_body.shape[0]:
        raise InputError(f"{cells.shape[0]} cells but {cell_body.shape[0]} body ids")
    start = (comm.exscan(len(x)) if comm.size > 1 else 0) or 0
    total = comm.allreduce(len(x))
    lo, hi = (0, len(x)) if node_offset else (0, total)
    bad = bool(cells.size and (cells.min() < lo or cells.max() >= hi))
    if comm.allreduce(bad, op=MPI.LOR):
        raise InputError("cells refer to nodes that do not exist")
    if node_offset and start:
        cells = cells + start
    domain = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
    mesh = dolfinx.mesh.create_mesh(comm, cells, domain, x)
    del cells, x
    n_local = mesh.topology.index_map(3).size_local
    body = _fetch_rows(comm, cell_body, mesh.topology.original_cell_index[:n_local])
    tags = dolfinx.mesh.meshtags(mesh, 3, np.arange(n_local, dtype=np.int32), body)
    return _finish(mesh, tags, "arrays")


def _block_counts(n: int, size: int) -> npt.NDArray[np.int64]:
    """Rows of each of ``size`` contiguous blocks of ``n`` rows (the first ``n % size`` get one more)."""
    return np.array([n // size + (1 if r < n % size else 0) for r in range(size)], dtype=np.int64)


def _scatter_blocks(comm: MPI.Comm, root: int, x, cells, cell_body):
    """Contiguous blocks of the root's nodes, cells (global node numbers) and body ids, one per rank."""
    shapes = comm.bcast((len(x), len(cells)) if comm.rank == root else None, root=root)
    out = []
    for arr, n, width, dtype in ((x, shapes[0], 3, np.float64), (cells, shapes[1], 4, np.int64),
                                 (cell_body, shapes[1], 1, np.int32)):
        counts = _block_counts(n, comm.size) * width
        mine = np.empty(int(counts[comm.rank]), dtype=dtype)
        send = [np.ascontiguousarray(arr, dtype=dtype).reshape(-1), counts] if comm.rank == root else None
        comm.Scatterv(send, mine, root=root)
        out.append(mine.reshape(-1, width) if width > 1 else mine)
    return out


def _fetch_rows(comm: MPI.Comm, values: npt.NDArray, index: npt.NDArray) -> npt.NDArray:
    """``values`` of the distributed array (each rank's block in rank order) at global ``index``."""
    index = np.asarray(index, dtype=np.int64)
    if comm.size == 1:
        return values[index]
    starts = np.concatenate([[0], np.cumsum(comm.allgather(len(values)))]).astype(np.int64)
    owner = np.searchsorted(starts, index, side="right") - 1
    order = np.argsort(owner, kind="stable")
    send_n = np.bincount(owner, minlength=comm.size).astype(np.int64)
    recv_n = np.empty(comm.size, dtype=np.int64)
    comm.Alltoall(send_n, recv_n)
    asked = np.empty(int(recv_n.sum()), dtype=np.int64)
    comm.Alltoallv([index[order], send_n], [asked, recv_n])
    answer = np.ascontiguousarray(values[asked - starts[comm.rank]])
    got = np.empty(len(index), dtype=values.dtype)
    comm.Alltoallv([answer, recv_n], [got, send_n])
    out = np.empty_like(got)
    out[order] = got
    return out


def _body_partitioner(cell_body: npt.NDArray, n_parts: int):
    """A dolfinx cell partitioner that sends whole bodies to ranks (blocks of about equal size)."""
    dest = np.zeros(len(cell_body), dtype=np.int32)
    if len(cell_body):
        ids, count = np.unique(cell_body, return_counts=True)
        # rank of a body: where the middle of its cells falls in the cumulative count
        mid = np.cumsum(count) - 0.5 * count
        part = np.minimum((mid / count.sum() * n_parts).astype(np.int32), n_parts - 1)
        dest = part[np.searchsorted(ids, cell_body)]
    return _dest_partitioner(dest)


def _dest_partitioner(dest: npt.NDArray):
    """A dolfinx cell partitioner that sends cell i of the root's input to rank ``dest[i]``."""
    dest = np.asarray(dest, dtype=np.int32)

    def graph_part(comm, nparts, graph, ghosting):
        d = dest if graph.num_nodes == len(dest) else np.zeros(graph.num_nodes, dtype=np.int32)
        return dolfinx.graph.adjacencylist(d, np.arange(len(d) + 1, dtype=np.int32))._cpp_object

    return dolfinx.mesh.create_cell_partitioner(graph_part, dolfinx.mesh.GhostMode.none, 2)


def from_gmsh_model(comm: MPI.Comm = MPI.COMM_WORLD, rank: int = 0, gdim: int = 3) -> MultiBodyMesh:
    """Build the multi-body mesh from the current gmsh model (initialised on ``rank``)."""
    data = dolfinx.io.gmsh.model_to_mesh(__import__("gmsh").model, comm, rank, gdim=gdim)
    return _finish(data.mesh, data.cell_tags, "gmsh model")


def _validate_msh(path: Path) -> None:
    """A non-empty gmsh file that starts with ``$MeshFormat`` (ASCII and binary .msh alike)."""
    check_input_file(path, "mesh")
    with open(path, "rb") as f:
        head = f.read(64).lstrip()
    if not head.startswith(b"$MeshFormat"):
        raise InputError(f"mesh {path}: not a gmsh .msh file (no $MeshFormat header; "
                         f"first bytes {head[:8]!r})")


def read_msh(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD, rank: int = 0,
             partition: str = "graph") -> MultiBodyMesh:
    """Read a multi-body mesh from a gmsh ``.msh`` file (one physical volume per body).

    The file is checked first (:func:`_validate_msh`, on every rank); gmsh parses it with its
    terminal output off, and its error on a truncated or corrupt file becomes an InputError.
    ``partition`` as for :func:`from_arrays`: ``"graph"``, and any partition on one rank, read
    through dolfinx's gmsh reader (a serial run is the same whatever the partition asked); the
    others read the arrays on ``rank`` (:func:`msh_arrays`) and go through :func:`from_arrays`.
    """
    path = Path(path)
    _validate_msh(path)
    if partition not in PARTITIONS:
        raise InputError(f"partition must be one of {list(PARTITIONS)}, got {partition!r}")
    if partition != "graph" and comm.size > 1:
        err, arrays = None, (None, None, None)
        if comm.rank == rank:
            try:
                arrays = msh_arrays(path)
            except InputError as e:
                err = str(e)
        err = comm.bcast(err, root=rank)
        if err:
            raise InputError(err)
        return from_arrays(comm, *arrays, root=rank, partition=partition)
    if comm.rank == rank:
        import gmsh

        if not gmsh.isInitialized():
            gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)  # read_from_msh reuses this session
    try:
        data = dolfinx.io.gmsh.read_from_msh(str(path), comm, rank, gdim=3)
    except Exception as err:  # gmsh raises bare Exceptions on corrupt files
        if comm.rank == rank and gmsh.isInitialized():
            gmsh.finalize()  # read_from_msh leaves it open on an error
        raise InputError(f"mesh {path}: gmsh cannot read it as a multi-body mesh (corrupt, truncated, or "
                         f"without a physical volume per body): {one_line(err)}") from None
    return _finish(data.mesh, data.cell_tags, str(path))


def msh_arrays(path: str | Path) -> tuple[npt.NDArray, npt.NDArray, npt.NDArray]:
    """Node coordinates (m), positively oriented tetrahedra and the body id of each cell of a
    multi-body ``.msh`` file (this process only; nodes in gmsh tag order, those of no
    tetrahedron dropped)."""
    import gmsh

    from fem_grains.meshing.primitives import gmsh_session, orient_positive

    path = Path(path)
    _validate_msh(path)
    with gmsh_session():
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            gmsh.open(str(path))
        except Exception as err:  # gmsh raises bare Exceptions on corrupt files
            raise InputError(f"mesh {path}: gmsh cannot read it (corrupt or truncated): {one_line(err)}") from None
        tags, coords, _ = gmsh.model.mesh.getNodes()
        conn, body = [], []
        for dim, tag in gmsh.model.getPhysicalGroups(3):
            for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
                _, nodes = gmsh.model.mesh.getElementsByType(4, int(ent))
                c = np.asarray(nodes, dtype=np.int64).reshape(-1, 4)
                conn.append(c)
                body.append(np.full(len(c), tag, np.int32))
        gmsh.model.remove()
    if not conn or not sum(len(c) for c in conn):
        raise InputError(f"mesh {path}: no tetrahedra in a physical volume group (one group per body)")
    conn, body = np.concatenate(conn), np.concatenate(body)
    order = np.argsort(tags)
    tags, x_all = np.asarray(tags)[order], coords.reshape(-1, 3)[order]
    used, inverse = np.unique(conn, return_inverse=True)
    cells = inverse.reshape(-1, 4)
    x = x_all[np.searchsorted(tags, used)]
    return x, orient_positive(x, cells), body


def write_msh(path: str | Path, x: npt.ArrayLike, cells: npt.ArrayLike, cell_body: npt.ArrayLike) -> Path:
    """Write a multi-body tetrahedral mesh to gmsh ``.msh`` (4.1) following the module's convention.

    Each body becomes a discrete volume in a physical volume group tagged with its id, its nodes
    shared by no other body; :func:`read_msh` reads the file back.
    """
    import gmsh

    from fem_grains.meshing.primitives import gmsh_session

    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    cell_body = np.asarray(cell_body).reshape(-1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with gmsh_session():
        gmsh.option.setNumber("General.Verbosity", 1)
        gmsh.model.add("bodies")
        next_elem = 1
        for bid in np.unique(cell_body):
            sel = cells[cell_body == bid]
            used = np.unique(sel)
            vol = gmsh.model.addDiscreteEntity(3)
            gmsh.model.mesh.addNodes(3, vol, (used + 1).tolist(), x[used].ravel().tolist())
            tags = np.arange(next_elem, next_elem + len(sel))
            gmsh.model.mesh.addElementsByType(vol, 4, tags.tolist(), (sel + 1).ravel().tolist())
            next_elem += len(sel)
            gmsh.model.addPhysicalGroup(3, [vol], int(bid))
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 1)
        gmsh.write(str(path))
        gmsh.model.remove()
    return path


def write_xdmf(mbm: MultiBodyMesh, path: str | Path) -> Path:
    """Write mesh, cell tags ("body") and facet tags ("surface") to XDMF (+ .h5), for ParaView."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mbm.mesh.topology.create_connectivity(2, 3)
    with dolfinx.io.XDMFFile(mbm.comm, str(path), "w") as xdmf:
        xdmf.write_mesh(mbm.mesh)
        xdmf.write_meshtags(mbm.cell_tags, mbm.mesh.geometry)
        xdmf.write_meshtags(mbm.facet_tags, mbm.mesh.geometry)
    return path


def _validate_xdmf(path: Path) -> None:
    """An XDMF file as :func:`write_xdmf` writes it: XML with an ``Xdmf`` root whose heavy data
    (``file.h5:/dataset``) exist and open (checked with h5py, which keeps the HDF5 library's
    diagnostics off the terminal, before dolfinx reads them)."""
    import xml.etree.ElementTree as ET

    import h5py

    check_input_file(path, "XDMF mesh")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise InputError(f"XDMF mesh {path}: not valid XML, the file is corrupt or truncated "
                         f"({err})") from None
    if root.tag != "Xdmf":
        raise InputError(f"XDMF mesh {path}: the XML root is <{root.tag}>, not <Xdmf>")
    items = [d.text.strip() for d in root.iter("DataItem") if d.get("Format") == "HDF" and d.text]
    if not items:
        raise InputError(f"XDMF mesh {path}: no HDF5 data items (the mesh is not in the file)")
    for item in items:
        name, _, dataset = item.partition(":")
        h5 = path.parent / name
        check_input_file(h5, "XDMF heavy data")
        with reading(h5, "HDF5 file"), h5py.File(h5, "r") as f:
            if dataset not in f:
                raise InputError(f"XDMF mesh {path}: {h5} has no dataset {dataset!r}")


def read_xdmf(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD) -> MultiBodyMesh:
    """Read a mesh written by :func:`write_xdmf` (checked first by :func:`_validate_xdmf`)."""
    path = Path(path)
    _validate_xdmf(path)
    with reading(path, "XDMF mesh"), dolfinx.io.XDMFFile(comm, str(path), "r") as xdmf:
        mesh = xdmf.read_mesh(name="grains")
        cell_tags = xdmf.read_meshtags(mesh, name="body")
    return _finish(mesh, cell_tags, str(path))
