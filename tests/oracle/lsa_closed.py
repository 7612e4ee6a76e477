"""Closed-form linear stability of the homogeneous base state, derived by hand from the
paper's printed 1D equations (Eqs. PhiGND, PhiND, stressND, 1D elastic law, KortewegND and
the 1D Pi_g, Pi_l) with ERRATA 1 applied to Pi_l ("derived") or not ("as-printed"), and
with the exact derivative of the elastic stress at the base state. Derivation in
docs/lsa.md. numpy only: nothing from forms/, analysis/, engine/ or solver/.

Base state: phi_g = g = S0 phi0, phi = f = phi0 - |phi_star|, phi_l = l = f - g, d = 0,
J0 = (1 - phi0)/(1 - f) < 1 (compressed: W+ = 0, sigma' = sigma0(phi), no damage).
A mode (dg, dphi) exp(s t + i k x) obeys

    s (dg, dphi) = -k^2 M (A + k^2 N) (dg, dphi)

with M the mobilities, A the homogeneous derivatives h_ab and N the interface terms
(N = -nu of the paper's appendix). With zeta1 = tr M (A + k^2 N) = a1 + a2 k^2 and
zeta2 = det M det(A + k^2 N) = b1 + b2 k^2 + b3 k^4 this is the paper's Eq. (Dispersion)
s^2 + zeta1 k^2 s + zeta2 k^4 = 0.

`printed_coefficients` is the paper's appendix transcribed as printed (approximate elastic
derivative, printed Pi_l, the nu_ab), for the comparison with analysis.lsa.printed_closed_form.
"""
from __future__ import annotations

import math

import numpy as np

#: the cavity scene's parameters (caption of Fig. "Cavity Formation", run/cavity.toml)
CAVITY = dict(phi0=0.5, phi_star=-0.02, S0=0.55, Theta=1e-4, Mr=50.0, D=2.0, varsigma=0.1,
              chi_gl=3.5, chi_gs=3.0, Gamma1=1e-4, Gamma2=1e-4, Gamma3=1e-4, kappa_c=1e-4, Lambda_d=1e-8)


def base(p):
    g = p["S0"] * p["phi0"]
    f = p["phi0"] - abs(p["phi_star"])
    return g, f, f - g, (1 - p["phi0"]) / (1 - f)


def elastic_slope(p, exact=True):
    """d sigma'_0/d phi at the base state. sigma0 = [J - 1/J + varsigma log(J)/J]/D with
    J = (1 - phi0)/(1 - phi): d sigma0/dJ = [1 + 1/J^2 + varsigma (1 - log J)/J^2]/D and
    dJ/dphi = J/(1 - phi). exact=False: the paper's approximation
    (2 + varsigma)/(2D) [1/(1 - phi0') + 1/(1 - phi0)] (ERRATA 5)."""
    g, f, l, J = base(p)
    D, vs = p["D"], p["varsigma"]
    if not exact:
        return (2 + vs) / (2 * D) * (1 / (1 - f) + 1 / (1 - p["phi0"]))
    return (1 + 1 / J**2 + vs * (1 - math.log(J)) / J**2) / D * J / (1 - f)


def matrices(p, potentials="derived", exact_elastic=True):
    """(M, A, N) of s dv = -k^2 M (A + k^2 N) dv, dv = (dg, dphi)."""
    g, f, l, J = base(p)
    cgl, cgs, Mr = p["chi_gl"], p["chi_gs"], p["Mr"]
    G1, G2, G3 = p["Gamma1"], p["Gamma2"], p["Gamma3"]
    e = elastic_slope(p, exact_elastic)
    # Pi_g = log g + (1 - phi) + (1 - g)(chi_gl (phi - g) + chi_gs (1 - phi)), derivatives in (g, phi)
    hgg = 1 / g - cgl * (1 + f - 2 * g) - cgs * (1 - f)
    hgf = -1 + (1 - g) * (cgl - cgs) + e
    # Pi_l = log(phi - g) + (1 - phi) + g (chi_gl g - chi_gs (1 - phi)) [+ chi_gl g (1 - phi), ERRATA 1]
    hlg = -1 / l + 2 * g * cgl - cgs * (1 - f)
    hlf = 1 / l - 1 + g * cgs + e
    if potentials == "derived":
        hlg += cgl * (1 - f)
        hlf -= cgl * g
    # k^2 coefficients of d(Psi_a + K): Psi_g = Pi_g - G1 g'' - G3/2 l'', Psi_l = Pi_l - G2 l'' - G3/2 g'',
    # K linearised = G1 g dg'' + G2 l dl'' + G3/2 (g dl'' + l dg''); then dl = dphi - dg
    ngg = G1 * (1 - g) + G2 * l - G3 / 2 * (1 + f - 2 * g)
    ngf = G3 / 2 * (1 - g) - G2 * l
    nlg = -G1 * g - G2 * (1 - l) + G3 / 2 * (1 - l + g)
    nlf = G2 * (1 - l) - G3 / 2 * g
    # phi_g_t = [Mr (1 - g) g mu_g' - g l mu_l']',  phi_t = [Mr (1 - phi) g mu_g' + (1 - phi) l mu_l']'
    M = np.array([[Mr * (1 - g) * g, -l * g], [Mr * (1 - f) * g, (1 - f) * l]])
    return M, np.array([[hgg, hgf], [hlg, hlf]]), np.array([[ngg, ngf], [nlg, nlf]])


def coefficients(p, potentials="derived", exact_elastic=True):
    """a1, a2, b1, b2, b3 of zeta1 = a1 + a2 k^2, zeta2 = b1 + b2 k^2 + b3 k^4."""
    M, A, N = matrices(p, potentials, exact_elastic)
    dM = np.linalg.det(M)
    return {"a1": float(np.trace(M @ A)), "a2": float(np.trace(M @ N)),
            "b1": float(dM * np.linalg.det(A)),
            "b2": float(dM * (A[0, 0] * N[1, 1] + N[0, 0] * A[1, 1] - A[0, 1] * N[1, 0] - N[0, 1] * A[1, 0])),
            "b3": float(dM * np.linalg.det(N))}


def growth(c, k):
    """Both roots s(k) (complex) of s^2 + zeta1 k^2 s + zeta2 k^4 = 0, larger real part first."""
    k2 = np.asarray(k, dtype=float) ** 2
    z1 = c["a1"] + c["a2"] * k2
    z2 = c["b1"] + c["b2"] * k2 + c["b3"] * k2**2
    disc = np.sqrt((z1**2 - 4 * z2).astype(complex))
    return np.stack([k2 / 2 * (-z1 + disc), k2 / 2 * (-z1 - disc)], -1)


def s_max(c, k):
    return growth(c, k)[..., 0].real


def cutoff(c):
    """k_c: the positive root of zeta2(k) = 0 bounding a long-wave band (b1 < 0 < b3)."""
    b1, b2, b3 = c["b1"], c["b2"], c["b3"]
    return math.sqrt((-b2 + math.sqrt(b2**2 - 4 * b1 * b3)) / (2 * b3))


def fastest(c, k_hi):
    """(k*, s*) : the maximum of Re s+(k) on (0, k_hi), by golden section to round-off on a
    bracket found on a grid (s+ is smooth and unimodal on the band)."""
    k = np.linspace(k_hi / 2000, k_hi, 2000)
    i = int(np.argmax(s_max(c, k)))
    a, b = k[max(i - 1, 0)], k[min(i + 1, k.size - 1)]
    r = (math.sqrt(5) - 1) / 2
    for _ in range(200):
        x1, x2 = b - r * (b - a), a + r * (b - a)
        if s_max(c, x1) > s_max(c, x2):
            b = x2
        else:
            a = x1
    ks = 0.5 * (a + b)
    return ks, float(s_max(c, ks))


def critical_D_of_S0(p, S0, potentials="derived"):
    """Derived potentials: the base state is unstable at long waves exactly when det A < 0
    (det M > 0, and for a gradient flow s is real). Only h_gf and h_lf hold the elastic
    slope e = c_e / D (c_e independent of D and S0), so det A = det A0 + e (h_gg - h_lg) with
    A0 = A at e = 0, and det A = 0 at D*(S0) = c_e (h_gg - h_lg) / (-det A0): unstable for
    D > D*(S0) (where h_gg > h_lg and det A0 < 0), stable for every D otherwise (returns inf)."""
    q = {**p, "S0": S0, "D": 1.0}
    e1 = elastic_slope(q)               # c_e (D = 1)
    _, A, _ = matrices(q, potentials)
    A0 = A.copy()
    A0[:, 1] -= e1
    detA0 = np.linalg.det(A0)
    if A0[0, 0] - A0[1, 0] <= 0 or detA0 >= 0:
        return math.inf
    return e1 * (A0[0, 0] - A0[1, 0]) / -detA0


def critical_D(p, S0=None):
    """min over S0 of D*(S0) (derived potentials): below it no S0 is unstable. S0=None: the
    continuous minimum over S0 in (0, phi0'/phi0) by golden section on a fine bracket;
    otherwise the minimum over the given S0 values."""
    f = p["phi0"] - abs(p["phi_star"])
    if S0 is not None:
        return min(critical_D_of_S0(p, s) for s in S0)
    grid = np.linspace(1e-4, f / p["phi0"] - 1e-4, 4001)
    vals = np.array([critical_D_of_S0(p, s) for s in grid])
    i = int(np.argmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    r = (math.sqrt(5) - 1) / 2
    for _ in range(100):
        x1, x2 = b - r * (b - a), a + r * (b - a)
        if critical_D_of_S0(p, x1) < critical_D_of_S0(p, x2):
            b = x2
        else:
            a = x1
    return critical_D_of_S0(p, 0.5 * (a + b))


def unstable_by_printed_condition(c):
    """The paper's Eq. (stability condition) negated: unstable unless a1 > 0, b1 > 0 and
    (b2 > 0 or 4 b1 b3 > b2^2)."""
    stable = c["a1"] > 0 and c["b1"] > 0 and (c["b2"] > 0 or 4 * c["b1"] * c["b3"] > c["b2"] ** 2)
    return not stable


def critical_D_condition(p, potentials, exact_elastic, S0_grid, lo=0.1, hi=10.0, it=60):
    """The smallest D at which some S0 of S0_grid is unstable by the printed stability
    condition (any potentials, any elastic slope), by bisection in D (unstable for large D)."""
    def unstable(D):
        return any(unstable_by_printed_condition(coefficients({**p, "D": D, "S0": s}, potentials, exact_elastic))
                   for s in S0_grid)
    assert unstable(hi) and not unstable(lo)
    for _ in range(it):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return hi


# --- the paper's appendix, transcribed as printed ---------------------------------------------

def printed_coefficients(p):
    """h_ab, nu_ab, M_i and a_i, b_i exactly as printed in appendix "Linear Stability Analysis"."""
    phi0 = p["phi0"]
    f = phi0 - abs(p["phi_star"])       # phi_0'
    g = p["S0"] * phi0                  # phi_g0
    cgl, cgs, D, vs, Mr = p["chi_gl"], p["chi_gs"], p["D"], p["varsigma"], p["Mr"]
    G1, G2, G3 = p["Gamma1"], p["Gamma2"], p["Gamma3"]
    el = 1 / (2 * D) * (2 + vs) * (1 / (1 - f) + 1 / (1 - phi0))
    h_gg = 1 / g - (1 + f - 2 * g) * cgl - (1 - f) * cgs
    h_gf = -1 + (1 - g) * (cgl - cgs) + el
    h_lg = -1 / (f - g) + 2 * g * cgl - (1 - f) * cgs
    h_lf = 1 / (f - g) - 1 + g * cgs + el
    nu_gg = -(1 - g) * G1 - (f - g) * G2 - (2 * g - f - 1) * G3 / 2
    nu_gf = -(g - f) * G2 - (1 - g) * G3 / 2
    nu_lg = g * G1 - (f - g - 1) * G2 - (2 * g - f + 1) * G3 / 2
    nu_lf = -(g - f + 1) * G2 + g * G3 / 2
    M1 = Mr * (1 - g) * g
    M2 = -(f - g) * g
    M3 = Mr * (1 - f) * g
    M4 = (1 - f) * (f - g)
    dM = M1 * M4 - M2 * M3
    return {"a1": M1 * h_gg + M2 * h_lg + M3 * h_gf + M4 * h_lf,
            "a2": -M1 * nu_gg - M2 * nu_lg - M3 * nu_gf - M4 * nu_lf,
            "b1": dM * (h_gg * h_lf - h_gf * h_lg),
            "b2": dM * (h_lg * nu_gf + h_gf * nu_lg - h_gg * nu_lf - h_lf * nu_gg),
            "b3": dM * (nu_gg * nu_lf - nu_lg * nu_gf)}


# --- the gas-liquid limit (no solid, Eq. CH full with ERRATA 6) ---------------------------------

def gas_liquid_growth(p, g, k2):
    """s(k) = -Mr g (1 - g) k^2 [F''(g) + Gamma k^2] of phi_t = [Mr g (1 - g) nu']', nu = F'(phi) -
    Gamma phi'', F = phi log phi + (1 - phi) log(1 - phi) + chi_gl phi (1 - phi),
    Gamma = Gamma1 + Gamma2 - Gamma3; k2 = k^2 (or its discrete symbol)."""
    Fpp = 1 / g + 1 / (1 - g) - 2 * p["chi_gl"]
    Gam = p["Gamma1"] + p["Gamma2"] - p["Gamma3"]
    return -p["Mr"] * g * (1 - g) * k2 * (Fpp + Gam * k2)
