"""Where the unknowns are: non-finite values and the minima of the quantities that must stay
positive, at the nodes of the unknowns' element, with the place of each minimum."""
from __future__ import annotations

import numpy as np
from mpi4py import MPI


def minima(problem) -> dict:
    """{name: (min over the nodes, coordinates of the minimum)} of each positive quantity."""
    if not problem.positivity:
        return {}
    V = next(iter(problem.positivity.values()))[0].function_space
    nloc = V.dofmap.index_map.size_local
    xs = V.tabulate_dof_coordinates()[:nloc, : V.mesh.geometry.dim]
    out = {}
    for name, (fn, expr) in problem.positivity.items():
        fn.interpolate(expr)
        vals = np.nan_to_num(fn.x.array[:nloc], nan=-np.inf)
        i = int(np.argmin(vals)) if vals.size else -1
        local = (float(vals[i]), tuple(float(c) for c in xs[i])) if vals.size else (np.inf, ())
        out[name] = min(problem.comm.allgather(local), key=lambda m: m[0])
    return out


def largest(problem, values: np.ndarray) -> tuple[float, str, tuple]:
    """(value, field, node coordinates) of the largest of `values` (one per owned entry of the
    state vector), over all ranks; (-1, "", ()) for no unknowns. Collective."""
    best = (-1.0, "", ())
    for i, name in enumerate(problem.names):
        V, parent = problem.W.sub(i).collapse()        # collective: on every rank, every field
        dofs = problem.field_dofs(name)
        dofs = dofs[dofs < values.size]
        if not dofs.size:
            continue
        k = int(np.argmax(values[dofs]))
        if values[dofs[k]] > best[0]:
            parent, bs = np.asarray(parent), V.dofmap.index_map_bs
            j = int(np.flatnonzero(parent == dofs[k])[0])
            coords = V.tabulate_dof_coordinates()[j // bs, : V.mesh.geometry.dim]
            best = (float(values[dofs[k]]), name, tuple(float(c) for c in coords))
    return max(problem.comm.allgather(best), key=lambda b: b[0])


def fastest(problem, x, x_prev, dt: float) -> str:
    """The unknown that changed fastest over a step of length dt (x_prev to x, owned entries of
    the state vectors): its field, |change|/dt and the node, as a sentence (the whole run's)."""
    n = problem.n_owned()
    change = np.abs(x.getArray(readonly=True)[:n] - x_prev.getArray(readonly=True)[:n])
    rate, name, coords = largest(problem, change)
    if rate < 0:
        return "no unknowns"
    return f"fastest change {name} at {where(coords)} ({rate / dt:.3e} per unit time)"


def largest_residual(problem, F) -> str:
    """The largest entry of a residual vector F (owned entries): its field, value and node."""
    values = np.abs(F.getArray(readonly=True)[: problem.n_owned()])
    value, name, coords = largest(problem, np.nan_to_num(values, nan=np.inf))
    if value < 0:
        return "no unknowns"
    return f"largest residual {name} at {where(coords)} ({value:.3e})"


def residual_norms(problem, F, most: int = 4) -> str:
    """The 2-norm of a residual vector F (owned entries) in each field, the `most` largest first
    (fields whose part is 0 left out, a NaN counted as inf): which equations a failed Newton solve
    could not bring down. Collective."""
    values = np.nan_to_num(F.getArray(readonly=True)[: problem.n_owned()], nan=np.inf)
    squares = []
    for name in problem.names:
        dofs = problem.field_dofs(name)
        squares.append(float(np.sum(values[dofs[dofs < values.size]] ** 2)))
    totals = np.sqrt(problem.comm.allreduce(np.array(squares), op=MPI.SUM))
    order = [i for i in np.argsort(-totals, kind="stable") if totals[i] > 0][:most]
    return "|F| by field: " + (", ".join(f"{problem.names[i]} {totals[i]:.3e}" for i in order) or "0")


def where(coords) -> str:
    return f"x = {coords[0]:.6f}" if len(coords) == 1 else "x = (" + ", ".join(f"{c:.6f}" for c in coords) + ")"


def describe(m: dict) -> str:
    return ", ".join(f"min {k} = {v:.3e} at {where(x)}" for k, (v, x) in m.items()) or "no bounded quantities"


def violation(problem) -> tuple[str | None, dict]:
    """The first violation (a non-finite unknown, or a positive quantity <= 0), described, and
    the minimum of each positive quantity: (description or None, {name: min})."""
    n = problem.n_owned()
    bad = None
    arr = problem.u.x.array[:n]
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        f = next(f for f in problem.names if i in set(problem.field_dofs(f).tolist()))
        bad = f"non-finite {f} in the solution"
    bad = next((b for b in problem.comm.allgather(bad) if b), None)
    m = minima(problem)
    if bad is None:
        bad = next((f"{k} = {v:.3e} <= 0 at {where(x)}" for k, (v, x) in m.items() if not v > 0), None)
    return bad, {k: v for k, (v, _) in m.items()}
