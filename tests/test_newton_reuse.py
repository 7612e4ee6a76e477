"""Keeping the LU factorisation across Newton iterations (solver.jacobian, engine.stepping.FactorReuse)
against the plain Newton method with a fresh Jacobian and LU per iteration, on the cavity scene
through the cavities' opening (t = 4e-3), where the damage switches on and Newton works hardest.

reuse-lu solves the same Newton systems (GMRES to 1e-8 on the current Jacobian), so its steps
and results must be the fresh method's; matrix-free solves them inexactly (GMRES to 1e-5 on
finite-difference products of the residual), so its steps must be the fresh method's within 2 %
and its results within the Newton tolerance; modified Newton (the Jacobian kept as well) takes other
iterates and steps, so its results must agree within the scene's accuracy (README "Presets":
count exact, packing phi_s within 1e-3, width within 3 %)."""
import numpy as np
import pytest

from conftest import run_scenes
from engine import records, scene
from engine.stepping import FactorReuse

EARLY = ["time.t_end=0.004", "time.output_times=[0.001, 0.002, 0.004]"]
MODES = ("fresh", "reuse-lu", "matrix-free", "modified-newton")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = run_scenes(tmp_path_factory, "reuse", {
        j: scene.load("cavity", EARLY + [f"solver.jacobian={j}"]) for j in MODES})
    return {j: records.read_summary(f"{base}/{j}") for j in MODES}


def _metrics(s):
    return {round(m["t"], 9): m for m in s["metrics"] if m["t"] > 0}


def test_kept_lu_takes_the_fresh_newton_steps(runs):
    """Measured (1 rank): 197 steps (43 rejected) and 906 Newton iterations in both; 251
    factorisations against 906, 7.4 GMRES iterations per Newton iteration; packing equal to 1e-13."""
    f, r = runs["fresh"], runs["reuse-lu"]
    assert r["status"] == "completed"
    assert (r["steps"], r["rejected"]) == (f["steps"], f["rejected"])
    assert abs(r["newton_iterations"] - f["newton_iterations"]) <= 0.02 * f["newton_iterations"]
    assert f["factorisations"] == f["jacobian_assemblies"]
    assert r["factorisations"] < 0.5 * r["newton_iterations"]      # the LU was kept ...
    assert r["factorisations"] > 1                                 # ... and refreshed
    assert r["linear_iterations"] > 2 * r["newton_iterations"]     # GMRES did the rest
    mf, mr = _metrics(f), _metrics(r)
    for t in mf:
        assert mr[t]["cavities"] == mf[t]["cavities"]
        assert mr[t]["packing_phi_s"] == pytest.approx(mf[t]["packing_phi_s"], abs=1e-8)
        assert mr[t]["cavity_width_mean"] == pytest.approx(mf[t]["cavity_width_mean"], abs=1e-9)


def test_matrix_free_assembles_only_the_preconditioner(runs):
    """The Jacobian assembled only where the LU is refreshed, GMRES on finite-difference
    products otherwise; the steps and results of the fresh method (the Newton tolerance,
    snes_rtol 1e-6, bounds the difference). Measured (1 rank): 197 steps (43 rejected) as fresh,
    922 Newton iterations against 906, 182 Jacobians and factorisations, 5.9 GMRES iterations per
    Newton iteration; counts and widths equal, packing to 7e-8."""
    f, m = runs["fresh"], runs["matrix-free"]
    assert m["status"] == "completed"
    assert m["jacobian_assemblies"] == m["factorisations"] < 0.5 * m["newton_iterations"]
    assert m["linear_iterations"] > 2 * m["newton_iterations"]
    assert abs(m["steps"] - f["steps"]) <= 0.02 * f["steps"]
    assert abs(m["newton_iterations"] - f["newton_iterations"]) <= 0.05 * f["newton_iterations"]
    mf, mm = _metrics(f), _metrics(m)
    for t in mf:
        assert mm[t]["cavities"] == mf[t]["cavities"] >= 6
        assert mm[t]["packing_phi_s"] == pytest.approx(mf[t]["packing_phi_s"], abs=1e-6)
        assert mm[t]["cavity_width_mean"] == pytest.approx(mf[t]["cavity_width_mean"], abs=1e-9)
    for k in ("gas", "solid"):
        assert abs(m["conserved"]["relative_drift"][k]) < 1e-10


def test_modified_newton_keeps_the_scene_accuracy(runs):
    """Measured (1 rank): 324 Jacobians and factorisations against 906 (2006 Newton iterations,
    192 steps); count equal, packing to 3e-6, width to 0.6 % (one cell in one cavity)."""
    f, m = runs["fresh"], runs["modified-newton"]
    assert m["status"] == "completed"
    assert m["jacobian_assemblies"] == m["factorisations"] < 0.6 * f["jacobian_assemblies"]
    assert m["newton_iterations"] > m["jacobian_assemblies"]
    mf, mm = _metrics(f), _metrics(m)
    for t in mf:
        assert mm[t]["cavities"] == mf[t]["cavities"] >= 6
        assert abs(mm[t]["packing_phi_s"] - mf[t]["packing_phi_s"]) < 1e-3
        assert abs(mm[t]["cavity_width_mean"] / mf[t]["cavity_width_mean"] - 1) < 0.03
    for k in ("gas", "solid"):
        assert abs(m["conserved"]["relative_drift"][k]) < 1e-10


class _KSP:
    reason, its = 2, 3

    def getConvergedReason(self):
        return self.reason

    def getIterationNumber(self):
        return self.its


class _SNES:
    def __init__(self):
        self.ksp = _KSP()

    def getKSP(self):
        return self.ksp


class _TS:
    failures = 0

    def getSNESFailures(self):
        return self.failures


@pytest.mark.parametrize("mode", ["reuse-lu", "matrix-free", "modified-newton"])
def test_refresh_rules(mode):
    """When the factorisation is refreshed: after a failed Newton solve (at the retry's first
    iteration), after a poor GMRES solve (reuse-lu), after a poor contraction (modified Newton);
    never otherwise."""
    keeper = object.__new__(FactorReuse)            # the rules only, without a TS
    keeper.ts, keeper.mode, keeper.max_its, keeper.rate = _TS(), mode, 8, 0.5
    keeper.failures, keeper.fnorm, keeper.want = 0, None, False
    snes = _SNES()
    keeper._monitor(snes, 0, 1.0)
    keeper._monitor(snes, 1, 0.1)                    # good contraction, 3 GMRES iterations
    assert not keeper.want
    keeper.ts.failures = 1                           # the solve failed; TS retries
    keeper._monitor(snes, 0, 1.0)
    assert keeper.want
    keeper.want = False
    keeper._monitor(snes, 0, 1.0)                    # the same failure is not counted twice
    assert not keeper.want
    if mode in ("reuse-lu", "matrix-free"):
        snes.ksp.its = 9
        keeper._monitor(snes, 1, 0.1)
        assert keeper.want
        keeper.want, snes.ksp.its, snes.ksp.reason = False, 3, -3     # GMRES stopped at its cap
        keeper._monitor(snes, 2, 0.01)
        assert keeper.want
    else:
        keeper._monitor(snes, 1, 0.6)                # contracted by 0.6 > 0.5
        assert keeper.want


# --- the output re-solves: the LU kept across outputs (engine.problem.KeptFactor) -------------
OUTPUTS = ["time.t_end=0.002", "time.output_times=[%s]" % ", ".join(f"{1e-4 * k:.4f}" for k in range(2, 20))]
RESOLVED = ("d", "nu_g", "nu_l", "phi_g", "phi")


@pytest.fixture(scope="module")
def output_runs(tmp_path_factory):
    """The cavity scene through its opening with 18 interpolated outputs, their algebraic fields
    re-solved: with the kept LU (the default), with a fresh LU at every Newton iteration (the
    plain Newton method: the reference), and with GMRES allowed a single iteration, so that a
    kept LU that is not exact fails and the re-solve falls back to a fresh one."""
    from petsc4py import PETSc

    from engine import problem
    sc = scene.load("cavity", OUTPUTS)
    kept = run_scenes(tmp_path_factory, "outkept", {"kept": sc})
    update = problem.KeptFactor.update

    def fresh(self, J):
        self.want = True
        update(self, J)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(problem.KeptFactor, "update", fresh)
        ref = run_scenes(tmp_path_factory, "outfresh", {"fresh": sc})
    opts = PETSc.Options()
    opts["algebraic_ksp_max_it"] = 1
    try:
        one = run_scenes(tmp_path_factory, "outone", {"one": sc})
    finally:
        opts.delValue("algebraic_ksp_max_it")
    return {"kept": f"{kept}/kept", "fresh": f"{ref}/fresh", "one": f"{one}/one"}


@pytest.mark.parametrize("run", ["kept", "one"])
def test_output_resolves_with_a_kept_lu_equal_fresh_newton(output_runs, run):
    """Measured (1 rank): 5 factorisations for the 19 re-solves (the start's among them) against
    33 with a fresh LU per Newton iteration, the fields at every output equal to 6e-14. With GMRES
    held to one iteration a stale LU fails and the re-solve falls back to a fresh one (16
    factorisations): the same fields, and no output left to TS's interpolant."""
    from engine import fields
    s, f = records.read_summary(output_runs[run]), records.read_summary(output_runs["fresh"])
    assert s["status"] == f["status"] == "completed"
    assert s["outputs_interpolated"] == f["outputs_interpolated"] == []
    assert (s["steps"], s["rejected"]) == (f["steps"], f["rejected"])
    assert [m["t"] for m in s["metrics"]] == [m["t"] for m in f["metrics"]]
    n_kept, n_fresh = s["algebraic_factorisations"], f["algebraic_factorisations"]
    assert n_fresh >= len(s["metrics"])                 # at least one per re-solve
    if run == "kept":
        assert n_kept < 0.3 * n_fresh
    else:
        assert records.read_summary(output_runs["kept"])["algebraic_factorisations"] < n_kept
    for name in RESOLVED:
        t1, _, v1 = fields.read(output_runs[run], name)
        t2, _, v2 = fields.read(output_runs["fresh"], name)
        assert np.allclose(t1, t2, rtol=0, atol=1e-15)
        assert np.max(np.abs(v1 - v2)) < 1e-9, name
        assert np.max(np.abs(v2[-1] - v2[0])) > 1e-2, name      # not a trivial run
