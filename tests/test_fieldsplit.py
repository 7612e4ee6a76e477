"""PCFIELDSPLIT on the model's blocks gives the same run as the direct solver: transport | damage
(cavity), and the Schur complement on the potential (gas-liquid)."""
import numpy as np

from conftest import run_cli, serial_only, summary
from engine import fields

pytestmark = serial_only

FS = ["--set", "solver.linear='fieldsplit'"]
# a fresh Jacobian per Newton iteration (the cavity scene's modified Newton refreshes on a
# contraction threshold, which round-off differences of the linear solvers can flip)
ARGS = ["run", "cavity", "--set", "time.t_end=0.002", "--set", "mesh.cells=500", "--set", "initial.grid=500",
        "--set", "solver.jacobian='fresh'", "--quiet"]


def test_fieldsplit_equals_direct(tmp_path):
    run_cli(*ARGS, "--output", str(tmp_path / "lu"))
    for ranks in (1, 2):
        out = tmp_path / f"fs{ranks}"
        run_cli(*ARGS, *FS, "--output", str(out), ranks=ranks)
        s = summary(out)
        assert s["status"] == "completed"
        assert s["linear_iterations"] > s["newton_iterations"]        # the Krylov solver did work
        for name in ("phi_g", "phi_s", "d"):
            _, _, a = fields.read(tmp_path / "lu", name)
            _, _, b = fields.read(out, name)
            assert np.abs(a - b).max() < 1e-6, (ranks, name, np.abs(a - b).max())


def test_schur_fieldsplit_equals_direct(tmp_path):
    args = ["run", "gas-liquid", "--set", "mesh.cells=200", "--set", "initial.grid=200", "--set", "Gamma1=1e-3",
            "--set", "time.t_end=0.005", "--quiet"]
    run_cli(*args, "--output", str(tmp_path / "lu"))
    run_cli(*args, *FS, "--output", str(tmp_path / "fs"), ranks=2)
    assert summary(tmp_path / "fs")["linear_iterations"] > summary(tmp_path / "fs")["newton_iterations"]
    _, _, a = fields.read(tmp_path / "lu", "phi_g")
    _, _, b = fields.read(tmp_path / "fs", "phi_g")
    assert np.abs(a - b).max() < 1e-6, np.abs(a - b).max()
