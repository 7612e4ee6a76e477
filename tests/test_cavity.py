"""The cavity scene (three phases, paper Fig. Cavity Formation): cavities open at D = 2 and
not at D = 0.5; gas and solid conserved; free energy non-increasing; 1 rank = 2 ranks."""
import numpy as np
import pytest

from conftest import run_cli, serial_only, summary
from engine import fields

pytestmark = serial_only
SHORT = ["--set", "time.t_end=0.01", "--quiet"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("cavity")
    run_cli("run", "cavity", *SHORT, "--output", str(base / "r1"))
    run_cli("run", "cavity", *SHORT, "--output", str(base / "r2"), ranks=2)
    run_cli("run", "cavity", "--set", "D=0.5", "--quiet", "--output", str(base / "stiff"), ranks=2)
    return base


@pytest.mark.parametrize("run", ["r1", "r2", "stiff"])
def test_conservation_and_energy(runs, run):
    s = summary(runs / run)
    assert s["status"] == "completed"
    for k in ("gas", "solid"):
        assert abs(s["conserved"]["relative_drift"][k]) < 1e-9, s["conserved"]
    E = np.array(s["free_energy"])[:, 1]
    assert np.all(np.diff(E) <= 1e-9 * abs(E).max()), np.diff(E).max()


def test_cavities_open_at_D2(runs):
    out = runs / "r2"
    m = summary(out)["metrics"][-1]
    # measured at t = 0.01 (README: 9 by t = 0.001, 8 from t = 0.004): 8 cavities of mean width
    # 0.0209, packing 0.6939; spreads of the work-precision study (count exact, width 1.2 %,
    # packing 9e-5 at t = 0.004 against the 4000-cell reference), with a margin: 3.5 %, 1e-3
    assert m["cavities"] == 8
    assert m["cavity_width_mean"] == pytest.approx(0.0209, rel=0.035)
    _, x, phi_s = fields.read(out, "phi_s")
    _, _, d = fields.read(out, "d")
    phi_s, d = phi_s[-1], d[-1]
    inside = phi_s < 0.05
    assert d[inside].min() > 0.99                          # fully damaged inside the cavities
    # the packing: farther than 0.03 from every cavity (periodic distance)
    gap = np.abs(x[:, None] - x[inside][None, :])
    dist = np.minimum(gap, 1.0 - gap).min(axis=1)
    packing = dist > 0.03
    assert packing.mean() > 0.3 and d[packing].max() < 1e-3   # undamaged ...
    assert np.ptp(phi_s[packing]) < 0.01                      # ... uniformly compressed
    assert m["packing_phi_s"] == pytest.approx(0.6939, abs=1e-3)   # compressed from 0.52
    assert 0.0 <= d.min() and d.max() <= 1.0 + 1e-12


def test_no_cavities_at_D05(runs):
    m = summary(runs / "stiff")["metrics"]
    assert summary(runs / "stiff")["t_final"] == pytest.approx(1.0)
    assert all(r["cavities"] == 0 for r in m)
    assert m[-1]["phi_g_max"] - m[-1]["phi_g_min"] < 1e-3    # perturbations decayed
    assert m[-1]["d_max"] < 1e-6


def test_one_rank_equals_two(runs):
    """1 rank = 2 ranks. With the same step history (steps, rejections, Newton iterations) the
    fields agree to round-off (measured 3.4e-12, session 11). Round-off can turn an accept/reject
    decision as the cavities open (seen with netlib's BLAS in session 10; with OpenBLAS every time:
    39 against 42 rejections, the same 196 steps); then the runs differ by the time tolerance,
    amplified where a damage front snaps across a node (d at single nodes by up to 0.89, phi_g by
    0.024), and what must agree is the physics: the cavity count at every output, the packing (to
    1e-5 measured) and the mean width (0.6 %), and phi_g on average (8.7e-4 measured)."""
    hist = {r: {k: summary(runs / r)[k] for k in ("steps", "rejected", "snes_failures", "newton_iterations")}
            for r in ("r1", "r2")}
    same = hist["r1"] == hist["r2"]
    print(hist)
    for name in ("phi_g", "phi_s", "d"):
        t1, x1, v1 = fields.read(runs / "r1", name)
        t2, x2, v2 = fields.read(runs / "r2", name)
        np.testing.assert_allclose(t1, t2, rtol=1e-12)
        diff = np.abs(v1 - v2)
        print(name, "max", diff.max(axis=1).tolist(), "mean", diff.mean(axis=1).tolist())
        if same:
            assert diff.max() < 1e-6, (name, diff.max(axis=1).tolist(), hist)
        elif name == "phi_g":
            assert diff.mean(axis=1).max() < 2e-3, (name, diff.mean(axis=1).tolist(), hist)
    m1, m2 = summary(runs / "r1")["metrics"], summary(runs / "r2")["metrics"]
    assert [m["t"] for m in m1] == [m["t"] for m in m2]
    for a, b in zip(m1, m2):
        assert a["cavities"] == b["cavities"], (a["t"], a["cavities"], b["cavities"], hist)
        assert abs(a["packing_phi_s"] - b["packing_phi_s"]) < (1e-8 if same else 1e-4)
        if a["cavities"]:
            assert abs(a["cavity_width_mean"] / b["cavity_width_mean"] - 1) < (1e-6 if same else 0.02)


def test_stop_when_stops_at_the_first_output_with_a_cavity(tmp_path):
    """time.stop_when = "cavities": the run ends, completed, at the first output where a cavity
    has formed; with time.stop_after = a, at the first output at least a later. The oracle is the
    same run without them (1 rank): the stopped runs' (2 ranks) outputs are its outputs up to
    that one, no cavity before it and one or more at it, and the step that ended each is the one
    across that time. (The counts at the first output with a cavity are not compared: a cavity is
    opening there, and 2-rank MUMPS is not bit-reproducible; session 26 saw 1 and 2 from the same
    command.)"""
    times = "time.output_times=[0.0002, 0.0004, 0.0006, 0.0008, 0.001, 0.0012]"
    run_cli("run", "cavity", "--set", "time.t_end=0.0014", "--set", times, "--quiet", "--output", str(tmp_path / "all"))
    full = summary(tmp_path / "all")["metrics"]
    first = next(i for i, m in enumerate(full) if m["cavities"] > 0)
    assert 0 < first < len(full) - 3           # it forms inside the span, not at its end
    for after, last in ((0.0, first), (3e-4, first + 2)):    # 2e-4 between the outputs
        out = tmp_path / f"stop{after:g}"
        run_cli("run", "cavity", "--set", "time.t_end=0.0014", "--set", times, "--set", "time.stop_when=cavities",
                "--set", f"time.stop_after={after}", "--quiet", "--output", str(out), ranks=2)   # every rank alike
        stopped = summary(out)
        got = stopped["metrics"]
        assert stopped["status"] == "completed" and len(got) == last + 1, (after, [m["t"] for m in got])
        assert [m["t"] for m in got] == [m["t"] for m in full[:last + 1]]
        assert [m["cavities"] for m in got[:first]] == [0] * first and all(m["cavities"] > 0 for m in got[first:])
        assert "stop_when" in stopped["reason"] and "cavities" in stopped["reason"]
        assert full[last]["t"] <= stopped["t_final"] < full[last + 1]["t"]
    # across a restart between the first cavity and the stop: the delay counts from the first
    # cavity before the restart (found: counted from the first one after it, a delay later)
    out, mid = tmp_path / "segments", full[first + 1]["t"]
    common = ["--set", times, "--set", "time.stop_when=cavities", "--set", "time.stop_after=3e-4",
              "--quiet", "--output", str(out)]
    run_cli("run", "cavity", "--set", f"time.t_end={mid!r}", *common)
    assert summary(out)["status"] == "completed" and summary(out)["metrics"][-1]["t"] == mid
    run_cli("run", "cavity", "--restart", str(out), "--set", "time.t_end=0.0014", *common)
    resumed = summary(out)
    assert resumed["status"] == "completed" and "stop_after" in resumed["reason"]
    assert [m["t"] for m in resumed["metrics"]] == [m["t"] for m in full[:first + 3]]
