"""The deposited ("jammed") packing of the ``triaxial`` scene: solid fraction, contacts, fabric.

Usage: ``python benchmarks/deposition.py --out benchmarks/results/deposition [--n 200 400]
[--seeds 1 2 3] [--radius 0.25e-3] [--aspect 2] [--gap 1e-6]``.

For each number of grains and seed, :func:`fem_grains.meshing.deposition.cylinder_deposited_sites`
(drop and roll, Visscher & Bolsterli 1972): the wall time, the solid fraction of the cylinder
and of its core (Monte Carlo, 2 R from the wall, 3 R from the floor, 4 R from the top: the
bulk, where Visscher & Bolsterli measured 0.582), the coordination numbers, the rattlers, the
spheres near the top platen, the largest contact error and the fabric of the contact normals
(<n_z^2>, 1/3 isotropic; a deposited packing's supports lie below it). Writes ``OUT.json`` (one
record, :func:`fem_grains.params.make_record`) and ``OUT.png`` (side view coloured by the
coordination number, coordination histogram, contact-normal inclination against isotropic).
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from fem_grains.meshing.deposition import cylinder_deposited_sites
from fem_grains.params import make_record


def core_fraction(c, R, rc, hc, rng, m=200_000):
    """Solid fraction of the core cylinder (r < rc - 2R, 3R < z < hc - 4R), Monte Carlo."""
    r = (rc - 2 * R) * np.sqrt(rng.uniform(size=m))
    th = rng.uniform(0, 2 * np.pi, m)
    z = rng.uniform(3 * R, hc - 4 * R, m)
    d, _ = cKDTree(c).query(np.column_stack([r * np.cos(th), r * np.sin(th), z]))
    return float(np.mean(d <= R))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--n", type=int, nargs="+", default=[200, 400])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--radius", type=float, default=0.25e-3)
    ap.add_argument("--aspect", type=float, default=2.0)
    ap.add_argument("--gap", type=float, default=1e-6)
    a = ap.parse_args()
    R = a.radius
    rows, shown = [], None
    t_all = time.perf_counter()
    for n in a.n:
        for seed in a.seeds:
            t0 = time.perf_counter()
            pk = cylinder_deposited_sites(n, R, a.aspect, a.gap, seed)
            wall = time.perf_counter() - t0
            c = pk.centres
            nv = c[pk.pairs[:, 1] - 1] - c[pk.pairs[:, 0] - 1]
            nv /= np.linalg.norm(nv, axis=1)[:, None]
            row = dict(n=n, seed=seed, wall_s=wall, **{k: v for k, v in pk.report.items()},
                       core_solid_fraction=core_fraction(c, R, pk.cylinder_radius, pk.height,
                                                         np.random.default_rng(0)),
                       fabric_nz2=float(np.mean(nv[:, 2] ** 2)))
            rows.append(row)
            print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}))
            if shown is None or n == max(a.n) and seed == a.seeds[0]:
                shown = (pk, nv)
    scal = {k: float(np.mean([r[k] for r in rows])) for k in
            ("solid_fraction", "core_solid_fraction", "mean_coordination", "mean_coordination_walls", "rattlers",
             "under_3_contacts", "near_top_0.2R", "fabric_nz2", "max_contact_error", "wall_s")}
    rec = make_record("deposition", vars(a), None, time.perf_counter() - t_all,
                      {k: [r[k] for r in rows] for k in rows[0]}, scal)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(rec, indent=1))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    pk, nv = shown
    c = pk.centres
    n = len(c)
    z = np.bincount(pk.pairs.ravel() - 1, minlength=n)
    zw = z + np.isin(np.arange(1, n + 1), pk.wall) + np.isin(np.arange(1, n + 1), pk.floor) \
        + np.isin(np.arange(1, n + 1), pk.top)
    fig, ax = plt.subplots(1, 3, figsize=(13, 5.2), gridspec_kw={"width_ratios": [1, 1.2, 1.2]})
    order = np.argsort(c[:, 1])  # back to front
    pc = PatchCollection([Circle((c[i, 0] * 1e3, c[i, 2] * 1e3), R * 1e3) for i in order], cmap="viridis",
                         edgecolor="k", linewidth=0.3)
    pc.set_array(zw[order].astype(float))
    ax[0].add_collection(pc)
    rc, hc = pk.cylinder_radius * 1e3, pk.height * 1e3
    ax[0].plot([-rc, -rc, rc, rc, -rc], [0, hc, hc, 0, 0], "k-", lw=1)
    ax[0].set_xlim(-rc * 1.05, rc * 1.05)
    ax[0].set_ylim(-0.05 * hc, hc * 1.03)
    ax[0].set_aspect("equal")
    ax[0].set_xlabel("x (mm)")
    ax[0].set_ylabel("z (mm)")
    ax[0].set_title(f"{n} spheres, seed {a.seeds[0]}: side view")
    fig.colorbar(pc, ax=ax[0], label="contacts (with wall, floor, top)", shrink=0.8)
    bins = np.arange(0, 13) - 0.5
    ax[1].hist(z, bins, alpha=0.6, label=f"grain-grain: mean {z.mean():.2f}")
    ax[1].hist(zw, bins, histtype="step", lw=2, label=f"with the walls: mean {zw.mean():.2f}")
    ax[1].set_xlabel("contacts of a sphere")
    ax[1].set_ylabel("spheres")
    ax[1].legend()
    ax[1].set_title(f"solid fraction {pk.report['solid_fraction']:.3f} (core {rows[[r['n'] for r in rows].index(n)]['core_solid_fraction']:.3f})")
    # |n_z| of the contact normals: uniform on [0, 1] for isotropic normals
    ax[2].hist(np.abs(nv[:, 2]), np.linspace(0, 1, 11), density=True, alpha=0.7,
               label=f"deposited, <n_z^2> = {np.mean(nv[:, 2] ** 2):.3f}")
    ax[2].axhline(1.0, color="k", ls="--", label="isotropic, <n_z^2> = 1/3")
    ax[2].set_xlabel("|n_z| of the grain-grain contact normals (z: axial)")
    ax[2].set_ylabel("probability density")
    ax[2].legend(loc="upper left")
    ax[2].set_title("fabric: supports lie below a deposited sphere")
    fig.suptitle("meshing.deposition: drop and roll in a cylinder (Visscher & Bolsterli 1972); every contact exact")
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    print(json.dumps(scal))


if __name__ == "__main__":
    main()
