"""The uniaxial (1D) reduction of the model and its mixed weak forms.

The tensor-form free energy of `forms.energy` is reduced by substitution:
F = diag(J, 1, 1) with J = (1 - phi0)/phi_s (Eq. Incompressibility), principal
stretches (J, 1, 1), Eulerian gradients (d/dx, 0, 0) and the Lagrangian damage
gradient grad0 d = F^T grad d = (J d_x, 0, 0) (ERRATA item 7).

Structure of every model (a gradient flow, derived in docs/model.md):
E = integral of f dx, f = psi/J the energy per unit current volume, and the
exchange potentials nu_a = delta E / delta phi_a (a = g, l; phi_s eliminated) are
unknowns of the mixed system, obtained from f with ufl.diff. Mechanical
equilibrium turns them into the flux-driving potentials
    mu_g' = (1 - phi_g) nu_g' - phi_l nu_l',  mu_l' = -phi_g nu_g' + (1 - phi_l) nu_l',
which are the derivatives of the paper's Psi_a + sigma'_xx + K_xx: the effective
and the Korteweg stress are not added by hand, they come out of f.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import ufl

from forms import energy


def _dx(u):
    return u.dx(0)


def _vec(a):
    if isinstance(a, (int, float)) and a == 0:
        return ufl.zero((3,))
    return ufl.as_vector([a, 0, 0])


def uniaxial_state(phi_g, phi_l, grad_g, grad_l, d, grad_d, p: Mapping, solid: bool) -> energy.State:
    """Substitute the uniaxial kinematics into the tensor-form state.

    phi_g, phi_l and their x-derivatives may be the number 0 for a phase that
    the scene does not model; without solid (solid=False) F is the identity.
    """
    if solid:
        phi_s = 1 - phi_g - phi_l
        J = (1 - p["phi0"]) / phi_s
    else:
        phi_s, J = 0, 1
    F = ufl.as_matrix([[J, 0, 0], [0, 1, 0], [0, 0, 1]])
    return energy.State(phi_g=phi_g, phi_l=phi_l, phi_s=phi_s,
                        grad_phi_g=_vec(grad_g), grad_phi_l=_vec(grad_l),
                        F=F, stretches=(J, 1, 1), d=d, grad0_d=_vec(J * grad_d))


def J_of(phi, p):
    """J = (1 - phi0)/(1 - phi) (Eq. Incompressibility)."""
    return (1 - p["phi0"]) / (1 - phi)


def lumped(v):
    """Measure of the terms tested with v itself (not v_x): Gauss-Lobatto points at the nodes of
    v's (GLL-node) Lagrange element, which lumps their mass, so that nodal values decide them (a
    discrete maximum principle for the damage, the logs evaluated only at the nodes, where the
    solver checks the bounds). Degree 1: the trapezoidal (vertex) rule."""
    k = _degree(v)
    return ufl.dx(metadata={"quadrature_rule": "GLL", "quadrature_degree": 2 * k - 1})


def dxg(v):
    """Measure of the terms tested with v_x: a fixed Gauss rule (k + 1 points for degree k), the same
    for the residual and its Jacobian, so that Newton sees the exact derivative of what it solves."""
    return ufl.dx(metadata={"quadrature_degree": 2 * _degree(v)})


def _degree(v) -> int:
    """Polynomial degree of a test function (or a component of a mixed one)."""
    return max(1, ufl.algorithms.estimate_total_polynomial_degree(v))


def weak_derivative(f, var, grad_var, v):
    """Weak form of delta(integral f dx)/delta var in direction v (var, grad_var: ufl.variable)."""
    return ufl.diff(f, var) * v * lumped(v) + ufl.diff(f, grad_var) * _dx(v) * dxg(v)


def effective_stress(phi, d, p: Mapping):
    """sigma'_xx = d psi_elastic / dF_xx at F = diag(J,1,1) (Eqs. Stress definition, stressND)."""
    Jv = ufl.variable(J_of(phi, p))
    F = ufl.as_matrix([[Jv, 0, 0], [0, 1, 0], [0, 0, 1]])
    s = energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=_vec(0), grad_phi_l=_vec(0),
                     F=F, stretches=(Jv, 1, 1), d=d, grad0_d=_vec(0))
    return ufl.diff(energy.psi_elastic(s, p), Jv)


@dataclass(frozen=True)
class Forms:
    """What a model hands to the solver: UFL forms and expressions, nothing else."""

    residual: ufl.Form                      # F(u, u_t; v) = 0
    energy: ufl.Form                        # E = integral of f dx
    totals: Mapping[str, ufl.Form]          # conserved integrals, e.g. gas
    outputs: Mapping[str, ufl.core.expr.Expr]   # fields written to fields.xdmf
    positive: Mapping[str, ufl.core.expr.Expr]  # quantities that must stay > 0


@dataclass(frozen=True)
class Model:
    """A scene's model: its unknowns (in order), which are algebraic, and its forms."""

    name: str
    fields: Sequence[str]
    algebraic: Sequence[str]
    terms: Sequence[str]
    parameters: Sequence[str]
    build: Callable[..., Forms] = field(repr=False)
    periodic_only: bool = False
    potentials: Sequence[str] = ("derived",)   # variants of the potentials this model offers
    splits: Mapping[str, Sequence[str]] | None = None   # block structure for PCFIELDSPLIT
    bounds: Mapping[str, tuple] = field(default_factory=dict)   # admissible range of a field, e.g. d in [0, 1]

    def forms(self, u, u_t, v, p, terms=None, potentials="derived") -> Forms:
        if potentials not in self.potentials:
            raise ValueError(f"model {self.name} offers potentials {self.potentials}, not {potentials!r}")
        kw = {"potentials": potentials} if len(self.potentials) > 1 else {}
        return self.build(u, u_t, v, p, tuple(terms or self.terms), **kw)


# --- gas-liquid (no solid): section "Gas-Liquid System", ERRATA item 6 ----------

def _gas_liquid(u, u_t, v, p, terms):
    """Cahn-Hilliard limit (Eq. CH full): a gradient flow with mobility Mr phi_g (1 - phi_g)."""
    phi_g, nu_g = u
    q, w = v
    Pg = ufl.variable(phi_g)
    Gg = ufl.variable(_dx(phi_g))
    s = uniaxial_state(Pg, 1 - Pg, Gg, -Gg, 0, 0, p, solid=False)
    f = energy.psi(s, p, terms)
    mobility = p["Mr"] * phi_g * (1 - phi_g)
    residual = u_t[0] * q * lumped(q) + mobility * _dx(nu_g) * _dx(q) * dxg(q) \
        + nu_g * w * lumped(w) - weak_derivative(f, Pg, Gg, w)
    return Forms(residual=residual, energy=f * ufl.dx,
                 totals={"gas": phi_g * ufl.dx},
                 outputs={"phi_g": phi_g, "phi_l": 1 - phi_g, "nu_g": nu_g},
                 positive={"phi_g": phi_g, "phi_l": 1 - phi_g})


GAS_LIQUID = Model(
    name="gas-liquid", fields=("phi_g", "nu_g"), algebraic=("nu_g",),
    terms=("mix", "interface"),
    parameters=("Mr", "chi_gl", "Gamma1", "Gamma2", "Gamma3"),
    build=_gas_liquid, periodic_only=True)


# --- three phases: Eqs. PhiGND, PhiND, d ND with stressND and KortewegND -------------

def exchange_potentials(f, variables, tests):
    """Weak forms nu_a v_a - delta E/delta phi_a [v_a] for (nu_a, (Pa, Ga), v_a) triples."""
    return sum(nu * v * lumped(v) - weak_derivative(f, P, G, v) for nu, (P, G), v in zip(*variables, tests))


def flux_potentials(phi_g, phi_l, grad_nu_g, grad_nu_l):
    """x-derivatives of the flux-driving potentials (Psi_a + sigma'_xx + K_xx)_x from mechanical
    equilibrium: mu_g' = (1-phi_g) nu_g' - phi_l nu_l', mu_l' = -phi_g nu_g' + (1-phi_l) nu_l'.
    grad_nu_g = 0 for a scene without gas."""
    return (1 - phi_g) * grad_nu_g - phi_l * grad_nu_l, -phi_g * grad_nu_g + (1 - phi_l) * grad_nu_l


def relative_fluxes(phi_g, phi, dmu_g, dmu_l, p):
    """Fluxes relative to the mixture of gas and of pore fluid (Eqs. Gas evolution, Porosity
    evolution) with w_g = -Mr phi_g mu_g', w_l = -phi_l mu_l' (Eq. Darcy-like):
    J_g = (1 - phi_g) w_g - phi_g w_l and J_phi = (1 - phi)(w_g + w_l)."""
    w_g = -p["Mr"] * phi_g * dmu_g
    w_l = -(phi - phi_g) * dmu_l
    return (1 - phi_g) * w_g - phi_g * w_l, (1 - phi) * (w_g + w_l)


def printed_Pi_l_correction(phi_g, phi_l, p):
    """Printed Pi_l minus the derived one (ERRATA item 1): -chi_gl phi_g phi_s."""
    return -p["chi_gl"] * phi_g * (1 - phi_g - phi_l)


def _three_phase(u, u_t, v, p, terms, potentials="derived"):
    """Gas fraction, porosity, exchange potentials and damage (Eqs. PhiGND, PhiND, d ND)."""
    phi_g, phi, nu_g, nu_l, d = u
    q, r, vg, vl, e = v
    Pg, Pl = ufl.variable(phi_g), ufl.variable(phi - phi_g)
    Gg, Gl = ufl.variable(_dx(phi_g)), ufl.variable(_dx(phi) - _dx(phi_g))
    D, Gd = ufl.variable(d), ufl.variable(_dx(d))
    s = uniaxial_state(Pg, Pl, Gg, Gl, D, Gd, p, solid=True)
    f = energy.psi(s, p, terms) / s.J
    phi_l = phi - phi_g
    dmu_g, dmu_l = flux_potentials(phi_g, phi_l, _dx(nu_g), _dx(nu_l))
    if potentials == "as-printed":
        dmu_l = dmu_l + _dx(printed_Pi_l_correction(phi_g, phi_l, p))
    J_g, J_phi = relative_fluxes(phi_g, phi, dmu_g, dmu_l, p)
    Q0 = p["Q0"] if "Q0" in p else 0
    residual = (u_t[0] * q + u_t[1] * r) * lumped(q) \
        - (Q0 * phi_g + J_g) * _dx(q) * dxg(q) - (Q0 * phi + J_phi) * _dx(r) * dxg(r) \
        + exchange_potentials(f, ((nu_g, nu_l), ((Pg, Gg), (Pl, Gl))), (vg, vl)) \
        + weak_derivative(f, D, Gd, e)
    phi_s = 1 - phi
    return Forms(residual=residual, energy=f * ufl.dx,
                 totals={"gas": phi_g * ufl.dx, "solid": phi_s * ufl.dx},
                 outputs={"phi_g": phi_g, "phi": phi, "phi_l": phi_l, "phi_s": phi_s, "d": d,
                          "sigma_xx": effective_stress(phi, d, p), "nu_g": nu_g, "nu_l": nu_l},
                 positive={"phi_g": phi_g, "phi_l": phi_l, "phi_s": phi_s})


THREE_PHASE_PARAMETERS = ("phi0", "phi_star", "S0", "Theta", "Mr", "D", "varsigma", "chi_gl", "chi_gs",
                          "Gamma1", "Gamma2", "Gamma3", "kappa_c", "Lambda_d")

THREE_PHASE = Model(
    name="three-phase", fields=("phi_g", "phi", "nu_g", "nu_l", "d"), algebraic=("nu_g", "nu_l", "d"),
    terms=("mix", "elastic", "damage", "interface"), parameters=THREE_PHASE_PARAMETERS,
    build=_three_phase, periodic_only=True, potentials=("derived", "as-printed"),
    splits={"transport": ("phi_g", "phi", "nu_g", "nu_l"), "damage": ("d",)}, bounds={"d": (0.0, 1.0)})


# --- liquid-solid (no gas): section "Liquid-Solid System", Eq. LSCase -----------------

def _liquid_solid(u, u_t, v, p, terms):
    """Porosity, liquid exchange potential and damage under an imposed flux Q0 (Eq. LSCase, d ND).

    The relative liquid flux w_l = Q0 at both ends enters as the natural flux condition:
    the total flux Q0 phi + (1 - phi) w_l equals Q0 there, so the boundary term is
    Q0 [r]_0^1 = integral of Q0 r_x."""
    phi, nu_l, d = u
    r, vl, e = v
    Pl, Gl = ufl.variable(phi), ufl.variable(_dx(phi))
    D, Gd = ufl.variable(d), ufl.variable(_dx(d))
    s = uniaxial_state(0, Pl, 0, Gl, D, Gd, p, solid=True)
    f = energy.psi(s, p, terms) / s.J
    _, dmu_l = flux_potentials(0, phi, 0, _dx(nu_l))
    w_l = -phi * dmu_l
    Q0 = p["Q0"]
    residual = u_t[0] * r * lumped(r) - (Q0 * phi + (1 - phi) * w_l - Q0) * _dx(r) * dxg(r) \
        + exchange_potentials(f, ((nu_l,), ((Pl, Gl),)), (vl,)) \
        + weak_derivative(f, D, Gd, e)
    return Forms(residual=residual, energy=f * ufl.dx,
                 totals={"solid": (1 - phi) * ufl.dx},
                 outputs={"phi": phi, "phi_s": 1 - phi, "d": d, "sigma_xx": effective_stress(phi, d, p),
                          "nu_l": nu_l},
                 positive={"phi_l": phi, "phi_s": 1 - phi})


LIQUID_SOLID = Model(
    name="liquid-solid", fields=("phi", "nu_l", "d"), algebraic=("nu_l", "d"),
    terms=("elastic", "damage", "interface"),
    parameters=("phi0", "Theta", "D", "varsigma", "Gamma2", "kappa_c", "Lambda_d", "Q0"),
    build=_liquid_solid, splits={"transport": ("phi", "nu_l"), "damage": ("d",)}, bounds={"d": (0.0, 1.0)})

MODELS = {m.name: m for m in (GAS_LIQUID, THREE_PHASE, LIQUID_SOLID)}
