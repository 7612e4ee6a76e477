"""python -m solver bench extremes: the extremes suite (run/suites/extremes.toml) and its verdicts.

Each case is a scene with one parameter driven toward its extreme. `inspect` reads what a
case's run left behind and decides whether it kept the contract: either completed with every
positive quantity > 0 at all nodes of all accepted steps, conserved totals and finite output, or
stopped with a diagnostic naming the quantity/solver failure and the time, a readable last
checkpoint and a non-zero exit. The test suite (tests/test_extremes.py) uses the same checks.
"""
from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np
from mpi4py import MPI

from engine import records
from engine import scene as scenes

CASES_FILE = scenes.RUN_DIR / "suites" / "extremes.toml"
TIERS = ("quick", "long")
#: relative drift of a conserved total that still counts as conserved
DRIFT_TOL = 1e-8


def load_cases(tier: str = "all", names: list[str] | None = None, overrides=(), path: Path = CASES_FILE):
    """[(name, Scene, tier)] of the suite; tier 'quick', 'long' or 'all'; names selects cases;
    overrides (--set) apply on top of every case."""
    spec = tomllib.loads(Path(path).read_text())
    cases = []
    for c in spec.get("case", []):
        for key in ("name", "scene", "set", "tier"):
            if key not in c:
                raise scenes.SceneError(f"{path}: case {c.get('name', '?')!r} has no '{key}'")
        if c["tier"] not in TIERS:
            raise scenes.SceneError(f"{path}: case {c['name']!r}: tier must be one of {', '.join(TIERS)}")
        if tier != "all" and c["tier"] != tier:
            continue
        if names and c["name"] not in names:
            continue
        cases.append((c["name"], scenes.load(c["scene"], [*c["set"], *overrides]), c["tier"]))
    if names:
        missing = set(names) - {n for n, _, _ in cases}
        if missing:
            raise scenes.SceneError(f"unknown extremes case(s): {', '.join(sorted(missing))}")
    return cases


def _outputs_finite(outdir: Path) -> tuple[bool, str]:
    import h5py
    from engine import fields
    files = fields.segments(outdir)
    if not files:
        return False, "no field output"
    for h5 in files:
        with h5py.File(h5, "r") as f:
            for name, group in f["Function"].items():
                for key, ds in group.items():
                    if not np.all(np.isfinite(ds[...])):
                        return False, f"{h5.name}: {name} at t = {key} is not finite"
    return True, ""


def _checkpoint_time(path) -> float | None:
    """Time of the checkpoint at path if it is complete and readable, else None."""
    from engine import checkpoint
    try:
        ck = checkpoint.locate(path)
        meta = records.read_meta(ck)
        return float(meta["t"]) if math.isfinite(meta["t"]) and any(ck.iterdir()) else None
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None


def inspect(outdir) -> dict:
    """One row of the suite's table: the outcome of the run in outdir and whether it kept the contract."""
    outdir = Path(outdir)
    row = {"outcome": "no summary", "verdict": "FAIL: no summary.json"}
    s = records.read_summary(outdir)
    if s is None:
        return row
    drift = s.get("conserved", {}).get("relative_drift", {})
    mins = s.get("bounds_min", {})
    row = {"outcome": s["status"], "t_final": s.get("t_final"), "steps": s.get("steps"),
           "rejected": s.get("rejected"), "newton_iterations": s.get("newton_iterations"),
           "wall_time": s.get("wall_time"),
           "max_drift": max((abs(v) for v in drift.values()), default=0.0),
           **{f"min_{k}": v for k, v in mins.items()}, "reason": s.get("reason") or ""}
    finite, where = _outputs_finite(outdir)
    row["output_finite"] = finite
    problems = [] if finite else [f"non-finite output ({where})"]
    if s["status"] == "completed":
        if not mins or not all(v > 0 for v in mins.values()):
            problems.append(f"bounds not kept: {mins}")
        if row["max_drift"] > DRIFT_TOL:
            problems.append(f"conserved totals drift {row['max_drift']:.2e}")
        row["verdict"] = "FAIL: " + "; ".join(problems) if problems else "pass: completed within bounds"
    elif s["status"] == "failed":
        if " at t = " not in row["reason"] and " at x = " not in row["reason"]:
            problems.append("the diagnostic does not say where/when")
        t_ck = _checkpoint_time(s["last_checkpoint"]) if s.get("last_checkpoint") else None
        if t_ck is None:
            problems.append("no readable last checkpoint")
        elif abs(t_ck - s["t_final"]) > 1e-12 * max(1.0, abs(t_ck)):
            problems.append(f"the last checkpoint (t = {t_ck:g}) is not the last good state (t = {s['t_final']:g})")
        row["verdict"] = "FAIL: " + "; ".join(problems) if problems else "pass: stopped with a diagnostic"
    else:
        row["verdict"] = f"FAIL: status {s['status']!r} (crashed or still running)"
    return row


def bench(tier: str, names, overrides, outdir: Path | None, ranks_per_run: int, quiet: bool,
          comm=MPI.COMM_WORLD) -> int:
    from solver.studies import run_members
    cases = load_cases(tier, names, overrides)
    outdir = Path(outdir or Path("output") / "extremes")
    members = [(name, sc) for name, sc, _ in cases]
    rows = run_members(members, outdir, ranks_per_run, comm, quiet, keep_failed=True)
    if comm.rank != 0:
        return 0
    table = []
    for (name, _, t), r in zip(cases, rows):
        table.append({"case": name, "tier": t, **inspect(outdir / name)})
    cols = ["case", "tier", "verdict", "outcome", "t_final", "steps", "rejected", "newton_iterations",
            "wall_time", "max_drift", "min_phi_g", "min_phi_l", "min_phi_s", "output_finite", "reason"]
    outdir.mkdir(parents=True, exist_ok=True)
    with open(outdir / "extremes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(table)
    if not quiet:
        print(f"{'case':28s} {'verdict':32s} {'t_final':>9s} {'steps':>6s} {'rej':>4s} {'wall s':>7s} "
              f"{'drift':>8s} {'min phi':>9s}")
        for r in table:
            m = min((r[k] for k in ("min_phi_g", "min_phi_l", "min_phi_s") if r.get(k) is not None),
                    default=float("nan"))
            print(f"{r['case']:28s} {r['verdict'][:32]:32s} {r.get('t_final') or 0:9.3g} {r.get('steps') or 0:6d} "
                  f"{r.get('rejected') or 0:4d} {r.get('wall_time') or 0:7.1f} {r.get('max_drift') or 0:8.1e} "
                  f"{m:9.2e}")
            if r["outcome"] == "failed":
                print(f"{'':28s}   {r['reason']}")
        print(outdir / "extremes.csv")
    return 0 if all(r["verdict"].startswith("pass") for r in table) else 1

