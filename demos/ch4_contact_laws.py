"""Chapter 4.2 of the thesis: the contact laws of one elastic sphere (Figs. 4-3 to 4-6).

Run: ``python demos/ch4_contact_laws.py [OUTPUT_FOLDER] [--mr MR]`` (default ``./out/ch4``,
MR 0.09: a few minutes on one core). It runs the validation cases of ``fem-grains validate``
one after the other and draws them side by side:

* normal loading: two deformable spheres (``hertz2``, Fig. 4-1/4-3) against Hertz, Eq. 4-2;
* tangential loading at F_N = 5 N, mu = 0.22 (``mindlin``) against Eq. 4-3 (Fig. 4-4);
* torsion at F_N = 40 N (``torsion``) against Deresiewicz, Eq. 4-4, and Lubkin (Fig. 4-5);
* rolling with creep at F_N = 70 N (``rolling``, Fig. 4-6) against Johnson's creep law,
  Eq. 4-5: two identical spheres (the case's own default mesh, MR 0.2, h = a/3, whatever
  ``--mr``), Johnson's zero-creep convention (docs/contact_cases.md).
"""

# %% [markdown]
# ## 1. Settings
# The thesis compares MR = 0.045, 0.023 and 0.014; here one coarser MR keeps the demo short
# (the element size at the contact follows the MR: a/8 at MR 0.045).

# %%
import argparse
import json
import time
from pathlib import Path

import numpy as np

import fem_grains  # noqa: F401
from mpi4py import MPI

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/ch4")
ap.add_argument("--mr", type=float, default=0.09)
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
f = args.mr / 0.045
comm = MPI.COMM_SELF
t0 = time.perf_counter()

# %% [markdown]
# ## 2. Normal loading: two spheres (Eq. 4-2)

# %%
from fem_grains.validation import hertz2, mindlin, rolling, torsion

p = hertz2.Hertz2Params(mr=args.mr)
p.h_contact = p.contact_size * f
r_n = hertz2.run_hertz2(p, comm, progress=True)
print(hertz2.CASE.summary_line(r_n))

# %% [markdown]
# ## 3. Tangential loading at constant normal force (Eq. 4-3)

# %%
p = mindlin.MindlinParams(mr=args.mr)
p.h_contact = p.contact_size * f
r_t = mindlin.run_mindlin(p, comm, progress=True)
print(mindlin.CASE.summary_line(r_t))

# %% [markdown]
# ## 4. Torsion at constant normal force (Eq. 4-4, Lubkin)

# %%
p = torsion.TorsionParams(mr=args.mr)
p.h_contact = p.contact_size * f
r_m = torsion.run_torsion(p, comm, progress=True)
print(torsion.CASE.summary_line(r_m))

# %% [markdown]
# ## 5. Rolling with creep at constant normal force (Eq. 4-5)
#
# Two identical spheres: the second orbits the held first one and spins with a prescribed creep
# (its surface slips relative to pure rolling); the servo holds F_N = 70 N. Two creeps keep the
# demo short.

# %%
p = rolling.RollingParams(creep_ratios=(0.4, 1.2))
r_r = rolling.run_rolling(p, comm, progress=True)
print(rolling.CASE.summary_line(r_r))

# %% [markdown]
# ## 6. The figure

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

fig, axs = plt.subplots(2, 2, figsize=(11, 8))
s = r_n["series"]
ax = axs[0, 0]
d = np.asarray(s["delta"])
k = d >= 0  # the records while the initial gap closes are left out
ax.plot(d[k] * 1e6, np.asarray(s["force_theory"])[k], "k-", label="Hertz, Eq. 4-2")
ax.plot(d[k] * 1e6, np.asarray(s["force"])[k], "r.", ms=3, label="uFE two spheres")
ax.set_xlabel("approach per contact (um)")
ax.set_ylabel("F_N (N)")
ax.set_title("Fig. 4-3: normal loading")
ax.legend()
s = r_t["series"]
ax = axs[0, 1]
ax.plot(np.asarray(s["tangential_displacement"]) * 1e6, s["tangential_force_theory"], "k-", label="Eq. 4-3")
ax.plot(np.asarray(s["tangential_displacement"]) * 1e6, s["tangential_force"], "r.", ms=3, label="uFE")
ax.set_xlabel("tangential displacement (um)")
ax.set_ylabel("F_T (N)")
ax.set_title("Fig. 4-4: tangential loading, F_N = 5 N")
ax.legend()
s = r_m["series"]
ax = axs[1, 0]
ax.plot(s["twist_angle"], np.asarray(s["moment_lubkin"]) * 1e3, "k-", label="Lubkin")
ax.plot(s["twist_angle"], np.asarray(s["moment_deresiewicz"]) * 1e3, "b--", label="Deresiewicz, Eq. 4-4")
ax.plot(s["twist_angle"], np.asarray(s["twisting_moment"]) * 1e3, "r.", ms=3, label="uFE")
ax.set_xlabel("twist angle (rad)")
ax.set_ylabel("M_T (N mm)")
ax.set_title("Fig. 4-5: torsion, F_N = 40 N")
ax.legend()
s, sc, pr = r_r["series"], r_r["scalars"], r_r["params"]
ax = axs[1, 1]
mfn = pr["mu"] * pr["Fn"]
dist, xi = np.asarray(s["roll_distance"]) / pr["contact_radius_hertz"], np.asarray(s["creep"])
for k, st in enumerate(sc["steady"]):
    m = np.isclose(xi, st["creep"])
    ax.plot(dist[m], np.asarray(s["tangential_force"])[m] / mfn, ".", color=f"C{k}", ms=3,
            label=f"uFE, creep {st['creep']:.2e}")
    ax.axhline(sc["steady_tangential_force_johnson"][k] / mfn, color=f"C{k}", lw=0.8,
               label="Johnson, Eq. 4-5 (steady)" if k == 0 else None)
ax.set_xlabel("distance rolled / a")
ax.set_ylabel("Q / (mu F_N)")
ax.set_title(f"Fig. 4-6: rolling, F_N = 70 N (RMS {100 * r_r['max_rel_error']:.1f} %, two spheres)")
ax.legend(fontsize=8)
fig.suptitle(f"Contact laws of one elastic sphere, MR = {args.mr} ({time.perf_counter() - t0:.0f} s)")
fig.tight_layout()
fig.savefig(out / "ch4_contact_laws.png", dpi=130)
(out / "ch4_contact_laws.json").write_text(json.dumps({"hertz2": r_n, "mindlin": r_t, "torsion": r_m, "rolling": r_r}))
print(f"figure: {out / 'ch4_contact_laws.png'}")
