"""Mandel's problem: the mandel-2d scene against the classical series, as a figure and a table
of errors, on a list of meshes (the discretisation error of the pressure, and the settlement).

    run/env python bench/mandel.py [--cells 20 40] [--out /var/tmp/mandel] [--figure docs/figures/mandel-2d.png]

Each mesh is nx x 5 cells of the quarter 1 x 0.25 (the solution does not depend on y); the
series is tests/oracle/mandel.py with the moduli of the free energy (tests/test_mandel.oracle).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from engine import records, scene  # noqa: E402
from test_mandel import oracle      # noqa: E402  the series with the free energy's moduli

TIMES = [0.005, 0.02, 0.05, 0.13, 0.3, 0.6, 1.0, 2.0]


def read(outdir):
    with h5py.File(f"{outdir}/fields.h5", "r") as f:
        x = f["Mesh/mesh/geometry"][:, :2]
        data = {name: {float(k.replace("_", ".")): f[f"Function/{name}"][k][:, 0] for k in f[f"Function/{name}"]}
                for name in ("mu_l", "X_1")}
    return x, data


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[20, 40])
    ap.add_argument("--out", default="/var/tmp/mandel")
    ap.add_argument("--figure", default=str(ROOT / "docs/figures/mandel-2d.png"))
    args = ap.parse_args(argv)
    sets = [f"time.output_times={TIMES}", f"time.t_end={TIMES[-1]}"]
    rows, runs = [], {}
    for n in args.cells:
        out = Path(args.out) / f"{n}x5"
        cli = [a for s in sets + [f"mesh.cells=[{n}, 5]"] for a in ("--set", s)]
        subprocess.run([sys.executable, "-m", "solver", "run", "mandel-2d", "--output", str(out), "--quiet", *cli],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        sc = scene.load("mandel-2d", sets + [f"mesh.cells=[{n}, 5]"])
        m, s = oracle(sc), records.read_summary(out)
        x, data = read(out)
        p0, b = m.F / (2 * m.a), sc.mesh["domain"][1][1]
        top = np.isclose(x[:, 1], b)
        errs, serrs = [], []
        for t in TIMES:
            key = min(data["mu_l"], key=lambda k: abs(k - t))
            errs.append(np.abs(data["mu_l"][key] - m.pressure(x[:, 0], [t])[0]).max() / p0)
            strain = np.mean(x[top, 1] - data["X_1"][key][top]) / b
            serrs.append(abs(strain / m.strain_yy([t])[0] - 1))
        rows.append((n, s["steps"], s["newton_iterations"], s["wall_time"], errs, serrs))
        runs[n] = (x, data, m, p0)
    print("| mesh (Q3/Q2) | steps | Newton | wall | " + " | ".join(f"t = {t}" for t in TIMES) + " |")
    print("|---" * (4 + len(TIMES)) + "|")
    for n, steps, newton, wall, errs, serrs in rows:
        print(f"| {n} x 5 | {steps} | {newton} | {wall:.1f} s | " + " | ".join(f"{e:.1e}" for e in errs) + " |")
    print("(max |p - series| / p0 at the nodes; settlement's relative error: "
          + ", ".join(f"{max(r[5]):.1e}" for r in rows) + ")")
    plot(runs[args.cells[-1]], args.figure)


def plot(run, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x, data, m, p0 = run
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    line = x[:, 1] == x[:, 1].min()
    xs = np.linspace(0, m.a, 400)
    order = np.argsort(x[line, 0])
    for t in TIMES:
        key = min(data["mu_l"], key=lambda k: abs(k - t))
        h = ax.plot(x[line, 0][order], data["mu_l"][key][line][order] / p0, "o", ms=3)
        ax.plot(xs, m.pressure(xs, [t])[0] / p0, "-", color=h[0].get_color(), lw=1, label=f"t = {t}")
    ax.set_xlabel("x / a")
    ax.set_ylabel("p / p0")
    ax.legend(fontsize=7)
    ax.set_title("pore pressure (dots: mandel-2d, lines: series)")
    ts = np.geomspace(1e-3, 3, 300)
    bx.semilogx(ts, m.pressure([0.0], ts)[:, 0] / p0, "-", lw=1, label="series")
    middle = np.argmin(np.hypot(x[:, 0], x[:, 1]))
    tt = sorted(k for k in data["mu_l"] if k > 0)
    bx.semilogx(tt, [data["mu_l"][k][middle] / p0 for k in tt], "o", label="mandel-2d")
    bx.axhline(1.0, color="grey", lw=0.5)
    bx.set_xlabel("t")
    bx.set_ylabel("p(0, t) / p0")
    bx.set_title("the middle: Mandel-Cryer rise, then drainage")
    bx.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
