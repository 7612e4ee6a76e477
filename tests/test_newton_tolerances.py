"""Newton's tolerances as PETSc receives them: tied to the time tolerances (engine.stepping.
newton_tolerances: snes_rtol = 1e-2 solver.rtol, snes_atol = solver.newton_atol_ratio
solver.atol, never tighter than 1e-9 / 1e-10), the ratio 1e-4 by default and 1e-3 in cavity-2d
(the box's residual, an integral against test functions on h^2 cells, is far smaller than the
interval's for the same defect: README, *Cost, and where the time goes*), a scene's own
[solver.petsc] and the command line winning over both."""
from __future__ import annotations

import pytest
from mpi4py import MPI

from engine import scene, stepping
from engine.problem import build


def _tolerances(name, sets):
    sc = scene.load(name, sets)
    pb = build(sc, MPI.COMM_WORLD)
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, sc.solver["dt0"])
    rtol, atol, _, _ = ts.getSNES().getTolerances()
    ts.destroy()
    return rtol, atol


@pytest.mark.parametrize("name, sets, expected", [
    ("gas-liquid", ["mesh.cells=50"], (1e-2 * 1e-5, 1e-4 * 1e-5)),           # the scene's tolerance 1e-5
    ("gas-liquid", ["mesh.cells=50", "solver.atol=1e-3", "solver.newton_atol_ratio=1e-2"], (1e-7, 1e-5)),
    ("gas-liquid", ["mesh.cells=50", "solver.rtol=1e-9", "solver.atol=1e-9"], (1e-9, 1e-10)),   # the floors
    ("cavity-2d", ["mesh.cells=[2, 2]"], (1e-6, 1e-7)),                       # tolerance 1e-4, ratio 1e-3
    ("cavity-2d", ["mesh.cells=[2, 2]", "solver.petsc.snes_atol=3e-9"], (1e-6, 3e-9)),
])
def test_newton_tolerances_follow_the_time_tolerances(name, sets, expected):
    assert _tolerances(name, sets) == pytest.approx(expected, rel=1e-12)


def test_the_ratio_must_be_positive():
    with pytest.raises(scene.SceneError, match="newton_atol_ratio"):
        scene.load("gas-liquid", ["solver.newton_atol_ratio=0"])
