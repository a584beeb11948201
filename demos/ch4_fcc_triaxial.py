"""Chapter 4.3 of the thesis: an FCC array of spheres under triaxial compression (Figs. 4-7 to 4-11).

Run: ``python demos/ch4_fcc_triaxial.py [OUTPUT_FOLDER] [--mu MU] [--plastic]`` (default
``./out/ch4_fcc``; a few minutes per run on one core). It tells ch. 4.3 on the sample that
represents the infinite array exactly: the FCC unit cell with its six faces as mirror planes.

1. the packing and Thornton's failure criterion (Eq. 4-7) -- and why it is an upper bound;
2. the triaxial test: isotropic compression to 50 kPa, axial strain at constant lateral stress,
   failure when the horizontal contacts open (Fig. 4-7a);
3. (``--plastic``) elastic against elastic-plastic grains (yield 100 MPa): failure stress,
   external work (Fig. 4-8), internal and recoverable energy, plastic and frictional
   dissipation (Fig. 4-9), dissipated-energy indices (Fig. 4-11).

The mu sweep of Fig. 4-7b, the rigid-wall samples and the mesh convergence are in
docs/thornton.md (``fem-grains validate thornton --sweep``).
"""

# %% [markdown]
# ## 1. The FCC array and Eq. 4-7
# Spheres of radius R touch 12 neighbours along the face diagonals of a cube of side
# a = 2 sqrt(2) R. Loaded along the cube axes (sigma_1 on z), a sphere carries 4 "horizontal"
# contacts (normals in the xy plane: they carry only sigma_2, sigma_3) and 8 inclined ones.
# Equilibrium of one sphere (Love's average over its volume a^3/4) gives
# sigma_1 / sigma_3 = 2 (N + T) / (N - T + N_h) with N, T the normal and tangential force of the
# inclined contacts and N_h the horizontal normal force. With N_h >= 0 and T <= mu N this is at
# most 2 (1 + mu)/(1 - mu): Eq. 4-7 (Thornton 1979), reached when the horizontal contacts open and
# the inclined ones slide.

# %%
import argparse
import json
from pathlib import Path

import fem_grains  # noqa: F401
from mpi4py import MPI

from fem_grains import theory
from fem_grains.meshing.packings import fcc_lattice_constant, fcc_sites, touching_pairs
from fem_grains.validation import thornton

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/ch4_fcc")
ap.add_argument("--mu", type=float, default=0.22)
ap.add_argument("--plastic", action="store_true", help="also run the elastic-plastic grains (ch. 4.3.3)")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
R = 1.1e-3
sites = fcc_sites(2, 2, 2, R)
print(f"a = {fcc_lattice_constant(R) * 1e3:.3f} mm; a 2x2x2-cell array holds {len(sites)} spheres and "
      f"{len(touching_pairs(sites, R))} contacts")
print(f"Eq. 4-7: sigma_1 = {theory.thornton_fcc_sigma1(50e3, args.mu) / 1e3:.1f} kPa at mu = {args.mu}, "
      "sigma_2 = sigma_3 = 50 kPa")

# %% [markdown]
# ## 2. The triaxial test on the unit cell of the infinite array (Fig. 4-7a)
# 8 octant and 6 half spheres; the faces x, y, z = 0 are fixed mirror planes, the opposite ones
# move as rigid plates: loaded by sigma_3 times their current area (lateral faces; the axial
# face too during the isotropic stage), then the axial face is displaced at a constant strain
# rate. The mesh is refined to 8 um at the contact points (Table 4-1 grains; the convergence in
# docs/thornton.md), the rest is coarse: only the contact geometry matters for Eq. 4-7.

# %%
comm = MPI.COMM_SELF
p = thornton.ThorntonParams(mu=args.mu)
rec = thornton.run_thornton(p, comm, progress=True)
(out / "thornton.json").write_text(json.dumps(rec, indent=1))
thornton.plot(rec, out / "thornton.png")
print(thornton.CASE.summary_line(rec))
sc = rec["scalars"]
print(f"failure at axial strain {sc['axial_strain_failure']:.2e} after shearing started; "
      f"sigma_3 held within {100 * sc['servo_sigma3_max_rel_dev']:.1f} %; added mass {100 * sc['added_mass_fraction']:.0f} % "
      f"(contact nodes and the smallest elements), KE/IE {100 * sc['max_kinetic_to_internal_shear']:.1f} %")

# %% [markdown]
# ## 3. Elastic against elastic-plastic grains (ch. 4.3.3)
# The same test with J2 plasticity (yield 100 MPa, isotropic hardening to 200 MPa at a plastic
# strain of 0.05). The Hertz pressure at 50 kPa is about 400 MPa at these contacts: they yield
# during the isotropic stage already, and the energies tell how much of the work is stored.

# %%
if args.plastic:
    q = thornton.ThorntonParams(mu=args.mu, yield_stress=100e6)
    rec_p = thornton.run_thornton(q, comm, progress=True)
    (out / "thornton_plastic.json").write_text(json.dumps(rec_p, indent=1))
    print(thornton.CASE.summary_line(rec_p))
    for f in thornton.plot_energy_comparison({"elastic": rec, "elastic-plastic": rec_p}, out / "thornton"):
        print("chart", f)
