"""Chapter 3.3.2-3.3.3 of the thesis: the effect of the grain yield stress, and the energy split.

Run: ``python demos/ch3_yield_stress.py [OUTPUT_FOLDER] [--fine]`` (default ``./out/ch3_yield_stress``).
It takes about a minute of CPU on the default coarse mesh (MR 0.12, 14 um at the contact) and a
few minutes with ``--fine`` (MR 0.09, 10 um, the committed validation run). The thesis isolated the
effect of the yield stress by loading elastic-plastic spheres of the grain material between rigid
platens (Fig. 3-8) before running the oedometer test. Here we do the same with the
``hertz_plastic`` validation case, then look at where the work of the platen goes: the
recoverable strain energy and the plastic dissipation (Eqs. 3-6, 3-7; Figs. 3-7, 3-12).
"""

# %% [markdown]
# ## 1. The spheres
# Grain material of ch. 3.3.1: E = 100 GPa, nu = 0.15; initial yield 10, 20, 30 and 40 MPa. The
# thesis's 10 MPa grains harden linearly to 110 MPa at a plastic strain of 0.05 (plastic modulus
# 2 GPa), then flow at constant stress. The thesis does not give the hardening of the other
# grains. We keep the same 2 GPa modulus over the same 0.05 of plastic strain (yield Y hardening
# to Y + 100 MPa), so that only the initial yield stress changes.
# The sphere (R = 1.1 mm, one octant by symmetry) is pressed to 10 um per contact. The case also
# runs the elastic-perfectly plastic 100 MPa sphere of ch. 4/5, compared with Jackson & Green
# (2005), and a check of where the first yielded points appear.

# %%
import sys
import time
from pathlib import Path

import numpy as np

import fem_grains  # noqa: F401  (MPI before dolfinx)
from fem_grains.analysis.energy import energy_series, plot_energies
from fem_grains.validation import hertz_plastic as hp

args = [a for a in sys.argv[1:] if not a.startswith("--")]
fine = "--fine" in sys.argv
out = Path(args[0]) if args else Path("out/ch3_yield_stress")
out.mkdir(parents=True, exist_ok=True)
mesh = dict(mr=0.09, h_contact=10e-6) if fine else dict(mr=0.12, h_contact=14e-6, first_yield_a_over_h=7.0)
params = hp.HertzPlasticParams(yield_stresses=(10e6, 20e6, 30e6, 40e6), **mesh)
t0 = time.perf_counter()
record = hp.run_hertz_plastic(params, progress=True)
print(hp.CASE.summary_line(record))
print(f"wall {time.perf_counter() - t0:.0f} s")

# %% [markdown]
# ## 2. Fig. 3-8: the force-approach response
# A lower yield stress gives a softer sphere: at a given force it needs a larger approach. The
# validation chart also shows the 100 MPa sphere against Jackson & Green, and the plastic
# dissipation against the force.

# %%
hp.plot(record, out / "fig3-8_hertz_plastic.png")
sc = record["scalars"]
keys = [f"{y / 1e6:g}MPa" for y in params.yield_stresses]
print("yield   F(10 um)   delta at F = %.2f N" % sc["common_force"])
for k in keys:
    print(f"{k:>7} {sc[f'peak_force_{k}']:8.2f} N  {1e6 * sc[f'delta_at_common_force_{k}']:8.2f} um")

# %% [markdown]
# ## 3. Where the work goes
# Per contact, at the largest approach: the platen's work W_ext is split into the recoverable
# (elastic) strain energy W_e and the plastic dissipation W_p. The kinetic energy stays near zero,
# which is the quasi-static check of ch. 3.3.2 (Fig. 3-7). The plastic index W_p / (W_e + W_p)
# (ch. 4.3.3) grows as the yield stress falls. The thesis's Fig. 3-7 shows the internal energy
# growing with the yield stress: here that is true at a given approach, because harder grains need
# more work.

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

we, wp, ke = [], [], []
for k in keys:
    s = energy_series(record["energies"][k], scale=4.0)
    we.append(s["recoverable"][-1])
    wp.append(s["plastic"][-1])
    ke.append(s["kinetic"][-1])
we, wp = np.array(we), np.array(wp)
fig, ax = plt.subplots(figsize=(6, 4))
x = np.arange(len(keys))
ax.bar(x, 1e6 * we, color="tab:cyan", label="recoverable W_e")
ax.bar(x, 1e6 * wp, bottom=1e6 * we, color="tab:red", label="plastic dissipation W_p")
for i in range(len(keys)):
    ax.text(x[i], 1e6 * (we[i] + wp[i]), f"I_p = {wp[i] / (we[i] + wp[i]):.2f}", ha="center", va="bottom", fontsize=8)
ax.set_xticks(x, [k.replace("MPa", " MPa") for k in keys])
ax.set_ylabel("energy per contact at 10 um (uJ)")
ax.set_title("Energy split of the yield-stress sweep")
ax.legend()
fig.tight_layout()
fig.savefig(out / "energy_split.png", dpi=120)
plt.close(fig)
for k, a, b, c in zip(keys, we, wp, ke):
    print(f"{k:>7}: W_e {1e6 * a:7.2f} uJ, W_p {1e6 * b:7.2f} uJ, E_K {1e6 * c:.3f} uJ, I_p {b / (a + b):.3f}")

# %% [markdown]
# ## 4. Energies against time (Figs. 3-7 and 4-11 style)

# %%
plot_energies({k: record["energies"][k] for k in keys}, out / "energies.png", scale=4.0,
              title="Yield-stress sweep: energies per contact")
print(f"figures in {out}")
