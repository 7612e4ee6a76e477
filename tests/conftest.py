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

import numpy as np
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


def ranks_agree(base: Path, names, tol: float, min_change: float) -> None:
    """Fields of <base>/r1 and <base>/r2 (cli_runs_1_and_2_ranks) equal to `tol` at every output,
    on the same nodes, each field having changed by more than `min_change` (not a trivial run)."""
    from engine import fields
    for name in names:
        t1, x1, v1 = fields.read(base / "r1", name)
        t2, x2, v2 = fields.read(base / "r2", name)
        np.testing.assert_allclose(x1, x2, atol=1e-12)
        change, diff = np.max(np.abs(v1[-1] - v1[0])), np.max(np.abs(v1 - v2))
        print(f"{name}: 1 vs 2 ranks {diff:.1e} (change {change:.2e})")
        assert diff < tol and change > min_change


def kill9_restart_on_one_rank(args: list, out: Path, unbroken: Path, names, tol: float) -> None:
    """kill -9 of a 2-rank `run *args` after a checkpoint of step >= 10 (checkpoints every 5
    steps), restart on 1 rank: two segments, completed, the final fields within `tol` of the
    unbroken run's."""
    from engine import fields
    args = list(args) + ["--set", "checkpoint.every_steps=5"]
    kill_after_checkpoint(args, out, min_step=10, ranks=2)
    run_cli("run", *args, "--output", str(out), "--restart", str(out))
    s = summary(out)
    assert s["status"] == "completed" and len(s["segments"]) == 2
    for name in names:
        t1, _, v1 = fields.read(unbroken, name)
        t2, _, v2 = fields.read(out, name)
        np.testing.assert_allclose(t1[-1], t2[-1])
        diff = np.max(np.abs(v1[-1] - v2[-1]))
        print(f"{name}: restarted vs unbroken {diff:.1e}")
        assert diff < tol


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

