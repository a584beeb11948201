"""Checkpoint and restart of the explicit solver: a resumed run is bitwise the uninterrupted one.

The scene: a soft elastic (or J2-plastic) cube between two frictional rigid platens; the top one
(a moving RigidPlane, or a ServoPlane holding a normal force) presses and drags it, so that the
state carried across a restart includes friction history, the platens' last positions and
reactions, the servo integrator, the damping accumulator and (J2) plastic strains. Restarting
repeats the same floating-point operations on the same bits, so every array and every history
column must be *equal* (np.array_equal), not merely close.
"""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import fem_grains  # noqa: F401
import h5py
import numpy as np
import pytest
from mpi4py import MPI

from fem_grains.errors import InputError, RunInterrupted
from fem_grains.meshing import assembly
from fem_grains.solver.contact import BodyContact
from fem_grains.solver.boundaries import BodyForce, RigidCore, RollingPlane, ServoPlane
from fem_grains.solver.time import ExplicitSolver, Settings
from fem_grains.solver.boundaries import PrescribedMotion
from fem_grains.solver.materials import J2Plastic, LinearElastic
from fem_grains.solver import build_model
from fem_grains.solver.boundaries import RigidPlane
from tests.conftest import box_arrays

L, E, NU, RHO, MU = 1e-3, 1e8, 0.3, 2000.0, 0.3
N_REC = 17  # records at a spacing (8 steps) that is not a multiple of the check interval (10)
K_STOP = 53  # neither a check nor a record step: the resumed schedules must still line up


def make_solver(comm=MPI.COMM_SELF, top="plane", plastic=False, seed=2, n=3, mu=MU):
    """The scene above and its end time (30 wave transits of the cube, ~145 steps); ``top``:
    "plane" (RigidPlane), "servo" (ServoPlane) or "rolling" (RollingPlane)."""
    x, c = box_arrays(n, L, seed=seed)
    mbm = assembly.from_arrays(comm, x, c, np.ones(len(c), np.int32))
    mat = J2Plastic(E, NU, RHO, ([0.0, 0.05], [1e5, 2e5])) if plastic else LinearElastic(E, NU, RHO)
    model = build_model(mbm, {1: mat})
    T = L / mat.wave_speed
    bottom = RigidPlane("bottom", (0, 0, 0), (0, 0, 1), mu=mu)
    if top == "plane":
        top = RigidPlane("top", (0, 0, L), (0, 0, -1), mu=mu,
                         motion=lambda t: np.array([2e-6, 0.0, -1e-5]) * min(t / (20 * T), 1.0))
    elif top == "rolling":
        top = RollingPlane("top", (L / 2, L / 2, L), (0, 0, -1), approach=5e-6, t_approach=10 * T, normal_force=0.8,
                           k_servo=E * L, tau=5 * T, center=(L / 2, L / 2, L / 2), axis=(1, 0, 0),
                           roll=lambda t: 2e-3 * min(t / (30 * T), 1.0), mu=mu)
    else:
        top = ServoPlane("top", (0, 0, L), (0, 0, -1), approach=5e-6, t_approach=10 * T, normal_force=0.8,
                         k_servo=E * L, tau=5 * T, mu=mu,
                         tangential=lambda t: np.array([2e-6 * min(t / (30 * T), 1.0), 0.0, 0.0]))
    solver = ExplicitSolver(model, [bottom, top], [], Settings(damping=1e3), travel=2e-5)
    return solver, 30 * T


_REFERENCE = {}


def reference(top="plane", plastic=False):
    """The uninterrupted run (cached: several tests compare with it)."""
    key = (top, plastic)
    if key not in _REFERENCE:
        s, t_end = make_solver(top=top, plastic=plastic)
        s.run(t_end, n_records=N_REC, progress=False)
        _REFERENCE[key] = s
    return _REFERENCE[key]


def assert_identical(a: ExplicitSolver, b: ExplicitSolver) -> None:
    assert a.step_count == b.step_count and a.t == b.t
    for name in ("u", "v", "f"):
        assert np.array_equal(getattr(a, name).array, getattr(b, name).array), name
    assert a.energies == b.energies
    assert list(a.history.columns) == list(b.history.columns)
    for key in a.history.columns:
        assert np.array_equal(a.history.array(key), b.history.array(key)), key
    for (_, sa), (_, sb) in zip(a.material_states(), b.material_states()):
        for f in ("eps_p", "alpha", "w_plastic"):
            assert np.array_equal(getattr(sa, f), getattr(sb, f)), f
    for pa, pb in zip(a.interactions, b.interactions):
        for key, val in pa.state().items():
            assert np.array_equal(val, pb.state()[key]), (pa.name, key)
    assert a.report() == b.report()


def stop_and_resume(tmp_path, top="plane", plastic=False, **kw):
    path = tmp_path / "run.h5"
    first, t_end = make_solver(top=top, plastic=plastic)
    first.run(t_end, n_records=N_REC, progress=False, checkpoint=path, max_steps=K_STOP, **kw)
    assert first.stopped_early and first.step_count == K_STOP and path.is_file()
    assert not path.with_name(path.name + ".tmp").exists()  # written through a temp file, renamed
    resumed, _ = make_solver(top=top, plastic=plastic)
    resumed.load_checkpoint(path)
    assert resumed.step_count == K_STOP
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert not resumed.stopped_early
    return resumed


@pytest.mark.parametrize("top", ["plane", "servo", "rolling"])
def test_resume_is_bitwise_identical(tmp_path, top):
    ref = reference(top)
    # the run really exercises what a checkpoint must carry: sliding friction, damping
    assert ref.energies.friction > 0 and ref.energies.damping > 0
    assert np.max(ref.history.array("top_force")) > 0
    assert_identical(ref, stop_and_resume(tmp_path, top))


def test_resume_with_plastic_state(tmp_path):
    ref = reference(plastic=True)
    assert ref.energies.plastic > 0.1 * ref.energies.internal  # the cube yielded
    # periodic checkpoints too (the last one written is the max_steps one)
    assert_identical(ref, stop_and_resume(tmp_path, plastic=True, checkpoint_every=20))


def make_driven(plastic=False):
    """The cube driven by the other interactions with state: base face moved sideways
    (PrescribedMotion), a rigid core turning inside (RigidCore), ramped gravity (BodyForce)."""
    x, c = box_arrays(3, L, seed=2)
    mbm = assembly.from_arrays(MPI.COMM_SELF, x, c, np.ones(len(c), np.int32))
    model = build_model(mbm, {1: LinearElastic(E, NU, RHO)})
    T = L / model.materials[0].wave_speed
    ramp = lambda t: min(t / (20 * T), 1.0)  # noqa: E731
    base = PrescribedMotion("base", lambda x0: x0[:, 2] < 1e-9 * L, lambda t: np.array([1e-6 * ramp(t), 0.0, 0.0]))
    core = RigidCore("core", (L / 2, L / 2, L / 2), r_core=0.4 * L, rotation=lambda t: np.array([0, 0, 1e-3 * ramp(t)]))
    gravity = BodyForce("gravity", lambda t: np.array([0.0, 0.0, -1e5 * ramp(t)]))
    return ExplicitSolver(model, [base, core, gravity], [], Settings(damping=1e3)), 30 * T


def test_resume_with_drivers(tmp_path):
    ref, t_end = make_driven()
    ref.run(t_end, n_records=N_REC, progress=False)
    # every driver did work, so its trapezoid memory matters across the restart
    assert all(abs(p.work) > 0 for p in ref.interactions)
    first, _ = make_driven()
    first.run(t_end, n_records=N_REC, progress=False, checkpoint=tmp_path / "d.h5", max_steps=K_STOP)
    resumed, _ = make_driven()
    resumed.load_checkpoint(tmp_path / "d.h5")
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(ref, resumed)


def make_stacked(comm=MPI.COMM_SELF):
    """Two cubes stacked between the platens, in frictional deformable contact (BodyContact);
    the top platen presses and drags the upper cube over the lower one."""
    x1, c1 = box_arrays(2, L)
    x = np.concatenate([x1, x1 + np.array([0.0, 0.0, L])])
    cells = np.concatenate([c1, c1 + len(x1)])
    bodies = np.repeat(np.array([1, 2], np.int32), len(c1))
    mbm = assembly.from_arrays(comm, x if comm.rank == 0 else None, cells if comm.rank == 0 else None,
                               bodies if comm.rank == 0 else None)
    mat = LinearElastic(E, NU, RHO)
    model = build_model(mbm, {1: mat, 2: mat})
    T = L / mat.wave_speed
    acts = [BodyContact("contact", mu=MU), RigidPlane("bottom", (0, 0, 0), (0, 0, 1), mu=1.0),
            RigidPlane("top", (0, 0, 2 * L), (0, 0, -1), mu=1.0,
                       motion=lambda t: np.array([4e-6, 0.0, -1e-5]) * min(t / (20 * T), 1.0))]
    return ExplicitSolver(model, acts, [], Settings(damping=1e3), travel=2e-5), 30 * T


def test_resume_with_body_contact(tmp_path):
    ref, t_end = make_stacked()
    ref.run(t_end, n_records=N_REC, progress=False)
    assert np.max(ref.history.array("contact_n_active")) > 0 and ref.interactions[0].dissipated > 0
    first, _ = make_stacked()
    first.run(t_end, n_records=N_REC, progress=False, checkpoint=tmp_path / "c.h5", max_steps=K_STOP)
    resumed, _ = make_stacked()
    resumed.load_checkpoint(tmp_path / "c.h5")
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(ref, resumed)


def test_same_solver_continues_after_max_steps():
    """Without a file: the solver keeps the interrupted call and a second run() continues it."""
    s, t_end = make_solver()
    s.run(t_end, n_records=N_REC, progress=False, max_steps=K_STOP)
    assert s.stopped_early
    s.run(t_end, n_records=N_REC, progress=False)
    assert_identical(reference(), s)


def test_sigterm_writes_checkpoint_and_resumes(tmp_path):
    path = tmp_path / "term.h5"
    s, t_end = make_solver()
    before = signal.getsignal(signal.SIGTERM)

    def on_record(solver, rec):
        if len(solver.history.array("t")) == 3:
            os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(RunInterrupted, match="SIGTERM") as err:
        s.run(t_end, n_records=N_REC, progress=False, on_record=on_record, checkpoint=path)
    assert err.value.path == str(path) and path.is_file()
    assert signal.getsignal(signal.SIGTERM) is before  # handler restored
    # stopped at the first check after the signal (at most check_every steps later)
    assert 24 < s.step_count <= 24 + s.settings.check_every
    resumed, _ = make_solver()
    resumed.load_checkpoint(path)
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(reference(), resumed)


CHILD = textwrap.dedent("""
    import sys, time
    from fem_grains.errors import RunInterrupted
    from tests.solver.io.test_checkpoint import N_REC, make_solver

    def on_record(solver, rec):
        if len(solver.history.array("t")) == 2:
            print("ready", flush=True)
            time.sleep(0.5)  # the parent's SIGTERM arrives during this record

    s, t_end = make_solver()
    try:
        s.run(t_end, n_records=N_REC, progress=False, on_record=on_record, checkpoint=sys.argv[1])
    except RunInterrupted as e:
        print("interrupted", s.step_count, e.path, flush=True)
        sys.exit(3)
""")


def test_sigterm_from_another_process(tmp_path):
    """A real SIGTERM from outside (as a batch system sends it) to a run in another process."""
    path = tmp_path / "ext.h5"
    root = Path(__file__).resolve().parents[3]  # the repository root (tests/solver/io/this file)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], cwd=root, env=env,
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    child.send_signal(signal.SIGTERM)
    out, _ = child.communicate(timeout=60)
    assert child.returncode == 3 and out.startswith("interrupted"), out
    assert int(out.split()[1]) == 16 + 4  # record at step 16, signal read at the check of step 20
    resumed, t_end = make_solver()
    resumed.load_checkpoint(path)
    resumed.run(t_end, n_records=N_REC, progress=False)
    assert_identical(reference(), resumed)


def test_meta_roundtrip_and_mismatch(tmp_path):
    path = tmp_path / "meta.h5"
    s, t_end = make_solver()
    s.run(t_end, n_records=N_REC, progress=False, checkpoint=path, max_steps=12, checkpoint_meta={"scene_hash": "abc"})
    make_solver()[0].load_checkpoint(path, checkpoint_meta={"scene_hash": "abc"})
    with pytest.raises(InputError, match=r"different scene \(scene_hash: 'abc' in the file, 'xyz' in this run"):
        make_solver()[0].load_checkpoint(path, checkpoint_meta={"scene_hash": "xyz"})


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp("ck") / "ck.h5"
    s, t_end = make_solver()
    s.run(t_end, n_records=N_REC, progress=False, checkpoint=path, max_steps=12)
    return path


def test_other_mesh_is_refused(written):
    with pytest.raises(InputError, match=r"different mesh \(node coordinates differ\)"):
        make_solver(seed=5)[0].load_checkpoint(written)
    with pytest.raises(InputError, match=r"different mesh \(n_cells: 162 in the file, 48 in this run"):
        make_solver(n=2)[0].load_checkpoint(written)


def test_other_scene_is_refused(written):
    with pytest.raises(InputError, match=r"different scene \(interactions: .*'RigidPlane'.*'ServoPlane'"):
        make_solver(top="servo")[0].load_checkpoint(written)


def test_other_rank_count_is_refused(written, tmp_path):
    """A 2-rank file, made by relabelling this one (tests/mpi/test_checkpoint_mpi.py writes a
    real one on 2 ranks and reads it on 1)."""
    path = tmp_path / "two.h5"
    path.write_bytes(written.read_bytes())
    with h5py.File(path, "r+") as h:
        h.attrs["n_ranks"] = 2
    with pytest.raises(InputError, match="checkpoint was written on 2 ranks, this run has 1"):
        make_solver()[0].load_checkpoint(path)


def test_corrupt_or_missing_file_is_an_input_error(written, tmp_path):
    cut = tmp_path / "cut.h5"
    data = written.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated, corrupt or not a fem-grains checkpoint"):
        make_solver()[0].load_checkpoint(cut)
    with pytest.raises(InputError, match="does not exist"):
        make_solver()[0].load_checkpoint(tmp_path / "none.h5")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as h:
        h["x"] = np.zeros(3)
    with pytest.raises(InputError, match="not a fem-grains checkpoint"):
        make_solver()[0].load_checkpoint(other)
    broken = tmp_path / "broken.h5"
    broken.write_bytes(data)
    with h5py.File(broken, "r+") as h:
        del h["rank_0/interactions/001/history_ft"]
    with pytest.raises(InputError, match="'top': the checkpoint lacks its state \\['history_ft'\\]"):
        make_solver()[0].load_checkpoint(broken)


def test_bad_arguments(tmp_path):
    s, t_end = make_solver()
    with pytest.raises(InputError, match="max_steps must be an integer >= 1"):
        s.run(t_end, max_steps=0, progress=False)
    with pytest.raises(InputError, match="checkpoint_every needs a checkpoint path"):
        s.run(t_end, checkpoint_every=5, progress=False)
    with pytest.raises(InputError, match="checkpoint_meta values"):
        s.run(t_end, checkpoint="x.h5", max_steps=1, checkpoint_meta={"a": [1, 2]}, progress=False)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(InputError, match="cannot write checkpoint .*a_file/ck.h5"):
        s.run(t_end, checkpoint=blocker / "ck.h5", max_steps=1, progress=False)
