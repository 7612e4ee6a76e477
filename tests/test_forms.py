"""The gas-liquid forms derived from the free energy against hand-written expressions
(paper Eq. CH mug with ERRATA item 6). In-process: runs serially and on 2 ranks."""
import dolfinx
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from forms import energy
from forms.gradient_flow import dxg, lumped, weak_derivative
from forms.models import MODELS
from forms.uniaxial import uniaxial_state

GAS_LIQUID = MODELS["gas-liquid"]

P = {"Mr": 50.0, "chi_gl": 3.5, "Gamma1": 2e-4, "Gamma2": 3e-4, "Gamma3": 1e-4}


def _mesh(n=64):
    return dolfinx.mesh.create_interval(MPI.COMM_WORLD, n, [0.0, 1.0])


def _integrate(mesh, expr, degree=12):
    val = dolfinx.fem.assemble_scalar(dolfinx.fem.form(expr * ufl.dx(metadata={"quadrature_degree": degree})))
    return mesh.comm.allreduce(val, op=MPI.SUM)


def _smooth_phi(mesh):
    x = ufl.SpatialCoordinate(mesh)[0]
    return 0.5 + 0.3 * ufl.sin(2 * ufl.pi * x) + 0.05 * ufl.cos(6 * ufl.pi * x)


def test_energy_density_is_the_cahn_hilliard_energy():
    """f = phi log phi + (1-phi) log(1-phi) + chi phi (1-phi) + Gamma/2 phi_x^2, Gamma = G1 + G2 - G3."""
    mesh = _mesh()
    phi = _smooth_phi(mesh)
    s = uniaxial_state(phi, 1 - phi, phi.dx(0), -phi.dx(0), 0, 0, P, solid=False)
    f = energy.psi(s, P, GAS_LIQUID.terms)
    G = P["Gamma1"] + P["Gamma2"] - P["Gamma3"]
    f_hand = (phi * ufl.ln(phi) + (1 - phi) * ufl.ln(1 - phi) + P["chi_gl"] * phi * (1 - phi)
              + G / 2 * phi.dx(0) ** 2)
    assert abs(_integrate(mesh, f - f_hand)) < 1e-13
    assert abs(_integrate(mesh, f)) > 1e-2


def test_potential_and_printed_chemical_potential():
    """nu = delta F/delta phi_g, and (1 - phi_g) nu_x equals the x-derivative of the printed mu_g (Eq. CH mug)."""
    mesh = _mesh()
    phi = _smooth_phi(mesh)
    V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
    w = ufl.TestFunction(V)
    Pg, Gg = ufl.variable(phi), ufl.variable(ufl.grad(phi))
    s = uniaxial_state(Pg, 1 - Pg, Gg, -Gg, 0, 0, P, solid=False)
    f = energy.psi(s, P, GAS_LIQUID.terms)
    derived = dolfinx.fem.assemble_vector(dolfinx.fem.form(weak_derivative(f, Pg, Gg, w)))
    G = P["Gamma1"] + P["Gamma2"] - P["Gamma3"]
    hand = (ufl.ln(phi / (1 - phi)) + P["chi_gl"] * (1 - 2 * phi)) * w * lumped(w) + G * phi.dx(0) * w.dx(0) * dxg(w)
    hand = dolfinx.fem.assemble_vector(dolfinx.fem.form(hand))
    for b in (derived, hand):
        b.scatter_reverse(dolfinx.la.InsertMode.add)
    n = V.dofmap.index_map.size_local
    np.testing.assert_allclose(derived.array[:n], hand.array[:n], rtol=1e-10, atol=1e-12)  # round-off of two quadratures

    # strong form: nu = ln(phi/(1-phi)) + chi (1 - 2 phi) - Gamma phi_xx; printed mu_g of Eq. CH mug
    chi = P["chi_gl"]
    nu = ufl.ln(phi / (1 - phi)) + chi * (1 - 2 * phi) - G * phi.dx(0).dx(0)
    mu_printed = ufl.ln(phi) + chi * (1 - phi) ** 2 - G * (phi.dx(0) ** 2 / 2 + (1 - phi) * phi.dx(0).dx(0))
    gap = _integrate(mesh, ((1 - phi) * nu.dx(0) - mu_printed.dx(0)) ** 2)
    scale = _integrate(mesh, mu_printed.dx(0) ** 2)
    assert gap < 1e-24 * scale + 1e-26, (gap, scale)


def test_unused_phase_needs_no_parameters():
    """A scene that models no solid needs no chi_gs, no elastic or damage parameters."""
    mesh = _mesh(8)
    phi = _smooth_phi(mesh)
    s = uniaxial_state(phi, 1 - phi, phi.dx(0), -phi.dx(0), 0, 0, {"chi_gl": 1.0, "Gamma1": 1e-3,
                                                                  "Gamma2": 0.0, "Gamma3": 0.0}, solid=False)
    energy.psi(s, {"chi_gl": 1.0, "Gamma1": 1e-3, "Gamma2": 0.0, "Gamma3": 0.0}, ("mix", "interface"))
    with pytest.raises(ValueError, match="unknown energy terms"):
        energy.psi(s, P, ("mix", "magic"))
