"""Shared helpers. Tests that start their own processes (CLI, mpirun, kill -9) are
skipped when pytest itself runs under mpirun; in-process tests run on every rank."""
from __future__ import annotations

import fcntl
import json
import os
import signal
import time
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parent.parent

#: a small, fast gas-liquid set-up: 200 cells, wider interfaces, to t = 0.01
SMALL = ["--set", "mesh.cells=200", "--set", "initial.grid=200", "--set", "Gamma1=1e-3",
         "--set", "time.t_end=0.01", "--set", "time.outputs=12"]

serial_only = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="starts its own processes")


def solver_cmd(*args, ranks: int | None = None) -> list[str]:
    cmd = [sys.executable, "-m", "solver", *args]
    return (["mpirun", "-n", str(ranks)] + cmd) if ranks else cmd


def run_cli(*args, ranks=None, check=True, timeout=600, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run(solver_cmd(*args, ranks=ranks), cwd=kw.pop("cwd", ROOT), env=env, capture_output=True,
                       text=True, timeout=timeout, **kw)
    if check and p.returncode != 0:
        raise AssertionError(f"exit {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


def run_scenes(tmp_path_factory, label: str, scenes: dict) -> str:
    """Run each {name: Scene} in-process, collectively on every rank, into <base>/<name>, base a
    fresh directory all ranks share; returns base."""
    from solver.run import run
    comm = MPI.COMM_WORLD
    base = comm.bcast(str(tmp_path_factory.mktemp(label)) if comm.rank == 0 else None, root=0)
    for name, sc in scenes.items():
        assert run(sc, f"{base}/{name}", quiet=True, comm=comm) == 0
    return base


def cli_runs_1_and_2_ranks(tmp_path_factory, label: str, args: list) -> Path:
    """The CLI run `run *args` on 1 rank into <base>/r1 and on 2 ranks into <base>/r2; returns base."""
    base = tmp_path_factory.mktemp(label)
    for ranks in (None, 2):
        run_cli("run", *args, "--output", str(base / f"r{ranks or 1}"), ranks=ranks)
    return base


def step_to(ts, target: float) -> None:
    """Advance a PETSc TS exactly to `target` (the last step shortened), every step converged."""
    while ts.getTime() < target * (1 - 1e-12):
        ts.setTimeStep(min(ts.getTimeStep(), target - ts.getTime()))
        ts.step()
        assert ts.getConvergedReason() >= 0


def summary(outdir) -> dict:
    from engine import records
    return records.read_summary(outdir)


def children(ppid: int) -> list[int]:
    """PIDs of the direct children of ppid (the ranks of an mpirun)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = open(f"/proc/{d}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == ppid:
                out.append(int(d))
    return out


def kill_after_checkpoint(scene_args, outdir, min_step, timeout=120, ranks=2):
    """Start `run *scene_args` on `ranks` ranks, kill -9 it (launcher and ranks) once a checkpoint
    of step >= min_step exists, wait for the output lock to be free; returns the exit code."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(solver_cmd("run", *scene_args, "--output", str(outdir), ranks=ranks), cwd=ROOT, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    latest = outdir / "checkpoints" / "latest"
    t0 = time.time()
    try:
        while time.time() - t0 < timeout:
            if latest.is_file():
                name = latest.read_text().strip()
                if name and int(name.split("-")[1]) >= min_step:
                    break
            if p.poll() is not None:
                pytest.fail("the run finished before it could be killed")
            time.sleep(0.002)
        # kill -9 the launcher and every rank at once (the ranks have their own process groups)
        for pid in [p.pid] + children(p.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    finally:
        p.wait()
    # the ranks (own process groups) die once their launcher is gone; wait for the lock
    fd = os.open(outdir / ".lock", os.O_RDWR)
    try:
        for _ in range(3000):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(fd, fcntl.LOCK_UN)
                break
            except BlockingIOError:
                time.sleep(0.01)
    finally:
        os.close(fd)
    return p.returncode


@pytest.fixture
def tmp_out(tmp_path):
    return tmp_path


def jacobian_eigenvalues(pb):
    """Finite eigenvalues s of -J_u v = s J_ut v of a built problem at its current state (dense;
    J_u the Jacobian at shift 0, J_ut its shift coefficient): the growth rates of the linearised
    discrete system, sorted."""
    import numpy as np
    import scipy.linalg
    x = pb.create_vector()
    pb.get_state(x)
    A = pb.create_matrix()

    def jac(shift):
        pb.ijacobian(None, 0.0, x, x * 0, shift, A, A)
        return A.convert("dense").getDenseArray().copy()
    Ju = jac(0.0)
    Jt = jac(1.0) - Ju
    alpha, beta = scipy.linalg.eigvals(-Ju, Jt, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-10 * np.abs(alpha).clip(1e-300)
    return np.sort((alpha[finite] / beta[finite]).real)

