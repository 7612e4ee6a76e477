"""Peer benchmark (issue 13): the paper's own method against our solver on the 1D cavity scene.

The paper integrates its 1D equations by finite differences in space and MATLAB's ode15s (a
variable-order BDF/NDF with a finite-difference Jacobian it reuses while Newton converges).
The peer here is that method: tests/oracle/fd1d.py (a finite-difference discretisation written
from the printed equations, nothing shared with forms/) integrated by SciPy's BDF (variable
order 1-5, a Jacobian kept across steps and refreshed on slow convergence, like ode15s), the
Jacobian by coloured finite differences. Both start from the scene's seeded perturbation on the
same 1000 nodes (checked), both are compared with the same tight reference (our solver, 4000
cells, tolerance 1e-7) at t = 0.004 (the cavities just formed) and t = 1 on the scene's
metrics (cavity count, mean width, packing phi_s) and L2(phi_s).

"Equal accuracy" is the default preset's criterion (README "Presets"): count exact, packing
within 1e-3 and width within 3 % at both times. The ratio printed is the peer's cheapest wall
time that meets it over ours that meets it, both on one rank of this machine.

    run/env python3 bench/cavity_peer.py [--tols 1e-3 1e-4 1e-5] [--reference DIR] [--output DIR]

Writes peer.csv (one row per run and time) and peer.json (the table, the ratio) to --output
(default out/cavity-peer); --reference reuses a reference run directory (else it is run, ~75 s).
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from analysis.snapshot import Snapshot          # noqa: E402
from engine import fields, records, scene as scenes   # noqa: E402
from engine.initial import perturbation        # noqa: E402
from forms.models import MODELS                 # noqa: E402
from oracle import fd1d                         # noqa: E402
from solver.bench import REFERENCE, metric_errors   # noqa: E402
from solver.run import run                      # noqa: E402

TIMES = (0.004, 1.0)
#: our solver's variants: (name, --set list)
OURS = [("ours default", "cavity", []), ("ours fresh Jacobian", "cavity", ["solver.jacobian=fresh"]),
        ("ours fast", "cavity", ["preset=fast"]), ("ours damage eliminated", "cavity-local", [])]


def meets(errors: list[dict]) -> bool:
    """The default preset's accuracy criterion at every compared time."""
    return all(e["cavities_error"] == 0 and e["packing_phi_s_error"] < 1e-3 and
               e["cavity_width_mean_rel_error"] < 0.03 for e in errors)


def reference(sc_sets, out: Path, given: Path | None) -> Path:
    if given:
        return given
    ref = out / "reference"
    if not (ref / "summary.json").exists() or records.read_summary(ref).get("status") != "completed":
        run(scenes.load("cavity", sc_sets + REFERENCE), str(ref), quiet=True, comm=MPI.COMM_SELF)
    return ref


def at(series_dir: Path, name: str, t: float):
    times, x, v = fields.read(series_dir, name)
    i = int(np.argmin(np.abs(times - t)))
    return x, v[i]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5],
                    help="the peer's rtol (atol = rtol / 10)")
    ap.add_argument("--peer-cells", type=int, nargs="+", default=[1000, 2000],
                    help="the peer's grids (nodes of the periodic interval)")
    ap.add_argument("--reference", type=Path, default=None)
    ap.add_argument("--output", type=Path, default=ROOT / "out/cavity-peer")
    args = ap.parse_args(argv)
    if MPI.COMM_WORLD.size > 1:
        raise SystemExit("cavity_peer: a one-rank comparison; run it without mpirun")
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    times_set = ["time.output_times=[" + ", ".join(repr(t) for t in TIMES) + "]"]
    sc = scenes.load("cavity", times_set)
    model = MODELS[sc.model]
    ref = reference(times_set, out, args.reference)
    ref_metrics = {t: min(records.read_summary(ref)["metrics"], key=lambda m: abs(m["t"] - t)) for t in TIMES}

    def errors_of(metrics_at, profile_at):
        rows = []
        for t in TIMES:
            e = metric_errors(model, metrics_at(t), ref_metrics[t])
            xr, vr = at(ref, "phi_s", t)
            x, v = profile_at(t)
            e["L2_phi_s"] = float(np.sqrt(np.trapezoid((np.interp(xr, x, v, period=1.0) - vr) ** 2, xr)))
            e["t"] = t
            rows.append(e)
        return rows

    table = []
    for name, scene_name, sets in OURS:
        member = scenes.load(scene_name, times_set + sets)
        d = out / name.replace(" ", "-")
        t0 = time.perf_counter()
        run(member, str(d), quiet=True, comm=MPI.COMM_SELF)
        wall = time.perf_counter() - t0
        s = records.read_summary(d)
        errs = errors_of(lambda t: min(s["metrics"], key=lambda m: abs(m["t"] - t)),
                         lambda t: at(d, "phi_s", t))
        table.append({"method": name, "wall": wall, "loop": s["loop_time"], "steps": s["steps"],
                      "newton": s["newton_iterations"], "jacobians": s["jacobian_assemblies"],
                      "factorisations": s["factorisations"], "errors": errs, "meets": meets(errs)})

    p = sc.parameters
    eta = perturbation(sc.initial, [sc.mesh["domain"]], MPI.COMM_SELF, (True,))
    initial = {"phi_g": lambda x: p["S0"] * p["phi0"] + eta(np.vstack([x, 0 * x, 0 * x])),
               "phi": p["phi0"] - abs(p["phi_star"])}
    x0, g0 = at(out / "ours-default", "phi_g", 0.0)
    if np.abs(initial["phi_g"](x0) - g0).max() > 1e-13:
        raise SystemExit("cavity_peer: the peer's initial state is not the scene's")
    for n, tol in [(n, tol) for n in args.peer_cells for tol in args.tols]:
        t0 = time.perf_counter()
        try:
            res = fd1d.three_phase(p, initial, n, TIMES[-1], list(TIMES), rtol=tol, atol=tol / 10)
        except (RuntimeError, ValueError, FloatingPointError) as e:   # SciPy's BDF gave up
            print(f"peer {n} rtol {tol:g}: failed after {time.perf_counter() - t0:.1f} s ({e})")
            table.append({"method": f"peer FD {n} + BDF rtol {tol:g}", "wall": time.perf_counter() - t0,
                          "failed": str(e), "errors": [], "meets": False})
            continue
        wall = time.perf_counter() - t0

        def snap(t, res=res):
            i = int(np.argmin(np.abs(res["t"] - t)))
            vals = {k: res[k][i] for k in ("phi_g", "phi_s", "d", "sigma_xx")}
            return Snapshot(x=res["x"][:, None], values=vals, cells=None, domain=[[0.0, 1.0]], periodic=[True])
        errs = errors_of(lambda t: model.metrics(snap(t), sc),
                         lambda t, res=res: (res["x"], res["phi_s"][int(np.argmin(np.abs(res["t"] - t)))]))
        table.append({"method": f"peer FD {n} + BDF rtol {tol:g}", "wall": wall, "loop": wall, "steps": None,
                      "newton": None, "jacobians": res["njev"], "factorisations": res["nlu"],
                      "rhs_evaluations": res["nfev"], "errors": errs, "meets": meets(errs)})

    with open(out / "peer.csv", "w", newline="") as fh:
        cols = ["method", "t", "wall", "loop", "steps", "newton", "jacobians", "factorisations",
                "cavities_error", "cavity_width_mean_rel_error", "packing_phi_s_error", "L2_phi_s", "meets"]
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for row in table:
            for e in row["errors"]:
                w.writerow({**row, **e})
    ours = [r for r in table if r["method"].startswith("ours") and r["meets"]]
    peers = [r for r in table if r["method"].startswith("peer") and r["meets"]]
    ratio = min(r["wall"] for r in peers) / min(r["wall"] for r in ours) if ours and peers else None
    print(f"{'method':28s} {'wall':>7s} {'jac':>6s} {'LU':>6s}   t = 0.004: count width packing L2 | t = 1")
    for row in table:
        if row.get("failed"):
            print(f"{row['method']:28s} {row['wall']:6.1f}s  failed: {row['failed']}")
            continue
        cells = " | ".join(f"{e['cavities_error']:+d} {100 * e['cavity_width_mean_rel_error']:4.1f}% "
                           f"{e['packing_phi_s_error']:.1e} {e['L2_phi_s']:.1e}" for e in row["errors"])
        print(f"{row['method']:28s} {row['wall']:6.1f}s {row['jacobians']:6d} {row['factorisations']:6d}   "
              f"{cells}  {'meets' if row['meets'] else '-'}")
    print(f"ratio at equal accuracy (peer / ours, wall): {ratio:.2f}" if ratio else
          "ratio at equal accuracy: not defined (a side never met the criterion)")
    (out / "peer.json").write_text(json.dumps({"table": table, "ratio": ratio, "reference": str(ref)},
                                              indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
