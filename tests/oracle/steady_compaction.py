"""Steady state of the flow-driven compaction (section Liquid-Solid System) as a boundary-value
problem, written from the paper's equations with numpy/scipy only (nothing from forms/).

At steady state the solid is at rest, so the relative liquid flux is w_l = Q0 everywhere and
Darcy gives dmu/dx = -Q0/phi; equilibrium (Eqs. Stress decomposition, Korteweg, Capillary
potential, no mixing entropy as in Fig. FDD) gives
    dmu/dx = d sigma'/dx + dK_xx/dx + dPsi_l/dx = sigma''(phi) phi_x - Gamma2 (1 - phi) phi_xxx,
with sigma'(J) = g sigma'_0(J), sigma'_0 = (J - 1/J)/D + varsigma log(J)/(D J), J = (1 - phi0)/(1 - phi),
and g = 1 in compression, Theta in tension (fully damaged: kappa_c -> 0). Boundary conditions
phi_x = 0 at both ends, and the solid content: integral of (1 - phi) = 1 - phi0."""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_bvp


def solve(phi0=0.5, Q0=0.2, D=2.0, varsigma=0.1, Gamma2=1e-3, Theta=1.0, n=2001):
    def J(p):
        return (1 - phi0) / (1 - p)

    def dsigma_dJ(j):
        d0 = (1 + 1 / j**2) / D + varsigma * (1 - np.log(j)) / (D * j**2)
        return np.where(j > 1, Theta, 1.0) * d0

    def rhs(x, y):
        p, p1, p2, m = y
        dsig = dsigma_dJ(J(p)) * (1 - phi0) / (1 - p) ** 2
        return np.vstack([p1, p2, (dsig * p1 + Q0 / p) / (Gamma2 * (1 - p)), 1 - p])

    def bc(a, b):
        return np.array([a[1], b[1], a[3], b[3] - (1 - phi0)])

    x = np.linspace(0, 1, n)
    guess = 0.58 - 0.19 * x
    y0 = np.vstack([guess, -0.19 + 0 * x, 0 * x, np.cumsum(1 - guess) * (x[1] - x[0])])
    sol = solve_bvp(rhs, bc, x, y0, tol=1e-10, max_nodes=200000)
    if sol.status != 0:
        raise RuntimeError(sol.message)
    return lambda xs: sol.sol(xs)[0]
