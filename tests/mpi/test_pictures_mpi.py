"""The run pictures' data on 2 ranks equal the serial ones: the field-time sections gathered to
rank 0 (areas, grain outlines, stresses), the grain centroids, the surface triangles and the
grain-pair contact forces of chains.png (gathered nodal contacts).

Both runs hold the same field whatever the partition (u is a function of the reference
coordinates, tests.analysis.test_grains.set_motion); only the order of the polygons and of
the sums differs, so areas and lengths agree to round-off (1e-12 relative: sums of ~100 terms
of size ~1e-7 m^2), and a polygon counted twice or an outline left at the cut between the ranks
would change them by a whole element (~1e-1 relative).
"""

import fem_grains  # noqa: F401
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.analysis.sections import section_areas, section_outlines
from fem_grains.analysis.chains import grain_centroids
from fem_grains.workflow.report import SectionRecorder, _surface_triangles
from tests.analysis.test_grains import A
from tests.mpi.test_grains_mpi import _state


def _figures(rec):
    out = []
    for name, sec, vm, grain in rec.frames[0]["sections"]:
        a = section_areas(sec)
        seg = section_outlines(sec)
        out.append((name, a.sum(), np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum(), (a * vm).sum(),
                    np.bincount(grain, a, minlength=3)))
    return out


def test_sections_centroids_and_surfaces_two_ranks_match_serial(tmp_path):
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    par, ser = _state(world), _state(MPI.COMM_SELF)
    assert world.allreduce(min(len(par.model.cells), 1)) == 2  # both ranks hold cells
    d = world.bcast(str(tmp_path), root=0)
    rp = SectionRecorder(par, None, d, t_end=1.0)
    rs = SectionRecorder(ser, None, tmp_path, t_end=1.0)  # each rank's own folder
    for r, s in ((rp, par), (rs, ser)):
        r.record(0.5, s.u.array, s.cell_stress())
    cp = grain_centroids(par.model, par.u.array, np.array([1, 2]))
    cs = grain_centroids(ser.model, ser.u.array, np.array([1, 2]))
    assert np.max(np.abs(cp - cs)) <= 1e-12 * A
    tp, ts = _surface_triangles(par.model, par.u.array), _surface_triangles(ser.model, ser.u.array)
    if world.rank != 0:
        assert rp.frames == [] and tp is None
        return
    # every exterior triangle once: 2 cubes x 6 faces x 9 squares x 2 triangles
    assert len(tp[0]) == len(ts[0]) == 2 * 6 * 9 * 2
    assert np.bincount(tp[1]).tolist() == np.bincount(ts[1]).tolist()
    fp, fs = _figures(rp), _figures(rs)
    for (name, area, length, vm_int, per_grain), (_, area_s, length_s, vm_s, per_grain_s) in zip(fp, fs):
        assert abs(area - area_s) <= 1e-12 * area_s, name
        assert abs(length - length_s) <= 1e-12 * length_s, name
        assert abs(vm_int - vm_s) <= 1e-10 * abs(vm_s), name
        assert np.allclose(per_grain, per_grain_s, rtol=1e-12, atol=0), name
    # the planes pass through the centre of the two boxes: both cut both grains
    assert all(f[4][1] > 0 and f[4][2] > 0 for f in fs)


def _pressed_blocks(comm, partition):
    """The block of tests.solver.contact.test_sliding_friction pressed 2 um into the slab by a
    rigid translation (no internal force: the force vector is the contact force alone)."""
    from fem_grains.meshing import assembly
    from fem_grains.solver import build_model
    from fem_grains.solver.contact import BodyContact
    from fem_grains.solver.materials import LinearElastic
    from fem_grains.solver.time import ExplicitSolver, Settings
    from tests.solver.contact.test_sliding_friction import _two_blocks

    x, c, b = _two_blocks() if comm.rank == 0 else (None, None, None)
    mbm = assembly.from_arrays(comm, x, c, b, partition=partition)
    mat = LinearElastic(1e8, 0.3, 2000.0)
    model = build_model(mbm, {1: mat, 2: mat})
    contact = BodyContact("contact", mu=0.3)
    s = ExplicitSolver(model, [contact], settings=Settings(contact_mass_ratio=None))
    top = model.node_body == 2
    u = np.zeros((len(top), 3))
    u[top] = [0.3e-6, 0.0, -2e-6]
    s.u.array[:] = u.ravel()
    s.u.scatter_forward()
    s.compute_forces(0.0)
    return s, contact


def contact_pair_check(comm, partition="graph"):
    """Grain-pair forces from the nodal contacts (gathered to rank 0) against the force vector."""
    from fem_grains.analysis.chains import gather_nodal_contacts, pair_contact_forces

    s, contact = _pressed_blocks(comm, partition)
    model = s.model
    own = model.n_owned
    f = s.f.array.reshape(-1, 3)[:own]
    on1 = np.empty(3)
    comm.Allreduce(np.ascontiguousarray(f[model.node_body[:own] == 1].sum(axis=0)), on1, op=MPI.SUM)
    n_active = comm.allreduce(contact.n_active())
    rows = gather_nodal_contacts(model, [contact])
    if comm.rank != 0:
        assert rows is None
        return None
    pf = pair_contact_forces(*rows)
    assert pf.pairs.tolist() == [[1, 2]] and pf.n_nodes.tolist() == [n_active] and n_active > 10
    # the resultant on grain 1 is what the force vector holds on grain 1's nodes (both ways)
    assert np.allclose(pf.force[0], on1, rtol=0, atol=1e-10 * np.abs(on1).max())
    # the block is pressed down: grain 1 (the slab) is pushed down, with friction along +x
    assert on1[2] < 0 and on1[0] > 0
    # the normal forces add up to the vertical resultant (flat contact, normals along z)
    assert pf.normal_force[0] == pytest.approx(-on1[2], rel=1e-6)
    return pf


def test_contact_pairs_two_ranks_match_serial():
    world = MPI.COMM_WORLD
    par = contact_pair_check(world, partition="body")  # every contact crosses the rank boundary
    ser = contact_pair_check(MPI.COMM_SELF)
    if world.rank == 0:
        assert par.n_nodes.tolist() == ser.n_nodes.tolist()
        assert np.allclose(par.force, ser.force, rtol=0, atol=1e-12 * np.abs(ser.force).max())
        assert par.normal_force[0] == pytest.approx(ser.normal_force[0], rel=1e-12)
