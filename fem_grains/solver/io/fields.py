"""Run outputs: fields for ParaView (XDMF), histories and states in HDF5.

HDF5 files are written by rank 0 with h5py from gathered arrays (ordered by the global node
numbering of the P1 space), so that a state written on n ranks can be read on m ranks.
"""

from __future__ import annotations

import os
from pathlib import Path

import fem_grains  # noqa: F401
import dolfinx
import dolfinx.fem
import dolfinx.io
import h5py
import numpy as np
import numpy.typing as npt

from fem_grains.errors import InputError
from fem_grains.solver.materials.invariants import stress_invariants
from fem_grains.solver.model import DiscreteModel


def gather_nodal(model: DiscreteModel, values: npt.NDArray) -> npt.NDArray | None:
    """Gather owned nodal values (n_local*3,) to rank 0 in global node order; None elsewhere."""
    imap = model.V.dofmap.index_map
    glob = imap.local_to_global(np.arange(model.n_owned, dtype=np.int32))
    own = np.asarray(values).reshape(-1, 3)[: model.n_owned]
    parts = model.comm.gather((glob, own), root=0)
    if model.comm.rank != 0:
        return None
    out = np.zeros((imap.size_global, 3))
    for g, o in parts:
        out[g] = o
    return out


def write_state(path: str | Path, model: DiscreteModel, t: float, step: int, u: npt.NDArray, v: npt.NDArray) -> Path:
    """Write displacement and velocity (global node order) to HDF5, atomically (rank 0)."""
    path = Path(path)
    ug, vg = gather_nodal(model, u), gather_nodal(model, v)
    xg = gather_nodal(model, model.x0)
    if model.comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        with h5py.File(tmp, "w") as h:
            h.attrs["t"] = t
            h.attrs["step"] = step
            h["x0"] = xg
            h["u"] = ug
            h["v"] = vg
        os.replace(tmp, path)
    model.comm.barrier()
    return path


def write_history(path: str | Path, columns: dict[str, list[float]], attrs: dict | None = None, comm=None) -> Path:
    """Write a history (name -> series) to HDF5 on rank 0."""
    path = Path(path)
    if comm is None or comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with h5py.File(tmp, "w") as h:
            for k, v in columns.items():
                h[k] = np.asarray(v)
            for k, v in (attrs or {}).items():
                if isinstance(v, (int, float, str, bool, np.floating, np.integer)):
                    h.attrs[k] = v
        os.replace(tmp, path)
    return path


class FieldWriter:
    """Displacement, velocity (P1), stress, von Mises stress and the invariants I1, J2 (cellwise)
    to one XDMF file (ParaView: open it with the Xdmf3 reader).

    Parameters
    ----------
    path
        The ``.xdmf`` file (an ``.h5`` file of the same name holds the data).
    model
        The discrete model.
    append
        Add time steps to an existing file written by a previous writer of the same mesh (a
        resumed run) instead of starting a new one.
    """

    def __init__(self, path: str | Path, model: DiscreteModel, append: bool = False):
        self.model = model
        mesh = model.mbm.mesh
        path = Path(path)
        if append and not path.is_file():
            raise InputError(f"cannot append fields to {path}: the file does not exist")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.file = dolfinx.io.XDMFFile(model.comm, str(path), "a" if append else "w")
        if not append:
            self.file.write_mesh(mesh)
            mesh.topology.create_connectivity(2, 3)
            self.file.write_meshtags(model.mbm.cell_tags, mesh.geometry)
        self.u = dolfinx.fem.Function(model.V, name="displacement")
        self.v = dolfinx.fem.Function(model.V, name="velocity")
        T = dolfinx.fem.functionspace(mesh, ("DG", 0, (6,)))
        S = dolfinx.fem.functionspace(mesh, ("DG", 0))
        self.sigma = dolfinx.fem.Function(T, name="stress_voigt_xx_yy_zz_yz_xz_xy")
        self.vm = dolfinx.fem.Function(S, name="von_mises")
        self.i1 = dolfinx.fem.Function(S, name="I1")
        self.second_invariant = dolfinx.fem.Function(S, name="J2")

    def write(self, t: float, u: npt.NDArray, v: npt.NDArray, sigma: npt.NDArray) -> None:
        """Write the fields at time t (u, v: local dof arrays; sigma: owned cell stresses, Pa, e.g.
        :meth:`~fem_grains.solver.time.ExplicitSolver.cell_stress`, each material's own law)."""
        m = self.model
        self.u.x.array[:] = u
        self.v.x.array[:] = v
        n = len(m.cells)
        self.sigma.x.array[: 6 * n] = sigma.ravel()
        i1, second, vm = stress_invariants(sigma)
        self.vm.x.array[:n] = vm
        self.i1.x.array[:n] = i1
        self.second_invariant.x.array[:n] = second
        for fn in (self.sigma, self.vm, self.i1, self.second_invariant):
            fn.x.scatter_forward()
        for fn in (self.u, self.v, self.sigma, self.vm, self.i1, self.second_invariant):
            self.file.write_function(fn, t)

    def close(self) -> None:
        self.file.close()
