"""python -m solver study cavity-size: the ensemble table against its members' own summaries
(formation = the first output with a cavity, the final metrics, means over the members with
cavities), and against the LSA of the scene's base state (in 2D: the plane wave uniaxial with
the lateral stretch lambda_lat, not the 1D relation)."""
import csv
import json

import numpy as np
import pytest

from conftest import run_cli, serial_only, summary

pytestmark = serial_only


def _members(study, D):
    return [m for m in study["members"] if m["member"].startswith(f"D={D:g}/")]


def test_cavity_size_study_1d_aggregates_its_members(tmp_path):
    """The 1D cavity scene at D = 0.5 (no cavities) and 2 (cavities by t = 2e-3), two seeds each,
    on 2 ranks (one member per rank at a time)."""
    out = tmp_path / "study"
    run_cli("study", "cavity-size", "--D", "0.5", "2", "--members", "2", "--set", "time.t_end=0.002",
            "--set", "time.output_times=[0.0005, 0.001, 0.0015, 0.002]", "--set-at", "0.5", "time.output_times=[0.001]",
            "--output", str(out), "--quiet", ranks=2)
    study = json.loads((out / "cavity_size.json").read_text())
    assert study["scene"] == "cavity"
    # --set-at 0.5: those members alone have their own output times
    def times(D):
        return [[m["t"] for m in summary(r["output"])["metrics"] if m["t"] > 0] for r in _members(study, D)]
    assert times(0.5) == [[0.001, 0.002]] * 2
    assert times(2.0) == [[0.0005, 0.001, 0.0015, 0.002]] * 2
    rows = {r["D"]: r for r in study["table"]}
    assert rows[0.5]["cavities_mean"] == 0 and rows[0.5]["formed"] == 0 and rows[0.5]["width_mean"] == 0
    row = rows[2.0]
    finals, formed = [], []
    for m in _members(study, 2.0):
        s = summary(m["output"])
        assert s["status"] == "completed"
        finals.append(s["metrics"][-1])
        first = [e for e in s["metrics"] if e["cavities"] > 0]
        formed.append(first[0])
    assert row["members"] == 2 and row["formed"] == 2 and row["failed"] == 0 and row["unfinished"] == 0
    assert row["cavities_mean"] == pytest.approx(np.mean([f["cavities"] for f in finals]))
    assert row["width_mean"] == pytest.approx(np.mean([f["cavity_width_mean"] for f in finals]))
    assert row["formation_t_mean"] == pytest.approx(np.mean([f["t"] for f in formed]))
    assert row["formation_t_mean"] < 0.002 and row["cavities_mean"] > 2
    assert row["formation_cavities_mean"] == pytest.approx(np.mean([f["cavities"] for f in formed]))
    assert row["lsa_pi_over_kstar"] == pytest.approx(0.05268, rel=1e-3)      # docs/figures/cavity_size.csv
    assert (out / "cavity_size.png").is_file() and (out / "cavity_size.csv").is_file()


def test_cavity_size_study_2d_uses_the_plane_base_state(tmp_path):
    """cavity-2d on an 8 x 8 box to t = 1e-4 (no cavity yet): the table has the 2D columns, and
    pi/k* is the LSA of the plane wave on the isotropic base state (one lateral stretch 0.98058),
    not the 1D scene's (0.05268)."""
    from analysis import lsa
    from engine import scene
    out = tmp_path / "study2d"
    run_cli("study", "cavity-size", "--scene", "cavity-2d", "--D", "2", "--members", "1",
            "--set", "mesh.cells=[8, 8]", "--set", "time.t_end=1e-4", "--set", "time.output_times=[1e-4]",
            "--output", str(out), "--quiet")
    study = json.loads((out / "cavity_size.json").read_text())
    row = study["table"][0]
    assert study["scene"] == "cavity-2d" and row["members"] == 1
    assert {"aspect_mean", "circularity_mean", "formation_spacing_mean"} <= set(row)
    p = scene.load("cavity-2d").parameters
    expected = lsa.derived({**p, "lateral_dims": 1}, scene.load("cavity-2d").energy_terms).cavity_size_estimate
    assert row["lsa_pi_over_kstar"] == pytest.approx(expected, rel=1e-9)
    assert abs(row["lsa_pi_over_kstar"] / 0.05268 - 1) > 0.01
    # the box of the figure's lattice count (L k*/2 pi)^2 and largest spacing; `plot` draws it again
    assert study["box"] == pytest.approx([0.125, 0.125])
    (out / "cavity_size.png").unlink()
    assert run_cli("plot", str(out)).stdout.split() == [str(out / "cavity_size.png")]
    assert (out / "cavity_size.png").is_file()
    rows = list(csv.DictReader(open(out / "cavity_coarsening.csv")))   # t = 0 and the one output: no cavity yet
    assert [(float(c["t"]), c["members"], float(c["cavities_mean"]), c["sized"]) for c in rows] == \
        [(0.0, "1", 0.0, "0"), (1e-4, "1", 0.0, "0")]
    # bench/formation_times.py reads the study: the seed's amplitudes in the box's unstable waves
    # (at D = 2: |k| = 50.3 and the diagonals' 71.1 lie below the cut-off), no cavity by 1e-4
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    subprocess.run([sys.executable, str(root / "bench" / "formation_times.py"), str(out)], check=True,
                   capture_output=True, cwd=root)
    (r,) = list(csv.DictReader(open(out / "formation_times.csv")))
    assert r["member"] == "D=2/seed=001" and r["waves"] == "(0,1);(1,-1);(1,0);(1,1)"
    assert float(r["A"]) > 0 and r["t_f"] == "nan"


def test_set_at_applies_to_its_D_only():
    from engine.scene import SceneError
    from solver import studies
    members = studies.cavity_size_members([2.0, 5.0], 2, ["time.t_end=1e-3"], "cavity-2d",
                                          [("5", "time.output_every=2e-6"), ("5.0", "time.output_from=9e-5")])
    every = {name: (sc.time["output_every"], sc.time["output_from"], sc.parameters["D"]) for name, sc in members}
    assert every == {"D=2/seed=001": (0.0, 0.0, 2.0), "D=2/seed=002": (0.0, 0.0, 2.0),
                     "D=5/seed=001": (2e-6, 9e-5, 5.0), "D=5/seed=002": (2e-6, 9e-5, 5.0)}
    with pytest.raises(SceneError, match="not one of the study's D"):
        studies.cavity_size_members([2.0], 1, [], "cavity-2d", [("2.5", "time.output_every=1e-5")])
    with pytest.raises(SceneError, match="not a value of D"):
        studies.cavity_size_members([2.0], 1, [], "cavity-2d", [("two", "time.output_every=1e-5")])
    with pytest.raises(SceneError, match="time.output_from"):         # the scene's own check, per D
        studies.cavity_size_members([2.0], 1, [], "cavity-2d", [("2", "time.output_from=1e-4")])


def test_every_kernel_waits_for_a_compile_in_another_process(monkeypatch):
    """Members side by side (--ranks-per-run 1) on a cold JIT cache: one process compiles a kernel,
    the others wait for it in FFCx's get_cached_module, for at most its `timeout` seconds. FFCx's
    default, 10 s, is shorter than a cavity-2d Jacobian takes to compile (the D = 1.5 study died
    of a TimeoutError): every form and expression a problem compiles must wait longer."""
    import ffcx.codegeneration.jit as ffcx_jit

    from engine import scene
    from engine.problem import build
    waits = []
    original = ffcx_jit.get_cached_module

    def recording(module_name, object_names, cache_dir, timeout):
        waits.append((module_name.split("_")[1], timeout))
        return original(module_name, object_names, cache_dir, timeout)
    monkeypatch.setattr(ffcx_jit, "get_cached_module", recording)
    build(scene.load("cavity", ["mesh.cells=16"]))
    kinds = {k for k, _ in waits}
    assert kinds == {"forms", "expressions"} and len(waits) >= 6
    short = [w for w in waits if w[1] < 600]
    assert not short, f"{len(short)} of {len(waits)} kernels wait less than 600 s: {short[:3]}"


def test_seeds_select_members_of_the_same_ensemble():
    """--seeds runs a part of the ensemble: the same members (names, seeds, settings) as the full
    study, so a later full invocation into the same --output keeps them; seeds outside
    1..members are refused."""
    from engine.scene import SceneError
    from solver import studies
    full = dict((n, sc) for n, sc in studies.cavity_size_members([2.0, 5.0], 4, [], "cavity-2d"))
    part = studies.cavity_size_members([2.0, 5.0], 4, [], "cavity-2d", seeds=[4, 2, 2])
    assert [n for n, _ in part] == ["D=2/seed=002", "D=2/seed=004", "D=5/seed=002", "D=5/seed=004"]
    for n, sc in part:
        assert sc.as_dict() == full[n].as_dict() and sc.initial["seed"] == int(n[-3:])
    for bad in ([0], [5], [3, 7], []):
        with pytest.raises(SceneError, match="--seeds"):
            studies.cavity_size_members([2.0], 4, [], "cavity-2d", seeds=bad)


def test_a_member_run_with_other_settings_is_not_kept(tmp_path):
    """A study resumed into its directory keeps its completed members unrun; one that completed
    with other settings (here another t_end) is refused before anything runs, naming the member
    and the setting, where before it was kept and mixed into the table. A budget of steps or a
    checkpoint interval its run never depended on may differ (session 27: a study re-run with
    --set solver.max_steps=400 refused the members completed without it)."""
    out = tmp_path / "study"
    base = ["study", "cavity-size", "--D", "2", "--members", "1", "--set", "time.output_times=[0.0002]",
            "--output", str(out), "--quiet"]
    run_cli(*base, "--set", "time.t_end=0.0002")
    first = summary(out / "D=2" / "seed=001")
    again = run_cli(*base, "--set", "time.t_end=0.0002")                 # the same settings: kept
    assert summary(out / "D=2" / "seed=001")["wall_time"] == first["wall_time"] and again.returncode == 0
    assert "other code" not in again.stderr, again.stderr
    # kept, but named, when other code computed it (session 28: the forms changed under a study)
    path = out / "D=2" / "seed=001" / "summary.json"
    stored = json.loads(path.read_text())
    stored["versions"]["source_sha256"] = "0" * 16
    path.write_text(json.dumps(stored))
    again = run_cli(*base, "--set", "time.t_end=0.0002")
    assert again.returncode == 0 and "other code" in again.stderr and "D=2/seed=001" in again.stderr, again.stderr
    assert summary(out / "D=2" / "seed=001")["wall_time"] == first["wall_time"]
    again = run_cli(*base, "--set", "time.t_end=0.0002", "--set", "solver.max_steps=400",
                    "--set", "checkpoint.every_steps=7")                   # unseen by its result: kept
    assert summary(out / "D=2" / "seed=001")["wall_time"] == first["wall_time"] and again.returncode == 0
    p = run_cli(*base, "--set", "time.t_end=0.0002", "--set", "solver.rtol=1e-5", check=False)
    assert p.returncode == 2 and "solver.rtol" in p.stderr, p.stderr          # it changes the result
    p = run_cli(*base, "--set", "time.t_end=0.0003", check=False)
    assert p.returncode == 2 and "D=2/seed=001" in p.stderr and "time.t_end" in p.stderr, p.stderr
    assert summary(out / "D=2" / "seed=001")["t_final"] == first["t_final"]      # nothing ran


def test_a_window_written_either_way_keeps_its_members(tmp_path):
    """A member kept across the change of how its outputs are written: the same output times as a
    list (the t = 1 study of session 34) and as time.output_every from time.output_from until
    time.output_until (the script since session 35) are one setting, and check_kept keeps the
    member; a window of other times is refused, naming its key."""
    from engine.scene import SceneError
    from solver import studies
    listed = "time.output_times=[" + ",".join("%.6g" % (4e-4 + k * 1e-5) for k in range(61)) + ",0.002,1]"
    window = ["time.output_from=4e-4", "time.output_until=1e-3", "time.output_every=1e-5",
              "time.output_times=[0.002,1]"]
    old = studies.cavity_size_members([2.0], 1, ["time.t_end=1.0", listed], "cavity-2d")
    name, sc = old[0]
    member = tmp_path / name
    member.mkdir(parents=True)
    stored = sc.as_dict()
    del stored["time"]["output_until"]                  # a scene stored before the key existed
    (member / "summary.json").write_text(json.dumps({"status": "completed", "scene_resolved": stored,
                                                     "versions": {}}))
    for keys, ok in ((window, True), ([w.replace("1e-5", "2e-5") for w in window], False),
                     ([w.replace("until=1e-3", "until=9e-4") for w in window], False)):
        new = studies.cavity_size_members([2.0], 1, ["time.t_end=1.0"], "cavity-2d", [("2", k) for k in keys])
        if ok:
            studies.check_kept(new, tmp_path)
        else:
            with pytest.raises(SceneError, match="time.output_"):
                studies.check_kept(new, tmp_path)


def test_the_archived_t1_members_are_kept_and_tabulated_as_they_are(tmp_path):
    """The t = 1 study's archive (docs/studies/cavity2d-t1, members of earlier sessions) copied into
    an --output: run/studies/cavity-2d-t1 --completed-only keeps every member there (the scene
    and script still ask for the settings they ran with), runs none, and tabulates their own
    summaries: the table's count, packing and formation time per D are the members' numbers."""
    import os
    import shutil
    import subprocess
    from conftest import ROOT
    archive = ROOT / "docs" / "studies" / "cavity2d-t1"
    out = tmp_path / "t1"
    shutil.copytree(archive, out)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([str(ROOT / "run" / "studies" / "cavity-2d-t1"), "--output", str(out), "--ranks", "1",
                        "--completed-only", "--quiet"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    made = {p.relative_to(out) for p in out.rglob("*")} - set(before)
    assert all(len(m.parts) == 1 for m in made), f"a member ran: {sorted(made)}"     # only the tables
    table = json.loads((out / "cavity_size.json").read_text())["table"]
    stored = {}
    for f in archive.glob("D=*/seed=*/summary.json"):
        stored.setdefault(float(f.parent.parent.name[2:]), []).append(json.loads(f.read_text()))
    assert sorted(row["D"] for row in table) == sorted(stored)
    for row in table:
        ms = stored[row["D"]]
        assert row["members"] == len(ms) and row["failed"] == 0 and row["unfinished"] == 0
        last = [m["metrics"][-1] for m in ms]
        assert row["cavities_mean"] == pytest.approx(np.mean([m["cavities"] for m in last]))
        assert row["packing_phi_s_mean"] == pytest.approx(np.mean([m["packing_phi_s"] for m in last]))
        first = [next(x["t"] for x in m["metrics"] if x.get("cavities", 0) > 0) for m in ms]
        assert row["formation_t_mean"] == pytest.approx(np.mean(first))
    # cavity_size.md, the table the README quotes: a line per D with its members' own numbers
    md = (out / "cavity_size.md").read_text().splitlines()
    cells = {float(line.split("|")[1]): [c.strip() for c in line.split("|")[1:-1]] for line in md[2:]}
    assert sorted(cells) == sorted(stored) and len(md) == 2 + len(stored)
    head = [c.strip() for c in md[0].split("|")[1:-1]]
    for D, ms in stored.items():
        row = dict(zip(head, cells[D]))
        last = [m["metrics"][-1] for m in ms]
        assert row["members"] == str(len(ms))
        assert row["packing phi_s"].split(" +- ")[0] == f"{np.mean([m['packing_phi_s'] for m in last]):.4f}"
        bands = sum(m.get("cavity_spanning", 0) > 0 for m in last)
        assert row["bands spanning the box"] == f"{bands} of {len(ms)}"
    # and the README's t = 1 table is this one: a member added to the archive is added there too
    readme = {line.strip() for line in (ROOT / "README.md").read_text().splitlines()}
    stale = [line for line in md if line.strip() not in readme]
    assert not stale, f"README.md's t = 1 table is not the archive's (cavity_size.md): {stale}"
    empty = run_cli("study", "cavity-size", "--scene", "cavity-2d", "--D", "2", "--members", "1",
                    "--completed-only", "--output", str(tmp_path / "none"), check=False)
    assert empty.returncode == 2 and "--completed-only" in empty.stderr, empty.stderr


def test_each_member_records_its_own_peak_memory(tmp_path):
    """Members of a study run one after another in one process. summary.json's peak memory is
    the run's own: a process that held 800 MiB more before a small run (and gave it back) must
    not report it as that run's peak (getrusage's ru_maxrss, the process's lifetime peak, did)."""
    import mmap
    import resource

    from mpi4py import MPI

    from engine import scene as scenes
    from solver.run import run

    def resident():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024.0
    base = resident()              # what this process holds already (the tests before this one)
    # 800 MiB more, then given back: mapped directly (memory from malloc stays with the process
    # once PETSc is initialised: measured)
    block = mmap.mmap(-1, 800 * 2 ** 20)
    pages = np.frombuffer(block, dtype=np.uint8)
    pages[::4096] = 1
    assert resident() > base + 790
    del pages
    block.close()
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0 > base + 790
    sc = scenes.load("gas-liquid", ["mesh.cells=200", "initial.grid=200", "Gamma1=1e-3",
                                    "time.t_end=0.01", "time.outputs=4"])
    assert run(sc, tmp_path / "small", quiet=True, comm=MPI.COMM_SELF) == 0
    peak = summary(tmp_path / "small")["peak_memory_mib"]["max_rank"]
    assert base - 50 < peak < base + 500, (peak, base)   # the small run's own, not the 800 MiB


def test_a_spanning_band_is_not_averaged_as_zero():
    """A member whose only cavity winds around the box (a band: no centroid, aspect or spacing;
    its metrics write 0.0) is left out of the shape and spacing means, not counted as 0: D = 1.5's
    first table gave aspect 0.80 +- 1.6 from one pocket of aspect 3.99 and four bands."""
    from solver.studies import _stats
    band = {"cavities": 1, "cavity_spanning": 1, "cavity_aspect_mean": 0.0, "cavity_spacing_mean": 0.0,
            "cavity_radius_mean": 0.028}
    pocket = {"cavities": 1, "cavity_spanning": 0, "cavity_aspect_mean": 3.99, "cavity_spacing_mean": 0.125,
              "cavity_radius_mean": 0.025}
    two = {"cavities": 2, "cavity_spanning": 1, "cavity_aspect_mean": 2.0, "cavity_spacing_mean": 0.125,
           "cavity_radius_mean": 0.02}
    ms = [band, band, pocket, two, {"cavities": 0, "cavity_aspect_mean": 0.0}]
    assert _stats(ms, "cavity_aspect_mean") == pytest.approx((2.995, 0.995))
    assert _stats(ms, "cavity_spacing_mean") == pytest.approx((0.125, 0.0))
    assert _stats(ms, "cavity_radius_mean", 2.0)[0] == pytest.approx(2 * (0.028 * 2 + 0.025 + 0.02) / 4)
    assert _stats([band], "cavity_aspect_mean") == (0.0, 0.0)


def test_the_printed_table_says_none_where_every_cavity_is_a_band():
    """The printed line of a D whose members all end in a band spanning the box shows "none" for
    the spacing and shape columns, not the csv's 0.0 of no value (D = 1.5 at t = 1 printed
    "0.000 0.000 0.0000", session 32), and for the neighbours' spacing where no member has two
    cavities ("nan ± nan", session 34); a D with one pocket prints its shape, two its spacing."""
    from solver.studies import table_line
    row = {"D": 1.5, "members": 10, "cavities_mean": 1.0, "cavities_std": 0.0, "width_mean": 0.0557,
           "width_std": 0.0002, "spacing_mean": 0.0, "spacing_std": 0.0, "lsa_pi_over_kstar": 0.0702,
           "most_cavities_mean": 1.0, "neighbours_mean": float("nan"), "neighbours_std": float("nan"),
           "neighbours_members": 0, "aspect_mean": 0.0, "circularity_mean": 0.0, "thickness_mean": 0.0,
           "centred_members": 0}
    bands = table_line(row, 2).split()
    assert bands.count("none") == 5 and "0.000" not in bands and "nan" not in bands, bands
    pocket = table_line({**row, "centred_members": 1, "aspect_mean": 2.18, "circularity_mean": 0.99,
                         "thickness_mean": 0.03, "spacing_mean": 0.125}, 2).split()
    assert pocket.count("none") == 1 and "2.180" in pocket and "0.0625" in pocket, pocket
    pair = table_line({**row, "centred_members": 2, "aspect_mean": 1.6, "circularity_mean": 0.96,
                       "thickness_mean": 0.02, "spacing_mean": 0.06, "neighbours_mean": 0.0615,
                       "neighbours_std": 0.01, "neighbours_members": 2}, 2).split()
    assert "none" not in pair and "0.0307" in pair, pair


def test_the_markdown_table_counts_bands_and_pockets():
    """cavity_size.md (the README's t = 1 table): of ten members, seven bands spanning the box and
    three pockets say "7 of 10" and the pockets' aspect over those three; members lost are named
    beside the count; a D of bands only says "none" for the shape, not the csv's 0.0."""
    from solver.studies import markdown_table
    row = {"D": 5.0, "members": 10, "failed": 1, "unfinished": 0, "formed": 10,
           "formation_t_mean": 1.09e-4, "formation_t_std": 8.4e-6, "most_cavities_mean": 3.1,
           "most_cavities_std": 0.7, "most_neighbours_mean": 0.0615, "most_neighbours_std": 0.0101,
           "most_neighbours_members": 10, "cavities_mean": 1.3, "cavities_std": 0.46,
           "spanning_mean": 0.7, "width_mean": 0.0595, "width_std": 0.002, "centred_members": 3,
           "aspect_mean": 3.2, "aspect_std": 0.1, "circularity_mean": 0.97, "circularity_std": 0.01,
           "packing_phi_s_mean": 0.71071, "packing_phi_s_std": 0.00012, "lsa_wavelength": 0.0658}
    md = markdown_table([row, {**row, "D": 2.0, "spanning_mean": 1.0, "centred_members": 0, "failed": 0,
                               "aspect_mean": 0.0, "aspect_std": 0.0}], 2, 1.0).splitlines()
    head = [c.strip() for c in md[0].split("|")[1:-1]]
    five, two = (dict(zip(head, [c.strip() for c in line.split("|")[1:-1]])) for line in md[2:])
    assert head[5] == "at t = 1: cavities" and len(md) == 4
    assert five["members"] == "10 (1 failed)" and two["members"] == "10"
    assert five["bands spanning the box"] == "7 of 10" and two["bands spanning the box"] == "10 of 10"
    assert five["aspect"] == "3.2 +- 0.1 (3 with a pocket)" and two["aspect"] == "none (all bands)"
    assert five["packing phi_s"] == "0.7107 +- 0.0001" and five["first cavity at t"] == "0.000109 +- 8.4e-06"
    assert five["their nearest-neighbour spacing"] == "0.0615 +- 0.01 (10 with two or more)"


def test_the_table_tells_failed_from_unfinished():
    """A member that failed on its own counts as failed; one interrupted (a re-run continues it),
    stopped at max_steps, left running by kill -9, or never reached (the study stops at the
    first interrupted member) as unfinished: session 21's table counted an interrupted seed as
    failed."""
    from solver.studies import tally
    names = [f"D=2/seed={i:03d}" for i in range(1, 9)]
    statuses = ["completed", "failed", "exit 1", "interrupted", "stopped", "running", "exit 143"]
    rows = [{"member": n, "status": st} for n, st in zip(names, statuses)]   # seed 8: not reached
    rows.append({"member": "D=5/seed=001", "status": "failed"})
    assert tally(rows, names) == (1, 2, 5)
    assert tally(rows, ["D=5/seed=001"]) == (0, 1, 0)


def test_an_interrupted_member_stops_the_study(tmp_path, monkeypatch):
    """SIGTERM to a study ends its running member (exit 143, checkpoint kept) and must end the
    study too, not start the next member (session 19: seed 8 was stopped and seed 9 began)."""
    from mpi4py import MPI

    import solver.run
    from engine import scene as scenes
    from solver.studies import run_members
    calls = []

    def interrupted(sc, out, restart=None, quiet=False, comm=None):
        calls.append(out)
        return 143
    monkeypatch.setattr(solver.run, "run", interrupted)
    members = [(f"m{i}", scenes.load("gas-liquid", [f"initial.seed={i + 1}"])) for i in range(3)]
    rows = run_members(members, tmp_path, comm=MPI.COMM_SELF, quiet=True)
    assert len(calls) == 1 and [r["member"] for r in rows] == ["m0"]
    assert rows[0]["status"] == "exit 143"


def test_a_rerun_continues_an_unfinished_member_from_its_own_checkpoint(tmp_path):
    """A member stopped at solver.max_steps (as one interrupted or killed) is continued by the
    re-run from its own last checkpoint, not run again from t = 0 (until session 27 it was: a
    killed 2D member lost its 20 minutes). Seed 1 of the 1D cavity scene, stopped at step 60 of
    147 and re-run: a second segment from where it stopped, the step count carried on, and the
    unbroken run's end (cavity count, width to the time tolerance). Stopped again and re-run
    with other physics, it starts from t = 0."""
    out, direct = tmp_path / "study", tmp_path / "direct"
    base = ["study", "cavity-size", "--D", "2", "--members", "1", "--quiet", "--set", "time.t_end=0.002",
            "--set", "time.output_times=[0.001, 0.002]"]
    member = out / "D=2" / "seed=001"
    p = run_cli(*base, "--set", "solver.max_steps=60", "--output", str(out), check=False)
    stopped = summary(member)
    assert p.returncode == 1 and stopped["status"] == "stopped" and stopped["steps"] == 60, p.stderr
    run_cli(*base, "--output", str(out))
    s = summary(member)
    assert s["status"] == "completed" and s["t_final"] == pytest.approx(0.002)
    assert [g["t"] for g in s["segments"]] == [0.0, pytest.approx(stopped["t_final"])]
    assert s["steps"] > 60
    run_cli(*base, "--output", str(direct))
    end, unbroken = s["metrics"][-1], summary(direct / "D=2" / "seed=001")["metrics"][-1]
    assert end["cavities"] == unbroken["cavities"] > 0
    assert end["cavity_width_mean"] == pytest.approx(unbroken["cavity_width_mean"], rel=0.02)
    other = tmp_path / "other"
    run_cli(*base, "--set", "solver.max_steps=5", "--output", str(other), check=False)
    p = run_cli(*base, "--set", "solver.max_steps=8", "--set", "chi_gl=3.4", "--output", str(other), check=False)
    s = summary(other / "D=2" / "seed=001")
    assert s["status"] == "stopped" and s["steps"] == 8 and [g["t"] for g in s["segments"]] == [0.0], p.stderr


def test_a_member_stopped_by_its_budget_is_continued_by_another_study(tmp_path):
    """--continue-from takes on a member that stopped at solver.max_steps (as it takes on an
    interrupted or completed one): the second study's member is a restart from the first's last
    checkpoint, not a run from t = 0 (session 29: D = 2 seed 1, stopped at step 400 and t = 0.86,
    started again from t = 0)."""
    first, second = tmp_path / "first", tmp_path / "second"
    base = ["study", "cavity-size", "--D", "2", "--members", "1", "--quiet", "--set", "time.t_end=0.002",
            "--set", "time.output_times=[0.001, 0.002]"]
    p = run_cli(*base, "--set", "solver.max_steps=15", "--output", str(first), check=False)
    assert p.returncode == 1, p.stderr      # an unfinished member: the study's exit status says so
    s0 = summary(first / "D=2" / "seed=001")
    assert s0["status"] == "stopped" and s0["steps"] == 15 and s0["t_final"] < 0.002
    run_cli(*base, "--continue-from", str(first), "--output", str(second))
    s1 = summary(second / "D=2" / "seed=001")
    assert s1["status"] == "completed"
    assert [(g["t"], g["step"]) for g in s1["segments"]] == [(0.0, 0), (pytest.approx(s0["t_final"]), 15)]


def test_a_study_continues_the_members_of_another(tmp_path):
    """--continue-from: a study at formation taken further. Seed 1 of the 1D cavity scene ran to
    1e-3 in the first study; the second continues it from that checkpoint to 2e-3 (a second
    segment from t = 1e-3 carrying the outputs before it, so the formation columns are the first
    study's), and ends where the unbroken run to 2e-3 ends: the same cavity count and width to
    the time tolerance. Seed 2, absent from the first study, runs from t = 0. A continuation into
    itself, or with other physics, is refused before anything runs."""
    first, second, direct = tmp_path / "first", tmp_path / "second", tmp_path / "direct"
    base = ["study", "cavity-size", "--D", "2", "--quiet"]
    run_cli(*base, "--members", "1", "--set", "time.t_end=0.001", "--set", "time.output_times=[0.0005, 0.001]",
            "--output", str(first))
    later = ["--members", "2", "--set", "time.t_end=0.002", "--set", "time.output_times=[0.0015, 0.002]"]
    p = run_cli(*base, *later, "--set", "chi_gl=3.4", "--continue-from", str(first), "--output", str(second),
                check=False)
    assert p.returncode == 2 and "D=2/seed=001" in p.stderr and "chi_gl" in p.stderr, p.stderr
    p = run_cli(*base, *later, "--continue-from", str(first), "--output", str(first), check=False)
    assert p.returncode == 2 and "--continue-from" in p.stderr, p.stderr
    assert not second.exists() and summary(first / "D=2" / "seed=001")["t_final"] == pytest.approx(0.001)
    run_cli(*base, *later, "--continue-from", str(first), "--output", str(second))
    run_cli(*base, "--members", "1", "--set", "time.t_end=0.002", "--set", "time.output_times=[0.002]",
            "--output", str(direct))
    s1, s2 = summary(second / "D=2" / "seed=001"), summary(second / "D=2" / "seed=002")
    assert [g["t"] for g in s1["segments"]] == [0.0, pytest.approx(0.001)]
    assert [g["t"] for g in s2["segments"]] == [0.0]
    assert [m["t"] for m in s1["metrics"] if m["t"] > 0] == pytest.approx([0.0005, 0.001, 0.0015, 0.002])
    before = summary(first / "D=2" / "seed=001")["metrics"]
    assert s1["metrics"][: len(before)] == before
    end, unbroken = s1["metrics"][-1], summary(direct / "D=2" / "seed=001")["metrics"][-1]
    assert end["cavities"] == unbroken["cavities"] > 0
    assert end["cavity_width_mean"] == pytest.approx(unbroken["cavity_width_mean"], rel=0.02)
    study = json.loads((second / "cavity_size.json").read_text())
    row = study["table"][0]
    formed = [next(m for m in s["metrics"] if m["cavities"] > 0)["t"] for s in (s1, s2)]
    assert row["members"] == 2 and row["formed"] == 2
    assert row["formation_t_mean"] == pytest.approx(np.mean(formed))
    assert study["continued_from"] == str(first)


def test_members_in_one_process_leave_no_memory_behind(tmp_path):
    """A study runs its members in one process (solver.studies.run_members). Each run's matrices,
    LU factors and forms sit in reference cycles, and until session 30 they stayed until Python's
    collector happened to run: ~1.5 GB per default-box member, and the kernel killed a 10-member
    cavity-2d study at 13 GB. Measured on this 12 x 12 box, the resident memory after each of the
    four members: 504, 728, 953, 953 MiB without the release at a run's end, 504, 530, 530, 530
    with it."""
    from mpi4py import MPI

    from engine import scene
    from solver.run import run

    def rss_mib():
        return int(open("/proc/self/statm").read().split()[1]) * 4096 / 2**20
    after = []
    for seed in (1, 2, 3, 4):
        sc = scene.load("cavity-2d", ["mesh.cells=[12, 12]", "time.t_end=2e-5", "time.output_times=[1e-5, 2e-5]",
                                      f"initial.seed={seed}"])
        assert run(sc, tmp_path / f"m{seed}", quiet=True, comm=MPI.COMM_SELF) == 0
        after.append(rss_mib())
    print("resident memory after each member (MiB):", [round(a) for a in after])
    assert after[-1] - after[0] < 100, after


def _record(tmp_path, name, metrics, **extra):
    out = tmp_path / name
    out.mkdir(parents=True)
    (out / "summary.json").write_text(json.dumps({"status": "completed", "steps": 50, "rejected": 7,
                                                  "wall_time": 300.0, "metrics": metrics, **extra}))
    return {"member": name, "status": "completed", "output": str(out)}


def test_a_member_record_keeps_its_most_cavities_and_spaces_only_neighbours(tmp_path):
    """Per member (cavity_members.csv), from hand-made outputs: formation is the first output with
    a cavity, 'most' the first with the largest count (three at t = 2 and again at 3: t = 2), the
    spacing only where two or more cavities have centroids. Session 30's table averaged a single
    cavity's 0.125 (the distance to its own image) into the spacing: D = 2's spacing/2 read 0.0603
    where its one member with two cavities has 0.0431."""
    from solver.studies import _mean_std, member_record

    def m(t, n, spanning=0, spacing=0.125, radius=0.02):
        return {"t": t, "cavities": n, "cavity_spanning": spanning, "cavity_spacing_mean": spacing,
                "cavity_radius_mean": radius, "cavity_aspect_mean": 2.5, "cavity_circularity_mean": 0.97,
                "packing_phi_s": 0.67}
    three = _record(tmp_path, "D=5/seed=001", [m(0, 0), m(1, 1), m(2, 3, spacing=0.06), m(3, 3, spacing=0.07),
                                                m(4, 2, spacing=0.08, radius=0.03)])
    one = _record(tmp_path, "D=5/seed=002", [m(0, 0), m(1.5, 1), m(4, 1, radius=0.025)])
    band = _record(tmp_path, "D=5/seed=003", [m(0, 0), m(2.5, 2, spacing=0.125), m(4, 2, spanning=1, radius=0.04)])
    none = _record(tmp_path, "D=5/seed=004", [m(0, 0), m(4, 0, radius=0.0)])
    a, b, c, d = (member_record(5.0, r, 2) for r in (three, one, band, none))
    assert (a["seed"], a["formation_t"], a["formation_cavities"]) == (1, 1, 1)
    assert (a["most_t"], a["most_cavities"], a["most_spacing"]) == (2, 3, 0.06)
    assert (a["t"], a["cavities"], a["spacing"], a["width"]) == (4, 2, 0.08, 0.06)
    assert (b["most_cavities"], b["most_spacing"], b["spacing"], b["width"]) == (1, None, None, 0.05)
    assert (c["most_spacing"], c["spacing"], c["aspect"], c["spanning"]) == (0.125, None, 2.5, 1)
    assert (d["formation_t"], d["most_t"], d["width"], d["aspect"], d["spacing"]) == (None, None, None, None, None)
    assert (a["steps"], a["rejected"], a["wall_time"], a["status"]) == (50, 7, 300.0, "completed")
    mean, std, n = _mean_std(r["spacing"] for r in (a, b, c, d))
    assert (mean, std, n) == (0.08, 0.0, 1)
    assert _mean_std(r["most_cavities"] for r in (a, b, c, d)) == pytest.approx((1.5, 1.118034, 4))
    assert np.isnan(_mean_std([None, None])[0])


def test_the_coarsening_curves_average_each_output_over_the_members_that_have_it():
    """cavity_coarsening.csv from hand-made outputs: the count at each output time over the
    members written there (0 for one without a cavity), the area over those with a cavity; a time
    only one member wrote (its own window) averages that one; D's apart."""
    from solver.studies import coarsening_curves

    def m(t, n, area=0.0):
        return {"t": t, "cavities": n, "cavity_area_mean": area}
    series = {2.0: [[m(1e-3, 0), m(2e-3, 1, 0.002), m(1.0 - 1e-16, 1, 0.0024), m(1.0, 1, 0.0024)],
                    [m(1e-3, 1, 0.001), m(2e-3, 1, 0.004), m(3e-3, 2, 0.003), m(1.0, 1, 0.0026)]],
              5.0: [[m(1e-4, 3, 0.0005)]]}
    rows = coarsening_curves(series, 2)
    at = {(r["D"], r["t"]): r for r in rows}
    assert [(r["D"], r["t"]) for r in rows] == [(2.0, 1e-3), (2.0, 2e-3), (2.0, 3e-3), (2.0, 1.0), (5.0, 1e-4)]
    r = at[2.0, 1e-3]
    assert (r["members"], r["cavities_mean"], r["cavities_std"], r["size_mean"], r["sized"]) == (2, 0.5, 0.5, 0.001, 1)
    r = at[2.0, 2e-3]
    assert (r["cavities_mean"], r["size_mean"], r["size_std"], r["sized"]) == pytest.approx((1.0, 0.003, 0.001, 2))
    assert (at[2.0, 3e-3]["members"], at[2.0, 3e-3]["cavities_mean"]) == (1, 2.0)
    assert (at[2.0, 1.0]["members"], at[2.0, 1.0]["size_mean"]) == (2, pytest.approx(0.0025))   # one output each
    assert np.isnan(coarsening_curves({2.0: [[m(1e-3, 0)]]}, 2)[0]["size_mean"])
    # 1D: the width
    assert coarsening_curves({2.0: [[{"t": 1.0, "cavities": 3, "cavity_width_mean": 0.02}]]}, 1)[0]["size_mean"] == 0.02
