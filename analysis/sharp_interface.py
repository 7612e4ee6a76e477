"""Steady flow-driven compaction, sharp-interface poroelasticity (appendix "Analytical Solution").

A packing at steady state under the liquid flux Q0: phi = 1 (solid-free) for x < delta and
phi = f(x) for delta <= x <= 1 with sigma'_0(f(delta)) = 0 and w_l(1) = Q0. The elastic law
sigma'_0(phi) is the derivative of the same free energy the solver uses
(forms.uniaxial.effective_stress, undamaged), evaluated pointwise.

Three independent routes, which must agree:
  * `quadrature`: the integrals I1, I2 of their definitions, by adaptive quadrature, with the
    I2 weight (phi - phi0)/(1 - phi0) that conserves solid (ERRATA item 2);
  * `closed_form`: the paper's printed closed forms of I1 and I2, logs of negative
    arguments read as log|.|;
  * `shooting`: the ODE phi_x = -Q0 / (phi sigma0'(phi)) from phi(delta) = phi0, with delta
    found by solid conservation, no I-integrals at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import ufl
from scipy import integrate, optimize

from analysis.pointwise import Batch
from forms.uniaxial import effective_stress


@dataclass
class SteadyState:
    phi0: float
    Q0: float
    D: float
    delta: float
    phi_1: float          # phi(x = 1)
    method: str
    _f: object = None     # callable f(x) on [delta, 1]

    def profile(self, x) -> np.ndarray:
        """phi(x) of the sharp-interface solution (1 in the cavity x < delta)."""
        x = np.asarray(x, dtype=float)
        out = np.ones_like(x)
        m = x >= self.delta
        out[m] = [self._f(xi) for xi in x[m]]
        return out


def elastic_law(p: dict):
    """(sigma0(phi), dsigma0/dphi(phi)) derived from the free energy (d = 0), vectorised."""
    batch = Batch(1)
    v = ufl.variable(batch.symbols[0])
    s = effective_stress(v, 0, p)
    return batch.function(s), batch.function(ufl.diff(s, v))


_GL = np.polynomial.legendre.leggauss(40)


def _I(p, weight):
    """I(phi) = D * integral_{phi0}^{phi} weight(s) s sigma0'(s) ds (mobility M = phi), by
    40-point Gauss-Legendre on [phi, phi0], which holds no kink of sigma0 (J < 1 there)."""
    _, ds = elastic_law(p)
    phi0, D = p["phi0"], p["D"]
    xg, wg = _GL

    def I(phi):
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        half = 0.5 * (phi0 - phi)
        s = 0.5 * (phi0 + phi)[:, None] + half[:, None] * xg[None, :]
        vals = weight(s) * s * ds(s)
        out = -D * half * (vals * wg).sum(axis=1)
        return out if out.size > 1 else float(out[0])
    return I


def _solve(p, I1, I2, method):
    phi0, Q0, D = p["phi0"], p["Q0"], p["D"]
    g = lambda phi1: I2(phi1) - I1(phi1) + I1(phi0) - I2(phi0) - Q0 * D  # noqa: E731
    lo, hi = 1e-9, phi0 - 1e-14
    if g(lo) * g(hi) > 0:
        raise ValueError(f"no sharp-interface steady state with porosity in ({lo:g}, phi0) for "
                         f"Q0 D = {Q0 * D:g}: the flow compacts the packing beyond phi -> 0")
    phi1 = optimize.brentq(g, lo, hi, xtol=1e-14, rtol=1e-14)
    delta = 1 + (I1(phi1) - I1(phi0)) / (Q0 * D)

    # x(phi) = delta - (I1(phi) - I1(phi0))/(Q0 D) is explicit and monotone: tabulate it
    # on a fine phi grid (Chebyshev-clustered at both ends) and invert by interpolation
    s = 0.5 * (1 - np.cos(np.linspace(0, np.pi, 801)))
    phis = phi1 + (phi0 - phi1) * s
    xs = np.array([delta - (I1(v) - I1(phi0)) / (Q0 * D) for v in phis]) if _scalar_only(I1) \
        else delta - (I1(phis) - I1(phi0)) / (Q0 * D)
    order = np.argsort(xs)
    xs, phis = xs[order], phis[order]

    def f(x):
        return float(np.interp(x, xs, phis))
    return SteadyState(phi0, Q0, D, delta, phi1, method, f)


def _scalar_only(I) -> bool:
    return getattr(I, "scalar_only", False)


def quadrature(p: dict) -> SteadyState:
    phi0 = p["phi0"]
    return _solve(p, _I(p, lambda s: 1.0), _I(p, lambda s: (s - phi0) / (1 - phi0)), "quadrature")


def closed_form_integrals(p: dict):
    """The paper's printed I1, I2 (neo-Hookean law, M = phi), logs as log|.|."""
    phi0, vs = p["phi0"], p["varsigma"]
    a = 1 - phi0
    L = lambda z: math.log(abs(z))  # noqa: E731

    def I1(phi):
        return ((1 + vs) / a * phi**2 / 2 + a * (phi / (1 - phi) + L(1 - phi))
                - vs / (4 * a) * (phi**2 + 2 * phi + 2 * L(1 - phi) - 2 * phi**2 * L((1 - phi) / a)))

    def I2(phi):
        return (-(phi0 / a) * I1(phi) + (1 + vs) / a**2 * phi**3 / 3 + (phi + 1 / (1 - phi) + 2 * L(phi - 1))
                - vs / (18 * a**2) * (6 * phi + 3 * phi**2 + 2 * phi**3 + 6 * phi**3 * L((phi0 - 1) / (phi - 1))
                                      + 6 * L(1 - phi)))
    return I1, I2


def closed_form(p: dict) -> SteadyState:
    I1, I2 = closed_form_integrals(p)
    I1.scalar_only = True
    return _solve(p, I1, I2, "closed form")


def shooting(p: dict) -> SteadyState:
    phi0, Q0 = p["phi0"], p["Q0"]
    _, ds = elastic_law(p)

    def rhs(x, y):
        return [-Q0 / (y[0] * float(ds(y[0])))] if y[0] > 1e-3 * phi0 else [0.0]

    def collapsed(x, y):   # the packing compacted to (almost) no pore space: delta far too small
        return y[0] - 1e-3 * phi0
    collapsed.terminal = True

    def shoot(delta):
        sol = integrate.solve_ivp(rhs, (delta, 1.0), [phi0], method="LSODA", rtol=1e-12, atol=1e-14,
                                  dense_output=True, events=collapsed)
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            return 1.0, sol
        xg, wg = np.polynomial.legendre.leggauss(200)
        xq = 0.5 * (1 + delta) + 0.5 * (1 - delta) * xg
        solid = 0.5 * (1 - delta) * np.sum(wg * (1 - sol.sol(xq)[0]))
        return solid - (1 - phi0), sol

    delta = optimize.brentq(lambda d: shoot(d)[0], 1e-6, 1 - 1e-6, xtol=1e-13, rtol=1e-13)
    sol = shoot(delta)[1]
    return SteadyState(phi0, Q0, p["D"], delta, float(sol.sol(1.0)[0]), "shooting",
                       lambda x: float(sol.sol(x)[0]))


def rms_difference(x: np.ndarray, phi: np.ndarray, ref: SteadyState) -> float:
    """sqrt(integral_0^1 (phi - phi_ref)^2 dx), trapezoid on the nodes, the reference's jump
    at delta resolved by sub-sampling each cell."""
    xf = np.unique(np.concatenate([np.linspace(x[0], x[-1], 20 * (x.size - 1) + 1), [ref.delta]]))
    diff = np.interp(xf, x, phi) - ref.profile(xf)
    return float(np.sqrt(np.trapezoid(diff**2, xf) / (x[-1] - x[0])))
