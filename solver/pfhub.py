"""python -m solver study pfhub: PFHub benchmark 1 converged and compared with other codes.

Runs pfhub-1a or pfhub-1b at several meshes (one time tolerance) and several time tolerances (one
mesh), each to t_end, one run per rank at a time (resumable: finished members are kept), and
writes pfhub_<variant>.csv (F at the check times per member, wall time and counts),
pfhub_<variant>.json and pfhub_<variant>.png (our curves over the uploads of other codes,
analysis.pfhub; docs/pfhub/SOURCES.md says where they come from)."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from mpi4py import MPI

from analysis import pfhub
from engine import records
from engine import scene as scenes
from solver.studies import run_members

CHECK_TIMES = (1e2, 1e3, 1e4, 1e5, 1e6)


def members(variant: str, cells, tols, t_end: float, overrides) -> list:
    """(name, scene): every mesh at the first tolerance, every further tolerance on the middle mesh."""
    scene = f"pfhub-{variant}"
    outs = "time.output_times=[" + ", ".join(repr(t) for t in CHECK_TIMES if t < t_end) + f", {t_end!r}]"
    base = list(overrides) + [f"time.t_end={t_end!r}", outs, "time.steady_tol=0.0"]

    def load(c, tol):
        return (f"cells={c}_tol={tol:g}", scenes.load(scene, base + [f"mesh.cells=[{c}, {c}]", f"solver.rtol={tol!r}",
                                                                      f"solver.atol={tol!r}"]))
    out = [load(c, tols[0]) for c in cells]
    mid = cells[len(cells) // 2]
    return out + [load(mid, tol) for tol in tols[1:]]


def study(variant: str, cells, tols, t_end: float, overrides, outdir: Path | None, ranks_per_run: int,
          quiet: bool, comm=MPI.COMM_WORLD) -> int:
    outdir = Path(outdir or Path("output") / f"pfhub-{variant}-convergence")
    ms = members(variant, cells, tols, t_end, overrides)
    rows = run_members(ms, outdir, ranks_per_run, comm, quiet)
    code = 0 if all(r["status"].startswith("completed") for r in rows) else 1
    if comm.rank != 0:
        return code
    times = [t for t in CHECK_TIMES if t <= t_end]
    spread = pfhub.spread(variant, times)
    table = []
    curves = {}
    for (name, sc), r in zip(ms, rows):
        s = records.read_summary(Path(outdir) / name) or {}
        E = np.array(s.get("free_energy", [[0.0, np.nan]]), dtype=float)
        curves[name] = E
        row = {"member": name, "cells": sc.mesh["cells"][0], "h": 200.0 / sc.mesh["cells"][0],
               "tol": sc.solver["rtol"], "status": s.get("status"), "wall_time": s.get("wall_time"),
               "steps": s.get("steps"), "rejected": s.get("rejected"),
               "newton_iterations": s.get("newton_iterations"), "linear_iterations": s.get("linear_iterations")}
        for t in times:
            row[f"F({t:g})"] = pfhub.at(t, E[:, 0], E[:, 1])
        table.append(row)
    with open(outdir / f"pfhub_{variant}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    (outdir / f"pfhub_{variant}.json").write_text(json.dumps(records.clean({
        "variant": variant, "check_times": times, "members": table,
        "uploads_spread": {k: list(np.atleast_1d(v)) for k, v in spread.items()},
        "note": "F(t) interpolated in log t between accepted steps; uploads: docs/pfhub/SOURCES.md"}), indent=1))
    png = plot(variant, curves, outdir / f"pfhub_{variant}.png")
    if not quiet:
        print(f"{'member':>20s} " + " ".join(f"{'F(' + f'{t:g}' + ')':>12s}" for t in times) + "   wall   steps")
        for row in table:
            print(f"{row['member']:>20s} " + " ".join(f"{row[f'F({t:g})']:12.4f}" for t in times)
                  + f" {row['wall_time'] or 0:6.1f} {row['steps']}")
        print(f"{'uploads min':>20s} " + " ".join(f"{v:12.4f}" for v in spread["min"]))
        print(f"{'uploads max':>20s} " + " ".join(f"{v:12.4f}" for v in spread["max"]))
        print(f"{outdir / f'pfhub_{variant}.csv'}\n{png}")
    return code


def plot(variant: str, curves: dict, png: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for name, (t, F) in pfhub.uploads(variant).items():
        pos = t > 0
        ax.loglog(t[pos], F[pos], color="0.6", lw=0.9)
        ax.annotate(name, (t[pos][-1], F[pos][-1]), fontsize=6, color="0.4")
    for j, (name, E) in enumerate(curves.items()):
        pos = E[:, 0] > 0
        ax.loglog(E[pos, 0], E[pos, 1], lw=1.5, label=f"ours, {name}", color=plt.get_cmap("tab10")(j))
    ax.set_xlabel("t"), ax.set_ylabel("free energy F")
    ax.set_title(f"PFHub benchmark {variant}: ours (colour) and the uploads of other codes (grey)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return png
