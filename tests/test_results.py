"""Results pinned: the scenes' headline numbers (README "What the scenes give") within the
spread the work-precision study measured, and the onset of cavities bracketed close to the
critical D of the linear stability analysis.

Spreads (docs/figures/work_precision_cavity.csv, work_precision_gas_liquid.csv; 4000-cell,
tol 1e-7 references): at t = 1 every cavity variant with >= 500 cells has the exact count (7),
the mean width within 3.0 % of the reference (default preset 2.4 %) and the packing phi_s within
4e-4 (default 1.9e-5); the gas-liquid presets have the exact domain counts at t = 0.01 and 1.
The tolerances below are these spreads: widths +- 3.5 %, packing +- 1e-3, counts exact.

Onset (cavity scene, S0 = 0.55): the hand-derived dispersion relation (tests/oracle/lsa_closed.py)
puts the threshold at this S0 at D = 1.0030 for the derived potentials (the critical D = 0.975
of the phase plane is the minimum over S0, at S0 = 0.587) and at D = 1.6066 with the printed
Pi_l: D = 1.0 is stable, D = 1.1 unstable (s* = 19.8, k* = 23.6); as printed, 1.6 stable and
1.7 unstable (s* = 84, k* = 23.1). The runs bracket it the same way: no
cavity by t = 1 below, one cavity (all the free gas, width 0.22-0.24) above. The onset runs use
the fast preset (500 cells, tol 1e-3; the same outcome as the default preset, which takes 2-3
times longer: D = 1.1 one cavity of width 0.222 against 0.224, as-printed D = 1.7 0.236 both).

Run time about 45 s of solver time (two runs at a time): marked slow.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, serial_only, summary
from oracle import lsa_closed as C

pytestmark = [serial_only, pytest.mark.slow]

PRINTED = ["--set", 'potentials="as-printed"']
FAST = ["--preset", "fast"]
RUNS = {
    "cavity": ["cavity"],
    "cavity-as-printed": ["cavity", *PRINTED],
    "cavity-local": ["cavity-local"],
    "D1.0": ["cavity", *FAST, "--set", "D=1.0"],
    "D1.1": ["cavity", *FAST, "--set", "D=1.1"],
    "printed-D1.6": ["cavity", *FAST, *PRINTED, "--set", "D=1.6"],
    "printed-D1.7": ["cavity", *FAST, *PRINTED, "--set", "D=1.7"],
    "gas-liquid": ["gas-liquid"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every run of RUNS through the CLI on one rank, two at a time (one per core)."""
    base = tmp_path_factory.mktemp("results")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    todo = list(RUNS.items())
    active = []
    while todo or active:
        while todo and len(active) < 2:
            name, args = todo.pop(0)
            cmd = [sys.executable, "-m", "solver", "run", *args, "--quiet", "--output", str(base / name)]
            active.append((name, subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                                  stderr=subprocess.STDOUT, text=True)))
        name, p = active.pop(0)
        out, _ = p.communicate(timeout=600)
        assert p.returncode == 0, f"{name}: exit {p.returncode}\n{out}"
    return base


def final(runs, name):
    s = summary(runs / name)
    assert s["status"] == "completed" and s["t_final"] == pytest.approx(1.0)
    return s["metrics"][-1], s


def _the_cavity_numbers(runs, name):
    """README: 7 cavities at t = 1, mean width 0.026, packing phi_s 0.694 (measured 0.0256, 0.6940);
    the formation stage: 9 cavities by t = 0.001, 8 from t = 0.004 (the reference's 8 at 0.004);
    d = 1 in the cavities. Returns the summary."""
    m, s = final(runs, name)
    print(f"{name}: {m['cavities']} cavities, width {m['cavity_width_mean']:.4f}, packing {m['packing_phi_s']:.4f}, "
          f"{s['steps']} steps, {s['factorisations']} factorisations")
    assert m["cavities"] == 7
    assert m["cavity_width_mean"] == pytest.approx(0.0256, rel=0.035)
    assert m["packing_phi_s"] == pytest.approx(0.6940, abs=1e-3)
    by_t = {round(r["t"], 6): r for r in s["metrics"]}
    assert by_t[0.001]["cavities"] == 9 and by_t[0.004]["cavities"] == 8
    assert m["d_max"] > 0.99
    return s


def test_default_cavity_run(runs):
    _the_cavity_numbers(runs, "cavity")


def test_damage_eliminated_gives_the_cavity_results(runs):
    """Scene cavity-local (d the local minimiser, no Lambda_d; README "Newton work per step", fourth
    lever): the default cavity run's numbers within the same spread, with fewer factorisations."""
    s = _the_cavity_numbers(runs, "cavity-local")
    assert s["factorisations"] < summary(runs / "cavity")["factorisations"]


def test_as_printed_cavity_run(runs):
    """README: with potentials = "as-printed", 6 cavities of width 0.031, packing 0.703 at t = 1."""
    m, _ = final(runs, "cavity-as-printed")
    print(f"as-printed: {m['cavities']} cavities, width {m['cavity_width_mean']:.4f}, packing {m['packing_phi_s']:.4f}")
    assert m["cavities"] == 6
    assert m["cavity_width_mean"] == pytest.approx(0.0308, rel=0.035)
    assert m["packing_phi_s"] == pytest.approx(0.7031, abs=1e-3)


@pytest.mark.parametrize("potentials,stable,unstable", [("derived", "D1.0", "D1.1"),
                                                        ("as-printed", "printed-D1.6", "printed-D1.7")])
def test_onset_bracketed_at_the_critical_D(runs, potentials, stable, unstable):
    for name, expect in ((stable, False), (unstable, True)):
        D = float(name.split("D")[-1])
        c = C.coefficients({**C.CAVITY, "D": D}, potentials)
        assert C.unstable_by_printed_condition(c) == expect, (name, c)   # the closed form says so too
    m0, s0 = final(runs, stable)
    assert all(r["cavities"] == 0 for r in s0["metrics"])
    assert m0["d_max"] < 1e-6 and m0["phi_g_max"] - m0["phi_g_min"] < 3e-3   # the noise decayed (0.02 at t = 0)
    m1, s1 = final(runs, unstable)
    print(f"{potentials}: {stable}: none; {unstable}: {m1['cavities']} cavity of width {m1['cavity_width_mean']:.3f}")
    assert m1["cavities"] == 1 and 0.2 < m1["cavity_width_mean"] < 0.26
    assert s1["metrics"][0]["cavities"] == 0


def test_gas_liquid_domain_counts(runs):
    """README: 14 gas-rich domains at the peak of the spinodal decomposition (t = 7e-5; 13 at
    t = 4e-5), 8 at t = 0.01, 6 by t = 1 (the work-precision presets agree on 8 and 6)."""
    _, s = final(runs, "gas-liquid")
    d = {round(r["t"], 6): r["domains"] for r in s["metrics"]}
    seq = [r["domains"] for r in s["metrics"]]
    print(f"gas-liquid domains: {d}")
    peak = int(np.argmax(seq))
    assert seq[peak] == 14 and s["metrics"][peak]["t"] == pytest.approx(6.8e-5, rel=0.01)
    assert all(a >= b for a, b in zip(seq[peak:], seq[peak + 1:]))        # coarsening only
    assert all(v == 8 for t, v in d.items() if 0.005 <= t <= 0.022)
    assert all(v == 6 for t, v in d.items() if t >= 0.14)
