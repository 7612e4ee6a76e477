"""`python -m solver measure`: a finished run's metrics again, from the fields it wrote
(fields*.h5, scene.json) instead of the functions in memory. A run's own metrics are the oracle:
measured from its files they must come out the same at every output time, in 1D and 2D, on one
rank and on two (the files a two-rank run wrote, read on one process)."""
from __future__ import annotations

import json

import pytest
from conftest import run_cli, serial_only, summary

pytestmark = serial_only

SCENES = {      # name: (scene, --set, ranks)
    "2d": ("cavity-2d", ["mesh.cells=[12, 12]", "time.t_end=2e-5", "time.output_times=[1e-5, 2e-5]"], 1),
    "2d-two-ranks": ("cavity-2d", ["mesh.cells=[12, 12]", "time.t_end=2e-5", "time.output_times=[1e-5, 2e-5]"], 2),
    "1d": ("cavity", ["mesh.cells=200", "time.t_end=1e-4", "time.output_times=[5e-5]"], 1),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("measure")
    for k, (name, sets, ranks) in SCENES.items():
        run_cli("run", name, *(a for s in sets for a in ("--set", s)), "--quiet", "--output", str(base / k),
                ranks=ranks if ranks > 1 else None)
    return {k: base / k for k in SCENES}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_a_run_measured_from_its_files_has_its_own_metrics(runs, name, tmp_path):
    """--check on a fresh run: every kept metric at every output time the same, nothing added; the
    summary untouched. A stored value planted off by 0.01 is named (exit 1) and, measured for
    real, replaced by the fields' value, with the measurement recorded."""
    import shutil

    from solver.measure import remeasure
    out = tmp_path / name
    shutil.copytree(runs[name], out)
    before = (out / "summary.json").read_text()
    rep = remeasure(out, write=False)
    n_out = len(summary(out)["metrics"])
    assert rep == {"measured": n_out, "changed": {}, "added": [], "unmatched": []}
    assert (out / "summary.json").read_text() == before
    s = json.loads(before)
    true = s["metrics"][1]["packing_phi_s"]
    s["metrics"][1]["packing_phi_s"] += 0.01
    if name.startswith("2d"):
        for m in s["metrics"]:
            del m["cavity_band_width_mean"]          # as a run from before the metric existed
    (out / "summary.json").write_text(json.dumps(s))
    p = run_cli("measure", str(out), "--check", check=False)
    assert p.returncode == 1 and "packing_phi_s at 1" in p.stdout, p.stdout + p.stderr
    assert summary(out)["metrics"][1]["packing_phi_s"] == true + 0.01
    p = run_cli("measure", str(out), check=False)
    assert p.returncode == 1 and "summary.json updated" in p.stdout, p.stdout + p.stderr
    after = summary(out)
    assert after["metrics"][1]["packing_phi_s"] == pytest.approx(true, rel=1e-12)
    [record] = after["remeasured"]
    assert record["changed"] == {"packing_phi_s": 1} and record["source_sha256"]
    if name.startswith("2d"):
        assert record["added"] == ["cavity_band_width_mean"]
        assert all("cavity_band_width_mean" in m for m in after["metrics"])


def test_measure_refuses_what_is_not_a_run(tmp_path):
    p = run_cli("measure", str(tmp_path), check=False)
    assert p.returncode == 2 and "no summary.json" in p.stderr, p.stderr
