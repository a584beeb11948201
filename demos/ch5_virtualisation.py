# %% [markdown]
# # Chapter 5: a grain from photographs, and its compression between two platens
#
# The thesis photographs a sand grain on a rotating stage (25 photographs 7.2 degrees apart),
# reconstructs it as the intersection of the silhouettes' prisms (a visual hull), meshes it,
# puts it in a stable position between two rigid platens and compresses it (Figs. 5-12 to 5-15):
# the force rises slowly at first (the pre-Hertzian stretch, up to F_N ~ 2 N, delta_i) and then
# stiffens; an elastic-perfectly plastic grain (yield 100 MPa) is softer. This script tells the
# story end to end with a synthetic irregular grain whose photographs are made here:
# photographs -> hull -> mesh -> resting position -> compression curve -> elastic against
# elastic-plastic.
#
# Run: `.venv/bin/python demos/ch5_virtualisation.py [OUT_DIR]` (default out/ch5_virtualisation;
# a few minutes on one core). The same steps from the command line:
#   fem-grains virtualise OUT/photos --pixel-size 8um --out OUT/virtualise
#   fem-grains run grain_compression --set input.virtualise=OUT/virtualise --out OUT/elastic
#   fem-grains run grain_compression --set input.virtualise=OUT/virtualise --set material.model=elastic_plastic --out OUT/plastic

# %%
import json
import sys
import time
from pathlib import Path

import fem_grains  # noqa: F401  (loads MPI before dolfinx)
import imageio.v3 as iio
import numpy as np
from mpi4py import MPI

from fem_grains.imaging.synthetic_photographs import irregular_grain, render_union_photographs, union_volume
from fem_grains.scene import apply_overrides, load_scene, resolve_scene
from fem_grains.workflow.grain_compression import run_scene
from fem_grains.workflow.virtualise import virtualise

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/ch5_virtualisation")
out.mkdir(parents=True, exist_ok=True)
comm = MPI.COMM_WORLD
t_start = time.perf_counter()

# %% [markdown]
# ## 1. Photographs of an irregular grain on a rotating stage
#
# The grain is a union of five overlapping ellipsoids, about 0.8 mm long (LBS1 of Fig. 5-12 is
# 0.815 mm): bumps and re-entrant corners no ellipsoid has. 25 orthographic photographs, the
# grain turned by 7.2 degrees between them about the image's vertical centre line, 8 um pixels,
# partial pixels, noise, 8-bit grey levels: the convention `fem-grains virtualise` reads.

# %%
px, n_photos = 8e-6, 25
parts = irregular_grain(0.8e-3, n_bumps=4, seed=3)
photos = out / "photos"
if comm.rank == 0:
    photos.mkdir(exist_ok=True)
    images = render_union_photographs(parts, np.arange(n_photos) * np.pi / n_photos, px, (140, 160), seed=1)
    for i, im in enumerate(images):
        iio.imwrite(photos / f"grain_{i:02d}.png", im.astype(np.uint8))
v_true = union_volume(parts, 4e-6)
print(f"{n_photos} photographs in {photos}; true grain volume {v_true * 1e9:.4f} mm^3")

# %% [markdown]
# ## 2. Silhouettes -> visual hull -> tetrahedral mesh
#
# Otsu threshold per photograph, the largest silhouette, carving on a voxel grid of the pixel
# size; the hull is meshed through the labels-to-mesh path. The hull cannot see the grain's
# concavities (a visual hull is the largest shape with these silhouettes), so it holds a few
# per cent more than the grain; with 25 views it has converged (Fig. 5-7).

# %%
vdir = out / "virtualise"
summary_v = None
if comm.rank == 0:
    summary_v = virtualise(photos, px, vdir, progress=False)
summary_v = comm.bcast(summary_v, root=0)
conv = summary_v["convergence"]
print(f"hull {summary_v['volume_hull'] * 1e9:.4f} mm^3 = {summary_v['volume_hull'] / v_true:.4f} x the true volume; "
      f"mesh {summary_v['volume_mesh'] * 1e9:.4f} mm^3 ({summary_v['mesh']['n_cells']} tetrahedra); "
      f"D_eq {summary_v['diameter_equivalent'] * 1e6:.0f} um, sphericity {summary_v['sphericity']:.3f}")
print("hull volume against photographs used: " + ", ".join(
    f"{n}: {v / conv['volume_hull'][-1]:.3f}" for n, v in zip(conv["n_photographs"], conv["volume_hull"]) if v))

# %% [markdown]
# ## 3. Resting position and compression, elastic and elastic-perfectly plastic
#
# The shipped scene `grain_compression` (E = 100 GPa, nu = 0.22, friction 0.2 on the platens):
# the grain, put down on the lower platen in the orientation it was photographed in, tips over
# onto the face of its convex hull its centroid stands on; the platens close by 40 um. The
# same run with `material.model = "elastic_plastic"` (J2, perfectly plastic at 100 MPa).

# %%
def _um(x):
    return "not reached" if x is None else f"{x * 1e6:.2f} um"


runs = {}
for model in ("elastic", "elastic_plastic"):
    scene = apply_overrides(load_scene("grain_compression"),
                            [f"input.virtualise={vdir.resolve()}", f"material.model={model}"])
    runs[model] = run_scene(resolve_scene(scene), out / model, comm=comm, progress=False)
    s = runs[model]
    print(f"{model}: seated {s['seating']['rotation_deg']:.1f} deg from the photographed orientation "
          f"({s['seating']['rolls']} tips); delta_i (F > {s['seating_force']:g} N) = "
          f"{_um(s['delta_i'])}, rotation while loading {s['rotation_max_deg']:.2f} deg; "
          f"F({s['travel'] * 1e6:.0f} um) = {s['force_max']:.1f} N; contact areas at the end "
          f"{s['contact_area_end']['bottom'] * 1e12:.0f} / {s['contact_area_end']['top'] * 1e12:.0f} um^2; "
          f"{s['n_cells']} tetrahedra, {s['steps']} steps, {s['wall_s']['total']:.0f} s")

# %% [markdown]
# ## 4. Elastic against elastic-plastic (cf. Figs. 5-13 and 5-15)

# %%
if comm.rank == 0:
    import csv

    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for model, style in (("elastic", "r-"), ("elastic_plastic", "b-")):
        rows = list(csv.DictReader(open(out / model / "force_displacement.csv")))
        d = np.array([float(r["approach_m"]) for r in rows]) * 1e6
        f = np.array([float(r["force_N"]) for r in rows])
        s = runs[model]
        ax.plot(d, f, style, label=f"{model.replace('_', '-')}: delta_i = {_um(s['delta_i'])}")
    ax.axhline(2.0, color="0.6", lw=0.8)
    ax.set_xlabel("platen displacement (um)")
    ax.set_ylabel("normal force (N)")
    ax.set_title("synthetic irregular grain between two rigid platens", fontsize=10)
    ax.legend(fontsize=8)
    png = save_figure(fig, out / "ch5_compression.png")
    record = {"true_volume": v_true, "volume_hull": summary_v["volume_hull"], "volume_mesh": summary_v["volume_mesh"],
              "hull_over_true": summary_v["volume_hull"] / v_true,
              "runs": {m: {k: runs[m][k] for k in ("delta_i", "force_max", "rotation_max_deg", "contact_area_end",
                                                   "n_cells", "steps", "wall_s")} | {"seating": runs[m]["seating"]}
                       for m in runs},
              "wall_s": time.perf_counter() - t_start}
    (out / "ch5_virtualisation.json").write_text(json.dumps(record, indent=1, default=float))
    print(f"chart {png}; record {out / 'ch5_virtualisation.json'}; total {record['wall_s']:.0f} s")
