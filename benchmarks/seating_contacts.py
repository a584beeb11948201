"""Why an image contact is not active after the seating (issue 13, item 1): one row per contact.

Runs a ``grains`` scene (default: ``default``) up to the end of its seating and writes, for each
contact of the image's contact list (:func:`fem_grains.imaging.contacts.find_contacts`,
26-connectivity, the list ``image analyze`` writes): its area (voxel^2) and links, the smallest
signed gap between the two meshed grains near the contact centre (voxels, negative = overlap)
at t = 0 (after the strain-free adjustment) and at the seated state, and the node pairs between
the two grains that carry a normal force after the seating with their total force (N). The
grain pair counts as active when any node pair between them carries force (``ContactFabric``).

The run is the workflow's own (:func:`fem_grains.workflow.grains.run_scene`); the script only
wraps :meth:`fem_grains.workflow.seating.Seating.run` to read the contact state before and after
it and stops there. Serial (the per-contact gaps read one rank's surface arrays).

Usage: ``python benchmarks/seating_contacts.py OUT [--set KEY=VALUE ...]`` (writes
``OUT_contacts.json``; e.g. ``--set loading.seating_stress=50kPa``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np


def _state(solver):
    bc = next(p for p in solver.interactions if type(p).__name__ == "BodyContact")
    fab = next(p for p in solver.interactions if type(p).__name__ == "ContactFabric")
    nb = fab._node_body
    xc = bc._xc[: len(bc._surf)].copy()
    forces = {}
    st = bc.last
    if st is not None and st.n_active:
        for s, m, fn in zip(nb[bc.nodes[st.slave]], np.asarray(st.master_body), st.fn):
            c = forces.setdefault((int(min(s, m)), int(max(s, m))), [0, 0.0])
            c[0] += int(fn > 0)
            c[1] += float(fn)
    return xc, np.asarray(bc._tri), np.asarray(bc._tri_body), nb[bc._surf], forces


def _gap(state, a: int, b: int, centre, radius: float) -> float:
    from fem_grains.meshing.overlap import closest_on_surface

    xc, tris, tri_body, body, _ = state
    out = np.inf
    for p, q in ((a, b), (b, a)):
        near = np.flatnonzero((body == p) & (np.linalg.norm(xc - centre, axis=1) < radius))
        if len(near):
            out = min(out, float(closest_on_surface(xc[near], xc, tris[tri_body == q])[1].min()))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--scene", default="default")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    a = ap.parse_args(argv)
    from fem_grains.imaging.contacts import find_contacts
    from fem_grains.imaging.io import read_volume
    from fem_grains.scene import apply_overrides, load_scene
    from fem_grains.solver.time import explicit
    from fem_grains.workflow import seating
    from fem_grains.workflow.grains import resolve, run_scene

    out = Path(a.out)
    scene = resolve(apply_overrides(load_scene(a.scene), a.overrides))
    held = {}
    init = explicit.ExplicitSolver.__init__

    def keep(self, *args, **kw):
        init(self, *args, **kw)
        held["solver"] = self

    run = seating.Seating.run

    def seat_and_report(self, *args, **kw):
        before = _state(held["solver"])
        seated = run(self, *args, **kw)
        after = _state(held["solver"])
        vol = read_volume(out / "labels.tif")
        v = float(vol.voxel_size)
        con = find_contacts(np.asarray(vol.data), v, 26)
        centres = np.asarray(con.point)[:, ::-1]  # (x, y, z) of the image -> mesh frame
        rows = []
        for k in range(len(con)):
            i, j = int(con.a[k]), int(con.b[k])
            r = math.sqrt(float(con.area_m2[k]) / math.pi) + 2.0 * v  # the adjustment's radius
            n, f = after[4].get((i, j), [0, 0.0])
            rows.append({"a": i, "b": j, "area_vox2": float(con.area_m2[k]) / v**2, "n_links": int(con.n_links[k]),
                         "gap0_vox": _gap(before, i, j, centres[k], r) / v,
                         "gap_seated_vox": _gap(after, i, j, centres[k], r) / v,
                         "n_force": int(n), "fn_N": float(f)})
        pairs = {(r["a"], r["b"]) for r in rows}
        active = {(r["a"], r["b"]) for r in rows if r["n_force"] > 0}
        res = {"scene": a.scene, "overrides": a.overrides, "seated": seated, "n_pairs": len(pairs),
               "active_pairs": len(active), "image_contacts_active_fraction": len(active) / max(len(pairs), 1),
               "rows": rows}
        Path(str(out) + "_contacts.json").write_text(json.dumps(res, indent=1, default=float))
        print(f"image pairs {len(pairs)}, active after seating {len(active)} ({len(active) / max(len(pairs), 1):.3f})")
        raise SystemExit(0)

    explicit.ExplicitSolver.__init__ = keep
    seating.Seating.run = seat_and_report
    run_scene(scene, out, progress=True)
    return 1  # not reached: the scene has no seating


if __name__ == "__main__":
    sys.exit(main())
