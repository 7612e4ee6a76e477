"""The discrete energy law of the skeleton models, against the Rayleighian by hand.

The equations are the stationarity conditions of a Rayleighian (forms.models.
three_phase_poromechanics, forms.models.poromechanics), so every solution has
dE/dt = -(the dissipation) + (the boundary work). The discrete forms keep this exactly, not only
in the limit h -> 0, when the equilibrium is tested with the changes of the discrete
displacement (the solid then moves by F zeta) and the pressure's terms in the equilibrium and
the continuity equation are one bilinear form. Then, for ANY state and any rates of the
evolving unknowns, with dphi/dt the nodal values of the constraint's rate, the residual tested
with

    zeta = du_s/dt, q_l = -mu_l, s_l = -dphi_l/dt     (and with gas: q = nu_g - nu_l, s_g = -dphi_g/dt)

(the constraint's and the damage's tests 0) is dE/dt + integral (Mr phi_g |grad mu_g|^2 +
phi_l |grad mu_l|^2 + eta_s |sym grad v_s|^2) dx, v_s = F du_s/dt, mu_g = nu_g - nu_l + mu_l,
to rounding, whatever the state's boundary values (the terms cancel point by point: no
integration by parts is needed). A scheme without it (the equilibrium tested with the solid's
motion, F du/dt being no discrete function, or mu_l div zeta against the continuity's
v_s . grad q) creates energy where the deformation is large and under-resolved: at the 2D
cavities' tips, where the runs crawled (docs/cavity-notes.md, "The energy law of the discrete scheme").
"""
import numpy as np
import pytest
from mpi4py import MPI

from engine import scene

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: forms on a small box")

s, c = np.sin, np.cos


def _set(pb, values):
    """A Function on the problem's space with the named fields set from callables (others 0)."""
    import dolfinx
    from engine.initial import interpolate_fields
    interpolate_fields(pb, values)
    out = dolfinx.fem.Function(pb.V)
    out.x.array[:] = pb.u.x.array
    return out


def _law(sc, G0, state, rates, probe, dissipation):
    """(the residual tested with probe(u, u_t), dE/dt, the dissipation) at the state and rates
    (callables of x per field); the porosity and its rate set from the constraint."""
    import dolfinx
    import dolfinx_mpc
    import ufl
    from engine.problem import build
    p = sc.parameters
    pb = build(sc, MPI.COMM_SELF)
    u_t = _set(pb, rates)
    u = _set(pb, state)
    n = pb.mesh.geometry.dim
    us, U_t = ufl.split(u)[0], ufl.split(u_t)[0]
    Finv = ufl.Identity(n) - (G0 + ufl.grad(us))
    g = 1 - (1 - p["phi0"]) * ufl.det(Finv)
    g_rate = (1 - p["phi0"]) * ufl.det(Finv) * ufl.tr(ufl.inv(Finv) * ufl.grad(U_t))   # Jacobi's formula
    k_u = sc.mesh["degree"] + 1                   # u_s's degree: the nodal (GLL) rule of its nodes
    dxn = ufl.dx(metadata={"quadrature_rule": "GLL", "quadrature_degree": 2 * k_u - 1})
    # the constraint at a node averages its cells' (discontinuous) grad u_s: the porosity and its
    # rate there are the lumped projections, sum_cells w g / sum_cells w (periodic images joined)
    i_phi = pb.model.fields.index("phi")
    r = ufl.TestFunctions(pb.W)[i_phi]
    mass = dolfinx_mpc.assemble_vector(dolfinx.fem.form(r * dxn), pb.mpc).array
    dofs = pb.field_dofs("phi")
    for target, expr in ((u, g), (u_t, g_rate)):
        b = dolfinx_mpc.assemble_vector(dolfinx.fem.form(expr * r * dxn), pb.mpc).array
        m = mass[dofs]
        target.x.array[dofs] = np.divide(b[dofs], m, out=np.zeros_like(m), where=m != 0)
        pb.mpc.backsubstitution(target)
    pb.u.x.array[:] = u.x.array
    pb.u_t.x.array[:] = u_t.x.array
    f, f_t = ufl.split(pb.u), ufl.split(pb.u_t)
    v_s = ufl.inv(Finv) * f_t[0]
    tests = probe(f, f_t)
    v = ufl.TestFunction(pb.W)
    tests += [0.0] * (v.ufl_shape[0] - len(tests))       # the frame's multipliers: not tested
    values = []
    for form in (ufl.replace(pb.forms.residual, {v: ufl.as_vector(tests)}),
                 ufl.derivative(pb.forms.energy, pb.u, pb.u_t),
                 dissipation(f, v_s, p) * dxn):
        values.append(dolfinx.fem.assemble_scalar(dolfinx.fem.form(form)))
    print("tested residual {:.12e}  dE/dt {:.12e}  dissipation {:.12e}".format(*values))
    return values


def _check(R, rate, diss):
    assert diss > 0 and abs(rate) > 0.1 * diss        # both parts count
    assert R == pytest.approx(rate + diss, rel=1e-10, abs=1e-12 * (abs(rate) + diss))


@pytest.mark.parametrize("overrides", [[], ["dilation_split=0", "eta_s=1e-3", "Mr=5"]],
                         ids=["cavity-2d", "tang-split"])
def test_the_three_phase_forms_dissipate_the_free_energy_exactly(overrides):
    """cavity-2d's forms (every energy term: mixing, elastic with the split, damage, interface,
    floor, tie) on a 4 x 4 box, deformed far from the base (phi 0.33-0.55), damaged (d 0.1-0.7),
    with arbitrary smooth potentials and rates."""
    import ufl
    from forms.models.three_phase_poromechanics import mean_gradient
    sc = scene.load("cavity-2d", ["mesh.cells=[4, 4]", "initial.amplitude=0.0"] + overrides)
    k = 2 * np.pi / 0.125
    state = {"u_s": lambda x: np.stack([0.3 / k * s(k * x[1]) + 0.15 / k * s(k * x[0]) * c(k * x[1]),
                                        0.12 / k * c(k * x[0]) - 0.05 / k * s(2 * k * x[1])]),
             "phi_g": lambda x: 0.2 + 0.05 * s(k * x[0] + 1) * c(k * x[1]),
             "nu_g": lambda x: 0.006 * c(k * x[0]) + 0.004 * s(k * (x[0] + x[1])),
             "nu_l": lambda x: -0.004 * s(k * x[1] + 0.5) + 0.002 * c(k * x[0]),
             "mu_l": lambda x: 0.008 * s(k * x[0]) * s(k * x[1]) + 0.002 * c(k * x[1]),
             "d": lambda x: 0.4 + 0.3 * s(k * x[0]) * c(k * x[1] - 0.3)}
    rates = {"u_s": lambda x: np.stack([20 / k * c(k * x[0] + 0.2) * s(k * x[1]), 15 / k * s(k * x[0] - x[1] * k)]),
             "phi_g": lambda x: 30 * c(k * x[1]) + 10 * s(k * x[0])}

    def probe(f, f_t):
        us, phi_g, phi, nu_g, nu_l, mu_l, d = f[:7]
        U_t, Pg_t, phi_t = f_t[:3]
        return [U_t[0], U_t[1], nu_g - nu_l, 0.0, -Pg_t, -(phi_t - Pg_t), -mu_l, 0.0]

    def dissipation(f, v_s, p):
        us, phi_g, phi, nu_g, nu_l, mu_l, d = f[:7]
        grad_mu_g = ufl.grad(nu_g - nu_l + mu_l)
        return (p["Mr"] * phi_g * ufl.inner(grad_mu_g, grad_mu_g)
                + (phi - phi_g) * ufl.inner(ufl.grad(mu_l), ufl.grad(mu_l))
                + p["eta_s"] * ufl.inner(ufl.sym(ufl.grad(v_s)), ufl.sym(ufl.grad(v_s))))

    _check(*_law(sc, mean_gradient(sc.parameters, 2), state, rates, probe, dissipation))


@pytest.mark.parametrize("top", ["rollers", "free"])
def test_the_liquid_solid_forms_dissipate_the_free_energy_exactly(top):
    """inlet-2d's forms (the deforming skeleton with damage and the Korteweg term; no inflow,
    Q0 = 0) on a 4 x 4 box, with the top face sliding (rollers) or free, sealed: a free face's
    pressure term (mu_l zeta.n) and the continuity's (v_s.n q) cancel there as the volume terms
    do. The solid moves through the top face (du_s/dt . n != 0 there) and mu_l is not 0 on it."""
    import ufl
    sc = scene.load("inlet-2d", ["mesh.cells=[4, 4]", "initial.amplitude=0.0", "Q0=0",
                                 f'boundary.top.skeleton="{top}"', 'boundary.top.liquid="sealed"'])
    assert sc.boundary["top"]["skeleton"] == top
    pi = np.pi
    state = {"u_s": lambda x: np.stack([0.05 * s(pi * x[0]) * c(pi * x[1]), 0.04 * s(pi * x[0]) * (1 + x[1]) * c(2 * x[1])]),
             "nu_l": lambda x: 0.01 * c(pi * x[0]) + 0.005 * s(pi * x[1]),
             "mu_l": lambda x: 0.02 * c(pi * x[0] / 2) * (1 + 0.5 * c(pi * x[1])),
             "d": lambda x: 0.5 + 0.3 * c(pi * x[0]) * s(pi * x[1])}
    rates = {"u_s": lambda x: np.stack([0.3 * s(pi * x[0]) * s(pi * x[1]), 0.2 * s(pi * x[0]) * (x[1] + 0.3 * x[1] ** 2)])}

    def probe(f, f_t):
        U_t, phi_t = f_t[0], f_t[1]
        return [U_t[0], U_t[1], 0.0, -phi_t, -f[3], 0.0]

    def dissipation(f, v_s, p):
        return f[1] * ufl.inner(ufl.grad(f[3]), ufl.grad(f[3]))

    _check(*_law(sc, ufl.zero((2, 2)), state, rates, probe, dissipation))


def test_a_run_counts_the_steps_where_the_energy_rose():
    """summary.json's energy_rises (engine.records.energy_rises) on a curve made by hand: two
    rises above 1e-10 |E| (one of 2e-6 |E| at t = 3, the largest), one at rounding (5e-12 |E|)
    not counted, a fall between."""
    from engine.records import energy_rises
    rows = [[0.0, -1.0], [1.0, -1.0 + 1e-6], [2.0, -1.0 + 1e-6 + 5e-12], [3.0, -1.0 + 3e-6], [4.0, -2.0]]
    r = energy_rises(rows)
    assert r["steps"] == 2 and r["at"] == 3.0
    assert r["largest_relative"] == pytest.approx((2e-6 - 5e-12) / (1 - 1e-6 - 5e-12), rel=1e-6)
    assert r["total"] == pytest.approx(3e-6 - 5e-12, rel=1e-6)
    assert energy_rises([[0.0, 1.0], [1.0, 0.5]]) == {"steps": 0, "largest_relative": 0.0, "at": None, "total": 0.0}
    assert energy_rises([])["steps"] == 0
