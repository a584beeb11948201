"""The solver's J2 kernel (elastic-predictor fast path, FMA licence) against the full return map.

:func:`fem_grains.solver.materials.j2.internal_force_j2` checks the trial stress against the
current yield stress and leaves the state of an elastic cell untouched; it is compiled with
fused multiply-adds. :meth:`J2Plastic.stress` runs the return map of every point without that
licence. On random states, half of them yielding (some across the hardening curve's kink), the
two must agree to round-off: the state, the nodal forces and the energies.
"""

import numpy as np

import fem_grains  # noqa: F401
from fem_grains.solver.kernels import cell_strain
from fem_grains.solver.materials import J2Plastic
from fem_grains.solver.materials.j2 import internal_force_j2

# ch. 3.3.1 grains: 10 MPa hardening to 110 MPa at 0.05, then perfectly plastic
GRAIN = J2Plastic(100e9, 0.15, 2650.0, ([0.0, 0.05], [10e6, 110e6]))
# Round-off bound: the return map's increments are smooth functions of the trial strain with
# O(1) condition numbers away from the yield surface (d_alpha = (q - sigma_y) / (3 mu + H) loses
# at most q / (q - sigma_y) digits; the random trial states sit >= 1e-3 away in relative terms,
# so ~1e-13 relative), times a margin of 10 for another CPU's libm.
RTOL = 1e-11


def random_cells(rng, n):
    """n independent tetrahedra (4 nodes each) with random shapes and their V dN_a/dx."""
    x = rng.uniform(0.0, 1e-4, size=(4 * n, 3))
    cells = np.arange(4 * n, dtype=np.int32).reshape(n, 4)
    xc = x[cells]
    J = (xc[:, 1:] - xc[:, :1]).transpose(0, 2, 1)
    det = np.linalg.det(J)
    cells[det < 0] = cells[det < 0][:, [1, 0, 2, 3]]  # positive orientation
    xc = x[cells]
    J = (xc[:, 1:] - xc[:, :1]).transpose(0, 2, 1)
    vol = np.linalg.det(J) / 6.0
    Jinv = np.linalg.inv(J)
    g = np.empty((n, 4, 3))
    g[:, 1:] = Jinv
    g[:, 0] = -Jinv.sum(axis=1)
    keep = vol > 1e-3 * np.median(vol)  # no slivers (they only test conditioning of inv)
    return x, cells[keep], np.ascontiguousarray(g[keep] * vol[keep, None, None]), vol[keep]


def test_kernel_matches_full_return_map_on_random_states():
    rng = np.random.default_rng(7)
    x0, cells, gv, vol = random_cells(rng, 4000)
    n = len(cells)
    inv_vol = 1.0 / vol
    # each cell strained homogeneously by its own random symmetric tensor, 3e-5 .. 3e-3
    E = rng.standard_normal((n, 3, 3)) * 10.0 ** rng.uniform(-4.5, -2.5, size=(n, 1, 1))
    E = 0.5 * (E + E.transpose(0, 2, 1))
    u = np.zeros(x0.size)
    u.reshape(-1, 3)[cells] = np.einsum("cij,caj->cai", E, x0[cells])
    eps = np.empty((n, 6))
    cell_strain(cells, gv, inv_vol, u, eps)
    st = GRAIN.new_state(n)
    # random history: plastic strain of the size of the strain, alpha on both sides of the kink
    st.eps_p[:] = eps * rng.uniform(0.0, 1.2, size=(n, 1))
    st.eps_p[:, :3] -= st.eps_p[:, :3].mean(axis=1, keepdims=True)  # deviatoric
    st.alpha[:] = rng.uniform(0.0, 0.08, size=n)
    st.w_plastic[:] = rng.uniform(0.0, 1e6, size=n)
    ref = st.copy()
    f = np.zeros_like(u)
    e_rec, w_pl = internal_force_j2(cells, gv, inv_vol, vol, st.eps_p, st.alpha, st.w_plastic,
                                    *GRAIN.kernel_args, u, f)
    sigma = GRAIN.stress(eps, ref)  # full return map, point by point
    n_plastic = GRAIN.last_n_plastic
    assert 0.2 * n < n_plastic < 0.8 * n, n_plastic  # both branches exercised
    x = eps - ref.eps_p  # final elastic strain of the reference
    scale = np.abs(eps).max(axis=1) + np.abs(ref.eps_p).max(axis=1)
    assert np.all(np.abs(st.eps_p - ref.eps_p) <= RTOL * scale[:, None])
    assert np.all(np.abs(st.alpha - ref.alpha) <= RTOL * (ref.alpha + scale))
    sy_max = 110e6
    assert np.all(np.abs(st.w_plastic - ref.w_plastic) <= RTOL * (ref.w_plastic + sy_max * scale))
    # forces: f_a = -sigma . V dN_a, summed per node (each node in one cell here)
    s = sigma
    S = np.stack([np.stack([s[:, 0], s[:, 5], s[:, 4]], 1), np.stack([s[:, 5], s[:, 1], s[:, 3]], 1),
                  np.stack([s[:, 4], s[:, 3], s[:, 2]], 1)], 1)  # (n, 3, 3)
    f_ref = np.zeros((len(u) // 3, 3))
    np.add.at(f_ref, cells.ravel(), -np.einsum("cij,caj->cai", S, gv).reshape(-1, 3))
    f_scale = np.abs(S).max(axis=(1, 2))[:, None] * np.abs(gv).max(axis=(1, 2))[:, None]
    err = np.abs(f.reshape(-1, 3)[cells] - f_ref[cells]).max(axis=2)
    assert np.all(err <= RTOL * f_scale)
    e_ref = 0.5 * np.sum(vol * (np.sum(s[:, :3] * x[:, :3], axis=1) + 2.0 * np.sum(s[:, 3:] * x[:, 3:], axis=1)))
    assert abs(e_rec - e_ref) <= RTOL * abs(e_ref)
    assert abs(w_pl - np.sum(vol * ref.w_plastic)) <= RTOL * np.sum(vol * ref.w_plastic)


def test_fast_path_leaves_elastic_state_untouched():
    rng = np.random.default_rng(3)
    _, cells, gv, vol = random_cells(rng, 500)
    n = len(cells)
    u = rng.standard_normal(4 * len(gv) * 3) * 1e-12  # strains ~ 1e-8
    st = GRAIN.new_state(n)
    # plastic strains ~ 1e-5 (von Mises stress of the trial state ~ 3 MPa < 10 MPa): elastic
    st.eps_p[:] = rng.standard_normal((n, 6)) * 1e-5
    st.eps_p[:, :3] -= st.eps_p[:, :3].mean(axis=1, keepdims=True)
    st.alpha[:] = rng.uniform(0.0, 0.08, size=n)
    st.w_plastic[:] = rng.uniform(0.0, 1e6, size=n)
    before = st.copy()
    f = np.zeros_like(u)
    internal_force_j2(cells, gv, 1.0 / vol, vol, st.eps_p, st.alpha, st.w_plastic, *GRAIN.kernel_args, u, f)
    for name in st.names:  # bitwise: increments are not even added
        assert np.array_equal(getattr(st, name), getattr(before, name)), name
