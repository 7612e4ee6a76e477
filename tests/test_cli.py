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


@pytest.mark.parametrize("command", [["sweep", "deformability"], ["study", "cavity-size", "--D", "2", "--members", "1"]])
@pytest.mark.parametrize("n", [2, 0])
def test_ranks_per_run_beyond_the_launch_refused(tmp_path, command, n):
    """--ranks-per-run 2 on a 1-rank launch (no mpirun) is refused before anything runs, not run
    on 1 rank per member without a word (session 26: a study meant for 2 ranks ran on 1)."""
    out = tmp_path / "out"
    p = run_cli(*command, "--ranks-per-run", str(n), "--output", str(out), check=False)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--ranks-per-run {n}" in lines[0], p.stderr
    assert (n == 0) or "mpirun -n 2" in lines[0], p.stderr
    assert not out.exists()
