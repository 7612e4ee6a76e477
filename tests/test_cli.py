"""The command line: bad input stops early (one line, exit 2, no output); help everywhere."""
import pytest

from conftest import run_cli, serial_only

pytestmark = serial_only


@pytest.mark.parametrize("args, key", [
    (["--set", "colour=red"], "colour"),
    (["--set", "mesh.cells=ten"], "mesh.cells"),
    (["--set", "Gamma1=-1"], "parameters.Gamma1"),
    (["--set", "initial.phi_g=1.2"], "initial.phi_g"),
    (["--set", "initial.phi_g=0"], "initial.phi_g"),
    (["--set", "time.t_end=-1"], "time.t_end"),
    (["--set", "phi0=0.5"], "parameters.phi0"),
])
def test_bad_input_one_line_no_output(tmp_path, args, key):
    out = tmp_path / "out"
    p = run_cli("run", "gas-liquid", *args, "--output", str(out), check=False)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], p.stderr
    assert not out.exists()


def test_unknown_scene_file(tmp_path):
    p = run_cli("run", str(tmp_path / "missing.toml"), "--output", str(tmp_path / "o"), check=False)
    assert p.returncode == 2 and "missing.toml" in p.stderr
    assert not (tmp_path / "o").exists()


def test_help_and_scenes():
    for args in (["--help"], ["run", "--help"], ["scenes", "--help"], ["plot", "--help"]):
        assert run_cli(*args).stdout.strip()
    assert "gas-liquid" in run_cli("scenes").stdout
