"""solver.fail_cap (engine.stepping.FailureCap): after a Newton solve fails at dt_f the next
steps stay below fail_cap * dt_f, the cap rising by fail_cap_growth per easy accepted step, and a
restart keeps the cap. Checked against PETSc's own trace of the steps (-ts_adapt_monitor), on a
1D gas-liquid run whose Newton is held to one iteration (-snes_max_it 1: every step that needs a
second fails, so the adaptor's growth meets failures all the way)."""
import re

import pytest

from conftest import run_cli, serial_only, summary
from engine import checkpoint, records, scene

pytestmark = serial_only

RUN = ["gas-liquid", "--set", "mesh.cells=200", "--set", "initial.grid=200", "--set", "Gamma1=1e-3",
       "--set", "time.outputs=4", "--quiet"]
FAILED = re.compile(r"step\s+\d+ stage rejected \(SNES reason \w+\) t=\s*\S+?\s*\+\s*(\S+)")
ACCEPTED = re.compile(r"step\s+\d+ accepted t=\s*\S+?\s*\+\s*(\S+)")
CONVERGED = re.compile(r"Nonlinear\s+solve converged due to \w+ iterations (\d+)")
TRACE = ["-ts_adapt_monitor", "-snes_converged_reason"]


def trace(text: str) -> list[tuple[str, float, int]]:
    """("failed" | "accepted", step size, Newton iterations of an accepted step's solve) in the
    order PETSc took them."""
    events, its = [], 0
    for line in text.splitlines():
        m = CONVERGED.search(line)
        if m:
            its = int(m.group(1))
            continue
        m = FAILED.search(line)
        if m:
            events.append(("failed", float(m.group(1)), 0))
            continue
        m = ACCEPTED.search(line)
        if m:
            events.append(("accepted", float(m.group(1)), its))
    return events


def bound_violations(events, shrink: float, growth: float, easy: int, cap0: float | None = None) -> list[str]:
    """Accepted steps above the cap a failure (or cap0, the restart's) left: an accepted step may
    be at most shrink dt_f growth^k, k the accepted steps since the failure at dt_f whose solve
    converged in at most `easy` Newton iterations (the first after the failure is the retry TS
    chose itself, below it)."""
    bounds = [] if cap0 is None else [[cap0, 0, 0]]    # [cap, accepted steps since, easy ones]
    bad = []
    for kind, h, its in events:
        if kind == "failed":
            bounds.append([shrink * h, -1, 0])
            continue
        for b in bounds:
            b[1] += 1
            if b[1] >= 1 and h > b[0] * growth ** b[2] * (1 + 1e-3):   # the trace prints 4 digits
                bad.append(f"step {h:.4e} above {b[0]:.4e} x {growth}^{b[2]}")
            b[2] += its <= easy
    return bad


def test_steps_stay_below_the_failed_step_and_fewer_solves_fail(tmp_path):
    plain = run_cli("run", *RUN, "--set", "time.t_end=0.002", "--output", str(tmp_path / "plain"), "--",
                    "-snes_max_it", "1", *TRACE)
    capped = run_cli("run", *RUN, "--set", "time.t_end=0.002", "--set", "solver.fail_cap=0.5",
                     "--set", "solver.fail_cap_growth=1.2", "--output", str(tmp_path / "capped"), "--",
                     "-snes_max_it", "1", *TRACE)
    p, c = summary(tmp_path / "plain"), summary(tmp_path / "capped")
    assert p["status"] == c["status"] == "completed"
    # without the cap PETSc's adaptor steps back up to where Newton failed: the bound is broken
    assert len(bound_violations(trace(plain.stdout), 0.5, 1.2, 1)) > 100
    events = trace(capped.stdout)
    assert sum(e[0] == "failed" for e in events) == c["snes_failures"] > 0
    assert sum(e[0] == "accepted" for e in events) == c["steps"]
    assert bound_violations(events, 0.5, 1.2, 1) == []
    assert c["capped_steps"] > 0 and "capped_steps" not in p
    # measured: 213 failed solves against 548, 1355 Newton iterations against 1787
    assert c["snes_failures"] < 0.5 * p["snes_failures"], (c["snes_failures"], p["snes_failures"])
    assert c["newton_iterations"] < 0.85 * p["newton_iterations"]
    assert abs(c["conserved"]["relative_drift"]["gas"]) < 1e-10


def test_a_restart_keeps_the_cap(tmp_path):
    out = tmp_path / "run"
    opts = ["--set", "solver.fail_cap=0.5", "--set", "solver.fail_cap_growth=1.2"]
    run_cli("run", *RUN, "--set", "time.t_end=0.001", *opts, "--output", str(out), "--", "-snes_max_it", "1")
    meta = records.read_meta(checkpoint.locate(out))
    assert meta["dt_cap"] is not None and meta["dt"] <= meta["dt_cap"] * (1 + 1e-12), meta["dt_cap"]
    # Newton allowed two iterations now: the first step after the restart converges, and the
    # solves that take two are not easy ones (at most snes_max_it / 2 = 1), so the cap holds
    p = run_cli("run", "--restart", str(out), "--set", "time.t_end=0.0015", "--quiet", "--",
                "-snes_max_it", "2", *TRACE)
    assert summary(out)["status"] == "completed"
    events = trace(p.stdout)
    assert events[0][0] == "failed" or events[0][1] <= meta["dt_cap"] * (1 + 1e-3)
    assert bound_violations(events, 0.5, 1.2, 1, cap0=meta["dt_cap"]) == []


@pytest.mark.parametrize("key,value", [("fail_cap", "1.0"), ("fail_cap", "-0.1"), ("fail_cap_growth", "1.0")])
def test_a_cap_out_of_range_is_refused(key, value):
    with pytest.raises(scene.SceneError, match=key):
        scene.load("gas-liquid", [f"solver.{key}={value}"])
