"""python -m solver run|scenes ... (see --help)."""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path


def _init_petsc(petsc_args: list[str]) -> str | None:
    """Start PETSc with the options after '--'. None if it started; otherwise PETSc's own
    message as one line (its multi-line error report is captured, not shown)."""
    import petsc4py
    sys.stderr.flush()
    with tempfile.TemporaryFile() as cap:
        saved = os.dup(2)
        os.dup2(cap.fileno(), 2)
        try:
            petsc4py.init([sys.argv[0]] + petsc_args)
            from petsc4py import PETSc  # noqa: F401  (initialises PETSc if init did not)
            failure = None
        except Exception as e:   # petsc4py.PETSc.Error and whatever petsc4py raises for bad arguments
            failure = e
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        said = cap.read().decode(errors="replace")
    if failure is None:
        sys.stderr.write(said)   # anything PETSc printed while starting (warnings), as it was
        from engine import records
        records.PETSC_COMMAND_LINE[:] = petsc_args   # recorded with each segment (summary.json)
        return None
    msg = [ln.split("PETSC ERROR:", 1)[1].strip() for ln in said.splitlines() if "PETSC ERROR:" in ln]
    body = []
    for ln in msg[1:]:   # between the "Error Message" banner and the "See ... faq" line
        if ln.startswith("See ") or ln.startswith("#") or not ln:
            break
        body.append(ln)
    return "PETSc options after '--': " + (": ".join(body) if body else str(failure) or type(failure).__name__)


def _rank() -> str:
    """This process's rank in an mpirun ("0" without one), known before MPI starts."""
    return os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0"))


def _error(msg, prefix: str = "error") -> None:
    """One line on stderr, from rank 0 only (an mpirun's ranks all reach the same error)."""
    if _rank() == "0":
        print(f"{prefix}: {msg}", file=sys.stderr, flush=True)


def _petsc_failed(msg: str) -> int:
    """Report a failed PETSc start (once, from rank 0 of an mpirun); exit status 2."""
    _error(msg)
    return 2


def _find_checkpoint(path: str):
    """engine.checkpoint.find on rank 0, its answer on every rank (FileNotFoundError: one line)."""
    from mpi4py import MPI
    from engine import checkpoint
    comm, res = MPI.COMM_WORLD, None
    if comm.rank == 0:
        try:
            res = checkpoint.find(path)
        except FileNotFoundError as e:
            res = str(e)
        except OSError as e:
            res = f"{path} cannot be read ({e})"
    res = comm.bcast(res, root=0)
    if isinstance(res, str):
        raise FileNotFoundError(res)
    return res


def _check_output_dir(outdir: Path, key: str) -> None:
    """The output directory exists as a directory or can be created, and is writable;
    checked without creating it (a probe file in the nearest existing directory)."""
    from engine.scene import SceneError
    p = Path(os.path.abspath(outdir))
    if os.path.lexists(p) and not p.exists():
        raise SceneError(f"{key}: {outdir} is a dangling symbolic link; give a directory")
    if p.exists() and not p.is_dir():
        raise SceneError(f"{key}: {outdir} exists and is not a directory; give a directory")
    a = p
    while not a.exists():
        a = a.parent
    if not a.is_dir():
        raise SceneError(f"{key}: {outdir} cannot be created: {a} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".porous-pf-probe-", dir=a)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise SceneError(f"{key}: {outdir} is not writable: cannot write in {a} ({e.strerror})") from None


def _set_of_runs_options(p, default_output: str) -> None:
    """Options shared by the commands that run sets of runs (sweep, study, bench)."""
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every member")
    _preset_option(p)
    p.add_argument("--output", "-o", type=Path, help=f"output directory (default: {default_output})")
    p.add_argument("--ranks-per-run", type=int, default=1, help="MPI ranks per member (default 1)")
    p.add_argument("--quiet", "-q", action="store_true")


def _check_ranks_per_run(n: int) -> None:
    """--ranks-per-run: the launch's ranks (mpirun -n N) must split into groups of n (SceneError if
    not: 2 asked of a 1-rank launch would otherwise run every member on 1 rank without a word)."""
    from engine.scene import SceneError
    world = int(os.environ.get("OMPI_COMM_WORLD_SIZE", os.environ.get("PMI_SIZE", "1")))
    if n < 1:
        raise SceneError(f"--ranks-per-run {n}: a member needs at least 1 rank")
    if n > world or world % n:
        how = f"launch it as mpirun -n {n} python -m solver ..." if n > world else \
            f"launch {n * (world // n)} or {n * (world // n + 1)} ranks, or choose a divisor of {world}"
        raise SceneError(f"--ranks-per-run {n}: {world} rank{'s' if world > 1 else ''} launched, not a multiple "
                         f"of {n} ({how})")


def _preset_option(p) -> None:
    p.add_argument("--preset", help="numerical preset of the scene: default, or one the scene defines "
                                    "(fast, accurate; see README 'Presets'); same as --set preset=NAME")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m solver",
                                 description="Fluid-fluid phase separation in a soft porous medium (1D, FEniCSx/PETSc).")
    sub = ap.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene", description="Run a scene (default: the default scene). "
                       "PETSc options may follow after '--', e.g. -- -snes_monitor.")
    r.add_argument("scene", nargs="?", help="built-in scene name or path to a TOML file")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value: a parameter (Mr=20) or section.key (mesh.cells=2000, "
                        "solver.petsc.snes_monitor=true); repeatable")
    _preset_option(r)
    r.add_argument("--output", "-o", type=Path, help="output directory (default: output/<scene name>)")
    r.add_argument("--restart", metavar="CHECKPOINT",
                   help="continue from a checkpoint (its directory, a checkpoints/ directory or a run's "
                        "output directory); the scene is the one stored in the checkpoint, --set applies on top")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress output")

    sub.add_parser("scenes", help="list the built-in scenes", description="List the built-in scenes.")

    ls = sub.add_parser("lsa", help="linear stability analysis of a scene's homogeneous base state",
                        description="Dispersion relation s(k) about the base state of a three-phase scene, "
                                    "derived from the same free energy as the solver, with the paper's printed "
                                    "closed form for comparison; --phase-plane: neutral curves in (D, S0).")
    ls.add_argument("scene", nargs="?", default="cavity")
    ls.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ls.add_argument("--output", "-o", type=Path, help="output directory (default: output/lsa-<scene>)")
    ls.add_argument("--phase-plane", action="store_true", help="neutral-stability curves in the (D, S0) plane")
    ls.add_argument("--chi-gs", type=float, nargs="+", default=[2.0, 3.0, 4.0], help="chi_gs values of the phase plane")
    ls.add_argument("--quiet", "-q", action="store_true")

    sw = sub.add_parser("sweep", help="run a parameter sweep (run/sweeps/*.toml)",
                        description="Run every member of a sweep (a scene at a list of values of one "
                                    "parameter), one run per rank at a time, then write sweep.csv, "
                                    "sweep.json and sweep.png. Finished members are not run again.")
    sw.add_argument("sweep", nargs="?", default="deformability", help="built-in sweep name or TOML file")
    _set_of_runs_options(sw, "output/<sweep name>")

    st = sub.add_parser("study", help="studies: cavity-size, pfhub",
                        description="cavity-size: for each D an ensemble of seeded cavity runs (one per rank at "
                                    "a time, resumable), their cavity count, width and spacing at formation and at "
                                    "the end (2D/3D: equivalent diameter, nearest-neighbour spacing, aspect ratio, "
                                    "circularity; --scene cavity-2d) against the LSA's pi/k*; writes cavity_size.csv/.json/.png. pfhub: PFHub benchmark "
                                    "1a/1b at --cells meshes and --tols time tolerances to --t-end, the free "
                                    "energy at t = 1e2 ... against the uploads of other codes; writes "
                                    "pfhub_<variant>.csv/.json/.png.")
    st.add_argument("study", choices=["cavity-size", "pfhub"])
    st.add_argument("--variant", choices=["1a", "1b"], default="1a", help="pfhub: the benchmark variant")
    st.add_argument("--cells", type=int, nargs="+", default=[100, 200, 400],
                    help="pfhub: cells per side of the meshes (first time tolerance)")
    st.add_argument("--tols", type=float, nargs="+", default=[1e-4, 1e-5, 1e-6],
                    help="pfhub: time tolerances (the further ones on the middle mesh)")
    st.add_argument("--t-end", type=float, default=1e3, help="pfhub: end time of every member")
    st.add_argument("--D", type=float, nargs="+", default=[1.1, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0])
    st.add_argument("--members", type=int, default=50, help="seeds per D (default 50, as in the paper)")
    st.add_argument("--scene", choices=["cavity", "cavity-2d", "cavity-3d"], default="cavity",
                    help="cavity-size: the cavity scene of the ensemble (default: the 1D cavity)")
    st.add_argument("--set-at", nargs=2, action="append", default=[], metavar=("D", "KEY=VALUE"),
                    help="cavity-size: override for the members at that D only (after --set), e.g. each D's "
                         "window of outputs: --set-at 5 time.output_from=9e-5")
    st.add_argument("--seeds", type=int, nargs="+", metavar="SEED",
                    help="cavity-size: run only these of the seeds 1..members (e.g. to share a study between "
                         "invocations into one --output; the same command without --seeds then keeps them "
                         "and tabulates all)")
    st.add_argument("--completed-only", action="store_true",
                    help="cavity-size: run no member; tabulate those that completed in --output (an ensemble "
                         "still being computed, e.g. the copied docs/studies/cavity2d-t1)")
    st.add_argument("--continue-from", type=Path, metavar="STUDY_DIR",
                    help="cavity-size: continue each member of that earlier study (the same members) from its "
                         "last checkpoint, e.g. a study at formation taken on to t = 1 with --set time.t_end=1; "
                         "members that failed or are missing there run from t = 0")
    st.add_argument("--keep-failed", action="store_true",
                    help="cavity-size: do not run again the members that failed before (they are counted as failed)")
    _set_of_runs_options(st, "output/cavity-size")

    be = sub.add_parser("bench", help="benchmarks: accuracy (work-precision), extremes (stability suite)",
                        description="accuracy: the scene at several meshes, time tolerances and BDF orders "
                                    "against a 4000-cell, tol 1e-7 reference of the same seed; errors of "
                                    "fields and metrics at --times, cost as wall time and counts. "
                                    "extremes: the cases of run/suites/extremes.toml (each parameter toward its "
                                    "extreme), each run checked against the contract (completes within "
                                    "bounds, or stops with a diagnostic and a readable checkpoint); "
                                    "writes extremes.csv.")
    be.add_argument("bench", choices=["accuracy", "extremes"])
    be.add_argument("scene", nargs="?", help="accuracy: the scene (default cavity)")
    be.add_argument("--times", type=float, nargs="+", default=[0.004, 1.0], help="accuracy: comparison times")
    be.add_argument("--tier", choices=["quick", "long", "all"], default="all", help="extremes: which cases")
    be.add_argument("--case", nargs="+", help="extremes: only these cases")
    _set_of_runs_options(be, "output/bench-accuracy-<scene> or output/extremes")

    pl = sub.add_parser("plot", help="plot a run's profiles and energy",
                        description="Write profiles.png (fields at the output times, light to dark) and "
                                    "energy.png (free energy and metrics) into OUTPUT_DIR.")
    pl.add_argument("output_dir", type=Path, nargs="+",
                    help="a run's output directory; several compaction runs (or a compaction sweep "
                         "directory) give the compaction figure with its RMS inset; a cavity-size study's "
                         "directory its cavity_size.png again")
    pl.add_argument("--fields", nargs="+", help="field names (default: all but the potentials)")
    pl.add_argument("--times", nargs="+", type=float, help="output times to show (nearest written)")

    me = sub.add_parser("measure", help="measure a finished run's metrics again from its fields",
                        description="Evaluate the model's metrics again at every output time of each run, "
                                    "from its fields*.h5 and scene.json, with this tree's code, and replace "
                                    "them in its summary.json (recorded there as `remeasured`). For a metric "
                                    "added or mended after the run; a value of a kept metric that comes out "
                                    "otherwise is named.")
    me.add_argument("output_dir", type=Path, nargs="+", help="a run's output directory")
    me.add_argument("--check", action="store_true", help="compare only: write nothing")
    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    petsc_args = []
    if "--" in argv:
        i = argv.index("--")
        argv, petsc_args = argv[:i], argv[i + 1:]
    args = _parser().parse_args(argv)
    if getattr(args, "preset", None):
        args.set = [f"preset={args.preset}", *args.set]

    from engine import scene as scenes
    if args.command == "scenes":
        for name, path in scenes.available().items():
            try:
                s = scenes.load(str(path))
                print(f"{name:20s} {s.description}" + ("   (default)" if name == scenes.DEFAULT_SCENE else ""))
            except scenes.SceneError as e:
                print(f"{name:20s} INVALID: {e}")
        return 0

    def scene_for(what):
        """The scene of args, whose model must offer the analysis `what`; None (after one line) if not."""
        from forms.models import MODELS
        try:
            sc = scenes.load(args.scene, args.set)
            if what not in MODELS[sc.model].analyses:
                offer = [n for n, m in MODELS.items() if what in m.analyses]
                raise scenes.SceneError(f"{what}: scene '{sc.name}' has model '{sc.model}'; it needs a scene "
                                        f"of model {' or '.join(offer)} (e.g. cavity)")
            return sc
        except scenes.SceneError as e:
            _error(e)
            return None

    if args.command == "lsa":
        sc = scene_for("lsa")
        if sc is None:
            return 2
        from solver import lsa as lsa_cli
        out = args.output or Path("output") / f"lsa-{sc.name}"
        try:
            _check_output_dir(out, "--output" if args.output else "output directory")
        except scenes.SceneError as e:
            _error(e)
            return 2
        try:
            if args.phase_plane:
                lsa_cli.phase_plane(sc, out, args.chi_gs, args.quiet)
            else:
                lsa_cli.single(sc, out, args.quiet)
        except ValueError as e:
            _error(e)
            return 2
        return 0

    def checked_then(check, action):
        """Validate the input (check raises SceneError: one line, exit 2) before PETSc starts and
        before anything is written; then start PETSc with the options after '--' and run action."""
        try:
            check()
            if hasattr(args, "ranks_per_run"):
                _check_ranks_per_run(args.ranks_per_run)
            if args.output:
                _check_output_dir(args.output, "--output")
        except scenes.SceneError as e:
            _error(e)
            return 2
        failed = _init_petsc(petsc_args)
        if failed:
            return _petsc_failed(failed)
        return action()

    if args.command == "bench" and args.bench == "extremes":
        from solver import extremes

        def check_extremes():
            if args.scene:
                raise scenes.SceneError("bench extremes takes no scene (its cases name theirs); select cases "
                                        "with --case or --tier")
            extremes.load_cases(args.tier, args.case, args.set)
        return checked_then(check_extremes, lambda: extremes.bench(
            args.tier, args.case, args.set, args.output, args.ranks_per_run, args.quiet))

    if args.command == "bench":
        args.scene = args.scene or "cavity"

        def check_accuracy():
            from forms.models import MODELS
            sc = scenes.load(args.scene, args.set)
            if not MODELS[sc.model].compared_fields:
                offer = [n for n, m in MODELS.items() if m.compared_fields]
                raise scenes.SceneError(f"bench accuracy: scene '{sc.name}' has model '{sc.model}'; it "
                                        f"compares scenes of model {', '.join(offer)}")

        def accuracy():
            from solver import bench
            return bench.accuracy(args.scene, args.times, args.set, args.output, args.ranks_per_run, args.quiet)
        return checked_then(check_accuracy, accuracy)

    if args.command in ("study", "sweep"):
        from solver import studies
        if args.command == "study" and args.study == "pfhub":
            from solver import pfhub
            return checked_then(lambda: pfhub.members(args.variant, args.cells, args.tols, args.t_end, args.set),
                                lambda: pfhub.study(args.variant, args.cells, args.tols, args.t_end, args.set,
                                                    args.output, args.ranks_per_run, args.quiet))
        if args.command == "study":
            def check_study():
                members = studies.cavity_size_members(args.D, args.members, args.set, args.scene, args.set_at,
                                                      args.seeds)
                outdir = studies.cavity_size_outdir(args.scene, args.output)
                if args.continue_from is not None:
                    studies.check_continuation(members, args.continue_from, outdir)
                studies.check_kept(members, outdir, args.keep_failed)
                if args.completed_only:
                    if args.continue_from is not None:
                        raise scenes.SceneError("--completed-only runs no member: --continue-from would continue none")
                    studies.completed_only(members, outdir)
            return checked_then(check_study, lambda: studies.cavity_size(
                args.D, args.members, args.set, args.output, args.ranks_per_run, args.quiet,
                scene_name=args.scene, keep_failed=args.keep_failed, set_at=args.set_at, seeds=args.seeds,
                continue_from=args.continue_from, completed=args.completed_only))
        def check_sweep():
            spec, members = studies.load_sweep(args.sweep, args.set)
            studies.check_kept(members, studies.sweep_outdir(spec, args.output))
        return checked_then(check_sweep, lambda: studies.sweep(
            args.sweep, args.set, args.output, args.ranks_per_run, args.quiet))

    if args.command == "measure":
        from solver import measure
        code = 0
        for d in args.output_dir:
            try:
                rep = measure.remeasure(d, write=not args.check)
            except (measure.MeasureError, FileNotFoundError) as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
            changed = ", ".join(f"{k} at {n}" for k, n in sorted(rep["changed"].items())) or "none"
            print(f"{d}: {rep['measured']} output times; added: {', '.join(rep['added']) or 'none'}; "
                  f"changed: {changed}" + (f"; not in the fields: t = {rep['unmatched']}" if rep["unmatched"] else "")
                  + ("" if args.check else "; summary.json updated"))
            code = max(code, 1 if rep["changed"] else 0)
        return code
    if args.command == "plot":
        from engine import records
        from solver import plot
        dirs, pngs = [], []
        for d in args.output_dir:
            if (d / "cavity_size.json").is_file():     # a cavity-size study: its figure drawn again
                pngs.append(plot.cavity_size_study(d))
            elif (d / "sweep.json").is_file():
                dirs += [Path(m["output"]) for m in json.loads((d / "sweep.json").read_text())["members"]]
            elif records.has_summary(d):
                dirs.append(d)
            else:
                print(f"error: {d} is not a run's or a sweep's output directory (no summary.json)", file=sys.stderr)
                return 2
        models = {records.read_summary(d)["model"] for d in dirs}
        from forms.models import MODELS
        figure = MODELS[next(iter(models))].ensemble_figure if len(models) == 1 else None
        if figure:   # e.g. the compaction figure, with the RMS inset for several runs
            pngs.append(plot.ENSEMBLE[figure](dirs, args.output_dir[0]))
        if len(dirs) == 1 or not figure:
            for d in dirs:
                pngs += [plot.profiles(d, args.fields, args.times), plot.energy(d)]
        for png in pngs:
            if png:
                print(png)
        return 0

    # validate everything before importing PETSc or creating any output
    petsc_started, skipped, notes = False, [], []
    try:
        if args.restart:
            # engine.checkpoint imports dolfinx, which starts PETSc: start it first, with the
            # options after '--' (otherwise they would be ignored on a restart)
            failed = _init_petsc(petsc_args)
            if failed:
                return _petsc_failed(failed)
            petsc_started = True
            from engine import records
            try:
                ckpt, skipped = _find_checkpoint(args.restart)
                stored = records.read_meta(ckpt)["scene"]
                notes = [f"the checkpoint predates parameters.{key}: it continues with the value that "
                         f"reproduces its physics, {key} = {scenes.NEUTRAL[key]}" for key in scenes.upgrade_stored(stored)]
                data = scenes.from_resolved(stored)
            except FileNotFoundError as e:
                raise scenes.SceneError(f"--restart: {e}") from None
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
                raise scenes.SceneError(f"--restart: {args.restart} is not a readable checkpoint "
                                        f"({type(e).__name__}: {e})".replace("\n", " ")) from None
            for key, value in scenes.parse_set(args.set):
                if key == "preset":
                    raise scenes.SceneError("--preset/--set preset: a restart continues with the checkpoint's "
                                            "mesh and settings; change solver.* keys with --set instead")
                scenes._apply_set(data, key, value)
            sc = scenes.validate(data, source=f"checkpoint {ckpt}")
            fixed, _ = scenes.restart_changes(stored, sc.as_dict())
            if fixed:
                raise scenes.SceneError(
                    "--restart: a restart continues the checkpoint's physics and mesh; it cannot change " +
                    ", ".join(f"{k} ({a!r} -> {b!r})" for k, (a, b) in fixed.items()) +
                    " (start a new run for that; time.*, solver.* and checkpoint.* may change)")
            scenes.check_memory(sc)
            outdir = args.output or ckpt.parent.parent
        else:
            sc = scenes.load(args.scene, args.set)
            outdir = args.output or Path("output") / sc.name
        _check_output_dir(outdir, "--output" if args.output else "output directory")
    except (scenes.SceneError, FileNotFoundError) as e:
        _error(e)
        return 2
    for line in skipped:   # a damaged newer checkpoint: one line each
        _error(f"skipped {line}; restarting from {ckpt}", prefix="warning")
    for line in notes:
        _error(line, prefix="note")

    failed = None if petsc_started else _init_petsc(petsc_args)
    if failed:
        return _petsc_failed(failed)
    from solver.run import RunFailure, run
    try:
        return run(sc, outdir, restart=str(ckpt) if args.restart else None, quiet=args.quiet)
    except RunFailure as e:
        _error(e)
        return 1
    except Exception:
        # an error on some ranks only (a bug): the others may wait for them in a collective
        # for ever; end them all rather than hang the job
        from mpi4py import MPI
        if MPI.COMM_WORLD.size == 1:
            raise
        import traceback
        traceback.print_exc()
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)


if __name__ == "__main__":
    sys.exit(main())
