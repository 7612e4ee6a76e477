"""Mandel's problem: the classical series solution (Cheng and Detournay 1988; Abousleiman et al.
1996, "Mandel's problem revisited", Geotechnique 46), written from the literature, nothing
imported from the solver.

A slab -a <= x <= a, -b <= y <= b in plane strain, squeezed by rigid frictionless impermeable
plates at y = +-b with the force 2F (F per half-width), drained (p = 0) and traction-free at
x = +-a. Drained shear modulus G, drained Poisson ratio nu, undrained nu_u, Skempton B,
consolidation coefficient c. For a step load at t = 0+:

    p(x, t)   = 2 F B (1 + nu_u) / (3 a) sum_n  sin(a_n) / (a_n - sin(a_n) cos(a_n))
                                             (cos(a_n x / a) - cos(a_n)) exp(-a_n^2 c t / a^2)
    u_y(y, t) = [ -F (1 - nu) / (2 G a)
                  + F (1 - nu_u) / (G a) sum_n sin(a_n) cos(a_n) / (a_n - sin(a_n) cos(a_n))
                                              exp(-a_n^2 c t / a^2) ] y
with a_n the positive roots of tan(a_n) = (1 - nu) / (nu_u - nu) a_n.

A load that rises linearly over [0, ramp] is the time average of the step response over the
ramp (linearity: Duhamel), done term by term in closed form.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq


@dataclass(frozen=True)
class Mandel:
    a: float           # half-width (drained sides at x = +-a)
    F: float           # force per half-width: the plate's mean stress is F / a
    G: float           # drained shear modulus
    nu: float          # drained Poisson ratio (plane strain)
    nu_u: float = 0.5  # undrained Poisson ratio (incompressible constituents)
    B: float = 1.0     # Skempton coefficient
    c: float = 1.0     # consolidation coefficient
    ramp: float = 0.0  # the load rises linearly over [0, ramp]
    terms: int = 400

    def roots(self) -> np.ndarray:
        """The first `terms` roots of tan(x) = k x, k = (1 - nu)/(nu_u - nu) > 1: one in each
        (n pi, n pi + pi/2), n = 0, 1, ... (the n = 0 one away from x = 0)."""
        k = (1 - self.nu) / (self.nu_u - self.nu)
        f = lambda x: np.sin(x) - k * x * np.cos(x)
        out = []
        for n in range(self.terms):
            lo = n * np.pi + (1e-9 if n else 1e-6)
            hi = n * np.pi + np.pi / 2 - 1e-12
            out.append(brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200))
        return np.array(out)

    def _decay(self, t: np.ndarray, al: np.ndarray) -> np.ndarray:
        """exp(-beta t) for a step load, its average over the ramp otherwise; (len(t), terms)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        beta = al[None, :] ** 2 * self.c / self.a ** 2
        if self.ramp == 0:
            return np.exp(-beta * t)
        m = np.minimum(t, self.ramp)
        return (np.exp(-beta * (t - m)) - np.exp(-beta * t)) / (beta * self.ramp)

    def pressure(self, x, t) -> np.ndarray:
        """p at the points x (0 <= x <= a) and times t: (len(t), len(x))."""
        al = self.roots()
        x = np.atleast_1d(np.asarray(x, dtype=float))
        coef = np.sin(al) / (al - np.sin(al) * np.cos(al))
        shape = np.cos(np.outer(al, x) / self.a) - np.cos(al)[:, None]          # (terms, len(x))
        return 2 * self.F * self.B * (1 + self.nu_u) / (3 * self.a) * (self._decay(t, al) * coef) @ shape

    def strain_yy(self, t) -> np.ndarray:
        """The uniform vertical strain u_y / y (the plate's settlement over the height)."""
        al = self.roots()
        coef = np.sin(al) * np.cos(al) / (al - np.sin(al) * np.cos(al))
        series = self._decay(t, al) @ coef
        drained = 1.0 if self.ramp == 0 else np.minimum(np.atleast_1d(t) / self.ramp, 1.0)
        return (-self.F * (1 - self.nu) / (2 * self.G * self.a) * drained
                + self.F * (1 - self.nu_u) / (self.G * self.a) * series)
