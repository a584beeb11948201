"""Where the time of an explicit step goes, per MPI rank: compute phases against communication.

Two measuring instruments for benchmarks and tests (the solver itself is not changed):

* :class:`CountingComm` -- a proxy of an mpi4py communicator that counts every collective and
  point-to-point call made through it (``Allreduce``, ``alltoall``, ``Alltoallv``, ``bcast``...)
  and the wall time spent inside each (transfer plus waiting for the other ranks);
  :func:`counted_model` makes a :class:`~fem_grains.solver.model.DiscreteModel` hand the proxy to
  everything built on it (the solver, the interactions, the contact halo), so the counts are
  the measured collectives of a step, beside the declared
  :meth:`~fem_grains.solver.time.explicit.ExplicitSolver.step_collectives`;
* :class:`StepProfile` -- wall-clock timers around the pieces of
  :meth:`~fem_grains.solver.time.explicit.ExplicitSolver.step` on one solver instance: the
  central-difference update (the rest of the step), the materials' internal force, every
  interaction's ``prescribe`` and ``apply``, the dolfinx ghost scatters (forward of u, reverse of
  f: neighbourhood communication, counted and timed apart); the MPI time inside each phase is
  booked to that phase too, so that ``compute = phase - comm`` is the rank's own work and
  ``comm`` the exchange and the wait for the slower rank; the checks and records, which
  :meth:`~fem_grains.solver.time.explicit.ExplicitSolver.run` does between steps, are booked
  apart (``outside_step``).

On a shared machine the waits include time the other rank spent descheduled: read the per-rank
*work* (cells, surface and candidate nodes, candidate pairs; :func:`rank_work`) and the
imbalance ratio max / mean of the compute time beside the wall times.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

__all__ = ["CountingComm", "counted_model", "StepProfile", "rank_work", "imbalance"]

#: Communicator methods counted (collectives, then point-to-point).
COUNTED = ("Allreduce", "allreduce", "Iallreduce", "Reduce", "reduce", "Allgather", "allgather", "Allgatherv",
           "Alltoall", "alltoall", "Alltoallv", "Ialltoallv", "Bcast", "bcast", "Gather", "gather", "Gatherv",
           "Scatter", "scatter", "Barrier", "barrier", "Send", "send", "Recv", "recv", "Isend", "isend", "Irecv",
           "irecv", "Sendrecv", "sendrecv")


class CountingComm:
    """An mpi4py communicator that counts and times the calls in :data:`COUNTED` (the rest is
    delegated unchanged). ``phase`` names the step phase the calls are booked to."""

    def __init__(self, comm):
        self._comm = comm
        self.phase = "outside_step"
        self.reset()

    def reset(self) -> None:
        self.counts: dict[str, int] = defaultdict(int)
        self.seconds: dict[str, float] = defaultdict(float)
        self.phase_seconds: dict[str, float] = defaultdict(float)
        self.phase_cpu: dict[str, float] = defaultdict(float)
        self.phase_counts: dict[str, int] = defaultdict(int)

    def book(self, name: str, t0: float, c0: float) -> None:
        """Count one call of ``name`` that started at wall time ``t0`` and thread CPU time ``c0``,
        booked to the current phase."""
        dt = time.perf_counter() - t0
        self.counts[name] += 1
        self.seconds[name] += dt
        self.phase_seconds[self.phase] += dt
        self.phase_cpu[self.phase] += time.thread_time() - c0
        self.phase_counts[self.phase] += 1

    def __getattr__(self, name):
        attr = getattr(self._comm, name)
        if name not in COUNTED:
            return attr

        def call(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return attr(*args, **kwargs)
            finally:
                self.book(name, t0, c0)

        return call

    @property
    def total(self) -> int:
        """Calls counted since the last :meth:`reset`."""
        return int(sum(self.counts.values()))


def counted_model(model) -> CountingComm:
    """Make ``model.comm`` (and so the solver, interactions and halo built on it afterwards) a
    :class:`CountingComm` of its communicator; returns the proxy. Call before building the
    solver."""
    proxy = CountingComm(model.comm)
    base = type(model)
    model.__class__ = type(f"Counted{base.__name__}", (base,), {"comm": property(lambda self: proxy)})
    return proxy


class StepProfile:
    """Timers around the pieces of one solver's step (module docstring); ``comm`` is the
    solver's :class:`CountingComm` (from :func:`counted_model`) or None."""

    def __init__(self, solver, comm: CountingComm | None = None):
        self.solver, self.comm = solver, comm
        self.seconds: dict[str, float] = defaultdict(float)
        self.cpu: dict[str, float] = defaultdict(float)
        self.counts: dict[str, int] = defaultdict(int)
        self.steps = 0
        self._wrap(solver, "step", "step", outer=True)
        for vec, meth, key in ((solver.u, "scatter_forward", "ghost_scatter_forward"),
                               (solver.f, "scatter_reverse", "ghost_scatter_reverse")):
            self._wrap(vec, meth, key, scatter=True)
        for g in solver._groups:
            self._wrap(g, "internal_force", "internal_force")
        for p in solver._appliers:
            self._wrap(p, "apply", f"apply:{p.name}")
        for p, _ in solver._driven:
            self._wrap(p, "prescribe", f"prescribe:{p.name}")
        if comm is not None and comm.size > 1:  # a non-blocking exchange's wait is MPI time, not work
            for p in solver.interactions:
                halo = getattr(p, "halo", None)
                if halo is not None and hasattr(halo, "finish_update"):
                    self._wrap_wait(halo, "finish_update")

    def _wrap_wait(self, obj, meth: str) -> None:
        """Book ``obj.meth`` (a request's wait and the unpacking of what it received) to the
        communicator's time of the current phase, counted as ``Wait``."""
        fn, comm = getattr(obj, meth), self.comm

        def timed(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                comm.book("Wait", t0, c0)

        setattr(obj, meth, timed)

    def _wrap(self, obj, meth: str, key: str, outer: bool = False, scatter: bool = False) -> None:
        fn = getattr(obj, meth)
        prof = self

        def timed(*args, **kwargs):
            comm = prof.comm
            prev = None
            if comm is not None:
                prev, comm.phase = comm.phase, ("update_and_rest" if outer else key)
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                prof.seconds[key] += time.perf_counter() - t0
                prof.cpu[key] += time.thread_time() - c0
                if scatter:
                    prof.counts[key] += 1
                if outer:
                    prof.steps += 1
                if prev is not None:
                    comm.phase = prev

        setattr(obj, meth, timed)

    def reset(self) -> None:
        self.seconds.clear()
        self.cpu.clear()
        self.counts.clear()
        self.steps = 0
        if self.comm is not None:
            self.comm.reset()

    def breakdown(self) -> dict:
        """This rank's seconds per step: each phase's total, its MPI part and its compute part
        (wall clock), and its compute CPU time (``compute_cpu_s_per_step``: the thread's CPU time
        outside MPI calls, which a descheduled rank does not accrue: the work measure that holds
        on a loaded machine); ``update_and_rest`` is the step minus the timed phases;
        ``mpi_calls_per_step``."""
        n = max(self.steps, 1)
        step = self.seconds.get("step", 0.0)
        phases = {k: v for k, v in self.seconds.items() if k != "step"}
        comm_in = dict(self.comm.phase_seconds) if self.comm is not None else {}
        cpu_in = dict(self.comm.phase_cpu) if self.comm is not None else {}
        out = {}
        for k, v in phases.items():
            scatter = k.startswith("ghost_scatter")
            c = v if scatter else comm_in.get(k, 0.0)
            cc = 0.0 if scatter else self.cpu.get(k, 0.0) - cpu_in.get(k, 0.0)
            out[k] = {"s_per_step": v / n, "comm_s_per_step": c / n, "compute_s_per_step": (v - c) / n,
                      "compute_cpu_s_per_step": cc / n}
        rest = step - sum(phases.values())
        own = "update_and_rest"
        rest_cpu = self.cpu.get("step", 0.0) - sum(self.cpu.get(k, 0.0) for k in phases) - cpu_in.get(own, 0.0)
        out[own] = {"s_per_step": rest / n, "comm_s_per_step": comm_in.get(own, 0.0) / n,
                    "compute_s_per_step": (rest - comm_in.get(own, 0.0)) / n, "compute_cpu_s_per_step": rest_cpu / n}
        comm_total = sum(d["comm_s_per_step"] for d in out.values())
        calls = dict(self.comm.counts) if self.comm is not None else {}
        return {"steps": self.steps, "step_s": step / n, "comm_s_per_step": comm_total,
                "compute_s_per_step": step / n - comm_total,
                "compute_cpu_s_per_step": sum(d["compute_cpu_s_per_step"] for d in out.values()), "phases": out,
                "mpi_calls_per_step": {k: v / n for k, v in calls.items()},
                "mpi_calls_outside_step_per_step": (self.comm.phase_counts.get("outside_step", 0) / n
                                                    if self.comm is not None else 0.0),
                "mpi_s_outside_step_per_step": (self.comm.phase_seconds.get("outside_step", 0.0) / n
                                                if self.comm is not None else 0.0),
                "ghost_scatters_per_step": {k: v / n for k, v in self.counts.items()}}


def rank_work(solver) -> dict:
    """This rank's work in a step: owned cells, ghost nodes, contact surface, slave and halo
    nodes, candidate pairs and active contacts at the last step (BodyContact interactions), and
    the halo's rebuilds so far."""
    m = solver.model
    out = {"cells": int(len(m.cells)), "owned_nodes": int(m.n_owned),
           "ghost_nodes": int(len(m.x0) // 3 - m.n_owned),
           "surface_nodes": 0, "slave_nodes": 0, "halo_nodes": 0, "candidate_pairs": 0, "active_contacts": 0,
           "wall_candidate_nodes": 0, "halo_rebuilds": 0}
    from fem_grains.solver.boundaries import RigidPlane
    from fem_grains.solver.contact import BodyContact

    for p in solver.interactions:
        if isinstance(p, BodyContact):
            out["surface_nodes"] += int(len(p._surf))
            out["slave_nodes"] += int(len(p.nodes))
            out["halo_nodes"] += int(p.halo.n_ext - len(p._surf))
            out["halo_rebuilds"] += int(p.halo.n_rebuilds)
            if p.last is not None:
                out["candidate_pairs"] += int(p.last.n_candidates)
                out["active_contacts"] += int(p.last.n_active)
        elif isinstance(p, RigidPlane):
            out["wall_candidate_nodes"] += int(len(p.nodes))
    return out


def imbalance(values) -> float:
    """max / mean of per-rank values (1 = balanced)."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.max() / v.mean()) if len(v) and v.mean() > 0 else float("nan")
