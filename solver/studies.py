"""Sets of runs: parameter sweeps (and ensembles), distributed over MPI sub-communicators.

Each member is an ordinary run in its own output directory; COMM_WORLD is split into groups
of `ranks_per_run` ranks that take members first come, first served (a long member does not
hold up the others), so on 2 ranks two serial members run at once (for these 1D problems one
rank per run gives the most runs per second). A member
whose summary.json says "completed" is not run again: an interrupted sweep resumes.
"""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
import time
import tomllib
import uuid
from pathlib import Path

from mpi4py import MPI

from engine import records
from engine import scene as scenes
from forms.models import MODELS

SWEEP_DIR = scenes.RUN_DIR / "sweeps"


def available() -> dict[str, Path]:
    return {p.stem: p for p in sorted(SWEEP_DIR.glob("*.toml"))}


def load_sweep(name_or_path: str, overrides: list[str]) -> tuple[dict, list[tuple[str, scenes.Scene]]]:
    p = Path(name_or_path)
    if not p.is_file():
        if name_or_path not in available():
            raise scenes.SceneError(f"unknown sweep '{name_or_path}'; built-in sweeps: {', '.join(available())}")
        p = available()[name_or_path]
    spec = tomllib.loads(p.read_text())
    allowed = {"name", "description", "scene", "parameter", "values", "set", "per_value"}
    for key in spec:
        if key not in allowed:
            raise scenes.SceneError(f"{p}: unknown key '{key}' (allowed: {', '.join(sorted(allowed))})")
    for key in ("name", "scene", "parameter", "values"):
        if key not in spec:
            raise scenes.SceneError(f"{p}: missing required key '{key}'")
    if not isinstance(spec["values"], list) or not spec["values"]:
        raise scenes.SceneError(f"{p}: values must be a non-empty list")
    per = spec.get("per_value", [[] for _ in spec["values"]])
    if len(per) != len(spec["values"]):
        raise scenes.SceneError(f"{p}: per_value must have one list of overrides per value")
    members = []
    for v, extra in zip(spec["values"], per):
        sc = scenes.load(spec["scene"], list(spec.get("set", [])) + list(extra) + list(overrides)
                         + [f"{spec['parameter']}={v}"])
        members.append((f"{spec['parameter']}={v:g}", sc))
    return spec, members


def _real(changes: dict) -> dict:
    """restart_changes' differences without the keys a stored scene predates and that the new one
    has at their defaults."""
    return {k: v for k, v in changes.items() if not (v[0] is None and v[1] == scenes.stored_default(k))}


def _unseen(key: str) -> bool:
    """A setting a completed member's result does not depend on: a budget of steps it did not
    reach (solver.max_steps) and when it checkpointed (checkpoint.*)."""
    return key == "solver.max_steps" or key.startswith("checkpoint.")


def check_kept(members, outdir: Path, keep_failed: bool = False) -> None:
    """Refuse (SceneError, before anything runs) to keep a member whose run in outdir was made with
    other settings than the member asked for now: run_members keeps a completed member (a failed
    one with keep_failed) unseen, so a changed --set would otherwise mix two ensembles in one
    table. Keys a stored scene predates count as their defaults; the _unseen ones may differ, and
    so may the time.* keys of the outputs when they give the same output times.
    A kept member that other code computed (another source_sha256, or none) is named in a warning."""
    stale, other_code = [], []
    here = records.source_identity()["source_sha256"]
    for name, sc in members:
        s = records.read_summary(Path(outdir) / name) or {}
        if not (s.get("status") == "completed" or keep_failed and s.get("status") == "failed"):
            continue
        if (s.get("versions") or {}).get("source_sha256") != here:
            other_code.append(name)
        stored = s.get("scene_resolved") or {}
        fixed, free = scenes.restart_changes(stored, sc.as_dict())
        diff = {k: v for k, v in _real({**fixed, **free}).items() if not _unseen(k)}
        if stored.get("time") and scenes.same_outputs(stored["time"], sc.time):   # the same times, however written
            diff = {k: v for k, v in diff.items() if k.removeprefix("time.") not in scenes.OUTPUT_KEYS}
        if diff:
            k, (a, b) = next(iter(sorted(diff.items())))
            stale.append(f"{name} ({k}: {a!r} there, {b!r} now" + (f", and {len(diff) - 1} more" if len(diff) > 1 else "") + ")")
    if other_code and MPI.COMM_WORLD.rank == 0:
        # a warning, not a refusal: an edited docstring changes the hash too
        print(f"warning: {outdir}: {len(other_code)} kept member(s) were computed by other code than this "
              f"tree's (source_sha256 {here}, or none recorded): {', '.join(other_code[:5])}"
              f"{' ...' if len(other_code) > 5 else ''}; their results stand as they are", file=sys.stderr)
    if stale:
        raise scenes.SceneError(f"{outdir}: {len(stale)} member(s) completed with other settings, which would "
                                f"be kept unrun: {'; '.join(stale[:3])}{' ...' if len(stale) > 3 else ''}; "
                                "use another --output, or remove those members' directories")


def continuation(source: Path | None, name: str, verify: bool = True) -> Path | None:
    """The checkpoint a member continues from: the last intact one of source/name if that member
    completed there or ended unfinished (RESUMABLE: interrupted, stopped at its step budget, or
    killed); a failed or missing one starts from t = 0. verify=False:
    the newest one with a meta.json, unverified and without importing dolfinx (for the checks
    made before PETSc starts)."""
    if source is None:
        return None
    return _checkpoint_if(Path(source) / name, ("completed",) + RESUMABLE, verify)


def _checkpoint_if(run_dir: Path, statuses, verify: bool = True) -> Path | None:
    """The last intact checkpoint of the run in run_dir if its summary's status is one of
    `statuses`, else None (verify=False: as in continuation)."""
    if (records.read_summary(run_dir) or {}).get("status") not in statuses:
        return None
    if not verify:
        steps = sorted((run_dir / "checkpoints").glob("step-*"), reverse=True)
        return next((c for c in steps if records.has_meta(c)), None)
    from engine import checkpoint
    try:
        return checkpoint.find(run_dir)[0]
    except FileNotFoundError:
        return None


#: a member's own run that a re-run continues from its last checkpoint: SIGINT/SIGTERM
#: (interrupted), solver.max_steps (stopped) or kill -9 (the summary still says running)
RESUMABLE = ("interrupted", "stopped", "running")


def resumable(out: Path, sc) -> Path | None:
    """The member's own last intact checkpoint in out, if its run there ended unfinished
    (RESUMABLE) with the physics and mesh the member asks for now (a restart can change only
    time.*, solver.* and checkpoint.*); None: the member runs from t = 0."""
    ckpt = _checkpoint_if(Path(out), RESUMABLE)
    if ckpt is None:
        return None
    fixed, _ = scenes.restart_changes(records.read_meta(ckpt)["scene"], sc.as_dict())
    return None if _real(fixed) else ckpt


def check_continuation(members, source: Path, outdir: Path) -> None:
    """Refuse (SceneError, before anything runs) a --continue-from that is the output itself, does
    not exist, or whose members ran other physics or another mesh than the members ask for now
    (a restart can change only time.*, solver.* and checkpoint.*; keys a stored scene predates
    count as their defaults, as in check_kept)."""
    source, outdir = Path(source), Path(outdir)
    if not source.is_dir():
        raise scenes.SceneError(f"--continue-from {source}: no such study directory")
    if source.resolve() == outdir.resolve():
        raise scenes.SceneError(f"--continue-from {source} is the study's --output: continue into another "
                                "directory (the members there are the ones continued)")
    for name, sc in members:
        ckpt = continuation(source, name, verify=False)
        if ckpt is None:
            continue
        fixed, _ = scenes.restart_changes(records.read_meta(ckpt)["scene"], sc.as_dict())
        fixed = _real(fixed)
        if fixed:
            k, (a, b) = next(iter(sorted(fixed.items())))
            raise scenes.SceneError(f"--continue-from {source}: member {name} ran with {k} = {a!r}, the study "
                                    f"asks for {b!r} (a continuation can change only time.*, solver.* and checkpoint.*)")


def run_members(members, outdir: Path, ranks_per_run: int = 1, comm=MPI.COMM_WORLD, quiet=False,
                keep_failed: bool = False, continue_from: Path | None = None) -> list[dict]:
    """Run every (name, scene) member into outdir/name; returns one row per member (all ranks).
    A member that completed before is kept; with keep_failed, so is one that failed. One whose
    run there was interrupted, stopped at solver.max_steps or killed continues from its own last
    checkpoint (resumable; with other physics it runs again from t = 0).
    continue_from: a study directory whose members (the same names) are continued by a restart
    from their last checkpoint (engine restarts keep their metrics, so formation stays in the
    record), the ones that failed or are missing there run from t = 0."""
    from solver.run import RunFailure, run
    size = max(1, min(ranks_per_run, comm.size))
    groups = comm.size // size
    color = min(comm.rank // size, groups - 1)
    sub = comm.Split(color, comm.rank)
    rows = []
    t0 = time.perf_counter()
    # members are handed out first come, first served: a group claims the next unclaimed member
    # by creating its claim file (O_EXCL) in a directory private to this invocation
    claims = Path(outdir) / f".claims-{comm.bcast(uuid.uuid4().hex if comm.rank == 0 else None, root=0)}"
    if comm.rank == 0:
        claims.mkdir(parents=True)
    comm.barrier()
    for i, (name, sc) in enumerate(members):
        if groups > 1 and not sub.bcast(_claim(claims / str(i)) if sub.rank == 0 else None, root=0):
            continue
        out = Path(outdir) / name
        before = (records.read_summary(out) or {}).get("status")
        if before == "completed" or keep_failed and before == "failed":
            status = f"{before} (kept)"
        else:
            ckpt = (resumable(out, sc) or continuation(continue_from, name)) if sub.rank == 0 else None
            ckpt = sub.bcast(str(ckpt) if ckpt else None, root=0)
            try:
                code = run(sc, out, restart=ckpt, quiet=True, comm=sub)
                status = "completed" if code == 0 else f"exit {code}"
            except RunFailure as e:
                code, status = 1, f"failed: {e}"
        s = records.read_summary(out) or {}
        row = {"member": name, "status": s.get("status", status), "wall_time": s.get("wall_time"),
               "steps": s.get("steps"), "metrics": (s.get("metrics") or [{}])[-1], "output": str(out)}
        if sub.rank == 0:
            rows.append(row)
            if not quiet:
                print(f"[{time.perf_counter() - t0:7.1f} s] {name}: {status}", flush=True)
        if not status.endswith("(kept)") and code >= 128:   # interrupted (SIGTERM, SIGINT): the
            break                                             # study stops; a re-run resumes it
    sub.Free()
    gathered = comm.allgather(rows)
    if comm.rank == 0:
        shutil.rmtree(claims, ignore_errors=True)
    order = {name: k for k, (name, _) in enumerate(members)}
    return sorted((r for part in gathered for r in part), key=lambda r: order[r["member"]])


def _claim(path: Path) -> bool:
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return True
    except FileExistsError:
        return False


def write_table(rows, path: Path, columns) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["member", "status", "wall_time", "steps", *columns])
        for r in rows:
            m = r["metrics"]
            w.writerow([r["member"], r["status"], r["wall_time"], r["steps"], *[m.get(c) for c in columns]])


def sweep_outdir(spec: dict, outdir: Path | None) -> Path:
    return Path(outdir or Path("output") / spec["name"])


def cavity_size_outdir(scene_name: str, outdir: Path | None) -> Path:
    return Path(outdir or Path("output") / ("cavity-size" if scene_name == "cavity" else f"cavity-size-{scene_name}"))


def sweep(name: str, overrides: list[str], outdir: Path | None, ranks_per_run: int, quiet: bool,
          comm=MPI.COMM_WORLD) -> int:
    spec, members = load_sweep(name, overrides)
    outdir = sweep_outdir(spec, outdir)
    rows = run_members(members, outdir, ranks_per_run, comm, quiet)
    if comm.rank == 0:
        outdir.mkdir(parents=True, exist_ok=True)
        model = MODELS[members[0][1].model]
        cols = list(model.columns)
        write_table(rows, outdir / "sweep.csv", cols)
        (outdir / "sweep.json").write_text(json.dumps({"sweep": spec, "members": rows}, indent=1))
        from solver import plot
        png = plot.ENSEMBLE[model.ensemble_figure]([r["output"] for r in rows], outdir) \
            if model.ensemble_figure else plot.sweep(outdir, rows, spec["parameter"])
        if not quiet:
            print(f"{outdir / 'sweep.csv'}\n{png}")
            for r in rows:
                m = r["metrics"]
                vals = "  ".join(f"{c} {m.get(c)}" if not isinstance(m.get(c), float) else f"{c} {m.get(c):.4g}"
                                 for c in cols)
                print(f"  {r['member']:>14s}  {r['status']:<18s} {vals}")
    ok = all(r["status"] == "completed" for r in rows)
    return 0 if ok else 1


def _formation(output: str) -> dict:
    """The metrics at the first output time with a cavity ({} if none formed)."""
    s = records.read_summary(Path(output)) or {}
    return next((m for m in s.get("metrics") or [] if m.get("cavities", 0) > 0), {})


def _size_keys(dim: int) -> tuple[str, float]:
    """(metric, factor) of a cavity's width: the 1D width, in 2D/3D the equivalent diameter."""
    return ("cavity_width_mean", 1.0) if dim == 1 else ("cavity_radius_mean", 2.0)


#: 2D/3D metrics of the cavities that do not wind around the box (a spanning band has no centroid
#: or moments, and a member with only such cavities writes 0.0 for them: not a value to average)
WHOLE_ONLY = ("cavity_aspect_mean", "cavity_circularity_mean", "cavity_thickness_mean", "cavity_spacing_mean")


def _stats(ms, key: str, factor: float = 1.0, only_with_cavities: bool = True) -> tuple[float, float]:
    """(mean, standard deviation) of factor * m[key] over the metrics ms that have it (and a cavity;
    for the WHOLE_ONLY keys a cavity that does not span the box)."""
    import numpy as np

    def counts(m):
        whole = m.get("cavities", 0) - (m.get("cavity_spanning", 0) if key in WHOLE_ONLY else 0)
        return whole > 0 or not only_with_cavities
    v = np.array([factor * m[key] for m in ms if m.get(key) is not None and counts(m)], dtype=float)
    return (float(v.mean()), float(v.std())) if v.size else (0.0, 0.0)


def table_line(t: dict, dim: int) -> str:
    """One D's line of the printed table: "none" where no member has a cavity with a centroid
    (every cavity a band spanning the box), where the csv's WHOLE_ONLY columns hold 0.0, and
    for the neighbours' spacing where no member has two (the csv's nan)."""
    none = t.get("centred_members", 1) == 0
    spacing = f"{'none':>16s}" if none else f"{t['spacing_mean'] / 2:7.4f} ± {t['spacing_std'] / 2:6.4f}"
    # the neighbours' spacing: over the members with two or more centred cavities (none: nan)
    neighbours = f"{'none':>16s}" if not t["neighbours_members"] else \
        f"{t['neighbours_mean'] / 2:7.4f} ± {t['neighbours_std'] / 2:6.4f}"
    line = (f"{t['D']:5g} {t['members']:4d} {t['cavities_mean']:6.2f} ± {t['cavities_std']:5.2f} "
            f"{t['width_mean']:7.4f} ± {t['width_std']:6.4f} {spacing} {t['lsa_pi_over_kstar']:8.4f} "
            f"{t['most_cavities_mean']:5.2f} {neighbours} ({t['neighbours_members']:2d})")
    if dim > 1:
        line += f"  {'none':>6s}  {'none':>5s}  {'none':>7s}" if none else \
            f"  {t['aspect_mean']:6.3f}  {t['circularity_mean']:5.3f}  {t['thickness_mean']:7.4f}"
    return line


def _pm(mean: float, std: float, digits: int = 3) -> str:
    """mean +- std for the markdown table ("none" for nan; the mean alone where std is 0, one member)."""
    import math
    if math.isnan(mean):
        return "none"
    return f"{mean:.{digits}g}" if std == 0 else f"{mean:.{digits}g} +- {std:.2g}"


def markdown_table(table, dim: int, t_final: float) -> str:
    """The table as markdown (cavity_size.md, what the README quotes): per D the members, the first
    cavity, the most cavities and their nearest-neighbour spacing, then at t_final the count, in
    2D/3D the bands spanning the box and their width (over the members whose metrics have it),
    the size, the shape of the cavities with a centroid, the packing and the LSA's fastest-growing
    wavelength."""
    head = ["D", "members", "first cavity at t", "most cavities", "their nearest-neighbour spacing",
            f"at t = {t_final:g}: cavities"]
    if dim > 1:
        head += ["bands spanning the box", "band width"]
    head += ["equivalent diameter" if dim > 1 else "width"]
    if dim > 1:
        head += ["aspect", "circularity"]
    head += ["packing phi_s", "2 pi/k* (LSA, plane)" if dim > 1 else "2 pi/k* (LSA)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in table:
        n = t["members"]
        lost = ", ".join(f"{t[k]} {k}" for k in ("failed", "unfinished") if t.get(k))
        nb = "none (one per box)" if not t["most_neighbours_members"] else \
            f"{_pm(t['most_neighbours_mean'], t['most_neighbours_std'])} ({t['most_neighbours_members']} with two or more)"
        cells = [f"{t['D']:g}", f"{n}" + (f" ({lost})" if lost else ""),
                 _pm(t["formation_t_mean"], t["formation_t_std"]) if t["formed"] else "none",
                 _pm(t["most_cavities_mean"], t["most_cavities_std"]), nb,
                 _pm(t["cavities_mean"], t["cavities_std"])]
        if dim > 1:
            bands, measured = round(t["spanning_mean"] * n), t.get("band_members", 0)
            cells += [f"{bands} of {n}", "none" if not measured else
                      _pm(t["band_width_mean"], t["band_width_std"]) + (f" ({measured} measured)" if measured < bands else "")]
        cells += [_pm(t["width_mean"], t["width_std"])]
        if dim > 1:
            centred = t["centred_members"]
            cells += ["none (all bands)", "none"] if not centred else \
                [f"{_pm(t['aspect_mean'], t['aspect_std'])} ({centred} with a pocket)",
                 _pm(t["circularity_mean"], t["circularity_std"])]
        cells += [f"{t['packing_phi_s_mean']:.4f}" + (f" +- {t['packing_phi_s_std']:.4f}" if n > 1 else ""),
                  f"{t['lsa_wavelength']:.3g}" if t["lsa_wavelength"] else "stable"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _centred(m: dict) -> int:
    """The cavities of the metrics m that have a centroid (in 2D/3D: not spanning the box)."""
    return m.get("cavities", 0) - m.get("cavity_spanning", 0)


#: per member (cavity_members.csv): formation_* at the first output with a cavity, most_* at the
#: first output with the largest count, unprefixed at the final time
MEMBER_COLUMNS = ("D", "seed", "status", "steps", "rejected", "wall_time", "formation_t", "formation_cavities",
                  "most_t", "most_cavities", "most_spacing", "t", "cavities", "spacing", "width", "aspect",
                  "circularity", "spanning", "band_width", "packing_phi_s")


def member_record(D: float, row: dict, dim: int, summary: dict | None = None) -> dict:
    """One member of the cavity-size study from its record: the cavities at formation (the first
    output with one), at their most (the first output with the largest count) and at the end. The
    nearest-neighbour spacing only where two or more cavities have centroids (a single cavity's
    is the box length, the distance to its own periodic image: not a spacing of cavities), the
    shape where one has; None where a value does not exist. summary: the member's summary.json
    if already read."""
    s = summary if summary is not None else records.read_summary(Path(row["output"])) or {}
    ms = s.get("metrics") or []
    size_key, factor = _size_keys(dim)
    formed = next((m for m in ms if m.get("cavities", 0) > 0), None)
    most = max(ms, key=lambda m: (m.get("cavities", 0), -m["t"])) if formed else None
    end = ms[-1] if ms else {}

    def spacing(m):
        return m.get("cavity_spacing_mean") if m and _centred(m) >= 2 else None

    def shape(key):
        return end.get(key) if dim > 1 and _centred(end) > 0 else None
    has = end.get("cavities", 0) > 0
    return {"D": D, "seed": int(row["member"].split("seed=")[1]), "status": row["status"],
            "steps": s.get("steps"), "rejected": s.get("rejected"), "wall_time": s.get("wall_time"),
            "formation_t": formed["t"] if formed else None,
            "formation_cavities": formed["cavities"] if formed else 0,
            "most_t": most["t"] if most else None, "most_cavities": most["cavities"] if most else 0,
            "most_spacing": spacing(most), "t": end.get("t"), "cavities": end.get("cavities", 0),
            "spacing": spacing(end), "width": factor * end[size_key] if has and size_key in end else None,
            "aspect": shape("cavity_aspect_mean"), "circularity": shape("cavity_circularity_mean"),
            "spanning": end.get("cavity_spanning", 0), "band_width": end.get("cavity_band_width_mean"),
            "packing_phi_s": end.get("packing_phi_s")}


def _mean_std(values) -> tuple[float, float, int]:
    """(mean, standard deviation, how many) of the values that are not None; NaN for none."""
    import numpy as np
    v = np.array([x for x in values if x is not None], dtype=float)
    return (float(v.mean()), float(v.std()), int(v.size)) if v.size else (float("nan"), float("nan"), 0)


#: cavity_coarsening.csv: per D and output time, over the members with an output there
COARSENING_COLUMNS = ("D", "t", "members", "cavities_mean", "cavities_std", "size_mean", "size_std", "sized")


def coarsening_curves(series: dict, dim: int) -> list[dict]:
    """The cavity count and size against t per D: series {D: [the metrics of each output, per
    member]}; one row per D and output time with the mean and standard deviation over the members
    that have that output (count, with 0 for a member without a cavity) and over those with a
    cavity (size: the 1D mean width, in 2D/3D the mean area or volume; `sized` how many; NaN for none)."""
    size_key = "cavity_width_mean" if dim == 1 else "cavity_area_mean"
    out = []
    for D in sorted(series):
        at = {}
        for ms in series[D]:     # one output per time and member (runs before session 32 wrote a
            own = {round(float(m["t"]), 12): m for m in ms}     # window's end twice, by round-off)
            for t, m in own.items():
                at.setdefault(t, []).append(m)
        for t in sorted(at):
            n = [m.get("cavities", 0) for m in at[t]]
            sizes = [m[size_key] for m in at[t] if m.get("cavities", 0) > 0 and m.get(size_key) is not None]
            c_mean, c_std, members = _mean_std(n)
            s_mean, s_std, sized = _mean_std(sizes)
            out.append({"D": D, "t": t, "members": members, "cavities_mean": c_mean, "cavities_std": c_std,
                        "size_mean": s_mean, "size_std": s_std, "sized": sized})
    return out


def lsa_of_scene(sc, D: float):
    """The LSA of the scene's base state at D: in 2D/3D of a plane wave along x, uniaxial with the
    base state's lateral stretch lambda_lat in each of the other directions (forms.uniaxial)."""
    from analysis import lsa
    from solver.lsa import base_parameters
    return lsa.derived(dict(base_parameters(sc), D=D), sc.energy_terms, sc.potentials)


def cavity_size_members(D_list, n_members: int, overrides: list[str], scene_name: str = "cavity",
                        set_at=(), seeds=None) -> list[tuple[str, scenes.Scene]]:
    """The members of the cavity-size study: (name, scene) for each D and seed 1..n_members (only
    those of `seeds` if given, e.g. to share a study between invocations), with the overrides and
    then those of set_at [(D, "key=value"), ...] that name this D (a D that is not one of D_list
    is refused: its settings would apply to nothing)."""
    if seeds is not None:
        wrong = sorted({s for s in seeds if not 1 <= s <= n_members})
        if wrong or not seeds:
            raise scenes.SceneError(f"--seeds: {', '.join(map(str, wrong)) or 'none given'}: the seeds of "
                                    f"--members {n_members} are 1 to {n_members}")
    chosen = sorted(set(seeds)) if seeds is not None else range(1, n_members + 1)
    at = {}
    for D, item in set_at:
        try:
            value = float(D)
        except ValueError:
            raise scenes.SceneError(f"--set-at {D} {item}: {D!r} is not a value of D") from None
        if not any(math.isclose(value, d, rel_tol=1e-12) for d in D_list):
            raise scenes.SceneError(f"--set-at {D} {item}: D = {D} is not one of the study's D "
                                    f"({', '.join(f'{d:g}' for d in D_list)})")
        at.setdefault(value, []).append(item)
    members = []
    for D in D_list:
        extra = next((v for k, v in at.items() if math.isclose(k, D, rel_tol=1e-12)), [])
        for seed in chosen:
            sc = scenes.load(scene_name, list(overrides) + extra + [f"D={D}", f"initial.seed={seed}"])
            members.append((f"D={D:g}/seed={seed:03d}", sc))
    return members


def completed_only(members, outdir: Path) -> list:
    """The members that completed in outdir (study --completed-only: a table of an ensemble still
    being computed, from the members it has, running none); none is refused."""
    done = [(name, sc) for name, sc in members
            if (records.read_summary(Path(outdir) / name) or {}).get("status") == "completed"]
    if not done:
        raise scenes.SceneError(f"--completed-only: no member of the study has completed in {outdir}")
    return done


def tally(rows, names) -> tuple[int, int, int]:
    """(completed, failed, unfinished) of the members `names`, from run_members' rows: failed is a
    run that stopped on its own with an error (status failed, exit 1); unfinished one that was
    interrupted (SIGTERM), stopped at solver.max_steps (a re-run continues both from their
    checkpoints: run_members), left running by kill -9, or not reached
    (a study stops at its first interrupted member)."""
    status = {r["member"]: str(r["status"]) for r in rows}
    completed = sum(1 for n in names if status.get(n) == "completed")
    failed = sum(1 for n in names if status.get(n, "").startswith("failed") or status.get(n) == "exit 1")
    return completed, failed, len(names) - completed - failed


def cavity_size(D_list, n_members: int, overrides: list[str], outdir: Path | None, ranks_per_run: int,
                quiet: bool, comm=MPI.COMM_WORLD, scene_name: str = "cavity", keep_failed: bool = False,
                set_at=(), seeds=None, continue_from=None, completed=False) -> int:
    """Section "Characteristic Cavity Size": for each D an ensemble of seeded runs of the cavity
    scene `scene_name` (cavity, cavity-2d, cavity-3d); cavity count, width (in 2D/3D the
    equivalent diameter) and spacing (in 2D/3D the mean nearest-neighbour distance of the
    centroids) at formation (the first output with a cavity) and at the final time, in 2D/3D the
    aspect ratio and circularity, aggregated over the completed members (the failed ones counted:
    keep_failed does not run them again), against the LSA's pi/k*. set_at: per-D overrides
    (cavity_size_members), e.g. each D's window of outputs around its formation. seeds: run and
    tabulate only those; the same command without it then keeps them and tabulates all.
    continue_from: an earlier study's directory whose members are continued (run_members), e.g. a
    study at formation taken on to t = 1; the table's formation columns come from the record the
    continued members carry over. completed: run none, tabulate the members that completed in
    outdir (completed_only)."""
    import numpy as np

    from engine import mesh as meshes
    outdir = cavity_size_outdir(scene_name, outdir)
    members = cavity_size_members(D_list, n_members, overrides, scene_name, set_at, seeds)
    if completed:
        members = completed_only(members, outdir)
        D_list = [D for D in D_list if any(name.startswith(f"D={D:g}/") for name, _ in members)]
    rows = run_members(members, outdir, ranks_per_run, comm, quiet, keep_failed=keep_failed,
                       continue_from=continue_from)
    code = 0 if all(r["status"] == "completed" for r in rows) else 1
    if comm.rank != 0:
        return code
    base = members[0][1]
    dim = meshes.dim(base.mesh)
    box = [hi - lo for lo, hi in meshes.axes(base.mesh)]
    size_key, factor = _size_keys(dim)
    table, records_all = [], []
    summaries = {r["member"]: records.read_summary(Path(r["output"])) or {} for r in rows}
    for D in D_list:
        done = [r for r in rows if r["member"].startswith(f"D={D:g}/") and r["status"] == "completed"]
        ms = [r["metrics"] for r in done]
        formed = [_formation(r["output"]) for r in done]
        n = np.array([m.get("cavities", 0) for m in ms], dtype=float)
        stability = lsa_of_scene(base, D)
        _, failed, unfinished = tally(rows, [name for name, _ in members if name.startswith(f"D={D:g}/")])
        row = {"D": D, "members": len(ms), "failed": failed, "unfinished": unfinished,
               "cavities_mean": n.mean() if n.size else float("nan"),
               "cavities_std": n.std() if n.size else float("nan")}
        sizes = {"width": (size_key, factor), "spacing": ("cavity_spacing_mean", 1.0)}
        for key, (metric, f) in sizes.items():
            row[f"{key}_mean"], row[f"{key}_std"] = _stats(ms, metric, f)
        if dim > 1:
            for key in ("aspect", "circularity", "thickness"):
                row[f"{key}_mean"], row[f"{key}_std"] = _stats(ms, f"cavity_{key}_mean")
            row["spanning_mean"] = _stats(ms, "cavity_spanning", only_with_cavities=False)[0]
            # the bands' width between the threshold's crossings, over the members measured with it
            row["band_width_mean"], row["band_width_std"] = _stats(ms, "cavity_band_width_mean")
            row["band_members"] = sum(1 for m in ms if m.get("cavity_band_width_mean") is not None)
        # the members the WHOLE_ONLY columns average over (0: those columns' 0.0 is no value)
        row["centred_members"] = sum(1 for m in ms if _centred(m) > 0)
        formed = [m for m in formed if m]
        row["formed"] = len(formed)
        row["formation_t_mean"], row["formation_t_std"] = _stats(formed, "t")
        row["formation_cavities_mean"] = _stats(formed, "cavities")[0]
        for key, (metric, f) in sizes.items():
            row[f"formation_{key}_mean"], row[f"formation_{key}_std"] = _stats(formed, metric, f)
        mine = [member_record(D, r, dim, summaries[r["member"]]) for r in rows if r["member"].startswith(f"D={D:g}/")]
        records_all.extend(mine)
        per = [m for m in mine if m["status"] == "completed"]
        row["most_cavities_mean"], row["most_cavities_std"], _ = _mean_std(m["most_cavities"] for m in per)
        row["most_t_mean"] = _mean_std(m["most_t"] for m in per)[0]
        row["packing_phi_s_mean"], row["packing_phi_s_std"], _ = _mean_std(m["packing_phi_s"] for m in per)
        for key in ("most_spacing", "spacing"):     # over the members with two or more centred cavities
            k = "most_neighbours" if key == "most_spacing" else "neighbours"
            row[f"{k}_mean"], row[f"{k}_std"], row[f"{k}_members"] = _mean_std(m[key] for m in per)
        row.update({"lsa_pi_over_kstar": stability.cavity_size_estimate or 0.0,
                    "lsa_wavelength": (2 * np.pi / stability.k_star) if not stability.stable else 0.0})
        table.append(row)
    outdir.mkdir(parents=True, exist_ok=True)
    with open(outdir / "cavity_size.csv", "w", newline="") as f:
        wtr = csv.DictWriter(f, fieldnames=list(table[0]))
        wtr.writeheader()
        wtr.writerows(table)
    (outdir / "cavity_size.md").write_text(markdown_table(table, dim, base.time["t_end"]))
    with open(outdir / "cavity_members.csv", "w", newline="") as f:
        wtr = csv.DictWriter(f, fieldnames=MEMBER_COLUMNS)
        wtr.writeheader()
        wtr.writerows({k: ("" if v is None else v) for k, v in m.items()} for m in records_all)
    width = "the mean width of the regions phi_s < 0.05" if dim == 1 else \
        "twice the mean equivalent radius of the regions phi_s < 0.05 (the equivalent diameter)"
    spacing = "the mean distance between successive cavities" if dim == 1 else \
        "the mean nearest-neighbour distance of the cavities' centroids (minimum image; one cavity: the box length)"
    (outdir / "cavity_size.json").write_text(json.dumps({
        "scene": scene_name, "set": list(overrides), "set_at": [list(a) for a in set_at], "box": box,
        "continued_from": str(continue_from) if continue_from else None,
        "note": f"lsa_pi_over_kstar = pi/k* is half the fastest-growing wavelength: it compares with half "
                f"the mean spacing of the cavities as they form (formation_*: the first output with a cavity); "
                f"width is {width}; spacing is {spacing}; unprefixed: at the final time; most_*: at the "
                f"first output with the largest count; neighbours_* and most_neighbours_*: the spacing over "
                f"the members with two or more cavities that have a centroid (_members: how many); per member: "
                f"cavity_members.csv",
        "table": table, "members": rows, "member_records": records_all}, indent=1))
    from solver import plot
    png = plot.cavity_size(outdir, table, dim, box, records_all)
    curves = coarsening_curves({D: [summaries[r["member"]].get("metrics") or [] for r in rows
                                    if r["member"].startswith(f"D={D:g}/") and r["status"] == "completed"]
                                for D in D_list}, dim)
    with open(outdir / "cavity_coarsening.csv", "w", newline="") as f:
        wtr = csv.DictWriter(f, fieldnames=COARSENING_COLUMNS)
        wtr.writeheader()
        wtr.writerows(curves)
    plot.coarsening(outdir, curves, dim)
    if not quiet:
        print(f"{scene_name}: pi/k* (LSA) is half the fastest-growing wavelength; compare with half the spacing")
        print("  (most: the largest count of each member; neighbours/2: half the spacing over the members "
              "with two or more cavities, how many in brackets)")
        print(f"{'D':>5s} {'n':>4s} {'cavities':>14s} {'width':>16s} {'spacing/2':>16s} {'pi/k*':>8s}"
              f" {'most':>5s} {'neighbours/2':>20s}" + ("  aspect  circ.  thickness" if dim > 1 else ""))
        for t in table:
            print(table_line(t, dim))
        print(f"{outdir / 'cavity_size.csv'}\n{png}")
    return code
