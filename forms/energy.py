"""The free energy of the paper, term by term, in tensor form.

Every term is a UFL expression per unit *reference* volume, in the paper's
dimensionless form (energies scaled by E_mix, lengths by L), written in terms of
the true volume fractions, their Eulerian gradients, the deformation gradient F
and the damage d with its Lagrangian gradient (Eq. Psi All):

    psi = psi_mix + psi_elastic + psi_damage + psi_interface

Two terms are not in the paper and vanish at their parameters' 0 (the paper's model): the solid's
floor (psi_floor) and the tie of each cell's deformation to the porosity field (psi_tie), both
for the skeleton as a field in 2D/3D (docs/model.md).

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
TERMS = ("mix", "elastic", "damage", "interface", "polynomial", "floor", "tie")


@dataclass(frozen=True)
class State:
    """What the free-energy density depends on (UFL expressions).

    phi_g, phi_l, phi_s: true volume fractions (phi_g + phi_l + phi_s = 1).
    grad_phi_g, grad_phi_l: their Eulerian gradients (vectors).
    F: deformation gradient (3x3); stretches: its principal stretches, or None: then the
    tension/compression split is taken from the principal values of C (the in-plane right
    Cauchy-Green tensor, n x n, the out-of-plane stretches being 1).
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
    C: ufl.core.expr.Expr | None = None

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


def strain_energy(shear, J, p: Mapping):
    """Neo-Hookean W_el (appendix Solid Mechanics) from its shear part, the sum of
    lambda_i^2 - 1 - 2 log lambda_i, and J, scaled by E_mix: G/E_mix = 1/D, K/E_mix = varsigma/D."""
    return (shear + p["varsigma"] * ufl.ln(J) ** 2) / (2 * p["D"])


def _h(c):
    """lambda^2 - 1 - 2 log lambda (the shear part of W_el per principal stretch) with c = lambda^2."""
    return c - 1 - ufl.ln(c)


def _extreme_eigenvalues(C):
    """(largest, smallest) eigenvalue of a symmetric 3 x 3 C (trigonometric formula)."""
    q = ufl.tr(C) / 3
    dev = C - q * ufl.Identity(3)
    pp = ufl.sqrt(ufl.tr(dev * dev) / 6 + 1e-300)
    r = ufl.det(dev / pp) / 2
    r = ufl.max_value(ufl.min_value(r, 1 - 1e-12), -1 + 1e-12)
    angle = ufl.acos(r) / 3
    return q + 2 * pp * ufl.cos(angle), q + 2 * pp * ufl.cos(angle + 2 * ufl.pi / 3)


def _sides_3d(C):
    """Where the principal values of a symmetric 3 x 3 C lie against 1, from the signs of the
    invariants of A = C - I (Descartes' rule for a real-rooted cubic): (all above, all below,
    two above and the smallest below, largest eigenvalue, smallest eigenvalue)."""
    A = C - ufl.Identity(3)
    I1, I3 = ufl.tr(A), ufl.det(A)
    I2 = (ufl.tr(A) ** 2 - ufl.tr(A * A)) / 2
    all_up = ufl.And(ufl.ge(I1, 0), ufl.And(ufl.ge(I2, 0), ufl.ge(I3, 0)))
    all_down = ufl.And(ufl.le(I1, 0), ufl.And(ufl.ge(I2, 0), ufl.le(I3, 0)))
    c_max, c_min = _extreme_eigenvalues(C)
    return all_up, all_down, ufl.lt(I3, 0), c_max, c_min


def shear_split(C):
    """(S+, S-): the sums of h(c_i) over the principal values c_i of C above 1 and below 1
    (Tang et al. split of the shear part of W_el, appendix Solid Mechanics, on lambda_i^2 = c_i).

    Written without the eigenvalues where they may coincide: when all c_i lie on one side of 1
    the sum over them is tr C - n - log det C, a smooth invariant. The eigenvalues are needed
    only where they straddle 1, and there the one that is alone on its side is a simple
    eigenvalue (distinct from the others). h(c) ~ (c - 1)^2/2 near 1, so the split is C^1
    across every switch (one c_i = 1): Newton sees a continuous derivative.
    n = 2: closed form; the sign of det(C - I) tells whether the two straddle 1.
    n = 3: the signs of the invariants of A = C - I (Descartes' rule for a real-rooted cubic)
    tell how many c_i lie above 1; the lone one is the largest or the smallest eigenvalue from
    the trigonometric formula, its arccos argument kept inside (-1, 1) by 1e-12 (a change of
    the lone eigenvalue of order 1e-6 of the deviator where the other two coincide)."""
    n = ufl.shape(C)[0]
    A = C - ufl.Identity(n)
    whole = ufl.tr(C) - n - ufl.ln(ufl.det(C))
    zero = ufl.as_ufl(0.0)
    if n == 1:
        up = ufl.gt(A[0, 0], 0)
        return ufl.conditional(up, whole, zero), ufl.conditional(up, zero, whole)
    if n == 2:
        c_hi, c_lo = principal_values(C)
        straddle = ufl.lt(ufl.det(A), 0)
        up = ufl.gt(ufl.tr(A), 0)
        plus = ufl.conditional(straddle, _h(c_hi), ufl.conditional(up, whole, zero))
        minus = ufl.conditional(straddle, _h(c_lo), ufl.conditional(up, zero, whole))
        return plus, minus
    if n != 3:
        raise ValueError(f"no principal split for a {n} x {n} tensor")
    all_up, all_down, two_up, c_max, c_min = _sides_3d(C)
    h_min, h_max = _h(c_min), _h(c_max)
    plus = ufl.conditional(all_up, whole, ufl.conditional(all_down, zero,
                           ufl.conditional(two_up, whole - h_min, h_max)))
    minus = ufl.conditional(all_up, zero, ufl.conditional(all_down, whole,
                            ufl.conditional(two_up, h_min, whole - h_max)))
    return plus, minus


def _plus(x):
    return ufl.conditional(ufl.gt(x, 1), x, 1)


def _minus(x):
    # J- = J for J <= 1 (inclusive, as Eq. stressND): at J = 1 exactly the stiffness is the
    # compressive one, not zero from both one-sided branches
    return ufl.conditional(ufl.le(x, 1), x, 1)


def tensile_product(C):
    """The product of the principal values c_i of C above 1 (1 if none): the volume change the
    tensile principal stretches alone would make, squared. Closed forms as in shear_split."""
    n = ufl.shape(C)[0]
    A = C - ufl.Identity(n)
    one = ufl.as_ufl(1.0)
    if n == 1:
        return ufl.conditional(ufl.gt(A[0, 0], 0), C[0, 0], one)
    if n == 2:
        c_hi = principal_values(C)[0]
        return ufl.conditional(ufl.lt(ufl.det(A), 0), c_hi,
                               ufl.conditional(ufl.gt(ufl.tr(A), 0), ufl.det(C), one))
    if n != 3:
        raise ValueError(f"no principal split for a {n} x {n} tensor")
    all_up, all_down, two_up, c_max, c_min = _sides_3d(C)
    return ufl.conditional(all_up, ufl.det(C), ufl.conditional(all_down, one, ufl.conditional(
        two_up, ufl.det(C) / c_min, c_max)))


def band_correction(c, band):
    """ln(c) (1 - sigma((c - 1)/band)) for 1 < c < 1 + band, 0 elsewhere, sigma(s) = s^2 (3 - 2s):
    subtracted from ln max(c, 1) it leaves ell(c) = ln(c) sigma((c - 1)/band), which is C^1 at
    c = 1 and equals ln c from 1 + band on (the tensile log of one principal value, smoothed)."""
    s = (c - 1) / band
    inside = ufl.And(ufl.gt(c, 1), ufl.lt(c, 1 + band))
    return ufl.conditional(inside, ufl.ln(c) * (1 - s**2 * (3 - 2 * s)), 0)


def principal_values(C):
    """All principal values of a symmetric n x n C (n <= 3), closed forms: (largest, smallest) and,
    in 3D, the middle one tr C - largest - smallest."""
    n = ufl.shape(C)[0]
    if n == 1:
        return (C[0, 0],)
    if n == 2:
        root = ufl.sqrt((C[0, 0] - C[1, 1]) ** 2 + 4 * C[0, 1] ** 2 + 1e-300)
        return (ufl.tr(C) + root) / 2, (ufl.tr(C) - root) / 2
    c_max, c_min = _extreme_eigenvalues(C)
    return c_max, ufl.tr(C) - c_max - c_min, c_min


def dilation_weight(log_J2, log_P, clip=False):
    """omega = t^2 (3 - 2 t), t = log J^2 / log P (P: tensile_product), 0 for J <= 1: the share of
    the principal (Tang) tension W+ that is tension of the packing (not in the paper; docs/model.md).
    Grains separate only where the skeleton dilates: a stretch balanced by compression across it
    (J <= 1) keeps them in contact, omega = 0; with no compressed direction t = 1, omega = 1, so
    the uniaxial (1D) and all-tensile states keep the paper's split. omega'(0) = omega'(1) = 0: C^1.
    clip: t = min(t, 1), for a log P smoothed below its value (dilation_band; C^1 as omega'(1) = 0)."""
    dilated = ufl.gt(log_J2, 0)
    if clip:                                    # t = 1 wherever log P <= log J^2 (also at round-off)
        below = ufl.gt(log_P, log_J2)
        t = ufl.conditional(dilated, ufl.conditional(below, log_J2 / ufl.conditional(below, log_P, 1), 1), 0)
    else:
        t = ufl.conditional(dilated, log_J2, 0) / ufl.conditional(dilated, log_P, 1)   # log P >= log J^2
    return t**2 * (3 - 2 * t)


def tension_compression(s: State, p: Mapping):
    """(W+, W-): W_el at the tensile and compressive stretches (Tang et al. split); with the
    parameter dilation_split = 1 the tensile part weighted by dilation_weight (W+ + W- = W_el).
    dilation_band > 0 smooths log P where a principal value crosses 1 (band_correction): in 3D a
    middle one crossing 1 between a tensile and a compressed one is otherwise a kink of t, a jump
    of the stress (docs/model.md, "Session 21"); 0 (the default) keeps log P exact."""
    band = p.get("dilation_band", 0)
    if not isinstance(band, (int, float)):      # it chooses the form, as dilation_split does
        raise TypeError("dilation_band chooses the form: pass it as a number, not a Constant")
    if s.stretches is None:
        S_plus, S_minus = shear_split(s.C)
        log_J2, log_P = ufl.ln(ufl.det(s.C)), ufl.ln(tensile_product(s.C))
        values = principal_values(s.C) if band else ()
    else:
        S_plus = sum(_h(_plus(lam) ** 2) for lam in s.stretches)
        S_minus = sum(_h(_minus(lam) ** 2) for lam in s.stretches)
        log_J2 = 2 * sum(ufl.ln(lam) for lam in s.stretches)
        log_P = 2 * sum(ufl.ln(_plus(lam)) for lam in s.stretches)
        values = [lam**2 for lam in s.stretches] if band else ()
    if band:
        log_P = log_P - sum(band_correction(c, band) for c in values)
    W_plus = strain_energy(S_plus, _plus(s.J), p)
    W_minus = strain_energy(S_minus, _minus(s.J), p)
    switch = p.get("dilation_split", 0)
    if not isinstance(switch, (int, float)):    # a dolfinx Constant would always take the weight
        raise TypeError("dilation_split chooses the form: pass it as a number, not a Constant")
    if not switch:                              # Tang's split as printed (the paper's)
        return W_plus, W_minus
    omega = dilation_weight(log_J2, log_P, clip=bool(band))
    return omega * W_plus, W_minus + (1 - omega) * W_plus


def psi_elastic(s: State, p: Mapping):
    """g(d) W+ + W- (Eq. Psi2)."""
    W_plus, W_minus = tension_compression(s, p)
    return degradation(s.d, p) * W_plus + W_minus


def psi_damage(s: State, p: Mapping):
    """Griffith-type damage energy (Eq. Psifrac): kappa_c (d^2/4 + Lambda_d |grad0 d|^2); without
    a damage gradient (a local damage, grad0_d = 0) Lambda_d need not exist."""
    if _is_zero(s.grad0_d):
        return p["kappa_c"] * s.d**2 / 4
    return p["kappa_c"] * (s.d**2 / 4 + p["Lambda_d"] * ufl.dot(s.grad0_d, s.grad0_d))


def local_damage(psi_of_d):
    """The damage eliminated: the minimiser over d of psi at the current deformation (Eq. d ND
    without its gradient term). psi_of_d(D) is psi with the damage D and no damage gradient;
    psi is quadratic in d (g(d) W+ + kappa_c d^2/4), so d = -psi_d(0)/psi_dd, both by ufl.diff
    (= 4 (1 - Theta) W+ / (kappa_c + 4 (1 - Theta) W+))."""
    D0 = ufl.variable(ufl.as_ufl(0.0))
    psi_d = ufl.diff(psi_of_d(D0), D0)
    return -psi_d / ufl.diff(psi_d, D0)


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


def psi_floor(s: State, p: Mapping):
    """A barrier against dispersing the skeleton's last grains (not in the paper; docs/model.md,
    "Session 13: the solid's floor"), times J: per unit current volume floor_scale H(x), x = phi_s_floor J/(1 - phi0)
    = phi_s_floor / phi_s(F) where the deformation leaves less solid than phi_s_floor, 0 elsewhere;
    H(x) = x - 1 - log x (C^1 at x = 1, ~ x for large J). Written in J, the deformation's own
    (cell by cell at a node), not in the porosity field: the elastic energy sees each cell's F.
    In 1D a damaged skeleton resists dilation (its energy per current volume grows like Theta J);
    stretched in several directions it does not (it saturates), and nothing else bounds J
    (phi_s_floor = 0: the term vanishes, the paper's model)."""
    ratio = s.J * p["phi_s_floor"] / (1 - p["phi0"])
    x = ufl.conditional(ufl.gt(ratio, 1), ratio, 1.0)
    return p["floor_scale"] * (x - 1 - ufl.ln(x)) * s.J


def psi_tie(s: State, p: Mapping):
    """A tie of each cell's deformation to the porosity field (not in the paper; docs/model.md,
    "Session 17: the tie"), times J: per unit current volume tie_scale/2 ln(r)^2 with
    r = phi_s J/(1 - phi0), the nodal solid fraction over the one the cell's own deformation
    leaves. The incompressibility constraint holds at a node only on average over the cells
    there; where the skeleton is damaged nothing else keeps their deformations together. r = 1
    wherever the deformation is continuous, so the tie vanishes on resolved fields.
    tie_scale is a number (it chooses the form): 0 drops the term, the paper's model."""
    scale = p.get("tie_scale", 0)
    if not isinstance(scale, (int, float)):
        raise TypeError("tie_scale chooses the form: pass it as a number, not a Constant")
    if scale == 0:
        return 0
    return scale / 2 * ufl.ln(s.phi_s * s.J / (1 - p["phi0"])) ** 2 * s.J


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
    "floor": psi_floor,
    "tie": psi_tie,
}


def psi(s: State, p: Mapping, terms: Sequence[str]):
    """Free energy per unit reference volume: the sum of the selected terms (Eq. Psi All)."""
    unknown = set(terms) - set(TERMS)
    if unknown:
        raise ValueError(f"unknown energy terms {sorted(unknown)}; known: {TERMS}")
    return sum(_TERM_FUNCTIONS[t](s, p) for t in terms)


def _is_zero(e) -> bool:
    return isinstance(e, (int, float)) and e == 0 or isinstance(e, ufl.constantvalue.Zero)
