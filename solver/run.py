"""The driver: scene -> problem -> time loop -> fields.xdmf, checkpoints, summary.json."""
from __future__ import annotations

import fcntl
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from engine import checkpoint, metrics, output, stepping
from engine.initial import initial_values, interpolate_fields, perturbation
from engine.problem import build
from engine.scene import Scene


#: consecutive retries (each with a quarter of the step) of a step that leaves the bounds
BOUND_RETRIES = 12


#: consecutive accepted steps at solver.dt_min after which a run is declared stuck
FLOOR_STEPS = 20


class RunFailure(RuntimeError):
    """A run that cannot go on; the message says what, where and when."""


class OutputLock:
    """An exclusive lock on the output directory, held by rank 0 for the whole run."""

    def __init__(self, outdir: Path, comm):
        self.comm, self.fd = comm, None
        err = None
        if comm.rank == 0:
            outdir.mkdir(parents=True, exist_ok=True)
            self.fd = os.open(outdir / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                os.ftruncate(self.fd, 0)
                os.write(self.fd, f"{os.getpid()}\n".encode())
            except BlockingIOError:
                err = f"output directory {outdir} is in use by another run; refusing to write into it"
        err = comm.bcast(err, root=0)
        if err:
            raise RunFailure(err)

    def release(self):
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


class Interrupt:
    """SIGINT/SIGTERM set a flag; the time loop checkpoints and stops at the next step."""

    def __init__(self):
        self.signum = 0
        self._old = {}
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handler)

    def _handler(self, signum, frame):
        self.signum = signum

    def requested(self, comm) -> int:
        return comm.allreduce(self.signum, op=MPI.MAX)

    def restore(self):
        for s, h in self._old.items():
            signal.signal(s, h)


def _clear_previous_run(outdir: Path, comm) -> None:
    if comm.rank == 0:
        for p in list(outdir.glob("fields*.xdmf")) + list(outdir.glob("fields*.h5")):
            p.unlink()
        shutil.rmtree(outdir / "checkpoints", ignore_errors=True)
        for name in ("summary.json", "scene.json"):
            (outdir / name).unlink(missing_ok=True)
    comm.barrier()


def _bounds(problem) -> dict:
    """Minimum over the nodes of each quantity that must stay positive, and where: {name: (min, x)}."""
    V = next(iter(problem.positivity.values()))[0].function_space
    nloc = V.dofmap.index_map.size_local
    xs = V.tabulate_dof_coordinates()[:nloc, 0]
    out = {}
    for name, (fn, expr) in problem.positivity.items():
        fn.interpolate(expr)
        vals = np.nan_to_num(fn.x.array[:nloc], nan=-np.inf)
        i = int(np.argmin(vals)) if vals.size else -1
        local = (float(vals[i]), float(xs[i])) if vals.size else (np.inf, np.nan)
        out[name] = min(problem.comm.allgather(local))
    return out


def _describe(bounds: dict) -> str:
    return ", ".join(f"min {k} = {v:.3e} at x = {x:.6f}" for k, (v, x) in bounds.items())


def _locate_bad(problem, t, step) -> tuple[str | None, dict]:
    """Check for NaNs and the positive quantities at the nodes; describe the first violation.
    Also returns the minimum of each positive quantity over the mesh."""
    n = problem.n_owned()
    bad = None
    if not np.all(np.isfinite(problem.u.x.array[:n])):
        i = int(np.flatnonzero(~np.isfinite(problem.u.x.array[:n]))[0])
        f = next(f for f in problem.model.fields if i in set(problem.field_dofs(f).tolist()))
        bad = f"non-finite {f} in the solution"
    bad = next((b for b in problem.comm.allgather(bad) if b), None)
    bounds = _bounds(problem)
    minima = {k: v for k, (v, _) in bounds.items()}
    if bad is None:
        bad = next((f"{k} = {v:.3e} <= 0 at x = {x:.6f}" for k, (v, x) in bounds.items() if not v > 0), None)
    if bad:
        return f"{bad} at t = {t:.6e} (step {step})", minima
    return None, minima


def run(scene: Scene, outdir: Path, restart: str | None = None, quiet: bool = False,
        comm=MPI.COMM_WORLD) -> int:
    """Run a scene; returns the exit status (0 completed, 1 failed, 128+signal interrupted)."""
    outdir = Path(outdir).resolve()
    wall0 = time.perf_counter()
    lock = OutputLock(outdir, comm)
    interrupt = Interrupt()
    try:
        return _run(scene, outdir, restart, quiet, comm, wall0, interrupt)
    finally:
        interrupt.restore()
        lock.release()


def _run(scene, outdir, restart, quiet, comm, wall0, interrupt) -> int:
    progress = output.Progress(comm, scene.time["t0"], scene.time["t_end"], quiet)
    prev = {}
    if restart is not None:
        ckpt = checkpoint.locate(restart)
        meta = checkpoint.read_meta(ckpt)
        mesh = checkpoint.read_mesh(ckpt, comm)
        problem = build(scene, comm, mesh)
        checkpoint.read_state(problem, ckpt)
        t, dt = meta["t"], meta["dt"]
        base = meta["counts"]
        segment = meta.get("segment", 0) + 1
        if (outdir / "summary.json").is_file():
            import json
            prev = json.loads((outdir / "summary.json").read_text())
        start_totals = meta.get("start_totals")
        progress.message(f"restart from {ckpt} at t = {t:.6e} (step {base['steps']}) on {comm.size} rank(s)")
    else:
        _clear_previous_run(outdir, comm)
        try:
            problem = build(scene, comm)
            eta = perturbation(scene.initial, scene.mesh["domain"], comm, scene.mesh["periodic"])
            interpolate_fields(problem, initial_values(scene, eta))
            problem.solve_algebraic()
        except (RuntimeError, PETSc.Error) as e:
            _setup_failed(scene, outdir, comm, f"set-up of the initial state failed: {e}")
        t, dt = scene.time["t0"], scene.solver["dt0"]
        base = {"steps": 0, "rejected": 0, "snes_failures": 0, "newton_iterations": 0,
                "linear_iterations": 0}
        segment = 0
        start_totals = problem.conserved()

    t_end = scene.time["t_end"]
    out_times = [s for s in scene.output_times() if s > t * (1 + 1e-12)]
    fields_name = "fields.xdmf" if segment == 0 else f"fields.r{segment}.xdmf"
    writer = output.FieldWriter(comm, outdir / fields_name, problem.mesh)
    output.write_json(outdir / "scene.json", scene.as_dict(), comm)

    keep_t = (lambda rows: [r for r in rows if r[0] <= t]) if restart else (lambda rows: [])
    energy_rows = keep_t(prev.get("free_energy", []))
    metric_rows = [m for m in prev.get("metrics", []) if restart and m["t"] <= t]
    fields_files = [f for f in prev.get("fields_files", [])] + [fields_name]
    threshold = scene.metrics["threshold"]

    summary = {
        "scene": scene.name, "model": scene.model, "status": "running",
        "parameters": scene.parameters, "energy_terms": scene.energy_terms,
        "scene_resolved": scene.as_dict(), "versions": output.versions(),
        "command": output.command_line(), "ranks": comm.size,
        "output_dir": str(outdir), "fields_files": fields_files,
    }

    def record_output(t_out):
        fields = problem.update_outputs()
        writer.write(fields, t_out)
        m = metrics.compute(problem, threshold)
        m["t"] = t_out
        metric_rows.append(m)

    def write_summary(status, ts=None, reason=None, extra=None):
        c = dict(base) if ts is None else _totals(base, stepping.counts(ts))
        totals_end = problem.conserved()
        drift = {k: (totals_end[k] - start_totals[k]) / max(abs(start_totals[k]), 1e-300)
                 for k in totals_end}
        summary.update({
            "status": status, "reason": reason, "t_final": t_now[0], "dt_last": dt_now[0],
            **c, "residual_assemblies": problem.assemblies["residual"] + base.get("residual_assemblies", 0),
            "jacobian_assemblies": problem.assemblies["jacobian"] + base.get("jacobian_assemblies", 0),
            "wall_time": time.perf_counter() - wall0 + prev.get("wall_time", 0.0) * bool(restart),
            # set-up (mesh, forms, JIT, initial state) and the time loop, this segment
            "setup_time": loop0[0] - wall0,
            "loop_time": time.perf_counter() - loop0[0] if loop0[0] > wall0 else 0.0,
            "conserved": {"start": start_totals, "end": totals_end, "relative_drift": drift},
            "free_energy": energy_rows, "metrics": metric_rows,
            "last_checkpoint": last_ckpt[0],
            "bounds_min": bounds_min,   # minimum over the nodes and the accepted steps
            "bound_rejections": bound_rejections[0],   # steps retried because they left the bounds
        })
        if extra:
            summary.update(extra)
        output.write_json(outdir / "summary.json", summary, comm)

    t_now, dt_now, last_ckpt, loop0 = [t], [dt], [None], [wall0]
    bound_retries, bound_rejections = [0], [base.get("bound_rejections", 0)]
    at_floor = [0]
    bounds_min = dict(prev.get("bounds_min", {})) if restart else {}
    if restart is None:
        bounds_min.update(_locate_bad(problem, t, 0)[1])

    x = problem.create_vector()
    problem.get_state(x)
    try:
        ts = stepping.make_ts(problem, x, t, dt)
    except PETSc.Error as e:
        writer.close()
        _setup_failed(scene, outdir, comm, f"PETSc rejected the solver settings ([solver.petsc] or the "
                                           f"command line; run with -help for the accepted values): {e}")
    ts.setStepNumber(base["steps"])

    def do_checkpoint():
        meta = {"t": t_now[0], "dt": dt_now[0], "segment": segment, "scene": scene.as_dict(),
                "counts": {**_totals(base, stepping.counts(ts)),
                           "residual_assemblies": problem.assemblies["residual"] + base.get("residual_assemblies", 0),
                           "jacobian_assemblies": problem.assemblies["jacobian"] + base.get("jacobian_assemblies", 0),
                           "bound_rejections": bound_rejections[0]},
                "start_totals": start_totals, "ranks": comm.size}
        meta["counts"]["steps"] = ts.getStepNumber()
        path = checkpoint.write(problem, outdir, meta, keep=scene.checkpoint["keep"])
        last_ckpt[0] = str(path)

    if restart is None:
        energy_rows.append([t, problem.free_energy()])
        record_output(t)   # the initial state is always written
        do_checkpoint()
    write_summary("running", ts)

    def restore_last_accepted():
        """Back to the state before the failed step and checkpoint it (a good state to restart from)."""
        x_prev.copy(x)
        problem.set_state(x)
        if ts.getTime() > t_now[0]:   # TS accepted the violating step: undo its count
            ts.setStepNumber(ts.getStepNumber() - 1)
        do_checkpoint()

    cp = scene.checkpoint
    last_cp_step, last_cp_wall = ts.getStepNumber(), time.perf_counter()
    loop0[0] = time.perf_counter()
    y, x_prev = x.duplicate(), x.duplicate()
    steady_tol = scene.time["steady_tol"]
    evolving = np.concatenate([problem.field_dofs(f) for f in problem.model.fields
                               if f not in problem.model.algebraic])
    evolving = evolving[evolving < problem.n_owned()]
    status, reason, code = "completed", None, 0
    try:
        while t < t_end * (1 - 1e-12):
            sig = interrupt.requested(comm)
            if sig:
                status, reason, code = "interrupted", f"signal {signal.Signals(sig).name} at t = {t:.6e}", 128 + sig
                do_checkpoint()
                break
            dt = ts.getTimeStep()
            if t + dt > t_end:
                ts.setTimeStep(t_end - t)
            t_prev = t
            x.copy(x_prev)
            try:
                ts.step()
            except PETSc.Error:
                reason_ts = min(ts.getConvergedReason(), -1)
            else:
                reason_ts = ts.getConvergedReason()
            t = ts.getTime()
            if reason_ts < 0:
                restore_last_accepted()
                raise RunFailure(f"time stepping failed ({_ts_reason(reason_ts)}: {ts.getStepRejections()} "
                                 f"rejected steps, {ts.getSNESFailures()} Newton failures) after t = "
                                 f"{t_now[0]:.6e}, step {ts.getStepNumber()}, last dt tried {ts.getTimeStep():.3e}; "
                                 f"state there: {_describe(_bounds(problem))}; checkpoint of that state: "
                                 f"{last_ckpt[0]}")
            problem.set_state(x)
            bad, minima = _locate_bad(problem, t, ts.getStepNumber())
            if bad and bound_retries[0] < BOUND_RETRIES:
                # a step that leaves the admissible set is rejected like a failed one: back to
                # t_prev with a quarter of the step
                dt_bad = t - t_prev
                ts.rollBack()
                x_prev.copy(x)
                problem.set_state(x)
                t = t_prev
                ts.setTime(t)
                ts.setTimeStep(0.25 * dt_bad)
                bound_retries[0] += 1
                bound_rejections[0] += 1
                continue
            if bad:
                restore_last_accepted()
                raise RunFailure(f"bound violated: {bad}, also after {BOUND_RETRIES} retries with smaller steps; "
                                 f"the step from t = {t_now[0]:.6e} was not kept, checkpoint of the last good "
                                 f"state: {last_ckpt[0]}")
            bound_retries[0] = 0
            # the adaptor accepts steps at solver.dt_min whatever their error: a run that keeps
            # needing them is resolving a singularity it cannot pass (a crawl, not progress)
            at_floor[0] = at_floor[0] + 1 if t - t_prev <= 1.5 * scene.solver["dt_min"] else 0
            if at_floor[0] >= FLOOR_STEPS:
                t_now[0], dt_now[0] = t, ts.getTimeStep()
                do_checkpoint()
                raise RunFailure(f"time step stuck at solver.dt_min = {scene.solver['dt_min']:g} for {FLOOR_STEPS} "
                                 f"steps at t = {t:.6e} (step {ts.getStepNumber()}): the solution changes faster "
                                 f"than any step resolves; state there: {_describe(_bounds(problem))}; "
                                 f"checkpoint: {last_ckpt[0]}")
            ts.monitor(ts.getStepNumber(), t, x)   # PETSc monitors (-ts_monitor ...)
            for k, v in minima.items():
                bounds_min[k] = min(bounds_min.get(k, np.inf), v)
            t_now[0], dt_now[0] = t, ts.getTimeStep()
            energy_rows.append([t, problem.free_energy()])
            while out_times and out_times[0] <= t * (1 + 1e-12):
                t_out = out_times.pop(0)
                if t_out < t:   # interpolate the evolving fields, re-solve the algebraic ones
                    ts.interpolate(max(t_out, t_prev), y)
                    problem.set_state(y)
                    problem.solve_algebraic()
                record_output(t_out)
                problem.set_state(x)
                write_summary("running", ts)
            if steady_tol > 0:
                rate = np.abs(x.getArray(readonly=True)[evolving] - x_prev.getArray(readonly=True)[evolving])
                rate = comm.allreduce(float(rate.max(initial=0.0)), op=MPI.MAX) / (t - t_prev)
                if rate < steady_tol:
                    reason = f"steady state: max |d/dt| = {rate:.2e} < time.steady_tol at t = {t:.6e}"
                    progress.message(reason)
                    if not out_times or out_times[0] > t:
                        record_output(t)
                    do_checkpoint()
                    break
            c = stepping.counts(ts)
            progress.step(t, ts.getTimeStep(), c["steps"], c["newton_iterations"] + base["newton_iterations"],
                          c["rejected"] + base["rejected"])
            if ts.getStepNumber() >= scene.solver["max_steps"] and t < t_end * (1 - 1e-12):
                status = "stopped"
                reason = (f"solver.max_steps = {scene.solver['max_steps']} reached at t = {t:.6e}; "
                          "continue with --restart and a larger solver.max_steps")
                if not out_times or out_times[0] > t:
                    record_output(t)
                do_checkpoint()
                break
            now = time.perf_counter()
            due = (cp["every_steps"] and ts.getStepNumber() - last_cp_step >= cp["every_steps"]) or \
                  (cp["every_seconds"] and now - last_cp_wall >= cp["every_seconds"])
            if comm.allreduce(bool(due), op=MPI.LOR):
                do_checkpoint()
                last_cp_step, last_cp_wall = ts.getStepNumber(), now
        else:
            do_checkpoint()
    except (RunFailure, PETSc.Error, RuntimeError) as e:
        status, reason, code = "failed", str(e), 1
        progress.on = comm.rank == 0
        progress.message(f"run failed: {reason}\nlast good checkpoint: {last_ckpt[0]}")
    finally:
        writer.close()
    c = stepping.counts(ts)
    progress.step(t_now[0], dt_now[0], c["steps"], c["newton_iterations"] + base["newton_iterations"],
                  c["rejected"] + base["rejected"], force=True)
    write_summary(status, ts, reason)
    progress.message(f"{status}: t = {t_now[0]:.6e}, {summary['steps']} steps "
                     f"({summary['rejected']} rejected), {summary['newton_iterations']} Newton iterations, "
                     f"{summary['wall_time']:.1f} s; output in {outdir}")
    ts.destroy()
    return code


def _setup_failed(scene, outdir, comm, reason: str):
    """A run that cannot start: a failed summary (no fields, no checkpoint), then RunFailure."""
    output.write_json(outdir / "summary.json", {
        "scene": scene.name, "model": scene.model, "status": "failed", "reason": reason,
        "t_final": scene.time["t0"], "steps": 0, "scene_resolved": scene.as_dict(),
        "versions": output.versions(), "command": output.command_line(), "ranks": comm.size,
        "last_checkpoint": None}, comm)
    raise RunFailure(reason)


def _totals(base: dict, c: dict) -> dict:
    out = {k: base.get(k, 0) + v for k, v in c.items()}
    out["steps"] = c["steps"]  # the TS step counter continues from the checkpoint
    return out


def _ts_reason(r: int) -> str:
    names = {v: k for k, v in vars(PETSc.TS.ConvergedReason).items() if isinstance(v, int)}
    return names.get(r, str(r))
