"""Peer benchmark: PFHub benchmark 1a (spinodal decomposition, periodic square) solved the way the
dolfinx Cahn-Hilliard demo solves its problem, independently of porous-pf's engine.

Method (that of dolfinx's demo_cahn-hilliard.py, 0.9): mixed (c, mu) formulation, P1 x P1 (here
on quadrilaterals), fixed time step, theta method with theta = 0.5 applied to mu in the flux
term, mu_{n+1} = f'(c_{n+1}) - kappa lap c_{n+1} fully implicit, Newton's method with a direct
LU solve (MUMPS) and the demo's "incremental" convergence test (|du_k| / |du_1| < rtol, rtol =
1e-2 sqrt(machine eps), or |du_k| < atol).

Set-up of PFHub 1a (analysis.pfhub): domain [0, 200]^2, periodic in x and y, f_chem =
rho_s (c - c_alpha)^2 (c_beta - c)^2, kappa = 2, M = 5, the benchmark's initial condition.
Periodicity: dolfinx_mpc multi-point constraints (MultiPointConstraint
.create_periodic_constraint_geometrical on each sub-space of the mixed space), one relation
that maps x = 200 -> 0 and y = 200 -> 0 together, so the corner (200, 200) maps to (0, 0) in one
step. dolfinx_mpc 0.9 has no nonlinear solver, so the Newton loop is written out here.
Differences from the demo: mu(0) is computed from c(0) (the demo starts from mu = 0, which
under theta = 0.5 halves the flux of the first step); the mesh is quadrilateral; and by default
the Jacobian is lagged (--jacobian lagged: the LU factorisation is reused across iterations and
steps and refreshed when the increment stops contracting fast), which solves the same discrete
equations to the same tolerance about 10x faster here than the demo's full Newton
(--jacobian newton, a factorisation per iteration).

The nodes at x = 200 (y = 200) take the values at x = 0 (y = 0), so the jump of the initial
condition across the periodic boundary (the statement notes it) sits in the last column of cells.

Output (--output DIR): free_energy.csv (the benchmark's upload format, `time,free_energy`, one row
per step, t = 0 included) and peer.json (wall times, steps, Newton and linear iterations, mesh, dt,
ranks, versions).

    run/env python3 bench/pfhub_peer.py [--cells 200] [--dt 0.5] [--t-end 1e3] [--output DIR]
    run/env mpirun -n 2 python3 bench/pfhub_peer.py ...
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

# one thread per MPI rank for MUMPS/BLAS (the ranks are the parallelism); set before PETSc loads
os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import ufl  # noqa: E402
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

import basix  # noqa: E402
import basix.ufl  # noqa: E402
import dolfinx  # noqa: E402
import dolfinx.la  # noqa: E402
import dolfinx_mpc  # noqa: E402
from dolfinx import fem, mesh  # noqa: E402

from analysis import pfhub  # noqa: E402

P = pfhub.PARAMS


def parse(argv=None):
    ap = argparse.ArgumentParser(description="PFHub 1a with the dolfinx Cahn-Hilliard demo's method")
    ap.add_argument("--cells", type=int, default=200, help="quadrilateral cells per side (default 200)")
    ap.add_argument("--dt", type=float, default=0.5, help="fixed time step (default 0.5)")
    ap.add_argument("--t-end", type=float, default=1e3, help="final time (default 1e3)")
    ap.add_argument("--theta", type=float, default=0.5, help="theta of the demo's scheme (default 0.5)")
    ap.add_argument("--rtol", type=float, default=1e-2 * np.sqrt(np.finfo(float).eps),
                    help="Newton relative increment tolerance (the demo's default)")
    ap.add_argument("--atol", type=float, default=1e-10, help="Newton absolute increment tolerance")
    ap.add_argument("--max-it", type=int, default=50, help="Newton iterations per step (default 50)")
    ap.add_argument("--jacobian", choices=("newton", "lagged"), default="lagged",
                    help="lagged (default): reuse the LU factorisation until convergence slows; newton: "
                         "Jacobian and LU at every iteration, as the demo (about 10x slower here)")
    ap.add_argument("--bc", choices=("periodic", "no-flux"), default="periodic",
                    help="periodic (PFHub 1a, default) or no-flux (PFHub 1b: no constraint)")
    ap.add_argument("--lu", default="mumps", help="LU package: mumps (default), superlu_dist, petsc")
    ap.add_argument("--petsc-option", action="append", default=[], metavar="KEY=VALUE",
                    help="extra PETSc option for the linear solver, without the prefix (repeatable), "
                         "e.g. mat_mumps_icntl_7=2")
    ap.add_argument("--output", type=Path, default=ROOT / "out/pfhub-peer", help="output directory")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    return ap.parse_args(argv)


def periodic_indicator(x):
    return np.isclose(x[0], P.L) | np.isclose(x[1], P.L)


def periodic_relation(x):
    out = x.copy()
    out[0] = np.where(np.isclose(x[0], P.L), x[0] - P.L, x[0])
    out[1] = np.where(np.isclose(x[1], P.L), x[1] - P.L, x[1])
    return out


class Newton:
    """Newton's method on R(u) = 0 for u in the MPC space, Jacobian J, both assembled with the MPC.

    jacobian="newton": J assembled and LU-factorised at every iteration (the demo's method).
    jacobian="lagged": the last factorisation is reused, across iterations and time steps, and
    J is reassembled (so refactorised) only at the first solve, when an iteration contracts the
    increment by less than a factor 4, or after 8 iterations in a step. Same residual and
    stopping test, so it converges to the same discrete solution (to the tolerance)."""

    def __init__(self, mpc, R, J, u, args, prefix, jacobian="newton"):
        self.mpc, self.u, self.args, self.jacobian = mpc, u, args, jacobian
        self.R, self.J = fem.form(R), fem.form(J)
        pattern = dolfinx_mpc.create_sparsity_pattern(self.J, mpc)
        pattern.finalize()
        self.A = dolfinx.cpp.la.petsc.create_matrix(mpc.function_space.mesh.comm, pattern)
        V = mpc.function_space
        self.b = dolfinx.la.create_petsc_vector(V.dofmap.index_map, V.dofmap.index_map_bs)
        self.du = self.b.duplicate()
        self.ksp = PETSc.KSP().create(V.mesh.comm)
        self.ksp.setOperators(self.A)
        self.ksp.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        opts[f"{prefix}ksp_type"] = "preonly"
        opts[f"{prefix}pc_type"] = "lu"
        opts[f"{prefix}pc_factor_mat_solver_type"] = args.lu
        for kv in args.petsc_option:
            key, _, value = kv.partition("=")
            opts[f"{prefix}{key}"] = value
        self.ksp.setFromOptions()
        self.stale = True
        self.factorisations = 0

    def _jacobian(self):
        self.A.zeroEntries()
        dolfinx_mpc.assemble_matrix(self.J, self.mpc, bcs=[], A=self.A)
        self.A.assemble()
        self.factorisations += 1
        self.stale = self.jacobian == "newton"

    def solve(self):
        """Returns the number of iterations (linear solves) of this solve; raises if not converged."""
        a = self.args
        first = prev = None
        for it in range(1, a.max_it + 1):
            with self.b.localForm() as bl:
                bl.set(0.0)
            dolfinx_mpc.assemble_vector(self.R, self.mpc, b=self.b)
            self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            if self.stale or (self.jacobian == "lagged" and it == 9):
                self._jacobian()
            self.ksp.solve(self.b, self.du)
            if self.ksp.getConvergedReason() <= 0:
                raise RuntimeError(f"linear solve failed: {self.ksp.getConvergedReason()}")
            self.u.x.petsc_vec.axpy(-1.0, self.du)
            self.u.x.scatter_forward()
            self.mpc.backsubstitution(self.u)
            norm = self.du.norm()
            first = norm if first is None else first
            if norm < a.atol or (first > 0 and norm / first < a.rtol):
                return it
            if self.jacobian == "lagged" and prev is not None and norm > 0.25 * prev:
                self.stale = True
            prev = norm
        raise RuntimeError(f"Newton did not converge in {a.max_it} iterations (|du| = {norm:.3e})")


def write_csv(path: Path, rows) -> None:
    tmp = path.with_suffix(".tmp")
    with tmp.open("w") as fh:
        fh.write("time,free_energy\n")
        for a, b in rows:
            fh.write(f"{a:.10g},{b:.12g}\n")
    tmp.replace(path)


def versions() -> dict:
    import importlib.metadata as md
    v = {"dolfinx": dolfinx.__version__, "basix": basix.__version__, "ufl": ufl.__version__,
         "petsc": ".".join(map(str, PETSc.Sys.getVersion())), "mpi4py": __import__("mpi4py").__version__,
         "numpy": np.__version__, "python": platform.python_version()}
    try:
        v["dolfinx_mpc"] = md.version("dolfinx_mpc")
    except md.PackageNotFoundError:
        pass
    try:
        v["debian:python3-dolfinx-mpc"] = subprocess.run(
            ["dpkg-query", "-W", "-f=${Version}", "python3-dolfinx-mpc"], capture_output=True, text=True,
            timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        pass
    return v


def main(argv=None) -> int:
    args = parse(argv)
    comm = MPI.COMM_WORLD
    rank = comm.rank
    t_start = time.perf_counter()

    msh = mesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([P.L, P.L])], [args.cells, args.cells],
                                mesh.CellType.quadrilateral)
    P1 = basix.ufl.element("Lagrange", msh.basix_cell(), 1)
    ME = fem.functionspace(msh, basix.ufl.mixed_element([P1, P1]))

    mpc = dolfinx_mpc.MultiPointConstraint(ME)
    if args.bc == "periodic":
        for i in range(2):
            mpc.create_periodic_constraint_geometrical(ME.sub(i), periodic_indicator, periodic_relation, [])
    mpc.finalize()
    n_slaves = comm.allreduce(mpc.num_local_slaves, op=MPI.SUM)
    W = mpc.function_space

    u = fem.Function(W)      # (c, mu) at t_{n+1}
    u0 = fem.Function(W)     # (c, mu) at t_n
    q, v = ufl.TestFunctions(ME)
    w = ufl.TrialFunction(ME)
    c, mu = ufl.split(u)
    c0, mu0 = ufl.split(u0)

    cv = ufl.variable(c)
    f = P.rho_s * (cv - P.c_alpha) ** 2 * (P.c_beta - cv) ** 2
    dfdc = ufl.diff(f, cv)
    dt = fem.Constant(msh, PETSc.ScalarType(args.dt))
    theta = args.theta
    mu_mid = (1.0 - theta) * mu0 + theta * mu
    dx = ufl.dx
    F_mu = mu * v * dx - dfdc * v * dx - P.kappa * ufl.inner(ufl.grad(c), ufl.grad(v)) * dx
    R_step = (c - c0) * q * dx + dt * P.M * ufl.inner(ufl.grad(mu_mid), ufl.grad(q)) * dx + F_mu
    R_init = (c - c0) * q * dx + F_mu          # c = c(0), mu from c
    step = Newton(mpc, R_step, ufl.derivative(R_step, u, w), u, args, "peer_step_", args.jacobian)
    init = Newton(mpc, R_init, ufl.derivative(R_init, u, w), u, args, "peer_init_")
    energy = fem.form((P.rho_s * (c - P.c_alpha) ** 2 * (P.c_beta - c) ** 2
                       + 0.5 * P.kappa * ufl.inner(ufl.grad(c), ufl.grad(c))) * dx)
    mass = fem.form(c * dx)

    def total(form) -> float:
        return comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)

    # initial condition: c interpolated, slaves set from their masters; mu from c
    u0.sub(0).interpolate(lambda x: pfhub.initial_c(x[0], x[1]))
    u0.x.scatter_forward()
    mpc.backsubstitution(u0)
    u.x.array[:] = u0.x.array
    init_its = init.solve()
    u0.x.array[:] = u.x.array
    t_setup = time.perf_counter() - t_start

    out = args.output
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    rows = [(0.0, total(energy))]
    mass0 = total(mass)
    n_steps = int(round(args.t_end / args.dt))
    newton_its, t = [], 0.0
    t_loop = time.perf_counter()
    wall_at = {}
    for n in range(1, n_steps + 1):
        t = n * args.dt
        newton_its.append(step.solve())
        u0.x.array[:] = u.x.array
        rows.append((t, total(energy)))
        for mark in (1e2, 1e3, 1e4):
            if mark not in wall_at and t >= mark - 1e-9:
                wall_at[mark] = time.perf_counter() - t_start
        if rank == 0 and (n % max(1, n_steps // 20) == 0 or n == n_steps):
            write_csv(out / "free_energy.csv", rows)     # progress survives an interrupted run
            if not args.quiet:
                print(f"t = {t:10.3f}  F = {rows[-1][1]:.6f}  Newton {newton_its[-1]}  "
                      f"factorisations {step.factorisations}  wall {time.perf_counter() - t_start:8.1f} s",
                      flush=True)
    wall = time.perf_counter() - t_start
    t_loop = wall - (t_loop - t_start)
    mass_drift = (total(mass) - mass0) / mass0

    if rank == 0:
        write_csv(out / "free_energy.csv", rows)
        tF = np.array(rows)
        info = {
            "benchmark": "PFHub 1a (periodic square)" if args.bc == "periodic" else "PFHub 1b (no-flux square)",
            "statement": pfhub.STATEMENT,
            "method": "dolfinx Cahn-Hilliard demo: mixed P1xP1, theta scheme on mu, Newton + LU",
            "lu": args.lu, "petsc_options": args.petsc_option,
            "parameters": P.as_dict(), "theta": theta, "dt": args.dt, "t_end": t,
            "mesh": {"cells_per_side": args.cells, "cell_type": "quadrilateral", "h": P.L / args.cells,
                     "dofs_global": W.dofmap.index_map.size_global * W.dofmap.index_map_bs,
                     "unknowns": W.dofmap.index_map.size_global * W.dofmap.index_map_bs - n_slaves,
                     "bc": args.bc},
            "ranks": comm.size, "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "steps": n_steps,
            "newton": {"total": int(sum(newton_its)), "mean": float(np.mean(newton_its)) if newton_its else 0.0,
                       "max": int(max(newton_its, default=0)), "init": init_its, "jacobian": args.jacobian,
                       "factorisations": step.factorisations,
                       "rtol": args.rtol, "atol": args.atol, "criterion": "incremental"},
            "wall_time_s": {"total": wall, "setup": t_setup, "time_loop": t_loop,
                            **{f"to_t={k:g}": v for k, v in wall_at.items()}},
            "free_energy": {f"F({k:g})": float(pfhub.at(k, tF[:, 0], tF[:, 1])) for k in (0, 1e2, 1e3, 1e4)
                            if k <= t},
            "mass_relative_drift": mass_drift,
            "versions": versions(), "host": platform.node(),
        }
        (out / "peer.json").write_text(json.dumps(info, indent=2) + "\n")
        if not args.quiet:
            print(json.dumps({k: info[k] for k in ("ranks", "steps", "newton", "wall_time_s", "free_energy")},
                             indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
