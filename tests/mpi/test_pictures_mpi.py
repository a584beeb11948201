"""The run pictures' data on 2 ranks equal the serial ones: the field-time sections gathered to
rank 0 (areas, grain outlines, stresses), the grain centroids and the surface triangles.

Both runs hold the same field whatever the partition (u is a function of the reference
coordinates, tests.analysis.test_grains.set_motion); only the order of the polygons and of
the sums differs, so areas and lengths agree to round-off (1e-12 relative: sums of ~100 terms
of size ~1e-7 m^2), and a polygon counted twice or an outline left at the cut between the ranks
would change them by a whole element (~1e-1 relative).
"""

import fem_grains  # noqa: F401
import numpy as np
from mpi4py import MPI

from fem_grains.analysis.sections import section_areas, section_outlines
from fem_grains.workflow.report import SectionRecorder, _grain_centroids, _surface_triangles
from tests.analysis.test_grains import A, set_motion, two_boxes


def _state(comm):
    s = two_boxes(comm)
    set_motion(s)
    x = s.model.x0.reshape(-1, 3)
    s.u.array.reshape(-1, 3)[:] += 2e-7 * np.sin(x[:, [1, 2, 0]] * (7.0 / A))
    return s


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
    cp = _grain_centroids(par.model, par.u.array, np.array([1, 2]))
    cs = _grain_centroids(ser.model, ser.u.array, np.array([1, 2]))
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
