"""Manufactured-solution sources for the paper's printed 1D three-phase equations, by SymPy.

For a manufactured state (phi_g, phi, d)(x, t) given as SymPy expressions in x and t, the
sources that make it an exact solution of the printed strong form

    phi_g_t + [Q0 phi_g - Mr (1 - phi_g) phi_g mu_g' + phi_g phi_l mu_l']' = S_g     (Eq. PhiGND)
    phi_t   + [Q0 phi   - Mr (1 - phi) phi_g mu_g'   - (1 - phi) phi_l mu_l']' = S_phi (Eq. PhiND)
    4 (1 - Theta)(1 - d) W+ + 4 kappa_c Lambda_d J (J d_x)_x - kappa_c d  = S_d       (Eq. d ND)

with mu_a = Psi_a + sigma' + K (Eqs. stressND, 1D elastic law, KortewegND, the 1D Pi_a, Psi_a)
and the corrections of ../shared/paper/ERRATA.md (1: the derived Pi_l, or the printed one with
potentials="as-printed"; 3: (1 - Theta); 7: d_XX = J (J d_x)_x).  The pointwise laws are those of
the finite-difference oracle (fd1d, written from the paper), here with exact derivatives instead
of differences; nothing comes from forms/, engine/ or solver/.

One term is not printed, because the printed equations assume Eq. d ND holds: a manufactured d
does not satisfy it, leaving r = delta E/delta d = -S_d/(2J) per unit current volume (Eq. d ND is
-2J delta E/delta d, ERRATA 3).  The Eulerian force balance then carries the configurational
force r d_x (the Ericksen identity (f - sum_a phi_a' df/dphi_a' - d' df/dd')' = sum_a nu_a phi_a'
+ r d'), which the printed mu_a drop: grad mu_a gains -r d_x = S_d d_x/(2J) in the fluxes.  It
vanishes on every solution of the unforced model, and it is the only term added to the paper.

The split of Eq. stressND switches at J = 1 (W+ = 0 and sigma' undegraded in compression), so
the sources are returned for both branches, each smooth; the state should have d = 0 where
J = 1, so that sigma' and sigma'_x are continuous there and the sources carry no point part.
"""
from __future__ import annotations

import sympy as sp

from . import fd1d

x, t = sp.symbols("x t", real=True)


def J_of(phi, p: dict):
    """1D incompressibility: J = (1 - phi0)/(1 - phi)."""
    return (1 - p["phi0"]) / (1 - phi)


def local_damage(phi, p: dict):
    """(d in tension, d in compression) solving Eq. d ND without its gradient term (Lambda_d = 0):
    4 (1 - Theta)(1 - d) W+ = kappa_c d, so d = 4 (1 - Theta) W+ / (kappa_c + 4 (1 - Theta) W+)
    in tension and 0 in compression (W+ = 0)."""
    a = 4 * (1 - p["Theta"]) * fd1d.W_el0(J_of(phi, p), p["D"], p["varsigma"], lib=sp)
    return a / (p["kappa_c"] + a), sp.Integer(0)


def three_phase_sources(phi_g, phi, d, p: dict, potentials: str = "derived") -> dict:
    """{"tension": (S_g, S_phi, S_d), "compression": (S_g, S_phi, S_d), "J": J} for the
    manufactured state (SymPy expressions in x, t; d one expression or a pair (in tension, in
    compression)); p: the paper's parameters (Q0 optional, Lambda_d 0 if absent)."""
    phi_l = phi - phi_g
    phi_s = 1 - phi
    J = J_of(phi, p)
    D, vs, Theta = p["D"], p["varsigma"], p["Theta"]
    kappa_c, Lambda_d, Q0 = p["kappa_c"], p.get("Lambda_d", 0), p.get("Q0", 0)
    a_gg, a_gl, a_pg, a_pl = fd1d.mobilities(phi_g, phi, p["Mr"])
    d_branch = dict(zip(("tension", "compression"), d if isinstance(d, tuple) else (d, d)))
    out = {"J": J}
    for branch, tension in (("tension", True), ("compression", False)):
        d = d_branch[branch]
        sig0 = fd1d.sigma0(J, D, vs, lib=sp)
        sig = fd1d.degradation(d, Theta) * sig0 if tension else sig0          # Eq. stressND
        Wp = fd1d.W_el0(J, D, vs, lib=sp) if tension else 0
        mu_g, mu_l, _ = fd1d.flux_driving_potentials(
            phi_g, phi_l, phi_s, sig, sp.diff(phi_g, x), sp.diff(phi_g, x, 2),
            sp.diff(phi_l, x), sp.diff(phi_l, x, 2), p, potentials, lib=sp)
        S_d = (4 * (1 - Theta) * (1 - d) * Wp + 4 * kappa_c * Lambda_d * J * sp.diff(J * sp.diff(d, x), x)
               - kappa_c * d)
        force = S_d / (2 * J) * sp.diff(d, x)              # -r d_x, r = delta E/delta d (below)
        dmu_g, dmu_l = sp.diff(mu_g, x) + force, sp.diff(mu_l, x) + force
        flux_g = Q0 * phi_g - a_gg * dmu_g + a_gl * dmu_l
        flux_phi = Q0 * phi - a_pg * dmu_g - a_pl * dmu_l
        S_g = sp.diff(phi_g, t) + sp.diff(flux_g, x)
        S_phi = sp.diff(phi, t) + sp.diff(flux_phi, x)
        out[branch] = (S_g, S_phi, S_d)
    return out
