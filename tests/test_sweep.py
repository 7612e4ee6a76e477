"""Sweeps: members on separate ranks, table and figure written, finished members kept."""
import csv

from conftest import run_cli, serial_only, summary

pytestmark = serial_only

SPEC = """
name = "tiny"
scene = "cavity"
parameter = "D"
values = [0.5, 2.0]
set = ["time.t_end=0.004", "time.output_times=[0.002]"]
"""


def test_sweep_runs_members_and_resumes(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    p = run_cli("sweep", str(spec), "--output", str(out), ranks=2)
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [r["member"] for r in rows] == ["D=0.5", "D=2"]
    assert all(r["status"] == "completed" for r in rows)
    assert int(rows[0]["cavities"]) == 0 and int(rows[1]["cavities"]) == 8   # as the cavity scene at t = 0.004
    assert (out / "sweep.png").is_file() and (out / "sweep.json").is_file()
    assert summary(out / "D=2")["parameters"]["D"] == 2.0
    again = run_cli("sweep", str(spec), "--output", str(out), ranks=2)
    assert again.stdout.count("completed (kept)") == 2, again.stdout


def test_bad_sweep_is_refused(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(SPEC.replace('parameter = "D"', 'parameter = "D"\ncolour = 1'))
    p = run_cli("sweep", str(spec), "--output", str(tmp_path / "o"), check=False)
    assert p.returncode == 2 and "colour" in p.stderr and not (tmp_path / "o").exists()
