"""The standard records of a run (hooks of engine.loop.advance): PETSc monitors, the free
energy at every accepted step, fields and metrics at the output times, checkpoints, the
progress line and summary.json. What they collect lives in state.extra, so that a checkpoint
carries it and a restart continues it."""
from __future__ import annotations

import csv
import resource
import time
from pathlib import Path

from mpi4py import MPI

from engine import checkpoint, collective, metrics, output, records
from engine.errors import IOFailure


def reset_peak_memory() -> bool:
    """Start this process's peak resident memory (VmHWM) afresh, so that a run in a process that
    ran others before (a study's members) records its own peak: Linux's /proc/self/clear_refs
    "5". False where that is not possible (then the peak is the process's since it started)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_memory_mib() -> float:
    """Peak resident memory of this process in MiB since reset_peak_memory (VmHWM of
    /proc/self/status; elsewhere getrusage's ru_maxrss, the peak since the process started)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


class Monitor:
    """PETSc's own monitors (-ts_monitor ...) on accepted steps."""

    def accepted(self, state):
        state.ts.monitor(state.ts.getStepNumber(), state.t, state.x)


class EnergyLog:
    """[t, E] at the start and at every accepted step (state.extra["free_energy"]); with csv,
    also appended to that file as time,free_energy (the PFHub upload format), flushed every
    step so a killed run keeps its curve."""

    def __init__(self, csv_path: Path | None = None):
        self.csv_path = csv_path

    def start(self, state):
        rows = state.extra.setdefault("free_energy", [])
        if not rows:
            rows.append([state.t, state.problem.free_energy()])
        if self.csv_path is not None:
            collective.on_rank0(state.comm, f"writing {self.csv_path}", self._rewrite, rows)

    def _rewrite(self, rows):
        with open(self.csv_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", "free_energy"])
            w.writerows([r[0], repr(r[1])] for r in rows)

    def _append(self, t, e):
        with open(self.csv_path, "a") as f:
            f.write(f"{t!r},{e!r}\n")

    def accepted(self, state):
        e = state.problem.free_energy()
        state.extra["free_energy"].append([state.t, e])
        if self.csv_path is not None:
            collective.on_rank0(state.comm, f"writing {self.csv_path}", self._append, state.t, e)


class Outputs:
    """Fields (fields.xdmf) and the model's metrics at the output times. Between two step ends
    the evolving fields are interpolated by TS and the algebraic ones re-solved. The initial
    state of a fresh run is always written."""

    def __init__(self, writer: output.FieldWriter, times, summary=None, fresh: bool = True):
        self.writer, self.times, self.summary, self.fresh = writer, list(times), summary, fresh
        self.last = None

    def start(self, state):
        state.extra.setdefault("metrics", [])
        self.y = state.x.duplicate()
        self.times = [s for s in self.times if s > state.t * (1 + 1e-12)]
        if self.fresh:
            self.record(state, state.t)

    def record(self, state, t_out):
        fields = state.problem.update_outputs()
        self.writer.write(fields, t_out)
        files = state.extra.setdefault("fields_files", [])
        if self.writer.path.name not in files:   # listed once it holds a field (not the mesh only)
            files.append(self.writer.path.name)
        m = metrics.compute(state.problem)
        m["t"] = t_out
        state.extra["metrics"].append(m)
        state.extra["fields_written"] = True
        self.last = t_out

    def _interpolate(self, state, t):
        """The state at t from TS's interpolant, and its time derivative (a central difference of
        the interpolant, one-sided at the step's ends): an algebraic equation may hold u_t (the
        poromechanics continuity equation holds du_s/dt), and the one of the step's end is not
        that of t (measured: Mandel's problem, mu_l 2 % off at interpolated outputs)."""
        ts, problem = state.ts, state.problem
        h = 1e-4 * (state.t - state.t_prev)
        lo, hi = max(t - h, state.t_prev), min(t + h, state.t)
        a, b = self.y.duplicate(), self.y.duplicate()
        ts.interpolate(lo, a)
        ts.interpolate(hi, b)
        b.axpy(-1.0, a)
        b.scale(1.0 / (hi - lo))
        problem.set_state(b, problem.u_t)
        ts.interpolate(t, self.y)
        problem.set_state(self.y)
        a.destroy()
        b.destroy()

    def accepted(self, state):
        problem = state.problem
        while self.times and self.times[0] <= state.t * (1 + 1e-12):
            t_out = self.times.pop(0)
            if t_out < state.t:
                self._interpolate(state, max(t_out, state.t_prev))
                try:
                    problem.solve_algebraic()
                except RuntimeError as e:
                    # an output must not end the run: the interpolant's own algebraic fields are
                    # written instead (interpolated again: the failed Newton moved the state), and
                    # the time is listed (summary "outputs_interpolated")
                    self._interpolate(state, max(t_out, state.t_prev))
                    state.extra.setdefault("outputs_interpolated", []).append(t_out)
                    if state.comm.rank == 0:
                        print(f"warning: at the output t = {t_out:.6e}: {e}; the algebraic fields written "
                              "there are TS's interpolant's", flush=True)
            self.record(state, t_out)
            problem.set_state(state.x)
            if self.summary:
                self.summary.write(state)

    def finish(self, state):
        if state.stop_output and self.last != state.t:
            self.record(state, state.t)
        self.writer.close()


class Checkpoints:
    """A checkpoint at the start of a fresh run, every `every_steps` steps or `every_seconds`
    of wall time, and at the end whatever the outcome (after a failure: of the last good
    state, named in the reason). After a checkpoint that could not be written (a full disk)
    no other is tried: the last complete one stays the one to restart from."""

    def __init__(self, outdir: Path, scene, every_steps: int, every_seconds: float, keep: int,
                 fresh: bool = True, segment: int = 0):
        self.outdir, self.scene, self.fresh, self.segment = outdir, scene, fresh, segment
        self.every_steps, self.every_seconds, self.keep = every_steps, every_seconds, keep
        self.failed = None

    def write(self, state):
        if self.failed:
            return
        ex = state.extra
        meta = {"t": state.t, "dt": state.dt, "segment": self.segment, "scene": self.scene.as_dict(),
                "counts": {**state.counts(), "bound_rejections": ex.get("bound_rejections", 0)},
                "start_totals": ex["start_totals"], "ranks": state.comm.size, "dt_cap": ex.get("dt_cap"),
                "records": {"free_energy": ex.get("free_energy", []), "metrics": ex.get("metrics", []),
                            "bounds_min": ex.get("bounds_min", {}), "segments": ex.get("segments", [])}}
        try:
            ex["last_checkpoint"] = str(checkpoint.write(state.problem, self.outdir, meta, keep=self.keep))
        except IOFailure as e:
            self.failed = str(e)
            raise
        self.step, self.wall = state.ts.getStepNumber(), time.perf_counter()

    def start(self, state):
        self.step, self.wall = state.ts.getStepNumber(), time.perf_counter()
        if self.fresh:
            self.write(state)

    def accepted(self, state):
        due = (self.every_steps and state.ts.getStepNumber() - self.step >= self.every_steps) or \
              (self.every_seconds and time.perf_counter() - self.wall >= self.every_seconds)
        if state.comm.allreduce(bool(due), op=MPI.LOR):
            self.write(state)

    def finish(self, state):
        try:
            self.write(state)
        except IOFailure as e:   # the loop fails the run with this reason
            raise IOFailure(f"{e}; last complete checkpoint: {state.extra.get('last_checkpoint')}") from None
        if state.status == "failed":
            note = "last complete checkpoint" if self.failed else "checkpoint of the last good state"
            state.reason += f"; {note}: {state.extra.get('last_checkpoint')}"


class ProgressLog:
    def __init__(self, progress: output.Progress):
        self.progress = progress

    def _show(self, state, force=False):
        c = state.counts()
        self.progress.step(state.t, state.dt, c["steps"], c["newton_iterations"], c["rejected"], force=force)

    def accepted(self, state):
        self._show(state)

    def finish(self, state):
        if state.status == "failed":
            self.progress.on = state.comm.rank == 0
            self.progress.message(f"run failed: {state.reason}")
        self._show(state, force=True)


class Summary:
    """summary.json: written at the start, at every output time (through Outputs) and at the end.
    fields_files lists the fields*.xdmf that hold at least one output time; segments, the first
    run and each restart (t, step, ranks, and the scene values it changed)."""

    def __init__(self, outdir: Path, header: dict, wall0: float, prev_wall: float = 0.0):
        self.outdir, self.header, self.wall0, self.prev_wall = outdir, header, wall0, prev_wall
        self.loop0 = self.last = None
        self.rank = 0

    def start(self, state):
        self.loop0 = time.perf_counter()
        self.last, self.rank = None, state.comm.rank
        collective.on_abort = self._abort
        self.write(state)

    def _abort(self, reason):
        """Before a rank ends the job (engine.collective.agree): the last summary, failed."""
        if self.rank == 0 and self.last:
            records.write_summary(self.outdir, {**self.last, "status": "failed", "reason": reason})

    def write(self, state, status=None):
        ex = state.extra
        totals = state.problem.conserved()
        start = ex["start_totals"]
        drift = {k: (totals[k] - start[k]) / max(abs(start[k]), 1e-300) for k in totals}
        now = time.perf_counter()
        rss = peak_memory_mib()
        data = dict(self.header)
        data.update({
            "status": status or "running", "reason": state.reason if status else None,
            "t_final": state.t, "dt_last": state.dt, **state.counts(),
            "wall_time": now - self.wall0 + self.prev_wall,
            # set-up (mesh, forms, JIT, initial state) and the time loop, this segment
            "setup_time": (self.loop0 or now) - self.wall0,
            "loop_time": now - self.loop0 if self.loop0 else 0.0,
            "conserved": {"start": start, "end": totals, "relative_drift": drift},
            "free_energy": ex.get("free_energy", []), "metrics": ex.get("metrics", []),
            "energy_rises": records.energy_rises(ex.get("free_energy", [])),
            "fields_files": ex.get("fields_files", []), "segments": ex.get("segments", []),
            "last_checkpoint": ex.get("last_checkpoint"),
            "bounds_min": ex.get("bounds_min", {}),   # minimum over the nodes and the accepted steps
            "bound_rejections": ex.get("bound_rejections", 0),   # steps retried because they left the bounds
            # output times whose algebraic fields could not be re-solved (Outputs.accepted)
            "outputs_interpolated": ex.get("outputs_interpolated", []),
            # peak resident memory of this segment: the largest rank's and all ranks' together
            "peak_memory_mib": {"max_rank": state.comm.allreduce(rss, op=MPI.MAX),
                                "total": state.comm.allreduce(rss, op=MPI.SUM)},
        })
        self.last = data
        records.write_summary(self.outdir, data, state.comm)
        return data

    def finish(self, state):
        try:
            self.write(state, status=state.status)
        finally:
            collective.on_abort = None
