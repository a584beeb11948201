"""The whole ch. 2 analysis of one volume: segmentation -> contacts -> morphology -> fabric ->
networks, and the files ``fem-grains image analyze`` writes (documented in the README)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from fem_grains.errors import InputError
from fem_grains.imaging import contacts as _contacts
from fem_grains.imaging import fabric as _fabric
from fem_grains.imaging import morphology as _morph
from fem_grains.imaging import network as _network
from fem_grains.imaging import segment as _segment
from fem_grains.imaging.progress import Stages

GRAIN_COLUMNS = ["label", "volume_voxels", "volume_m3", "cx", "cy", "cz", "surface_m2", "sphericity", "ei",
                 "major_m", "intermediate_m", "minor_m", "ax", "ay", "az", "I1", "I2", "I3",
                 "coordination", "triangles", "in_truss", "in_chain", "touches_border"]
CONTACT_COLUMNS = ["a", "b", "region", "area_voxels", "area_m2", "nx", "ny", "nz", "bx", "by", "bz",
                   "alpha_deg", "px", "py", "pz", "n_links", "in_truss", "vertical", "in_chain"]


def analyze_volume(
    volume: np.ndarray,
    voxel_size: float,
    out_dir: str | Path | None = None,
    labelled: bool = False,
    connectivity: int = 26,
    T: float = 0.04,
    level: float = 0.2,
    threshold_method: str = "gaussian",
    bright_solid: bool = True,
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0),
    max_angle_deg: float = 35.0,
    azimuth_deg: float = 0.0,
    slab_vox: int = 50,
    section_vox: int = 60,
    min_links: int = 4,
    plots: bool = True,
    progress: bool = True,
) -> dict:
    """Run steps 2-6 of issue 4 on one volume and (optionally) write the output folder.

    Parameters
    ----------
    volume
        Grey image, or a labelled volume (1..N, 0 void) with ``labelled=True``.
    voxel_size
        Voxel edge, metres.
    out_dir
        Folder for ``labels.tif``, ``grains.csv``, ``contacts.csv``, ``summary.json`` and PNGs
        (nothing written when None).
    labelled
        Skip segmentation.
    connectivity
        6 (thesis) or 26 for the contacts.
    T, level
        Watershed threshold and level (fractions of Dmax).
    threshold_method
        ``"gaussian"`` or ``"otsu"``.
    bright_solid
        Solid brighter than void.
    direction, max_angle_deg
        Major principal direction and the load-transmission angle.
    azimuth_deg
        Vertical plane of the rose diagrams.
    slab_vox, section_vox
        Slab thickness of the projections and section size of the column density (voxels).
    min_links
        Smallest contact kept, in voxel links of ``connectivity`` (a shared face at 6; a face,
        edge or corner neighbour pair at 26); see :func:`~fem_grains.imaging.contacts.find_contacts`.
    plots
        Write the PNGs.
    progress
        Stage messages and progress bars on stderr.

    Returns
    -------
    dict
        The summary (the content of ``summary.json``) with an extra ``"_data"`` entry holding
        the Python objects (labels, grains, contacts, network).
    """
    v = _segment.check_voxel_size(voxel_size)
    stages = Stages(progress)
    summary: dict = {"voxel_size_m": v, "shape": list(np.shape(volume)), "connectivity": connectivity,
                     "min_contact_links": int(min_links), "labelled_input": bool(labelled)}
    if labelled:
        with stages("check labels"):
            labels = _contacts.check_labels(volume)
    else:
        img = _segment.check_volume(volume)
        with stages("threshold"):
            th = _segment.solid_threshold(img, threshold_method)
        with stages("solid phase"):
            solid = _segment.solid_phase(img, th.used, bright_solid)
        with stages("distance map"):
            D = _segment.distance_map(solid, 1.0)
        with stages("watershed"):
            labels = _segment.watershed(D, solid, T, level)
        del D, solid
        summary["threshold"] = th.to_dict()
        summary["watershed"] = {"T": T, "level": level}
    with stages("morphology"):
        grains = _morph.grain_properties(labels, v, progress=progress)
    with stages("contacts"):
        con = _contacts.find_contacts(labels, v, connectivity, grains.centroid, min_links)
    with stages("fabric and networks"):
        net = _network.contact_network(con, grains.centroid, direction, max_angle_deg)
        fab_n = _fabric.fabric_tensor(con.normal) if len(con) else None
        fab_b = _fabric.fabric_tensor(con.branch) if len(con) else None
        sel = net.contact_truss & net.contact_vertical
        vv = _network.vectorial_volume(labels.shape, grains.centroid, con, sel, v)
        density = _network.column_density(vv, section_vox)
        ny = labels.shape[1]
        start = max(0, ny // 2 - slab_vox // 2)
        mip = _network.max_intensity_projection(vv, axis=1, start=start, thickness=slab_vox)
        filt, kept = _network.filter_projection(mip, min_length_vox=section_vox)
    summary.update({
        "n_grains": len(grains),
        "n_grains_touching_border": int(grains.touches_border.sum()),
        "n_contacts": len(con),
        "n_contact_pairs": int(len(con.pairs)),
        "fabric_normals": fab_n.to_dict() if fab_n else None,
        "fabric_branch": fab_b.to_dict() if fab_b else None,
        "table_2_4": net.table_row(),
        "column_density_per_section": density,
        "section_vox": section_vox,
        "load_direction": list(map(float, net.direction)),
        "max_angle_deg": max_angle_deg,
        "median_alpha_deg": float(np.nanmedian(con.alpha_deg)) if len(con) else None,
        "stage_seconds": stages.times,
    })
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        with stages("write outputs"):
            from fem_grains.imaging.io import write_labels

            write_labels(out / "labels.tif", labels, v)
            _write_grains(out / "grains.csv", grains, net)
            _write_contacts(out / "contacts.csv", con, net)
            if plots and len(con):
                _write_plots(out, grains, con, net, mip, filt, kept, v, azimuth_deg)
            summary["stage_seconds"] = stages.times
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
    summary["_data"] = dict(labels=labels, grains=grains, contacts=con, network=net, vectorial_volume=vv)
    return summary


def _write_grains(path, g, net):
    rows = np.column_stack([
        g.label, g.volume_voxels, g.volume_m3, g.centroid, g.surface_m2, g.sphericity, g.ei,
        g.axis_lengths, g.axes[:, :, 0], g.inertia_eigvals, net.coordination, net.triangles,
        net.in_truss.astype(int), net.in_chain.astype(int), g.touches_border.astype(int)])
    _csv(path, GRAIN_COLUMNS, rows, int_cols={0, 1, 18, 19, 20, 21, 22})


def _write_contacts(path, c, net):
    rows = np.column_stack([
        c.a, c.b, c.region, c.area_voxels, c.area_m2, c.normal, c.branch, c.alpha_deg, c.point,
        c.n_links, net.contact_truss.astype(int), net.contact_vertical.astype(int),
        net.contact_chain.astype(int)]) if len(c) else np.zeros((0, len(CONTACT_COLUMNS)))
    _csv(path, CONTACT_COLUMNS, rows, int_cols={0, 1, 2, 3, 15, 16, 17, 18})


def _csv(path, cols, rows, int_cols):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([int(x) if i in int_cols else f"{x:.9g}" for i, x in enumerate(r)])


def _write_plots(out, g, c, net, mip, filt, kept, v, az):
    from fem_grains.imaging import plots

    big = np.where(g.volume_voxels[c.a - 1] >= g.volume_voxels[c.b - 1], c.a, c.b) - 1  # larger grain
    plots.rose_plot(out / "rose_normals_area.png", c.normal, c.area_vox2, "contact area (voxel^2)",
                    "contact normals (CNV)", az)
    plots.rose_plot(out / "rose_branch_area.png", c.branch, c.area_vox2, "contact area (voxel^2)",
                    "branch vectors (BV)", az)
    # alpha shaded by EI, S and CA (Fig. 2-8): alpha as a direction on the half plane
    al = np.radians(c.alpha_deg)
    avec = np.stack([np.cos(al), np.zeros_like(al), np.sin(al)], 1)
    plots.rose_plot(out / "rose_alpha_ei.png", avec, g.ei[big], "EI", "alpha (deg), shaded by EI")
    plots.rose_plot(out / "rose_alpha_sphericity.png", avec, g.sphericity[big], "S", "alpha, shaded by S")
    plots.rose_plot(out / "rose_alpha_area.png", avec, c.area_vox2, "CA (voxel^2)", "alpha, shaded by CA")
    plots.rose_plot(out / "rose_major_axis_ei.png", g.axes[:, :, 0], g.ei, "EI", "grain major axes")
    plots.network_distributions(out / "networks.png", g, c, net)
    plots.projections(out / "vectorial_volume.png", mip, filt, kept, v)


def check_output_dir(path) -> Path:
    """The output folder as a Path; refuses an existing file."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"--out {p} exists and is not a folder")
    return p
