"""PNG figures of the fabric analysis (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fem_grains.imaging.fabric import rose_histogram
from fem_grains.plotting import pyplot


def rose_plot(path: str | Path, vectors: np.ndarray, scalar: np.ndarray | None = None,
              scalar_name: str = "", title: str = "", azimuth_deg: float = 0.0, bins: int = 18,
              cmap: str = "Greys") -> Path:
    """Rose diagram over 0-180 degrees on a vertical plane, bars shaded by the mean ``scalar``
    per bin (Figs. 2-4 to 2-8).

    Parameters
    ----------
    path
        PNG to write.
    vectors
        (N, 3) vectors (orientations).
    scalar
        Optional (N,) per-vector scalar (contact area, EI, sphericity, ...).
    scalar_name, title
        Colour-bar label and title.
    azimuth_deg, bins
        Vertical plane and number of bins, see :func:`fem_grains.imaging.fabric.rose_histogram`.
    cmap
        Matplotlib colour map of the shading.

    Returns
    -------
    pathlib.Path
    """
    plt = pyplot()
    counts, edges, mean = rose_histogram(vectors, azimuth_deg, bins, scalar)
    th = np.radians(0.5 * (edges[1:] + edges[:-1]))
    width = np.radians(edges[1] - edges[0])
    fig = plt.figure(figsize=(5, 3.4))
    ax = fig.add_subplot(projection="polar")
    if scalar is not None and np.isfinite(mean).any():
        import matplotlib as mpl

        norm = mpl.colors.Normalize(np.nanmin(mean), np.nanmax(mean))
        colours = plt.get_cmap(cmap)(norm(np.nan_to_num(mean, nan=np.nanmin(mean))))
        ax.bar(th, counts, width=width, color=colours, edgecolor="k", linewidth=0.5)
        sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.1, label=scalar_name)
    else:
        ax.bar(th, counts, width=width, color="0.6", edgecolor="k", linewidth=0.5)
    ax.set_thetamin(0)
    ax.set_thetamax(180)
    ax.set_rlabel_position(100)
    ax.tick_params(axis="y", labelsize=6)
    ax.set_title(title or f"n = {int(counts.sum())}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def network_distributions(path: str | Path, grains, contacts, network) -> Path:
    """Figs. 2-14 to 2-17: intermediate-axis size, coordination number, contact area per network,
    and coordination number against the number of 3-cycles.

    Parameters
    ----------
    path
        PNG to write.
    grains, contacts, network
        :class:`~fem_grains.imaging.morphology.GrainTable`,
        :class:`~fem_grains.imaging.contacts.Contacts`, :class:`~fem_grains.imaging.network.Network`.

    Returns
    -------
    pathlib.Path
    """
    plt = pyplot()
    nets = (("contact network", network.in_contact), ("truss network", network.in_truss),
            ("force chains", network.in_chain))
    fig, axs = plt.subplots(1, 4, figsize=(15, 3.4))
    size = grains.axis_lengths[:, 1] * 1e6
    for name, m in nets:
        if m.any():
            for ax, val in ((axs[0], size[m]), (axs[1], network.coordination[m])):
                v = np.sort(val)
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=f"{name} ({m.sum()})")
        cm = m[contacts.a - 1] & m[contacts.b - 1] if len(contacts) else np.zeros(0, bool)
        if name == "force chains":
            cm = network.contact_chain
        elif name == "truss network":
            cm = network.contact_truss
        if cm.any():
            v = np.sort(contacts.area_vox2[cm])
            axs[2].step(v, np.arange(1, v.size + 1) / v.size, where="post", label=name)
    axs[0].set_xlabel("intermediate axis length (um)")
    axs[1].set_xlabel("coordination number")
    axs[2].set_xlabel("contact area (voxel$^2$)")
    axs[2].set_xscale("log")
    for ax in axs[:3]:
        ax.set_ylabel("cumulative fraction")
        ax.legend(fontsize=7)
    t = network.in_truss
    axs[3].scatter(network.triangles[t], network.coordination[t], s=6, label="truss network")
    c = network.in_chain
    axs[3].scatter(network.triangles[c], network.coordination[c], s=6, label="force chains")
    axs[3].set_xlabel("number of 3-cycles")
    axs[3].set_ylabel("coordination number")
    axs[3].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def projections(path: str | Path, mip: np.ndarray, filtered: np.ndarray, kept: np.ndarray,
                voxel_size: float) -> Path:
    """Fig. 2-19: maximum-intensity projection of the vectorial volume, low-pass filtered, and
    the lines kept by the watershed.

    Parameters
    ----------
    path
        PNG to write.
    mip, filtered, kept
        The projection, its low-pass version and the kept line labels (2D, (z, x)).
    voxel_size
        Voxel edge, metres (axes in mm).

    Returns
    -------
    pathlib.Path
    """
    plt = pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(12, 4))
    ext = [0, mip.shape[1] * voxel_size * 1e3, 0, mip.shape[0] * voxel_size * 1e3]
    for ax, img, t in ((axs[0], mip, "MIP (intensity = contact area)"), (axs[1], filtered, "low-pass"),
                       (axs[2], kept > 0, "watershed, short lines removed")):
        ax.imshow(img, origin="lower", cmap="magma", extent=ext)
        ax.set_title(t, fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
