"""PCFIELDSPLIT on the model's blocks (transport | damage) gives the same run as the direct solver."""
import numpy as np

from conftest import run_cli, serial_only, summary
from engine import fields

pytestmark = serial_only

FS = ["--set", "solver.linear='fieldsplit'"]
ARGS = ["run", "cavity", "--set", "time.t_end=0.002", "--set", "mesh.cells=500", "--set", "initial.grid=500",
        "--quiet"]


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


def test_fieldsplit_needs_a_block_split():
    p = run_cli("run", "gas-liquid", *FS, "--quiet", check=False)
    assert p.returncode == 2 and "solver.linear" in p.stderr and "no block split" in p.stderr
