"""Chapter 2 of the thesis on a synthetic sample: from a grey micro-CT volume to force chains.

Run: ``python demos/ch2_fabric.py [OUTPUT_FOLDER]`` (default ``./out/ch2_fabric``); about a
minute. The thesis's Reigate sand tomograms are not available, so we make a sample with known
truth, analyse it exactly as ``fem-grains image analyze`` would, and compare with the truth.
"""

# %% [markdown]
# ## 1. A synthetic micro-CT volume
# A dense random packing of polydisperse spheres, 30 voxels per diameter (the thesis had ~60),
# voxel size 5 um, with partial-volume blur and noise (contrast-to-noise ratio 8). The generator
# returns the grey image, the true labels and the true contacts (pairs, normals, areas).

# %%
import sys
import time
from pathlib import Path

import numpy as np

import fem_grains  # noqa: F401
from fem_grains.imaging import analyze, fabric, plots, synthetic

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/ch2_fabric")
out.mkdir(parents=True, exist_ok=True)
t0 = time.perf_counter()
sample = synthetic.sphere_packing((130, 130, 130), diameter_vox=30, seed=7)
print(f"{sample.n_grains} grains, {len(sample.pairs)} true contacts, image {sample.image.shape}")

# %% [markdown]
# ## 2. The whole analysis (ch. 2.2.3, 3.2.1, 2.3, 2.4)
# Threshold (two-Gaussian fit and Otsu), distance map, watershed with T = 0.04 and l = 0.2,
# contacts with 26-connectivity, morphology, fabric tensors, networks; files go to `out`.

# %%
res = analyze.analyze_volume(sample.image, sample.voxel_size, out, connectivity=26, progress=False)
th = res["threshold"]
print(f"thresholds: two-Gaussian {th['gaussian']:.3f}, Otsu {th['otsu']:.3f}")
print(f"segmented {res['n_grains']} grains (true {sample.n_grains}), {res['n_contacts']} contacts")

# %% [markdown]
# ## 3. Fabric (Eq. 2-1)
# A random packing is nearly isotropic: Phi1 - Phi3 is small, and beta (inclination of the
# major eigenvector) is then ill defined. Compare with the fabric of the true normals.

# %%
fn = res["fabric_normals"]
ft = fabric.fabric_tensor(sample.normals)
print(f"CNV fabric: eigenvalues {np.round(fn['eigenvalues'], 3)}, anisotropy {fn['anisotropy']:.3f}, "
      f"beta {fn['beta_deg']:.0f} deg; truth anisotropy {ft.anisotropy:.3f}")

# %% [markdown]
# ## 4. The 6-connectivity bias (ch. 2.3.1)
# Grains touching along <111> at sub-voxel gaps share only voxel corners: 6-connectivity (the
# thesis) misses them, 26-connectivity (its suggested fix) finds them. Rose diagrams of both.

# %%
from fem_grains.imaging import contacts

bcc = synthetic.lattice_packing("bcc", 2, 30, gap_vox=0.3, noise=0)
for conn in (6, 26):
    c = contacts.find_contacts(bcc.labels, bcc.voxel_size, conn, min_links=0)
    print(f"BCC point contacts found with {conn}-connectivity: {len(c.pairs)} of {len(bcc.pairs)}")
c6 = analyze.analyze_volume(sample.labels, sample.voxel_size, None, labelled=True, connectivity=6,
                            progress=False)["_data"]["contacts"]
plots.rose_plot(out / "rose_normals_6conn.png", c6.normal, c6.area_voxels, "contact area (voxels)",
                "CNV, 6-connectivity (true labels)")

# %% [markdown]
# ## 5. Networks (Table 2-4) and the vectorial volume (Figs. 2-14 to 2-19)
# Grains in 3-cycles form the truss network; those with near-vertical (35 degrees) truss
# contacts below and above their centroid form force chains. An unloaded random packing has few
# vertical columns, so the force-chain percentage is far below the thesis's 54 %.

# %%
print("Table 2-4 row (random packing):", res["table_2_4"])
print(f"column density per 60^2-voxel section: {res['column_density_per_section']:.2f}")

# %% [markdown]
# ## 6. A fabric with vertical columns
# An FCC array with its [011] direction vertical has, for every grain, a contact straight
# above and one straight below inside 3-cycles: the interior grains all satisfy both criteria
# and the vectorial volume shows straight columns. Its figures go to `out/fcc_011/`.

# %%
fcc = synthetic.lattice_packing("fcc", 3, 30, vertical="110")
res2 = analyze.analyze_volume(fcc.image, fcc.voxel_size, out / "fcc_011", progress=False)
print("Table 2-4 row (FCC, [011] vertical):", res2["table_2_4"])
print(f"CNV beta = {res2['fabric_normals']['beta_deg']:.0f} deg, column density "
      f"{res2['column_density_per_section']:.2f} per 60^2 voxels")
print("figures:", sorted(p.name for p in out.glob("*.png")))
print(f"done in {time.perf_counter() - t0:.0f} s")
