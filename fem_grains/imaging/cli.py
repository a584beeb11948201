"""``fem-grains image analyze VOLUME --voxel-size 5um --out DIR`` (heavy imports inside)."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add the ``image`` command with its ``analyze`` subcommand."""
    p = subparsers.add_parser("image", help="image-based fabric analysis (ch. 2)")
    sub = p.add_subparsers(dest="image_command", required=True, metavar="SUBCOMMAND")
    a = sub.add_parser("analyze", help="segment a 3D image and analyse contacts, fabric and force chains",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    a.add_argument("volume", help="3D image: .tif stack, folder of .tif slices, .raw, .npy or .h5")
    a.add_argument("--voxel-size", required=False, default=None,
                   help="voxel edge, e.g. 5um (required unless the file stores it)")
    a.add_argument("--out", required=True, help="output folder")
    a.add_argument("--labelled", action="store_true", help="input is already labelled (1..N, 0 void)")
    a.add_argument("--connectivity", type=int, choices=(6, 26), default=26, help="contact connectivity")
    a.add_argument("--T", type=float, default=0.04, help="watershed threshold, fraction of Dmax")
    a.add_argument("--level", type=float, default=0.2, help="watershed level, fraction of Dmax")
    a.add_argument("--threshold", choices=("gaussian", "otsu"), default="gaussian",
                   help="solid-phase threshold used (both are reported)")
    a.add_argument("--dark-solid", action="store_true", help="solid is darker than void")
    a.add_argument("--max-angle", type=float, default=35.0, help="load-transmission angle, degrees")
    a.add_argument("--azimuth", type=float, default=0.0, help="vertical plane of the roses, degrees")
    a.add_argument("--min-contact-links", "--min-contact-area", type=int, default=4, dest="min_contact_links",
                   help="smallest contact kept, in voxel links of the connectivity (6: shared faces; 26: face, "
                        "edge or corner neighbours); 4 drops pairs across gaps above about one voxel")
    a.add_argument("--shape", default=None, help="raw files: nz,ny,nx")
    a.add_argument("--dtype", default=None, help="raw files: uint8, uint16, float32, ...")
    a.add_argument("--byte-order", choices=("little", "big"), default="little", help="raw files")
    a.add_argument("--dataset", default=None, help="HDF5 dataset path")
    a.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    a.add_argument("--quiet", action="store_true", help="no progress messages")
    a.set_defaults(func=_analyze)


def _analyze(args) -> int:
    import sys

    from fem_grains.errors import InputError
    from fem_grains.imaging.analyze import analyze_volume, check_output_dir
    from fem_grains.imaging.io import read_volume
    from fem_grains.units import to_si

    vs = None if args.voxel_size is None else to_si(args.voxel_size, "length", "--voxel-size")
    if vs is not None and not vs > 0:
        raise InputError(f"--voxel-size must be positive, got {args.voxel_size!r}")
    shape = None
    if args.shape:
        try:
            shape = tuple(int(s) for s in args.shape.split(","))
        except ValueError:
            raise InputError(f"--shape must be nz,ny,nx, got {args.shape!r}") from None
    out = check_output_dir(args.out)
    vol = read_volume(args.volume, vs, shape, args.dtype, args.byte_order, args.dataset)
    if vol.voxel_size is None:
        raise InputError(f"{args.volume}: the file stores no voxel size; give --voxel-size (e.g. 5um)")
    s = analyze_volume(
        vol.data, vol.voxel_size, out, labelled=args.labelled, connectivity=args.connectivity, T=args.T,
        level=args.level, threshold_method=args.threshold, bright_solid=not args.dark_solid,
        max_angle_deg=args.max_angle, azimuth_deg=args.azimuth, min_links=args.min_contact_links,
        plots=not args.no_plots, progress=not args.quiet,
    )
    t = s["table_2_4"]
    print(f"{s['n_grains']} grains, {s['n_contacts']} contacts; contact network {t['contact_network']}, "
          f"truss {t['truss_network']} ({t['truss_pct']:.0f}%), force chains {t['force_chains']} "
          f"({t['force_chains_pct']:.0f}%); results in {out}", file=sys.stdout)
    return 0
