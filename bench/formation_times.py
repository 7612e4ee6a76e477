"""Formation times of a cavity-size study's members against each seed's amplitude in the box's
unstable modes (analysis.modes): does t_f = C - ln(A)/s hold, and with the LSA's s?

For each member (DIR/D=x/seed=NNN of `solver study cavity-size --scene cavity-2d`): its seeded
perturbation (engine.initial, from the member's stored scene), its amplitudes in the wave vectors
of the box inside the LSA's unstable band (the plane wave on the box's base state,
solver.studies.lsa_of_scene), A their largest, and the first output with a cavity (the time it
forms lies in (previous output, that output]). Per D the least-squares s of t_f against ln A,
beside the LSA's s at those wave numbers. Members without a cavity are listed, not fitted.

    run/env python3 bench/formation_times.py STUDY_DIR [MEMBER_DIR ...] [--output CSV]

A MEMBER_DIR (a run's directory, e.g. a member continued by --restart to a later t_end) replaces
the study's member of the same D and seed.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from analysis.modes import formation_fit, mode_amplitudes, unstable_waves  # noqa: E402
from engine import initial as initials  # noqa: E402
from engine import scene as scenes  # noqa: E402
from solver.studies import lsa_of_scene  # noqa: E402


def member(path: Path) -> dict:
    s = json.loads((path / "summary.json").read_text())
    sc = scenes.validate(scenes.from_resolved(json.loads((path / "scene.json").read_text())), str(path))
    box = sc.mesh["domain"]
    lengths = [hi - lo for lo, hi in box]
    st = lsa_of_scene(sc, sc.parameters["D"])
    waves = unstable_waves(lengths, st.band) if st.band else []
    eta = initials.perturbation(sc.initial, box, MPI.COMM_SELF, [True] * len(box))
    amps = mode_amplitudes(lambda X: eta(np.vstack([X, np.zeros((3 - len(box), X.shape[1]))])), lengths, waves)
    ks = [2 * np.pi * np.linalg.norm(np.asarray(w) / lengths) for w in waves]
    ms = [m for m in s.get("metrics") or [] if m["t"] > 0]
    i = next((j for j, m in enumerate(ms) if m.get("cavities", 0) > 0), None)
    return {"member": f"D={sc.parameters['D']:g}/seed={sc.initial['seed']:03d}", "path": str(path),
            "D": sc.parameters["D"], "seed": sc.initial["seed"],
            "status": s["status"], "waves": waves, "amplitudes": amps.tolist(),
            "A": float(amps.max()) if amps.size else 0.0,
            "s_lsa": float(np.max(np.interp(ks, st.k, st.s))) if ks else float("nan"),
            "t_f": ms[i]["t"] if i is not None else float("nan"),
            "t_before": ms[i - 1]["t"] if i else float("nan"), "t_last": ms[-1]["t"] if ms else 0.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", type=Path, nargs="+", metavar="DIR", help="a study directory or a member's run directory")
    ap.add_argument("--output", type=Path, help="CSV of the members (default FIRST_DIR/formation_times.csv)")
    a = ap.parse_args(argv)
    found = {}
    for d in a.paths:
        dirs = [d] if (d / "summary.json").exists() else sorted(d.glob("D=*/seed=*"))
        for p in dirs:
            if (p / "summary.json").exists():
                r = member(p)
                found[r["member"]] = r
    rows = sorted(found.values(), key=lambda r: (r["D"], r["seed"]))
    if not rows:
        print(f"{', '.join(map(str, a.paths))}: no members (D=*/seed=*/summary.json)", file=sys.stderr)
        return 2
    print(f"{'member':18s} {'A (largest unstable mode)':>26s} {'t_f':>9s}  modes")
    for r in rows:
        t = f"{r['t_f']:.4g}" if np.isfinite(r["t_f"]) else f"> {r['t_last']:.3g}"
        print(f"{r['member']:18s} {r['A']:26.3e} {t:>9s}  " + ", ".join(f"{w}: {x:.2e}" for w, x in zip(r["waves"], r["amplitudes"])))
    for D in sorted({r["D"] for r in rows}):
        fit = [r for r in rows if r["D"] == D and np.isfinite(r["t_f"]) and r["A"] > 0]
        if len(fit) >= 3:
            s, C, rms = formation_fit([r["t_f"] for r in fit], [r["A"] for r in fit])
            print(f"D = {D:g}: {len(fit)} members: t_f = {C:.4g} - ln(A)/s with s = {s:.1f} (LSA {fit[0]['s_lsa']:.1f}), "
                  f"rms {rms:.2g}; corr(t_f, ln A) = {np.corrcoef([r['t_f'] for r in fit], np.log([r['A'] for r in fit]))[0, 1]:.3f}")
    out = a.output or a.paths[0] / "formation_times.csv"
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["member", "D", "seed", "status", "A", "t_f", "t_before", "s_lsa", "waves", "amplitudes", "path"])
        for r in rows:
            w.writerow([r["member"], r["D"], r["seed"], r["status"], f"{r['A']:.6e}", r["t_f"], r["t_before"],
                        f"{r['s_lsa']:.3f}", ";".join(str(w).replace(" ", "") for w in r["waves"]),
                        " ".join(f"{x:.4e}" for x in r["amplitudes"]), r["path"]])
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
