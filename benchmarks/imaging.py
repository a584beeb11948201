"""Speed and memory of the ch. 2 image analysis against volume size (issue 4).

For each cube size L, a dense random sphere packing with 43-voxel grains (about 2,500 grains at
600^3, the thesis's sample) is generated, then analysed in a fresh subprocess (so that its peak
resident memory, ``ru_maxrss``, is that of the analysis alone): threshold, distance map,
watershed, morphology, contacts, fabric, networks (no PNGs). Writes
``benchmarks/results/imaging.json`` and ``imaging_scaling.png`` and extrapolates to 600^3 with a
power-law fit when the largest size was not run.

Usage: ``python benchmarks/imaging.py [--sizes 100 150 200 250] [--out benchmarks/results]``
(``--sizes 600 --append`` adds one large run to an existing curve; the power-law fit uses the
sizes below 600 so that the measured 600^3 point checks the extrapolation).
Timings are wall-clock on whatever machine runs it (see the JSON's ``machine`` entry).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _worker(path: str, voxel: float) -> None:
    import fem_grains  # noqa: F401
    from fem_grains.imaging.analyze import analyze_volume

    img = np.load(path)
    t0 = time.perf_counter()
    s = analyze_volume(img, voxel, None, plots=False, progress=False)
    dt = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB
    print(json.dumps({"wall_s": dt, "peak_rss_bytes": rss, "n_grains": s["n_grains"],
                      "n_contacts": s["n_contacts"], "stages": s["stage_seconds"]}))


def accuracy() -> dict:
    """The accuracy targets of issue 4 on synthetic samples (same cases as tests/imaging)."""
    from fem_grains.imaging import contacts, fabric, morphology, segment, synthetic

    out = {}
    s = synthetic.sphere_packing((150, 150, 150), diameter_vox=30, seed=1)
    lab, th = segment.segment(s.image, s.voxel_size)
    nt, ns = int(s.labels.max()), int(lab.max())
    m = (s.labels > 0) & (lab > 0)
    key = s.labels[m].astype(np.int64) * (ns + 1) + lab[m]
    u, c = np.unique(key, return_counts=True)
    ti, si = u // (ns + 1), u % (ns + 1)
    vt = np.bincount(s.labels.ravel(), minlength=nt + 1)
    vs = np.bincount(lab.ravel(), minlength=ns + 1)
    both = (c >= 0.9 * vt[ti]) & (c >= 0.9 * vs[si])
    s2t = np.zeros(ns + 1, np.int64)
    maj = c >= 0.5 * vs[si]
    s2t[si[maj]] = ti[maj]
    out["segmentation"] = {"n_true": nt, "n_segmented": ns, "matched_fraction": np.unique(ti[both]).size / nt,
                           "over_segmentation": (ns - np.unique(si[both]).size) / nt,
                           "threshold_otsu": th.otsu, "threshold_gaussian": th.gaussian}
    true = set(map(tuple, s.pairs.tolist()))
    tn = {tuple(p): n for p, n in zip(s.pairs.tolist(), s.normals)}
    for conn in (6, 26):
        cc = contacts.find_contacts(lab, s.voxel_size, conn)
        a, b = s2t[cc.a], s2t[cc.b]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        found = set(zip(lo.tolist(), hi.tolist()))
        err = [np.degrees(np.arccos(min(1.0, abs(cc.normal[i] @ tn[(lo[i], hi[i])]))))
               for i in range(len(cc)) if (lo[i], hi[i]) in tn and cc.region[i] == 0]
        out[f"contacts_{conn}"] = {"precision": len(found & true) / len(found),
                                   "recall": len(found & true) / len(true),
                                   "median_normal_error_deg": float(np.median(err)),
                                   "p90_normal_error_deg": float(np.percentile(err, 90))}
    bcc = synthetic.lattice_packing("bcc", 2, 30, gap_vox=0.3, noise=0)
    tb = set(map(tuple, bcc.pairs.tolist()))
    out["bcc_point_contacts_recall"] = {
        str(k): len(tb & set(map(tuple, contacts.find_contacts(bcc.labels, bcc.voxel_size, k).pairs.tolist())))
        / len(tb)
        for k in (6, 26)}
    f = synthetic.lattice_packing("fcc", 3, 30)
    cf = contacts.find_contacts(f.labels, f.voxel_size, 26)
    out["fcc_anisotropy"] = fabric.fabric_tensor(cf.normal).anisotropy
    lab1, _ = synthetic._render_spheres((60, 60, 60), np.array([[30.2, 29.7, 30.1]]), np.array([20.0]))
    out["sphericity_40vox_sphere"] = float(morphology.grain_properties(lab1, 5e-6).sphericity[0])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 150, 200, 250])
    ap.add_argument("--diameter", type=float, default=43.0)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    ap.add_argument("--append", action="store_true", help="merge with the rows already in imaging.json")
    ap.add_argument("--accuracy", action="store_true", help="only (re)compute the accuracy entry")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        _worker(a.worker[0], float(a.worker[1]))
        return 0
    from fem_grains.imaging.synthetic import sphere_packing

    if a.accuracy:
        path = Path(a.out) / "imaging.json"
        doc = json.loads(path.read_text()) if path.exists() else {"benchmark": "imaging"}
        doc["accuracy"] = accuracy()
        path.write_text(json.dumps(doc, indent=2, default=float))
        print(json.dumps(doc["accuracy"], indent=2, default=float))
        return 0
    rows = []
    for L in a.sizes:
        t0 = time.perf_counter()
        s = sphere_packing((L, L, L), diameter_vox=a.diameter, seed=L)
        gen = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "img.npy")
            np.save(p, s.image)
            n_true = s.n_grains
            del s
            load0 = os.getloadavg()[0]
            r = subprocess.run([sys.executable, __file__, "--worker", p, "5e-6"], capture_output=True,
                               text=True, check=True)
            load1 = os.getloadavg()[0]
        res = json.loads(r.stdout.strip().splitlines()[-1])
        # 1-minute load average of the (shared, 2-core) machine before and after the analysis
        res.update(size=L, voxels=L**3, generate_s=gen, n_true_grains=n_true, load_avg=[load0, load1])
        rows.append(res)
        print(f"{L}^3: {res['wall_s']:.1f} s, {res['peak_rss_bytes'] / 2**30:.2f} GiB, "
              f"{res['n_grains']} grains", flush=True)
    out = Path(a.out)
    if a.append and (out / "imaging.json").exists():
        old = json.loads((out / "imaging.json").read_text())["rows"]
        new_sizes = {r["size"] for r in rows}
        rows = sorted([r for r in old if r["size"] not in new_sizes] + rows, key=lambda r: r["size"])
    fit_rows = [r for r in rows if r["size"] < 600] if len([r for r in rows if r["size"] < 600]) >= 2 else rows
    vox = np.array([r["voxels"] for r in fit_rows], float)
    t = np.array([r["wall_s"] for r in fit_rows])
    m = np.array([r["peak_rss_bytes"] for r in fit_rows], float)
    target = 600**3
    fit = {}
    if len(rows) >= 2:
        p, c = np.polyfit(np.log(vox), np.log(t), 1)
        # memory: affine in the voxel count (fixed interpreter + libraries, then per voxel)
        mb, ma = np.polyfit(vox, m, 1)
        fit = {"time_exponent": float(p), "time_600_s": float(np.exp(c) * target**p),
               "memory_bytes_per_voxel": float(mb), "memory_600_GiB": float((ma + mb * target) / 2**30),
               "measured_600": bool(any(r["size"] == 600 for r in rows))}
    out.mkdir(parents=True, exist_ok=True)
    prev = json.loads((out / "imaging.json").read_text()) if (out / "imaging.json").exists() else {}
    doc = {"benchmark": "imaging", "rows": rows, "accuracy": prev.get("accuracy"), "extrapolation_600": fit,
           "targets": {"time_600_s": 600, "memory_600_GiB": 8},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "note": "shared machine: 2 cores shared with ~5 other engineers working at "
                               "the same time; wall-clock timings are pessimistic and noisy"},
           "grain_diameter_vox": a.diameter}
    (out / "imaging.json").write_text(json.dumps(doc, indent=2, default=float))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    allv = np.array([r["voxels"] for r in rows], float) ** (1 / 3)
    axs[0].loglog(allv, [r["wall_s"] for r in rows], "o-", label="measured")
    axs[1].plot(allv, [r["peak_rss_bytes"] / 2**30 for r in rows], "o-", label="measured")
    if fit:
        xs = np.linspace(vox.min() ** (1 / 3), 600, 50)
        axs[0].loglog(xs, np.exp(c) * xs ** (3 * p), "--", label=f"fit ~ N^{p:.2f}")
        axs[1].plot(xs, (ma + mb * xs**3) / 2**30, "--", label="affine fit")
    axs[0].axhline(600, color="r", lw=0.8, label="target 10 min at 600^3")
    axs[1].axhline(8, color="r", lw=0.8, label="target 8 GiB")
    axs[0].set_xlabel("cube side (voxels)")
    axs[0].set_ylabel("analysis wall time (s)")
    axs[1].set_xlabel("cube side (voxels)")
    axs[1].set_ylabel("peak RSS (GiB)")
    for ax in axs:
        ax.legend(fontsize=8)
    fig.suptitle("fem-grains image analyze (shared 2-core machine)")
    fig.tight_layout()
    fig.savefig(out / "imaging_scaling.png", dpi=100)
    return 0


if __name__ == "__main__":
    sys.exit(main())
