"""The steady compaction without a cavity (Theta near 1: the skeleton keeps its tensile
stiffness) against the boundary-value problem of tests/oracle/steady_compaction.py, written from
the printed equations: the 1D liquid-solid model (compaction scene) and the deforming-skeleton
model (poromechanics) on an interval."""
import numpy as np
import pytest
from mpi4py import MPI

from engine import fields, records, scene
from oracle.steady_compaction import solve

SETS = ["Gamma2=1e-3", "Theta=0.999", "time.outputs=2", "mesh.cells=400"]


@pytest.mark.parametrize("name,extra,tol", [
    ("compaction", [], 1e-4),
    # the deforming-skeleton model: its steady state differs by 4e-4 in boundary layers of
    # width ~sqrt(Gamma2) at both ends (mesh-independent; an open question of issue 11)
    ("compaction-2d", ["mesh.domain=[0.0, 1.0]"], 6e-4)])
def test_steady_state_against_bvp(tmp_path_factory, name, extra, tol):
    from solver.run import run
    comm = MPI.COMM_WORLD
    out = comm.bcast(str(tmp_path_factory.mktemp("steady")) if comm.rank == 0 else None, root=0)
    sc = scene.load(name, SETS + extra)
    assert run(sc, out, quiet=True, comm=comm) == 0
    if comm.rank != 0:
        return
    assert "steady state" in records.read_summary(out)["reason"]
    t, x, v = fields.read(out, "phi")
    ref = solve(Gamma2=1e-3)(x)      # undamaged: Theta = 0.999 changes the tension stiffness by 0.1 %
    err = np.max(np.abs(v[-1] - ref))
    print(f"{name}: max |phi - BVP| = {err:.2e} (phi from {ref.min():.4f} to {ref.max():.4f})")
    assert err < tol
