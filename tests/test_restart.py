"""Checkpoint/restart: a run killed with SIGKILL and restarted from its last checkpoint,
on 2 ranks and on 1 rank, reaches the final state of an uninterrupted run."""
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest

from conftest import ROOT, kill_after_checkpoint, run_cli, serial_only, solver_cmd, summary
from engine import checkpoint, fields, records

pytestmark = serial_only

SCENE = ["gas-liquid", "--set", "mesh.cells=400", "--set", "initial.grid=400", "--set", "Gamma1=5e-4",
         "--set", "time.t_end=0.02", "--set", "solver.rtol=1e-5", "--set", "solver.atol=1e-5",
         "--set", "checkpoint.every_steps=25", "--quiet"]


def _kill_after_checkpoint(outdir, min_step, timeout=120):
    return kill_after_checkpoint(SCENE, outdir, min_step, timeout)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    run_cli("run", *SCENE, "--output", str(out), ranks=2)
    return out


@pytest.mark.parametrize("ranks", [2, 1])
def test_kill9_then_restart(reference, tmp_path, ranks):
    out = tmp_path / "run"
    rc = _kill_after_checkpoint(out, min_step=150)
    assert rc == -signal.SIGKILL
    ckpt = checkpoint.locate(out)                    # the last checkpoint is complete and readable
    meta = records.read_meta(ckpt)
    assert 0 < meta["t"] < 0.02 and meta["counts"]["steps"] >= 150
    p = run_cli("run", "--restart", str(out), "--quiet", ranks=ranks)
    s = summary(out)
    assert s["status"] == "completed" and s["t_final"] == pytest.approx(0.02, rel=1e-12)
    assert s["ranks"] == ranks and len(s["fields_files"]) == 2
    assert abs(s["conserved"]["relative_drift"]["gas"]) < 1e-10

    t_ref, x_ref, v_ref = fields.read(reference, "phi_g")
    t, x, v = fields.read(out, "phi_g")
    np.testing.assert_allclose(t, t_ref, rtol=1e-12)        # every output time, across both segments
    np.testing.assert_allclose(x, x_ref, atol=1e-14)
    # the restart begins a new BDF history, so agreement is to the time-error tolerance (1e-5)
    err = np.max(np.abs(v[-1] - v_ref[-1]))
    print(f"restart on {ranks} rank(s): max |phi_g - phi_g(ref)| at t_end = {err:.2e}")
    assert err < 1e-4, err
    E_ref, E = summary(reference)["free_energy"][-1][1], s["free_energy"][-1][1]
    assert abs(E - E_ref) < 1e-5 * abs(E_ref)
    assert [m["domains"] for m in s["metrics"]] == [m["domains"] for m in summary(reference)["metrics"]]


def test_restart_with_changed_end_time(reference, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    (out / ".lock").unlink(missing_ok=True)
    run_cli("run", "--restart", str(out), "--set", "time.t_end=0.03", "--quiet")
    s = summary(out)
    assert s["t_final"] == pytest.approx(0.03) and s["status"] == "completed"


def test_concurrent_runs_refused(tmp_path):
    out = tmp_path / "busy"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    long = ["--set", "time.t_end=0.2", "--set", "solver.rtol=1e-7", "--set", "solver.atol=1e-7"]
    p = subprocess.Popen(solver_cmd("run", *SCENE, *long, "--output", str(out)), cwd=ROOT, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while not (out / "summary.json").is_file() and time.time() - t0 < 60:
            time.sleep(0.01)
        q = run_cli("run", *SCENE, "--output", str(out), check=False)
        still_running = p.poll() is None
        assert q.returncode != 0 and "in use by another run" in q.stderr
        assert still_running
    finally:
        p.wait()
    assert summary(out)["status"] == "completed"
