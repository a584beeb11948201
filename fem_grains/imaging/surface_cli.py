"""``fem-grains surface synth|analyze``: synthetic self-affine height maps and their analysis.

  fem-grains surface synth --n 256 --spacing 0.5um --hurst 0.8 --rms-height 0.77um \\
      --rolloff-wavelength 40um --short-wavelength 2um --seed 1 --out rough.npy
  fem-grains surface analyze rough.npy [--spacing 0.5um] [--form plane|sphere|none] \\
      [--json rough_stats.json] [--png rough_stats.png]

``synth`` writes ``FILE.npy`` (heights in m, first index x, second y, centred on the contact
pole) and ``FILE.json`` beside it (the spacing and the parameters), which ``analyze`` reads
when ``--spacing`` is left out. ``analyze`` removes the form, then reports rms height, rms
slope g (finite differences; the spectral value beside it), the radially averaged power
spectrum and its Hurst exponent: a JSON record and a PNG of the map and spectrum
(:mod:`fem_grains.imaging.surface`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from fem_grains.units import to_si


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``surface`` subcommand with ``synth`` and ``analyze``."""
    p = subparsers.add_parser("surface", help="rough-surface height maps: synthesise, analyse (ch. 6)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="surface_command", required=True, metavar="ACTION")
    s = sub.add_parser("synth", help="a synthetic self-affine Gaussian surface (.npy)")
    s.add_argument("--n", default="256", help="points per side, N or NX,NY (default 256)")
    s.add_argument("--spacing", required=True, help="grid spacing, a length (e.g. 0.5um)")
    s.add_argument("--hurst", type=float, default=0.8, help="Hurst exponent H in (0, 1] (default 0.8)")
    s.add_argument("--rms-height", required=True, help="rms height, a length (e.g. 0.77um)")
    s.add_argument("--rolloff-wavelength", default=None, help="roll-off wavelength (default the map side)")
    s.add_argument("--short-wavelength", default=None, help="short-wavelength cut-off (default 4 x spacing)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--out", type=Path, required=True, help="output FILE.npy (.npz, .tif also written)")
    s.set_defaults(func=run_synth)
    a = sub.add_parser("analyze", help="rms height, rms slope, PSD and Hurst exponent of a map (JSON + PNG)")
    a.add_argument("map", type=Path, help="height map: .npy, .npz, .txt/.csv grid or .tif (heights in m)")
    a.add_argument("--spacing", default=None, help="grid spacing, a length (needed unless the file carries it)")
    a.add_argument("--form", choices=("plane", "sphere", "none"), default="plane",
                   help="form removed before the statistics: least-squares plane (default), plane + "
                        "spherical paraboloid, or the mean only")
    a.add_argument("--fit-range", default=None, metavar="LONG,SHORT",
                   help="wavelengths bounding the Hurst fit (e.g. 30um,3um); default 2 q_min .. Nyquist / 4")
    a.add_argument("--no-window", action="store_true", help="no Hann window before the FFT (periodic maps)")
    a.add_argument("--json", type=Path, default=None, help="record (default MAP_stats.json)")
    a.add_argument("--png", type=Path, default=None, help="chart (default next to the JSON)")
    a.set_defaults(func=run_analyze)


def run_synth(args: argparse.Namespace) -> int:
    from fem_grains.errors import InputError
    from fem_grains.imaging.surface import self_affine_surface, write_height_map

    try:
        n = [int(v) for v in str(args.n).split(",")]
    except ValueError:
        raise InputError(f"--n: expected N or NX,NY, got {args.n!r}") from None
    spacing = to_si(args.spacing, "length", "--spacing")
    lam_r = None if args.rolloff_wavelength is None else to_si(args.rolloff_wavelength, "length", "--rolloff-wavelength")
    lam_s = None if args.short_wavelength is None else to_si(args.short_wavelength, "length", "--short-wavelength")
    hm = self_affine_surface(n[0] if len(n) == 1 else n, spacing, args.hurst,
                             to_si(args.rms_height, "length", "--rms-height"), rolloff_wavelength=lam_r,
                             short_wavelength=lam_s, seed=args.seed)
    meta = {"hurst": args.hurst, "rms_height": float(to_si(args.rms_height, "length")), "seed": args.seed,
            "rolloff_wavelength": lam_r if lam_r is not None else hm.size[0],
            "short_wavelength": lam_s if lam_s is not None else 4.0 * spacing}
    out = write_height_map(hm, args.out, meta)
    print(f"surface synth: {hm.shape[0]} x {hm.shape[1]} points, spacing {spacing * 1e6:.4g} um, H = {args.hurst}, "
          f"rms height {meta['rms_height'] * 1e6:.4g} um -> {out}")
    return 0


def run_analyze(args: argparse.Namespace) -> int:
    from fem_grains.imaging.surface import analyze_height_map, plot_height_map, read_height_map

    spacing = None if args.spacing is None else to_si(args.spacing, "length", "--spacing")
    hm = read_height_map(args.map, spacing)
    q_min = q_max = None
    if args.fit_range is not None:
        from fem_grains.errors import InputError

        parts = str(args.fit_range).split(",")
        if len(parts) != 2:
            raise InputError(f"--fit-range: expected LONG,SHORT wavelengths, got {args.fit_range!r}")
        long_w, short_w = (to_si(v, "length", "--fit-range") for v in parts)
        if not 0 < short_w < long_w:
            raise InputError(f"--fit-range: need 0 < SHORT < LONG, got {args.fit_range!r}")
        q_min, q_max = 2 * math.pi / long_w, 2 * math.pi / short_w
    resid, stats = analyze_height_map(hm, form=args.form, window=not args.no_window, q_min=q_min, q_max=q_max)
    js = args.json or args.map.with_name(args.map.stem + "_stats.json")
    png = args.png or js.with_suffix(".png")
    js.parent.mkdir(parents=True, exist_ok=True)
    record = {"map": str(args.map), **stats.as_dict()}
    js.write_text(json.dumps(record, indent=1))
    plot_height_map(resid, stats, png, title=args.map.name)
    print(f"surface analyze: {args.map.name}: rms height {stats.rms_height * 1e6:.4g} um, rms slope g "
          f"{stats.rms_slope:.4g} (finite differences; spectral {stats.rms_slope_spectral:.4g}), Hurst "
          f"{stats.hurst['hurst']:.3f}; record {js}, chart {png}")
    return 0
