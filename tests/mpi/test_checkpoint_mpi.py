"""Checkpoint and restart on 2 ranks: bitwise the uninterrupted 2-rank run; refused on 1 rank.

The scene of tests/solver/io/test_checkpoint.py (soft J2 cube between frictional platens, servo top
platen) split over two ranks: each rank's per-rank state (ghosted u, v, f, mass, plastic
state, platen contact history) is gathered to rank 0, written, and scattered back on load, so
the resumed run repeats the same operations on the same bits and must be equal to the
uninterrupted one, array for array.
"""

import os
import signal
from pathlib import Path

import fem_grains  # noqa: F401
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError, RunInterrupted
from tests.solver.io.test_checkpoint import K_STOP, N_REC, assert_identical, make_solver, make_stacked


def _shared_dir(tmp_path) -> Path:
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


def test_two_rank_resume_is_bitwise_identical(tmp_path):
    world = MPI.COMM_WORLD
    assert world.size == 2, "run under mpirun -n 2"
    path = _shared_dir(tmp_path) / "two.h5"
    ref, t_end = make_solver(world, top="servo", plastic=True)
    ref.run(t_end, n_records=N_REC, progress=False)
    assert world.allreduce(len(ref.model.cells), op=MPI.MIN) > 0  # both ranks hold cells
    assert ref.energies.plastic > 0 and ref.energies.friction > 0
    first, _ = make_solver(world, top="servo", plastic=True)
    first.run(t_end, n_records=N_REC, progress=False, checkpoint=path, max_steps=K_STOP)
    assert first.stopped_early
    resumed, _ = make_solver(world, top="servo", plastic=True)
    resumed.load_checkpoint(path)
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(ref, resumed)
    # the same file on one rank: a clear refusal (each rank tries it on its own)
    with pytest.raises(InputError, match="checkpoint was written on 2 ranks, this run has 1") as err:
        make_solver(MPI.COMM_SELF, top="servo", plastic=True)[0].load_checkpoint(path)
    assert "different mesh" not in str(err.value)  # the mesh is recognised whatever the rank count


def test_two_rank_resume_with_body_contact(tmp_path):
    """Deformable contact across the ranks: its per-rank history and halo state resume bitwise."""
    world = MPI.COMM_WORLD
    path = _shared_dir(tmp_path) / "contact.h5"
    ref, t_end = make_stacked(world)
    ref.run(t_end, n_records=N_REC, progress=False)
    assert world.allreduce(ref.interactions[0].dissipated) > 0
    first, _ = make_stacked(world)
    first.run(t_end, n_records=N_REC, progress=False, checkpoint=path, max_steps=K_STOP)
    resumed, _ = make_stacked(world)
    resumed.load_checkpoint(path)
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(ref, resumed)


def test_signal_on_one_rank_stops_both(tmp_path):
    """SIGTERM delivered to rank 1 only: the flag travels with the check's reduction, both ranks
    write the checkpoint at the same step and raise RunInterrupted; resuming is bitwise."""
    world = MPI.COMM_WORLD
    path = _shared_dir(tmp_path) / "term.h5"
    s, t_end = make_solver(world)

    def on_record(solver, rec):
        if world.rank == 1 and len(solver.history.array("t")) == 2:
            os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(RunInterrupted) as err:
        s.run(t_end, n_records=N_REC, progress=False, on_record=on_record, checkpoint=path)
    assert world.allgather(s.step_count) == [s.step_count] * 2
    assert ("SIGTERM" if world.rank == 1 else "another rank") in str(err.value)
    ref, _ = make_solver(world)
    ref.run(t_end, n_records=N_REC, progress=False)
    resumed, _ = make_solver(world)
    resumed.load_checkpoint(path)
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(ref, resumed)
