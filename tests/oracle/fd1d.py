"""An independent finite-difference / finite-volume oracle for the paper's 1D model.

Written from the printed 1D nondimensional equations of the paper (section "Reduction to
1D", Eqs. PhiGND, PhiND, d ND, stressND, 1D elastic law, KortewegND, the 1D Pi_g, Pi_l,
and section "Liquid-Solid System", Eq. LSCase), with the corrections of
../shared/paper/ERRATA.md applied explicitly and labelled "ERRATA n" below.  Nothing here
comes from forms/, engine/ or solver/ (no import, no shared code): it is a second,
unrelated discretisation of the same equations, to catch wrong physics in the FE solver.

Equations (dimensionless, Eulerian x, phi = phi_g + phi_l porosity, phi_s = 1 - phi):

    J        = (1 - phi0) / phi_s                                   (1D incompressibility)
    sigma0   = [J - 1/J + varsigma log(J)/J] / D                    (Eq. 1D elastic law)
    W+       = 0 (J <= 1),  [J^2 - 1 - 2 log J + varsigma log(J)^2] / (2D)  (J > 1)
    g(d)     = (1 - Theta)(1 - d)^2 + Theta                         (Eq. Degradation)
    sigma'   = sigma0 (J <= 1),  g(d) sigma0 (J > 1)                (Eq. stressND)
    K        = Gamma1 [phi_g phi_g'' - phi_g'^2/2] + Gamma2 [phi_l phi_l'' - phi_l'^2/2]
             + Gamma3/2 [phi_g phi_l'' + phi_l phi_g'' - phi_l' phi_g']       (Eq. KortewegND)
    Pi_g     = log phi_g + phi_s + (1 - phi_g)(chi_gl phi_l + chi_gs phi_s)
    Pi_l     = log phi_l + phi_s + phi_g (chi_gl phi_g - chi_gs phi_s) + chi_gl phi_g phi_s
               ERRATA 1: the last term is what differentiating psi_mix (Eq. Psi3) with the
               no-void constraint gives; the paper prints Pi_l without it
               (potentials="as-printed" drops it).
    Psi_g    = Pi_g - Gamma1 phi_g'' - Gamma3/2 phi_l''
    Psi_l    = Pi_l - Gamma2 phi_l'' - Gamma3/2 phi_g''
    mu_a     = Psi_a + sigma' + K                        (a = g, l; p = sigma' + K + const)
    phi_g_t  = -Q0 phi_g' + [Mr (1 - phi_g) phi_g mu_g']' - [phi_g phi_l mu_l']'   (Eq. PhiGND)
    phi_t    = -Q0 phi'   + [Mr (1 - phi) phi_g mu_g']' + [(1 - phi) phi_l mu_l']' (Eq. PhiND)

    damage (Eq. d ND), quasi-static, no time derivative:
        4 (1 - Theta)(1 - d) W+ + 4 kappa_c Lambda_d d_XX = kappa_c d
    ERRATA 3: (1 - Theta) as in the main text (Eq. d elliptic), not (1 - 1/Theta) of the
              model summary; it is the Euler-Lagrange equation of g(d) W+ + kappa_c (d^2/4
              + Lambda_d d_X^2).
    ERRATA 7: X is the Lagrangian coordinate, dX = dx / J, so d_XX = J (J d_x)_x.

Liquid-solid model (no gas, Eq. LSCase, the flow-driven compaction scene):

    phi_t = -Q0 phi' + [(1 - phi) phi (sigma' + Psi)']',
    Psi   = [log phi + 1 - phi] - Gamma2 [(1 - phi) phi'' + phi'^2/2]
    ERRATA 4: the mixing part [log phi + 1 - phi] (Pi_l with phi_g = 0) is left out unless
              "mix" is in energy_terms, as in the scene run/compaction.toml.
    boundary conditions (x = 0, 1): w_l = -phi (sigma' + Psi)' = Q0, phi' = 0, d' = 0.

Gas-liquid limit (no solid, Eqs. CH full, CH mug, the gas-liquid scene), as printed:

    phi_g_t = Mr [phi_g mu_g']',
    mu_g    = log phi_g + chi_gl (1 - phi_g)^2 - Gamma [phi_g'^2/2 + (1 - phi_g) phi_g''],
    Gamma   = Gamma1 + Gamma2 - Gamma3.
    ERRATA 6: with this printed mu_g, phi_g mu_g' = phi_g (1 - phi_g) nu', nu = dF/dphi_g,
              F = integral of [phi log phi + (1 - phi) log(1 - phi) + chi_gl phi (1 - phi)
              + Gamma/2 phi'^2]: the printed equation is the gradient flow of F with the
              mobility Mr phi_g (1 - phi_g) (the phi_s -> 0 limit of Eq. PhiGND), so F
              decreases (gas_liquid_energy).

Discretisation (method of lines):

* vertex-centred grid, nodes x_i = i h: periodic, h = 1/N, N nodes (x = 1 is x = 0); or
  [0, 1] with N + 1 nodes and half control volumes at the ends.  The nodes are those of a
  P1 FE mesh of N cells, so no interpolation is needed to compare.
* second-order central differences at the nodes for phi', phi'' in K and Psi; the
  Neumann conditions phi' = 0, d' = 0 by even reflection about the end nodes;
* conservative fluxes on the faces x_{i+1/2}: mobility = mean of the two nodal values of
  the mobility, gradient = (mu_{i+1} - mu_i)/h; at the ends of [0, 1] the total flux
  Q0 phi + (1 - phi) w_l is Q0 (w_l = Q0), so solid is conserved exactly;
* damage: given J, Eq. (d ND) is LINEAR in d: (kappa_c + 4(1 - Theta) W+) d
  - 4 kappa_c Lambda_d J (J d_x)_x = 4 (1 - Theta) W+, discretised with
  J_{i+1/2} = (J_i + J_{i+1})/2.  The matrix is an M-matrix, so 0 <= d < 1 holds
  discretely with no projection.  It is solved exactly (tridiagonal, cyclic by Sherman-Morrison) inside every evaluation
  of the right-hand side, i.e. d is eliminated and the problem is an ODE in (phi_g, phi):
  this is the index-1 DAE reduced to its underlying ODE, with no iteration tolerance and
  no relaxation time.  (A nonlinear solve per RHS is not needed because the equation is
  linear in d for fixed J.)
* the potentials are not unknowns: they are evaluated from the fields by the differences.
* time: scipy.integrate.solve_ivp (BDF by default, rtol 1e-8).  Because d is eliminated
  through an elliptic solve, the exact Jacobian is not banded (d_i depends on J_j through
  a kernel of length ell, ell^2 = 4 Lambda_d kappa_c J^2 / (kappa_c + 4 W+)), so a
  sparsity pattern for finite differences would either be dense or wrong.  The Jacobian is
  instead assembled by the chain rule (class _System): the local parts by coloured finite
  differences on the 5-point band, the damage sensitivity d_y = -A^{-1} (dr/dJ) dJ/dphi
  with exact tridiagonal solves.  It only drives Newton; the accuracy is set by rtol.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_banded
from scipy.integrate import solve_ivp

THREE_PHASE_PARAMETERS = ("phi0", "Theta", "Mr", "D", "varsigma", "chi_gl", "chi_gs",
                          "Gamma1", "Gamma2", "Gamma3", "kappa_c", "Lambda_d")
GAS_LIQUID_PARAMETERS = ("Mr", "chi_gl", "Gamma1", "Gamma2", "Gamma3")
LIQUID_SOLID_PARAMETERS = ("phi0", "Q0", "D", "varsigma", "Theta", "Gamma2", "kappa_c", "Lambda_d")


# ---------------------------------------------------------------- constitutive laws (pointwise)

def sigma0(J, D, varsigma, lib=np):
    """Undamaged neo-Hookean stress, Eq. (1D elastic law). lib: numpy or sympy (its log)."""
    return (J - 1.0 / J + varsigma * lib.log(J) / J) / D


def W_el0(J, D, varsigma, lib=np):
    """Neo-Hookean strain energy with stretches (J, 1, 1)."""
    L = lib.log(J)
    return (J * J - 1.0 - 2.0 * L + varsigma * L * L) / (2.0 * D)


def W_plus(J, D, varsigma):
    """Tensile energy: W_el0 for J > 1, 0 for J <= 1."""
    return np.where(J > 1.0, W_el0(np.maximum(J, 1.0), D, varsigma), 0.0)


def degradation(d, Theta):
    """g(d), Eq. (Degradation)."""
    return (1.0 - Theta) * (1.0 - d) ** 2 + Theta


def effective_stress(J, d, D, varsigma, Theta):
    """Eq. (stressND): tension (J > 1) degraded by g(d), compression not."""
    return sigma0(J, D, varsigma) * np.where(J > 1.0, degradation(d, Theta), 1.0)


def pi_potentials(phi_g, phi_l, phi_s, chi_gl, chi_gs, potentials="derived", lib=np):
    """Interaction potentials (the 1D Pi_g, Pi_l of section Reduction to 1D)."""
    pi_g = lib.log(phi_g) + phi_s + (1.0 - phi_g) * (chi_gl * phi_l + chi_gs * phi_s)
    pi_l = lib.log(phi_l) + phi_s + phi_g * (chi_gl * phi_g - chi_gs * phi_s)   # as printed
    if potentials == "derived":
        pi_l = pi_l + chi_gl * phi_g * phi_s        # ERRATA 1: d psi_mix / d varphi_l
    elif potentials != "as-printed":
        raise ValueError(f"potentials = {potentials!r}: 'derived' or 'as-printed'")
    return pi_g, pi_l


def flux_driving_potentials(phi_g, phi_l, phi_s, sig, gx, gxx, lx, lxx, p: dict, potentials="derived", lib=np):
    """mu_g, mu_l = Psi_a + sigma' + K (Eqs. KortewegND, the 1D Psi_g, Psi_l) from the fields,
    their first and second x-derivatives (g: phi_g, l: phi_l) and the stress sigma'."""
    Gamma1, Gamma2, Gamma3 = p["Gamma1"], p["Gamma2"], p["Gamma3"]
    K = (Gamma1 * (phi_g * gxx - 0.5 * gx ** 2) + Gamma2 * (phi_l * lxx - 0.5 * lx ** 2)
         + 0.5 * Gamma3 * (phi_g * lxx + phi_l * gxx - lx * gx))            # Eq. KortewegND
    pi_g, pi_l = pi_potentials(phi_g, phi_l, phi_s, p["chi_gl"], p["chi_gs"], potentials, lib)
    psi_g = pi_g - Gamma1 * gxx - 0.5 * Gamma3 * lxx
    psi_l = pi_l - Gamma2 * lxx - 0.5 * Gamma3 * gxx
    return psi_g + sig + K, psi_l + sig + K, K


def mobilities(phi_g, phi, Mr):
    """Coefficients of mu_g', mu_l' in the gas and porosity fluxes of Eqs. PhiGND, PhiND:
    flux_g = Q0 phi_g - a_gg mu_g' + a_gl mu_l', flux_phi = Q0 phi - a_pg mu_g' - a_pl mu_l'."""
    phi_l = phi - phi_g
    return Mr * (1 - phi_g) * phi_g, phi_g * phi_l, Mr * (1 - phi) * phi_g, (1 - phi) * phi_l


# ---------------------------------------------------------------- grid operators

class Grid:
    """Nodes x_i = i h.  periodic: N nodes on [0, 1); else N + 1 nodes on [0, 1]."""

    def __init__(self, N: int, periodic: bool):
        self.N, self.periodic, self.h = N, periodic, 1.0 / N
        self.n = N if periodic else N + 1
        self.x = np.arange(self.n) * self.h

    def ghost(self, u):
        """u with one ghost node each side: periodic wrap, or even reflection (u' = 0)."""
        if self.periodic:
            return np.concatenate([u[-1:], u, u[:1]])
        return np.concatenate([u[1:2], u, u[-2:-1]])

    def d1(self, u):
        e = self.ghost(u)
        return (e[2:] - e[:-2]) / (2.0 * self.h)

    def d2(self, u):
        e = self.ghost(u)
        return (e[2:] - 2.0 * u + e[:-2]) / self.h ** 2

    def face_mean(self, u):
        """Values on the faces x_{i+1/2} (periodic: N faces, the last one at x = 1 - h/2)."""
        return 0.5 * (u + np.roll(u, -1)) if self.periodic else 0.5 * (u[:-1] + u[1:])

    def face_grad(self, u):
        return (np.roll(u, -1) - u) / self.h if self.periodic else np.diff(u) / self.h

    def div(self, F, left=None, right=None):
        """Divergence of face fluxes per control volume; left/right: the flux through x = 0, 1."""
        if self.periodic:
            return (F - np.roll(F, 1)) / self.h
        out = np.empty(self.n)
        out[1:-1] = (F[1:] - F[:-1]) / self.h
        out[0] = (F[0] - left) / (0.5 * self.h)
        out[-1] = (right - F[-1]) / (0.5 * self.h)
        return out

    def weights(self):
        """Control-volume lengths (trapezoidal rule)."""
        w = np.full(self.n, self.h)
        if not self.periodic:
            w[0] = w[-1] = 0.5 * self.h
        return w


def damage_matrix(grid: Grid, J, Wp, kappa_c, Lambda_d, Theta):
    """Eq. (d ND) with ERRATA 3 and 7 is linear in d for given J:

        (kappa_c + 4 (1 - Theta) W+) d - 4 kappa_c Lambda_d J (J d_x)_x = 4 (1 - Theta) W+,

    d_x = 0 at the ends of a bounded grid (reflection d_{-1} = d_1), periodic otherwise.
    Returns (lower, diag, upper, rhs): row i is lower_i d_{i-1} + diag_i d_i + upper_i d_{i+1}
    (cyclically for a periodic grid)."""
    n, h = grid.n, grid.h
    rhs = 4.0 * (1.0 - Theta) * Wp
    c = 4.0 * kappa_c * Lambda_d / h ** 2
    Jf = grid.face_mean(J)                      # J_{i+1/2}
    cr, cl = np.zeros(n), np.zeros(n)
    if grid.periodic:
        cr[:] = c * J * Jf                      # d_XX ~ J_i [J_{i+1/2}(d_{i+1} - d_i) - J_{i-1/2}(d_i - d_{i-1})]/h^2
        cl[:] = c * J * np.roll(Jf, 1)
    else:
        cr[:-1] = c * J[:-1] * Jf
        cl[1:] = c * J[1:] * Jf
        cr[0] *= 2.0                            # reflection: J_{-1/2} = J_{1/2}, d_{-1} = d_1
        cl[-1] *= 2.0
    return -cl, kappa_c + rhs + cr + cl, -cr, rhs


def tridiagonal_solve(grid: Grid, lower, diag, upper, b):
    """Solve the (cyclic, if periodic) tridiagonal system; b of shape (n,) or (n, k)."""
    n = grid.n
    if not grid.periodic:
        ab = np.zeros((3, n))
        ab[0, 1:], ab[1], ab[2, :-1] = upper[:-1], diag, lower[1:]
        return solve_banded((1, 1), ab, b)
    # Sherman-Morrison: A = B + u v^T, the corners a_{0,n-1} = lower_0, a_{n-1,0} = upper_{n-1}
    gam = -diag[0]
    ab = np.zeros((3, n))
    ab[0, 1:], ab[1], ab[2, :-1] = upper[:-1], diag, lower[1:]
    ab[1, 0] -= gam
    ab[1, -1] -= lower[0] * upper[-1] / gam
    u = np.zeros(n)
    u[0], u[-1] = gam, upper[-1]
    y = solve_banded((1, 1), ab, b)
    z = solve_banded((1, 1), ab, u)
    vy = y[0] + lower[0] / gam * y[-1]
    vz = z[0] + lower[0] / gam * z[-1]
    return y - np.multiply.outer(z, vy / (1.0 + vz)) if np.ndim(b) == 2 else y - z * (vy / (1.0 + vz))


def solve_damage(grid: Grid, J, Wp, kappa_c, Lambda_d, Theta):
    """d from Eq. (d ND) for the current J (see damage_matrix); an M-matrix, so 0 <= d < 1."""
    if not np.any(Wp > 0):
        return np.zeros_like(J)
    lower, diag, upper, rhs = damage_matrix(grid, J, Wp, kappa_c, Lambda_d, Theta)
    if Lambda_d == 0.0:
        return rhs / diag
    return tridiagonal_solve(grid, lower, diag, upper, rhs)


def _profile(value, x):
    if callable(value):
        return np.asarray(value(x), dtype=float) * np.ones_like(x)
    return np.asarray(value, dtype=float) * np.ones_like(x)


def _check(p, names):
    missing = [k for k in names if k not in p]
    if missing:
        raise KeyError(f"missing parameters: {', '.join(missing)}")


def _damage_of(grid: Grid, J, p: dict):
    return solve_damage(grid, J, W_plus(J, p["D"], p["varsigma"]), p["kappa_c"], p["Lambda_d"], p["Theta"])


# ---------------------------------------------------------------- three-phase model (periodic)

def three_phase_state(grid: Grid, phi_g, phi, p: dict, potentials="derived", d=None) -> dict:
    """Every derived quantity of the three-phase model at one time, from phi_g and phi
    (and d: by default solved from Eq. d ND for the current J)."""
    phi_l = phi - phi_g
    phi_s = 1.0 - phi
    J = (1.0 - p["phi0"]) / phi_s                                            # 1D: J = phi_s^0 / phi_s
    if d is None:
        d = _damage_of(grid, J, p)
    sig = effective_stress(J, d, p["D"], p["varsigma"], p["Theta"])          # Eq. stressND
    mu_g, mu_l, K = flux_driving_potentials(phi_g, phi_l, phi_s, sig, grid.d1(phi_g), grid.d2(phi_g),
                                            grid.d1(phi_l), grid.d2(phi_l), p, potentials)
    return dict(phi_g=phi_g, phi=phi, phi_l=phi_l, phi_s=phi_s, J=J, d=d,
                sigma_xx=sig, K_xx=K, mu_g=mu_g, mu_l=mu_l)


def three_phase_rhs(grid: Grid, phi_g, phi, p: dict, potentials="derived", d=None):
    """(d phi_g/dt, d phi/dt) of Eqs. (PhiGND), (PhiND) in conservative form."""
    s = three_phase_state(grid, phi_g, phi, p, potentials, d)
    Q0 = p.get("Q0", 0.0)
    Gg = grid.face_grad(s["mu_g"])
    Gl = grid.face_grad(s["mu_l"])
    fm = grid.face_mean
    # gas flux: Q0 phi_g + (1 - phi_g) w_g - phi_g w_l, w_g = -Mr phi_g mu_g', w_l = -phi_l mu_l';
    # porosity flux: Q0 phi + (1 - phi)(w_g + w_l)
    a_gg, a_gl, a_pg, a_pl = (fm(a) for a in mobilities(phi_g, phi, p["Mr"]))
    flux_g = Q0 * fm(phi_g) - a_gg * Gg + a_gl * Gl
    flux_f = Q0 * fm(phi) - a_pg * Gg - a_pl * Gl
    return -grid.div(flux_g), -grid.div(flux_f)


def three_phase_energy(grid: Grid, phi_g, phi, p: dict) -> float:
    """Discrete free energy E = integral of psi / J dx (psi per reference volume: mixing,
    elastic, damage and interface terms of Eqs. Psi2-Psi4, Psifrac; trapezoidal rule,
    one-sided differences for the gradients).  For the derived potentials dE/dt <= 0."""
    s = three_phase_state(grid, phi_g, phi, p, "derived")
    g, l, ps, J, d = phi_g, s["phi_l"], s["phi_s"], s["J"], s["d"]
    mix = g * np.log(g) + l * np.log(l) + p["chi_gs"] * g * ps + p["chi_gl"] * g * l
    W = W_el0(J, p["D"], p["varsigma"])
    el = np.where(J > 1, degradation(d, p["Theta"]) * W, W) / J
    dx = grid.face_grad(d)
    Jf = grid.face_mean(J)
    gx, lx = grid.face_grad(g), grid.face_grad(l)
    face = (p["kappa_c"] * p["Lambda_d"] * Jf * dx ** 2 + 0.5 * p["Gamma1"] * gx ** 2   # |grad0 d|^2 / J = J d_x^2
            + 0.5 * p["Gamma2"] * lx ** 2 + 0.5 * p["Gamma3"] * gx * lx)
    node = mix + el + p["kappa_c"] * d ** 2 / (4 * J)
    return float(np.sum(grid.weights() * node) + grid.h * np.sum(face))


# ---------------------------------------------------------------- liquid-solid model on [0, 1]

def liquid_solid_state(grid: Grid, phi, p: dict, energy_terms=("elastic", "damage", "interface"), d=None) -> dict:
    phi_s = 1.0 - phi
    J = (1.0 - p["phi0"]) / phi_s
    mu = np.zeros_like(phi)
    if d is None:
        d = _damage_of(grid, J, p) if "damage" in energy_terms else np.zeros_like(phi)
    sig = np.zeros_like(phi)
    if "elastic" in energy_terms:
        sig = effective_stress(J, d, p["D"], p["varsigma"], p["Theta"])     # Eq. stressND
        mu = mu + sig
    if "mix" in energy_terms:                   # ERRATA 4: off in the compaction scene
        mu = mu + np.log(phi) + 1.0 - phi
    if "interface" in energy_terms:             # Psi_l - Pi_l + K_xx with phi_g = 0 (Eq. LSCase)
        mu = mu - p["Gamma2"] * ((1.0 - phi) * grid.d2(phi) + 0.5 * grid.d1(phi) ** 2)
    return dict(phi=phi, phi_s=phi_s, J=J, d=d, sigma_xx=sig, mu_l=mu)


def liquid_solid_rhs(grid: Grid, phi, p: dict, energy_terms=("elastic", "damage", "interface"), d=None):
    """Eq. (LSCase): phi_t = -[Q0 phi + (1 - phi) w_l]', w_l = -phi mu_l', w_l = Q0 at x = 0, 1."""
    s = liquid_solid_state(grid, phi, p, energy_terms, d)
    Q0 = p["Q0"]
    fm = grid.face_mean
    flux = Q0 * fm(phi) - fm((1.0 - phi) * phi) * grid.face_grad(s["mu_l"])
    # the total flux at the ends: Q0 phi + (1 - phi) Q0 = Q0
    return -grid.div(flux, left=Q0, right=Q0)


# ---------------------------------------------------------------- gas-liquid limit (periodic)

def gas_liquid_rhs(grid: Grid, phi_g, p: dict):
    """Eq. (CH full) with the printed mu_g (Eq. CH mug), conservative form."""
    Gamma = p["Gamma1"] + p["Gamma2"] - p["Gamma3"]
    gx, gxx = grid.d1(phi_g), grid.d2(phi_g)
    mu = np.log(phi_g) + p["chi_gl"] * (1 - phi_g) ** 2 - Gamma * (0.5 * gx ** 2 + (1 - phi_g) * gxx)
    return grid.div(p["Mr"] * grid.face_mean(phi_g) * grid.face_grad(mu))


def gas_liquid_energy(grid: Grid, phi_g, p: dict) -> float:
    """F of ERRATA 6 (trapezoidal rule, one-sided differences for phi_g')."""
    Gamma = p["Gamma1"] + p["Gamma2"] - p["Gamma3"]
    g = phi_g
    f = g * np.log(g) + (1 - g) * np.log(1 - g) + p["chi_gl"] * g * (1 - g)
    return float(np.sum(grid.weights() * f) + grid.h * np.sum(0.5 * Gamma * grid.face_grad(g) ** 2))


# ---------------------------------------------------------------- Jacobian and time integration

def _colors(n: int, m: int, periodic: bool):
    """Column colours for a (cyclic) band of half-width m: same colour => disjoint row sets."""
    w = 2 * m + 1
    if w >= n:
        return np.arange(n)
    col = np.arange(n) % w
    r = n % w
    if periodic and r:
        col[n - r:] = w + np.arange(r)
    return col


def banded_fd(fun, x, f0, n: int, m: int, periodic: bool) -> sp.csr_matrix:
    """Jacobian of fun at x by coloured forward differences, for functions of nb_in blocks
    of n nodes into nb_out blocks of n nodes in which output node i depends on input node j
    only if |i - j| <= m (cyclically if periodic)."""
    nb_in, nb_out = x.size // n, f0.size // n
    m = min(m, (n - 1) // 2) if periodic else m
    colors = _colors(n, m, periodic)
    offs = np.arange(-m, m + 1)
    rows, cols, vals = [], [], []
    for b in range(nb_in):
        for c in np.unique(colors):
            js = np.nonzero(colors == c)[0]
            step = 1.5e-8 * np.maximum(1.0, np.abs(x[b * n + js]))
            xp = x.copy()
            xp[b * n + js] += step
            df = fun(xp) - f0
            ii = js[:, None] + offs[None, :]
            jj = np.broadcast_to(js[:, None], ii.shape)
            hh = np.broadcast_to(step[:, None], ii.shape)
            if periodic:
                ii = ii % n
                keep = np.ones(ii.shape, bool)
            else:
                keep = (ii >= 0) & (ii < n)
            ii, jj, hh = ii[keep], jj[keep], hh[keep]
            for bo in range(nb_out):
                rows.append(bo * n + ii)
                cols.append(b * n + jj)
                vals.append(df[bo * n + ii] / hh)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(f0.size, x.size))


class _System:
    """y' = R(y, d(y)) with d(y) the exact solution of the (linear) damage equation.

    The Jacobian is assembled by the chain rule
        dR/dy = R_y|_d + R_d d_y,   d_y = -A^{-1} (dr/dJ) dJ/dphi,
    with A = dr/dd the damage matrix and r(J, d) = A(J) d - b(J) its residual: R_y|_d
    and R_d, dr/dJ by coloured differences (all local), A^{-1} exactly (tridiagonal
    solves).  d_y is dense when Lambda_d > 0 (the damage equation is elliptic), so the
    damage part of the Jacobian is kept with entries above 1e-13 of its largest."""

    def __init__(self, grid: Grid, p: dict, rhs_d, nb: int, phi_block: int, damage: bool):
        self.grid, self.p, self.rhs_d, self.nb, self.phi_block, self.damage = grid, p, rhs_d, nb, phi_block, damage
        self.nrhs = self.njac = 0

    def J_of(self, y):
        n = self.grid.n
        return (1.0 - self.p["phi0"]) / (1.0 - y[self.phi_block * n:(self.phi_block + 1) * n])

    def d_of(self, y):
        J = self.J_of(y)
        return _damage_of(self.grid, J, self.p) if self.damage else np.zeros_like(J)

    def rhs(self, t, y):
        self.nrhs += 1
        return self.rhs_d(y, self.d_of(y))

    def _residual(self, J, d):
        p, g = self.p, self.grid
        lo, di, up, b = damage_matrix(g, J, W_plus(J, p["D"], p["varsigma"]), p["kappa_c"], p["Lambda_d"], p["Theta"])
        if g.periodic:
            dm, dp = np.roll(d, 1), np.roll(d, -1)
        else:
            dm, dp = np.r_[0.0, d[:-1]], np.r_[d[1:], 0.0]
        return lo * dm + di * d + up * dp - b

    def jac(self, t, y):
        self.njac += 1
        g, p, n = self.grid, self.p, self.grid.n
        J = self.J_of(y)
        d = self.d_of(y)
        f0 = self.rhs_d(y, d)
        jac = banded_fd(lambda z: self.rhs_d(z, d), y, f0, n, 2, g.periodic)
        if self.damage and np.any(J > 1.0):
            Rd = banded_fd(lambda dd: self.rhs_d(y, dd), d, f0, n, 1, g.periodic)
            rJ = banded_fd(lambda Jv: self._residual(Jv, d), J, self._residual(J, d), n, 1, g.periodic)
            lo, di, up, _ = damage_matrix(g, J, W_plus(J, p["D"], p["varsigma"]), p["kappa_c"], p["Lambda_d"],
                                          p["Theta"])
            d_J = -tridiagonal_solve(g, lo, di, up, rJ.toarray())
            d_phi = d_J * (J ** 2 / (1.0 - p["phi0"]))[None, :]          # dJ/dphi = J^2 / (1 - phi0)
            C = np.asarray(Rd @ d_phi)
            C[np.abs(C) < 1e-13 * np.abs(C).max()] = 0.0
            C = sp.csr_matrix(C)
            pad = [sp.csr_matrix((self.nb * n, n)) for _ in range(self.nb)]
            pad[self.phi_block] = C
            jac = jac + sp.hstack(pad, format="csr")
        return sp.csc_matrix(jac)

    def integrate(self, y0, times, method, rtol, atol, max_step):
        sol = solve_ivp(self.rhs, (0.0, times[-1]), y0, method=method, t_eval=times, rtol=rtol, atol=atol,
                        jac=self.jac, max_step=max_step)
        if sol.status != 0:
            raise RuntimeError(f"oracle: solve_ivp failed: {sol.message}")
        return sol.y.T, sol


def _times(times, t_end):
    return np.array(sorted({float(t) for t in (times or []) if 0 < t <= t_end} | {float(t_end)}))


def three_phase(params: dict, initial: dict, N: int, t_end: float, times=None, *,
                potentials="derived", method="BDF", rtol=1e-8, atol=1e-10, max_step=np.inf) -> dict:
    """The three-phase model on the periodic unit interval, N nodes x_i = i/N.

    params: the paper's names (THREE_PHASE_PARAMETERS; Q0 optional, default 0);
    initial: {"phi_g": f(x) or number, "phi": f(x) or number};
    potentials: "derived" (ERRATA 1) or "as-printed";
    times: output times (t_end is always one of them).
    Returns {"x", "t", "phi_g", "phi", "phi_l", "phi_s", "d", "sigma_xx", "J", "mu_g",
    "mu_l"} (arrays of shape (len(t), N)), "energy" (len(t),) and solver statistics."""
    _check(params, THREE_PHASE_PARAMETERS)
    grid = Grid(N, periodic=True)
    n = grid.n
    y0 = np.concatenate([_profile(initial["phi_g"], grid.x), _profile(initial["phi"], grid.x)])

    def rhs_d(y, d):
        return np.concatenate(three_phase_rhs(grid, y[:n], y[n:], params, potentials, d))

    system = _System(grid, params, rhs_d, nb=2, phi_block=1, damage=True)
    t = _times(times, t_end)
    Y, sol = system.integrate(y0, t, method, rtol, atol, max_step)
    states = [three_phase_state(grid, y[:n], y[n:], params, potentials) for y in Y]
    res = {k: np.array([s[k] for s in states])
           for k in ("phi_g", "phi", "phi_l", "phi_s", "d", "sigma_xx", "J", "mu_g", "mu_l")}
    res.update(x=grid.x, t=t, nfev=system.nrhs, njev=system.njac, nlu=sol.nlu,
               energy=np.array([three_phase_energy(grid, y[:n], y[n:], params) for y in Y]))
    return res


def liquid_solid(params: dict, initial, N: int, t_end: float, times=None, *,
                 energy_terms=("elastic", "damage", "interface"), method="BDF", rtol=1e-8,
                 atol=1e-10, max_step=np.inf) -> dict:
    """The liquid-solid (no gas) model on [0, 1]: N cells, nodes x_i = i/N (i = 0..N),
    w_l = Q0, phi_x = 0, d_x = 0 at both ends.

    params: LIQUID_SOLID_PARAMETERS; initial: phi(x) (callable, number or {"phi": ...});
    energy_terms: those of the scene (default: the compaction scene's, no mixing, ERRATA 4).
    Returns {"x", "t", "phi", "phi_s", "J", "d", "sigma_xx", "mu_l"} (arrays of shape
    (len(t), N + 1)), "solid" (integral of phi_s, trapezoidal) and solver statistics."""
    _check(params, LIQUID_SOLID_PARAMETERS)
    if isinstance(initial, dict):
        initial = initial["phi"]
    grid = Grid(N, periodic=False)
    y0 = _profile(initial, grid.x)

    def rhs_d(y, d):
        return liquid_solid_rhs(grid, y, params, energy_terms, d)

    system = _System(grid, params, rhs_d, nb=1, phi_block=0,
                     damage="damage" in energy_terms and "elastic" in energy_terms)
    t = _times(times, t_end)
    Y, sol = system.integrate(y0, t, method, rtol, atol, max_step)
    states = [liquid_solid_state(grid, y, params, energy_terms) for y in Y]
    res = {k: np.array([s[k] for s in states]) for k in ("phi", "phi_s", "J", "d", "sigma_xx", "mu_l")}
    res.update(x=grid.x, t=t, nfev=system.nrhs, njev=system.njac, nlu=sol.nlu,
               solid=np.array([np.sum(grid.weights() * s["phi_s"]) for s in states]))
    return res


def gas_liquid(params: dict, initial, N: int, t_end: float, times=None, *, method="BDF", rtol=1e-8,
               atol=1e-10, max_step=np.inf) -> dict:
    """The gas-liquid limit on the periodic unit interval, N nodes x_i = i/N.

    params: GAS_LIQUID_PARAMETERS; initial: phi_g(x) (callable, number or {"phi_g": ...}).
    Returns {"x", "t", "phi_g"} (shape (len(t), N)), "energy" (F of ERRATA 6) and statistics."""
    _check(params, GAS_LIQUID_PARAMETERS)
    if isinstance(initial, dict):
        initial = initial["phi_g"]
    grid = Grid(N, periodic=True)
    y0 = _profile(initial, grid.x)
    system = _System(grid, dict(params, phi0=0.0), lambda y, d: gas_liquid_rhs(grid, y, params),
                     nb=1, phi_block=0, damage=False)
    t = _times(times, t_end)
    Y, sol = system.integrate(y0, t, method, rtol, atol, max_step)
    return dict(x=grid.x, t=t, phi_g=Y, nfev=system.nrhs, njev=system.njac, nlu=sol.nlu,
                energy=np.array([gas_liquid_energy(grid, y, params) for y in Y]))
