"""PCFIELDSPLIT on the model's blocks (transport | damage) gives the same run as the direct solver."""
import numpy as np

from conftest import run_cli, serial_only, summary
from solver import fields

pytestmark = serial_only

FS = ["--", "-ksp_type", "gmres", "-ksp_rtol", "1e-12", "-pc_type", "fieldsplit",
      "-pc_fieldsplit_type", "multiplicative",
      "-fieldsplit_transport_ksp_type", "preonly", "-fieldsplit_transport_pc_type", "lu",
      "-fieldsplit_damage_ksp_type", "preonly", "-fieldsplit_damage_pc_type", "jacobi"]
ARGS = ["run", "cavity", "--set", "time.t_end=0.002", "--set", "mesh.cells=500", "--set", "initial.grid=500",
        "--quiet"]


def test_fieldsplit_equals_direct(tmp_path):
    run_cli(*ARGS, "--output", str(tmp_path / "lu"))
    for ranks in (1, 2):
        out = tmp_path / f"fs{ranks}"
        run_cli(*ARGS, "--output", str(out), *FS, ranks=ranks)
        s = summary(out)
        assert s["status"] == "completed"
        assert s["linear_iterations"] > s["newton_iterations"]        # the Krylov solver did work
        for name in ("phi_g", "phi_s", "d"):
            _, _, a = fields.read(tmp_path / "lu", name)
            _, _, b = fields.read(out, name)
            assert np.abs(a - b).max() < 1e-6, (ranks, name, np.abs(a - b).max())
