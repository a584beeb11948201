"""Drop-and-roll deposition in a cylinder (meshing.deposition)."""

import numpy as np
import pytest
from scipy.optimize import nnls

from fem_grains.errors import InputError
from fem_grains.meshing.deposition import cylinder_deposited_sites, packing_contacts
from fem_grains.meshing.packings import touching_pairs

R, GAP = 0.25e-3, 1e-6
D = 2 * R + GAP


@pytest.fixture(scope="module")
def pack():
    return cylinder_deposited_sites(60, R, aspect=2.0, gap=GAP, seed=3, passes=1)  # (one pass: quick)


def test_inside_and_no_overlap(pack):
    c, rc, hc = pack.centres, pack.cylinder_radius, pack.height
    assert len(c) == 60
    dist = np.linalg.norm(c[:, None] - c[None], axis=2) + np.eye(len(c)) * 1e3
    # round-off of the polished contacts: relative 1e-12 of the distance (far below seating's 1e-6)
    assert dist.min() >= D * (1 - 1e-12)
    assert np.hypot(c[:, 0], c[:, 1]).max() <= (rc - R - GAP) * (1 + 1e-12)
    assert c[:, 2].min() >= (R + GAP) * (1 - 1e-12)
    assert np.isclose(c[:, 2].max(), hc - R - GAP, rtol=1e-15, atol=0)  # the top platen on the highest


def test_contacts_exact(pack):
    c = pack.centres
    # every pair the seating will seat (relative 1e-6 of 2 R + gap) is an exact contact
    pr = touching_pairs(c, R + 0.5 * GAP, tol=1e-6)
    assert len(pr) > len(c)
    d = np.linalg.norm(c[pr[:, 0] - 1] - c[pr[:, 1] - 1], axis=1)
    assert np.max(np.abs(d - D)) <= 1e-12 * D
    assert np.array_equal(pr[np.lexsort((pr[:, 1], pr[:, 0]))], pack.pairs)
    assert pack.report["max_contact_error"] <= 1e-12
    # wall contacts exact as well, and the report agrees with a fresh count
    rw = pack.cylinder_radius - R - GAP
    assert np.all(np.abs(np.hypot(*c[pack.wall - 1, :2].T) - rw) <= 1e-12 * D) and len(pack.wall) > 0
    fresh = packing_contacts(c, R, GAP, pack.cylinder_radius, pack.height)
    assert fresh["contacts"] == pack.report["contacts"] == len(pack.pairs)


def test_every_sphere_rests_on_earlier_supports(pack):
    """Mechanical stability under gravity (what the deposition constructs): each sphere's
    contacts with the spheres deposited before it, the floor and the wall balance its weight
    with non-negative reactions (NNLS residual at round-off)."""
    c = pack.centres
    rw = pack.cylinder_radius - R - GAP
    n_three = 0
    for i, p in enumerate(c):
        normals = [(p - c[j]) / D for j in range(i) if abs(np.linalg.norm(p - c[j]) - D) <= 1e-9 * D]
        if abs(p[2] - (R + GAP)) <= 1e-9 * D:
            normals.append(np.array([0, 0, 1.0]))
        r = np.hypot(p[0], p[1])
        if abs(r - rw) <= 1e-9 * D:
            normals.append(np.array([-p[0] / r, -p[1] / r, 0.0]))
        assert normals, f"sphere {i} has no support"
        _, res = nnls(np.array(normals).T, np.array([0, 0, 1.0]))
        assert res < 1e-9, f"sphere {i} is not carried by its supports (residual {res:.2e})"
        n_three += len(normals) >= 3 or abs(p[2] - (R + GAP)) <= 1e-9 * D
    # at rest off the floor: three supports, except at the bottom of a groove (two; rare)
    assert n_three >= 0.9 * len(c)


def test_coordination(pack):
    rep = pack.report
    # each sphere off the floor rests on 3 supports (2 in a groove's bottom) and each
    # grain-grain support also counts for the sphere below: with walls the mean is >= ~3 by
    # construction, ~5.5 measured at 200-400 grains (Visscher & Bolsterli's bulk ~6)
    assert rep["rattlers"] == 0
    assert rep["mean_coordination_walls"] >= 4.0
    assert rep["mean_coordination"] >= 3.5
    assert 0.35 <= rep["solid_fraction"] <= 0.64


def test_deterministic_per_seed(pack):
    again = cylinder_deposited_sites(60, R, aspect=2.0, gap=GAP, seed=3, passes=1)
    assert np.array_equal(again.centres, pack.centres) and again.cylinder_radius == pack.cylinder_radius
    other = cylinder_deposited_sites(60, R, aspect=2.0, gap=GAP, seed=4, passes=1)
    assert not np.allclose(other.centres, pack.centres)


@pytest.mark.parametrize("kw, match", [
    (dict(n_spheres=1), "at least 2"), (dict(n_spheres=2.5), "at least 2"), (dict(R=0.0), "radius"),
    (dict(R=-1e-3), "radius"), (dict(aspect=0.0), "aspect"), (dict(aspect=-2.0), "aspect"),
    (dict(gap=-1e-6), "gap"), (dict(passes=0), "passes"), (dict(top_trials=0), "top_trials"),
])
def test_bad_input(kw, match):
    args = dict(n_spheres=10, R=R, aspect=2.0, gap=GAP)
    args.update(kw)
    with pytest.raises(InputError, match=match):
        cylinder_deposited_sites(**args)


def test_seating_closes_the_contacts():
    """The meshed packing seated on its contacts, platens and wall (meshing.seat_packing):
    the facets' chord-sag gaps closed at every seated pair, no tetrahedron inverted."""
    from fem_grains.meshing.from_labels import boundary_triangles
    from fem_grains.meshing.overlap import closest_on_surface
    from fem_grains.meshing.primitives import SphereSpec, mesh_spheres
    from fem_grains.meshing.quality import tet_volumes
    from fem_grains.meshing.seat_packing import seat_sphere_packing

    pk = cylinder_deposited_sites(8, R, aspect=1.0, gap=GAP, seed=2)
    x, cells, body = mesh_spheres([SphereSpec(R, 0.3, center=tuple(c)) for c in pk.centres])
    rc, hc = pk.cylinder_radius, pk.height
    xn, rep = seat_sphere_packing(x, cells, body, pk.centres, R, GAP, z_lo=0.0, z_hi=hc, r_wall=rc)
    assert rep["pairs"] == len(pk.pairs) > 0
    assert rep["pairs_seated"] == rep["pairs"]
    assert rep["nodes_moved_contacts"] > 0 and rep["nodes_moved_platens"] > 0 and rep["nodes_moved_wall"] > 0
    assert np.all(tet_volumes(xn, np.asarray(cells)) * np.sign(tet_volumes(x, np.asarray(cells))) > 0)
    assert np.isclose(xn[:, 2].min(), 0.0, atol=1e-15) and np.isclose(xn[:, 2].max(), hc, rtol=1e-14)
    assert np.hypot(xn[:, 0], xn[:, 1]).max() <= rc * (1 + 1e-12)
    tris = boundary_triangles(np.asarray(cells))
    nb = np.zeros(len(x), int)
    nb[np.asarray(cells).ravel()] = np.repeat(body, 4)
    tb = nb[tris[:, 0]]
    for a, b in pk.pairs:
        gaps = []
        cp = 0.5 * (pk.centres[a - 1] + pk.centres[b - 1])
        for xx in (x, xn):
            # the smallest signed distance of either grain's nodes there to the other's facets
            g = []
            for p, q in ((a, b), (b, a)):
                sp = np.unique(tris[tb == p])
                near = sp[np.linalg.norm(xx[sp] - cp, axis=1) < 0.5 * R]
                g.append(closest_on_surface(xx[near], xx, tris[tb == q])[1].min())
            gaps.append(min(g))
        # before: apart by the facets' chord sags (> gap); after: touching up to round-off
        assert gaps[0] > GAP and abs(gaps[1]) < 1e-9 * R, (a, b, gaps)


def test_aspect_is_fitted():
    # the radius rescaled between depositions until the column's height / diameter is within 5 %
    pk = cylinder_deposited_sites(40, R, aspect=1.5, gap=GAP, seed=1)
    assert abs(pk.report["aspect"] / 1.5 - 1) <= 0.05 and pk.report["passes"] >= 2  # (40 grains: 0.43, not the guess)
    assert np.isclose(pk.report["aspect"], pk.height / (2 * pk.cylinder_radius))
