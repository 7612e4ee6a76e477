"""Manufactured solution for the 1D three-phase operator (Eqs. PhiGND, PhiND, d ND): the
scheme (P1, lumped reaction terms, BDF) converges at second order in the mesh size.

A smooth periodic exact state (phi_g, phi, d)(x, t), compressed (J < 1) so that no switch of
the tension/compression split is crossed, with its exact potentials nu_a = delta E/delta phi_a;
the source is the model's own weak residual evaluated at the exact state, so the discrete
problem R(u_h) = R(u*) has u* as solution of the continuous one."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
from forms import energy
from engine import scene, stepping
from engine.initial import interpolate_fields
from engine.loop import RunState, advance
from engine.problem import build
from forms.models import MODELS
from forms.uniaxial import uniaxial_state

SET = ["Gamma1=1e-3", "Gamma2=1e-3", "Gamma3=5e-4", "kappa_c=1e-2", "Lambda_d=1e-3", "Mr=5",
       "solver.rtol=1e-9", "solver.atol=1e-9", "time.t_end=0.02", "initial.amplitude=0.0"]
T = 0.02


def exact(x, t, lib):
    """(phi_g, phi, d) at x, t with lib = ufl or numpy."""
    s, c = lib.sin(2 * np.pi * x), lib.cos(2 * np.pi * x)
    et = lib.exp(-5 * t) if lib is np else ufl.exp(-5 * t)
    return (0.26 + 0.05 * s * et + 0.02 * c, 0.45 + 0.03 * c * et, 0.1 + 0.05 * s * et)


def solve(n):
    sc = scene.load("cavity", SET + [f"mesh.cells={n}"])
    model = MODELS[sc.model]

    def source(v, p, time):
        x = ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(v[0]))[0]
        tv = ufl.variable(time)
        g, ph, d = exact(x, tv, ufl)
        Pg, Pl = ufl.variable(g), ufl.variable(ph - g)
        Gg, Gl = ufl.variable(g.dx(0)), ufl.variable(ph.dx(0) - g.dx(0))
        s = uniaxial_state(Pg, Pl, Gg, Gl, d, d.dx(0), p, solid=True)
        f = energy.psi(s, p, model.terms) / s.J
        nu_g = ufl.diff(f, Pg) - ufl.diff(f, Gg).dx(0)
        nu_l = ufl.diff(f, Pl) - ufl.diff(f, Gl).dx(0)
        u_ex = [g, ph, nu_g, nu_l, d]
        u_t_ex = [ufl.diff(e, tv) for e in u_ex]
        return -model.forms(u_ex, u_t_ex, v, p).residual

    pb = build(sc, MPI.COMM_WORLD, source=source)
    interpolate_fields(pb, {name: (lambda x, i=i: exact(x[0], 0.0, np)[i])
                            for i, name in enumerate(("phi_g", "phi", "d"))})
    pb.solve_algebraic()
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, 1e-5)
    state = advance(RunState(problem=pb, ts=ts, x=x, t=0.0, t_end=T))   # the run's loop, no hooks
    assert state.status == "completed", state.reason
    pb.set_state(x)
    pb.time.value = T
    xs = ufl.SpatialCoordinate(pb.mesh)[0]
    ex = exact(xs, T, ufl)
    errs = []
    for i, e in zip((0, 1, 4), ex):
        val = dolfinx.fem.assemble_scalar(dolfinx.fem.form((pb.u.sub(i) - e) ** 2 *
                                          ufl.dx(metadata={"quadrature_degree": 8})))
        errs.append(np.sqrt(pb.comm.allreduce(val, op=MPI.SUM)))
    ts.destroy()
    return np.array(errs)


@pytest.mark.parametrize("field", [0, 1, 2], ids=["phi_g", "phi", "d"])
def test_second_order_in_h(field, errors=[]):
    if not errors:
        errors.extend(solve(n) for n in (24, 48, 96))
    e = np.array([row[field] for row in errors])
    rates = np.log2(e[:-1] / e[1:])
    print(f"L2 errors {e}, observed orders {rates}")
    assert np.all(rates > 1.8), (e, rates)
