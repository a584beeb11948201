# %% [markdown]
# # Chapter 3.3: a sample of sand in an oedometer, from the image to the stress in every grain
#
# The thesis's case study (ch. 3.3) takes a micro-CT image of intact Reigate sand, segments and
# meshes its 630 grains, and compresses them in an oedometer in Abaqus/Explicit: fixed lateral
# walls, the top platen under vertical displacement control to a vertical strain of 0.1
# (Fig. 3-6). It then checks that the explicit dynamics stayed quasi-static (kinetic against
# internal energy, Fig. 3-7), reads the macroscopic response at the top platen (Figs. 3-9,
# 3-10), splits the work into frictional and plastic dissipation (Figs. 3-11, 3-12), and looks
# inside the grains: the von Mises field (Fig. 3-13), the active contacts, the rigid-body
# motion and the inertia tensor of single grains (Table 3-1), and the stress history at chosen
# material points (Fig. 3-15).
#
# This script tells the same story on the shipped scene `default` (the command
# `fem-grains run default --out DIR` does the same run): a synthetic sand-like image of a few
# dozen irregular grains, segmented, meshed and compressed. Everything it prints is read from
# the run's outputs (`summary.json`, `history.h5`, `grains.csv`).
#
# Run: `.venv/bin/python demos/ch3_oedometer.py [OUT_DIR] [--quick]` (the default scene takes a
# few minutes on two cores; `--quick` loads a smaller, shorter version in about a minute).

# %%
import argparse
import json
import sys
from pathlib import Path

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
from mpi4py import MPI

from fem_grains.scene import apply_overrides, load_scene, prepare_output_dir
from fem_grains.workflow.grains import OUTPUTS, resolve, run_scene
from fem_grains.workflow.plots import read_history

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/ch3_oedometer")
ap.add_argument("--quick", action="store_true", help="about 15 grains, 3 % strain, a shorter loading")
args = ap.parse_args([] if "ipykernel" in sys.modules else None)
out = Path(args.out)

# %% [markdown]
# ## 1. The scene
#
# One TOML file holds the whole experiment (`fem-grains scene show default`). The grains come
# from the synthetic generator because the thesis's image is not available: irregular grains
# with smooth random bumps and a concave dent on a dense sphere packing, rendered as a grey
# image with partial-volume blur and noise, then segmented exactly as a scan would be
# (two-Gaussian threshold, distance map, watershed with T = 0.04 and l = 0.2, ch. 3.2.1). The
# voxel is 12.5 um and the grains 24 voxels across, so they are 300 um: the d50 of Reigate
# sand. Meshing shrinks each grain's surface a little at its image contacts (so that no two
# meshes overlap), and a strain-free initial adjustment then moves the surface nodes of each
# image contact back onto the neighbouring grain (within half a voxel): the sample that is
# loaded is the sample in the image, touching where the image says the grains touch.
# The material is the thesis's (ch. 3.3.1): E = 100 GPa, nu = 0.15, yield at 10 MPa hardening
# to 110 MPa at a plastic strain of 0.05; inter-particle friction 0.23.

# %%
scene = load_scene("default")
if args.quick:
    scene = apply_overrides(scene, ["input.synthetic.n_grains=15", "loading.vertical_strain=0.03",
                                    "loading.transit_times=300", "output.probe_grains=[1, 2]"])
settings = resolve(scene)  # typed settings; every problem of the scene would be reported here, before any work
m = settings.materials.default
print(f"material: E = {m['E'] / 1e9:g} GPa, nu = {m['nu']}, hardening table {m['hardening']}")
print(f"loading: vertical strain {settings.loading.vertical_strain} in "
      f"{settings.loading.transit_times:g} wave transit times of the sample")

# %% [markdown]
# ## 2. Image -> grains -> meshes -> oedometer -> stresses
#
# `run_scene` does every stage and writes every output. The explicit solver's step is 0.9 of the
# critical step 2/omega_max (Eq. 3-5) with the contact penalty springs closed (contact nodes get
# a little mass, below 1 % of the total, so that the springs cost less of the step). First the
# seating, as in a laboratory: the top platen comes down under force control to 5 kPa and the
# sample comes to rest; strains count from there. Then the loading: the platen moves as fast as
# keeps the sample's kinetic energy at a small fraction of the work done on it (ramp
# "kinetic_bound"), so the loading time comes out of the sample's own stiffness. A light
# mass-proportional damping takes out the rattling of grains that no neighbour holds yet; its
# work is booked in the energy ledger like everything else (Eq. 3-6).

# %%
if MPI.COMM_WORLD.rank == 0:
    prepare_output_dir(out, overwrite=True, outputs=OUTPUTS)
summary = run_scene(settings, out, MPI.COMM_WORLD, progress=True)
h = read_history(out / "history.h5")
print(f"{summary['n_grains']} grains, {summary['n_cells']} tetrahedra, {summary['steps']} steps, "
      f"{summary['wall_s']:.0f} s wall")
adj, seat = summary["initial_adjustment"], summary["seating"]
print(f"initial adjustment: {adj['nodes_moved']} nodes moved, at most {adj['max_move_voxels']:.2f} voxel, grain "
      f"volumes changed by at most {100 * adj['max_grain_volume_change']:.2f} %; "
      f"{100 * summary['image_contacts_active_fraction']:.0f} % of the image's contacts active after the seating")
print(f"seating: {seat['steps']} steps to {seat['stress_Pa'] / 1e3:.1f} kPa; loading over "
      f"{summary['loading_transit_times']:.0f} transit times of the sample")

# %% [markdown]
# ## 3. Was it quasi-static? (ch. 3.3.2, Fig. 3-7)
#
# The thesis's check: the kinetic energy stays near zero while the internal energy grows. Here
# it is measured over every record of the loading, from the seated state (the seating has its
# own figure: the platen finds the sample there), and the energy balance
# E_K + E_U + dissipation = W_ext (Eq. 3-6) closes to the residual printed.

# %%
en = summary["energies"]
print(f"max E_K / E_U = {summary['max_kinetic_to_internal']:.3g} over the loading (quasi-static: "
      f"{summary['quasi_static']}; {summary['max_kinetic_to_internal_seating']:.3g} during the seating), "
      f"{summary['max_kinetic_to_internal_loaded']:.3g} once the platen carries half "
      f"its peak stress; energy balance residual {summary['energy_balance_residual']:.2e} of the external work")
print(f"external work {en['external_work']:.3e} J = internal {en['internal']:.3e} J (of which plastic "
      f"{en['plastic_dissipation']:.3e} J) + friction {en['friction_dissipation']:.3e} J + damping "
      f"{en['damping']:.3e} J + kinetic {en['kinetic']:.3e} J")

# %% [markdown]
# ## 4. The macroscopic response at the top platen (Figs. 3-9, 3-10)
#
# Stress = platen force / cross-section; strain = platen displacement / sample height.

# %%
for frac in (0.25, 0.5, 0.75, 1.0):
    i = int(np.argmin(abs(h["vertical_strain"] - frac * summary["final_vertical_strain"])))
    print(f"vertical strain {h['vertical_strain'][i]:.4f}: stress {h['vertical_stress'][i] / 1e6:8.3f} MPa, "
          f"platen force {h['top_platen_force'][i]:8.3f} N, bottom {h['bottom_force'][i]:8.3f} N")

# %% [markdown]
# ## 5. Where the work goes: friction and plasticity (Figs. 3-11, 3-12)
#
# The thesis found the plastic dissipation an order of magnitude above the frictional one in 1D
# compression.

# %%
ratio = en["plastic_dissipation"] / max(en["friction_dissipation"], 1e-300)
print(f"plastic / frictional dissipation at the end: {ratio:.3g}")

# %% [markdown]
# ## 6. Inside the grains (ch. 3.3.4, Table 3-1)
#
# Active contacts are surface nodes with a contact pressure > 0 (N_CA per grain). The rigid-body
# part of each grain's motion is the best rigid fit of its nodes (translation of the centre of
# mass, rotation by the Kabsch construction); what is left is its deformation. The inertia
# tensor (Eq. 3-8) and its principal moments describe the shape's resistance to rotation. As in
# Table 3-1, the four grains with the most active contacts:

# %%
g = summary["per_grain"]
order = np.argsort(g["n_active_contacts"])[::-1][:4]
print(" label  N_CA  vm_mean(MPa)  vm_max(MPa)  |t|(um)  rot(deg)  I1, I2, I3 (1e-15 kg m^2)")
for i in order:
    t = np.linalg.norm([g["translation_x"][i], g["translation_y"][i], g["translation_z"][i]]) * 1e6
    eig = [g[f"inertia_eig{k}"][i] * 1e15 for k in (1, 2, 3)]
    print(f"{g['label'][i]:6d} {g['n_active_contacts'][i]:5d} {g['von_mises_mean'][i] / 1e6:12.2f} "
          f"{g['von_mises_max'][i] / 1e6:12.2f} {t:8.2f} {g['rotation_angle_deg'][i]:9.3f}  "
          + ", ".join(f"{e:.3g}" for e in eig))
quiet = int(np.sum(np.asarray(g["von_mises_mean"]) < 0.01 * max(g["von_mises_mean"])))
print(f"{quiet} of {summary['n_grains']} grains carry less than 1 % of the largest mean stress: the "
      "heterogeneous force network of Fig. 3-13")

# %% [markdown]
# ## 7. Files
#
# `report.html` shows the pictures: `sections.png` (von Mises on a vertical and a horizontal
# section through the stressed grains, Fig. 3-13), `chains.png` (the force chains and the most
# stressed grains), `grains3d.png`, and the thesis's charts; `fields.xdmf` opens in ParaView;
# `grains.csv` is the per-grain table.

# %%
print(json.dumps({"out": str(out), "files": summary["files"]}, indent=1))
