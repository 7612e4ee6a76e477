"""The steady compaction without a cavity against the boundary-value problem of
tests/oracle/steady_compaction.py, written from the printed equations: the 1D liquid-solid model
(compaction scene) and the deforming-skeleton model (poromechanics) on an interval.

kappa_c = 1e4 keeps the skeleton undamaged (d ~ 1e-5), so the oracle's stiffness is exact; the
fourth-order (Gamma2) term is what is tested: its boundary layers of width ~ sqrt(Gamma2) at
both ends. With u_s in Q2 (mesh.degree = 1) the deforming-skeleton model misses the BVP by
4e-4 there whatever the mesh (docs/model.md): that test fails for degree 1."""
import numpy as np
import pytest
from mpi4py import MPI

from engine import fields, records, scene
from conftest import run_scenes
from oracle.steady_compaction import solve

SETS = ["Gamma2=1e-3", "kappa_c=1e4", "Theta=0.5", "time.outputs=2"]


def _steady_error(tmp_path_factory, name, extra):
    out = run_scenes(tmp_path_factory, "steady", {"run": scene.load(name, SETS + extra)}) + "/run"
    if MPI.COMM_WORLD.rank != 0:
        return None
    assert "steady state" in records.read_summary(out)["reason"]
    t, x, v = fields.read(out, "phi")
    ref = solve(Gamma2=1e-3)(x)
    err = float(np.max(np.abs(v[-1] - ref)))
    print(f"{name} {extra}: max |phi - BVP| = {err:.2e} (phi from {ref.min():.4f} to {ref.max():.4f})")
    return err


def test_liquid_solid_against_bvp(tmp_path_factory):
    err = _steady_error(tmp_path_factory, "compaction", ["mesh.cells=400"])
    if err is not None:
        assert err < 3e-5     # measured 1.2e-5


def test_deforming_skeleton_against_bvp_high_order(tmp_path_factory):
    """u_s in Q3, the fractions and potentials in Q3, mu_l in Q2 (the scenes' mesh.degree = 2).
    Measured (session 28): 2.0e-6 at 50 cells, 5.2e-8 at 100, 8.3e-10 at 200 (order 5-6). Here the
    damage (d ~ 1e-5 at kappa_c = 1e4, a 2e-5 softer skeleton than the oracle's) and the steady
    criterion (1e-7) would each leave more than that: kappa_c = 1e8 and steady_tol = 1e-10. The
    equilibrium tested with the solid's motion and mu_l div zeta (before session 28) gave order 2:
    2.2e-5, 5.0e-6, 1.2e-6 (the energy law's note, tests/test_energy_law.py)."""
    errs = [_steady_error(tmp_path_factory, "compaction-2d",
                          ["mesh.domain=[0.0, 1.0]", f"mesh.cells={n}", "mesh.degree=2", "kappa_c=1e8",
                           "time.steady_tol=1e-10"]) for n in (100, 200)]
    if errs[0] is not None:
        assert errs[0] < 2e-7 and errs[1] < 1e-8
        assert errs[0] / errs[1] > 16.0           # order > 4
