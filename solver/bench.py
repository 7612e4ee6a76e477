"""python -m solver bench accuracy: work-precision of a scene against a fine, tight reference.

Every variant is the same scene and seed (the perturbation lives on its own grid, so it does
not change with the mesh) with other cells / time tolerance / BDF order. Errors at chosen
times: L2 differences of phi_g and phi_s (the variant's profile interpolated on the reference
nodes) and the errors of the metrics users read (cavity count, mean width, packing phi_s);
cost: wall time and counts. Runs go through solver.studies.run_members (one per rank at a
time, resumable).
"""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from engine import fields, records, scene as scenes
from forms.models import MODELS
from solver.studies import run_members

#: the reference takes a fresh Jacobian every Newton iteration whatever the scene's default: the kept
#: factorisation's linear contraction stops Newton just inside its tolerance, and on 4000 cells at
#: tol 1e-7 the cavity scene's modified Newton has every first step rejected (dt -> 6e-26)
REFERENCE = ["mesh.cells=4000", "solver.rtol=1e-7", "solver.atol=1e-7", "solver.jacobian=fresh"]
#: (cells, time tolerance, BDF order, element degree)
VARIANTS = [(c, tol, 2, 1) for c in (250, 500, 1000, 2000) for tol in (1e-3, 1e-4, 1e-5)] + \
           [(1000, 1e-4, 1, 1), (1000, 1e-4, 3, 1), (250, 1e-5, 2, 2), (500, 1e-5, 2, 2)]


def _profile_at(outdir, name, t):
    times, x, v = fields.read(outdir, name)
    i = int(np.argmin(np.abs(times - t)))
    if abs(times[i] - t) > 1e-9 * max(t, 1.0):
        raise ValueError(f"{outdir} has no output at t = {t}")
    return x, v[i]


def _metrics_at(outdir, t):
    s = records.read_summary(outdir)
    return min(s["metrics"], key=lambda m: abs(m["t"] - t)), s


def metric_errors(model, m: dict, ref: dict) -> dict:
    """Errors of the model's compared metrics against the reference: counts as differences,
    "relative" as |m - ref|/ref, "absolute" as |m - ref|."""
    row = {}
    for name, kind in model.compared_metrics:
        v, r = m.get(name, np.nan), ref.get(name, np.nan)
        if kind == "count":
            row[name] = m.get(name)
            row[f"{name}_error"] = m.get(name, 0) - ref.get(name, 0)
        elif kind == "relative":
            row[f"{name}_rel_error"] = abs(v - r) / r if r else abs(v)
        else:
            row[f"{name}_error"] = abs(v - r)
    return row


def accuracy(scene_name: str, times, overrides, outdir: Path | None, ranks_per_run: int, quiet: bool,
             comm=MPI.COMM_WORLD) -> int:
    outdir = Path(outdir or Path("output") / f"bench-accuracy-{scene_name}")
    out_times = "time.output_times=[" + ", ".join(repr(float(t)) for t in times) + "]"
    base = list(overrides) + [out_times]
    members = [("reference", scenes.load(scene_name, base + REFERENCE))]
    for cells, tol, order, degree in VARIANTS:
        members.append((f"cells={cells}_tol={tol:g}_bdf{order}" + (f"_P{degree}" if degree > 1 else ""),
                        scenes.load(scene_name, base + [f"mesh.cells={cells}", f"solver.rtol={tol}",
                                                        f"solver.atol={tol}", f"solver.order={order}",
                                                        f"mesh.degree={degree}"])))
    model = MODELS[members[0][1].model]
    rows = {r["member"]: r for r in run_members(members, outdir, ranks_per_run, comm, quiet)}
    if comm.rank != 0:
        return 0
    ref_status = rows.get("reference", {}).get("status", "not run")
    if ref_status != "completed":      # every error is against it: no table without it
        print(f"bench accuracy: the reference run did not complete ({ref_status}); no table written. "
              f"Re-running the same command resumes it from {outdir / 'reference'}", file=sys.stderr)
        return 1
    ref_dir = outdir / "reference"
    table = []
    for name, sc in members:
        if rows.get(name, {}).get("status") != "completed":     # failed, interrupted or not reached
            continue
        for t in times:
            row = {"variant": name, "cells": sc.mesh["cells"], "degree": sc.mesh["degree"],
                   "tol": sc.solver["rtol"], "bdf_order": sc.solver["order"], "t": t}
            for f in model.compared_fields:
                xr, vr = _profile_at(ref_dir, f, t)
                x, v = _profile_at(outdir / name, f, t)
                row[f"L2_{f}"] = float(np.sqrt(np.trapezoid((np.interp(xr, x, v) - vr) ** 2, xr)))
            mr, _ = _metrics_at(ref_dir, t)
            m, s = _metrics_at(outdir / name, t)
            row.update(metric_errors(model, m, mr))
            for k in ("wall_time", "steps", "rejected", "snes_failures", "newton_iterations", "linear_iterations",
                      "residual_assemblies", "jacobian_assemblies", "factorisations"):
                row[k] = s.get(k)
            table.append(row)
    outdir.mkdir(parents=True, exist_ok=True)
    with open(outdir / "work_precision.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    from solver import plot
    png = plot.work_precision(outdir, table, times, model.compared_fields[-1])
    if not quiet:
        for row in table:
            if row["variant"] == "reference":
                continue
            errs = "  ".join(f"L2({f}) {row[f'L2_{f}']:.2e}" for f in model.compared_fields)
            for name, kind in model.compared_metrics:
                e = row[f"{name}_{'rel_' if kind == 'relative' else ''}error"]
                errs += f"  {name} {e:+d}" if kind == "count" else \
                    f"  {name} {100 * e:5.1f} %" if kind == "relative" else f"  {name} {e:.1e}"
            print(f"{row['variant']:>28s} t = {row['t']:<6g} {errs}  wall {row['wall_time']:6.1f} s "
                  f"steps {row['steps']}")
        print(f"{outdir / 'work_precision.csv'}\n{png}")
    return 0
