# %% [markdown]
# # Chapter 7: triaxial compression of sand in a flexible membrane
#
# The thesis's headline experiment (ch. 7): a micro-CT image of 3,158 grains of a Martian
# regolith-like sand in an 11 mm x 22 mm latex membrane between rigid platens, compressed
# isotropically to 100 kPa, then axially to 10 % axial strain under constant confinement. The
# chapter reads the macroscopic response (q, q/p' and the volumetric strain against the axial
# strain, Fig. 7-3, and the membrane's barrelling, Fig. 7-2), checks that the averaged stress in
# the grains matches what the boundary applies, looks at the contact normals as rose diagrams
# with their fabric tensor (Figs. 7-5, 7-6) and compares the grains on the strong force chains
# with the grains that carry the highest stress (47.8 % overlap at 9.5 % strain, Fig. 7-8).
#
# This script tells the same story on the shipped scene `triaxial` (the command
# `fem-grains run triaxial --out DIR` runs it): 200 spheres of 0.5 mm deposited at random in a
# cylinder 5 grains across (drop and roll: every contact exact, as an air-pluviated sample's
# grains rest on the ones below), seated strain-free on their contacts, inside a thin-shell
# membrane of triangles. The grains are 100 x softer than the thesis's (700 MPa), so that the
# axial stage at a quasi-static rate takes 10 x fewer steps (benchmarks/triaxial_stiffness.py
# measures what that costs in accuracy). Everything it prints is read from the run's outputs
# (`summary.json`, `triaxial.csv`, `triaxial.png`, `roses.png`, `force_balance.png`, `chains.png`).
#
# Run: `.venv/bin/python demos/ch7_triaxial.py [OUT_DIR] [--quick | --full]` (or under
# `mpirun -n 2`). By default the isotropic stage of the shipped scene and 1.5 % of axial strain
# at the shipped rate (inertial number 1e-3: about 38,000 steps, 7-12 minutes on 2 cores);
# `--full` is the shipped 10 % (about 111,000 steps: 19 minutes on 2 idle cores); `--quick` a 60-grain sample with short
# stages (a smoke run of a few minutes: not quasi-static, no measured end of the hold).

# %%
import argparse
import json
import math
import sys
from pathlib import Path

import fem_grains  # noqa: F401  (MPI before dolfinx)
import numpy as np
from mpi4py import MPI

from fem_grains.meshing.membrane import cylinder_surface
from fem_grains.scene import apply_overrides, load_scene, prepare_output_dir
from fem_grains.solver.boundaries.membrane import Membrane
from fem_grains.validation.membrane import MembraneParams, run_membrane
from fem_grains.workflow import triaxial

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/ch7_triaxial")
mode = ap.add_mutually_exclusive_group()
mode.add_argument("--quick", action="store_true", help="short stages (not quasi-static): a smoke run")
mode.add_argument("--full", action="store_true", help="the shipped scene: 10 % axial strain")
args = ap.parse_args([] if "ipykernel" in sys.modules else None)
out = Path(args.out)
rank0 = MPI.COMM_WORLD.rank == 0

# %% [markdown]
# ## 1. The membrane alone (ch. 7.2): a thin cylinder under pressure
#
# The membrane is a body of its own: constant-strain triangles in a Green-strain formulation
# (large rotations, small strain), a follower pressure on its outer side, lumped mass, advanced
# by the solver's central-difference kernel. Before it wraps grains it must pass the closed form
# of a thin cylinder between frictionless platens: hoop strain (1 - nu^2) p R / (E t) with no
# axial strain. The thesis's latex: E = 125 MPa, nu = 0.49, t = 0.3 mm around R = 5.5 mm.

# %%
rec = run_membrane(MembraneParams(), MPI.COMM_WORLD, progress=False)
sc = rec["scalars"]
print(f"membrane validation: u_r = {sc['radial_displacement'] * 1e6:.3f} um against the closed form "
      f"{sc['radial_displacement_theory'] * 1e6:.3f} um ({100 * rec['max_rel_error']:.2f} %; target 1 %); "
      f"pressure work against the integral of p dV: {rec['work']['rel_error']:.1e}")

# %% [markdown]
# ## 2. The sample and its membrane
#
# The thesis's specimen is 11 mm across (3,158 grains, typical grain about 1 mm: 10-12 grains
# across, above ASTM D4767's D >= 6 d_max), and a 0.3 mm latex membrane is thin against it. The
# shipped sample is 5 grains across (0.25 mm spheres, radius 1.32 mm): to keep the thesis's hoop
# stiffness E t / R its E is scaled to 30 MPa at the 0.3 mm (neither is latex, about
# 1.4 MPa: at 0.3 mm the thesis's 125 MPa would be 68 x sigma_3 R; a latex sheet was measured to
# fold early in the axial stage, docs/triaxial.md). It is a thin shell (hinge bending,
# `membrane.bending`) that carries no in-plane compression (`membrane.wrinkling`). Its rims are
# fixed to the platens.

# %%
scene = load_scene("triaxial")
sets = ["loading.axial_strain=0.015", "output.strains=[0.005, 0.01, 0.015]"]
if args.full:
    sets = []
elif args.quick:
    sets = ["sample.n_grains=60", "loading.iso_periods=40", "loading.hold_periods=20", "loading.axial_strain=0.01",
            "loading.inertial_number=8e-3", "output.strains=[0.005, 0.01]",
            "loading.hold_end=fixed"]  # a short look, not at rest: no measured end of the hold
settings, problems = triaxial.read_scene(apply_overrides(scene, sets))
if problems:  # every problem of the scene before any work
    raise SystemExit("; ".join(problems))
ms, ld = settings.membrane, settings.loading
print(f"membrane: t = {ms.thickness * 1e3:g} mm, E = {ms.E / 1e6:g} MPa, nu = {ms.nu}, wrinkling {ms.wrinkling}; "
      f"confining pressure {ld.confining_pressure / 1e3:g} kPa, target axial strain {ld.axial_strain:g}")
surf = cylinder_surface(1.32e-3, 5.34e-3, 0.7 * 2 * settings.sample.grain_radius * settings.mesh.mr)
mem = Membrane(surf, ms.thickness, ms.E, ms.nu, ms.rho)
print(f"a membrane around such a sample: {len(surf.x)} nodes in {surf.n_rings} rings of {surf.n_theta}, "
      f"{len(surf.triangles)} triangles, own critical step {mem.stable_time_step():.3g} s")

# %% [markdown]
# ## 3. Isotropic then axial compression (ch. 7.3, Fig. 7-3)
#
# The top platen is servo-controlled to the confining pressure (the bottom one is the lab's
# fixed pedestal) while the membrane's pressure rises (a smoothstep over `iso_periods` transit
# times of the sample); the hold ends when the sample is at rest (E_K <= 1 % of E_U and the axial
# stress within 2 % of sigma_3 over a whole chunk); then the top platen moves down at the
# constant axial strain rate of the inertial number I = eps_dot d sqrt(rho / sigma_3)
# (`loading.inertial_number`) with the membrane pressure kept. The
# axial stress is the lab's sigma_3 + (F - sigma_3 A_end) / (V / H): the cell pressure on the
# area inside the membrane's rims plus the deviator load over the sample's mean section V / H
# (V enclosed by the membrane and the platens, by the divergence theorem), which is exactly the
# Love form of the pressure on the membrane and the platens' force (`triaxial.axial_stress`);
# in the isotropic stage the servo holds F = sigma_3 A_end.

# %%
if rank0:
    prepare_output_dir(out, overwrite=True, outputs=triaxial.OUTPUTS)
MPI.COMM_WORLD.barrier()
summary = triaxial.run_scene(settings, out, MPI.COMM_WORLD, progress=True)
print(f"{summary['n_grains']} grains, {summary['n_cells']} tetrahedra, membrane {summary['membrane_nodes']} "
      f"nodes; {summary['steps']} steps in {summary['wall_s']:.0f} s (set-up {summary['setup_s']:.0f} s); "
      f"the membrane took {100 * summary['membrane_time_fraction']:.0f} % of the stepping")

# %% [markdown]
# ## 4. Does the sample carry what the boundary applies? (ch. 7.3.2)
#
# At equilibrium the volume average of the grains' stress, (1/V) sum_grains int sigma dV,
# equals the boundary's: the membrane pressure radially, the platen's stress axially. Two
# boundary forms are reported: the applied one (what the issue checks, target 3 %), and the
# Love form of the forces the grains actually receive (membrane contacts and platens,
# (1/V) sym sum f (x) x), which equals the grains' average whatever the membrane carries itself.
# The difference between the two is the membrane's own share, split here into its internal
# (tension) part and the reactions of its rims on the platens.

# %%
iso = summary["isotropic_stage"]
names = ("xx", "yy", "zz")
print("end of the isotropic stage (kPa):      " + "  ".join(f"{n:>7s}" for n in names))
for key in ("average_grain_stress", "boundary_stress", "boundary_traction_stress"):
    print(f"  {key:36s}" + "  ".join(f"{v / 1e3:7.1f}" for v in iso[key][:3]))
print("  grains vs applied (%)               " + "  ".join(f"{100 * e:7.1f}" for e in iso["rel_error_diagonal"]))
print("  grains vs received (%)              "
      + "  ".join(f"{100 * e:7.1f}" for e in iso["rel_error_diagonal_vs_tractions"]))
for key, vals in iso.get("membrane_share", {}).items():
    print(f"  membrane {key:27s}" + "  ".join(f"{v / 1e3:7.1f}" for v in vals[:3]))
print(f"  E_K / E_U = {iso['kinetic_to_internal']:.2%} (quasi-static: below 1 %)")

# %% [markdown]
# ## 5. The macroscopic response and the barrelling (Figs. 7-2, 7-3)
#
# q = sigma_a - sigma_r, p' = (sigma_a + 2 sigma_r) / 3, volumetric strain from the enclosed
# volume (compression positive), the membrane's mean radius of each ring against its height.
# Axial strains here are the axial stage's (`axial_strain_shear`: from the start of the axial
# loading, as the lab counts them; the deposited sample compacts about 1 % axially before it).

# %%
rows = list(json.loads((out / "records.json").read_text())["rows"]) if rank0 else []
for frac in (0.25, 0.5, 0.75, 1.0):
    if not rows:
        break
    target = frac * rows[-1]["axial_strain_shear"]  # the axial stage's strain (the lab's)
    r = min(rows, key=lambda row: abs(row["axial_strain_shear"] - target))
    print(f"axial strain {100 * r['axial_strain_shear']:5.2f} %: q = {r['q'] / 1e3:7.1f} kPa, q/p' = {r['q_over_p']:5.2f}, "
          f"volumetric strain since the start {100 * r['volumetric_strain']:6.2f} %")
for sn in summary["snapshots"]:
    r = np.asarray(sn["profile_r"])
    print(f"barrelling at {100 * sn['axial_strain_shear']:.2f} %: membrane radius {r.min() * 1e3:.3f} to "
          f"{r.max() * 1e3:.3f} mm (mid-height {r[len(r) // 2] * 1e3:.3f} mm)")

# %% [markdown]
# ## 6. Contact normals and fabric (ch. 7.3.3, Figs. 7-5, 7-6)
#
# An active contact node is one with a normal contact force > 0; its normal is the direction of
# its nodal contact-force vector. `roses.png` has their rose diagrams in the XY, XZ and YZ
# planes at each snapshot strain; the fabric tensor <n (x) n> (trace 1) says how they lean: an
# isotropic set has 1/3 on the diagonal, axial loading gathers them along z.

# %%
for sn in summary["snapshots"]:
    phi = np.asarray(sn["fabric_tensor"])
    print(f"{100 * sn['axial_strain_shear']:.2f} %: {sn['n_active_nodes']} active contact nodes, fabric diagonal "
          f"{np.diag(phi).round(3).tolist()}, anisotropy phi_zz - (phi_xx + phi_yy) / 2 = "
          f"{phi[2, 2] - 0.5 * (phi[0, 0] + phi[1, 1]):.3f}")

# %% [markdown]
# ## 6b. Force balance between strain levels (ch. 7.3.4, Fig. 7-7)
#
# For the nodes active at two consecutive snapshot strains (the thesis: 27,674 / 49,168 / 34,057
# common nodes between 2.5, 5.5, 7.5 and 9.5 %), the change of their normal and tangential
# contact force against the change of their displacement magnitude (`force_balance.png`). The
# thesis reads the near-symmetry about zero (as many nodes gaining as losing force) as the
# balance behind the almost constant stress ratio.

# %%
for iv in summary["force_balance"]:
    if not iv["common_nodes"]:
        print(f"{iv['interval']}: no common active nodes")
        continue
    e0, e1 = (100 * e for e in iv["strains"])
    print(f"{iv['interval']} ({e0:.2f} -> {e1:.2f} % of the run's axial strain): {iv['common_nodes']} common nodes; gaining F_n "
          f"{100 * iv['fraction_gaining']['normal']:.1f} %, losing {100 * iv['fraction_losing']['normal']:.1f} %, "
          f"median dF_n {iv['d_normal_force']['median']:.3g} N (std {iv['d_normal_force']['std']:.3g}); gaining F_t "
          f"{100 * iv['fraction_gaining']['tangential']:.1f} %; mean dU {1e6 * iv['d_displacement']['mean']:.2f} um")

# %% [markdown]
# ## 7. Force chains against stress chains (ch. 7.3.5, Fig. 7-8)
#
# Force chains: the grains in grain-pair contacts whose normal force (the sum of the pair's
# nodal normal forces) exceeds 3 x the mean; stress chains: the same number of grains with the
# highest volume-mean von Mises stress (and beside it the highest major principal stress). The
# thesis found them only partly the same grains: 47.8 % at 9.5 % axial strain.

# %%
for ch in summary["force_chains_vs_stress_chains"]:
    ov, ovp = ch.get("overlap_percent"), ch.get("overlap_percent_major_principal_stress")
    fmt = lambda v: "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1f} %"  # noqa: E731
    print(f"{100 * ch['axial_strain_shear']:.2f} %: {ch.get('n_force_chain_grains', 0)} force-chain grains, overlap "
          f"with the von Mises stress chains {fmt(ov)}, with the major-principal-stress chains {fmt(ovp)}")

# %% [markdown]
# ## 8. Files
#
# `summary.json` (every figure above), `triaxial.csv` (one row per record), `triaxial.png`
# (q, q/p', volumetric strain, barrelling), `roses.png` (contact normals), `force_balance.png`
# (force changes between the snapshot strains), `chains.png` (the force and stress chains at the
# last snapshot, Fig. 7-8). The thesis's sample
# (`fem-grains run triaxial_3158 --check`) is checked but not run here: docs/triaxial.md
# projects its time to solution.
