# %% [markdown]
# # Chapter 4.2.2: normal loading of an elastic sphere (Fig. 4-3)
#
# A sphere of quartz-like glass (Table 4-1: E = 63 GPa, nu = 0.22, rho = 2.5 t/m^3,
# R = 1.1 mm) is pressed between two rigid platens. Hertz (Eq. 4-2) gives
# F = 4/3 E* sqrt(R) delta^(3/2) with E* = E / (1 - nu^2) for a sphere on a rigid flat, delta
# being the approach per contact. This script builds the model from the library's parts, one
# at a time, as a reader of the library would: mesh -> model and material -> interactions ->
# solver -> run -> comparison. `fem-grains validate hertz` runs the same model in one call
# (`fem_grains.validation.hertz.run_hertz`).
#
# Run: `.venv/bin/python demos/ch4_hertz.py [OUT_DIR]` (about a minute on one core).

# %%
import sys
import time
from pathlib import Path

import fem_grains  # noqa: F401  (loads MPI before dolfinx)
import numpy as np
from mpi4py import MPI

from fem_grains import theory
from fem_grains.meshing import assembly
from fem_grains.meshing.primitives import Refinement, SphereSpec, mesh_spheres
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane, Symmetry, smooth_ramp
from fem_grains.solver.io import FieldWriter
from fem_grains.solver.materials import LinearElastic
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.validation.hertz import HertzParams
from fem_grains.analysis.reference_sphere import sphere_between_plates_force

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/ch4_hertz")
out.mkdir(parents=True, exist_ok=True)
comm = MPI.COMM_WORLD
t0 = time.perf_counter()

# %% [markdown]
# ## 1. The mesh: what the scene needs, and no more
#
# The contact is axisymmetric and the two platens are mirror images of each other, so one
# octant of the sphere carries all the information: symmetry planes x = 0 and y = 0 through the
# contact axis, and the equatorial plane z = 0 in place of the second platen. The mesh is fine
# only where the contact is: the Hertz contact radius at the smallest approach we report
# (2 um) is a = sqrt(R delta) ~ 47 um, and contact needs elements of about a/8 to a/15 there;
# away from the contact the size grows linearly with the distance up to the size set by the
# meshing ratio MR = s / 2R (Eq. 4-1). gmsh meshes the octant (rank 0), and `assembly` makes it
# one dolfinx mesh distributed over the ranks (cell tag = body id).

# %%
p = HertzParams()  # Table 4-1 constants, MR = 0.023: the Pareto choice of benchmarks/hertz_mr.py
a_max = np.sqrt(p.R * p.delta_max)
refine = Refinement(((0.0, 0.0, p.R),), p.contact_size, 1.3 * a_max)  # fine patch at the pole
arrays = mesh_spheres([SphereSpec(p.R, p.mr, part="octant", refine=refine)]) if comm.rank == 0 else (None, None, None)
mbm = assembly.from_arrays(comm, *arrays)
print(f"contact radius at {p.delta_min * 1e6:.0f} um: {np.sqrt(p.R * p.delta_min) * 1e6:.1f} um; contact "
      f"elements {p.contact_size * 1e6:.1f} um; far elements {2 * p.R * p.mr * 1e6:.0f} um")

# %% [markdown]
# ## 2. The discrete model and its material
#
# Vector P1 Lagrange on the whole mesh, one quadrature point per tetrahedron, lumped mass from
# the material's density. The material is a plug-in of `fem_grains.solver.materials`
# (`LinearElastic` here; `J2Plastic`, or any model registered with `register_material`, would
# go in the same place).

# %%
glass = LinearElastic(p.E, p.nu, p.rho, name="sphere")
model = build_model(mbm, {int(mbm.body_ids[0]): glass})
print(f"{model.n_global_cells()} tetrahedra; dilatational wave speed {glass.wave_speed:.0f} m/s")

# %% [markdown]
# ## 3. The interactions: a moving rigid platen and three symmetry planes
#
# The top platen is a rigid plane with node-to-plane penalty contact (k_i = s E A_i^2 / V_i);
# it follows a smoothstep ramp (zero velocity at both ends) to 10 um over 24 wave transit times
# 2R/c_d, slow enough to be quasi-static. Each interaction sees only a read-only view of the
# solver and declares what it needs (`docs/interactions.md`).

# %%
t_load = p.load_periods * 2.0 * p.R / glass.wave_speed
platen = RigidPlane("top", (0.0, 0.0, p.R), (0.0, 0.0, -1.0),
                    motion=smooth_ramp((0.0, 0.0, -1.0), p.delta_max, t_load), penalty_scale=p.penalty_scale)
symmetry = [Symmetry(0), Symmetry(1), Symmetry(2)]

# %% [markdown]
# ## 4. The explicit solver and its stable step
#
# Central differences with half-step velocities (Eqs. 3-2 to 3-4). The time step is 0.9 of the
# critical step 2/omega_max (Eq. 3-5), omega_max of the whole lumped system found by power
# iteration; the contact penalty springs would shorten it, so the few contact nodes get the extra
# mass that keeps it (reported).

# %%
solver = ExplicitSolver(model, [platen], symmetry, Settings(), travel=p.delta_max)
stable = solver.prepare()
rep = solver.report()
print(f"time step {solver.dt:.3g} s (mesh-critical {stable.dt_mesh:.3g} s, element bound "
      f"{stable.dt_element_min:.3g} s at cell {stable.limiting_cell}); contact added mass "
      f"{100 * rep['contact_added_mass_fraction']:.3f} % of the sphere's")

# %% [markdown]
# ## 5. The run: histories, fields for ParaView, the energy ledger
#
# `run` advances to the end of the loading, recording the platen force and approach and every
# energy (Eq. 3-6), and writes the stress fields four times for ParaView.

# %%
fields = FieldWriter(out / "fields.xdmf", model)
try:
    hist = solver.run(t_load, n_records=p.n_records, out_dir=out, label="hertz", fields=fields,
                      field_times=[t_load * k / 4 for k in range(1, 5)])
finally:
    fields.close()
en = solver.energies
ke, ie = hist.array("kinetic"), hist.array("internal")
loaded = hist.array("top_disp") > 0.1 * p.delta_max
print(f"{solver.step_count} steps in {time.perf_counter() - t0:.1f} s; max KE/IE "
      f"{100 * np.max(ke[loaded] / ie[loaded]):.2f} %; energy balance residual {abs(en.residual()) / en.scale():.1e}")

# %% [markdown]
# ## 6. Two errors, kept apart
#
# Hertz is a half-space theory; a finite sphere is stiffer. The converged static P2
# axisymmetric solution of the finite sphere (`reference_sphere`) separates the error of the
# numerics (explicit FE against that reference) from the theory's own error (reference against
# Hertz). The platen force is the octant's times 4.

# %%
d, f = hist.array("top_disp"), hist.array("top_force")
report = [2e-6, 5e-6, 10e-6]
idx = [int(np.argmin(abs(d - target))) for target in report]
ref = sphere_between_plates_force(d[idx], p.R, p.E, p.nu)["force"]
for i, fr in zip(idx, ref):
    fh = float(theory.hertz_force(d[i], p.R, p.E, p.nu))  # Eq. 4-2
    print(f"delta {d[i] * 1e6:5.2f} um: uFE {f[i]:7.3f} N, reference {fr:7.3f} N, Hertz {fh:7.3f} N "
          f"-> discretisation {100 * (f[i] / fr - 1):+.2f} %, theory {100 * (fr / fh - 1):+.2f} %")

# %% [markdown]
# Over the whole reported range 2-10 um, and the chart of Fig. 4-3b (the validation framework's
# standard chart: the computed curve against theory and reference, with their differences):

# %%
from fem_grains.validation.framework import Curve, curve_chart  # noqa: E402

m = (d >= p.delta_min * (1 - 1e-9)) & (d <= p.delta_max * (1 + 1e-9))
f_ref = sphere_between_plates_force(d[m], p.R, p.E, p.nu)["force"]
f_hertz = theory.hertz_force(d[m], p.R, p.E, p.nu)
print(f"largest discretisation error over 2-10 um: {100 * np.max(np.abs(f[m] / f_ref - 1)):.2f} %")
if comm.rank == 0:
    png = curve_chart(out / "fig4-3b.png", d[m] * 1e6,
                      [Curve(f_hertz, "k-", "Hertz, Eq. 4-2"), Curve(f_ref, "b--", "finite sphere (static P2 reference)"),
                       Curve(f[m], "r.", f"explicit uFE, MR = {p.mr}")],
                      [Curve(f[m] / f_ref - 1, "g-", "uFE vs reference (discretisation)"),
                       Curve(f_ref / f_hertz - 1, "b--", "reference vs Hertz (theory)")],
                      xlabel="approach per contact (um)", ylabel="normal force (N)",
                      title="Normal loading of an elastic sphere (cf. Fig. 4-3b)")
    print(f"chart {png}; fields for ParaView: {out / 'fields.xdmf'}")
