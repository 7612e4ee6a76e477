"""Gas-liquid in a rigid porous medium (section "Gas-Liquid System", ERRATA item 6), any dimension."""
from __future__ import annotations

import ufl

from analysis.snapshot import count_regions, extrema
from forms import energy
from forms.gradient_flow import discrete_energy, dxg, lumped, weak_derivative
from forms.models.base import Forms, Model, schur_on_potential
from forms.rigid import rigid_state


def build(u, u_t, v, p, terms):
    """Cahn-Hilliard limit (Eq. CH full): a gradient flow with mobility Mr phi_g (1 - phi_g)."""
    phi_g, nu_g = u
    q, w = v
    Pg = ufl.variable(phi_g)
    Gg = ufl.variable(ufl.grad(phi_g))
    s = rigid_state(Pg, 1 - Pg, Gg, -Gg)
    f = energy.psi(s, p, terms)
    mobility = p["Mr"] * phi_g * (1 - phi_g)
    residual = u_t[0] * q * lumped(q) + mobility * ufl.inner(ufl.grad(nu_g), ufl.grad(q)) * dxg(q) \
        + nu_g * w * lumped(w) - weak_derivative(f, Pg, Gg, w)
    f_local = energy.psi(rigid_state(Pg, 1 - Pg, 0, 0), p, terms)
    return Forms(residual=residual, energy=discrete_energy(f, f_local, q),
                 totals={"gas": phi_g * ufl.dx},
                 outputs={"phi_g": phi_g, "phi_l": 1 - phi_g, "nu_g": nu_g},
                 positive={"phi_g": phi_g, "phi_l": 1 - phi_g})


def initial(p, init, eta):
    mean = init["phi_g"]
    return {"phi_g": lambda x: mean + eta(x)}


def metrics(snap, scene):
    """Gas-rich domains: connected regions with phi_g > metrics.threshold."""
    return {"domains": count_regions(snap, "phi_g", scene.metrics["threshold"]),
            **extrema(snap, ("phi_g",))}


MODEL = Model(
    name="gas-liquid", fields=("phi_g", "nu_g"), algebraic=("nu_g",),
    terms=("mix", "interface"), parameters=("Mr", "chi_gl", "Gamma1", "Gamma2", "Gamma3"),
    build=build, initial=initial, metrics=metrics, dims=(1, 2, 3), periodic_only=True,
    splits={"phi_g": ("phi_g",), "nu_g": ("nu_g",)},
    fieldsplit_options=schur_on_potential("phi_g", "nu_g"), columns=("domains", "phi_g_min", "phi_g_max"),
    compared_fields=("phi_g",), compared_metrics=(("domains", "count"), ("phi_g_max", "absolute")))
