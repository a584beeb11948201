"""Evidence of the shipped scene ``oedometer_crushable`` (issue 17, item 4: breakage in an assembly).

Also ``oedometer_crushable_fragments.png``: the broken grains at the end of the crushable run,
each fragment in its own colour (chips, pieces under 1 % of their grain, in black; the other
grains faint), from the run's ``fields.h5`` at its last time: an eroded cell is one whose stress
is exactly zero there (the `damage` material's eroded cells carry none), the pieces are the
node-connected components of a grain's remaining cells, as the solver's contact sees them.

Reads two finished runs of the scene (``fem-grains run oedometer_crushable --out CRUSH`` and the
unbreakable twin: the same grains, meshes and loading with linear elastic grains, which the
``damage`` grains are until a strength is reached) and writes
``benchmarks/results/oedometer_crushable.json`` and ``.png``: the stress-strain curves of
both, and the broken grains, the fragments of the broken grains and the eroded cells against
the vertical strain and against the vertical stress (the ``breakage_*`` history columns), the
energy balance residual against strain (the surface rebuilds' spring energy booked, see
docs/breakage.md), with the runs' summaries (per-grain fragments, wall times, energy balance).

    PYTHONPATH=. python benchmarks/oedometer_crushable.py --twin UNB [--set KEY=VALUE ...]   # runs the twin
    PYTHONPATH=. python benchmarks/oedometer_crushable.py CRUSH UNB

``--twin`` runs the scene (with the same ``--set`` edits as the crushable run) with
``[materials.default]`` replaced by ``model = "elastic"`` and the same E, nu, rho: the damage
kernel's cost (25 elastic ones) is not paid for strengths never reached. (The twin of
``--set materials.default.sigma_c=90GPa --set materials.default.chi=1`` is the same run, at
the damage kernel's cost.)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from fem_grains.plotting import pyplot, save_figure
from fem_grains.workflow.plots import read_history

OUT = Path(__file__).parent / "results" / "oedometer_crushable"


def loading(h: dict) -> dict:
    on = np.asarray(h["stage"]) > 0.5
    return {k: np.asarray(v)[on] for k, v in h.items() if np.ndim(v) == 1 and len(v) == len(on)}


def _at(group, t: float | None):
    """The field of a group at the stored time nearest ``t`` (None: the last)."""
    keys = sorted(group.keys(), key=lambda k: float(k.replace("_", ".", 1)))
    k = keys[-1] if t is None else min(keys, key=lambda k: abs(float(k.replace("_", ".", 1)) - t))
    return group[k][:], float(k.replace("_", ".", 1))


def fragments_picture(run: Path, path: Path, min_fraction: float = 0.01, t: float | None = None,
                      strain: float | None = None) -> dict:
    """The picture of the module docstring at the field time nearest ``t`` (None: the last);
    returns per broken grain its pieces' volume fractions and mean von Mises stress (Pa): a
    fragment that carries stress is held by its contacts."""
    import h5py
    from matplotlib.colors import LightSource
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    with h5py.File(run / "fields.h5", "r") as f:
        x = f["Mesh/grains/geometry"][:]
        cells = f["Mesh/grains/topology"][:].astype(np.int64)
        body = f["MeshTags/body/Values"][:].ravel().astype(np.int64)
        u, t_f = _at(f["Function/displacement"], t)
        sig, _ = _at(f["Function/stress_voigt_xx_yy_zz_yz_xz_xy"], t)
        vm_all, _ = _at(f["Function/von_mises"], t)
    vm_all = np.asarray(vm_all).ravel()
    eroded = np.all(sig == 0.0, axis=1)
    xd = x + u
    p = x[cells]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])) / 6.0
    faces_of = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]
    polys, colours, broken, stress, n_col = [], [], {}, {}, 0
    palette = pyplot().get_cmap("tab10")
    for b in np.unique(body):
        mine = np.where((body == b) & ~eroded)[0]
        if len(mine) == 0:
            continue
        c = cells[mine]
        nodes, inv = np.unique(c, return_inverse=True)
        inv = inv.reshape(-1, 4)
        rows = np.repeat(np.arange(len(mine)), 4)
        g = coo_matrix((np.ones(len(rows)), (rows, inv.ravel())), shape=(len(mine), len(nodes)))
        adj = g @ g.T  # cells sharing a node
        k, lab = connected_components(adj, directed=False)
        frac = np.bincount(lab, vol[mine], minlength=k) / vol[body == b].sum()
        is_frag = frac >= min_fraction
        tri = np.sort(np.concatenate([c[:, f] for f in faces_of]), axis=1)
        owner = np.tile(np.arange(len(mine)), 4)
        _, first, count = np.unique(tri, axis=0, return_index=True, return_counts=True)
        ext = first[count == 1]  # faces of one remaining cell: the surface
        if is_frag.sum() > 1:
            order = np.argsort(-frac)
            broken[int(b)] = [float(frac[i]) for i in order]
            stress[int(b)] = [float(np.average(vm_all[mine][lab == i], weights=vol[mine][lab == i])) for i in order]
            colour_of = {int(i): palette((n_col + j) % 10) if is_frag[i] else (0, 0, 0, 1) for j, i in enumerate(order)}
            n_col += int(is_frag.sum())  # every fragment of the picture its own colour
            for j in ext:
                polys.append(xd[tri[j]])
                colours.append(colour_of[int(lab[owner[j]])])
        else:
            for j in ext:
                polys.append(xd[tri[j]])
                colours.append((0.75, 0.75, 0.75, 0.08))
    plt = pyplot()
    fig = plt.figure(figsize=(12, 5.6))
    ls = LightSource(azdeg=225, altdeg=45)
    for k, az in enumerate((-60, 30)):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        P = np.asarray(polys) * 1e3
        col = np.asarray(colours)
        n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        shade = ls.shade_normals(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30))
        col = col.copy()
        col[:, :3] *= (0.45 + 0.55 * shade)[:, None]
        ax.add_collection3d(Poly3DCollection(P, facecolors=col, edgecolors="none"))
        lo, hi = P.reshape(-1, 3).min(0), P.reshape(-1, 3).max(0)
        ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.view_init(20, az)
        ax.set_xlabel("x (mm)"); ax.set_ylabel("y (mm)"); ax.set_zlabel("z (mm)")
    desc = "; ".join(f"grain {b}: " + ", ".join(f"{100 * v:.0f} % ({sv / 1e6:.1f} MPa)" for v, sv in zip(fr, stress[b])
                                                if v >= min_fraction) for b, fr in broken.items()) or "none"
    when = "at the end" if t is None else f"at strain {strain:.4f}" if strain is not None else f"at t = {t_f:.3g} s"
    fig.suptitle(f"oedometer_crushable {when}: the broken grains, one colour per fragment (black: chips < 1 %), "
                 f"the other grains faint\nfragments (share of the grain's volume, mean von Mises stress): {desc}",
                 fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)
    return {"time_s": t_f, "strain": strain, "broken_grains_volume_fractions": broken,
            "broken_grains_mean_von_mises_Pa": stress, "eroded_cells": int(eroded.sum())}


def _held_spans(h: dict) -> list[tuple[float, float]]:
    """Strain intervals of the records with the platen holding (``loading_hold_held``)."""
    if "loading_hold_held" not in h:
        return []
    held, x = np.asarray(h["loading_hold_held"]) > 0.5, np.asarray(h["vertical_strain"])
    spans, i = [], 0
    while i < len(held):
        if held[i]:
            j = i
            while j + 1 < len(held) and held[j + 1]:
                j += 1
            spans.append((float(x[max(i - 1, 0)]), float(x[j])))
            i = j + 1
        else:
            i += 1
    return spans


def _label(s: dict) -> str:
    m = s.get("material", {})
    return (f"crushable (damage, sigma_c = {m.get('sigma_c', float('nan')) / 1e6:g} MPa, chi = {m.get('chi', float('nan')):g})"
            if m else "crushable (damage)")


def run_twin(out: Path, sets: list[str]) -> dict:
    """Run the unbreakable twin of ``oedometer_crushable`` (module docstring) into ``out``."""
    from fem_grains.scene import apply_overrides, load_scene, resolve_scene
    from fem_grains.workflow.grains import run_scene

    scene = apply_overrides(load_scene("oedometer_crushable"), sets)
    m = scene["materials"]["default"]
    scene["materials"]["default"] = {"model": "elastic", "E": m["E"], "nu": m["nu"], "rho": m["rho"]}
    scene["title"] = scene.get("title", "") + " (unbreakable twin: elastic grains)"
    return run_scene(resolve_scene(scene), out)


def from_checkpoint(run: Path, name: str) -> dict:
    """Evidence of a crushable run stopped before its end (``--max-steps`` or SIGTERM: only
    ``RUN/checkpoint.h5``): its history up to there (strain from the seated record, stress over
    the box's area, E_K / E_U with the holds, breakage, balance residual) and its hold events,
    into ``benchmarks/results/NAME.json`` and ``.png``."""
    from mpi4py import MPI

    from fem_grains.solver.boundaries.quasi_static_hold import HOLD_EVENT_FIELDS
    from fem_grains.solver.io.checkpoint import read_checkpoint

    header, hist, mine = read_checkpoint(run / "checkpoint.h5", MPI.COMM_SELF)
    h = {k: np.asarray(v) for k, v in hist.items()}
    scene = json.loads((run / "scene.json").read_text())
    seat = int(np.argmax(h["loading_hold_clock"] > 0)) - 1  # the seated record: the clock starts after it
    on = np.arange(len(h["t"])) >= seat
    h = {k: v[on] for k, v in h.items()}
    box = scene["input"]["synthetic"]
    with __import__("h5py").File(run / "fields.h5", "r") as f:
        xyz = f["Mesh/grains/geometry"][:]
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    area, height = float((hi[0] - lo[0]) * (hi[1] - lo[1])), float(hi[2] - lo[2])
    h["vertical_strain"] = (h["top_platen_disp"] - h["top_platen_disp"][0]) / height
    h["vertical_stress"] = h["top_platen_force"] / area
    held = h["loading_hold_held"] > 0.5
    ratio = h["kinetic"] / np.maximum(h["recoverable"], 1e-300)
    ev = next(d for d in mine["interactions"].values() if str(d["__name__"]) == "loading_hold")
    rows = [dict(zip(HOLD_EVENT_FIELDS, map(float, r))) for r in np.asarray(ev["events"]) if np.isfinite(r[0])]
    booked = {str(d["__name__"]): [float(d.get("rebuild_released", 0.0)), float(d.get("rebuild_created", 0.0))]
              for d in mine["interactions"].values() if "rebuild_released" in d}
    en = header["energies"]
    res = en["kinetic"] + en["internal"] + en["penalty"] + en["friction"] + en["damping"] - en["external"]
    first = int(np.argmax(h["breakage_eroded_cells"] > 0)) if (h["breakage_eroded_cells"] > 0).any() else len(ratio)
    moving = ~held
    rec = {"case": name, "stopped_at_step": int(header["step"]), "synthetic": box,
           "loading": scene["loading"], "material": scene["materials"]["default"],
           "n_cells": int(header["n_cells"]), "sample_height_m": height, "sample_area_m2": area,
           "final_vertical_strain": float(h["vertical_strain"][-1]),
           "max_vertical_stress_Pa": float(h["vertical_stress"].max()), "final_vertical_stress_Pa": float(h["vertical_stress"][-1]),
           "records": int(len(ratio)), "records_held": int(held.sum()),
           "max_kinetic_to_strain_energy_platen_moving": float(ratio[moving].max()),
           "max_kinetic_to_strain_energy_moving_after_first_erosion": float(ratio[moving & (np.arange(len(ratio)) >= first)].max())
           if (moving & (np.arange(len(ratio)) >= first)).any() else None,
           "moving_records_above_0.01": int((ratio[moving] > 0.01).sum()),
           "max_kinetic_to_strain_energy_all_records": float(ratio.max()),
           "holds": [{"step_start": int(r["step_start"]), "step_end": int(r["step_end"]) if np.isfinite(r["step_end"]) else None,  # a hold still open at the end "travel_m": r["travel_m"],
                      "ratio_at_start": r["ratio_start"], "ratio_max": r["ratio_max"], "rested": bool(r["rested"]),
                      "relaxation_s": r["s_end"] - r["s_start"], "released_J": r["released_J"], "to_damage_J": r["damage_J"],
                      "to_relaxation_damping_J": r["relaxation_J"]} for r in rows],
           "broken_grains": int(h["breakage_broken_grains"][-1]), "fragments_of_broken_grains": int(h["breakage_fragments"][-1]),
           "eroded_cells": int(h["breakage_eroded_cells"][-1]), "mass_lost_fraction": float(h["breakage_mass_lost_fraction"][-1]),
           "energy_balance_residual": res / en["external"], "rebuild_spring_energy_J": booked,
           "series": {k: h[k].tolist() for k in ("vertical_strain", "vertical_stress", "kinetic", "recoverable",
                                                  "loading_hold_held", "breakage_broken_grains", "breakage_fragments",
                                                  "breakage_eroded_cells", "breakage_mass_lost_fraction",
                                                  "balance_residual", "external", "fabric_coordination")}}
    plt = pyplot()
    fig, axs = plt.subplots(2, 2, figsize=(13, 8.4))
    ax = axs.ravel()
    for a in ax:
        for k, (e0, e1) in enumerate(_held_spans(h)):
            a.axvspan(e0, max(e1, e0 + 2e-5), color="orange", alpha=0.25, lw=0, label="platen holding" if k == 0 else None)
    e = h["vertical_strain"]
    ax[0].plot(e, h["vertical_stress"] / 1e6, label="crushable")
    ax[0].set_ylabel("vertical stress (MPa)")
    ax[0].set_title("stress-strain at the top platen", fontsize=9)
    ax[1].plot(e, h["breakage_broken_grains"], drawstyle="steps-post", label="broken grains")
    ax[1].plot(e, h["breakage_fragments"], drawstyle="steps-post", ls=":", label="fragments of the broken grains")
    a2 = ax[1].twinx()
    a2.plot(e, 100 * h["breakage_mass_lost_fraction"], color="0.5", ls="--", label="mass eroded, % (right)")
    a2.set_ylabel("mass eroded (%)")
    ax[1].set_ylabel("count")
    ax[1].set_title("breakage against strain", fontsize=9)
    h1, l1 = ax[1].get_legend_handles_labels()
    h2, l2 = a2.get_legend_handles_labels()
    ax[1].legend(h1 + h2, l1 + l2, fontsize=8, loc="upper left")
    ax[2].semilogy(e, ratio, label="E_K / strain energy held")
    ax[2].axhline(0.01, color="k", ls=":", lw=0.8, label="quasi-static bound 0.01")
    ax[2].set_title("kinetic against strain energy at every record (shaded: the platen holds)", fontsize=9)
    ax[3].plot(e, 100 * h["balance_residual"] / np.maximum(np.abs(h["external"]), 1e-300), label="residual")
    ax[3].set_ylabel("energy balance residual (% of W_ext)")
    ax[3].set_title("energy balance (rebuild springs booked)", fontsize=9)
    for a in ax:
        a.set_xlabel("vertical strain")
        if a is not ax[1]:
            a.legend(fontsize=8)
    fig.suptitle(f"{name}: {box.get('n_grains')} grains, {header['n_cells']} cells, stopped at strain "
                 f"{e[-1]:.4f} (step {header['step']})", fontsize=10)
    fig.tight_layout()
    out = OUT.parent / name
    save_figure(fig, out.with_suffix(".png"))
    out.with_suffix(".json").write_text(json.dumps(rec, indent=1))
    print(json.dumps({k: v for k, v in rec.items() if k != "series"}, indent=1)[:4000])
    return rec


def main(crush: Path, unb: Path) -> None:
    hc, hu = loading(read_history(crush / "history.h5")), loading(read_history(unb / "history.h5"))
    sc, su = (json.loads((p / "summary.json").read_text()) for p in (crush, unb))
    scene = json.loads((crush / "scene.json").read_text())
    sc["material"] = scene["materials"]["default"]
    plt = pyplot()
    fig, axs = plt.subplots(2, 3, figsize=(19, 8.4))
    ax = axs.ravel()
    spans = _held_spans(hc)
    for a in ax[:3]:
        for k, (x0, x1) in enumerate(spans):
            a.axvspan(x0, max(x1, x0 + 2e-5), color="orange", alpha=0.25, lw=0, label="platen holding" if k == 0 else None)
    for h, label in ((hc, _label(sc)), (hu, "unbreakable (strengths not reached)")):
        ax[0].plot(h["vertical_strain"], h["vertical_stress"] / 1e6, label=label)
    ax[0].set_xlabel("vertical strain")
    ax[0].set_ylabel("vertical stress (MPa)")
    ax[0].set_title("stress-strain at the top platen", fontsize=9)
    ax[0].legend(fontsize=8)
    for a, x, xl in ((ax[1], hc["vertical_strain"], "vertical strain"),
                     (ax[3], hc["vertical_stress"] / 1e6, "vertical stress (MPa)")):
        a.plot(x, hc["breakage_broken_grains"], drawstyle="steps-post", label="broken grains")
        a.plot(x, hc["breakage_fragments"], drawstyle="steps-post", ls=":", label="fragments of the broken grains")
        a2 = a.twinx()
        a2.plot(x, hc["breakage_eroded_cells"], color="0.5", ls="--", label="eroded cells (right)")
        a2.set_ylabel("eroded cells")
        a.set_xlabel(xl)
        a.set_ylabel("count")
        a.set_title(f"breakage against {xl.split(' (')[0]}" + (" (a path: the stress falls once grains break)"
                                                                if "stress" in xl else ""), fontsize=9)
        h1, l1 = a.get_legend_handles_labels()
        h2, l2 = a2.get_legend_handles_labels()
        a.legend(h1 + h2, l1 + l2, fontsize=8, loc="center right")
    for h, label in ((hc, "crushable"), (hu, "unbreakable")):
        rec = np.asarray(h["recoverable"])
        r = np.divide(h["kinetic"], rec, out=np.full(len(rec), np.nan), where=rec > 0)
        ax[2].semilogy(h["vertical_strain"], r, label=label)
    ax[2].axhline(0.01, color="k", ls=":", lw=0.8, label="quasi-static bound 0.01")
    ax[2].set_xlabel("vertical strain")
    ax[2].set_ylabel("E_K / strain energy held")
    ax[2].set_title("kinetic against strain energy at every record (shaded: the platen holds)", fontsize=9)
    ax[2].legend(fontsize=8)
    for h, label in ((hc, "crushable"), (hu, "unbreakable")):
        w = np.asarray(h["external"])
        r = np.divide(h["balance_residual"], w, out=np.full(len(w), np.nan), where=np.abs(w) > 0)
        ax[4].plot(h["vertical_strain"], 100 * r, label=label)
    ax[4].set_xlabel("vertical strain")
    ax[4].set_ylabel("energy balance residual (% of the external work)")
    booked = "rebuild_spring_energy_released_J" in (sc.get("breakage") or {})
    ax[4].set_title("energy balance" + (" (the springs that surface rebuilds drop are booked)" if booked else
                                        " (a run made before the surface rebuilds' springs were booked)"), fontsize=9)
    ax[4].legend(fontsize=8)
    ax[5].axis("off")
    fig.suptitle(f"oedometer_crushable: {sc['n_grains']} grains, {sc['n_cells']} cells", fontsize=10)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, OUT.with_suffix(".png"))
    keep = ("n_grains", "n_cells", "steps", "wall_s", "final_vertical_strain", "vertical_stress",
            "max_vertical_stress", "energy_balance_residual", "max_kinetic_to_internal_loaded",
            "max_kinetic_to_strain_energy", "breakage", "quasi_static_hold", "n_active_contacts",
            "mean_coordination_number_end", "loading_transit_times", "timings_s")
    rec = {"case": "oedometer_crushable", "material": sc["material"], "crushable": {k: sc.get(k) for k in keep},
           "unbreakable": {k: su.get(k) for k in keep},
           "per_grain_crushable": {k: sc["per_grain"][k] for k in ("label", "n_fragments",
                                                                   "fragment_mass_largest_fraction",
                                                                   "n_eroded_cells", "mass_lost_fraction")},
           "series": {"vertical_strain": hc["vertical_strain"].tolist(),
                      "vertical_stress": hc["vertical_stress"].tolist(),
                      "vertical_stress_unbreakable": np.interp(hc["vertical_strain"], hu["vertical_strain"],
                                                               hu["vertical_stress"]).tolist(),
                      **{k: hc[k].tolist() for k in ("breakage_broken_grains", "breakage_fragments",
                                                      "breakage_eroded_cells", "breakage_mass_lost_fraction",
                                                      "loading_hold_held", "kinetic", "recoverable",
                                                      "balance_residual", "external") if k in hc}}}
    rec["fragments_picture"] = fragments_picture(crush, OUT.parent / (OUT.name + "_fragments.png"))
    # the first field after the first breakage (the scene writes one at 0.2 of the base travel)
    hall = read_history(crush / "history.h5")
    t_first = float(np.asarray(hall["t"])[np.argmax(np.asarray(hall["breakage_broken_grains"]) > 0)])
    import h5py

    with h5py.File(crush / "fields.h5", "r") as f:
        times = sorted(float(k.replace("_", ".", 1)) for k in f["Function/displacement"].keys())
    after = [x for x in times if x > t_first]
    if len(after) > 1:  # not only the last
        t_mid = after[0]
        e_mid = float(np.interp(t_mid, hall["t"], hall["vertical_strain"]))
        rec["fragments_picture_first_field_after_breakage"] = fragments_picture(
            crush, OUT.parent / (OUT.name + "_fragments_loaded.png"), t=t_mid, strain=e_mid)
    OUT.with_suffix(".json").write_text(json.dumps(rec, indent=1))
    print(json.dumps({k: rec[k] for k in ("crushable", "unbreakable")}, indent=1)[:3000])


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="*", type=Path, help="CRUSH UNB: the two finished runs")
    ap.add_argument("--twin", type=Path, help="run the unbreakable twin into this folder")
    ap.add_argument("--set", action="append", default=[], help="scene edit, as fem-grains run --set (repeatable)")
    ap.add_argument("--from-checkpoint", type=Path, help="a run stopped before its end: evidence from its checkpoint")
    ap.add_argument("--name", default="oedometer_crushable_partial", help="results name with --from-checkpoint")
    a = ap.parse_args()
    if a.from_checkpoint is not None:
        from_checkpoint(a.from_checkpoint, a.name)
    elif a.twin is not None:
        run_twin(a.twin, a.set)
    elif len(a.runs) == 2:
        main(*a.runs)
    else:
        ap.error("give CRUSH UNB, or --twin OUT")
