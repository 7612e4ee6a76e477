"""Manufactured solution from the printed equations (not circular): the FE scheme of the 1D
three-phase model converges at second order to a state whose sources come from the paper's
strong form (Eqs. PhiGND, PhiND, d ND with stressND, KortewegND, the 1D Pi_a; ERRATA 1, 3, 7),
derived symbolically by tests/oracle/mms1d.py, which imports nothing of forms/.

tests/test_mms.py takes its source from the solver's own residual, so it confirms the order of
whatever operator is implemented; here a wrong mobility, sign, coefficient, split or damage law
in forms/ leaves an O(1) residual and the error stops converging.  The state crosses J = 1
(the split of Eq. stressND switches inside the domain, back and forth in time), has damage
in tension (d = 0 exactly where J = 1, d up to 0.25) and every energy term on (mixing with
chi_gl, chi_gs; elastic; damage with its gradient; Gamma1, Gamma2, Gamma3).  It is not a no-flux
eigenmode (phase-shifted modes), so the periodic constraint matters.

The FE solves delta E/delta d = 0 per unit current volume (forms: the weak derivative of
psi/J); Eq. d ND is that equation times -2J (ERRATA 3: it is the Euler-Lagrange equation of
g(d) W+ + kappa_c (d^2/4 + Lambda_d d_X^2) per reference volume, dX = dx/J), so its source
enters as -S_d/(2J).  The potentials nu_g, nu_l get no source: they are defined by the fields.
"""
import numpy as np
import pytest
import sympy as sp
import ufl
from mpi4py import MPI

import dolfinx
from engine import scene, stepping
from engine.initial import interpolate_fields
from engine.guards import MaxSteps
from engine.loop import RunState, advance
from engine.problem import build
from oracle import mms1d

SET = ["Gamma1=1e-3", "Gamma2=1.5e-3", "Gamma3=5e-4", "kappa_c=1e-2", "Lambda_d=1e-3", "Mr=5", "Theta=0.05",
       "solver.rtol=1e-9", "solver.atol=1e-9", "solver.jacobian=fresh", "time.t_end=0.002",
       "initial.amplitude=0.0"]
T = 0.002   # the mixture is spinodal and the packing soft (D = 2): by t = 0.02 the discretisation
            # error has been amplified past second order
CELLS = (24, 48, 96)
x, t = mms1d.x, mms1d.t


def manufactured(phi0):
    """(phi_g, phi, d): travelling and decaying modes, so phi crosses phi0 (J = 1) at points that
    move by 0.05 (5 cells of the finest mesh) by T; d = 0.25 ((phi - phi0)/0.042)^2 vanishes
    exactly there."""
    phi = phi0 + 0.03 * sp.cos(2 * sp.pi * (x - 25 * t) + 0.4) + 0.012 * sp.sin(4 * sp.pi * x - 0.3) * sp.exp(-200 * t)
    phi_g = 0.26 + 0.05 * sp.sin(2 * sp.pi * (x + 25 * t) + 1.1) * sp.exp(-100 * t) + 0.02 * sp.cos(2 * sp.pi * x)
    d = 0.25 * ((phi - phi0) / 0.042) ** 2
    return phi_g, phi, d


_UFL = {"sin": ufl.sin, "cos": ufl.cos, "exp": ufl.exp, "log": ufl.ln, "sqrt": ufl.sqrt, "pi": np.pi}


def to_ufl(expr, xs, time):
    """The SymPy expression in (x, t) as a UFL expression of the coordinate xs and the time."""
    return sp.lambdify((x, t), expr, modules=[_UFL], cse=True)(xs, time)


def solve(n, potentials, local=False):
    """L2 errors at T of (phi_g, phi, d): d an unknown (scene cavity) or, local, eliminated
    (scene cavity-local, Lambda_d = 0: the exact d solves Eq. d ND, so it has no source)."""
    if local:
        sc = scene.load("cavity-local", [s for s in SET if not s.startswith("Lambda_d")] + [f"mesh.cells={n}"])
    else:
        sc = scene.load("cavity", SET + [f"mesh.cells={n}", f"potentials={potentials}"])
    p = dict(sc.parameters)
    phi_g, phi, d = manufactured(p["phi0"])
    if local:
        d = mms1d.local_damage(phi, p)
    src = mms1d.three_phase_sources(phi_g, phi, d, p, potentials)

    def source(v, consts, time):
        q, r = v[:2]
        xs = ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(q))[0]
        J = to_ufl(src["J"], xs, time)
        tension = ufl.gt(J, 1.0)
        S = [ufl.conditional(tension, to_ufl(a, xs, time), to_ufl(b, xs, time))
             for a, b in zip(src["tension"], src["compression"])]
        dxq = ufl.dx(metadata={"quadrature_degree": 8})
        if local:
            return -(S[0] * q + S[1] * r) * dxq
        return -(S[0] * q + S[1] * r - S[2] / (2 * J) * v[4]) * dxq

    pb = build(sc, MPI.COMM_WORLD, source=source)
    fields0 = {"phi_g": phi_g, "phi": phi} if local else {"phi_g": phi_g, "phi": phi, "d": d}
    interpolate_fields(pb, {name: (lambda X, f=sp.lambdify(x, e.subs(t, 0), "numpy"): f(X[0]) + 0 * X[0])
                            for name, e in fields0.items()})
    pb.solve_algebraic()
    u = pb.create_vector()
    pb.get_state(u)
    ts = stepping.make_ts(pb, u, 0.0, 1e-5)
    # 170-230 steps here; a wrong operator can crawl instead of diverging: stop it
    run = advance(RunState(problem=pb, ts=ts, x=u, t=0.0, t_end=T), hooks=[MaxSteps(1500)])
    assert run.status == "completed", run.reason
    pb.set_state(u)
    xs = ufl.SpatialCoordinate(pb.mesh)[0]
    J = to_ufl(src["J"], xs, T)
    d_exact = ufl.conditional(ufl.gt(J, 1.0), to_ufl(d[0], xs, T), to_ufl(d[1], xs, T)) if local else to_ufl(d, xs, T)
    d_h = pb.forms.outputs["d"] if local else pb.u.sub(4)
    errs = []
    for u_h, f in ((pb.u.sub(0), to_ufl(phi_g, xs, T)), (pb.u.sub(1), to_ufl(phi, xs, T)), (d_h, d_exact)):
        e = u_h - f
        val = dolfinx.fem.assemble_scalar(dolfinx.fem.form(e ** 2 * ufl.dx(metadata={"quadrature_degree": 8})))
        errs.append(np.sqrt(pb.comm.allreduce(val, op=MPI.SUM)))
    ts.destroy()
    return np.array(errs)


_ERRORS = {}


@pytest.mark.parametrize("potentials", ["derived", "as-printed"])
def test_printed_strong_form_second_order(potentials):
    """L2 errors of phi_g, phi, d at t = T on 24, 48, 96 cells: observed orders > 1.8."""
    e = np.array([solve(n, potentials) for n in CELLS])
    rates = np.log2(e[:-1] / e[1:])
    print(f"{potentials}: L2 errors (phi_g, phi, d) {e.tolist()}, orders {rates.tolist()}")
    assert np.all(rates > 1.8), (e, rates)


def test_eliminated_damage_second_order():
    """The cavity scene with d eliminated (model three-phase-local: d the minimiser of the free
    energy at the current stretch) against the printed equations with Lambda_d = 0, where Eq. d ND
    gives d = 4 (1 - Theta) W+/(kappa_c + 4 (1 - Theta) W+) in tension: orders > 1.8."""
    e = np.array([solve(n, "derived", local=True) for n in CELLS])
    rates = np.log2(e[:-1] / e[1:])
    print(f"local damage: L2 errors (phi_g, phi, d) {e.tolist()}, orders {rates.tolist()}")
    assert np.all(rates > 1.8), (e, rates)


def test_state_exercises_the_switches():
    """The manufactured state crosses J = 1 and damages in tension, at t = 0 and at T."""
    phi_g, phi, d = manufactured(0.5)
    X = np.linspace(0, 1, 2001)
    for tv in (0.0, T):
        J = 0.5 / (1 - sp.lambdify(x, phi.subs(t, tv), "numpy")(X))
        dv = sp.lambdify(x, d.subs(t, tv), "numpy")(X)
        assert J.min() < 0.95 and J.max() > 1.05
        assert dv[J > 1].max() > 0.08 and dv.min() >= 0
        g = sp.lambdify(x, phi_g.subs(t, tv), "numpy")(X)
        assert g.min() > 0.15 and (sp.lambdify(x, phi.subs(t, tv), "numpy")(X) - g).min() > 0.1
