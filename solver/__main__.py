"""python -m solver run|scenes ... (see --help)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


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
    r.add_argument("--output", "-o", type=Path, help="output directory (default: output/<scene name>)")
    r.add_argument("--restart", metavar="CHECKPOINT",
                   help="continue from a checkpoint (its directory, a checkpoints/ directory or a run's "
                        "output directory); the scene is the one stored in the checkpoint, --set applies on top")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress output")

    sub.add_parser("scenes", help="list the built-in scenes", description="List the built-in scenes.")

    pl = sub.add_parser("plot", help="plot a run's profiles and energy",
                        description="Write profiles.png (fields at the output times, light to dark) and "
                                    "energy.png (free energy and metrics) into OUTPUT_DIR.")
    pl.add_argument("output_dir", type=Path)
    pl.add_argument("--fields", nargs="+", help="field names (default: all but the potentials)")
    pl.add_argument("--times", nargs="+", type=float, help="output times to show (nearest written)")
    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    petsc_args = []
    if "--" in argv:
        i = argv.index("--")
        argv, petsc_args = argv[:i], argv[i + 1:]
    args = _parser().parse_args(argv)

    from solver import scene as scenes
    if args.command == "scenes":
        for name, path in scenes.available().items():
            try:
                s = scenes.load(str(path))
                print(f"{name:20s} {s.description}" + ("   (default)" if name == scenes.DEFAULT_SCENE else ""))
            except scenes.SceneError as e:
                print(f"{name:20s} INVALID: {e}")
        return 0

    if args.command == "plot":
        from solver import plot
        if not (args.output_dir / "summary.json").is_file():
            print(f"error: {args.output_dir} is not a run's output directory (no summary.json)", file=sys.stderr)
            return 2
        for png in (plot.profiles(args.output_dir, args.fields, args.times), plot.energy(args.output_dir)):
            if png:
                print(png)
        return 0

    # validate everything before importing PETSc or creating any output
    try:
        if args.restart:
            from solver import checkpoint
            ckpt = checkpoint.locate(args.restart)
            data = scenes.from_resolved(checkpoint.read_meta(ckpt)["scene"])
            for key, value in scenes.parse_set(args.set):
                scenes._apply_set(data, key, value)
            sc = scenes.validate(data, source=f"checkpoint {ckpt}")
            outdir = args.output or ckpt.parent.parent
        else:
            sc = scenes.load(args.scene, args.set)
            outdir = args.output or Path("output") / sc.name
    except (scenes.SceneError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    import petsc4py
    petsc4py.init([sys.argv[0]] + petsc_args)
    from solver.run import RunFailure, run
    try:
        return run(sc, outdir, restart=args.restart, quiet=args.quiet)
    except RunFailure as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
