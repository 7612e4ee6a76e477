"""Input that must be refused before anything runs: one line naming the key, exit 2, no
traceback, no output directory (the reliability issue's items 8-12)."""
import json

import pytest

from conftest import run_cli, serial_only
from engine import scene
from engine.scene import SceneError


def refused(name, sets, key):
    """load() refuses the scene with a one-line message that names key; returns the message."""
    with pytest.raises(SceneError) as e:
        scene.load(name, sets)
    msg = str(e.value)
    assert key in msg and "\n" not in msg, msg
    return msg


def one_line_exit_2(p, key):
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and key in lines[0], p.stderr
    assert "Traceback" not in p.stderr


# ---- 8: the scene name is the default output directory output/<name>: a plain name only

@pytest.mark.parametrize("name", ["../..", "..", ".", "/tmp/abs", "a/b", "", "x" * 101, "a b", "a\\b"])
def test_scene_name_must_be_plain(name):
    refused("cavity", [f"name={json.dumps(name)}"], "name")   # a JSON string is a TOML string


def test_plain_scene_names_pass():
    assert scene.load("cavity", ['name="cav-2.b_C"']).name == "cav-2.b_C"


def test_scene_file_with_path_name_refused(tmp_path):
    text = scene.available()["cavity"].read_text().replace('name = "cavity"', 'name = "/var/tmp/ppf-escape"')
    (tmp_path / "s.toml").write_text(text)
    refused(str(tmp_path / "s.toml"), [], "name")


@serial_only
def test_cli_path_name_writes_nothing(tmp_path):
    # without --output the run would write output/<name> relative to the working directory
    p = run_cli("run", "cavity", "--set", 'name="../.."', check=False, cwd=tmp_path, timeout=120)
    one_line_exit_2(p, "name")
    assert list(tmp_path.iterdir()) == []


# ---- 9: every float finite (no key accepts inf or nan)

FLOATS = ["D=inf", "Gamma1=inf", "mesh.domain=[0.0, inf]", "time.t_end=inf", "solver.rtol=inf",
          "solver.dt0=inf", "solver.dt_max=inf", "time.steady_tol=inf", "checkpoint.every_seconds=inf",
          "time.output_times=[0.5, inf]", "D=nan", "chi_gl=-inf", "time.t_end=1e400"]
# a parameter given as an expression that is not finite (Lambda_d = "D*1e400"): see test_bad_expressions


@pytest.mark.parametrize("item", FLOATS)
def test_non_finite_refused(item):
    key = item.split("=")[0]
    refused("cavity", [item], key if "." in key else f"parameters.{key}")


@serial_only
@pytest.mark.parametrize("item", ["solver.rtol=inf", "time.steady_tol=inf", "mesh.domain=[0.0, inf]"])
def test_cli_non_finite(tmp_path, item):
    out = tmp_path / "out"
    p = run_cli("run", "cavity", "--set", item, "--output", str(out), check=False, timeout=120)
    one_line_exit_2(p, item.split("=")[0])
    assert not out.exists()


# ---- 10: expressions: bounded, errors reported with the key, booleans are not numbers, any order

@pytest.mark.parametrize("expr, what", [
    ("1/0", "division by zero"), ("(-1)**0.5", "not a real number"), ("10**10**10", "exponent"),
    ("D*1e400", "finite"), ("1e400", "finite"), ("D**1000", "exponent"), ("1e300*1e300", "finite"), ("1e200**2", "finite"),
    ("+".join(["1"] * 20000), "too long"), ("-" * 150 + "1", "too large"),
    ("True", "not a number"), ("False + 1", "not a number"), ("D if D else 1", "only numbers"),
    ("__import__('os')", "only numbers"), ("nosuch * 2", "not a numeric parameter"),
])
def test_bad_expressions(expr, what):
    msg = refused("cavity", [f"Lambda_d={expr}"], "parameters.Lambda_d")
    assert what in msg, msg


def test_expressions_resolve_in_any_order():
    # Gamma1 comes before Lambda_d in the file; it refers to Lambda_d, an expression itself
    s = scene.load("cavity", ["Gamma1=Lambda_d * 2", "Lambda_d=kappa_c * 1e-4"])
    assert s.parameters["Lambda_d"] == 1e-4 * 1e-4
    assert s.parameters["Gamma1"] == 2 * 1e-4 * 1e-4
    s = scene.load("cavity", ["Gamma1=Gamma2 * 2", "Gamma2=Gamma3 * 3", "Gamma3=kappa_c"])
    assert s.parameters["Gamma1"] == pytest.approx(6e-4, rel=1e-15)
    assert scene.load("compaction").parameters["Lambda_d"] == pytest.approx(0.1 * 1e-4)


@pytest.mark.parametrize("sets, keys", [
    (["Gamma1=Gamma2", "Gamma2=Gamma1"], ["parameters.Gamma1", "parameters.Gamma2"]),
    (["Gamma1=Gamma1 * 2"], ["parameters.Gamma1"]),
    (["Gamma1=Gamma2", "Gamma2=Gamma3", "Gamma3=2 * Gamma1 + kappa_c"],
     ["parameters.Gamma1", "parameters.Gamma2", "parameters.Gamma3"]),
])
def test_expression_cycles(sets, keys):
    msg = refused("cavity", sets, keys[0])
    assert "cycle" in msg and all(k in msg for k in keys), msg


@serial_only
@pytest.mark.parametrize("expr", ["D*1e400", "1/0", "(-1)**0.5", "10**10**10", "+".join(["1"] * 20000), "True"])
def test_cli_bad_expression(tmp_path, expr):
    out = tmp_path / "out"
    p = run_cli("run", "cavity", "--set", f"Lambda_d={expr}", "--output", str(out), check=False, timeout=120)
    one_line_exit_2(p, "parameters.Lambda_d")
    assert not out.exists()


# ---- 11: memory estimate from the number of unknowns and the Jacobian's nonzeros

def test_unknowns_by_hand():
    s = scene.load("cavity")
    assert scene.unknowns(s) == 1000 * 5           # periodic: cells x degree x fields (three-phase: 5)
    g = scene.load("gas-liquid", ["mesh.cells=300", "mesh.degree=3"])
    assert scene.unknowns(g) == 300 * 3 * 2
    # cavity-2d, 32 x 32 periodic, mesh.degree 2: u_s (2 components), phi_g, phi, nu_g, nu_l, d at
    # degree 3 (96 nodes per side), mu_l at degree 2 (64); the frame of the means' multipliers: one
    # per component of u_s and one of mu_l
    assert scene.unknowns(scene.load("cavity-2d")) == 2 * 96 ** 2 + 5 * 96 ** 2 + 64 ** 2 + 3
    assert scene.unknowns(scene.load("cavity-2d", ["solver.frame=pin"])) == 2 * 96 ** 2 + 5 * 96 ** 2 + 64 ** 2


@serial_only
@pytest.mark.parametrize("name, sets", [("cavity-2d", ["mesh.cells=[8, 8]"]),      # periodic
                                        ("compaction-2d", ["mesh.cells=[6, 4]"]),  # faces, no period
                                        ("pfhub-1a", ["mesh.cells=[10, 10]"])])
def test_unknowns_are_dolfinx_s(name, sets):
    """The count the estimate uses is the built problem's: its space's dofs less the periodic
    constraint's slaves (and the frame of the means' tied multiplier dofs)."""
    from mpi4py import MPI

    from engine.problem import build
    sc = scene.load(name, sets)
    p = build(sc, MPI.COMM_WORLD)
    im = p.V.dofmap.index_map
    assert scene.unknowns(sc) == im.size_global * p.V.dofmap.index_map_bs - len(p.mpc.slaves)


#: peak resident memory of 1-rank runs on this machine (summary.json peak_memory_mib, a fresh
#: process each): the estimate must stay within a factor of 3 below and 1.5 above them
MEASURED_MIB = [
    ("cavity", ["mesh.cells=100000"], 936),                 # the fit's own (session 4)
    ("cavity-2d", ["mesh.cells=[8, 8]"], 290),             # /var/tmp/s15/box8
    ("cavity-2d", ["mesh.cells=[20, 20]", "mesh.domain=[[0.0, 0.078125], [0.0, 0.078125]]"], 1103),
    ("cavity-2d", [], 2611),                               # the D = 2 study's first members
    ("cavity-2d", ["mesh.cells=[48, 48]"], 4458),           # session 16, D = 5 on 48 x 48
    ("cavity-2d", ["mesh.cells=[64, 64]", "mesh.domain=[[0.0, 0.25], [0.0, 0.25]]"], 11228),  # session 19
    ("cavity-3d", ["mesh.cells=[4, 4, 4]"], 905),           # the 3D test's box
    ("cavity-3d", [], 6582),                               # session 17, 8 x 8 x 8
    ("pfhub-1a", [], 524),                                 # README, PFHub 1a cost
    ("pfhub-1a", ["mesh.cells=[700, 700]"], 5.1 * 1024),    # README, strong scaling
]


@pytest.mark.parametrize("name, sets, mib", MEASURED_MIB)
def test_estimate_against_measured_peaks(name, sets, mib, monkeypatch):
    """(The old estimate, 1630 bytes per unknown of cells x degree^dim x fields, gave 0.08 of the
    default cavity-2d box's peak and 0.025 of cavity-3d's.)"""
    monkeypatch.setattr(scene, "available_memory", lambda: 10 ** 18)
    est = scene.estimate_memory(scene.load(name, sets)) / 2 ** 20
    assert mib / 3 < est < 1.5 * mib, (est, mib)


def test_huge_mesh_refused():
    msg = refused("cavity", ["mesh.cells=1000000000"], "mesh.cells")
    assert "estimate" in msg and "available" in msg


def test_memory_check_uses_available_memory(monkeypatch):
    s = scene.load("cavity")
    monkeypatch.setattr(scene, "available_memory", lambda: scene.estimate_memory(s) - 1)
    refused("cavity", [], "mesh.cells")
    monkeypatch.setattr(scene, "available_memory", lambda: 10 ** 18)
    assert scene.load("cavity", ["mesh.cells=1000000000"]).mesh["cells"] == 10 ** 9


def test_available_memory_is_sane():
    assert 10 ** 8 < scene.available_memory() < 10 ** 15


@serial_only
def test_cli_huge_mesh(tmp_path):
    out = tmp_path / "out"
    p = run_cli("run", "cavity", "--set", "mesh.cells=1000000000", "--output", str(out), check=False, timeout=120)
    one_line_exit_2(p, "mesh.cells")
    assert not out.exists()


# ---- 12: paths and PETSc arguments

def test_scene_path_is_a_directory(tmp_path):
    msg = refused(str(tmp_path), [], "is a directory")
    assert str(tmp_path) in msg


def test_scene_file_not_text(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00binary")
    refused(str(tmp_path / "bin.toml"), [], "bin.toml")


@serial_only
def test_cli_scene_is_directory(tmp_path):
    p = run_cli("run", str(tmp_path), "--output", str(tmp_path / "out"), check=False, timeout=120)
    one_line_exit_2(p, "is a directory")
    assert not (tmp_path / "out").exists()


@serial_only
@pytest.mark.parametrize("where", ["under-a-file", "is-a-file", "read-only"])
def test_cli_unwritable_output(tmp_path, where):
    (tmp_path / "f").write_text("x")
    out = {"under-a-file": tmp_path / "f" / "out", "is-a-file": tmp_path / "f",
           "read-only": "/sys/porous-pf-out"}[where]
    p = run_cli("run", "gas-liquid", "--set", "mesh.cells=50", "--output", str(out), check=False, timeout=120)
    one_line_exit_2(p, "--output")
    assert (tmp_path / "f").read_text() == "x"


@serial_only
@pytest.mark.parametrize("petsc", [["-options_file", "/etc/passwd"], ["-options_file", "/nonexistent/opts"]])
def test_cli_bad_petsc_arguments(tmp_path, petsc):
    out = tmp_path / "out"
    p = run_cli("run", "gas-liquid", "--set", "mesh.cells=50", "--output", str(out), "--", *petsc,
                check=False, timeout=120)
    one_line_exit_2(p, "PETSc")
    assert petsc[1] in p.stderr
    assert not out.exists()


@serial_only
def test_cli_petsc_arguments_on_run_and_restart(tmp_path):
    # good options still reach PETSc, on a run and on a restart (which imports dolfinx early)
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    p = run_cli("run", "gas-liquid", "--set", "mesh.cells=50", "--set", "time.t_end=1e-4", "--quiet",
                "--output", str(a), "--", "-ts_monitor", timeout=300)
    assert (a / "summary.json").is_file() and "TS dt" in p.stdout
    p = run_cli("run", "--restart", str(a), "--set", "time.t_end=1.05e-4", "--quiet", "--output", str(b),
                "--", "-ts_monitor", timeout=300)
    assert (b / "summary.json").is_file() and "TS dt" in p.stdout
    p = run_cli("run", "--restart", str(a), "--output", str(c), "--", "-options_file", "/etc/passwd",
                check=False, timeout=300)
    one_line_exit_2(p, "PETSc")
    assert not c.exists()


@serial_only
@pytest.mark.parametrize("what", ["missing", "garbage"])
def test_cli_restart_not_a_checkpoint(tmp_path, what):
    ck = tmp_path / "ck"
    if what == "garbage":
        (ck / "state.bp").mkdir(parents=True)
        (ck / "meta.json").write_text("{not json")
    p = run_cli("run", "--restart", str(ck), "--output", str(tmp_path / "out"), check=False, timeout=300)
    one_line_exit_2(p, "--restart")
    assert not (tmp_path / "out").exists()


def test_poromechanics_warns_below_its_consistent_degree():
    """mesh.degree = 1 (u_s in Q2) is accepted for the deforming skeleton, with a warning that
    names the inconsistency; degree 2 (the scenes' default) loads silently."""
    import warnings
    from engine import scene
    with pytest.warns(UserWarning, match="mesh.degree = 1: model 'poromechanics' is not consistent"):
        scene.load("compaction-2d", ["mesh.degree=1"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene.load("compaction-2d", [])


# ---- boundary conditions per face (the deforming skeleton's [boundary] table)

@pytest.mark.parametrize("sets, key", [
    (["boundary.middle.skeleton=\"fixed\""], "boundary.middle"),
    (["boundary.front.skeleton=\"fixed\""], "boundary.front"),                # no z faces in 2D
    (["boundary.top.skeleton=\"glued\""], "boundary.top.skeleton"),
    (["boundary.top.colour=1"], "boundary.top.colour"),
    (["boundary.right.liquid=\"sealed\""], "no face is drained"),
    (["boundary.left.skeleton=\"free\"", "boundary.right.skeleton=\"free\""], "direction 0"),
    (["boundary.top.load=0.0", "boundary.top.ramp=0.0", "boundary.top.skeleton=\"plate\"",
      "boundary.left.skeleton=\"fixed\""], "boundary.left"),                  # a fixed face pins the plate
    (["boundary.top.ramp=0.0"], "ramp"),                                     # a step load cannot start
    (["boundary.bottom.load=1.0"], "boundary.bottom"),                       # a load without a plate
    (["boundary.top.ramp=-1.0"], "boundary.top.ramp"),
    (["mesh.periodic=[false, true]"], "periodic in that direction"),        # no faces along y then
    (["boundary.top.load=\"x\""], "boundary.top.load"),
])
def test_bad_boundary_refused(sets, key):
    refused("mandel-2d", sets, key)


def test_boundary_on_a_model_without_choices_refused():
    refused("cavity", ["boundary.left.liquid=\"drained\""], "[boundary]")


def test_boundary_defaults_and_set():
    """Faces not named keep the model's defaults (the compaction of Fig. FDD); --set reaches
    one face's key."""
    b = scene.load("inlet-2d").boundary
    assert b["left"] == {"skeleton": "fixed", "liquid": "inflow", "load": 0.0, "ramp": 0.0}
    assert b["right"]["liquid"] == "drained" and b["top"]["skeleton"] == "rollers"
    assert scene.load("mandel-2d", ["boundary.top.load=2e-4"]).boundary["top"]["load"] == 2e-4
    assert set(scene.load("compaction-2d", ["mesh.periodic=[false, true]"]).boundary) == {"left", "right"}


@serial_only
def test_restart_of_a_checkpoint_that_predates_a_parameter(tmp_path):
    """A checkpoint written before its model gained a parameter (here lambda_lat: cavity-2d's
    stored scene without it) restarts with the value that reproduces the physics it ran
    (engine.scene.NEUTRAL, 1: the uniaxial base) and says so; another value is refused."""
    a = tmp_path / "a"
    run_cli("run", "cavity-2d", "--set", "mesh.domain=[0.0, 0.25]", "--set", "mesh.cells=16",
            "--set", "lambda_lat=1", "--set", "time.t_end=1e-7", "--set", "time.output_times=[1e-7]",
            "--quiet", "--output", str(a), timeout=300)
    for meta in a.glob("checkpoints/step-*/meta.json"):
        m = json.loads(meta.read_text())
        del m["scene"]["parameters"]["lambda_lat"]
        meta.write_text(json.dumps(m))
    p = run_cli("run", "--restart", str(a), "--set", "time.t_end=2e-7", "--quiet", timeout=300)
    assert "predates parameters.lambda_lat" in p.stderr and "lambda_lat = 1.0" in p.stderr
    assert json.loads((a / "summary.json").read_text())["status"] == "completed"
    p = run_cli("run", "--restart", str(a), "--set", "lambda_lat=0.9", "--set", "time.t_end=3e-7",
                check=False, timeout=300)
    one_line_exit_2(p, "lambda_lat")


def test_stop_when_must_be_a_metric_of_the_model():
    msg = refused("cavity", ["time.stop_when=domains"], "time.stop_when")
    assert "cavities" in msg                     # names the model's metrics
    assert scene.load("cavity", ["time.stop_when=cavities"]).time["stop_when"] == "cavities"
    refused("cavity", ["time.stop_after=1e-4"], "time.stop_after")      # a delay after no event
    refused("cavity", ["time.stop_when=cavities", "time.stop_after=-1e-4"], "time.stop_after")
