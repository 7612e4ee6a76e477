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


def weak_derivative(f, var, grad_var, v):
    """Weak form of delta(integral f dx)/delta var in direction v (var, grad_var: ufl.variable)."""
    return (ufl.diff(f, var) * v + ufl.diff(f, grad_var) * _dx(v)) * ufl.dx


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

    def forms(self, u, u_t, v, p, terms=None) -> Forms:
        return self.build(u, u_t, v, p, tuple(terms or self.terms))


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
    residual = (u_t[0] * q + mobility * _dx(nu_g) * _dx(q)) * ufl.dx \
        + nu_g * w * ufl.dx - weak_derivative(f, Pg, Gg, w)
    return Forms(residual=residual, energy=f * ufl.dx,
                 totals={"gas": phi_g * ufl.dx},
                 outputs={"phi_g": phi_g, "phi_l": 1 - phi_g, "nu_g": nu_g},
                 positive={"phi_g": phi_g, "phi_l": 1 - phi_g})


GAS_LIQUID = Model(
    name="gas-liquid", fields=("phi_g", "nu_g"), algebraic=("nu_g",),
    terms=("mix", "interface"),
    parameters=("Mr", "chi_gl", "Gamma1", "Gamma2", "Gamma3"),
    build=_gas_liquid, periodic_only=True)

MODELS = {m.name: m for m in (GAS_LIQUID,)}
