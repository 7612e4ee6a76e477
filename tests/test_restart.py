"""Checkpoint/restart: a run killed with SIGKILL and restarted from its last checkpoint,
on 2 ranks and on 1 rank, reaches the final state of an uninterrupted run."""
import json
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


# ---- damaged checkpoints, restarts that would change the physics, empty segments (issue 14)

SMALL_CAVITY = ["cavity", "--preset", "fast", "--set", "mesh.cells=100", "--set", "time.t_end=0.0002",
                "--set", "checkpoint.every_steps=10", "--set", "checkpoint.keep=3", "--quiet"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A completed 1-rank cavity run with three checkpoints (steps 10, 20 and the last)."""
    out = tmp_path_factory.mktemp("small") / "run"
    run_cli("run", *SMALL_CAVITY, "--output", str(out), timeout=120)
    return out


def _copy(src, dst):
    shutil.copytree(src, dst)
    (dst / ".lock").unlink(missing_ok=True)
    return dst


def _steps(out):
    return sorted(p for p in (out / "checkpoints").glob("step-*"))


def _damage(ckpt, kind):
    bp = ckpt / "state.bp"
    if kind == "truncated data":
        os.truncate(bp / "data.0", (bp / "data.0").stat().st_size // 2)
    elif kind == "random data":       # same size, other bytes: only the checksum tells
        (bp / "data.0").write_bytes(os.urandom((bp / "data.0").stat().st_size))
    elif kind == "empty md.0":
        os.truncate(bp / "md.0", 0)
    elif kind == "bad meta.json":
        (ckpt / "meta.json").write_text('{"t": 0.1, ')
    elif kind == "missing state.bp":
        shutil.rmtree(bp)
    elif kind == "latest names a missing step":
        shutil.rmtree(ckpt)


KINDS = ["truncated data", "random data", "empty md.0", "bad meta.json", "missing state.bp",
         "latest names a missing step"]
WHY = {"truncated data": "bytes", "random data": "checksum", "empty md.0": "md.0", "bad meta.json": "meta.json",
       "missing state.bp": "state.bp is missing", "latest names a missing step": "latest names"}


@pytest.mark.parametrize("kind", KINDS)
def test_damaged_checkpoint_skipped_for_newest_intact(small_run, tmp_path, kind):
    out = _copy(small_run, tmp_path / "run")
    newest, previous = _steps(out)[-1], _steps(out)[-2]
    assert checkpoint.check(newest) is None and checkpoint.locate(out) == newest
    _damage(newest, kind)
    assert checkpoint.check(newest) is not None or kind == "latest names a missing step"
    found, skipped = checkpoint.find(out)
    assert found == previous and len(skipped) == 1 and WHY[kind] in skipped[0], skipped


def test_restart_from_truncated_checkpoint_falls_back(small_run, tmp_path):
    """The reader would hang on a truncated data.0 (issue 14, item 2): it is never opened."""
    out = _copy(small_run, tmp_path / "run")
    newest, previous = _steps(out)[-1], _steps(out)[-2]
    os.truncate(newest / "state.bp" / "data.0", 5000)
    p = run_cli("run", "--restart", str(out), "--quiet", ranks=2, timeout=60)
    warn = [ln for ln in p.stderr.splitlines() if ln.startswith("warning: skipped")]
    assert len(warn) == 1 and newest.name in warn[0] and "5000 bytes" in warn[0] and previous.name in warn[0]
    s = summary(out)
    assert s["status"] == "completed" and s["t_final"] == pytest.approx(2e-4, rel=1e-12)
    assert s["segments"][-1]["step"] == int(previous.name.split("-")[1]) and s["segments"][-1]["ranks"] == 2


def test_restart_without_intact_checkpoint_refused(small_run, tmp_path):
    out = _copy(small_run, tmp_path / "run")
    for c in _steps(out):
        os.truncate(c / "state.bp" / "md.0", 0)
    p = run_cli("run", "--restart", str(out), "--quiet", check=False, timeout=60)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "no intact checkpoint" in lines[0], p.stderr


def test_restart_of_completed_run_adds_no_empty_segment(small_run, tmp_path):
    """A segment that writes no output time leaves no fields.rN file and is not listed."""
    out = _copy(small_run, tmp_path / "run")
    run_cli("run", "--restart", str(out), "--quiet", timeout=60)
    s = summary(out)
    assert s["status"] == "completed" and s["fields_files"] == ["fields.xdmf"]
    assert not list(out.glob("fields.r*"))
    t, x, v = fields.read(out, "phi_g")
    assert len(t) == 2 and v.shape == (2, 101)


@pytest.mark.parametrize("change, key", [("D=3", "parameters.D"), ("mesh.cells=2000", "mesh.cells"),
                                         ("Gamma1=3e-4", "parameters.Gamma1"), ("initial.seed=9", "initial.seed")])
def test_restart_refuses_physics_and_mesh_changes(small_run, change, key):
    before = (small_run / "summary.json").read_text()
    p = run_cli("run", "--restart", str(small_run), "--set", change, "--quiet", check=False, timeout=60)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and key in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert (small_run / "summary.json").read_text() == before


def test_restart_numerics_recorded_per_segment(small_run, tmp_path):
    out = _copy(small_run, tmp_path / "run")
    run_cli("run", "--restart", str(out), "--set", "time.t_end=0.0003", "--set", "solver.rtol=2e-3",
            "--quiet", "--", "-ts_adapt_safety", "0.85", timeout=60)
    s = summary(out)
    assert s["status"] == "completed" and s["t_final"] == pytest.approx(3e-4)
    first, second = s["segments"]
    assert first["segment"] == 0 and first["t"] == 0.0 and first["changed"] == {}
    # PETSc options after '--' are not in the scene: each segment records its own
    assert first["petsc_options"] == [] and second["petsc_options"] == ["-ts_adapt_safety", "0.85"]
    assert second["segment"] == 1 and second["t"] == pytest.approx(2e-4) and second["step"] > 0
    assert second["changed"] == {"solver.rtol": [1e-3, 2e-3], "time.t_end": [2e-4, 3e-4]}
    assert s["fields_files"] == ["fields.xdmf", "fields.r1.xdmf"]


def test_restart_into_another_directory_holds_the_whole_run(small_run, tmp_path):
    """`--restart A --output B` (a study's --continue-from): B gets A's earlier fields files, so
    fields.read(B) and the plots see every output time, not only the new segment's (session 29:
    D = 2 seed 1's frames after its restart showed t >= 0.86 only)."""
    src = _copy(small_run, tmp_path / "a")
    t_src, x_src, v_src = fields.read(src, "phi_g")
    out = tmp_path / "b"
    run_cli("run", "--restart", str(src), "--output", str(out), "--set", "time.t_end=0.0003",
            "--set", "time.output_times=[0.00025, 0.0003]", "--quiet", timeout=60)
    s = summary(out)
    assert s["status"] == "completed" and s["fields_files"] == ["fields.xdmf", "fields.r1.xdmf"]
    assert (out / "fields.h5").is_file() and (out / "fields.r1.h5").is_file()
    t, x, v = fields.read(out, "phi_g")
    np.testing.assert_allclose(t, sorted(set(t_src) | {2.5e-4, 3e-4}), rtol=1e-12)
    np.testing.assert_array_equal(v[:len(t_src)], v_src)      # A's outputs, as A wrote them
    assert summary(src)["fields_files"] == ["fields.xdmf"]    # A is read, not changed
    assert not list(src.glob("fields.r*"))


def test_restart_step_is_the_checkpoints_unless_dt0_is_set(small_run, tmp_path):
    """A restart takes its first step with the checkpoint's dt; `--set solver.dt0=...` replaces it
    (after a collapse the checkpoint of the last good state holds the last dt tried, 3e-28 in
    session 26's D = 2 seed 2, from which no restart could grow back in useful time)."""
    for label, sets in (("kept", []), ("dt0", ["--set", "solver.dt0=1e-9"])):
        out = _copy(small_run, tmp_path / label)
        t_ck = summary(out)["t_final"]
        dt_ck = json.loads((_steps(out)[-1] / "meta.json").read_text())["dt"]
        run_cli("run", "--restart", str(out), "--set", "time.t_end=0.00025", *sets, "--quiet", timeout=60)
        times = [t for t, _ in summary(out)["free_energy"] if t > t_ck * (1 + 1e-12)]
        first = times[0] - t_ck
        if sets:
            assert first == pytest.approx(1e-9, rel=1e-6)
        else:       # measured: 5.6e-7, a quarter of the checkpoint's 2.26e-6 (one rejection)
            assert 0.2 * dt_ck <= first <= dt_ck * (1 + 1e-9) and first > 100 * 1e-9, (first, dt_ck)
