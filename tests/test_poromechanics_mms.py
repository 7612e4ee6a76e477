"""A manufactured solution of the coupled deforming skeleton (model poromechanics) in 2D: the
mechanics (u_s), the porosity constraint, the exchange potential, the flow (mu_l) and the
damage, with strains of both signs (J from ~0.75 to ~1.3), the damage away from 0 and 1 (Theta = 0.5: the split weighs W+ and W- differently), the
interface (Korteweg) term at Gamma2 = 1e-2 and the solid moving (v_s = F du_s/dt != 0).

The source is the model's weak residual evaluated at the exact fields (UFL expressions, not
finite-element functions), so this test checks that the discretisation converges to the
continuous weak form and at what order: it would not catch a wrong equation (the oracles of
test_steady_oracle and test_poromechanics do), but it catches an inconsistent discretisation:
with u_s in Q2 (mesh.degree = 1) the porosity does not converge (docs/model.md)."""
import dolfinx
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from engine import scene, stepping
from engine.initial import interpolate_fields
from engine.loop import RunState, advance
from engine.problem import build
from forms.models import MODELS

T = 0.05
A = 0.08       # displacement amplitude at t = 0 (it grows as 1 + 4 t)
PARAMS = ["Q0=0", "kappa_c=1e-2", "Theta=0.5", "Gamma2=1e-2", "Lambda_d=1e-3"]


def exact(x, t, lib, phi0=0.5, a=A):
    """u_s (vanishing on the left/right faces, u_y on top/bottom), the porosity it leaves,
    nu_l, mu_l (0 on the drained right face), d; linear in t, so BDF is exact in time."""
    pi, sin, cos = np.pi, lib.sin, lib.cos
    s = 1 + 4 * t
    ux = a * s * sin(pi * x[0]) * cos(pi * x[1])
    uy = a * s * sin(pi * x[0]) * sin(pi * x[1])
    # det(I - grad u_s), written out
    gxx, gxy = a * s * pi * cos(pi * x[0]) * cos(pi * x[1]), -a * s * pi * sin(pi * x[0]) * sin(pi * x[1])
    gyx, gyy = a * s * pi * cos(pi * x[0]) * sin(pi * x[1]), a * s * pi * sin(pi * x[0]) * cos(pi * x[1])
    det = (1 - gxx) * (1 - gyy) - gxy * gyx
    return {"u_s": (ux, uy), "phi": 1 - (1 - phi0) * det,
            "nu_l": 0.05 * s * cos(pi * x[0]) * cos(pi * x[1]),
            "mu_l": 0.1 * s * cos(pi * x[0] / 2) * (1 + 0.5 * cos(pi * x[1])),
            "d": 0.5 + 0.2 * cos(pi * x[0]) * cos(pi * x[1])}


def _ufl_fields(X, t):
    e = exact(X, t, ufl)
    return [ufl.as_vector(e["u_s"]), e["phi"], e["nu_l"], e["mu_l"], e["d"]]


def consistent_start(pb):
    """The discrete state at t = 0 that satisfies every equation with du_s/dt the exact one.
    Equilibrium is algebraic in u_s, so the interpolant of the exact u_s is not a consistent
    start: the solid would have to jump (undrained) in the first step, and through v_s = F du_s/dt
    that jump's Newton residual grows like |grad du||du|/dt as dt -> 0 (docs/model.md)."""
    from petsc4py import PETSc
    x = pb.create_vector()
    pb.get_state(x)
    xdot = x.duplicate()
    xdot.set(0.0)
    ut = dolfinx.fem.Function(pb.W.sub(0).collapse()[0])
    ut.interpolate(lambda X: np.vstack(exact_rate(X)))
    arr = xdot.getArray()
    n = pb.n_owned()
    dofs = pb.field_dofs("u_s")
    own = dofs < n
    arr[dofs[own]] = ut.x.array[np.arange(len(dofs))[own]]
    F, J = x.duplicate(), pb.create_matrix()
    snes = PETSc.SNES().create(pb.comm)
    snes.setFunction(lambda s, X, G: pb.ifunction(None, 0.0, X, xdot, G), F)
    snes.setJacobian(lambda s, X, A, P: pb.ijacobian(None, 0.0, X, xdot, 0.0, A, P), J, J)
    snes.setTolerances(rtol=1e-12, atol=1e-12, max_it=30)
    snes.getKSP().setType("preonly")
    snes.getKSP().getPC().setType("lu")
    snes.getKSP().getPC().setFactorSolverType("mumps")
    snes.solve(None, x)
    assert snes.getConvergedReason() > 0, snes.getConvergedReason()
    snes.destroy()
    pb.set_state(x)
    return x


def exact_rate(x, a=A):
    """d u_s/dt of exact()."""
    return (4 * a * np.sin(np.pi * x[0]) * np.cos(np.pi * x[1]), 4 * a * np.sin(np.pi * x[0]) * np.sin(np.pi * x[1]))


def mms_errors(n, degree):
    sc = scene.load("inlet-2d", PARAMS + [f"mesh.cells=[{n}, {n}]", f"mesh.degree={degree}",
                                          f"time.t_end={T}", "solver.rtol=1e-9", "solver.atol=1e-9"])
    model = MODELS["poromechanics"]

    def source(v, p, time, ds):
        domain = ufl.domain.extract_unique_domain(v[0])
        X = ufl.SpatialCoordinate(domain)
        tv = ufl.variable(time)
        u = _ufl_fields(X, tv)
        u_t = [ufl.diff(f, tv) for f in u]
        q = dict(p, Q0=0.0)      # no inflow: the boundary term vanishes
        return -model.forms(u, u_t, v, q, terms=sc.energy_terms, ds=ds, boundary=sc.boundary).residual

    pb = build(sc, MPI.COMM_WORLD, source=source)
    interpolate_fields(pb, {
        "u_s": lambda x: np.vstack(exact(x, 0.0, np)["u_s"]),
        "phi": lambda x: exact(x, 0.0, np)["phi"], "nu_l": lambda x: exact(x, 0.0, np)["nu_l"],
        "mu_l": lambda x: exact(x, 0.0, np)["mu_l"], "d": lambda x: exact(x, 0.0, np)["d"]})
    x = consistent_start(pb)
    ts = stepping.make_ts(pb, x, 0.0, 1e-4)
    state = advance(RunState(problem=pb, ts=ts, x=x, t=0.0, t_end=T))
    ts.destroy()
    assert state.status == "completed", state.reason
    pb.set_state(x)
    X = ufl.SpatialCoordinate(pb.mesh)
    ex = _ufl_fields(X, T)
    dxq = ufl.dx(metadata={"quadrature_degree": 10})
    errors = {}
    for i, name in enumerate(pb.model.fields):
        e = ufl.split(pb.u)[i] - ex[i]
        val = dolfinx.fem.assemble_scalar(dolfinx.fem.form(ufl.inner(e, e) * dxq))
        errors[name] = float(np.sqrt(pb.comm.allreduce(val, op=MPI.SUM)))
    return errors


def test_mms_poromechanics_q3():
    """Q3 u_s, phi, nu_l, d and Q2 mu_l (the scenes' degree 2), 4 -> 8 -> 16 cells. Measured
    L2 orders: u_s 1.7, 1.8; phi 2.3, 1.9; nu_l 2.4, 2.7; mu_l 2.3, 2.0; d 2.1, 1.8 — second
    order, not the elements' 4/3: phi is tied to the nodal values of g(grad u_s), one degree
    below u_s (docs/model.md). With u_s in Q2 (degree 1) nu_l does not converge (8.3e-3,
    8.4e-3, 8.4e-3) and phi falls to first order."""
    errs = [mms_errors(n, 2) for n in (4, 8, 16)]
    rates = {f: np.log2(np.array([e[f] for e in errs[:-1]]) / np.array([e[f] for e in errs[1:]]))
             for f in errs[0]}
    for f in errs[0]:
        print(f"{f}: L2 errors {[f'{e[f]:.2e}' for e in errs]}, orders {np.round(rates[f], 2)}")
    for f, r in rates.items():
        assert min(r) > 1.6, (f, r)
