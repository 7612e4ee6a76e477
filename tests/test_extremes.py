"""The extremes suite (run/suites/extremes.toml): each parameter toward its extreme, one at a time.

Every case must keep the contract checked by solver.extremes.inspect: complete with
phi_g, phi_l, phi_s > 0 at every node of every accepted step, conserved totals and finite
output; or stop with a diagnostic (quantity/solver failure, place, time), a readable last
checkpoint and exit status 1. The quick tier always runs; PPF_EXTREMES=all adds the long
tier (minutes to a quarter of an hour; its results are in the README and the closing note).
"""
from __future__ import annotations

import os

import pytest
from mpi4py import MPI

from conftest import serial_only
from solver import extremes

TIER = "all" if os.environ.get("PPF_EXTREMES") == "all" else "quick"
CASES = [name for name, _, _ in extremes.load_cases(TIER)]


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("extremes")
    code = extremes.bench(TIER, None, [], out, 1, quiet=True, comm=MPI.COMM_SELF)
    return out, code


@serial_only
@pytest.mark.parametrize("case", CASES)
def test_case_keeps_the_contract(suite, case):
    out, _ = suite
    row = extremes.inspect(out / case)
    assert row["verdict"].startswith("pass"), f"{case}: {row}"
    assert row["output_finite"]
    if row["outcome"] == "completed":
        assert min(v for k, v in row.items() if k.startswith("min_phi")) > 0
        assert row["max_drift"] < extremes.DRIFT_TOL


#: which cases stop, measured (README table, docs/figures/extremes.csv): the two compaction
#: limits of the model; where they stop (the bounded quantity that goes to zero and at which
#: end) and when (t_final within 5 %: 1.2814 in two runs of the Theta case since the Newton
#: tolerances follow the time tolerance (0.958, 0.963 before: a looser Newton goes further
#: toward phi_s = 0), 0.611 twice for D = 20). Every other case completes.
STOPS = {"compaction-Theta-1e-8": (1.281, "min phi_s", "x = 0.000000"),
         "compaction-D-20": (0.611, "min phi_l", "x = 1.000000")}
#: the 2D strip's stops (issue 12): with the forms before session 28 Theta = 1e-4 and D = 20 stopped as
#: a cavity opened (Newton, the diagnostic naming the solid fraction there); they complete now, and so
#: does Theta = 1e-8 (run/suites/extremes.toml). A case listed here must stop before t_max with
#: min phi_s below the bound
STOPS_2D: dict[str, tuple[float, float]] = {}


@serial_only
@pytest.mark.parametrize("case", CASES)
def test_case_outcome_is_the_measured_one(suite, case):
    out, _ = suite
    row = extremes.inspect(out / case)
    if case in STOPS_2D:
        t_max, phi_s_max = STOPS_2D[case]
        assert row["outcome"] == "failed" and row["t_final"] < t_max, f"{case}: {row}"
        assert float(row["reason"].split("min phi_s = ")[1].split()[0]) < phi_s_max, row["reason"]
        return
    if case not in STOPS:
        assert row["outcome"] == "completed", f"{case}: {row}"
        return
    t_stop, quantity, where = STOPS[case]
    assert row["outcome"] == "failed", f"{case}: {row}"
    assert row["t_final"] == pytest.approx(t_stop, rel=0.05)
    # the diagnostic names the vanishing quantity at the end where it vanishes
    value = row["reason"].split(f"{quantity} = ")[1].split()[0]
    assert float(value) < 1e-5 and f"{quantity} = {value} at {where}" in row["reason"], row["reason"]


@serial_only
def test_suite_table_and_exit_status(suite):
    out, code = suite
    text = (out / "extremes.csv").read_text()
    assert all(case in text for case in CASES)
    rows = [extremes.inspect(out / c) for c in CASES]
    assert code == (0 if all(r["verdict"].startswith("pass") for r in rows) else 1)


def test_inspect_flags_a_broken_run(tmp_path):
    """The verdicts can fail: a completed run with a negative bound, a drift or a NaN in its output."""
    import json

    import h5py
    import numpy as np
    d = tmp_path / "run"
    d.mkdir()
    with h5py.File(d / "fields.h5", "w") as f:
        f["Mesh/mesh/geometry"] = np.zeros((3, 1))
        f["Function/phi_g/0"] = np.array([[0.1], [np.nan], [0.2]])
    s = {"status": "completed", "t_final": 1.0, "steps": 3, "fields_files": ["fields.xdmf"],
         "bounds_min": {"phi_g": -1e-3, "phi_l": 0.2},
         "conserved": {"relative_drift": {"phi_g": 1e-5}}}
    (d / "summary.json").write_text(json.dumps(s))
    row = extremes.inspect(d)
    assert row["verdict"].startswith("FAIL")
    assert "non-finite" in row["verdict"] and "bounds" in row["verdict"] and "drift" in row["verdict"]
    s.update(status="failed", reason="time stepping failed", last_checkpoint=str(tmp_path / "none"))
    (d / "summary.json").write_text(json.dumps(s))
    row = extremes.inspect(d)
    assert "does not say where" in row["verdict"] and "checkpoint" in row["verdict"]
