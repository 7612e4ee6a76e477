"""The run command: scene -> problem -> time loop with the standard hooks -> fields.xdmf,
checkpoints, summary.json (engine.records)."""
from __future__ import annotations

import fcntl
import gc
import os
import shutil
import time
from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

from engine import checkpoint, collective, guards, output, records, recorders, scene as scenes, stepping
from engine.initial import initial_values, interpolate_fields, perturbation
from engine.errors import IOFailure
from engine.loop import RunFailure, RunState, advance
from engine import mesh as meshes
from engine.problem import build
from engine.scene import Scene

#: consecutive retries (each with a quarter of the step) of a step that leaves the bounds
BOUND_RETRIES = 12
#: consecutive accepted steps at solver.dt_min after which a run is declared stuck
FLOOR_STEPS = 20
#: consecutive steps below solver.crawl_ratio x the largest of the last CRAWL_WINDOW accepted
#: ones after which a run is declared collapsed (engine.guards.Crawl)
CRAWL_STEPS, CRAWL_WINDOW = 50, 500


class OutputLock:
    """An exclusive lock on the output directory, held by rank 0 for the whole run."""

    def __init__(self, outdir: Path, comm):
        self.comm, self.fd = comm, None
        busy = collective.on_rank0(comm, f"output directory {outdir}", self._take, outdir)
        if comm.bcast(busy, root=0):
            raise RunFailure(f"output directory {outdir} is in use by another run; refusing to write into it")

    def _take(self, outdir: Path) -> bool:
        """True if another run holds the lock."""
        outdir.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(outdir / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"{os.getpid()}\n".encode())
        return False

    def release(self):
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _clear(outdir: Path) -> None:
    for p in list(outdir.glob("fields*.xdmf")) + list(outdir.glob("fields*.h5")):
        p.unlink()
    shutil.rmtree(outdir / "checkpoints", ignore_errors=True)
    for name in (records.SUMMARY, "scene.json", "free_energy.csv"):
        (outdir / name).unlink(missing_ok=True)


def _clear_previous_run(outdir: Path, comm) -> None:
    collective.on_rank0(comm, f"clearing the previous run in {outdir}", _clear, outdir)


def run(scene: Scene, outdir: Path, restart: str | None = None, quiet: bool = False,
        comm=MPI.COMM_WORLD) -> int:
    """Run a scene; returns the exit status (0 completed, 1 failed, 128+signal interrupted)."""
    outdir = Path(outdir).resolve()
    wall0 = time.perf_counter()
    recorders.reset_peak_memory()     # summary.json's peak memory is this run's, not the process's
    lock = OutputLock(outdir, comm)
    together = False        # every rank left _run alike (a return, or the collective RunFailure)
    try:
        code = _run(scene, outdir, restart, quiet, comm, wall0)
        together = True
        return code
    except RunFailure:
        together = True
        raise
    finally:
        lock.release()
        if together:        # a collective clean-up after one rank's own error would hang, not end
            release_memory(comm)


def release_memory(comm) -> None:
    """Free what a finished run still holds (its matrices, LU factors and forms sit in reference
    cycles) now, not at the collector's next pass: a study runs its members in one process, and
    each default-box member left ~1.5 GB behind until the kernel killed a 10-member study at 13 GB
    (session 30). PETSc objects on a parallel communicator are destroyed collectively."""
    gc.collect()
    PETSc.garbage_cleanup(comm)


def _start_fresh(scene, outdir, comm):
    try:
        _clear_previous_run(outdir, comm)
    except IOFailure as e:
        _setup_failed(scene, outdir, comm, str(e))
    try:
        problem = build(scene, comm)
        box = meshes.bounding_box(problem.mesh)
        eta = perturbation(scene.initial, box, comm, meshes.periodic(scene.mesh))
        interpolate_fields(problem, initial_values(scene, eta))
        problem.initialise()
    except (RuntimeError, ValueError, PETSc.Error) as e:
        _setup_failed(scene, outdir, comm, f"set-up of the initial state failed: {e}")
    t0 = scene.time["t0"]
    extra = {"start_totals": problem.conserved(), "fields_files": [],
             "segments": [{"segment": 0, "t": t0, "step": 0, "ranks": comm.size, "changed": {},
                           "petsc_options": list(records.PETSC_COMMAND_LINE)}]}
    return problem, t0, scene.solver["dt0"], {}, 0, extra, 0.0


def _segment_of(fields_file: str) -> int:
    """0 for fields.xdmf, n for fields.rn.xdmf."""
    stem = Path(fields_file).stem
    return int(stem[len("fields.r"):]) if stem.startswith("fields.r") else 0


def _earlier_fields(ckpt: Path, outdir: Path, segment: int, prev: dict, comm) -> list[str]:
    """The fields files of the segments before this one (a killed later attempt is replaced).
    A restart into another directory than the checkpoint's run copies them from that run, so
    the new directory holds the whole history (fields.xdmf, fields.r1.xdmf, ...)."""
    source = ckpt.parent.parent
    src_summary = records.read_summary(source) if source.resolve() != Path(outdir).resolve() else None
    listed = prev["fields_files"] if "fields_files" in prev else (src_summary or {}).get("fields_files", ["fields.xdmf"])
    earlier = [f for f in listed if _segment_of(f) < segment]
    if src_summary is None:
        return earlier

    def copy():
        for name in earlier:
            for part in (Path(name), Path(name).with_suffix(".h5")):
                if (source / part).is_file() and not (Path(outdir) / part).is_file():
                    shutil.copy2(source / part, Path(outdir) / part)
    collective.on_rank0(comm, f"copying the earlier segments' fields from {source} to {outdir}", copy)
    return earlier


def _start_from(scene, ckpt_path, outdir, comm, progress):
    ckpt = checkpoint.locate(ckpt_path)
    meta = records.read_meta(ckpt)
    problem = build(scene, comm, checkpoint.read_mesh(ckpt, comm))
    checkpoint.read_state(problem, ckpt)
    problem.hold_pins()      # a pin moved by solver.pin_at keeps the value the state has there
    problem.hold_frames()    # solver.frame = "mean": the means the state has
    prev = records.read_summary(outdir) or {}
    segment = meta.get("segment", 0) + 1
    rec = meta.get("records", {})
    t, step = meta["t"], meta["counts"]["steps"]
    _, changed = scenes.restart_changes(meta["scene"], scene.as_dict())
    extra = {"start_totals": meta["start_totals"],
             "free_energy": [r for r in rec.get("free_energy", prev.get("free_energy", [])) if r[0] <= t],
             "metrics": [m for m in rec.get("metrics", prev.get("metrics", [])) if m["t"] <= t],
             "bounds_min": dict(rec.get("bounds_min", prev.get("bounds_min", {}))),
             "bound_rejections": meta["counts"].get("bound_rejections", 0), "last_checkpoint": str(ckpt),
             "dt_cap": meta.get("dt_cap"),
             "fields_files": _earlier_fields(ckpt, outdir, segment, prev, comm),
             "segments": [g for g in rec.get("segments", []) if g["segment"] < segment] +
                         [{"segment": segment, "t": t, "step": step, "ranks": comm.size, "changed": changed,
                           "petsc_options": list(records.PETSC_COMMAND_LINE)}]}
    progress.message(f"restart from {ckpt} at t = {t:.6e} (step {step}) on {comm.size} rank(s)")
    # the checkpoint's last step size, unless the restart sets solver.dt0 (after a collapse the
    # checkpoint of the last good state holds the last dt tried, e.g. 3e-28)
    dt = scene.solver["dt0"] if "solver.dt0" in changed else meta["dt"]
    return problem, t, dt, meta["counts"], segment, extra, prev.get("wall_time", 0.0)


def _run(scene, outdir, restart, quiet, comm, wall0) -> int:
    progress = output.Progress(comm, scene.time["t0"], scene.time["t_end"], quiet)
    if restart is None:
        problem, t, dt, base, segment, extra, prev_wall = _start_fresh(scene, outdir, comm)
    else:
        problem, t, dt, base, segment, extra, prev_wall = _start_from(scene, restart, outdir, comm, progress)
    fresh = restart is None
    try:
        records.write_json(outdir / "scene.json", scene.as_dict(), comm)
    except IOFailure as e:
        _setup_failed(scene, outdir, comm, str(e), fresh)
    writer = output.FieldWriter(comm, outdir / ("fields.xdmf" if fresh else f"fields.r{segment}.xdmf"), problem.mesh)

    x = problem.create_vector()
    problem.get_state(x)
    try:
        ts = stepping.make_ts(problem, x, t, dt)
    except PETSc.Error as e:
        writer.close()
        _setup_failed(scene, outdir, comm, f"PETSc rejected the solver settings ([solver.petsc] or the "
                                           f"command line; run with -help for the accepted values): {e}", fresh)
    ts.setStepNumber(base.get("steps", 0))
    state = RunState(problem=problem, ts=ts, x=x, t=t, t_end=scene.time["t_end"], base=base, extra=extra)

    header = {"scene": scene.name, "model": scene.model, "parameters": scene.parameters,
              "energy_terms": scene.energy_terms, "scene_resolved": scene.as_dict(),
              "versions": output.versions(), "command": output.command_line(), "ranks": comm.size,
              "output_dir": str(outdir)}
    summary = recorders.Summary(outdir, header, wall0, prev_wall)
    cp = scene.checkpoint
    hooks = [
        guards.Signals(),
        guards.Bounds(BOUND_RETRIES),
        guards.DtFloor(scene.solver["dt_min"], FLOOR_STEPS),
        guards.Crawl(scene.solver["crawl_ratio"], CRAWL_STEPS, CRAWL_WINDOW, scene.output_times()),
        *([stepping.FailureCap(problem, ts, scene.solver["fail_cap"], scene.solver["fail_cap_growth"])]
          if scene.solver["fail_cap"] > 0 else []),
        recorders.Monitor(),
        recorders.EnergyLog(outdir / "free_energy.csv"),
        recorders.Outputs(writer, scene.output_times(), summary, fresh=fresh),
    ]
    if scene.time["steady_tol"] > 0:
        hooks.append(guards.Steady(scene.time["steady_tol"], progress))
    if scene.time["stop_when"]:
        hooks.append(guards.MetricReached(scene.time["stop_when"], scene.time["stop_after"], progress))
    hooks += [guards.MaxSteps(scene.solver["max_steps"]),
              recorders.Checkpoints(outdir, scene, cp["every_steps"], cp["every_seconds"], cp["keep"],
                                    fresh=fresh, segment=segment),
              summary, recorders.ProgressLog(progress)]   # last: its report has the whole reason
    advance(state, hooks)
    c = state.counts()
    progress.message(f"{state.status}: t = {state.t:.6e}, {c['steps']} steps ({c['rejected']} rejected), "
                     f"{c['newton_iterations']} Newton iterations, {time.perf_counter() - wall0 + prev_wall:.1f} s; "
                     f"output in {outdir}")
    ts.destroy()
    return state.code


def _setup_failed(scene, outdir, comm, reason: str, fresh: bool = True):
    """A run (or a restart) that cannot start: a failed summary (no fields, no checkpoint of this
    segment; a restart keeps what the previous summary had), then RunFailure on every rank."""
    def write():
        prev = {} if fresh else (records.read_summary(outdir) or {})
        records.write_summary(outdir, {
            "t_final": scene.time["t0"], "steps": 0, "last_checkpoint": None, "fields_files": [], **prev,
            "scene": scene.name, "model": scene.model, "status": "failed", "reason": reason,
            "scene_resolved": scene.as_dict(), "versions": output.versions(), "command": output.command_line(),
            "ranks": comm.size})
    try:
        collective.on_rank0(comm, "", write)
    except IOFailure as e:
        reason += f"; summary.json not written: {e}"
    raise RunFailure(reason)
