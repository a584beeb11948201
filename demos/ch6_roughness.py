"""Chapter 6 of the thesis: a rough against a smooth bead on a rigid platen (Figs. 6-5, 6-12, 6-13).

Run: ``python demos/ch6_roughness.py [OUTPUT_FOLDER] [--from benchmarks/results] [--h-patch 2um]``
(default ``./out/ch6``). The bead is the thesis's borosilicate ballotini (D = 1.2 mm, E = 70 GPa,
nu = 0.2). The measured interferometer map (106 um square, 0.184 um grid, rms 0.767 um) is not
available, so a synthetic self-affine Gaussian map stands in for it, scaled to what runs in
minutes: rms height 0.77 um (the thesis's), Hurst exponent H = 0.8, roll-off wavelength 100 um,
short-wavelength cut-off 16 um, 64 x 64 points of 2 um (seed 1); its rms slope g = 0.075 lies near
the thesis's best-fit g = 0.06 (Fig. 6-13). The contact is elastic and frictionless, solved
statically on a meshed cap (:mod:`fem_grains.validation.rough_contact`).

Pictures: ``ch6_pressure_10N.png`` (nodal contact pressure of the smooth and the rough cap at the
largest load, cf. Figs. 6-11/6-12) and ``ch6_area_load.png`` (contact area against load: FE smooth
and rough, BEM, Hertz, Pastewka & Robbins Eq. 6-2 corrected at the map's own g and at the best-fit
g, cf. Fig. 6-13). With ``--from DIR`` the records and fields of ``benchmarks/rough_contact.py``
are plotted instead of recomputed.

Tangential loading against Mindlin-Deresiewicz (Fig. 6-7): ``fem-grains validate rough_contact
--tangential`` draws it (``..._tangential.png``; records in benchmarks/results).

Loading history (Figs. 6-8, 6-9): ``ch6_history.png``, from ``rough_contact_history_rough.json``
of ``benchmarks/rough_history.py`` with ``--from DIR``, or computed with ``--history`` (the
benchmark's set-up: an 80 x 80 map of 4 um with the same statistics, loaded to 2/4/8 N, unloaded
to 1/2/4 N and sheared, elastic and elastic-plastic with yield 10 MPa hardening to 110 MPa at
0.05: about 40 min on a loaded 2-core machine).
"""

# %%
import argparse
import json
import warnings
from pathlib import Path

import fem_grains  # noqa: F401
import numpy as np

from fem_grains.plotting import pyplot, save_figure
from fem_grains.imaging.surface import self_affine_surface, write_height_map
from fem_grains.units import to_si
from fem_grains.validation.rough_contact import RoughContactParams, run_rough_contact

MAP = dict(n=64, spacing=2e-6, hurst=0.8, rms_height=0.77e-6, rolloff_wavelength=100e-6, short_wavelength=16e-6, seed=1)

ap = argparse.ArgumentParser()
ap.add_argument("out", nargs="?", default="out/ch6")
ap.add_argument("--from", dest="source", type=Path, default=None, help="benchmarks/results of rough_contact.py")
ap.add_argument("--h-patch", default="2um")
ap.add_argument("--history", action="store_true", help="also run the loading history (long; see the docstring)")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
h = to_si(args.h_patch, "length", "--h-patch")
tag = f"h{h * 1e6:g}um"

# %% the two runs (or their stored records)
records, fields = {}, {}
if args.source is not None:
    for surface in ("smooth", "rough"):
        records[surface] = json.loads((args.source / f"rough_contact_{surface}_{tag}.json").read_text())
        f = args.source / f"rough_contact_{surface}_{tag}_field.npz"
        if f.is_file():
            fields[surface] = dict(np.load(f))
else:
    m = dict(MAP)
    hm = self_affine_surface(m.pop("n"), m.pop("spacing"), m.pop("hurst"), m.pop("rms_height"), **m)
    map_path = write_height_map(hm, out / "ch6_map.npy", meta=MAP)
    for surface in ("smooth", "rough"):
        p = RoughContactParams(height_map=str(map_path) if surface == "rough" else None, h_patch=h)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            records[surface] = run_rough_contact(p, out_dir=out / surface)
        fields[surface] = dict(np.load(out / surface / "contact_field.npz"))
        (out / f"ch6_{surface}.json").write_text(json.dumps(records[surface], indent=1))

# %% pressure fields at the largest load (cf. Figs. 6-11, 6-12)
plt = pyplot()
if fields:
    fig, axs = plt.subplots(1, len(fields), figsize=(5.2 * len(fields), 4.4), squeeze=False)
    vmax = max(float(np.max(f["force"] / f["trib"])) for f in fields.values()) * 1e-6
    for ax, (surface, f) in zip(axs[0], fields.items()):
        p = f["force"] / f["trib"] * 1e-6
        on = p > 0
        ax.scatter(f["x"][~on, 0] * 1e6, f["x"][~on, 1] * 1e6, s=1, c="0.85")
        sc = ax.scatter(f["x"][on, 0] * 1e6, f["x"][on, 1] * 1e6, s=4, c=p[on], cmap="inferno", vmin=0, vmax=vmax)
        rec = records[surface]
        F = rec["series"]["force"][-1]
        A = rec["series"]["contact_area"][-1]
        ax.set_title(f"{surface} cap, F = {F:g} N: area {A * 1e12:.0f} um^2 "
                     f"(Hertz {rec['series']['contact_area_hertz'][-1] * 1e12:.0f})", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (um)")
        ax.set_ylabel("y (um)")
    fig.colorbar(sc, ax=axs[0].tolist(), label="nodal contact pressure (MPa)")
    save_figure(fig, out / "ch6_pressure_10N.png")

# %% contact area against load (cf. Fig. 6-13)
fig, ax = plt.subplots(figsize=(6.8, 4.8))
rs, ss = records["rough"]["series"], records["smooth"]["series"]
sc = records["rough"]["scalars"]
F = np.asarray(rs["force"])
ax.plot(F, np.asarray(ss["contact_area_hertz"]) * 1e12, "k--", label="Hertz pi a0^2 (Eq. 6-1)")
ax.plot(F, np.asarray(ss["contact_area"]) * 1e12, "ko", ms=4, label="FE smooth cap")
ax.plot(F, np.asarray(rs["contact_area_bem"], dtype=float) * 1e12, "bs-", ms=4, label="BEM rough (half-space)")
ax.plot(F, np.asarray(rs["contact_area"]) * 1e12, "ro", ms=5, label="FE rough cap")
ax.plot(F, np.asarray(rs["contact_area_pr"], dtype=float) * 1e12, "g-",
        label=f"Pastewka-Robbins (Eq. 6-2 corr.), map's g = {sc['rms_slope']:.3f}")
ax.plot(F, np.asarray(rs["contact_area_pr_fit"], dtype=float) * 1e12, "g:",
        label=f"Pastewka-Robbins, best-fit g = {sc['pr_best_fit_g']:.3f}")
ax.set_xlabel("normal force F_N (N)")
ax.set_ylabel("contact area (um^2)")
ax.set_title(f"rms height {MAP['rms_height'] * 1e6:.2f} um over the map ({sc['rms_height'] * 1e6:.2f} um in the "
             f"window), H = {MAP['hurst']}, cut-offs "
             f"{MAP['rolloff_wavelength'] * 1e6:g} / {MAP['short_wavelength'] * 1e6:g} um", fontsize=8)
ax.legend(fontsize=7)
fig.tight_layout()
save_figure(fig, out / "ch6_area_load.png")
print(f"ch6: rough area / Hertz at {F[0]:g} N: {rs['contact_area'][0] / ss['contact_area_hertz'][0]:.3f}, at "
      f"{F[-1]:g} N: {rs['contact_area'][-1] / ss['contact_area_hertz'][-1]:.3f}; g = {sc['rms_slope']:.3f}, best-fit "
      f"g = {sc['pr_best_fit_g']:.3f}; pictures in {out}")

# %% loading history (cf. Figs. 6-8, 6-9)
from fem_grains.validation.rough_history import plot_history  # noqa: E402

hist = None
if args.source is not None and (args.source / "rough_contact_history_rough.json").is_file():
    hist = json.loads((args.source / "rough_contact_history_rough.json").read_text())
elif args.history:
    import importlib.util

    spec = importlib.util.spec_from_file_location("rough_history_bench",
                                                  Path(__file__).resolve().parents[1] / "benchmarks" / "rough_history.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    m = dict(bench.MAP)
    hm = self_affine_surface(m.pop("n"), m.pop("spacing"), m.pop("hurst"), m.pop("rms_height"), **m)
    kw = dict(bench.CASE_ARGS, forces="2,4,8", height_map=str(write_height_map(hm, out / "ch6_history_map.npy",
                                                                               meta=bench.MAP)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hist = run_rough_contact(RoughContactParams(**kw), history=True)
    (out / "ch6_history.json").write_text(json.dumps(hist, indent=1))
if hist is not None:
    plot_history(hist, out / "ch6_history.png")
    hs = hist["scalars"]
    print("ch6 history: effective mu elastic / pre-loaded / virgin: "
          + ", ".join(f"{a:.3f}/{b:.3f}/{c:.3f}" for a, b, c in zip(hs["history_elastic_effective_mu"],
                                                                  hs["history_plastic_effective_mu"],
                                                                  hs["history_virgin_effective_mu"])))
