"""Static linear-elastic P1 compliance of a body's contact nodes, for frictionless contact with a
rigid flat (issue 16: "a static solve where that is faster for elastic normal loading").

For elastic, frictionless normal loading the explicit dynamic run (:mod:`fem_grains.solver.time`)
would only approach the static equilibrium; here it is solved directly. The P1 stiffness
``K = sum_e V_e B_e^T D B_e`` (isotropic Hooke, Voigt notation with engineering shears) is
assembled with array operations from :func:`fem_grains.meshing.quality.p1_gradients`, the fixed
nodes' rows and columns removed, and factorised once (Cholesky, MUMPS through PETSc on one
rank). :class:`FlatContactCompliance` is then the operator ``w = C f``: the normal displacement
into the body (along ``-z``) of the contact candidate nodes under normal nodal forces ``f``
(N, pushing along ``-z``), the input of the constrained conjugate-gradient contact solver
:func:`fem_grains.validation.bem_contact.solve_flat_contact` (Polonsky & Keer 1999).
:meth:`FlatContactCompliance.tangential` gives the same for forces and displacements along x or
y at a subset of the nodes (Mindlin's uncoupled tangential problem). SI units.
"""

from __future__ import annotations

import numpy as np

from fem_grains.errors import InputError, check_positive

__all__ = ["FlatContactCompliance", "p1_stiffness"]


def p1_stiffness(x: np.ndarray, cells: np.ndarray, E: float, nu: float):
    """Global P1 elasticity stiffness (scipy CSR, 3 n x 3 n; dof ``3 i + k``), N/m."""
    import scipy.sparse as sp

    from fem_grains.meshing.quality import p1_gradients

    grads, vol = p1_gradients(x, cells)
    if np.any(vol <= 0):
        raise InputError(f"p1_stiffness: {int(np.sum(vol <= 0))} inverted or flat cells")
    m = len(cells)
    B = np.zeros((m, 6, 12))
    gx, gy, gz = grads[:, :, 0], grads[:, :, 1], grads[:, :, 2]
    B[:, 0, 0::3], B[:, 1, 1::3], B[:, 2, 2::3] = gx, gy, gz
    B[:, 3, 0::3], B[:, 3, 1::3] = gy, gx  # gamma_xy
    B[:, 4, 1::3], B[:, 4, 2::3] = gz, gy  # gamma_yz
    B[:, 5, 0::3], B[:, 5, 2::3] = gz, gx  # gamma_xz
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[[0, 1, 2], [0, 1, 2]] += 2 * mu
    D[[3, 4, 5], [3, 4, 5]] = mu
    ke = np.einsum("m,mai,ab,mbj->mij", vol, B, D, B, optimize=True)
    dofs = (3 * cells[:, :, None] + np.arange(3)[None, None, :]).reshape(m, 12)
    rows = np.repeat(dofs, 12, axis=1).ravel()
    cols = np.tile(dofs, (1, 12)).ravel()
    n = 3 * len(x)
    return sp.coo_matrix((ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()


class FlatContactCompliance:
    """``w = C f`` for the candidate nodes of a body clamped at ``fixed`` nodes (all three
    components), under normal forces along ``-z`` (see the module docstring).

    Parameters
    ----------
    x, cells
        Mesh (m).
    E, nu
        Young's modulus (Pa), Poisson's ratio.
    fixed
        Indices of the clamped nodes.
    candidates
        Indices of the contact candidate nodes.
    """

    def __init__(self, x, cells, E: float, nu: float, fixed, candidates):
        from mpi4py import MPI  # noqa: F401  (PETSc needs MPI initialised)
        from petsc4py import PETSc

        check_positive(E, "E (Pa)", "FlatContactCompliance")
        if not -1.0 < nu < 0.5:
            raise InputError(f"FlatContactCompliance: nu must be in (-1, 0.5), got {nu}")
        n = len(x)
        fixed = np.asarray(fixed, dtype=np.int64)
        if fixed.size == 0:
            raise InputError("FlatContactCompliance: no clamped nodes: the body is free to move")
        K = p1_stiffness(np.asarray(x, float), np.asarray(cells, np.int64), E, nu)
        free_dof = np.ones(3 * n, dtype=bool)
        free_dof[(3 * fixed[:, None] + np.arange(3)).ravel()] = False
        self._free = np.flatnonzero(free_dof)
        where = np.full(3 * n, -1, dtype=np.int64)
        where[self._free] = np.arange(self._free.size)
        self.candidates = np.asarray(candidates, dtype=np.int64)
        self._zdof = where[3 * self.candidates + 2]
        if np.any(self._zdof < 0):
            raise InputError("FlatContactCompliance: a contact candidate node is clamped")
        Kf = K[self._free][:, self._free].tocsr()
        Kf.sort_indices()
        self.n_dofs = Kf.shape[0]
        self._mat = PETSc.Mat().createAIJ(size=Kf.shape, csr=(Kf.indptr.astype(PETSc.IntType),
                                                              Kf.indices.astype(PETSc.IntType), Kf.data),
                                          comm=PETSc.COMM_SELF)
        self._mat.setOption(PETSc.Mat.Option.SPD, True)
        ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        ksp.setOperators(self._mat)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("cholesky")
        pc.setFactorSolverType("mumps")
        ksp.setUp()
        self._ksp = ksp
        self._b, self._u = self._mat.createVecs()
        self.n_solves = 0

    def displacement_free(self, f: np.ndarray) -> np.ndarray:
        """The free dofs' displacements (m) under the candidate forces ``f`` (N, along -z)."""
        b = self._b.getArray()
        b[:] = 0.0
        b[self._zdof] = -np.asarray(f, dtype=float)
        self._ksp.solve(self._b, self._u)
        self.n_solves += 1
        return self._u.getArray().copy()

    def displacement(self, f: np.ndarray, n_nodes: int) -> np.ndarray:
        """All nodes' displacements (n_nodes, 3) in m (zero at the clamped nodes)."""
        u = np.zeros(3 * n_nodes)
        u[self._free] = self.displacement_free(f)
        return u.reshape(n_nodes, 3)

    def __call__(self, f: np.ndarray) -> np.ndarray:
        return -self.displacement_free(f)[self._zdof]

    def tangential(self, subset: np.ndarray, component: int = 0):
        """``u = op(q)``: displacements along ``component`` (0: x, 1: y) of the candidate nodes
        ``subset`` (indices into ``candidates``) under forces ``q`` (N) along the same axis at
        those nodes (the uncoupled tangential compliance of Mindlin's problem)."""
        dof = self._free_index(3 * self.candidates[np.asarray(subset)] + int(component))

        def op(q: np.ndarray) -> np.ndarray:
            b = self._b.getArray()
            b[:] = 0.0
            b[dof] = np.asarray(q, dtype=float)
            self._ksp.solve(self._b, self._u)
            self.n_solves += 1
            return self._u.getArray()[dof].copy()

        return op

    def _free_index(self, dofs: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self._free, dofs)
        if np.any(idx >= self._free.size) or np.any(self._free[np.minimum(idx, self._free.size - 1)] != dofs):
            raise InputError("FlatContactCompliance: a requested dof is clamped")
        return idx

    def close(self) -> None:
        self._ksp.destroy()
        self._mat.destroy()
