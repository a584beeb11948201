"""The compiled internal-force kernel against dolfinx's own assembly and the patch test."""

import fem_grains  # noqa: F401
import dolfinx
import dolfinx.fem
import dolfinx.la
import numpy as np
import ufl

from fem_grains.solver.kernels import cell_strain
from fem_grains.solver.materials import LinearElastic, internal_force_elastic
from fem_grains.solver import build_model

E, NU, RHO = 63e9, 0.22, 2500.0


def _model(mbm):
    return build_model(mbm, {1: LinearElastic(E, NU, RHO)})


def test_kernel_matches_dolfinx_assembly(box_mbm):
    """Same P1 weak form int sigma(u) : eps(v) dx: equal to round-off (1e-12 of the force scale)."""
    m = _model(box_mbm)
    u = dolfinx.fem.Function(m.V)
    rng = np.random.default_rng(0)
    u.x.array[:] = rng.standard_normal(u.x.array.shape) * 1e-6
    u.x.scatter_forward()
    f = m.new_vector()
    lam, mu = m.lam_mu
    internal_force_elastic(m.cells, m.gv, 1 / m.vol, m.mat, lam, mu, u.x.array, f.array)
    f.scatter_reverse(dolfinx.la.InsertMode.add)
    v = ufl.TestFunction(m.V)
    eps = lambda w: ufl.sym(ufl.grad(w))  # noqa: E731
    sig = lam[0] * ufl.tr(eps(u)) * ufl.Identity(3) + 2 * mu[0] * eps(u)
    b = dolfinx.fem.assemble_vector(dolfinx.fem.form(ufl.inner(sig, eps(v)) * ufl.dx))
    b.scatter_reverse(dolfinx.la.InsertMode.add)
    own = slice(0, 3 * m.n_owned)
    scale = np.abs(b.array[own]).max()
    assert np.allclose(-f.array[own], b.array[own], rtol=0, atol=1e-12 * scale)


def test_patch_linear_field(box_mbm):
    """A linear displacement gives the exact uniform strain in every cell and zero force at
    interior nodes (P1 passes the patch test exactly, so only round-off remains)."""
    m = _model(box_mbm)
    A = np.array([[1.0, 2.0, 0.5], [0.3, -1.0, 0.2], [0.0, 0.7, 2.0]]) * 1e-4
    x = m.x0.reshape(-1, 3)
    u = (x @ A.T).ravel()
    eps = np.empty((len(m.cells), 6))
    cell_strain(m.cells, m.gv, 1 / m.vol, u, eps)
    S = 0.5 * (A + A.T)
    expect = np.array([S[0, 0], S[1, 1], S[2, 2], S[1, 2], S[0, 2], S[0, 1]])
    assert np.allclose(eps, expect, rtol=0, atol=1e-12 * np.abs(A).max())
    f = m.new_vector()
    lam, mu = m.lam_mu
    energy = internal_force_elastic(m.cells, m.gv, 1 / m.vol, m.mat, lam, mu, u, f.array)
    f.scatter_reverse(dolfinx.la.InsertMode.add)
    size = np.ptp(x, axis=0).max()
    interior = np.all((x > 1e-9 * size) & (x < size * (1 - 1e-9)), axis=1)[: m.n_owned]
    fo = f.array[: 3 * m.n_owned].reshape(-1, 3)
    sigma = lam[0] * np.trace(S) * np.eye(3) + 2 * mu[0] * S
    f_scale = np.abs(sigma).max() * size**2
    assert np.abs(fo[interior]).max() < 1e-10 * f_scale
    vol = m.comm.allreduce(m.vol.sum())
    assert np.isclose(m.comm.allreduce(energy), 0.5 * np.sum(sigma * S) * vol, rtol=1e-12)
