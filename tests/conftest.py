"""Shared helpers. Tests that start their own processes (CLI, mpirun, kill -9) are
skipped when pytest itself runs under mpirun; in-process tests run on every rank."""
from __future__ import annotations

import json
import os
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


def summary(outdir) -> dict:
    return json.loads((Path(outdir) / "summary.json").read_text())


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


@pytest.fixture
def tmp_out(tmp_path):
    return tmp_path
