"""The free energy of the paper, term by term, in tensor form.

Every term is a UFL expression per unit *reference* volume, in the paper's
dimensionless form (energies scaled by E_mix, lengths by L), written in terms of
the true volume fractions, their Eulerian gradients, the deformation gradient F
and the damage d with its Lagrangian gradient (Eq. Psi All):

    psi = psi_mix + psi_elastic + psi_damage + psi_interface

psi_bulk (Eq. Psi1) is linear in the nominal fractions with constant
coefficients: it adds a constant to each potential and drops out of every
gradient, so no scene includes it.

Nothing here knows about meshes, dimensions or solvers: the kinematics modules
(`forms.uniaxial`, `forms.rigid`) substitute F, J and the fractions. The potentials, stresses and the damage equation are
*derived* from these expressions (ufl.diff), never retyped.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import ufl

#: the energy terms a scene can select
TERMS = ("mix", "elastic", "damage", "interface", "polynomial")


@dataclass(frozen=True)
class State:
    """What the free-energy density depends on (UFL expressions).

    phi_g, phi_l, phi_s: true volume fractions (phi_g + phi_l + phi_s = 1).
    grad_phi_g, grad_phi_l: their Eulerian gradients (vectors).
    F: deformation gradient (3x3); stretches: its principal stretches.
    d, grad0_d: damage and its Lagrangian gradient.
    """

    phi_g: ufl.core.expr.Expr
    phi_l: ufl.core.expr.Expr
    phi_s: ufl.core.expr.Expr
    grad_phi_g: ufl.core.expr.Expr
    grad_phi_l: ufl.core.expr.Expr
    F: ufl.core.expr.Expr
    stretches: Sequence[ufl.core.expr.Expr]
    d: ufl.core.expr.Expr
    grad0_d: ufl.core.expr.Expr

    @property
    def J(self):
        return ufl.det(self.F)


def xlogx(x):
    """x log x, the Flory-Huggins entropy density of one fluid phase."""
    return x * ufl.ln(x)


def psi_mix(s: State, p: Mapping):
    """Mixing energy (Eq. Psi3), times J.

    phi_g log phi_g + phi_l log phi_l + chi_gs phi_g phi_s + chi_gl phi_g phi_l.
    A phase that a scene does not model is passed as the number 0; its terms
    vanish identically and are dropped, so their parameters need not exist.
    """
    g, l, sol = (not _is_zero(x) for x in (s.phi_g, s.phi_l, s.phi_s))
    terms = [xlogx(phi) for phi, present in ((s.phi_g, g), (s.phi_l, l)) if present]
    if g and sol:
        terms.append(p["chi_gs"] * s.phi_g * s.phi_s)
    if g and l:
        terms.append(p["chi_gl"] * s.phi_g * s.phi_l)
    return sum(terms) * s.J


def degradation(d, p: Mapping):
    """g(d) = (1 - Theta)(1 - d)^2 + Theta (Eq. Degradation)."""
    return (1 - p["Theta"]) * (1 - d) ** 2 + p["Theta"]


def strain_energy(stretches, J, p: Mapping):
    """Neo-Hookean W_el in principal stretches (appendix Solid Mechanics), scaled by E_mix.

    G/E_mix = 1/D and K/E_mix = varsigma/D.
    """
    shear = sum(lam**2 - 1 - 2 * ufl.ln(lam) for lam in stretches)
    return (shear + p["varsigma"] * ufl.ln(J) ** 2) / (2 * p["D"])


def _plus(x):
    return ufl.conditional(ufl.gt(x, 1), x, 1)


def _minus(x):
    # J- = J for J <= 1 (inclusive, as Eq. stressND): at J = 1 exactly the stiffness is the
    # compressive one, not zero from both one-sided branches
    return ufl.conditional(ufl.le(x, 1), x, 1)


def tension_compression(s: State, p: Mapping):
    """(W+, W-): W_el at the tensile and compressive stretches (Tang et al. split)."""
    W_plus = strain_energy([_plus(lam) for lam in s.stretches], _plus(s.J), p)
    W_minus = strain_energy([_minus(lam) for lam in s.stretches], _minus(s.J), p)
    return W_plus, W_minus


def psi_elastic(s: State, p: Mapping):
    """g(d) W+ + W- (Eq. Psi2)."""
    W_plus, W_minus = tension_compression(s, p)
    return degradation(s.d, p) * W_plus + W_minus


def psi_damage(s: State, p: Mapping):
    """Griffith-type damage energy (Eq. Psifrac): kappa_c (d^2/4 + Lambda_d |grad0 d|^2)."""
    return p["kappa_c"] * (s.d**2 / 4 + p["Lambda_d"] * ufl.dot(s.grad0_d, s.grad0_d))


def psi_interface(s: State, p: Mapping):
    """Diffuse-interface energy (Eq. Psi4), times J."""
    gg, gl = s.grad_phi_g, s.grad_phi_l
    terms = []
    if not _is_zero(gg):
        terms.append(p["Gamma1"] / 2 * ufl.dot(gg, gg))
    if not _is_zero(gl):
        terms.append(p["Gamma2"] / 2 * ufl.dot(gl, gl))
    if not (_is_zero(gg) or _is_zero(gl)):
        terms.append(p["Gamma3"] / 2 * ufl.dot(gg, gl))
    return sum(terms) * s.J


def psi_polynomial(s: State, p: Mapping):
    """Polynomial double-well bulk energy of one conserved fraction (PFHub benchmark 1), times J:
    rho_s (phi_g - c_alpha)^2 (c_beta - phi_g)^2."""
    return p["rho_s"] * (s.phi_g - p["c_alpha"]) ** 2 * (p["c_beta"] - s.phi_g) ** 2 * s.J


_TERM_FUNCTIONS = {
    "polynomial": psi_polynomial,
    "mix": psi_mix,
    "elastic": psi_elastic,
    "damage": psi_damage,
    "interface": psi_interface,
}


def psi(s: State, p: Mapping, terms: Sequence[str]):
    """Free energy per unit reference volume: the sum of the selected terms (Eq. Psi All)."""
    unknown = set(terms) - set(TERMS)
    if unknown:
        raise ValueError(f"unknown energy terms {sorted(unknown)}; known: {TERMS}")
    return sum(_TERM_FUNCTIONS[t](s, p) for t in terms)


def _is_zero(e) -> bool:
    return isinstance(e, (int, float)) and e == 0 or isinstance(e, ufl.constantvalue.Zero)
