"""The standard guards of a run (hooks of engine.loop.advance): signals, bounds, the time-step
floor, the steady state and the step budget."""
from __future__ import annotations

import signal

import numpy as np
from mpi4py import MPI

from engine import bounds, stepping
from engine.loop import Retry, RunFailure, Stop, evolving_dofs, restore


class Signals:
    """SIGINT/SIGTERM set a flag; the run stops before the next step (and checkpoints)."""

    def start(self, state):
        self.signum, self._old = 0, {}
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handler)

    def _handler(self, signum, frame):
        self.signum = signum

    def before_step(self, state):
        sig = state.comm.allreduce(self.signum, op=MPI.MAX)
        if sig:
            return Stop("interrupted", f"signal {signal.Signals(sig).name} at t = {state.t:.6e}", 128 + sig,
                        output=False)
        return None

    def finish(self, state):
        for s, h in self._old.items():
            signal.signal(s, h)


class Bounds:
    """A step that leaves the admissible set (a non-finite unknown, a positive quantity <= 0 at
    a node) is rejected like a failed one: back to the previous time with a quarter of the
    step, at most `retries` times in a row; then the run fails at the last good state.
    Keeps the minimum of each positive quantity over the accepted steps (state.extra)."""

    def __init__(self, retries: int = 12):
        self.retries, self.in_a_row = retries, 0

    def start(self, state):
        state.extra.setdefault("bound_rejections", 0)
        mins = state.extra.setdefault("bounds_min", {})
        if not mins:
            mins.update(bounds.violation(state.problem)[1])

    def check(self, state):
        bad, mins = bounds.violation(state.problem)
        if bad:
            bad = f"{bad} at t = {state.t:.6e} (step {state.ts.getStepNumber()})"
            if self.in_a_row < self.retries:
                self.in_a_row += 1
                state.extra["bound_rejections"] += 1
                return Retry(0.25 * (state.t - state.t_prev))
            t_good = state.t_prev
            restore(state)
            raise RunFailure(f"bound violated: {bad}, also after {self.retries} retries with smaller steps; "
                             f"the step from t = {t_good:.6e} was not kept")
        self.in_a_row = 0
        for k, v in mins.items():
            state.extra["bounds_min"][k] = min(state.extra["bounds_min"].get(k, np.inf), v)
        return None


def _where_changing(state) -> str:
    """The fastest-changing unknown over the step just taken and the bounded quantities' minima:
    what a stuck or collapsed run's failure says about where it is."""
    return (f"{bounds.fastest(state.problem, state.x, state.x_prev, state.t - state.t_prev)}; "
            f"{bounds.describe(bounds.minima(state.problem))}{stepping.newton_failure(state.problem)}")


class DtFloor:
    """The adaptor accepts steps at solver.dt_min whatever their error: a run that keeps
    needing them is resolving a singularity it cannot pass (a crawl, not progress)."""

    def __init__(self, dt_min: float, steps: int = 20):
        self.dt_min, self.steps, self.count = dt_min, steps, 0

    def check(self, state):
        self.count = self.count + 1 if state.t - state.t_prev <= 1.5 * self.dt_min else 0
        if self.count >= self.steps:
            raise RunFailure(f"time step stuck at solver.dt_min = {self.dt_min:g} for {self.steps} steps at "
                             f"t = {state.t:.6e} (step {state.ts.getStepNumber()}): the solution changes faster "
                             f"than any step resolves; {_where_changing(state)}")
        return None


class Crawl:
    """A step that collapses and stays collapsed: `steps` consecutive steps each shorter than
    ratio times the largest of the last `window` accepted ones (solver.crawl_ratio; 0: off).
    Such a run advances, but at a rate that would take thousands of times its steps so far
    (session 19: cavity-2d D = 5 at dt 1e-9 to 1e-11 after steps of 1e-6, for hours); it fails
    with where it is changing, its checkpoint kept. A step that ends on an output time (the
    stepper shortens it to land there) neither counts nor resets the count, so dense outputs
    are not a collapse. The accepted steps come from the free-energy record (one row per
    accepted step), so a restart remembers them."""

    def __init__(self, ratio: float, steps: int = 50, window: int = 500, output_times=()):
        self.ratio, self.steps, self.window, self.count = ratio, steps, window, 0
        self.output_times = np.asarray(sorted(output_times), dtype=float)

    def start(self, state):
        t = [r[0] for r in state.extra.get("free_energy", [])][-(self.window + 1):]
        self.dts = [b - a for a, b in zip(t, t[1:]) if b > a]

    def check(self, state):
        dt = state.t - state.t_prev
        largest = max(self.dts[-self.window:], default=0.0)
        if self.output_times.size and np.min(np.abs(self.output_times - state.t)) <= 1e-12 * max(1.0, state.t):
            return None
        if not self.ratio or dt >= self.ratio * largest:
            self.count = 0
            return None
        self.count += 1
        if self.count >= self.steps:
            raise RunFailure(f"time step collapsed: {self.steps} consecutive steps shorter than solver.crawl_ratio "
                             f"= {self.ratio:g} times the largest of the last {self.window} ({largest:.3e}; this "
                             f"one {dt:.3e}) at t = {state.t:.6e} (step {state.ts.getStepNumber()}): the run would "
                             f"crawl; {_where_changing(state)}")
        return None

    def accepted(self, state):
        self.dts.append(state.t - state.t_prev)
        del self.dts[:-self.window]


class Steady:
    """Stop when max |d/dt| over the evolving fields falls below tol (time.steady_tol)."""

    def __init__(self, tol: float, progress=None):
        self.tol, self.progress = tol, progress

    def start(self, state):
        self.dofs = evolving_dofs(state.problem)

    def stop(self, state):
        x, x0 = state.x.getArray(readonly=True), state.x_prev.getArray(readonly=True)
        rate = np.abs(x[self.dofs] - x0[self.dofs])
        rate = state.comm.allreduce(float(rate.max(initial=0.0)), op=MPI.MAX) / (state.t - state.t_prev)
        if rate < self.tol:
            reason = f"steady state: max |d/dt| = {rate:.2e} < time.steady_tol at t = {state.t:.6e}"
            if self.progress:
                self.progress.message(reason)
            return Stop("completed", reason, 0, output=True)
        return None


class MetricReached:
    """Stop at the first output whose metric `key` is > 0 (time.stop_when, e.g. "cavities": the
    cavities' formation), or at the first output at least `after` later (time.stop_after: the
    later ones given time to open as well), the run completed there."""

    def __init__(self, key: str, after: float = 0.0, progress=None):
        self.key, self.after, self.progress = key, after, progress
        self.first = None

    def start(self, state):
        """A restart's earlier outputs (the checkpoint's metrics) are not scanned for a stop, but
        their first hit is kept: time.stop_after counts from it, not from the first hit after the
        restart."""
        done = state.extra.get("metrics", [])
        self.seen = len(done)
        self.first = next((m for m in done if (m.get(self.key) or 0) > 0), None)

    def stop(self, state):
        new = state.extra.get("metrics", [])[self.seen:]
        self.seen += len(new)
        for m in new:
            if self.first is None and (m.get(self.key) or 0) > 0:
                self.first = m
            if self.first is not None and m["t"] >= self.first["t"] + self.after * (1 - 1e-12):
                reason = (f"time.stop_when: {self.key} = {self.first[self.key]:g} > 0 at the output "
                          f"t = {self.first['t']:.6e}")
                if self.after:
                    reason += f"; stopped at the output t = {m['t']:.6e} (time.stop_after = {self.after:g})"
                if self.progress:
                    self.progress.message(reason)
                return Stop("completed", reason, 0, output=False)
        return None


class MaxSteps:
    def __init__(self, max_steps: int):
        self.max_steps = max_steps

    def stop(self, state):
        if state.ts.getStepNumber() >= self.max_steps and state.t < state.t_end * (1 - 1e-12):
            return Stop("stopped", f"solver.max_steps = {self.max_steps} reached at t = {state.t:.6e}; "
                                   "continue with --restart and a larger solver.max_steps", 0, output=True)
        return None
