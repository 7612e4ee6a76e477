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


