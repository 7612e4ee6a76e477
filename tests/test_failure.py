"""How a run fails: a diagnosed failure keeps its last checkpoint and exits non-zero;
SIGTERM writes a checkpoint and a summary before exiting; the run then restarts."""
import contextlib
import math
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from conftest import ROOT, SMALL, children as _children, run_cli, serial_only, solver_cmd, summary
from engine import checkpoint, records

pytestmark = serial_only


def test_failed_run_reports_and_keeps_checkpoint(tmp_path):
    out = tmp_path / "fail"
    # Newton can never converge: every step is rejected until the TS gives up
    p = run_cli("run", "gas-liquid", *SMALL, "--quiet", "--output", str(out), "--",
                "-snes_max_it", "1", "-snes_rtol", "1e-30", "-snes_atol", "1e-30", "-snes_stol", "0", check=False)
    assert p.returncode == 1
    s = summary(out)
    assert s["status"] == "failed" and "DIVERGED_STEP_REJECTED" in s["reason"] and "t = " in s["reason"]
    # where Newton stopped: the last failed solve's iterations, |F| and its largest residual
    assert "the last failed Newton solve (from t = 0.000000e+00, dt " in s["reason"], s["reason"]
    assert " iterations at |F| = " in s["reason"] and ", largest residual phi_g at x = " in s["reason"]
    assert "; |F| by field: " in s["reason"], s["reason"]
    ckpt = checkpoint.locate(out)
    assert records.read_meta(ckpt)["t"] == 0.0
    with h5py.File(out / "fields.h5") as f:
        for name in f["Function"]:
            for ds in f["Function"][name].values():
                assert np.all(np.isfinite(ds[:]))
    assert all(not isinstance(v, str) or v not in ("nan", "inf") for v in map(str, s["free_energy"]))


def test_sigterm_checkpoints_and_restarts(tmp_path):
    out = tmp_path / "term"
    args = ["run", "gas-liquid", *SMALL, "--set", "time.t_end=0.2", "--set", "solver.rtol=1e-7",
            "--set", "solver.atol=1e-7", "--set", "checkpoint.every_steps=20", "--quiet", "--output", str(out)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(solver_cmd(*args, ranks=2), cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    latest = out / "checkpoints" / "latest"
    t0 = time.time()
    while time.time() - t0 < 120:
        if latest.is_file() and int(latest.read_text().split("-")[1]) >= 40:
            break
        assert p.poll() is None, "finished before the signal"
        time.sleep(0.01)
    # as a batch scheduler does: SIGTERM to every rank (mpirun itself would kill its ranks
    # right after forwarding the signal, leaving them no time to checkpoint)
    for pid in _children(p.pid):
        os.kill(pid, signal.SIGTERM)
    assert p.wait(timeout=120) != 0
    s = summary(out)
    assert s["status"] == "interrupted" and "SIGTERM" in s["reason"]
    meta = records.read_meta(checkpoint.locate(out))
    assert math.isclose(meta["t"], s["t_final"], rel_tol=1e-12) and meta["t"] < 0.2
    run_cli("run", "--restart", str(out), "--quiet")
    s = summary(out)
    assert s["status"] == "completed" and math.isclose(s["t_final"], 0.2, rel_tol=1e-12)
    assert abs(s["conserved"]["relative_drift"]["gas"]) < 1e-10


def test_a_collapsed_step_fails_the_run_and_keeps_its_checkpoint(tmp_path, monkeypatch):
    """The collapse guard is wired into the run: with solver.crawl_ratio = 0.99 and a count of
    one, the first step shorter than 0.99 of the largest before it (every run has one: a
    rejected step is retried shorter) fails the run with that reason, a checkpoint and finite
    fields; with crawl_ratio = 0 the same run completes."""
    import solver.run
    from engine import scene as scenes
    monkeypatch.setattr(solver.run, "CRAWL_STEPS", 1)
    sc = scenes.load("gas-liquid", [*SMALL[1::2], "solver.crawl_ratio=0.99"])
    assert solver.run.run(sc, tmp_path / "on", quiet=True) == 1
    s = summary(tmp_path / "on")
    assert s["status"] == "failed" and "time step collapsed: 1 consecutive steps" in s["reason"], s["reason"]
    assert "checkpoint of the last good state" in s["reason"]
    assert records.read_meta(checkpoint.locate(tmp_path / "on"))["t"] <= s["t_final"]
    with h5py.File(tmp_path / "on" / "fields.h5") as f:
        assert all(np.all(np.isfinite(ds[:])) for name in f["Function"] for ds in f["Function"][name].values())
    sc = scenes.load("gas-liquid", [*SMALL[1::2], "solver.crawl_ratio=0"])
    assert solver.run.run(sc, tmp_path / "off", quiet=True) == 0


def test_max_steps_stops_with_a_checkpoint_and_continues(tmp_path):
    """solver.max_steps ends a run early with status 'stopped' (exit 0) and a checkpoint of
    that state; a restart with a larger limit finishes the run."""
    out = tmp_path / "stop"
    run_cli("run", "gas-liquid", *SMALL, "--set", "solver.max_steps=15", "--quiet", "--output", str(out))
    s = summary(out)
    assert s["status"] == "stopped" and "max_steps" in s["reason"] and s["steps"] == 15
    assert s["t_final"] < 0.01
    assert records.read_meta(checkpoint.locate(out))["t"] == s["t_final"]
    run_cli("run", "--restart", str(out), "--set", "solver.max_steps=100000", "--quiet")
    s = summary(out)
    assert s["status"] == "completed" and math.isclose(s["t_final"], 0.01)


def test_bad_petsc_option_fails_cleanly(tmp_path):
    out = tmp_path / "badopt"
    p = run_cli("run", "gas-liquid", *SMALL, "--set", "solver.petsc.ksp_converged_reason=true", "--quiet",
                "--output", str(out), check=False)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    s = summary(out)
    assert s["status"] == "failed" and "PETSc rejected the solver settings" in s["reason"]


# ---- write errors on 2 ranks: a clean failure on every rank, never a hang (issue 14, items 1 and 5)

TINY = ["cavity", "--preset", "fast", "--set", "mesh.cells=50", "--set", "time.t_end=1e-5", "--quiet"]

API_RUN = """
import sys
from pathlib import Path
from engine.scene import load
from solver.run import RunFailure, run
scene = load("cavity", ["preset=fast", "mesh.cells=50", "time.t_end=1e-5"])
try:
    run(scene, Path(sys.argv[1]), quiet=True)
except RunFailure as e:
    print("RunFailure:", e, flush=True)
    sys.exit(3)
"""


def _errors(p):
    return [ln for ln in p.stderr.splitlines() if ln.startswith("error: ")]


def test_output_is_a_file_fails_on_every_rank(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x\n")
    # the command line refuses it before anything starts ...
    p = run_cli("run", *TINY, "--output", str(afile), ranks=2, check=False, timeout=60)
    assert p.returncode == 2 and len(_errors(p)) == 1 and "not a directory" in _errors(p)[0], p.stderr
    # ... and engine-level: the lock's mkdir fails on rank 0, every rank raises RunFailure
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run(["mpirun", "-n", "2", sys.executable, "-c", API_RUN, str(afile)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 3 and p.stdout.count("RunFailure: output directory") == 2, (p.stdout, p.stderr)
    assert afile.read_text() == "x\n"


def test_rank0_write_error_fails_cleanly_on_two_ranks(tmp_path):
    """A file the run must replace is a directory: rank 0 cannot remove it (the set-up's clearing
    of the previous run); every rank stops, one line, status failed in the summary."""
    out = tmp_path / "out"
    (out / "free_energy.csv").mkdir(parents=True)
    p = run_cli("run", *TINY, "--output", str(out), ranks=2, check=False, timeout=60)
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert len(_errors(p)) == 1 and "free_energy.csv" in _errors(p)[0], p.stderr
    s = summary(out)
    assert s["status"] == "failed" and "free_energy.csv" in s["reason"]


@contextlib.contextmanager
def small_disk(path, free_bytes, size="1m"):
    """A tmpfs of `size` at path, filled up to leave about free_bytes."""
    path.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)]).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root, as inside run/env)")
    try:
        filler = path / "filler"
        st = os.statvfs(path)
        filler.write_bytes(b"\0" * (st.f_bavail * st.f_frsize - free_bytes))
        yield filler
    finally:
        subprocess.run(["umount", "-l", str(path)])


CAVITY = ["cavity", "--preset", "fast", "--set", "time.t_end=0.002", "--quiet"]
FULL = {   # where the disk fills up: free bytes at the start, settings
    "checkpoint": (474 * 1024, ["--set", "checkpoint.every_steps=20"]),
    "fields": (504 * 1024, ["--set", "checkpoint.every_steps=0", "--set", "checkpoint.every_seconds=0",
                            "--set", "time.output_times=[]", "--set", "time.spacing=linear",
                            "--set", "time.outputs=40"]),
}


@pytest.mark.parametrize("where", list(FULL))
def test_full_disk_fails_cleanly_and_keeps_last_checkpoint(tmp_path, where):
    free, sets = FULL[where]
    with small_disk(tmp_path / "disk", free) as filler:
        out = tmp_path / "disk" / "out"
        p = run_cli("run", *CAVITY, *sets, "--output", str(out), ranks=2, check=False, timeout=90)
        assert p.returncode == 1 and "Traceback" not in p.stderr, (p.stdout, p.stderr)
        assert p.stdout.count("run failed: ") == 1 and "disk full" in p.stdout
        s = summary(out)
        assert s["status"] == "failed" and "disk full" in s["reason"] and str(out) in s["reason"], s["reason"]
        assert not list(out.rglob("*.tmp")), list(out.rglob("*.tmp"))
        last = checkpoint.locate(out)
        assert checkpoint.check(last) is None and str(last) in s["reason"]
        filler.unlink()   # room again: the last complete checkpoint continues the run
        run_cli("run", "--restart", str(out), "--set", "time.t_end=3e-4", "--set", "time.outputs=2",
                "--quiet", timeout=90)
        s = summary(out)
        assert s["status"] == "completed" and s["segments"][-1]["t"] == records.read_meta(last)["t"]


STUCK = """
from mpi4py import MPI
from engine import collective
collective.STUCK_SECONDS = 1.0
collective.on_abort = lambda reason: print("on_abort:", reason, flush=True)
comm = MPI.COMM_WORLD

def write():
    if comm.rank == 0:
        raise OSError(28, "No space left on device", "/x/state.bp/data.0")
    comm.recv(source=0)   # left waiting for the failed rank, as in ADIOS2's aggregator

collective.agree(comm, "writing checkpoint", write)
"""


def test_collective_write_that_strands_other_ranks_aborts():
    """The last resort: a rank whose write failed while the others stay inside the library ends
    the job (after the run's last summary, on_abort) instead of waiting for them for ever."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.time()
    p = subprocess.run(["mpirun", "-n", "2", sys.executable, "-c", STUCK], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and time.time() - t0 < 30
    assert "on_abort: writing checkpoint: disk full: No space left on device: /x/state.bp/data.0" in p.stdout
    assert [ln for ln in p.stderr.splitlines() if ln.startswith("error: writing checkpoint: disk full")]


def test_output_whose_algebraic_solve_fails_keeps_the_run(tmp_path, monkeypatch):
    """An interpolated output whose algebraic re-solve fails (seen: MUMPS out of working space
    in cavity-2d) writes TS's interpolant there, names the time in the summary, and the run goes
    on to its end with the same steps as an unbroken run."""
    from mpi4py import MPI

    from engine.problem import Problem
    from engine.scene import load
    from solver.run import run
    sets = ["time.t_end=0.01", "time.output_times=[0.003, 0.01]", "mesh.cells=200"]
    assert run(load("gas-liquid", sets), str(tmp_path / "ok"), quiet=True, comm=MPI.COMM_SELF) == 0
    calls = {"n": 0}
    original = Problem.solve_algebraic

    def failing(self):
        calls["n"] += 1
        if calls["n"] == 1:                 # the fresh start's consistent initial state
            return original(self)
        raise RuntimeError("could not solve the algebraic equations (SNES reason -3)")
    monkeypatch.setattr(Problem, "solve_algebraic", failing)
    assert run(load("gas-liquid", sets), str(tmp_path / "broken"), quiet=True, comm=MPI.COMM_SELF) == 0
    ok, broken = summary(tmp_path / "ok"), summary(tmp_path / "broken")
    assert calls["n"] == 2 and broken["status"] == "completed"
    assert broken["outputs_interpolated"] == [0.003] and ok["outputs_interpolated"] == []
    assert (broken["steps"], broken["t_final"]) == (ok["steps"], ok["t_final"])
    with h5py.File(tmp_path / "broken" / "fields.h5") as f:
        for name in f["Function"]:
            for key in f[f"Function/{name}"]:
                assert np.all(np.isfinite(f[f"Function/{name}/{key}"][...]))
    # the evolving field at the output is the interpolant's in both runs
    m_ok = {round(m["t"], 9): m for m in ok["metrics"]}
    m_b = {round(m["t"], 9): m for m in broken["metrics"]}
    assert m_b[0.003]["phi_g_max"] == pytest.approx(m_ok[0.003]["phi_g_max"], rel=1e-12)
