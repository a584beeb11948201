"""Appendix B of the thesis: torsion of an elastic and an elastic-plastic sphere (Figs. B-5, B-7 to B-9).

Run: ``python demos/appB_torsion.py [OUTPUT_FOLDER] [--mr MR] [--elastic-only]`` (default
``./out/appB``, MR 0.09: a few minutes on one core). D = 2.2 mm, E = 63 GPa, nu = 0.3, mu = 0.22; the
sphere, held by a rigid core of radius R/4 (Fig. B-3), is pressed by a rigid frictional platen
through 10 um (about 95 N) and the platen is then twisted by 0.04 rad. The moment-twist curve
(Fig. B-5) is compared with Lubkin's exact solution (Eqs. B-1/B-2 with complete elliptic
integrals; Eq. B-2 as printed is wrong, see docs/theory.md) and with Deresiewicz's Eq. B-3.

Sec. B.3 (Figs. B-7 to B-9): the sphere is given J2 plasticity with linear hardening (Table B-2:
yield 100 MPa, E_t = 20 GPa read as the elastic-plastic tangent), a servo holds the normal force
at 95 N (the thesis found its approach by trial and error), and the platen is twisted by 0.04
rad; the same is done for the elastic sphere at 95 N, and the contact radii, the moments and the
normalised moment against Deresiewicz's Eq. B-3 are compared
(:mod:`fem_grains.validation.torsion_appB_plastic`).
"""

# %%
import argparse
from pathlib import Path

import fem_grains  # noqa: F401
from mpi4py import MPI

from fem_grains.validation import torsion_appB, torsion_appB_plastic

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/appB")
ap.add_argument("--mr", type=float, default=0.09)
ap.add_argument("--elastic-only", action="store_true", help="only Fig. B-5")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## Fig. B-5: elastic moment-twist curve

# %%
p = torsion_appB.TorsionAppBParams(mr=args.mr)
rec = torsion_appB.run_torsion_appb(p, MPI.COMM_SELF, progress=True)
print(torsion_appB.CASE.summary_line(rec))
torsion_appB.plot(rec, out / "figB-5.png")
print(f"figure: {out / 'figB-5.png'}")

# %% [markdown]
# ## Figs. B-7 to B-9: elastic against elastic-plastic sphere at a servo force of 95 N

# %%
if not args.elastic_only:
    pp = torsion_appB_plastic.TorsionAppBPlasticParams(mr=args.mr)
    rec_pl = torsion_appB_plastic.run_torsion_appb_plastic(pp, MPI.COMM_SELF, progress=True)
    print(torsion_appB_plastic.CASE.summary_line(rec_pl))
    torsion_appB_plastic.plot(rec_pl, out / "figB-7_to_B-9.png")
    print(f"figures: {out / 'figB-7_to_B-9.png'}, {out / 'figB-7_to_B-9_energy.png'}")
