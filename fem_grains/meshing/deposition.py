"""A random dense packing of uniform spheres deposited in a cylinder ("drop and roll").

The ``triaxial`` scene's synthetic dense sand: spheres of radius ``R`` are dropped one by one at
a random ``(x, y)`` inside a cylinder (axis z, floor at ``z = 0``) and, under gravity, fall and
roll on what is already there until they rest on supports that carry them: the sequential
deposition of Visscher & Bolsterli (1972), *Random packing of equal and unequal spheres in two
and three dimensions*, Nature 239, 504-507 (see also Jodrey & Tory 1979, Simulation 32, 1-12).
A dropped sphere

1. falls vertically until it touches a sphere or the floor;
2. rolls on one sphere (along the great circle of its centre about the support, downwards) or
   in the groove of two supports (two spheres: a circle; a sphere and the wall: the loop where
   the sphere's shell meets the wall's cylinder), until it touches another support, or a
   support stops carrying it (its normal reaction, from the non-negative least-squares balance
   of gravity on the contact normals, reaches zero), or it reaches the lowest point of the path;
3. rests when gravity is balanced by non-negative reactions of its supports (three spheres or
   the wall, the floor, or two supports at the bottom of their groove).

Every contact is reached by an exact event along an exact path (bisection to round-off on the
sampled path) and polished by Gauss-Newton on the supports' equations, so that a sphere's
contacts lie at centre distance ``2 R + gap`` (the wall at ``r = r_c - R - gap``, the floor at
``z = R + gap``) to round-off (relative 1e-12), which is what
:func:`fem_grains.meshing.seat_packing.seat_sphere_packing` needs to close the meshed facets'
chord sag at every contact. The packing is anisotropic as an air-pluviated sample (thesis ch.
7.3.1): the supports of a sphere lie below it. Solid fraction ~0.58 in the bulk (Visscher &
Bolsterli: 0.582), less in a cylinder a few grains across (the wall's ordered layer, the rough
top); every sphere has at least one support (no rattler under gravity) but the sample is only
stable under gravity: under isotropic compression its contact network still rearranges.

The cylinder's radius is set so that the deposited column has the requested ``aspect``
(height / diameter): a first deposition at an estimated solid fraction, then the radius rescaled
by ``(h / (2 aspect r_c))^(1/3)`` and deposited again (the same random sequence), up to
``passes`` times. The height is the top of the highest sphere plus ``gap``: a top platen at
``z = h`` touches the highest sphere. The top of a deposited column is rough (its highest
sphere stood 0.28 R above the next in a 400-grain column); the last layer's spheres each take the
lowest rest of ``top_trials`` drops (they fill the top's holes), so that a few spheres lie within
the seating's tolerance (about two chord sags, 0.18 R at MR 0.3) of the top platen, not one: the
platen starts on a tripod. SI units (m). The per-sphere work (paths, events, the
balance) is vectorised numpy over the path's samples and the nearby spheres; the deposition
itself is sequential (each sphere rests on the ones before).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.optimize import nnls

from fem_grains.errors import InputError

__all__ = ["cylinder_deposited_sites", "DepositedPacking", "packing_contacts"]

_FLOOR, _WALL = -1, -2
_EZ = np.array([0.0, 0.0, 1.0])
_SAMPLES = 256          # samples along a path segment (events bracketed, then bisected)
_MAX_SEGMENTS = 200     # path segments of one sphere before it is redrawn


@dataclass
class DepositedPacking:
    """A deposited packing in a cylinder and its contacts.

    Attributes
    ----------
    centres
        Sphere centres (n, 3), m; deposition order (body id ``i + 1`` for ``centres[i]``).
    radius, gap
        Sphere radius and the gap at every contact (m).
    cylinder_radius, height
        The cylinder (axis through x = y = 0, floor z = 0, top platen z = height), m.
    pairs
        Body-id pairs (p, 2), p[:, 0] < p[:, 1], of spheres in contact (centres ``2 R + gap``
        apart).
    wall, floor, top
        Body ids of the spheres touching the wall, the floor and the top platen.
    report
        Solid fraction, coordination numbers, rattlers, largest contact error, redraws (dict).
    """

    centres: npt.NDArray[np.float64]
    radius: float
    gap: float
    cylinder_radius: float
    height: float
    pairs: npt.NDArray[np.int64]
    wall: npt.NDArray[np.int64]
    floor: npt.NDArray[np.int64]
    top: npt.NDArray[np.int64]
    report: dict = field(default_factory=dict)


class _Depositor:
    """Sequential deposition of spheres (centre distance ``d`` at contact) in a cylinder whose
    centres stay within ``rw`` of the axis and above ``z0`` (module docstring)."""

    def __init__(self, d: float, rw: float, z0: float, n: int):
        self.d, self.rw, self.z0 = d, rw, z0
        self.c = np.zeros((n, 3))
        self.m = 0

    # -- constraint functions of a support (>= 0 outside, 0 at contact) and their normals ----
    def _normal(self, p, s):
        if s == _FLOOR:
            return _EZ.copy()
        if s == _WALL:
            r = math.hypot(p[0], p[1])
            return np.array([-p[0] / r, -p[1] / r, 0.0])
        v = p - self.c[s]
        return v / np.linalg.norm(v)

    def _normals(self, pts, s):
        """Unit normals of support ``s`` at points (M, 3), pointing away from it."""
        if s == _FLOOR:
            return np.broadcast_to(_EZ, pts.shape)
        if s == _WALL:
            r = np.hypot(pts[:, 0], pts[:, 1])[:, None]
            return np.column_stack([-pts[:, :2] / r, np.zeros(len(pts))])
        v = pts - self.c[s]
        return v / np.linalg.norm(v, axis=1)[:, None]

    def _values(self, pts, supports):
        """Gap functions (scaled by d^2) of ``supports`` at points (M, 3): (M, K)."""
        d2 = self.d ** 2
        out = np.empty((len(pts), len(supports)))
        for k, s in enumerate(supports):
            if s == _FLOOR:
                out[:, k] = (pts[:, 2] - self.z0) * self.d / d2
            elif s == _WALL:
                out[:, k] = (self.rw ** 2 - pts[:, 0] ** 2 - pts[:, 1] ** 2) / d2
            else:
                out[:, k] = (np.sum((pts - self.c[s]) ** 2, axis=1) - d2) / d2
        return out

    def _sphere_values(self, pts, idx):
        """Gap functions of spheres ``idx`` (scaled), (M, K), vectorised."""
        diff = pts[:, None, :] - self.c[idx][None, :, :]
        return (np.einsum("mki,mki->mk", diff, diff) - self.d ** 2) / self.d ** 2

    def _balance(self, p, supports):
        """Reactions (>= 0) of ``supports`` balancing gravity (NNLS) and the unbalanced part t."""
        if not supports:
            return np.zeros(0), -_EZ
        N = np.column_stack([self._normal(p, s) for s in supports])
        lam, _ = nnls(N, _EZ)
        return lam, N @ lam - _EZ

    def _lambdas(self, pts, active):
        """Reactions of the active supports along a path (least squares of gravity on their
        normals; the path is tangent to all of them): (M, len(active))."""
        Ns = np.stack([self._normals(pts, s) for s in active], axis=2)  # (M, 3, A)
        # (a sphere's normal parallel to the wall's where the groove's loop is radial: regularised)
        G = np.einsum("mia,mib->mab", Ns, Ns) + 1e-14 * np.eye(len(active))
        rhs = Ns[:, 2, :]
        return np.linalg.solve(G, rhs[..., None])[..., 0]

    # -- paths: points at parameters s in [0, 1] --------------------------------------------
    def _path(self, p, active, t):
        """A function s -> points of the path from p with the supports ``active`` kept in contact."""
        d = self.d
        if len(active) == 0:
            zlow = self.z0
            return lambda s: p + np.outer(s, -_EZ) * (p[2] - zlow)
        spheres = [a for a in active if a >= 0]
        if _WALL in active:  # sphere j and the wall: z descends, (x, y) on the wall's circle
            j = spheres[0]
            cj = self.c[j]
            rc = math.hypot(cj[0], cj[1])
            rw = self.rw
            if rc < 1e-9 * d:
                return None
            psi_c = math.atan2(cj[1], cj[0])
            dpsi = math.atan2(p[1], p[0]) - psi_c
            dpsi = (dpsi + math.pi) % (2 * math.pi) - math.pi
            sigma = 1.0 if dpsi >= 0 else -1.0
            if d > rw + rc:
                # the shell about j holds the wall's whole section at its equator: the wall meets
                # it in two circuits; the upper one's lowest point is opposite j (psi_c + pi)
                zmin = cj[2] + math.sqrt(d * d - (rw + rc) ** 2)
            else:  # one loop, lowest at psi_c (below j's equator, where j stops carrying)
                zmin = cj[2] - math.sqrt(max(d * d - (rw - rc) ** 2, 0.0))
            if zmin >= p[2] - 1e-9 * d:
                return None
            z_start = p[2]

            def wall_path(s):
                z = z_start - np.asarray(s) * (z_start - zmin)
                K = (rw * rw + rc * rc - d * d + (z - cj[2]) ** 2) / (2.0 * rw * rc)
                psi = psi_c + sigma * np.arccos(np.clip(K, -1.0, 1.0))
                return np.column_stack([rw * np.cos(psi), rw * np.sin(psi), z])
            return wall_path
        # one sphere (great circle about it) or two (the circle of their shells' intersection)
        if len(spheres) == 1:
            m, rho = self.c[spheres[0]], d
        else:
            cj, ck = self.c[spheres[0]], self.c[spheres[1]]
            m = 0.5 * (cj + ck)
            half = 0.25 * np.sum((ck - cj) ** 2)
            rho = math.sqrt(max(d * d - half, 0.0))
        e1 = (p - m) / np.linalg.norm(p - m)
        e2 = t - np.dot(t, e1) * e1
        e2 /= np.linalg.norm(e2)
        phi_low = math.atan2(-e2[2], -e1[2])  # dp_z/dphi = 0: the lowest point of the circle
        if phi_low <= 0:
            phi_low += 2 * math.pi
        return lambda s: m + rho * (np.outer(np.cos(np.asarray(s) * phi_low), e1)
                                    + np.outer(np.sin(np.asarray(s) * phi_low), e2))

    def _first_event(self, path, active, lose):
        """The first parameter in (0, 1] at which the path touches a new support (sphere, floor,
        wall) or an active support's reaction reaches zero; returns (s, kind, support)."""
        s = np.linspace(0.0, 1.0, _SAMPLES + 1)
        pts = path(s)
        lo, hi = pts.min(axis=0) - self.d, pts.max(axis=0) + self.d
        c = self.c[: self.m]
        near = np.nonzero(np.all((c >= lo) & (c <= hi), axis=1))[0]
        near = np.array([k for k in near if k not in active], dtype=np.int64)
        # (a vertical fall keeps r: the wall is no event of it)
        planes = (_FLOOR,) if not active else (_FLOOR, _WALL)
        cand = [int(k) for k in near] + [b for b in planes if b not in active]
        tiny = 1e-13

        def crossing(vals):
            """Per column, the first sample (>= 1) below zero; len(vals) where none is."""
            neg = vals[1:] < -tiny
            return np.where(neg.any(axis=0), neg.argmax(axis=0) + 1, len(vals))

        events = []  # (sample index, kind, support)
        if cand:
            vals = np.concatenate([self._sphere_values(pts, near) if len(near) else np.zeros((len(s), 0)),
                                   self._values(pts, cand[len(near):])], axis=1)
            first = crossing(vals)
            for k in np.nonzero(first < len(s))[0]:
                events.append((int(first[k]), "touch", cand[k]))
        if lose and active:
            lam = self._lambdas(pts, active)
            first = crossing(lam)
            for k in np.nonzero(first < len(s))[0]:
                events.append((int(first[k]), "lose", active[k]))
        if not events:
            return 1.0, "end", None
        i0 = min(e[0] for e in events)
        events = [(kind, sup) for i, kind, sup in events if i == i0]
        touch = [sup for kind, sup in events if kind == "touch"]

        def F(x):
            q = path(x)
            cols = [self._values(q, touch)] if touch else []
            if len(touch) < len(events):
                cols.append(self._lambdas(q, active)[:, [active.index(sup) for kind, sup in events
                                                         if kind == "lose"]])
            return np.concatenate(cols, axis=1)

        # the bracket [s_(i0-1), s_i0] refined by sampling (vectorised bisection): 4 rounds of 64
        # sub-intervals narrow it to 2e-10 of the path; the polish then makes the contact exact
        a, b = s[i0 - 1], s[i0]
        k_first = 0
        for _ in range(4):
            sub = np.linspace(a, b, 65)
            first = crossing(F(sub))
            j = int(first.min())
            if j >= len(sub):  # round-off: the crossing sits at b
                break
            k_first = int(first.argmin())
            a, b = sub[j - 1], sub[j]
            if b - a <= 4e-16:
                break
        kind, sup = events[k_first]
        # touch: the first point at contact (polished onto it next); lose: the first point past
        # the loss (a reaction ~ -1e-16), from which the remaining motion leaves the support
        return b, kind, sup

    def _polish(self, p, supports):
        """Gauss-Newton (min-norm) on the supports' contact equations: exact contacts."""
        d = self.d
        for _ in range(4):
            F, J = [], []
            for s in supports:
                if s == _FLOOR:
                    F.append(p[2] - self.z0)
                    J.append(_EZ)
                elif s == _WALL:
                    r = math.hypot(p[0], p[1])
                    F.append(r - self.rw)
                    J.append(np.array([p[0] / r, p[1] / r, 0.0]))
                else:
                    v = p - self.c[s]
                    nv = np.linalg.norm(v)
                    F.append(nv - d)
                    J.append(v / nv)
            F, J = np.array(F), np.array(J)
            if np.max(np.abs(F)) <= 1e-15 * d:
                break
            p = p - np.linalg.lstsq(J, F, rcond=None)[0]
        return p

    def drop(self, xy) -> bool:
        """Deposit one sphere dropped at ``xy``; False if it found no rest (then not added)."""
        p = self.rest(xy)
        if p is None:
            return False
        self.c[self.m] = p
        self.m += 1
        return True

    def rest(self, xy):
        """Where a sphere dropped at ``xy`` comes to rest (centre, m), or None."""
        c = self.c[: self.m]
        z_top = (c[:, 2].max() if self.m else self.z0) + 2.0 * self.d
        p = np.array([xy[0], xy[1], z_top])
        supports: list[int] = []
        lost = None
        for _ in range(_MAX_SEGMENTS):
            cand = [s for s in supports if s != lost]
            lam, t = self._balance(p, cand)
            active = [s for s, v in zip(cand, lam) if v > 1e-12]
            if not active:
                t = -_EZ
            path = None
            if np.linalg.norm(t) >= 1e-10:
                if len(active) > 2 or (len(active) == 2 and all(a < 0 for a in active)):
                    return None
                path = self._path(p, active, t)
            if path is None:  # at rest (None: at the bottom of a sphere-wall groove, where the
                # parametrisation is singular and t is ~ sqrt(round-off), or level with j on the axis)
                p = self._polish(p, [s for s in supports if self._is_contact(p, s)])
                return p if self._valid(p) else None
            s, kind, sup = self._first_event(path, active, lose=bool(active))
            p = path(np.array([s]))[0]
            keep = active + ([sup] if kind == "touch" else [])
            if keep:
                p = self._polish(p, keep)
            if kind == "touch":
                supports = active + [sup]
                lost = None
            elif kind == "lose":
                supports = list(active)
                lost = sup
            else:  # the end of the path: the lowest point of a groove, or the floor reached falling
                supports = list(active)
                lost = None
                if not active:
                    supports = [_FLOOR]
        return None

    def _is_contact(self, p, s):
        return abs(self._values(p[None, :], [s])[0, 0]) < 1e-9

    def _valid(self, p):
        c = self.c[: self.m]
        if self.m and np.min(np.linalg.norm(c - p, axis=1)) < self.d * (1 - 1e-11):
            return False
        return p[2] >= self.z0 * (1 - 1e-12) and math.hypot(p[0], p[1]) <= self.rw * (1 + 1e-12)


def packing_contacts(centres: npt.NDArray, R: float, gap: float, cylinder_radius: float, height: float,
                     rel_tol: float = 1e-9) -> dict:
    """Contacts of a packing of spheres in a cylinder: pairs whose centres are ``2 R + gap``
    apart, spheres on the wall (``r = r_c - R - gap``), the floor (``z = R + gap``) and the top
    platen (``z = h - R - gap``), each within ``rel_tol`` relative; with the coordination numbers.

    Returns
    -------
    dict
        ``pairs`` (body ids, 1-based), ``wall``, ``floor``, ``top`` (body ids), ``max_contact_error``
        (largest relative error of a pair's distance), ``mean_coordination`` (grain-grain contacts
        per grain, 2 N_c / N), ``mean_coordination_walls`` (with the wall and platen contacts),
        ``rattlers`` (spheres with no contact at all), ``under_3_contacts`` (fewer than 3, walls
        counted), ``min_distance`` (smallest centre distance / (2 R + gap)).
    """
    from scipy.spatial import cKDTree

    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    n = len(c)
    d = 2.0 * R + gap
    pr = cKDTree(c).query_pairs(d * (1 + rel_tol), output_type="ndarray")
    dist = np.linalg.norm(c[pr[:, 0]] - c[pr[:, 1]], axis=1) if len(pr) else np.zeros(0)
    touching = np.abs(dist - d) <= rel_tol * d
    pairs = np.sort(pr[touching], axis=1).astype(np.int64) + 1 if len(pr) else np.zeros((0, 2), np.int64)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs.reshape(0, 2)
    rw = cylinder_radius - R - gap
    r = np.hypot(c[:, 0], c[:, 1])
    wall = np.nonzero(np.abs(r - rw) <= rel_tol * d)[0] + 1
    floor = np.nonzero(np.abs(c[:, 2] - (R + gap)) <= rel_tol * d)[0] + 1
    top = np.nonzero(np.abs(c[:, 2] - (height - R - gap)) <= rel_tol * d)[0] + 1
    z = np.bincount(pairs.ravel() - 1, minlength=n) if len(pairs) else np.zeros(n, int)
    zw = z + np.isin(np.arange(1, n + 1), wall) + np.isin(np.arange(1, n + 1), floor) + np.isin(np.arange(1, n + 1), top)
    all_d = cKDTree(c).query(c, k=2)[0][:, 1] if n > 1 else np.array([np.inf])
    return {"pairs": pairs, "wall": wall, "floor": floor, "top": top,
            "max_contact_error": float(np.max(np.abs(dist[touching] - d)) / d) if touching.any() else 0.0,
            "contacts": int(len(pairs)), "wall_contacts": int(len(wall)), "floor_contacts": int(len(floor)),
            "top_contacts": int(len(top)),
            "mean_coordination": float(2.0 * len(pairs) / n),
            "mean_coordination_walls": float(zw.sum() / n),
            "rattlers": int(np.count_nonzero(zw == 0)), "under_3_contacts": int(np.count_nonzero(zw < 3)),
            "min_distance": float(all_d.min() / d)}


def _deposit(n, R, gap, rc, seed, top_trials=1):
    d = 2.0 * R + gap
    rw = rc - R - gap
    dep = _Depositor(d, rw, R + gap, n)
    rng = np.random.default_rng(seed)
    redraws = 0
    # the last layer's worth of spheres (a random close layer: 0.8 of the hexagonal layer's
    # pi r_c^2 / (2 sqrt 3 R^2)) each goes to the lowest rest of top_trials drops
    n_top = min(n, int(0.8 * math.pi * rc ** 2 / (2.0 * math.sqrt(3.0) * R ** 2))) if top_trials > 1 else 0
    while dep.m < n:
        best = None
        for _ in range(top_trials if dep.m >= n - n_top else 1):
            r = rw * math.sqrt(rng.uniform())
            th = rng.uniform(0.0, 2.0 * math.pi)
            p = dep.rest((r * math.cos(th), r * math.sin(th)))
            if p is None:
                redraws += 1
                if redraws > 10 * n * top_trials + 100:
                    raise InputError(f"deposition: {redraws} spheres found no rest in a cylinder of radius {rc:.3g} m")
            elif best is None or p[2] < best[2]:
                best = p
        if best is not None:
            dep.c[dep.m] = best
            dep.m += 1
    return dep.c, redraws


def cylinder_deposited_sites(n_spheres: int, R: float, aspect: float = 2.0, gap: float = 0.0, seed: int = 0,
                             passes: int = 3, solid_fraction_guess: float = 0.48, top_trials: int = 8
                             ) -> DepositedPacking:
    """A random dense packing of ``n_spheres`` uniform spheres deposited in a cylinder (axis z).

    Sequential "drop and roll" deposition (Visscher & Bolsterli 1972; module docstring): every
    sphere rests on supports (spheres, the floor, the wall) it touches exactly, centres
    ``2 R + gap`` apart, ``gap`` from the wall and floor.

    Parameters
    ----------
    n_spheres
        Number of spheres (>= 2).
    R, gap
        Sphere radius (> 0) and the gap at every contact (>= 0), m.
    aspect
        Height / diameter of the column (> 0); reached within the rough top's variation by
        rescaling the radius between ``passes`` depositions.
    seed
        Seed of the drop positions: the packing is a deterministic function of the arguments.
    passes
        Depositions at most (>= 1) to reach ``aspect`` (stops once within 5 %).
    top_trials
        Drops tried for each sphere of the last layer (about ``0.8 pi r_c^2 / (2 sqrt(3) R^2)``
        spheres), the lowest rest kept (>= 1; 1: plain deposition): fills the top's holes, so that
        more spheres lie near the top platen (measured, 200 grains, aspect 2, seeds 1-5, means:
        within 0.2 R / 0.5 R of it 1.4 / 2.0 spheres with 1 trial, 1.8 / 4.6 with 8; the solid
        fraction 0.444 -> 0.475).
    solid_fraction_guess
        Solid fraction assumed for the first radius (0, 0.74); the default is near the one
        measured with the wall and the levelled top at 200-400 grains, aspect 2 (0.47-0.49).

    Returns
    -------
    DepositedPacking
        Centres, cylinder, contacts and report (``solid_fraction``, ``aspect``, coordination
        numbers, ``rattlers``, ``under_3_contacts``, ``max_contact_error``, ``redraws``, ``passes``).
    """
    if int(n_spheres) != n_spheres or n_spheres < 2:
        raise InputError(f"need at least 2 spheres, got {n_spheres}")
    if not (math.isfinite(R) and R > 0):
        raise InputError(f"sphere radius R must be > 0, got {R}")
    if not (math.isfinite(gap) and gap >= 0):
        raise InputError(f"gap must be >= 0, got {gap}")
    if not (math.isfinite(aspect) and aspect > 0):
        raise InputError(f"aspect (height / diameter) must be > 0, got {aspect}")
    if int(passes) != passes or passes < 1:
        raise InputError(f"passes must be an integer >= 1, got {passes}")
    if int(top_trials) != top_trials or top_trials < 1:
        raise InputError(f"top_trials must be an integer >= 1, got {top_trials}")
    if not (0 < solid_fraction_guess < 0.74):
        raise InputError(f"solid_fraction_guess must be in (0, 0.74), got {solid_fraction_guess}")
    n = int(n_spheres)
    vs = 4.0 / 3.0 * math.pi * R ** 3
    rc = max((n * vs / (solid_fraction_guess * 2.0 * math.pi * aspect)) ** (1.0 / 3.0), 1.01 * (R + gap))
    for k in range(int(passes)):
        c, redraws = _deposit(n, R, gap, rc, seed, int(top_trials))
        hc = float(c[:, 2].max()) + R + gap
        ratio = hc / (2.0 * aspect * rc)
        if abs(ratio - 1.0) <= 0.05 or k == passes - 1:
            break
        rc = max(rc * ratio ** (1.0 / 3.0), 1.01 * (R + gap))
    con = packing_contacts(c, R, gap, rc, hc)
    report = {"n_grains": n, "cylinder_radius": rc, "height": hc, "aspect": hc / (2.0 * rc),
              "solid_fraction": n * vs / (math.pi * rc ** 2 * hc), "redraws": redraws, "passes": k + 1,
              "near_top_0.2R": int(np.count_nonzero(c[:, 2] >= hc - R - gap - 0.2 * R))}
    report.update({k2: v for k2, v in con.items() if k2 not in ("pairs", "wall", "floor", "top")})
    return DepositedPacking(c, R, gap, rc, hc, con["pairs"], con["wall"], con["floor"], con["top"], report)
