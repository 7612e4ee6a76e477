"""Linear-solver benchmark of the deforming skeleton (issue 11): the inlet-2d scene on three
meshes, 1 and 2 ranks, each solver configuration over the same early stretch of the run (the
compaction at the inlet, before the cavity), wall time, steps, Newton iterations and Krylov
iterations per Newton iteration.

    run/env python bench/poromech_solvers.py [--cells 8 16 32] [--ranks 1 2] [--t-end 0.01]
        [--configs direct fs-lu fs-gamg] [--out /var/tmp/poromech-solvers]

Configurations (solver.linear and PETSc options as a user would set them; each sets what it
needs over the scene's own [solver.petsc]):
  direct      Newton + LU of the whole Jacobian (MUMPS)
  lagged-lu   GMRES preconditioned by the LU of an earlier Jacobian, refreshed every 3rd
              Newton iteration (-snes_lag_preconditioner 3, persisting over steps)
  lagged-step the same, with a fresh LU at the first Newton iteration of every step (the
              factorisation does not persist across steps and step retries)
  schur-gamg  solver.linear = fieldsplit, the model's split: Schur complement of mech (u_s) by
              one GAMG V-cycle with the rigid-body near-nullspace, the rest (phi, nu_l, mu_l, d)
              preconditioned by the selfp approximation of the Schur complement, LU
  schur-lu    the same with LU on mech
Prints a Markdown table; the runs' summaries stay in --out.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CONFIGS = {
    "direct": ["solver.linear=direct", "solver.petsc.ksp_type=preonly", "solver.petsc.snes_lag_preconditioner=1"],
    "lagged-lu": ["solver.linear=direct", "solver.petsc.ksp_type=gmres", "solver.petsc.ksp_rtol=1e-10",
                  "solver.petsc.ksp_max_it=100", "solver.petsc.snes_lag_preconditioner=3",
                  "solver.petsc.snes_lag_preconditioner_persists=true"],
    "lagged-step": ["solver.linear=direct", "solver.petsc.ksp_type=gmres", "solver.petsc.ksp_rtol=1e-10",
                    "solver.petsc.ksp_max_it=100", "solver.petsc.snes_lag_preconditioner=3",
                    "solver.petsc.snes_lag_preconditioner_persists=false"],
    "schur-gamg": ["solver.linear=fieldsplit", "solver.petsc.ksp_rtol=1e-11", "solver.petsc.ksp_max_it=200",
                   "solver.petsc.snes_lag_preconditioner=1"],
    "schur-lu": ["solver.linear=fieldsplit", "solver.petsc.ksp_rtol=1e-11", "solver.petsc.ksp_max_it=200",
                 "solver.petsc.snes_lag_preconditioner=1", "solver.petsc.fieldsplit_mech_pc_type=lu"],
}


def run_one(cells, ranks, config, t_end, out, extra):
    d = os.path.join(out, f"{config}-{cells}-r{ranks}")
    cmd = [sys.executable, "-m", "solver", "run", "inlet-2d", "--output", d, "--quiet",
           "--set", f"mesh.cells=[{cells}, {cells}]", "--set", f"time.t_end={t_end}",
           "--set", "time.outputs=1", "--set", "checkpoint.every_steps=100000",
           "--set", "checkpoint.every_seconds=1e9"]
    for s in CONFIGS[config] + extra:
        cmd += ["--set", s]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), "--oversubscribe"] + cmd
    t0 = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t0
    try:
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
    except OSError:
        return {"status": "no summary", "wall": wall, "error": proc.stderr[-400:]}
    return {"status": s["status"], "wall": wall, "loop": s.get("loop_time"), "steps": s["steps"],
            "rejected": s["rejected"], "newton": s["newton_iterations"],
            "krylov": s["linear_iterations"], "unknowns": s.get("unknowns"),
            "reason": s.get("reason")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--t-end", type=float, default=0.01)
    ap.add_argument("--out", default="/var/tmp/poromech-solvers")
    ap.add_argument("--set", action="append", default=[], help="further scene settings")
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    print("| cells | ranks | config | status | loop s | steps (rej.) | Newton | Krylov/Newton |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for cells in a.cells:
        for ranks in a.ranks:
            for config in a.configs:
                r = run_one(cells, ranks, config, a.t_end, a.out, a.set)
                rows.append({"cells": cells, "ranks": ranks, "config": config, **r})
                if r["status"] == "no summary":
                    print(f"| {cells}^2 | {ranks} | {config} | failed to start | | | | |", flush=True)
                    continue
                kpn = r["krylov"] / max(r["newton"], 1)
                print(f"| {cells}^2 | {ranks} | {config} | {r['status']} | {r['loop']:.1f} | "
                      f"{r['steps']} ({r['rejected']}) | {r['newton']} | {kpn:.1f} |", flush=True)
    with open(os.path.join(a.out, "results.json"), "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
