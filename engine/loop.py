"""The time loop: an explicit RunState and named hooks.

    advance(state, hooks)   steps TS until t_end or until a hook stops the run

A hook is an object with any of these methods (engine.guards and engine.recorders have the
standard ones):
    start(state)                      before the first step
    before_step(state) -> Stop|None   e.g. a signal was received
    check(state) -> Retry|None        after TS took a step, before it is accepted (bounds);
                                      may raise RunFailure
    accepted(state)                   records of an accepted step (energy, outputs, progress)
    stop(state) -> Stop|None          after the records: steady state, max steps
    finish(state)                     once, whatever the outcome (final checkpoint, summary)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from petsc4py import PETSc

from engine import bounds, stepping
from engine.errors import IOFailure, RunFailure   # noqa: F401  (engine.loop.RunFailure for callers)


@dataclass
class Stop:
    status: str           # "completed", "stopped", "interrupted"
    reason: str | None
    code: int = 0
    output: bool = True   # write the fields at the stopping time


@dataclass
class Retry:
    dt: float             # the step to try instead, from the previous time


@dataclass
class RunState:
    problem: object
    ts: PETSc.TS
    x: PETSc.Vec                      # the solution TS advances
    t: float
    t_end: float
    base: dict = field(default_factory=dict)   # counts of earlier segments (restarts)
    t_prev: float = 0.0
    status: str = "running"
    reason: str | None = None
    code: int = 0
    stop_output: bool = False         # the stopping hook asks for the fields at the final time
    extra: dict = field(default_factory=dict)   # what hooks share (records, minima, ...)

    def __post_init__(self):
        self.x_prev = self.x.duplicate()
        self.x.copy(self.x_prev)
        self.t_prev = self.t

    @property
    def comm(self):
        return self.problem.comm

    @property
    def dt(self) -> float:
        return self.ts.getTimeStep()

    def counts(self) -> dict:
        """Counters of the whole run (earlier segments included)."""
        c = stepping.counts(self.ts)
        out = {k: self.base.get(k, 0) + v for k, v in c.items()}
        out["steps"] = c["steps"]          # the TS step counter continues from the checkpoint
        done = self.problem.assemblies
        for k in ("residual", "jacobian"):
            out[f"{k}_assemblies"] = done[k] + self.base.get(f"{k}_assemblies", 0)
        # a factorisation per Jacobian, unless solver.jacobian keeps them (stepping.FactorReuse)
        out["factorisations"] = done.get("factorisations", done["jacobian"]) + self.base.get("factorisations", 0)
        # stepping.admissible_predictor and admissible_step; the output re-solves' LU
        # (problem.KeptFactor); stepping.FailureCap
        for k in ("predictor_cuts", "precheck_cuts", "algebraic_factorisations", "capped_steps"):
            if k in done:
                out[k] = done[k] + self.base.get(k, 0)
        return out


def _step(state: RunState) -> None:
    ts, problem = state.ts, state.problem
    if state.t + ts.getTimeStep() > state.t_end:
        ts.setTimeStep(state.t_end - state.t)
    state.t_prev = state.t
    state.x.copy(state.x_prev)
    try:
        ts.step()
    except PETSc.Error:
        reason = min(ts.getConvergedReason(), -1)
    else:
        reason = ts.getConvergedReason()
    state.t = ts.getTime()
    if reason < 0:
        restore(state)
        raise RunFailure(f"time stepping failed ({_ts_reason(reason)}: {ts.getStepRejections()} rejected steps, "
                         f"{ts.getSNESFailures()} Newton failures) after t = {state.t:.6e}, step "
                         f"{ts.getStepNumber()}, last dt tried {ts.getTimeStep():.3e}; "
                         f"state there: {bounds.describe(bounds.minima(problem))}{stepping.newton_failure(problem)}")
    problem.set_state(state.x)


def restore(state: RunState) -> None:
    """Back to the last accepted state (before the step that failed)."""
    ts = state.ts
    if ts.getTime() > state.t_prev:   # TS accepted the offending step: undo its count
        ts.setStepNumber(ts.getStepNumber() - 1)
    state.x_prev.copy(state.x)
    state.t = state.t_prev
    ts.setTime(state.t)
    state.problem.set_state(state.x)


def _retry(state: RunState, dt: float) -> None:
    ts = state.ts
    ts.rollBack()
    state.x_prev.copy(state.x)
    state.problem.set_state(state.x)
    state.t = state.t_prev
    ts.setTime(state.t)
    ts.setTimeStep(dt)


def _first(hooks, method, state):
    for h in hooks:
        f = getattr(h, method, None)
        v = f(state) if f else None
        if v is not None:
            return v
    return None


def _all(hooks, method, state):
    for h in hooks:
        f = getattr(h, method, None)
        if f:
            f(state)


def advance(state: RunState, hooks=()) -> RunState:
    """Step from state.t to state.t_end; the outcome is in state.status/reason/code. Every
    finish hook runs, whatever the outcome; a RunFailure in one (a write that failed on every
    rank alike: engine.collective) fails the run and the next ones still run."""
    verdict = None
    try:
        _all(hooks, "start", state)
        while state.t < state.t_end * (1 - 1e-12):
            verdict = _first(hooks, "before_step", state)
            if verdict:
                break
            _step(state)
            retry = _first(hooks, "check", state)
            if retry is not None:
                _retry(state, retry.dt)
                continue
            _all(hooks, "accepted", state)
            verdict = _first(hooks, "stop", state)
            if verdict:
                break
        verdict = verdict or Stop("completed", None, 0, output=False)
        state.status, state.reason, state.code, state.stop_output = (verdict.status, verdict.reason,
                                                                     verdict.code, verdict.output)
    except (RunFailure, PETSc.Error, RuntimeError) as e:
        state.status, state.reason, state.code, state.stop_output = "failed", str(e), 1, False
    for h in hooks:
        f = getattr(h, "finish", None)
        try:
            if f:
                f(state)
        except RunFailure as e:
            fail(state, str(e))
    return state


def fail(state: RunState, reason: str) -> None:
    """Mark the run failed; a reason after an earlier failure is appended to it."""
    if state.status == "failed":
        state.reason = f"{state.reason}; then {reason}"
    else:
        state.status, state.reason, state.code, state.stop_output = "failed", reason, 1, False


def evolving_dofs(problem) -> np.ndarray:
    """Owned dofs of the fields that have a time derivative."""
    model = problem.model
    dofs = np.concatenate([problem.field_dofs(f) for f in model.fields if f not in model.algebraic])
    return dofs[dofs < problem.n_owned()]


def _ts_reason(r: int) -> str:
    names = {v: k for k, v in vars(PETSc.TS.ConvergedReason).items() if isinstance(v, int)}
    return names.get(r, str(r))
