"""PETSc TS/SNES set-up: implicit adaptive time stepping of the DAE F(t, u, u_t) = 0.

Defaults (all overridable from the scene's [solver.petsc] table or the PETSc
command line, e.g. -ts_bdf_order 3 -snes_monitor):
  TS bdf (order 2) with the basic adaptor; the algebraic fields (potentials,
  damage) are kept out of the error norm with atol = -inf, rtol = 0;
  SNES newtonls with tolerances tied to the time tolerances (newton_tolerances), a
  backtracking line search and at most 10 iterations (a solve that needs
  more is cut by TS instead: cavity scene 5.3 s against 7.1 s with 20); KSP preonly + LU: PETSc's own with RCM
  ordering on one rank in 1D (cavity scene, 1000 cells, t = 0.01: 8.3 s against 13.1 s with MUMPS,
  same steps), MUMPS on several ranks and in 2D/3D.
solver.jacobian = "modified-newton", "reuse-lu" or "matrix-free" keeps the LU factorisation
across iterations and steps while Newton (or GMRES) converges well (FactorReuse).
A step whose Newton solve fails (or meets a NaN) is rejected and retried with
a smaller step; it is never accepted. solver.fail_cap holds the steps after it below the one
that failed (FailureCap, a loop hook).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from engine import bounds

DEFAULT_OPTIONS = {
    "ts_adapt_type": "basic",
    "ts_adapt_scale_solve_failed": 0.25,
    "ts_max_snes_failures": -1,
    "ts_max_reject": 25,           # consecutive rejections of one step (dt cut by 4^25 ~ 1e15) before failing
    "snes_type": "newtonls",
    "snes_linesearch_type": "bt",  # full steps (basic) are 13 % faster but lose the stiff start of fine meshes
    # snes_rtol, snes_atol: tied to the scene's time tolerances (newton_tolerances)
    "snes_stol": 1e-14,
    "snes_max_it": 10,             # converging solves take 2-4; a failed one costs at most 10
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
    # MUMPS' working space: +100 % over its estimate (default +20 %). The Jacobian is indefinite
    # and MUMPS delays pivots; on 2 ranks, 1e5 cells, every factorisation of the first step
    # failed with the default (DIVERGED_LINEAR_SOLVE, the run could not start)
    "mat_mumps_icntl_14": 100,
}

#: solver.linear = "fieldsplit": GMRES preconditioned by PCFIELDSPLIT over the model's blocks
#: (the model's fieldsplit_options say how each block is solved)
FIELDSPLIT_OPTIONS = {
    "ksp_type": "gmres",
    "ksp_rtol": 1e-11,
    "ksp_atol": 1e-14,
    "ksp_max_it": 200,
    "pc_type": "fieldsplit",
}

PREFIX = ""


_OURS: set = set()   # option names this module put into the database


def _set_options(options: dict, prefix: str) -> None:
    """Defaults and scene options into PETSc's database; options given on the command
    line (after '--') take precedence and are left as they are. Options an earlier run in
    this process set and this one does not are removed (measured: left in place, a 1D run's
    options made a later 2D run in the same process stall)."""
    opts = PETSc.Options()
    wanted = {prefix + k.lstrip("-") for k in options}
    for key in sorted(_OURS - wanted):
        opts.delValue(key)
        _OURS.discard(key)
    for k, v in options.items():
        key = prefix + k.lstrip("-")
        if opts.hasName(key) and key not in _OURS:
            continue
        if isinstance(v, bool):
            v = "true" if v else "false"
        opts[key] = v
        _OURS.add(key)


def newton_tolerances(rtol: float, atol: float, atol_ratio: float = 1e-4) -> dict:
    """SNES tolerances tied to the time-error tolerances (a step's nonlinear error only has to
    stay well below the local error the adaptor accepts): snes_rtol = 1e-2 rtol, snes_atol =
    atol_ratio atol (solver.newton_atol_ratio, 1e-4), never tighter than the fixed 1e-9 / 1e-10
    they replace. Measured (cavity scene, 1000 cells, tol 1e-4, to t = 1): Newton iterations 1592
    -> 1350, failed solves 34 -> 29, loop 5.9 -> 4.3 s, the metrics at t = 0.004 and 1 unchanged
    to 5 digits, L2(phi_s) against the 4000-cell reference 5.9e-3 / 8.7e-3 unchanged; 1e-4 / 1e-6
    (1084 Newton) raised it to 8.9e-3 at t = 0.004; snes_stol 1e-6 instead saved 1 % (README,
    issue 13). The residual is an integral against the test functions: on a box of h^2 cells its
    norm for the same defect is far smaller than on the interval's h, and cavity-2d sets 1e-3."""
    return {"snes_rtol": max(1e-9, 1e-2 * rtol), "snes_atol": max(1e-10, atol_ratio * atol)}


def make_ts(problem, x: PETSc.Vec, t0: float, dt: float) -> PETSc.TS:
    s = problem.scene.solver
    comm = problem.comm
    options = dict(DEFAULT_OPTIONS)
    if comm.size == 1 and problem.mesh.topology.dim == 1 and not problem.frames:
        # 1D, one rank: PETSc's own banded-ordered LU beats MUMPS' set-up cost; in 2D RCM fills in
        # (100 x 100 quads, 2 fields: 3.6 s per factorisation against 0.25 s with MUMPS), and so
        # does the frame of the means' dense rows in 1D (400 Q3 cells: 20 s against MUMPS' 0.04 s)
        options.update({"pc_factor_mat_solver_type": "petsc", "pc_factor_mat_ordering_type": "rcm"})
    options.update(newton_tolerances(s["rtol"], s["atol"], s["newton_atol_ratio"]))
    options["ts_adapt_dt_min"] = s["dt_min"]
    if s["dt_max"] > 0:
        options["ts_adapt_dt_max"] = s["dt_max"]
    if s["ts_type"] == "bdf":
        options["ts_bdf_order"] = s["order"]
    if s["linear"] == "fieldsplit":
        options.update(FIELDSPLIT_OPTIONS)
        options.update(problem.model.fieldsplit_options)
        for name in problem.model.splits or {}:   # blocks solved by LU: as the monolithic default
            if options.get(f"fieldsplit_{name}_pc_type") == "lu":
                one = comm.size == 1 and problem.mesh.topology.dim == 1
                options[f"fieldsplit_{name}_pc_factor_mat_solver_type"] = "petsc" if one else "mumps"
                if not one:
                    options[f"fieldsplit_{name}_mat_mumps_icntl_14"] = 100
    options.update(REUSE_OPTIONS.get(s["jacobian"], {}))
    options.update(s["petsc"])
    db = PETSc.Options()
    chosen = db.getString(PREFIX + "pc_type") if db.hasName(PREFIX + "pc_type") and \
        PREFIX + "pc_type" not in _OURS else str(options.get("pc_type"))
    solver_key = PREFIX + "pc_factor_mat_solver_type"
    if db.hasName(solver_key) and solver_key not in _OURS and db.getString(solver_key) != "petsc":
        options.pop("pc_factor_mat_ordering_type", None)   # an ordering only PETSc's own LU reads
    if chosen != "lu":   # the direct-solver defaults would be unused (and reported) otherwise
        options.pop("pc_factor_mat_solver_type", None)
        options.pop("pc_factor_mat_ordering_type", None)
    if options.get("pc_factor_mat_solver_type") != "mumps":
        options.pop("mat_mumps_icntl_14", None)
    _set_options(options, PREFIX)

    ts = PETSc.TS().create(comm)
    ts.setOptionsPrefix(PREFIX)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    ts.setEquationType(PETSc.TS.EquationType.DAE_IMPLICIT_INDEX1)
    ts.setType(s["ts_type"])
    F = problem.create_vector()
    A = problem.create_matrix()
    ts.setIFunction(problem.ifunction, F)
    ts.setIJacobian(problem.ijacobian, A, A)
    ts.setTime(t0)
    ts.setTimeStep(dt)
    ts.setMaxTime(problem.scene.time["t_end"])
    ts.setMaxSteps(s["max_steps"])
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)

    # time-error norm over the evolving fields only
    rtol, atol = x.duplicate(), x.duplicate()
    rtol.set(s["rtol"])
    atol.set(s["atol"])
    n = problem.n_owned()
    r, a = rtol.getArray(), atol.getArray()
    for name in list(problem.model.algebraic) + problem.multipliers:
        dofs = problem.field_dofs(name)
        dofs = dofs[dofs < n]
        r[dofs] = 0.0
        a[dofs] = -np.inf
    # periodic images (slave dofs) are copies of their masters, not unknowns: out of the norm too
    slaves = np.asarray(problem.mpc.slaves, dtype=np.int64)
    slaves = slaves[slaves < n]
    r[slaves] = 0.0
    a[slaves] = -np.inf
    ts.setTolerances(rtol=rtol, atol=atol)
    ts.setFromOptions()
    set_fieldsplits(problem, ts.getSNES().getKSP().getPC())
    if s["jacobian"] != "fresh":
        FactorReuse(problem, ts, A, s["jacobian"], max_its=s["refresh_its"])
    problem.newton = NewtonWitness(problem, ts)
    checks = []
    if problem.model.bounds and s["project_bounds"]:
        checks.append(projected_step(problem))
    if problem.model.safe_step and problem.positivity:
        checks.append(admissible_step(problem))
    if checks:
        ts.getSNES().setLineSearchPreCheck(lambda x, y: [c(x, y) for c in checks] and None)
    if problem.model.safe_step and problem.positivity:
        ts.getSNES().setInitialGuess(admissible_predictor(problem, ts))
    ts.setSolution(x)
    return ts


#: solver.jacobian = "reuse-lu": GMRES on the current Jacobian, preconditioned by an LU
#: factorisation kept across Newton iterations and steps while it works (FactorReuse)
REUSE_OPTIONS = {
    "reuse-lu": {
        "ksp_type": "gmres",
        "ksp_rtol": 1e-8,
        "ksp_atol": 1e-14,
        "ksp_max_it": 100,
        "ksp_gmres_restart": 100,
        "snes_max_linear_solve_fail": 1000,   # a GMRES solve that stops at ksp_max_it still gives
        # a direction (the line search judges it); the factorisation is refreshed for the next one
    },
    "modified-newton": {"snes_max_it": 20},
}
#: solver.jacobian = "matrix-free": as reuse-lu, but GMRES multiplies by finite differences of
#: the residual (PETSc's -snes_mf_operator): the Jacobian is assembled only where the LU is
#: refreshed. A product costs one residual (13 ms on the default cavity-2d box against 25 ms for
#: the assembled matrix's MatMult and 0.7 s for its assembly). GMRES stops at 1e-5: finite
#: differences of relative step 1e-8 cannot resolve 1e-8; 1e-5 costs the 1D cavity scene 2 % more
#: Newton iterations than the exact solve, 1e-3 12 % (docs/cavity-notes.md, "Matrix-free products")
REUSE_OPTIONS["matrix-free"] = {**REUSE_OPTIONS["reuse-lu"], "snes_mf_operator": True, "ksp_rtol": 1e-5}


class FactorReuse:
    """Keeps an LU factorisation across Newton iterations and steps while it works, and
    refreshes it for the next iteration when it stops working, and after a failed Newton
    solve (TS then retries a shorter step, with a fresh factorisation).

    mode "reuse-lu": the Jacobian is assembled every iteration and solved by GMRES
    preconditioned by the kept LU (the copy P of the Jacobian at a refresh; PETSc refactorises
    only when P has changed); refreshed when GMRES needed more than `max_its` iterations or failed.
    mode "matrix-free": as reuse-lu with the operator a finite-difference product of the
    residual (a PETSc MFFD matrix A): the Jacobian is assembled into P at a refresh only.
    mode "modified-newton": the Jacobian itself is kept (not even assembled) and its LU applied
    (modified Newton, as ode15s does); refreshed when the residual norm contracted by less
    than `rate` in one iteration."""

    def __init__(self, problem, ts, A, mode: str, max_its: int = 8, rate: float = 0.5):
        self.problem, self.ts, self.mode = problem, ts, mode
        self.max_its, self.rate = max_its, rate
        self.failures = ts.getSNESFailures()
        self.fnorm = None
        problem.assemblies.setdefault("factorisations", 0)
        self.want = True                       # the first Jacobian is factorised
        P = problem.create_matrix() if mode == "reuse-lu" else A   # matrix-free: A becomes P
        ts.setIJacobian(self.ijacobian, A, P)
        ts.getSNES().setMonitor(self._monitor)
        problem._keep.append(self)

    def ijacobian(self, ts, t, x, xdot, a, A, P):
        if A.getType() == PETSc.Mat.Type.MFFD:           # matrix-free: P assembled at a refresh only
            if self.want:
                self.problem.ijacobian(ts, t, x, xdot, a, P, P)
                self.problem.assemblies["factorisations"] += 1
                self.want = False
            A.assemble()                                 # the finite differences' new base point
            return True
        if self.mode == "matrix-free":                   # -snes_mf_operator switched off: A is P,
            self.want = True                             # refactorised every iteration (fresh)
        if self.mode == "reuse-lu" or self.want:     # modified Newton: the kept Jacobian unassembled
            self.problem.ijacobian(ts, t, x, xdot, a, A, A)
        if self.want:
            if P is not A:                               # reuse-lu: the preconditioner's copy
                A.copy(P, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self.problem.assemblies["factorisations"] += 1
            self.want = False
        return True

    def _monitor(self, snes, its, fnorm) -> None:
        last, self.fnorm = self.fnorm, fnorm
        if its == 0:                                   # a new Newton solve
            if self.ts.getSNESFailures() > self.failures:
                self.failures = self.ts.getSNESFailures()
                self.want = True
            return
        if self.mode in ("reuse-lu", "matrix-free"):
            ksp = snes.getKSP()
            if ksp.getConvergedReason() < 0 or ksp.getIterationNumber() > self.max_its:
                self.want = True
        elif fnorm > self.rate * last:
            self.want = True


class FailureCap:
    """A loop hook that remembers where Newton failed (solver.fail_cap; 0: off). TS' adaptor
    knows only the time error: after a solve fails at dt_f and its retry at dt_f/4 converges,
    the error estimate lets the step grow back to dt_f within two steps, where Newton fails
    again (cavity-2d D = 5 as its cavities coarsen: 16 failed solves in 45 steps, half the
    Newton iterations; the cap saves 31 % there, nothing over a whole run to t = 1: README,
    "Solver settings"). So after a failed solve at dt_f the next steps are held
    below fail_cap * dt_f; the cap rises by solver.fail_cap_growth for each accepted step whose
    solve converged in at most half of snes_max_it iterations, so that it lifts once the solves
    are easy (the basic adaptor's own step is never raised). The cap is kept in the
    checkpoint (state.extra["dt_cap"]); steps it shortened are counted (capped_steps)."""

    def __init__(self, problem, ts, shrink: float, growth: float):
        self.problem, self.ts, self.shrink, self.growth = problem, ts, shrink, growth
        self.failures, self.tried, self.cap = ts.getSNESFailures(), None, None
        self.easy = max(1, ts.getSNES().getTolerances()[3] // 2)
        problem.assemblies.setdefault("capped_steps", 0)
        ts.getSNES().setMonitor(self._monitor)
        problem._keep.append(self)

    def _monitor(self, snes, its, fnorm) -> None:
        if its != 0:
            return
        failures = self.ts.getSNESFailures()                 # the solve before this one failed
        if failures > self.failures and self.tried is not None:
            cap = self.shrink * self.tried
            self.cap = cap if self.cap is None else min(self.cap, cap)
        self.failures, self.tried = failures, self.ts.getTimeStep()

    def start(self, state):
        self.cap = state.extra.get("dt_cap")

    def accepted(self, state):
        if self.cap is None:
            return
        if self.ts.getSNES().getIterationNumber() <= self.easy:
            self.cap *= self.growth
        if self.ts.getTimeStep() > self.cap:
            self.ts.setTimeStep(self.cap)
            self.problem.assemblies["capped_steps"] += 1
        state.extra["dt_cap"] = self.cap


class NewtonWitness:
    """Where the last failed Newton solve stopped: its iterations, |F| and the largest entry of
    its last residual (field, node). Keeps a copy of the latest residual (one vector copy per
    iteration); the description is made once per failure, when the next solve starts or when
    asked (report), so a run that fails or collapses can say which unknown Newton could not
    bring down (session 20's 3D stall: u_s at one node on the damage front)."""

    def __init__(self, problem, ts):
        self.problem, self.ts = problem, ts
        self.failures = ts.getSNESFailures()
        self.F, self.its, self.fnorm, self.t, self.dt = None, 0, 0.0, 0.0, 0.0
        self.failed = ""
        ts.getSNES().setMonitor(self._monitor)

    def _monitor(self, snes, its, fnorm) -> None:
        if its == 0:
            self.report()                              # the solve before this one, if it failed
            self.t, self.dt = self.ts.getTime(), self.ts.getTimeStep()
        F = snes.getFunction()[0]
        if self.F is None:
            self.F = F.duplicate()
        F.copy(self.F)
        self.its, self.fnorm = its, fnorm

    def report(self) -> str:
        """The last failed Newton solve, described ("" if none failed). Collective."""
        if self.ts.getSNESFailures() > self.failures and self.F is not None:
            self.failures = self.ts.getSNESFailures()
            self.failed = (f"the last failed Newton solve (from t = {self.t:.6e}, dt {self.dt:.3e}) stopped "
                           f"after {self.its} iterations at |F| = {self.fnorm:.3e}, "
                           f"{bounds.largest_residual(self.problem, self.F)}; "
                           f"{bounds.residual_norms(self.problem, self.F)}")
        return self.failed


def newton_failure(problem) -> str:
    """"; " and where the last failed Newton solve stopped, or "" (none failed, or no TS)."""
    text = problem.newton.report() if problem.newton is not None else ""
    return f"; {text}" if text else ""


def projected_step(problem):
    """Newton pre-check: shorten the step of each bounded field (the model's bounds, e.g. the
    damage in [0, 1]) so that the full step lands inside its range, node by node (a projected
    Newton step; the converged solution is unchanged). Without it Newton iterates of d wander
    to -13 or +30 where the damage switches on, and the solve fails."""
    n = problem.n_owned()
    ranges = [(np.asarray(problem.field_dofs(f))[problem.field_dofs(f) < n], lo, hi)
              for f, (lo, hi) in problem.model.bounds.items()]

    def precheck(x, y):
        xa, ya = x.getArray(readonly=True), y.getArray()
        for dofs, lo, hi in ranges:
            ya[dofs] = xa[dofs] - np.clip(xa[dofs] - ya[dofs], lo, hi)
    return precheck


def _lowest(problem) -> float:
    """The smallest of the model's positive quantities over every cell's nodes (1.0 if none)."""
    return min((m for m, _ in bounds.minima(problem).values()), default=1.0)


def admissible_step(problem, shrink: float = 0.5, tries: int = 40):
    """Newton pre-check: shorten the whole step (its direction kept) until every positive
    quantity of the model (e.g. det(I - grad u_s), phi_l, phi_s) stays positive at the nodes
    where the forms evaluate it, so that no iterate leaves the domain of the logarithms.
    Counted in problem.assemblies["precheck_cuts"] (cavity-2d, three windows past formation at
    D = 2.5 and 5: none in 136 steps and 1245 Newton iterations, session 34)."""
    trial = problem.create_vector()
    problem.assemblies.setdefault("precheck_cuts", 0)

    def precheck(x, y):
        lam = 1.0
        for _ in range(tries):
            x.copy(trial)
            trial.axpy(-lam, y)
            problem.set_state(trial)
            if _lowest(problem) > 0:
                break
            lam *= shrink
        problem.set_state(x)
        if lam < 1.0:
            y.scale(lam)
            problem.assemblies["precheck_cuts"] += 1
    return precheck


def admissible_predictor(problem, ts, shrink: float = 0.5, tries: int = 20):
    """SNES initial guess (called at the start of every Newton solve, on its starting vector).
    BDF starts Newton from the extrapolation of the last steps, which can leave the domain of
    the logarithms where a front moves fast (det(I - grad u_s) or phi_l <= 0 at a node: the
    first residual is NaN and the step is rejected unsolved). Such a start is pulled
    back toward the last accepted state, x_n + lam (x_pred - x_n) with the largest admissible
    lam = shrink^k (lam = 0: the last state itself). Counted in problem.assemblies["predictor_cuts"]."""
    problem.assemblies.setdefault("predictor_cuts", 0)
    trial = problem.create_vector()

    def initial_guess(snes, x):
        x_n = ts.getSolution()
        problem.set_state(x)
        if _lowest(problem) > 0:
            return
        lam = shrink
        for _ in range(tries):
            x.copy(trial)                      # trial = x_n + lam (x - x_n)
            trial.axpby(1.0 - lam, lam, x_n)
            problem.set_state(trial)
            if _lowest(problem) > 0:
                break
            lam *= shrink
        else:
            x_n.copy(trial)
        trial.copy(x)
        problem.set_state(x)
        problem.assemblies["predictor_cuts"] += 1
    return initial_guess


def set_fieldsplits(problem, pc) -> None:
    """Name the blocks of the monolithic system for PCFIELDSPLIT (-pc_type fieldsplit): the
    model's splits (e.g. 'transport' = volume fractions and potentials, 'damage' = d), or one
    split per field; options then address them as -fieldsplit_<name>_..."""
    if pc.getType() != "fieldsplit":
        return
    model = problem.model
    splits = model.splits or {f: (f,) for f in model.fields}
    n = problem.n_owned()
    offset = problem.V.dofmap.index_map.local_range[0] * problem.V.dofmap.index_map_bs
    pairs = []
    for name, fields in splits.items():
        dofs = np.sort(np.concatenate([problem.field_dofs(f) for f in fields]))
        dofs = dofs[dofs < n]
        iset = PETSc.IS().createGeneral(dofs.astype(PETSc.IntType) + offset, comm=problem.comm)
        if len(fields) == 1 and model.elements.get(fields[0], ("scalar", 0))[0] == "vector":
            # PCFIELDSPLIT hands a near-nullspace composed on the IS to the block's matrix (AMG)
            iset.compose("nearnullspace", rigid_body_modes(problem, fields[0], dofs))
        pairs.append((name, iset))
    pc.setFieldSplitIS(*pairs)


def rigid_body_modes(problem, field: str, dofs: np.ndarray) -> PETSc.NullSpace:
    """The rigid-body motions (translations and rotations) of a vector field, on the block
    of its owned dofs `dofs` (sorted local indices), orthonormalised: the near-nullspace that
    smoothed-aggregation AMG (GAMG) needs for elasticity."""
    i = problem.model.fields.index(field)
    sub = problem.W.sub(i)
    comp = np.full(len(dofs), -1)
    coords = np.zeros((len(dofs), 3))
    pos = {int(d): k for k, d in enumerate(dofs)}
    for c in range(sub.num_sub_spaces):
        Vc, m = sub.sub(c).collapse()
        xc = Vc.tabulate_dof_coordinates()
        for j, d in enumerate(m):
            k = pos.get(int(d))
            if k is not None:
                comp[k], coords[k] = c, xc[j]
    n = sub.num_sub_spaces
    rotations = {1: [], 2: [(0, 1)], 3: [(0, 1), (1, 2), (2, 0)]}[n]
    modes = [(comp == c).astype(float) for c in range(n)]
    for a, b in rotations:
        v = np.zeros(len(dofs))
        v[comp == a] = -coords[comp == a, b]
        v[comp == b] = coords[comp == b, a]
        modes.append(v)
    vecs = []
    for arr in modes:   # modified Gram-Schmidt
        vec = PETSc.Vec().createMPI((len(dofs), PETSc.DECIDE), comm=problem.comm)
        vec.setArray(arr)
        for w in vecs:
            vec.axpy(-vec.dot(w), w)
        norm = vec.norm()
        if norm > 1e-12:
            vec.scale(1 / norm)
            vecs.append(vec)
    return PETSc.NullSpace().create(vectors=vecs, comm=problem.comm)


def counts(ts) -> dict:
    return {"steps": ts.getStepNumber(), "rejected": ts.getStepRejections(),
            "snes_failures": ts.getSNESFailures(),
            "newton_iterations": ts.getSNESIterations(),
            "linear_iterations": ts.getKSPIterations()}
