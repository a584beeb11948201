"""Draws docs/figures/rolling_convention.png: the ``rolling`` case's set-up and Johnson's creep
convention (docs/contact_cases.md). Run: ``python docs/figures/rolling_convention.py``."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch, Arc  # noqa: E402


def arrow(ax, p, q, color="k", **kw):
    ax.add_patch(FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=12, color=color, lw=1.4, **kw))


def main(path=Path(__file__).with_suffix(".png")):
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 5.2), gridspec_kw={"width_ratios": [1.35, 1]})
    R, phi = 1.0, np.radians(25)
    n = np.array([np.cos(phi), np.sin(phi)])
    t = np.array([-n[1], n[0]])
    c2 = 2 * R * n
    xc = R * n
    for c, lab, core in ((np.zeros(2), "sphere 1 (held: rigid core,\nthe solver's frame)", "0.75"),
                         (c2, "sphere 2 (identical; its own\nframe orbits and spins)", "0.85")):
        ax.add_patch(Circle(c, R, fc="#dbe9f6", ec="k", lw=1.2))
        ax.add_patch(Circle(c, 0.5 * R, fc=core, ec="0.4", lw=0.8, hatch="//"))
        off = np.array([0.0, -0.72 * R]) if not c.any() else np.array([0.3, -0.42 * R])
        ax.text(*(c + off), lab, ha="center", va="top", fontsize=8)
    ax.plot([0, c2[0]], [0, c2[1]], "k:", lw=0.8)
    ax.plot([0, 2 * R], [0, 0], "k:", lw=0.8)
    ax.add_patch(Arc((0, 0), 1.3, 1.3, theta1=0, theta2=np.degrees(phi), lw=1))
    ax.text(0.72, 0.13, "phi", fontsize=10)
    ax.plot(*xc, "ro", ms=6)
    ax.annotate("contact (moves by R dphi\nover sphere 1)", xc, (1.05, -1.1), fontsize=8, color="r",
                arrowprops={"arrowstyle": "->", "lw": 0.7, "color": "r"})
    arrow(ax, xc, xc + 0.7 * t, "r")
    ax.text(*(xc + 0.72 * t + np.array([-0.35, 0.05])), "rolling direction,\nV = R phi'", fontsize=8, color="r")
    # spin of sphere 2
    ax.add_patch(Arc(c2, 1.3, 1.3, theta1=np.degrees(phi) + 40, theta2=np.degrees(phi) + 140, lw=1.2, color="C2"))
    arrow(ax, c2 + 0.65 * np.array([np.cos(phi + np.radians(138)), np.sin(phi + np.radians(138))]),
          c2 + 0.65 * np.array([np.cos(phi + np.radians(145)), np.sin(phi + np.radians(145))]), "C2")
    ax.text(*(c2 + np.array([-0.2, 0.75])), "psi' = (2 - xi) phi'", color="C2", fontsize=9)
    # traction on sphere 1
    arrow(ax, xc - 0.25 * n, xc - 0.25 * n + 0.45 * t, "C3")
    ax.annotate("Q on sphere 1\n(> 0 for xi > 0)", xc - 0.25 * n + 0.2 * t, (-1.15, 1.2), color="C3", fontsize=8,
                arrowprops={"arrowstyle": "->", "lw": 0.7, "color": "C3"})
    ax.text(-1.05, 2.35, "peripheral speeds relative to the contact:\n"
            "  V1 = R phi' (sphere 1),  V2 = R (psi' - phi') (sphere 2)\n"
            "creep  xi = (V1 - V2) / V,  V = R phi'  (rolling radius R)\n"
            "xi = 0: equal material velocities at the contact (psi' = 2 phi')", fontsize=8.5, va="top")
    ax.set_xlim(-1.2, 3.0)
    ax.set_ylim(-1.25, 2.45)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("default: two identical spheres (Dundurs beta = 0, Eq. 4-5)", fontsize=10)

    # rigid flat: where the platen's material pivots
    bx.add_patch(Circle((0, 0), R, fc="#dbe9f6", ec="k", lw=1.2))
    bx.add_patch(Circle((0, 0), 0.5 * R, fc="0.75", ec="0.4", lw=0.8, hatch="//"))
    dn = 0.12
    xp = R - dn
    bx.fill_between([xp, xp + 0.25], -1.1, 1.1, color="0.6")
    bx.text(xp + 0.3, 0.95, "rigid platen\n(--flat rigid)", fontsize=8)
    bx.plot([0, R], [0, 0], "k:", lw=0.8)
    bx.plot(xp, 0, "ro", ms=5)
    bx.plot(R, 0, "k^", ms=6)
    bx.annotate("contact point on the plane\n(R - delta_n from the centre):\nthe earlier pivot, zero creep\n"
                "= Johnson's xi = delta_n / R", (xp, 0), (-0.2, 0.55), fontsize=7.5,
                arrowprops={"arrowstyle": "->", "lw": 0.7})
    bx.annotate("pivot at the rolling radius R\n(now: Johnson's zero creep)", (R, 0), (0.1, -0.65), fontsize=7.5,
                arrowprops={"arrowstyle": "->", "lw": 0.7})
    bx.text(-1.0, -1.3, "one elastic body: beta = (1 - 2 nu)/(2 (1 - nu)); the pressure strains the\n"
            "sphere's surface by ~(1 - 2 nu) p0 / (6 G): Johnson (2G) compared at\n"
            "xi - (1 - 2 nu) p0 / (6 G) - delta_n / (8 R)", fontsize=7.5, va="top")
    bx.set_xlim(-1.1, 1.6)
    bx.set_ylim(-1.75, 1.3)
    bx.set_aspect("equal")
    bx.axis("off")
    bx.set_title("--flat rigid: sphere under a rolling rigid platen", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(main())
