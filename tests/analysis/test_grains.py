"""Per-grain analysis (ch. 3.3.4): rigid fit, exact tetrahedral inertia, stress invariants,
per-grain statistics of a solver state and material-point probes."""

import csv
import math
from pathlib import Path

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.analysis.grains import (
    MaterialPointProbe,
    grain_statistics,
    principal_axes,
    rigid_fit,
    stress_invariants,
    tet_inertia,
    write_grains_csv,
)
from fem_grains.errors import InputError
from fem_grains.meshing import assembly
from fem_grains.solver.time import ExplicitSolver
from fem_grains.solver.materials import LinearElastic, von_mises
from fem_grains.solver import build_model
from tests.conftest import box_arrays

MESHES = Path(__file__).resolve().parents[2] / "meshes"
A = 1e-3  # m, box side
E, NU, RHO = 1e9, 0.25, 2650.0


def rotation(axis, angle):
    """Rodrigues' rotation matrix (independent of the Kabsch code under test)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


# ------------------------------------------------------------------ rigid fit
def test_rigid_fit_recovers_random_rigid_motion():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, A, (60, 3))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q = rotation(axis, 1.1)
    t = rng.normal(size=3) * A
    w = rng.uniform(0.5, 2.0, len(x))
    c = w @ x / w.sum()
    y = (x - c) @ q.T + c + t
    fit = rigid_fit(x, y, weights=w)
    # exact up to round-off (SVD of a 3x3 and sums of 60 points: ~1e-15 relative)
    assert np.max(np.abs(fit.rotation - q)) < 1e-12
    assert np.max(np.abs(fit.translation - t)) < 1e-12 * A
    assert abs(fit.angle_deg - math.degrees(1.1)) < 1e-10
    assert np.max(np.abs(fit.axis - axis)) < 1e-12
    assert np.max(np.abs(fit.residual)) < 1e-12 * A
    assert abs(np.linalg.det(fit.rotation) - 1) < 1e-12


def test_rigid_fit_of_a_strained_cloud_leaves_the_strain():
    """x' = Q (1 + Eps)(x - c) + c + t with symmetric Eps: on a cubic grid centred at c the
    covariance is isotropic, so the cross-covariance C (1 + Eps) Q^T has the polar rotation Q and
    the residual is exactly Q Eps (x - c)."""
    g = np.linspace(-1, 1, 5) * A
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + 2 * A
    eps = np.array([[2e-3, 5e-4, -1e-3], [5e-4, -3e-3, 7e-4], [-1e-3, 7e-4, 1e-3]])
    q = rotation([1, 2, 3], 0.3)
    t = np.array([1e-5, -2e-5, 3e-5])
    c = x.mean(axis=0)
    y = (x - c) @ (q @ (np.eye(3) + eps)).T + c + t
    fit = rigid_fit(x, y)
    assert np.max(np.abs(fit.rotation - q)) < 1e-12
    assert np.max(np.abs(fit.translation - t)) < 1e-12 * A
    assert np.max(np.abs(fit.residual - (x - c) @ (q @ eps).T)) < 1e-12 * A
    # a mirror image is no rotation: the fit stays proper (det +1) and leaves a large residual
    mirror = rigid_fit(x, x * np.array([1, 1, -1]))
    assert abs(np.linalg.det(mirror.rotation) - 1) < 1e-12
    assert np.max(np.abs(mirror.residual)) > 0.5 * A


def test_rigid_fit_bad_input():
    with pytest.raises(InputError, match="at least 3"):
        rigid_fit(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="same shape"):
        rigid_fit(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(InputError, match="weights"):
        rigid_fit(np.eye(3), np.eye(3), weights=[1, -1, 1])


# ------------------------------------------------------------------ inertia
def test_tet_inertia_of_a_box_is_exact():
    """P1 tetrahedra fill the box exactly (the jitter only moves interior nodes) and the
    second-moment formula is exact for any tetrahedron: I = M a^2 / 6 (1) to round-off."""
    x, cells = box_arrays(4, A, seed=3)
    x = x + np.array([3 * A, -A, 0.5 * A])
    c, inertia = tet_inertia(x, cells, RHO)
    m = RHO * A**3
    assert np.max(np.abs(c - (np.array([3, -1, 0.5]) * A + A / 2))) < 1e-13 * A
    assert np.max(np.abs(inertia - m * A**2 / 6 * np.eye(3))) < 1e-12 * m * A**2
    # two densities: lower half rho1, upper half rho2 (without jitter the layers split at z = a/2)
    x, cells = box_arrays(4, A)
    x = x + np.array([3 * A, -A, 0.5 * A])
    rho = np.where(x[cells].mean(axis=1)[:, 2] < 1.0 * A, 1000.0, 3000.0)
    c2, i2 = tet_inertia(x, cells, rho)
    m1, m2 = 1000.0 * A**3 / 2, 3000.0 * A**3 / 2
    zc = (m1 * A / 4 + m2 * 3 * A / 4) / (m1 + m2)  # above the box bottom
    assert abs(c2[2] - (0.5 * A + zc)) < 1e-13 * A
    # each slab a x a x a/2: I_zz = m a^2 / 6; I_xx = m (a^2 + (a/2)^2) / 12 + m d^2 (parallel axes)
    izz = (m1 + m2) * A**2 / 6
    ixx = sum(m * (A**2 + A**2 / 4) / 12 + m * (z - zc) ** 2 for m, z in ((m1, A / 4), (m2, 3 * A / 4)))
    assert abs(i2[2, 2] - izz) < 1e-12 * izz and abs(i2[0, 0] - ixx) < 1e-12 * ixx
    assert abs(i2[0, 1]) < 1e-12 * izz


def test_tet_inertia_of_a_meshed_sphere_within_the_volume_error():
    """Surface nodes on the sphere: the polyhedron misses thin caps at r ~ R, so the trace of I
    (2 int r^2 dm) falls short by 2 rho R^2 dV, a relative error 5/3 that of the volume (to
    O(sagitta / R) ~ 1e-3), and cubic symmetry is broken only at the level of the volume error."""
    mbm = assembly.read_msh(MESHES / "sphere_hybrid_mr0.09.msh", MPI.COMM_SELF)
    x = mbm.mesh.geometry.x
    cells = mbm.mesh.geometry.dofmaps[0].astype(np.int64)
    r = 1.1e-3
    c, inertia = tet_inertia(x, cells, RHO)
    from fem_grains.meshing.quality import tet_volumes

    dv = tet_volumes(x, cells).sum() / (4 / 3 * math.pi * r**3) - 1
    i_exact = 0.4 * RHO * 4 / 3 * math.pi * r**5
    dtr = np.trace(inertia) / (3 * i_exact) - 1
    assert dv < -1e-3  # the test needs a visible discretisation error
    assert abs(dtr / dv - 5 / 3) < 0.05, (dtr, dv)
    w, _ = principal_axes(inertia)
    assert (w[2] - w[0]) / i_exact < abs(dv)
    assert np.linalg.norm(c) < abs(dv) * r


def test_principal_axes_diagonalise():
    rng = np.random.default_rng(4)
    m = rng.normal(size=(3, 3))
    t = m @ m.T
    w, v = principal_axes(t)
    assert np.all(np.diff(w) >= 0)
    assert np.allclose(v @ np.diag(w) @ v.T, t, rtol=0, atol=1e-13 * np.abs(t).max())
    assert np.allclose(v.T @ v, np.eye(3), atol=1e-14)
    assert np.all(v[np.argmax(np.abs(v), axis=0), range(3)] > 0)


# ------------------------------------------------------------------ invariants
def test_stress_invariants_hand_values():
    s = 7e6
    # rows: uniaxial xx; hydrostatic; pure shear in xy (last Voigt entry); yz shear; a mixed state
    sigma = np.array([[s, 0, 0, 0, 0, 0], [s, s, s, 0, 0, 0], [0, 0, 0, 0, 0, s], [0, 0, 0, s, 0, 0],
                      [3e6, -1e6, 4e6, 2e6, 0, 0]])
    i1, j2, vm = stress_invariants(sigma)
    # mixed: mean 2e6, deviator (1, -3, 2) MPa, J2 = (1 + 9 + 4)/2 + 2^2 = 11 MPa^2
    # integer-valued sums of integers below 2^53: exact arithmetic
    assert np.allclose(i1, [s, 3 * s, 0, 0, 6e6], rtol=1e-15, atol=0)
    assert np.allclose(j2, [s**2 / 3, 0, s**2, s**2, 11e12], rtol=1e-14, atol=1e-3)
    assert np.allclose(vm, [s, 0, math.sqrt(3) * s, math.sqrt(3) * s, math.sqrt(33e12)], rtol=1e-14, atol=1e-6)
    assert np.allclose(vm, von_mises(sigma), rtol=1e-14, atol=1e-6)


# ------------------------------------------------------------------ solver level
def two_boxes(comm):
    """Body 1: cube [0, a]^3; body 2: jittered cube shifted 1.5 a along x (a gap of a/2)."""
    x1, c1 = box_arrays(3, A)
    x2, c2 = box_arrays(3, A, seed=5)
    x2 = x2 + np.array([1.5 * A, 0, 0])
    x = np.concatenate([x1, x2])
    c = np.concatenate([c1, c2 + len(x1)])
    b = np.repeat(np.array([1, 2], np.int32), [len(c1), len(c2)])
    mbm = assembly.from_arrays(comm, x, c, b)
    mat = LinearElastic(E, NU, RHO)
    return ExplicitSolver(build_model(mbm, {1: mat, 2: mat}))


T1 = np.array([2e-6, -1e-6, 3e-6])
STRAIN = np.array([1e-4, -2e-4, 5e-5])  # diagonal strain of body 1, about its centre
T2 = np.array([-4e-6, 5e-6, 1e-6])
AXIS2 = np.array([1.0, -2.0, 2.0]) / 3.0
ANGLE2 = 0.2  # rad


def set_motion(solver):
    """Body 1: translation plus a homogeneous strain; body 2: rigid rotation about its centre
    plus a translation (any partition: u is a function of the reference coordinates)."""
    m = solver.model
    x = m.x0.reshape(-1, 3)
    u = solver.u.array.reshape(-1, 3)
    b1 = m.node_body == 1
    u[b1] = T1 + (x[b1] - A / 2) * STRAIN
    c2 = np.array([2 * A, A / 2, A / 2])
    b2 = m.node_body == 2
    u[b2] = (x[b2] - c2) @ (rotation(AXIS2, ANGLE2) - np.eye(3)).T + T2


def fake_contacts(solver):
    """Owned surface nodes with a pressure > 0 on the top face of body 2 (z = a)."""
    m = solver.model
    nodes = m.surface_nodes()
    x = m.x0.reshape(-1, 3)[nodes]
    p = np.where((m.node_body[nodes] == 2) & (x[:, 2] > 0.999 * A), 1e6 * (1 + x[:, 0] / A), 0.0)
    return nodes, p


def test_grain_statistics_of_prescribed_motions(tmp_path):
    s = two_boxes(MPI.COMM_SELF)
    set_motion(s)
    nodes, p = fake_contacts(s)
    st = grain_statistics(s, nodes, p)
    assert st["label"].tolist() == [1, 2]
    assert st["n_cells"].tolist() == [6 * 27, 6 * 27]
    # 162 tet volumes, each a few eps off, summed in any order: 1e-13 (450 eps) relative; atol=0
    # (allclose's default atol = 1e-8 m^3 would exceed the volume, 1e-9 m^3, and pass anything)
    assert np.allclose(st["volume"], A**3, rtol=1e-13, atol=0)
    # the 4 x 4 nodes of body 2's top face are in contact
    assert st["n_active_contacts"].tolist() == [0, 16]
    # translation of the centre of mass: exact (the strain and rotation are about the centre)
    for k, c in enumerate("xyz"):
        assert abs(st[f"translation_{c}"][0] - T1[k]) < 1e-15
        assert abs(st[f"translation_{c}"][1] - T2[k]) < 1e-15
    assert abs(st["rotation_angle_deg"][1] - math.degrees(ANGLE2)) < 1e-10
    assert np.allclose([st[f"rotation_axis_{c}"][1] for c in "xyz"], AXIS2, atol=1e-12)
    assert st["residual_rms"][1] < 1e-12 * A
    # body 1 (strained): the same fit as rigid_fit of its nodes weighted by their lumped masses
    m = s.model
    b1 = np.flatnonzero(m.node_body == 1)
    x1 = m.x0.reshape(-1, 3)[b1]
    w1 = m.mass[0::3][b1]
    fit = rigid_fit(x1, x1 + s.u.array.reshape(-1, 3)[b1], weights=w1)
    # Both fits are the same arithmetic in another order (sums per grain, then reductions), so they
    # agree to round-off, amplified by the conditioning of what is computed:
    # - the angle (~1.7e-5 rad) comes from the antisymmetric part of a covariance whose size is
    #   1 / angle times larger: a relative error of ~eps / angle (1.3e-11); 100 x that is allowed;
    # - the residual (rms ~ 7e-8 m) is a difference of positions ~A = 1e-3 m: every component
    #   carries an error of a few eps A, i.e. ~eps A / rms (3e-12) relative to the rms (an AMD EPYC
    #   gave 2.3e-12 where this machine gives 4e-14); 100 x that is allowed.
    eps = np.finfo(np.float64).eps
    angle_rad = math.radians(fit.angle_deg)
    assert abs(st["rotation_angle_deg"][0] - fit.angle_deg) < 100 * eps / angle_rad * fit.angle_deg
    rms = math.sqrt(w1 @ (fit.residual**2).sum(axis=1) / w1.sum())
    assert abs(st["residual_rms"][0] / rms - 1) < 100 * eps * A / rms
    assert rms > 0.1 * np.abs(STRAIN).max() * A  # the strain is left in the residual
    # homogeneous strain: every cell carries the Hooke stress of STRAIN
    mat = LinearElastic(E, NU, RHO)
    sig = np.concatenate([mat.lam * STRAIN.sum() + 2 * mat.mu * STRAIN, np.zeros(3)])[None]
    vm = von_mises(sig)[0]
    assert abs(st["von_mises_mean"][0] / vm - 1) < 1e-10 and abs(st["von_mises_max"][0] / vm - 1) < 1e-10
    assert abs(st["mean_stress"][0] / (sig[0, :3].mean()) - 1) < 1e-10
    # inertia of the reference cubes (exact, see the box test), kg m^2, major first
    i_box = RHO * A**3 * A**2 / 6
    for k in (1, 2, 3):
        assert np.allclose(st[f"inertia_eig{k}"], i_box, rtol=1e-12, atol=0)  # i_box ~ 4e-13: no default atol
    assert np.all(st["inertia_eig1"] >= st["inertia_eig2"]) and np.all(st["inertia_eig2"] >= st["inertia_eig3"])

    path = write_grains_csv(tmp_path / "grains.csv", st)
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2
    for col in ("label", "n_active_contacts", "von_mises_mean", "von_mises_max", "translation_x", "translation_y",
                "translation_z", "rotation_angle_deg", "inertia_eig1", "inertia_eig2", "inertia_eig3"):
        assert float(rows[1][col]) == float(st[col][1]), col  # shortest repr round-trips exactly
    assert write_grains_csv(tmp_path / "none.csv", None) is None


def test_grain_statistics_bad_contact_arrays():
    s = two_boxes(MPI.COMM_SELF)
    with pytest.raises(InputError, match="same length"):
        grain_statistics(s, np.array([0, 1]), np.array([1.0]))
    with pytest.raises(InputError, match="owned nodes"):
        grain_statistics(s, np.array([10**6]), np.array([1.0]))
    # no contact node at all (a rank without contact surface): every grain has N_CA = 0
    assert grain_statistics(s, [], [])["n_active_contacts"].tolist() == [0, 0]


def test_material_point_probe_interpolates_linear_fields():
    """P1 interpolation is exact for body 1's linear displacement, and the cell stress is the
    homogeneous Hooke stress; a point in the gap between the bodies is refused by name."""
    s = two_boxes(MPI.COMM_SELF)
    set_motion(s)
    pts = np.array([[0.31 * A, 0.52 * A, 0.77 * A], [A / 3, A / 3, A / 3], [2.1 * A, 0.4 * A, 0.6 * A]])
    probe = MaterialPointProbe(s, pts)
    assert probe.labels.tolist() == [1, 1, 2]
    out = probe.sample()
    assert np.max(np.abs(out["displacement"][:2] - (T1 + (pts[:2] - A / 2) * STRAIN))) < 1e-15
    rot = rotation(AXIS2, ANGLE2)
    assert np.max(np.abs(out["displacement"][2] - ((pts[2] - [2 * A, A / 2, A / 2]) @ (rot - np.eye(3)).T + T2))) < 1e-15
    mat = LinearElastic(E, NU, RHO)
    sig = np.concatenate([mat.lam * STRAIN.sum() + 2 * mat.mu * STRAIN, np.zeros(3)])
    assert np.allclose(out["stress"][:2], sig, rtol=0, atol=1e-9 * np.abs(sig).max())
    # the probe's von Mises is the same function of the same stress: equal but for the order of
    # its six-term sum (a few eps)
    assert np.allclose(out["von_mises"], von_mises(out["stress"]), rtol=1e-14, atol=0)
    with pytest.raises(InputError, match=r"point 1 at \[0.00125"):
        MaterialPointProbe(s, [[0.5 * A, 0.5 * A, 0.5 * A], [1.25 * A, 0.5 * A, 0.5 * A]])
