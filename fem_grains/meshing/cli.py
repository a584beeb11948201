"""``fem-grains mesh LABELS --voxel-size 5um --out DIR``: mesh every grain of a labelled volume.

Heavy modules (gmsh, scikit-image, dolfinx) are imported inside :func:`run_mesh` only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fem_grains.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``mesh`` subcommand."""
    p = subparsers.add_parser(
        "mesh",
        help="mesh the grains of a labelled volume (ch. 3.2.2)",
        description=(
            "Turn a labelled volume (0 = void, k = grain k) into one tetrahedral mesh per grain "
            "and write grains.msh (physical volume/surface per grain, tag = label, metres), "
            "grains.xdmf (cell tags 'body', facet tags 'surface'), quality.json and quality.png."
        ),
    )
    p.add_argument("labels", help="labelled volume: .npy, .tif/.tiff or .h5/.hdf5 (dataset 'labels' or the only one)")
    p.add_argument("--voxel-size", default=None,
                   help="voxel edge, e.g. 5um (default: the voxel size stored in the file, if any)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--size", default=None,
                   help="largest element edge (flat faces), a length (e.g. 40um) or voxels ('8vox'); default 5 voxels")
    p.add_argument("--size-min", default=None, help="smallest edge (angular features); default 1.5 voxels")
    p.add_argument("--chord-tol", type=float, default=0.15,
                   help="largest surface deviation, voxels (sets the curvature-adapted size)")
    p.add_argument("--min-angle", type=float, default=5.0, help="minimum dihedral angle aimed for (degrees)")
    p.add_argument("--sigma", type=float, default=0.8, help="Gaussian smoothing of the indicator (voxels)")
    p.add_argument("--contact-shrink", type=float, default=0.5,
                   help="neighbour weight s: surfaces recede ~1.25 sigma s/(1+s) voxels at image contacts")
    p.add_argument("--min-voxels", type=int, default=64, help="drop grains with fewer voxels (with a warning)")
    p.add_argument("--labels-only", type=int, nargs="+", default=None, metavar="LABEL",
                   help="mesh only these labels")
    p.add_argument("--jobs", type=int, default=1, help="worker processes")
    p.add_argument("--no-xdmf", action="store_true", help="skip the XDMF output")
    p.add_argument("--no-gaps", action="store_true", help="skip the gap analysis of image contacts")
    p.add_argument("--vertical-axis", type=int, default=2, choices=(0, 1, 2),
                   help="array axis of the oedometer's moving platen (for the walls in quality.json)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_mesh)


def read_labels(path: str | Path):
    """Read a labelled volume (.npy, .tif/.tiff, .h5/.hdf5, a TIFF folder, ...) with
    :func:`fem_grains.imaging.io.read_volume`; returns (array, voxel size or None)."""
    import numpy as np

    from fem_grains.imaging.io import read_volume

    path = Path(path)
    if not path.exists():
        raise InputError(f"labels file not found: {path}")
    vol = read_volume(path)
    return np.asarray(vol.data), vol.voxel_size


def run_mesh(args: argparse.Namespace) -> int:
    """Run ``fem-grains mesh``."""
    import json
    import warnings

    from fem_grains.units import length_or_voxels, to_si

    data, file_voxel = read_labels(args.labels)
    if args.voxel_size is None:
        if file_voxel is None:
            raise InputError(f"{args.labels} carries no voxel size: give --voxel-size (e.g. 5um)")
        voxel = float(file_voxel)
    else:
        voxel = to_si(args.voxel_size, "length", "--voxel-size")
    if not voxel > 0:
        raise InputError(f"--voxel-size must be positive, got {args.voxel_size}")
    from fem_grains.meshing.from_labels import MeshParams, check_labels, mesh_labels, write_outputs

    params = MeshParams(
        size_max=length_or_voxels(args.size, voxel, 5.0, "--size"),
        size_min=length_or_voxels(args.size_min, voxel, 1.5, "--size-min"),
        chord_tol=args.chord_tol,
        min_angle=args.min_angle,
        sigma=args.sigma,
        contact_shrink=args.contact_shrink,
        min_voxels=args.min_voxels,
    ).validate()
    try:
        labels = check_labels(data, voxel)
    except InputError as err:
        raise InputError(f"{args.labels}: {err}") from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the same facts are printed below and in quality.json
        result = mesh_labels(labels, voxel, params, select=args.labels_only, jobs=args.jobs, progress=not args.quiet)
    for lab, why in result.failed.items():
        print(f"grain {lab}: FAILED ({why})")
    if result.dropped:
        print(f"dropped {len(result.dropped)} grain(s) below {params.min_voxels} voxels: {result.dropped}")
    if result.border:
        print(f"{len(result.border)} grain(s) cut by the image border (flat-sided): {result.border}")
    report = write_outputs(result, args.out, labels=None if args.no_gaps else labels,
                           xdmf=not args.no_xdmf, vertical_axis=args.vertical_axis)
    t = report["totals"]
    gaps = report.get("contacts", {})
    if gaps.get("overlapping"):
        worst = {tuple(c["pair"]): -c["min_gap_m"] for c in gaps.get("per_contact", []) if c["min_gap_m"] < 0}
        listed = ", ".join(f"{a}-{b} ({1e6 * worst.get((a, b), float('nan')):.2f} um)" for a, b in gaps["overlapping"])
        print(f"WARNING: {len(gaps['overlapping'])} grain pair(s) interpenetrate beyond the tolerance "
              f"{1e6 * gaps['tolerance_m']:.2f} um after meshing: {listed}; see quality.json 'contacts'")
    print(json.dumps({
        "out": str(Path(args.out)),
        "grains": t["n_grains"], "missing": sorted(int(k) for k in report["missing"]),
        "cells": t.get("n_cells"), "nodes": t.get("n_nodes"),
        "min_dihedral_deg": t.get("min_dihedral_deg"),
        "max_abs_volume_rel_error": t.get("max_abs_volume_rel_error"),
        "stable_dt_s": t.get("stable_dt_s"),
        "max_overlap_m": report.get("contacts", {}).get("max_overlap_m"),
        "wall_s": report["wall_s"],
    }, indent=1))
    return 1 if result.failed else 0
