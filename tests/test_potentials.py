"""The three-phase 1D model derived from the free energy against the paper's printed
equations, term by term (Eqs. PiG, PiL, stressND, KortewegND, PhiGND, PhiND, d ND).

Smooth profiles phi_g(x), phi(x), d(x) are UFL expressions of x; the derived quantities
are differentiated symbolically and compared in the L2 norm (quadrature degree 12).
Where the derivation and the print differ (ERRATA item 1), the test pins the difference."""
import dolfinx
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from forms import energy
from forms.gradient_flow import flux_potentials
from forms.uniaxial import effective_stress, uniaxial_state

P = {"phi0": 0.5, "Theta": 1e-4, "D": 2.0, "varsigma": 0.1, "chi_gl": 3.5, "chi_gs": 3.0,
     "Gamma1": 1e-4, "Gamma2": 2e-4, "Gamma3": 5e-5, "kappa_c": 1e-2, "Lambda_d": 1e-3, "Mr": 50.0}

MESH = dolfinx.mesh.create_interval(MPI.COMM_WORLD, 32, [0.0, 1.0])
X = ufl.SpatialCoordinate(MESH)[0]
S, C = ufl.sin(2 * ufl.pi * X), ufl.cos(2 * ufl.pi * X)
#: compressed (J < 1 everywhere) and stretched (J > 1, damaged) sample states
STATES = {"compressed": (0.25 + 0.1 * S, 0.45 + 0.04 * C, 0.1 + 0.05 * S),
          "stretched": (0.3 + 0.1 * S, 0.62 + 0.05 * C, 0.4 + 0.3 * S)}


def l2(e):
    v = dolfinx.fem.assemble_scalar(dolfinx.fem.form(e**2 * ufl.dx(metadata={"quadrature_degree": 12})))
    return np.sqrt(MESH.comm.allreduce(v, op=MPI.SUM))


def dx(e):
    return e.dx(0)


def derived(phi_g, phi, d, terms):
    """Energy density per current volume and the variational derivatives (strong form)."""
    Pg, Pl = ufl.variable(phi_g), ufl.variable(phi - phi_g)
    Gg, Gl = ufl.variable(dx(phi_g)), ufl.variable(dx(phi) - dx(phi_g))
    D, Gd = ufl.variable(d), ufl.variable(dx(d))
    s = uniaxial_state(Pg, Pl, Gg, Gl, D, Gd, P, solid=True)
    f = energy.psi(s, P, terms) / s.J
    nu_g = ufl.diff(f, Pg) - dx(ufl.diff(f, Gg))
    nu_l = ufl.diff(f, Pl) - dx(ufl.diff(f, Gl))
    delta_d = ufl.diff(f, D) - dx(ufl.diff(f, Gd))
    return f, nu_g, nu_l, delta_d


def printed(phi_g, phi, d):
    """The paper's printed 1D expressions, typed from the text."""
    p = P
    phi_l, phi_s = phi - phi_g, 1 - phi
    J = (1 - p["phi0"]) / (1 - phi)
    Pi_g = ufl.ln(phi_g) + phi_s + (1 - phi_g) * (p["chi_gl"] * phi_l + p["chi_gs"] * phi_s)
    Pi_l = ufl.ln(phi_l) + phi_s + phi_g * (p["chi_gl"] * phi_g - p["chi_gs"] * phi_s)
    Psi_g = Pi_g - p["Gamma1"] * dx(dx(phi_g)) - p["Gamma3"] / 2 * dx(dx(phi_l))
    Psi_l = Pi_l - p["Gamma2"] * dx(dx(phi_l)) - p["Gamma3"] / 2 * dx(dx(phi_g))
    sigma0 = (J - 1 / J + p["varsigma"] * ufl.ln(J) / J) / p["D"]
    g = (1 - p["Theta"]) * (1 - d) ** 2 + p["Theta"]
    sigma = ufl.conditional(ufl.le(J, 1), sigma0, sigma0 * g)
    K = (p["Gamma1"] * (phi_g * dx(dx(phi_g)) - dx(phi_g) ** 2 / 2)
         + p["Gamma2"] * (phi_l * dx(dx(phi_l)) - dx(phi_l) ** 2 / 2)
         + p["Gamma3"] / 2 * (phi_g * dx(dx(phi_l)) + phi_l * dx(dx(phi_g)) - dx(phi_l) * dx(phi_g)))
    W0 = (J**2 - 1 - 2 * ufl.ln(J) + p["varsigma"] * ufl.ln(J) ** 2) / (2 * p["D"])
    W_plus = ufl.conditional(ufl.le(J, 1), 0.0, W0)
    return dict(Pi_g=Pi_g, Pi_l=Pi_l, Psi_g=Psi_g, Psi_l=Psi_l, sigma=sigma, K=K, W_plus=W_plus, J=J)


@pytest.mark.parametrize("state", STATES)
def test_flux_potentials_match_PhiGND_PhiND(state):
    """mu_a' from the free energy = (Psi_a + sigma'_xx + K_xx)' of the paper - (delta E/delta d) d_x.

    The last term vanishes where d solves its equation (d ND): the Eulerian derivative at fixed
    d(x) and the paper's Lagrangian one then agree. For the liquid the identity holds only after
    adding the term chi_gl phi_g phi_s that the printed Pi_l lacks (ERRATA item 1)."""
    phi_g, phi, d = STATES[state]
    _, nu_g, nu_l, delta_d = derived(phi_g, phi, d, ("mix", "elastic", "damage", "interface"))
    dmu_g, dmu_l = flux_potentials(phi_g, phi - phi_g, dx(nu_g), dx(nu_l))
    pr = printed(phi_g, phi, d)
    drive_g = dx(pr["Psi_g"] + pr["sigma"] + pr["K"]) - delta_d * dx(d)
    drive_l = dx(pr["Psi_l"] + pr["sigma"] + pr["K"]) - delta_d * dx(d)
    missing = dx(P["chi_gl"] * phi_g * (1 - phi))
    scale = l2(drive_g) + l2(drive_l)
    assert l2(dmu_g - drive_g) < 1e-10 * scale
    assert l2(dmu_l - drive_l - missing) < 1e-10 * scale       # derived = printed + chi_gl phi_g phi_s
    assert l2(dmu_l - drive_l) > 1e-2 * l2(drive_l)              # ... and that term is not small


@pytest.mark.parametrize("state", STATES)
def test_interaction_potentials_term_by_term(state):
    """Homogeneous part (Eqs. PiG, PiL): Pi_a = f + (1 - phi_a) df/dphi_a - phi_b df/dphi_b of psi_mix/J."""
    phi_g, phi, d = STATES[state]
    Pg, Pl = ufl.variable(phi_g), ufl.variable(phi - phi_g)
    s = uniaxial_state(Pg, Pl, 0, 0, d, 0, P, solid=True)
    f = energy.psi_mix(s, P) / s.J
    Pi_g = f + (1 - Pg) * ufl.diff(f, Pg) - Pl * ufl.diff(f, Pl)
    Pi_l = f + (1 - Pl) * ufl.diff(f, Pl) - Pg * ufl.diff(f, Pg)
    pr = printed(phi_g, phi, d)
    assert l2(Pi_g - pr["Pi_g"]) < 1e-12 * l2(pr["Pi_g"])
    assert l2(Pi_l - pr["Pi_l"] - P["chi_gl"] * phi_g * (1 - phi)) < 1e-12 * l2(pr["Pi_l"])


@pytest.mark.parametrize("state", STATES)
def test_stress_and_tensile_energy(state):
    """sigma'_xx = d psi_elastic/dF_xx (Eq. stressND) and W+ (Eq. d ND) from the tensor split."""
    phi_g, phi, d = STATES[state]
    pr = printed(phi_g, phi, d)
    assert l2(effective_stress(phi, d, P) - pr["sigma"]) < 1e-12 * l2(pr["sigma"])
    F = ufl.as_matrix([[pr["J"], 0, 0], [0, 1, 0], [0, 0, 1]])
    s = energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=ufl.zero((3,)), grad_phi_l=ufl.zero((3,)),
                     F=F, stretches=(pr["J"], 1, 1), d=d, grad0_d=ufl.zero((3,)))
    W_plus, _ = energy.tension_compression(s, P)
    assert l2(W_plus - pr["W_plus"]) < 1e-12 * (l2(pr["W_plus"]) + 1e-300) + 1e-300


@pytest.mark.parametrize("state", STATES)
def test_damage_equation_d_ND(state):
    """delta E/delta d = 0 is Eq. d ND times -1/(2J), with d_XX = J (J d_x)_x (ERRATA items 3, 7)."""
    phi_g, phi, d = STATES[state]
    _, _, _, delta_d = derived(phi_g, phi, d, ("mix", "elastic", "damage", "interface"))
    pr = printed(phi_g, phi, d)
    J = pr["J"]
    d_XX = J * dx(J * dx(d))
    dND = 4 * (1 - P["Theta"]) * (1 - d) * pr["W_plus"] + 4 * P["kappa_c"] * P["Lambda_d"] * d_XX - P["kappa_c"] * d
    assert l2(-2 * J * delta_d - dND) < 1e-10 * (l2(dND) + 1e-12)


def test_as_printed_option_differs_only_in_Pi_l():
    from forms.gradient_flow import printed_Pi_l_correction
    phi_g, phi, _ = STATES["compressed"]
    assert l2(printed_Pi_l_correction(phi_g, phi - phi_g, P) + P["chi_gl"] * phi_g * (1 - phi)) < 1e-14
