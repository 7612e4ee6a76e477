"""Cahn-Hilliard with a polynomial bulk energy and constant mobility: PFHub benchmark 1.

dc/dt = div(M grad mu), mu = df/dc - kappa lap c, f = rho_s (c - c_alpha)^2 (c_beta - c)^2:
the gradient flow of E = integral (f + kappa/2 |grad c|^2) with the energy terms of
forms.energy ("polynomial", "interface"), c in the role of the one conserved fraction
(phi_g) and kappa in the role of Gamma1. Any dimension, periodic or no-flux walls."""
from __future__ import annotations

import ufl

from analysis.snapshot import count_regions, extrema
from forms import energy
from forms.gradient_flow import discrete_energy, dxg, lumped, weak_derivative
from forms.models.base import Forms, Model, schur_on_potential
from forms.rigid import rigid_state


def build(u, u_t, v, p, terms):
    """Mixed (c, mu) form of the benchmark's equations."""
    c, mu = u
    q, w = v
    C, G = ufl.variable(c), ufl.variable(ufl.grad(c))
    s = rigid_state(C, 0, G, 0)
    f = energy.psi(s, {**p, "Gamma1": p["kappa"]}, terms)
    residual = u_t[0] * q * lumped(q) + p["M"] * ufl.inner(ufl.grad(mu), ufl.grad(q)) * dxg(q) \
        + mu * w * lumped(w) - weak_derivative(f, C, G, w)
    f_local = energy.psi(rigid_state(C, 0, 0, 0), {**p, "Gamma1": p["kappa"]}, terms)
    return Forms(residual=residual, energy=discrete_energy(f, f_local, q), totals={"c": c * ufl.dx},
                 outputs={"c": c, "mu": mu}, positive={})


def initial(p, init, eta):
    mean = init["c"]
    return {"c": lambda x: mean + eta(x)}


def metrics(snap, scene):
    """Domains of the c_beta phase: connected regions with c > metrics.threshold."""
    return {"domains": count_regions(snap, "c", scene.metrics["threshold"]), **extrema(snap, ("c",))}


MODEL = Model(
    name="cahn-hilliard", fields=("c", "mu"), algebraic=("mu",),
    terms=("polynomial", "interface"), parameters=("rho_s", "c_alpha", "c_beta", "kappa", "M"),
    build=build, initial=initial, metrics=metrics, dims=(1, 2, 3),
    splits={"c": ("c",), "mu": ("mu",)}, fieldsplit_options=schur_on_potential("c", "mu"),
    columns=("domains", "c_min", "c_max"), compared_fields=("c",), compared_metrics=(("domains", "count"),))
