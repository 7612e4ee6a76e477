"""How a run fails: a diagnosed failure keeps its last checkpoint and exits non-zero;
SIGTERM writes a checkpoint and a summary before exiting; the run then restarts."""
import math
import os
import signal
import subprocess
import time

import h5py
import numpy as np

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
