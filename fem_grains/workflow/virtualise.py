"""``fem-grains virtualise PHOTOS --pixel-size 5um --out DIR``: a grain from its photographs (thesis ch. 5.2).

Photographs of a grain on a rotating stage (:mod:`fem_grains.imaging.silhouette`: Otsu
silhouettes, visual hull by voxel carving) -> hull properties -> a tetrahedral mesh through the
labels-to-mesh path (:func:`fem_grains.meshing.from_labels.mesh_labels`). ``DIR`` receives

* ``summary.json``: ``volume_hull`` (m^3), ``volume_mesh`` (m^3), ``n_photographs``,
  ``step_deg``, ``pixel_size`` (m), ``diameter_equivalent`` (m), ``sphericity``,
  ``principal_lengths`` (m, major first), and more (surface area, thresholds, the grain's side
  of the threshold, the volume against the number of photographs, warnings);
* ``hull.tif``: the hull's voxels (1 = grain, voxel size in the page description,
  :func:`fem_grains.imaging.io.write_labels`);
* ``grain.msh`` / ``grain.xdmf`` and ``quality.json`` (:func:`~fem_grains.meshing.from_labels.write_outputs`);
* ``virtualise.png``: three silhouettes with their thresholds, the hull in three views, the
  volume against the number of photographs used (Fig. 5-7).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from fem_grains.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``virtualise`` subcommand."""
    p = subparsers.add_parser(
        "virtualise", help="reconstruct and mesh a grain from photographs on a rotating stage (ch. 5.2)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("photos", help="folder of grey photographs (PNG, TIFF, JPEG), read in sorted file-name order")
    p.add_argument("--pixel-size", required=True, help="pixel edge in the object plane, e.g. 5um")
    p.add_argument("--out", required=True, help="output folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--step-deg", type=float, default=None,
                   help="turn between photographs, degrees (default 180 / N; negative: clockwise seen from above)")
    g.add_argument("--angles", default=None, metavar="FILE", help="text file: the turn of each photograph, degrees")
    p.add_argument("--axis-column", type=float, default=None, metavar="C",
                   help="image column of the rotation axis (default: the centre column)")
    p.add_argument("--n-max", type=int, default=None, metavar="N", help="use at most N photographs, spread evenly")
    p.add_argument("--pedestal-row", type=int, default=None, metavar="R",
                   help="first image row (0 = top) of the pedestal/holder, left out of the silhouettes")
    p.add_argument("--mesh-size", default=None,
                   help="largest element edge, a length (e.g. 40um); default the equivalent diameter / 12")
    p.add_argument("--no-mesh", action="store_true", help="skip the tetrahedral mesh")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=run_virtualise)


def virtualise(photos: str | Path, pixel_size: float, out: str | Path, step_deg: float | None = None,
               angles_file: str | Path | None = None, axis_column: float | None = None, n_max: int | None = None,
               pedestal_row: int | None = None, mesh: bool = True, mesh_size: float | None = None,
               progress: bool = True) -> dict:
    """Reconstruct, mesh and report a grain from the photographs in ``photos``; returns the summary.

    Parameters are those of the command line, lengths in metres (``mesh_size`` default: the
    equivalent diameter / 12, at least 2 pixels).
    """
    from fem_grains.errors import check_positive
    from fem_grains.imaging import silhouette as sil
    from fem_grains.imaging.analyze import check_output_dir
    from fem_grains.imaging.io import write_labels

    px = check_positive(pixel_size, "--pixel-size (m)", "virtualise")
    out = check_output_dir(out)
    t0 = time.perf_counter()
    photos_ = sil.read_photographs(photos)
    n = len(photos_.names)
    angles_deg = sil.read_angles(angles_file) if angles_file is not None else None
    angles = sil.view_angles(n, step_deg, angles_deg)
    step = float(np.rad2deg(angles[1] - angles[0])) if angles_deg is None else None
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        rec = sil.reconstruct(photos_.images, px, angles, photos_.names, axis_column, pedestal_row, n_max)
    t_hull = time.perf_counter() - t0
    side = "brighter" if rec.bright else "darker"
    if progress:
        print(f"virtualise: {len(rec.names)} photographs, the grain is {side} than the background; hull "
              f"{rec.hull.n_voxels} voxels = {rec.volume * 1e9:.5g} mm^3 ({t_hull:.1f} s)", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    write_labels(out / "hull.tif", rec.hull.voxels.astype(np.uint8), px)
    pr = rec.properties
    summary = {
        "volume_hull": rec.volume, "volume_mesh": None, "n_photographs": len(rec.names),
        "step_deg": step, "pixel_size": px,
        "diameter_equivalent": pr["diameter_equivalent"], "sphericity": pr["sphericity"],
        "principal_lengths": pr["principal_lengths"],
        "surface_area": pr["surface_area"], "principal_axes": pr["principal_axes"],
        "angles_deg": np.rad2deg(rec.angles).tolist(), "photographs": rec.names,
        "grain_side": side, "thresholds": [s.threshold for s in rec.silhouettes],
        "silhouette_area_px": [s.area_px for s in rec.silhouettes], "axis_column": rec.axis_column,
        "pedestal_row": pedestal_row, "hull_voxels": rec.hull.n_voxels, "hull_shape": list(rec.hull.voxels.shape),
        "hull_origin_px": rec.hull.origin.tolist(),
        "silhouette_coverage": rec.coverage,
        "convergence": {"n_photographs": rec.counts,
                        "volume_hull": [v if np.isfinite(v) else None for v in rec.volumes]},
        "warnings": list(rec.warnings), "mesh": None, "wall_s": {"hull": t_hull},
    }
    if mesh:
        summary["mesh"] = _mesh(rec, out, mesh_size, progress)
        summary["volume_mesh"] = summary["mesh"]["volume_mesh_m3"]
    t1 = time.perf_counter()
    plot_virtualise(rec, photos_.images if n_max is None or n_max >= n
                    else photos_.images[sil.subset_indices(n, n_max)], out / "virtualise.png")
    summary["wall_s"]["plot"] = time.perf_counter() - t1
    summary["wall_s"]["total"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _mesh(rec, out: Path, mesh_size: float | None, progress: bool) -> dict:
    """Mesh the hull through :func:`~fem_grains.meshing.from_labels.mesh_labels`; ``grain.msh``."""
    from fem_grains.meshing.from_labels import MeshParams, mesh_labels, write_outputs

    px = rec.pixel_size
    d_vox = rec.properties["diameter_equivalent"] / px
    size = max(2.0, d_vox / 12.0) if mesh_size is None else mesh_size / px
    size = min(size, 200.0) if size <= 200.0 * (1 + 1e-9) else size  # '1mm' at 5 um is 200 pixels
    if not 0.5 <= size <= 200.0:
        raise InputError(f"--mesh-size must be 0.5 to 200 pixels ({0.5 * px:.3g} to {200 * px:.3g} m), "
                         f"got {size * px:.3g} m")
    params = MeshParams(size_max=size, size_min=min(size, max(1.5, size / 4.0)))
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = mesh_labels(rec.hull.voxels.astype(np.int32), px, params, progress=progress)
    if not res.grains:
        raise InputError(f"virtualise: the hull could not be meshed ({'; '.join(res.failed.values())})")
    write_outputs(res, out, stem="grain")
    st = dict(res.grains[0].stats)
    st.pop("worst_cells", None)
    st["size_max_m"] = size * px
    st["wall_s"] = time.perf_counter() - t0
    return st


def plot_virtualise(rec, images: np.ndarray, path: str | Path) -> Path:
    """Three photographs with their silhouettes and thresholds, the hull in three views, and the
    hull volume against the number of photographs used."""
    from fem_grains.plotting import pyplot, save_figure

    plt = pyplot()
    fig, axs = plt.subplots(2, 4, figsize=(15, 7.2))
    n = len(rec.names)
    for ax, i in zip(axs[0, :3], sorted(set([0, n // 3, (2 * n) // 3]))):
        s = rec.silhouettes[i]
        ax.imshow(images[i], cmap="gray")
        ax.contour(s.mask, levels=[0.5], colors="r", linewidths=0.7)
        ax.set_title(f"{rec.names[i]} ({np.rad2deg(rec.angles[i]):.1f} deg)\nOtsu threshold {s.threshold:.4g}",
                     fontsize=8)
        ax.set_axis_off()
    ax = axs[0, 3]
    if rec.counts:
        v = np.asarray(rec.volumes)
        ax.plot(rec.counts, v / v[-1], "ko-", ms=3)
        ax.axhspan(0.98, 1.02, color="0.9")
    ax.set_xlabel("photographs used")
    ax.set_ylabel(f"V_hull / V_hull({rec.counts[-1] if rec.counts else n})")
    ax.set_title("volume against the number of photographs (cf. Fig. 5-7)", fontsize=8)
    vox = rec.hull.voxels
    um = rec.pixel_size * 1e6
    for ax, axis, title in zip(axs[1, :3], (0, 1, 2), ("top (along z)", "front (along y)", "side (along x)")):
        proj = vox.sum(axis=axis) * um
        ax.imshow(proj, cmap="viridis", origin="lower")
        ax.set_title(f"hull thickness, view {title} (um)", fontsize=8)
        ax.set_axis_off()
    axs[1, 3].set_axis_off()
    p = rec.properties
    text = [f"photographs: {n}", f"hull: {rec.hull.n_voxels} voxels", f"volume {p['volume'] * 1e9:.5g} mm^3",
            f"D_eq {p['diameter_equivalent'] * 1e6:.1f} um"]
    if "sphericity" in p:
        text += [f"sphericity {p['sphericity']:.3f}",
                 "principal lengths " + ", ".join(f"{v * 1e6:.0f}" for v in p["principal_lengths"]) + " um"]
    text += rec.warnings
    axs[1, 3].text(0.0, 1.0, "\n".join(text), va="top", fontsize=8, wrap=True, transform=axs[1, 3].transAxes)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def run_virtualise(args: argparse.Namespace) -> int:
    """Run ``fem-grains virtualise``."""
    from fem_grains.units import to_si

    px = to_si(args.pixel_size, "length", "--pixel-size")
    mesh_size = None if args.mesh_size is None else to_si(args.mesh_size, "length", "--mesh-size")
    s = virtualise(args.photos, px, args.out, args.step_deg, args.angles, args.axis_column, args.n_max,
                   args.pedestal_row, mesh=not args.no_mesh, mesh_size=mesh_size, progress=not args.quiet)
    for w in s["warnings"]:
        print(f"fem-grains: warning: {w}", file=sys.stderr)
    keys = ("volume_hull", "volume_mesh", "n_photographs", "step_deg", "pixel_size", "diameter_equivalent",
            "sphericity", "principal_lengths", "grain_side")
    print(json.dumps({k: s[k] for k in keys} | {"out": str(args.out), "wall_s": s["wall_s"]["total"]}, indent=1))
    return 0
