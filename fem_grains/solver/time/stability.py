"""Stable time step of the explicit scheme (Eq. 3-5) and selective mass scaling.

Eq. 3-5 gives dt = 2 / omega_max. Element-by-element bounds (the largest eigenfrequency of each
element with its lumped mass) are safe but 3-5x too small on gmsh meshes, so the global
omega_max of the lumped system M^-1 K is estimated by power iteration with matrix-free products
of the initial stiffness (every material's initial Lame constants ``lam``, ``mu`` of the
material protocol, :func:`~fem_grains.solver.materials.initial_stiffness_action`). The element bound (from each material's ``E``, ``nu``,
``rho``) still names the element that limits the step.

Contact mass scaling (:func:`contact_mass_scaling`): the penalty springs k_i of the candidate
contact nodes (all assumed closed, :meth:`penalty_nodes` of the interactions) raise omega_max to at
most sqrt(omega^2 + max_i k_i / m_i) (Weyl's bound on M^-1/2 (K + K_c) M^-1/2); a node whose
k_i / m_i exceeds beta omega^2 gets the mass k_i / (beta omega^2), so that the penalty lowers the
step by at most 1 / sqrt(1 + beta). The ratio k_i / K_ii of a node's penalty to its own stiffness
does not depend on its mass (k = E A^2 / V and K_ii ~ E V / h^2 both scale with E and the
geometry only), so on meshes whose limiting nodes are contact nodes (surface slivers of small
grains) the mass that tames the penalty also lifts the mesh's own step, and no finite added mass
brings the penalty's factor against that lifted step near 1 (measured: docs/time_step.md). ``added_mass_limit`` keeps the added mass below a fraction of the total: beta is
raised (bisection on the closed form of the added mass) until it holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import dolfinx.la
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from fem_grains.errors import InputError
from fem_grains.meshing.quality import element_max_frequency
from fem_grains.solver.materials import initial_stiffness_action
from fem_grains.solver.model import DiscreteModel


@dataclass(frozen=True)
class StableStep:
    """Result of the stable-step estimate.

    Attributes
    ----------
    dt_mesh
        2 / omega_max of the lumped system without contact (s).
    dt_contact
        The same with the contact penalty springs added (s): the critical step of the run.
    omega_max
        Estimated largest eigenfrequency of M^-1 K (rad/s).
    dt_element_min
        Smallest element-by-element bound 2/omega_e (s) (conservative).
    limiting_cell, limiting_body
        Global index (in this rank's numbering on rank ``limiting_rank``) and body of the cell with
        the smallest element bound.
    iterations, residual
        Power iterations used and the relative residual |A x - theta x| / theta at the end.
    """

    dt_mesh: float
    dt_contact: float
    omega_max: float
    dt_element_min: float
    limiting_cell: int
    limiting_body: int
    limiting_rank: int
    iterations: int
    residual: float
    dt_interactions: float = float("inf")
    limiting_interaction: str = ""
    dt_mesh_unscaled: float = float("nan")

    def describe(self) -> str:
        own = (f", {self.limiting_interaction} {self.dt_interactions:.4g} s"
               if math.isfinite(self.dt_interactions) else "")
        return (
            f"critical dt {self.dt_contact:.4g} s (mesh alone {self.dt_mesh:.4g} s, element bound "
            f"{self.dt_element_min:.4g} s at cell {self.limiting_cell} of body {self.limiting_body}{own})"
        )

    @property
    def dt_mesh_physical(self) -> float:
        """2 / omega_max of the mesh with its own (unscaled) lumped mass and no springs (s): the
        step the mesh allows before any mass scaling."""
        return self.dt_mesh if math.isnan(self.dt_mesh_unscaled) else self.dt_mesh_unscaled

    @property
    def dt_critical(self) -> float:
        """The critical step of the run: the mesh with its contact springs, and the dofs that
        interactions own (:func:`interaction_time_step`), s."""
        return min(self.dt_contact, self.dt_interactions)


def element_frequencies(model: DiscreteModel, mass_factor: npt.NDArray | None = None) -> npt.NDArray:
    """omega_max of every owned element with its lumped mass (rad/s), optionally mass-scaled."""
    x = model.x0.reshape(-1, 3)
    omega = np.empty(len(model.cells))
    for k, m in enumerate(model.materials):
        sel = model.mat == k
        if np.any(sel):
            omega[sel] = element_max_frequency(x, model.cells[sel], m.E, m.nu, m.rho)
    if mass_factor is not None:
        omega /= np.sqrt(mass_factor)
    return omega


def critical_time_step(
    model: DiscreteModel,
    free: npt.NDArray[np.uint8],
    mass: npt.NDArray[np.float64] | None = None,
    cell_mass_factor: npt.NDArray[np.float64] | None = None,
    contact_stiffness: Callable[[npt.NDArray, npt.NDArray], None] | None = None,
    iterations: int = 300,
    tol: float = 1e-4,
    seed: int = 1,
) -> StableStep:
    """Estimate the critical step 2 / omega_max of the lumped system (Eq. 3-5).

    Parameters
    ----------
    model
        The discrete model.
    free
        (n_local * 3,) 1 on unconstrained dofs.
    mass
        Lumped mass (default ``model.mass``; pass the scaled mass after mass scaling).
    cell_mass_factor
        Density factor of each owned cell after mass scaling (for the element bound).
    contact_stiffness
        ``contact_stiffness(x, y)`` subtracts K_c x from ``y`` for the penalty springs of every
        candidate contact node (all assumed closed); then omega_contact is estimated by a second
        power iteration on M^-1 (K + K_c).
    iterations
        Maximum number of matrix-free products.
    tol
        Stop when the Rayleigh quotient changes by less than ``tol`` (relative) over 10 iterations.
    """
    comm = model.comm
    mass = model.mass if mass is None else mass
    lam_max, it, res = _power_iteration(model, free, mass, None, iterations, tol, seed)
    omega = float(np.sqrt(lam_max))
    omega_c = omega
    if contact_stiffness is not None:
        lam_c, _, _ = _power_iteration(model, free, mass, contact_stiffness, iterations, tol, seed)
        omega_c = float(np.sqrt(max(lam_c, lam_max)))

    om_e = element_frequencies(model, cell_mass_factor)
    local_min = (float(2.0 / om_e.max()), int(np.argmax(om_e)), comm.rank) if len(om_e) else (np.inf, -1, comm.rank)
    dt_e, cell, rank = min(comm.allgather(local_min))
    body = int(model.cell_body[cell]) if rank == comm.rank and cell >= 0 else -1
    body = comm.allreduce(body, op=MPI.MAX)
    return StableStep(
        dt_mesh=2.0 / omega, dt_contact=2.0 / omega_c, omega_max=omega, dt_element_min=dt_e,
        limiting_cell=cell, limiting_body=body, limiting_rank=rank, iterations=it, residual=float(res),
    )


def interaction_time_step(interactions: Sequence, comm: MPI.Comm) -> tuple[float, str]:
    """The smallest critical step (Eq. 3-5) of the dofs that interactions own and advance
    themselves (hook ``"time_step"``, e.g. the membrane's nodes), and the name of the one that
    sets it; ``(inf, "")`` without any. The minimum over the ranks (collective)."""
    best = (math.inf, "")
    for p in interactions:
        if "time_step" in p.hooks:
            dt = float(p.stable_time_step())
            if dt < best[0]:
                best = (dt, p.name)
    return min(comm.allgather(best))


@dataclass(frozen=True)
class MassScaling:
    """What selective mass scaling did (always reported).

    Attributes
    ----------
    dt_target
        Requested step (s).
    n_scaled_cells
        Number of cells whose density was raised (global).
    added_mass_fraction
        Added mass over the original total mass.
    mass
        The scaled lumped mass (local dofs, ghosts updated).
    cell_factor
        Density factor of each owned cell.
    """

    dt_target: float
    n_scaled_cells: int
    added_mass_fraction: float
    mass: npt.NDArray[np.float64]
    cell_factor: npt.NDArray[np.float64]


def selective_mass_scaling(model: DiscreteModel, dt_target: float, conservativeness: float) -> MassScaling:
    """Raise the density of the few cells that limit the step (Eq. 3-5) so that dt_target holds.

    Uniform scaling does not shorten a quasi-static run (the loading time must grow with it);
    scaling only the smallest elements does. A cell whose element bound 2/omega_e is below
    ``dt_target * conservativeness`` gets its density multiplied by
    (dt_target * conservativeness * omega_e / 2)^2; ``conservativeness`` is the measured ratio
    (element bound) / (global critical step) of the unscaled mesh, so that the element bounds are
    compared with the global step on the same footing.

    Parameters
    ----------
    model
        The model (its ``mass`` is left unchanged).
    dt_target
        Step wanted (s).
    conservativeness
        dt_element_min / dt_global of the unscaled model (<= 1).
    """
    comm = model.comm
    om_e = element_frequencies(model)
    dt_e = 2.0 / om_e
    goal = dt_target * conservativeness
    factor = np.where(dt_e < goal, (goal / dt_e) ** 2, 1.0)
    added = (factor - 1.0) * model.vol * np.array([m.rho for m in model.materials])[model.mat]
    # the added mass of each cell is lumped equally to its 4 nodes
    vec = model.new_vector()
    np.add.at(vec.array, (3 * model.cells[:, :, None] + np.arange(3)).reshape(len(model.cells), -1), (added / 4.0)[:, None])
    vec.scatter_reverse(dolfinx.la.InsertMode.add)
    vec.scatter_forward()
    mass = model.mass + vec.array
    total = comm.allreduce(float(model.mass[: 3 * model.n_owned : 3].sum()))
    extra = comm.allreduce(float(vec.array[: 3 * model.n_owned : 3].sum()))
    n_scaled = comm.allreduce(int(np.count_nonzero(factor > 1.0)))
    return MassScaling(dt_target=dt_target, n_scaled_cells=n_scaled, added_mass_fraction=extra / total, mass=mass,
                       cell_factor=factor)


@dataclass(frozen=True)
class ContactMassScaling:
    """What contact mass scaling did (reported in the run's summary).

    Attributes
    ----------
    beta
        The ratio used: max k_i / m_i = beta omega^2 after scaling (raised above the requested
        one when ``added_mass_limit`` bound; ``inf``: no node scaled because the limit was used
        up by the selective mass scaling).
    beta_requested
        The ratio asked for.
    omega
        The omega_max (rad/s) the ratio refers to.
    n_scaled_nodes
        Nodes whose mass was raised (global).
    added_mass_fraction
        Added mass over the original total mass.
    extra
        Added mass of each local node (kg; owned and ghost entries).
    """

    beta: float
    beta_requested: float
    omega: float
    n_scaled_nodes: int
    added_mass_fraction: float
    extra: npt.NDArray[np.float64]


def contact_mass_scaling(
    node_mass: npt.NDArray[np.float64],
    penalties: Sequence[tuple[npt.NDArray, npt.NDArray]],
    omega: float,
    beta: float,
    n_owned: int,
    comm: MPI.Comm,
    total_mass: float | None = None,
    added_mass_limit: float | None = None,
) -> ContactMassScaling:
    """Masses of the candidate contact nodes so that k_i / m_i <= beta omega^2 (module docstring).

    Parameters
    ----------
    node_mass
        (n_local,) lumped mass of each node (kg), possibly already scaled.
    penalties
        ``(nodes, k)`` of every interaction with penalty springs (local node indices, N/m).
    omega
        omega_max of the mesh (rad/s) the ratio refers to.
    beta
        Requested ratio (> 0).
    n_owned
        Owned nodes (the first ``n_owned`` entries).
    comm
        Communicator (collective).
    total_mass
        The original total mass the fraction refers to (kg; default the sum of ``node_mass``).
    added_mass_limit
        If set, the largest mass this scaling may add, as a fraction of ``total_mass``: beta is
        raised to the smallest ratio (3 significant digits, rounded up) that keeps it.
    """
    if not (beta > 0 and math.isfinite(beta)):
        raise InputError(f"contact mass ratio beta must be > 0, got {beta}")
    if added_mass_limit is not None and not (added_mass_limit >= 0 and math.isfinite(added_mass_limit)):
        raise InputError(f"added mass limit must be >= 0, got {added_mass_limit}")
    # the mass node i needs: k_max,i / (beta omega^2), k_max the largest penalty over the interactions
    k_max = np.zeros(len(node_mass))
    for nodes, k in penalties:
        if len(nodes):
            np.maximum.at(k_max, np.asarray(nodes), np.asarray(k, dtype=np.float64))
    own = slice(0, n_owned)
    total = comm.allreduce(float(node_mass[own].sum())) if total_mass is None else float(total_mass)

    def extra_of(b: float, sel=slice(None)) -> npt.NDArray:
        return np.maximum(k_max[sel] / (b * omega**2) - node_mass[sel], 0.0)

    def added(b: float) -> float:
        return comm.allreduce(float(extra_of(b, own).sum())) / total

    used = beta
    if added_mass_limit is not None and added(beta) > added_mass_limit:
        # added(b) falls monotonically with b; b_hi: no node scaled at all
        hi_local = float((k_max[own] / omega**2 / np.maximum(node_mass[own], 1e-300)).max(initial=0.0))
        hi = comm.allreduce(hi_local, op=MPI.MAX)
        if added_mass_limit <= 0.0 or hi <= beta:
            used = math.inf
        else:
            lo = beta
            for _ in range(60):  # log-bisection to ~1e-9 relative
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if added(mid) > added_mass_limit else (lo, mid)
            e = math.floor(math.log10(hi)) - 2
            used = float(f"{math.ceil(hi / 10.0**e) * 10.0**e:.3g}")  # 3 digits, rounded up: within the limit
    extra = np.zeros(len(node_mass)) if math.isinf(used) else extra_of(used)
    n_scaled = comm.allreduce(int(np.count_nonzero(extra[own] > 0)))
    fraction = comm.allreduce(float(extra[own].sum())) / total
    return ContactMassScaling(beta=used, beta_requested=beta, omega=omega, n_scaled_nodes=n_scaled,
                              added_mass_fraction=fraction, extra=extra)


def _power_iteration(model, free, mass, contact_stiffness, iterations, tol, seed):
    """lambda_max of M^-1 (K [+ K_c]) on the free dofs by power iteration (matrix-free)."""
    comm = model.comm
    stiffness = initial_stiffness_action(model.materials, model.mat, model.cells, model.gv, 1.0 / model.vol)
    n_owned3 = 3 * model.n_owned
    vec = model.new_vector()
    y = model.new_vector()
    inv_m = np.where(mass > 0, 1.0 / mass, 0.0)
    free_f = free.astype(np.float64)
    x = vec.array
    # A start vector that depends on the node positions only, so the estimate (and the time
    # step) is the same on any number of ranks.
    # (its scale the largest coordinate over all ranks: a rank's own largest made the start, and
    # so the 40-iteration estimate and dt, depend on the partition: 9.41e-8 s on 1 rank against
    # 9.40e-8 s on 2 for the 200-grain triaxial default, and its records 1 % apart at step 33)
    scale = comm.allreduce(float(np.abs(model.x0).max(initial=1e-30)), op=MPI.MAX)
    xyz = model.x0.reshape(-1, 3) / max(scale, 1e-30)
    start = np.sin(seed * 12.9898 * xyz + 78.233 * xyz[:, [1, 2, 0]] + np.array([0.0, 1.0, 2.0]))
    x[:] = np.sin(43758.5453 * start).ravel() * free_f
    vec.scatter_forward()
    theta, theta_old, res = 0.0, 0.0, np.inf
    it = 0
    for it in range(1, iterations + 1):
        # normalise in the M-norm: x^T M x = 1
        nrm = np.sqrt(comm.allreduce(float(np.dot(x[:n_owned3] ** 2, mass[:n_owned3]))))
        x /= nrm
        y.array[:] = 0.0
        stiffness(x, y.array)
        if contact_stiffness is not None:
            contact_stiffness(x, y.array)
        y.scatter_reverse(dolfinx.la.InsertMode.add)
        kx = -y.array  # K x
        ax = kx * inv_m * free_f  # M^-1 K x on free dofs
        # Rayleigh quotient in the M inner product: theta = x^T K x / x^T M x
        theta = comm.allreduce(float(np.dot(x[:n_owned3], kx[:n_owned3] * free_f[:n_owned3])))
        r = ax - theta * x
        res = np.sqrt(comm.allreduce(float(np.dot(r[:n_owned3] ** 2, mass[:n_owned3])))) / max(theta, 1e-300)
        x[:] = ax
        vec.scatter_forward()
        if it % 10 == 0:
            if abs(theta - theta_old) <= tol * theta:
                break
            theta_old = theta
    # Guard the Rayleigh quotient (a lower bound of lambda_max) by the residual.
    return theta * (1.0 + min(res, 0.05)), it, float(res)
