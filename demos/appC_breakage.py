"""Appendix C of the thesis: the tensile strength of a grain in Hertzian response (Table C-2, Fig. C-2).

Run: ``python demos/appC_breakage.py [OUTPUT_FOLDER] [--mr MR] [--chi X ...]`` (default
``./out/appC``, MR 0.09 and the five chi of Table C-2: about 15 minutes on one shared core;
``--chi 49`` alone: 3 minutes). The story of the appendix:

1. Christensen's criterion (Eq. C-1) with chi = |sigma_c| / sigma_t - 1 (Eq. C-3) gives the
   tensile strength of each row of Table C-2 (Eq. C-4, whose printed sign is wrong).
2. Russell & Muir Wood's approximate strength of a sphere (Eq. C-5 with a(mu) of Eq. C-6 and the
   Hertz contact angle, Eqs. C-7 and C-8 with their typesetting corrected) barely depends on chi.
3. A sphere of the elastic-damage material (tensile cracking and compressive crushing, crack
   band) is crushed between rigid platens: it follows Hertz, cracks at the contact edge almost
   at once without breaking, and splits at a peak force that falls with chi as Table C-2 does
   (Fig. C-2); the peak against the table and against Russell & Muir Wood.
4. ``--assembly``: breakage in an assembly (the shipped scene ``oedometer_crushable``: damage
   grains in the oedometer, a few minutes on two cores): eroded cells leave the model, the
   grains' surfaces are rebuilt from the remaining cells so that fragments keep touching, and
   the stress-strain curve falls where grains crush; the broken grains and the mass lost.
"""

# %%
import argparse
from pathlib import Path

import fem_grains  # noqa: F401
from mpi4py import MPI

from fem_grains import theory
from fem_grains.validation import breakage

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/appC")
ap.add_argument("--mr", type=float, default=0.09)
ap.add_argument("--chi", type=float, nargs="+", default=None, help="chi values (default: Table C-2's five)")
ap.add_argument("--assembly", action="store_true", help="also run the oedometer_crushable scene (section 4)")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Eqs. C-3, C-4: strengths; Eq. C-5: Russell & Muir Wood

# %%
R, E, nu = 1.1e-3, 63e9, 0.3
print("chi   sigma_t (MPa)   Table C-2 (N)   Russell & Muir Wood (N)")
for chi, sc, st, F in theory.TABLE_C2:
    s = theory.christensen_strengths(sc, chi)
    print(f"{chi:4.0f}   {float(s['sigma_t']) / 1e6:12.0f}   {F:13.0f}   "
          f"{float(theory.russell_muir_wood_force(st, chi, R, E, nu)):10.1f}")

# %% [markdown]
# ## Fig. C-2 and Table C-2: the damage sphere

# %%
if args.chi is None:  # the sweep: one mesh and one parameter set for the five chi
    rec = breakage.run_breakage(breakage.BreakageParams(mr=args.mr, sweep=True), MPI.COMM_SELF, progress=True)
    print(breakage.summary_line(rec))
    print(f"figure: {breakage.plot(rec, out / 'tableC-2.png')}")
else:
    for chi in args.chi:
        rec = breakage.run_breakage(breakage.BreakageParams(chi=chi, mr=args.mr), MPI.COMM_SELF, progress=True)
        print(breakage.summary_line(rec))
        print(f"figure: {breakage.plot(rec, out / f'figC-2_chi{chi:g}.png')}")

# %% [markdown]
# ## Breakage in an assembly: the oedometer with damage grains (``oedometer_crushable``)
#
# The same material in a sample: about 10 grains of the default synthetic sand with
# sigma_c = 100 MPa and chi = 9 (sigma_t = 10 MPa), seated at 5 kPa and compressed to 1 %
# vertical strain. A cell whose damage reaches the erosion limit leaves the model; the surfaces
# are rebuilt from the remaining cells (``fem_grains.solver.active_surface``) and every piece of a
# split grain is a contact body of its own. The crushing is a dynamic event: the summary says how
# far from quasi-static the collapse is (E_K / E_U over the loading).

# %%
if args.assembly:
    from fem_grains.scene import load_scene, prepare_output_dir
    from fem_grains.workflow.grains import OUTPUTS, resolve, run_scene

    sub = out / "oedometer_crushable"
    if MPI.COMM_WORLD.rank == 0:
        prepare_output_dir(sub, overwrite=True, outputs=OUTPUTS)
    summary = run_scene(resolve(load_scene("oedometer_crushable")), sub, MPI.COMM_WORLD, progress=True)
    b = summary["breakage"]
    print(f"peak vertical stress {summary['max_vertical_stress'] / 1e6:.2f} MPa, at the end "
          f"{summary['vertical_stress'] / 1e6:.2f} MPa (vertical strain {summary['final_vertical_strain']:.3f})")
    print(f"{b['eroded_cells']} cells eroded in {b['grains_with_eroded_cells']} grains "
          f"({100 * b['mass_lost_fraction']:.2f} % of the mass); {b['broken_grains']} grain(s) split into "
          f"{b['fragments_of_broken_grains']} fragments: masses {b['fragment_masses_kg']}")
    print(f"max E_K / E_U over the loading {summary['max_kinetic_to_internal']:.3g}; pictures: "
          f"{sub / 'sections.png'}, {sub / 'grains3d.png'}; per-grain fragments in {sub / 'grains.csv'}")
