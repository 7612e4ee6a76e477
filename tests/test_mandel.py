"""Mandel's problem (scene mandel-2d): the deforming skeleton in its small-strain limit against
the classical series solution (tests/oracle/mandel.py, Cheng and Detournay 1988).

The oracle needs the linear moduli; they come from the free energy (the second derivatives of
psi_elastic at F = I along a simple shear and a uniaxial strain), not from the code's
docstrings, and the Darcy mobility phi0 of the model's flux w_l = -phi grad mu_l. With
incompressible grains and liquid, B = 1 and nu_u = 1/2. The plate is a rigid, frictionless,
impermeable one (the engine's tie of u_y on the top face) pressed with a load that rises over
a short ramp (the oracle averages its step response over the ramp)."""
import dolfinx
import h5py
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from conftest import run_scenes
from engine import records, scene
from forms import energy, eulerian
from oracle.mandel import Mandel

TIMES = [0.005, 0.02, 0.13, 0.4, 1.0]


def moduli(p: dict) -> tuple[float, float]:
    """(G, M = lambda + 2G) of psi_elastic linearised at F = I, undamaged (plane strain)."""
    mesh = dolfinx.mesh.create_unit_square(MPI.COMM_SELF, 1, 1)
    eps = dolfinx.fem.Constant(mesh, 0.0)
    e = ufl.variable(eps)
    out = []
    for F in (ufl.as_matrix([[1, e], [0, 1]]), ufl.as_matrix([[1 + e, 0], [0, 1]])):
        s = energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=ufl.zero((3,)), grad_phi_l=ufl.zero((3,)),
                         F=eulerian.embed_matrix(F), stretches=None, d=0.0, grad0_d=ufl.zero((3,)), C=F.T * F)
        second = ufl.diff(ufl.diff(energy.psi_elastic(s, p), e), e)
        form = dolfinx.fem.form(second * ufl.dx(domain=mesh, metadata={"quadrature_degree": 0}))
        out.append(dolfinx.fem.assemble_scalar(form))
    return out[0], out[1]


@pytest.fixture(scope="module")
def mandel_run(tmp_path_factory):
    sc = scene.load("mandel-2d", [f"time.output_times={TIMES}", f"time.t_end={TIMES[-1]}"])
    base = run_scenes(tmp_path_factory, "mandel", {"run": sc})
    return sc, f"{base}/run"


def oracle(sc) -> Mandel:
    p, top = sc.parameters, sc.boundary["top"]
    G, M = moduli(p)
    lam = M - 2 * G
    (x0, x1), (y0, y1) = sc.mesh["domain"]
    a = x1 - x0
    return Mandel(a=a, F=top["load"] * a, G=G, nu=lam / (2 * (lam + G)), c=p["phi0"] * M, ramp=top["ramp"])


def test_moduli_from_the_energy():
    """The neo-Hookean W_el of the appendix linearises to G = 1/D, lambda = varsigma/D."""
    p = scene.load("mandel-2d").parameters
    G, M = moduli(p)
    assert G == pytest.approx(1 / p["D"], rel=1e-12)
    assert M == pytest.approx((2 + p["varsigma"]) / p["D"], rel=1e-12)


def fields(outdir):
    with h5py.File(f"{outdir}/fields.h5", "r") as f:
        x = f["Mesh/mesh/geometry"][:, :2]
        out = {}
        for name in ("mu_l", "X_1"):
            grp = f[f"Function/{name}"]
            out[name] = {float(k.replace("_", ".")): grp[k][:, 0] for k in grp}
    return x, out


def test_mandel_pressure_and_settlement(mandel_run):
    """Pore pressure at every node and the plate's settlement against the series, at five
    times from the undrained start to late drainage; the pressure in the middle rises above
    its undrained value (Mandel-Cryer) before it decays. Measured (20 x 5 Q3/Q2 cells, rtol
    1e-6): pressure within 9.4e-4 p0 (t = 0.005, the drained side's boundary layer) and 2e-4
    p0 later; settlement within 7e-5 (the geometric nonlinearity at strains of 5e-5)."""
    sc, out = mandel_run
    m = oracle(sc)
    p0 = m.F / (2 * m.a)                      # the undrained pressure B (1 + nu_u) F / (3 a)
    s = records.read_summary(out) if MPI.COMM_WORLD.rank == 0 else None
    if MPI.COMM_WORLD.rank != 0:
        return
    assert s["status"] == "completed", s["reason"]
    x, f = fields(out)
    b = sc.mesh["domain"][1][1]
    top = np.isclose(x[:, 1], b)
    middle = np.argmin(np.hypot(x[:, 0], x[:, 1]))
    centre = {}
    for t in TIMES:
        key = min(f["mu_l"], key=lambda k: abs(k - t))
        assert abs(key - t) < 1e-9
        p, want = f["mu_l"][key], m.pressure(x[:, 0], [t])[0]
        err = np.abs(p - want).max() / p0
        strain = np.mean(x[top, 1] - f["X_1"][key][top]) / b       # u_y = y - X_y on the plate
        strain_want = m.strain_yy([t])[0]
        print(f"t = {t}: p(0)/p0 = {p[middle] / p0:.5f} (series {want[middle] / p0:.5f}), max |p - series| "
              f"= {err:.2e} p0; strain {strain:.6e} (series {strain_want:.6e})")
        assert err < (2e-3 if t < 0.01 else 1e-3)
        assert strain == pytest.approx(strain_want, rel=2e-4)
        centre[t] = p[middle] / p0
    assert centre[0.13] > 1.12 and centre[0.13] > centre[0.005]    # Mandel-Cryer: series 1.1432
    assert centre[1.0] < 0.7                                          # then it drains: series 0.656
