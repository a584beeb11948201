"""The membrane's bending stiffness (solver/boundaries/membrane_bending.py): the plate's energy of
a cylindrical bend, objectivity, forces = -grad energy, a bending-free curved reference, the
ledger, the critical step, the reference reset and bad input."""

import math

import numpy as np
import pytest

from fem_grains.errors import InputError
from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.solver.boundaries.membrane import Membrane
from fem_grains.solver.boundaries.membrane_bending import HingeBending, bending_rigidity, dihedral_angles, hinges_of

R = 1.0e-3


def _rotation(angle, axis):
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def _shell(n_theta=12, n_gaps=6, **kw):
    h = 2 * math.pi * R / n_theta
    surf = cylinder_surface(R, n_gaps * 0.5 * math.sqrt(3) * h, h)
    args = dict(thickness=0.3e-3, E=17e6, nu=0.49, rho=930.0, bending=True)
    args.update(kw)
    return Membrane(surf, **args)


def _wrap_error(n_theta):
    """Relative error of the bending energy per unit area of a sheet whose rest state is flat
    (theta0 = 0), bent onto the cylinder of radius R, against the plate's D / (2 R^2).

    The membrane's own mesh (near-equilateral, ring edges along the hoop) on a closed cylinder;
    the rims carry no hinges, so that their boundary layer cancels in the difference of two
    cylinders of 4 and 8 ring spacings (the same n_theta and spacing): the energy and area of 4
    interior bands, exactly periodic."""
    h = 2 * math.pi * R / n_theta
    dz = 0.5 * math.sqrt(3) * h
    W, A = [], []
    for n_gaps in (4, 8):
        s = cylinder_surface(R, n_gaps * dz, h)
        assert s.n_theta == n_theta and s.n_rings == n_gaps + 1
        hb = HingeBending(s.x, s.triangles, 1.0)
        hb.theta0 = np.zeros(hb.n_hinges)  # a flat sheet's rest angles
        W.append(hb.energy(s.x))
        p = s.x[s.triangles]
        A.append(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())
    return (W[1] - W[0]) / (A[1] - A[0]) / (0.5 / R ** 2) - 1.0, h / R


def test_cylindrical_bend_has_the_plate_energy_to_second_order():
    # module docstring: a ring edge kinks by h / (2 sqrt 3 R), a diagonal by h / (sqrt 3 R), to
    # relative O((h/R)^2) (the chords' sag), so W = D A / (2 R^2) (1 + c (h/R)^2); measured
    # c = 0.0255 (n_theta 12 to 96): the bound 0.05 (h/R)^2 is twice it, and halving h must cut
    # the error by 4 (second order: 3.5-4.5 allows the next term)
    e1, a1 = _wrap_error(24)
    e2, a2 = _wrap_error(48)
    assert abs(e1) < 0.05 * a1 ** 2 and abs(e2) < 0.05 * a2 ** 2
    assert 3.5 < e1 / e2 < 4.5
    # a wrong constant (Grinspun's k_B = D / 2 instead of D / 6) would be 3 x: not within it
    assert abs(e1) < 0.01


def test_rigid_motion_gives_no_energy_and_no_force_and_a_bent_state_is_objective():
    mem = _shell()
    hb = mem.bending
    Q = _rotation(1.1, (1.0, 2.0, 0.5))
    shift = np.array([3e-4, -2e-4, 5e-4])
    x = mem.x0 @ Q.T + shift
    f = np.zeros_like(x)
    e = hb.add_forces(x, f)
    # scale: the force the reference curvature would give if its rest angles were flat
    f_scale = np.max(2.0 * hb.k * np.abs(hb.theta0)) / mem.surface.element_size
    # round-off: the angles to 1e-16 rad of theta0 ~ 0.3 rad, amplified by nothing else
    assert abs(e) < 1e-24 and np.abs(f).max() < 1e-10 * f_scale
    # a bent state: the energy does not change and the forces turn with the body
    rng = np.random.default_rng(1)
    y = mem.x0 + 0.1 * mem.surface.element_size * rng.standard_normal(mem.x0.shape)
    fy, fq = np.zeros_like(y), np.zeros_like(y)
    ey = hb.add_forces(y, fy)
    eq = hb.add_forces(y @ Q.T + shift, fq)
    assert ey > 0 and eq == pytest.approx(ey, rel=1e-10)
    assert np.abs(fq - fy @ Q.T).max() < 1e-9 * np.abs(fy).max()
    # and the forces sum to zero (force and moment), as a rigid-motion-free energy's must
    assert np.abs(fy.sum(axis=0)).max() < 1e-10 * np.abs(fy).max()
    assert np.abs(np.cross(y, fy).sum(axis=0)).max() < 1e-10 * np.abs(fy).max() * R


def test_forces_are_minus_the_energy_gradient():
    mem = _shell(n_theta=10, n_gaps=3)
    hb = mem.bending
    rng = np.random.default_rng(2)
    h = mem.surface.element_size
    x = mem.x0 + 0.15 * h * rng.standard_normal(mem.x0.shape)
    f = np.zeros_like(x)
    hb.add_forces(x, f)
    eps = 1e-4 * h
    # central differences: truncation (eps / h)^2 ~ 1e-8 of the force, round-off
    # 1e-16 W / eps ~ 1e-12 of it (W ~ f h): 1e-6 of the largest force bounds both
    for i, c in rng.integers(0, [mem.n, 3], size=(25, 2)):
        xp, xm = x.copy(), x.copy()
        xp[i, c] += eps
        xm[i, c] -= eps
        de = (hb.energy(xp) - hb.energy(xm)) / (2 * eps)
        assert f[i, c] == pytest.approx(-de, abs=1e-6 * np.abs(f).max())


def test_curved_reference_is_stress_free_and_the_shell_keeps_its_ledger():
    mem = _shell()
    mem.compute_forces(0.0)
    hb = mem.bending
    f_scale = np.max(2.0 * hb.k * np.abs(hb.theta0)) / mem.surface.element_size
    assert abs(mem.strain_energy) < 1e-24 and np.abs(mem.f).max() < 1e-10 * f_scale
    # a flat rest state would not be: the cylinder's own bend, D A / (2 R^2) to O((h/R)^2)
    theta0 = hb.theta0.copy()
    hb.theta0 = np.zeros(hb.n_hinges)
    D = bending_rigidity(mem.E, mem.thickness, mem.nu)
    assert hb.energy(mem.x0) > 0.5 * D * mem.a0.sum() / R ** 2 * 0.9
    hb.theta0 = theta0
    # free vibration of the shell alone (no damping, rims held): the leapfrog's energy
    # U^n + (K^(n-1/2) + K^(n+1/2)) / 2 (close_step's kinetic is that of the half-step velocity)
    # with U the strain energy, bending included, is constant to O((omega dt)^2), 0.5 % at a
    # tenth of the critical step; the bending energy takes a good share of it, so a ledger
    # without it would swing by that share
    rng = np.random.default_rng(4)
    mem.v[:] = 0.5 * rng.standard_normal(mem.v.shape) * mem.free.reshape(-1, 3)
    dt = 0.1 * mem.stable_time_step()
    kin, strain, bend = [], [], []
    for _ in range(300):
        mem.advance(dt, np.zeros(3), np.zeros(3))
        mem.compute_forces(0.0)
        mem.close_step()
        kin.append(mem.kinetic)
        strain.append(mem.strain_energy)
        bend.append(hb.energy(mem.x))
    kin, strain = np.array(kin), np.array(strain)
    total = strain[:-1] + 0.5 * (kin[:-1] + kin[1:])
    assert max(bend) > 0.1 * total.mean()
    assert (total.max() - total.min()) < 0.01 * total.mean()


def test_critical_step_includes_the_bending_stiffness():
    # a thick shell on a fine mesh (t / h = 3): the hinges stiffen the highest mode
    mem = _shell(n_theta=10, n_gaps=3, thickness=1.2e-3)
    plain = _shell(n_theta=10, n_gaps=3, thickness=1.2e-3, bending=False)
    dt = mem.stable_time_step(iterations=2000)
    # the exact critical step: the stiffness at the reference by central differences of the
    # forces (the hinge energy is quadratic in the angles at rest: its Hessian is exact to
    # (eps / h)^2), M^-1 K over the free dofs, 2 / sqrt(lambda_max)
    free = np.flatnonzero(mem.free)
    x0 = mem.x0.reshape(-1)
    eps = 1e-7 * mem.surface.element_size
    K = np.zeros((len(free), len(free)))

    def force(x):
        mem.u[:] = (x - x0).reshape(-1, 3)
        mem.compute_forces(0.0)
        return mem.f.reshape(-1)[free].copy()

    for j, d in enumerate(free):
        xp, xm = x0.copy(), x0.copy()
        xp[d] += eps
        xm[d] -= eps
        K[:, j] = -(force(xp) - force(xm)) / (2 * eps)
    mem.u[:] = 0.0
    m = mem.mass[free]
    lam = np.linalg.eigvalsh(0.5 * (K + K.T) / np.sqrt(np.outer(m, m))).max()
    dt_exact = 2.0 / math.sqrt(lam)
    # the power iteration's estimate is guarded (never above), and converged to 5 %
    assert 0.95 * dt_exact < dt <= dt_exact * (1 + 1e-6)
    # and the bending made it shorter than the membrane's alone
    assert dt < 0.97 * plain.stable_time_step(iterations=2000)


def test_set_reference_resets_the_rest_angles():
    mem = _shell()
    rng = np.random.default_rng(6)
    x = mem.x0 + 0.05 * mem.surface.element_size * rng.standard_normal(mem.x0.shape)
    mem.u[:] = x - mem.x0
    mem.compute_forces(0.0)
    bent = mem.strain_energy
    assert mem.bending.energy(x) > 0.05 * bent  # measured 9 %: the hinges take part
    released = mem.set_reference(x)
    assert released == pytest.approx(bent, rel=1e-9)
    assert np.abs(mem.bending.theta0 - dihedral_angles(x, mem.bending.hinges)).max() == 0.0
    mem.compute_forces(0.0)
    assert abs(mem.strain_energy) < 1e-12 * bent


def test_hinges_of_the_cylinder_and_of_bad_surfaces():
    s = cylinder_surface(R, 2e-3, 0.5e-3)
    hinges, faces = hinges_of(s.triangles)
    # every edge but the two rims' is interior: E = 3 T / 2 - rim edges / 2
    n_edges = (3 * len(s.triangles) + 2 * s.n_theta) // 2
    assert len(hinges) == n_edges - 2 * s.n_theta
    # a diagonal edge is convex (> 0 with outward normals); a ring edge, a chord inside the
    # cylinder with both its triangles rising outward from it, a valley (< 0)
    theta = dihedral_angles(s.x, hinges)
    on_ring = hinges[:, 0] // s.n_theta == hinges[:, 1] // s.n_theta
    assert np.all(theta[~on_ring] > 0) and np.all(theta[on_ring] < 0)
    with pytest.raises(InputError, match="more than two"):
        hinges_of(np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    with pytest.raises(InputError, match="orientation"):
        hinges_of(np.array([[0, 1, 2], [0, 1, 3]]))


@pytest.mark.parametrize("kw, word", [({"bending": "yes"}, "bending"), ({"bending": 1}, "bending")])
def test_bad_bending_input(kw, word):
    with pytest.raises(InputError, match=word):
        _shell(**kw)
    with pytest.raises(InputError, match="rigidity"):
        HingeBending(np.zeros((3, 3)) + np.eye(3), np.array([[0, 1, 2]]), 0.0)


def _reference_forces(x, hb):
    """The hinge energy and forces in extended precision (numpy longdouble) by the atan2 form of
    the module docstring (theta = atan2((n1 x n2) . e / |e|, n1 . n2), d = theta - theta0
    wrapped): the oracle of the compiled kernel. Also returns, per hinge, the force scale
    2 k |grad theta| (the largest of its four nodal gradients) and d."""
    ld = np.longdouble
    X = x.astype(ld)
    i0, i1, i2, i3 = hb.hinges.T
    e, a, b = X[i1] - X[i0], X[i2] - X[i0], X[i3] - X[i0]
    n1, n2 = np.cross(e, a), np.cross(b, e)
    le2 = np.sum(e * e, axis=1)
    le = np.sqrt(le2)
    theta = np.arctan2(np.sum(np.cross(n1, n2) * e, axis=1) / le, np.sum(n1 * n2, axis=1))
    d = theta - hb.theta0.astype(ld)
    d = np.where(d > np.pi, d - 2 * np.pi, np.where(d < -np.pi, d + 2 * np.pi, d))
    k = hb.k.astype(ld)
    g2 = (le / np.sum(n1 * n1, axis=1))[:, None] * n1
    g3 = (le / np.sum(n2 * n2, axis=1))[:, None] * n2
    s2 = (np.sum(a * e, axis=1) / le2)[:, None]
    s3 = (np.sum(b * e, axis=1) / le2)[:, None]
    c = (2 * k * d)[:, None]
    parts = (c * g2, c * g3, -c * ((1 - s2) * g2 + (1 - s3) * g3), -c * (s2 * g2 + s3 * g3))
    f = np.zeros(x.shape, dtype=ld)
    for idx, p in zip((i2, i3, i0, i1), parts):
        np.add.at(f, idx, p)
    grads = (g2, g3, (1 - s2) * g2 + (1 - s3) * g3, s2 * g2 + s3 * g3)
    scale = 2 * k * np.max([np.linalg.norm(g.astype(float), axis=1) for g in grads], axis=0)
    return float(np.sum(k * d * d)), f, scale.astype(float), d.astype(float)


def _roundoff_bound(hb, scale, d, n):
    """Per-node bound of the kernel's round-off against the oracle. The positions are exact
    doubles, so the edges are exact to eps, the normals and their dot and triple products to a
    few eps of their magnitudes on well-shaped triangles, and the angle's offset d (from the
    sine and cosine of theta and theta0, or theta - theta0) to c eps absolute, independent of d;
    a hinge's force 2 k d grad(theta) is then off by 2 k |grad theta| c eps (1 + |d|). c = 16
    covers ~15 rounded operations of eps / 2 on magnitudes up to twice the results (the
    triangles' angles >= 30 degrees here; measured: 0.2-7 % of the bound); each node sums the bounds of its hinges."""
    per_hinge = 16 * np.finfo(float).eps * scale * (1 + np.abs(d))
    bound = np.zeros(n)
    for col in range(4):
        np.add.at(bound, hb.hinges[:, col], per_hinge)
    return bound


@pytest.mark.parametrize("noise, series", [(0.004, True), (0.6, False)])
def test_the_kernel_without_atan2_gives_the_atan2_forces_to_round_off(noise, series):
    # small offsets from rest (0.004 h of noise; the scene's |d| <= 0.004 rad): every hinge on the series; a
    # crumpled sheet (0.6 h of noise): many hinges beyond 7.1 degrees take atan2
    mem = _shell(n_theta=16, n_gaps=8)
    hb = mem.bending
    rng = np.random.default_rng(11)
    x = mem.x0 + noise * mem.surface.element_size * rng.standard_normal(mem.x0.shape)
    f = np.zeros_like(x)
    e = hb.add_forces(x, f)
    e_ref, f_ref, scale, d = _reference_forces(x, hb)
    if series:
        assert hb.n_atan2 == 0 and np.abs(d).max() < math.atan(0.125)
    else:
        # the hinges beyond the series' range (one either way: the range's edge in round-off)
        assert 0 < hb.n_atan2 < hb.n_hinges
        assert abs(hb.n_atan2 - np.count_nonzero(np.abs(d) >= math.atan(0.125))) <= 1
    bound = _roundoff_bound(hb, scale, d, mem.n)
    err = np.abs(f - f_ref.astype(float)).max(axis=1)
    assert np.all(err <= bound), float(np.max(err / bound))
    # the energy: dW = 2 k d dd summed, the same c eps
    eps = np.finfo(float).eps
    tol_e = 16 * eps * float(np.sum(2 * hb.k * np.abs(d) * (1 + np.abs(d)))) + 4 * eps * e_ref
    assert abs(e - e_ref) <= tol_e
    # and the bound is round-off, not slack: an error of 1e-12 rad in every angle breaks it
    hb2 = HingeBending(mem.x0, mem.tri, hb.rigidity)
    hb2.theta0 = hb.theta0 + 1e-12
    f2 = np.zeros_like(x)
    hb2.add_forces(x, f2)
    assert np.any(np.abs(f2 - f_ref.astype(float)).max(axis=1) > bound)


def test_the_series_angle_is_atan2_to_two_ulps_and_nan_stays_nan():
    from fem_grains.solver.boundaries.membrane_bending import _angle_of

    # across the series' range |s| < c / 8 and just beyond it (atan2 there), both signs,
    # several magnitudes of c (the kernel's S and C carry |e|^3 |n|^2 scales)
    ts = np.concatenate([np.linspace(-0.1249999, 0.1249999, 2001), [1e-300, -1e-20, 0.0, 0.125, -0.13, 0.5]])
    for c in (1.0, 3.7e-17, 2.2e5):
        for t in ts:
            got, slow = _angle_of(t * c, c)
            want = math.atan2(t * c, c)
            assert slow == (abs(t * c) >= 0.125 * c)
            assert abs(got - want) <= 2 * math.ulp(want) + 1e-300, (t, c)
    # the other half-plane and the origin: atan2 itself
    got, slow = _angle_of(0.3, -1.0)  # numba's libm atan2 against Python's: within an ulp
    assert slow and abs(got - math.atan2(0.3, -1.0)) <= math.ulp(got)
    assert _angle_of(0.0, 0.0) == (0.0, True)
    got, _ = _angle_of(float("nan"), 1.0)
    assert math.isnan(got)
    # a hinge with a NaN position gives a NaN energy and NaN forces (no-NaN fastmath is off)
    mem = _shell()
    x = mem.x0.copy()
    x[mem.bending.hinges[3, 2], 0] = np.nan
    f = np.zeros_like(x)
    assert math.isnan(mem.bending.add_forces(x, f)) and np.isnan(f).any()


def test_rest_angles_are_read_only_and_replacing_them_repacks():
    mem = _shell()
    hb = mem.bending
    with pytest.raises(ValueError):
        hb.theta0[0] = 0.0
    with pytest.raises(InputError, match="hinges"):
        hb.theta0 = np.zeros(3)
    x = mem.x0.copy()
    f = np.zeros_like(x)
    assert hb.add_forces(x, f) < 1e-24
    hb.theta0 = np.zeros(hb.n_hinges)  # a flat rest state: the cylinder is bent now
    assert hb.add_forces(x, f) == pytest.approx(hb.energy(x), rel=1e-12) and hb.energy(x) > 0


@pytest.mark.parametrize("share", [None, slice(0, 97), slice(97, None)])
def test_the_fused_force_call_is_the_triangles_then_the_hinges_bitwise(share):
    # Membrane.compute_forces runs the triangles' kernel and the hinges in one compiled call:
    # the same sums in the same order as the two calls (a rank's block too, MPI)
    from fem_grains.solver.boundaries.membrane import _membrane_forces_kernel

    mem = _shell()
    rng = np.random.default_rng(3)
    mem.u[:] = 0.03 * mem.surface.element_size * rng.standard_normal(mem.u.shape)
    mem.compute_forces(1e5, share)
    n_atan2 = mem.bending.n_atan2
    f, fp = np.zeros_like(mem.f), np.zeros_like(mem.f)
    x = np.empty_like(mem.x0)
    lo, hi = (0, len(mem.tri)) if share is None else share.indices(len(mem.tri))[:2]
    e, vol, worst, we = _membrane_forces_kernel(mem.x0, mem.u, x, mem.tri.astype(np.uint32), mem.tri_consts,
                                                np.uint64(lo), np.uint64(hi), mem.k_plane, mem.nu, 1e5, f, fp,
                                                mem.wrinkling, True)
    e += mem.bending.add_forces(x, f, mem.bending.block(share, len(mem.tri)))
    assert np.array_equal(f, mem.f) and np.array_equal(fp, mem.fp) and np.array_equal(x, mem._x)
    assert (e, vol, worst, we) == (mem.strain_energy, mem.volume, mem.worst_turn, mem.worst_element)
    assert mem.bending.n_atan2 == n_atan2 > 0  # both branches of the angle met
    # the membrane alone: no hinges in the call
    plain = _shell(bending=False)
    plain.u[:] = mem.u
    plain.compute_forces(1e5, share)
    assert np.array_equal(plain.fp, mem.fp) and not np.array_equal(plain.f, mem.f)


def test_a_nan_state_reaches_the_inversion_measure():
    # the triangles' kernel keeps a NaN turn (fastmath without no-NaN): the check stops on
    # "not worst > 0", which a NaN state fails (with no-NaN fastmath the NaN could be skipped)
    mem = _shell()
    mem.compute_forces(1e5)
    assert mem.worst_turn > 0.5
    mem.u[7, 1] = np.nan
    mem.compute_forces(1e5)
    assert math.isnan(mem.worst_turn) and mem.worst_element >= 0 and math.isnan(mem.strain_energy)
