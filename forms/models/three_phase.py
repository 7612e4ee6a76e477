"""Three phases in 1D: gas fraction, porosity, exchange potentials and damage
(Eqs. PhiGND, PhiND, d ND with stressND and KortewegND), uniaxial kinematics."""
from __future__ import annotations

import dataclasses

import numpy as np
import ufl

from analysis.snapshot import extrema, run_widths, runs
from forms import energy
from forms.gradient_flow import (discrete_energy, dxg, exchange_potentials, flux_potentials, lumped, printed_Pi_l_correction,
                                 relative_fluxes, weak_derivative)
from forms.models.base import Forms, Model
from forms.uniaxial import effective_stress, uniaxial_state

grad, inner = ufl.grad, ufl.inner


def local_damage(Pg, Pl, p, terms):
    """The damage eliminated at the current uniaxial stretch (energy.local_damage)."""
    solid = [t for t in terms if t in ("elastic", "damage")]
    return energy.local_damage(lambda D0: energy.psi(uniaxial_state(Pg, Pl, 0, 0, D0, 0, p, solid=True), p, solid))


def build(u, u_t, v, p, terms, potentials="derived"):
    """d an unknown (model three-phase) or, with four unknowns, eliminated (three-phase-local)."""
    local = len(u) == 4
    phi_g, phi, nu_g, nu_l = u[:4]
    q, r, vg, vl = v[:4]
    Pg, Pl = ufl.variable(phi_g), ufl.variable(phi - phi_g)
    Gg, Gl = ufl.variable(grad(phi_g)), ufl.variable(grad(phi) - grad(phi_g))
    if local:
        d = D = local_damage(Pg, Pl, p, terms)
        Gd = 0
    else:
        d, e = u[4], v[4]
        D, Gd = ufl.variable(d), ufl.variable(grad(d))
    s = uniaxial_state(Pg, Pl, Gg, Gl, D, Gd, p, solid=True)
    f = energy.psi(s, p, terms) / s.J
    phi_l = phi - phi_g
    dmu_g, dmu_l = flux_potentials(phi_g, phi_l, grad(nu_g), grad(nu_l))
    if potentials == "as-printed":
        dmu_l = dmu_l + grad(printed_Pi_l_correction(phi_g, phi_l, p))
    J_g, J_phi = relative_fluxes(phi_g, phi, dmu_g, dmu_l, p)
    Q0 = p["Q0"] if "Q0" in p else 0
    e_x = ufl.as_vector([1.0])   # the uniaxial direction of the imposed mixture flux
    residual = (u_t[0] * q + u_t[1] * r) * lumped(q) \
        - inner(Q0 * phi_g * e_x + J_g, grad(q)) * dxg(q) - inner(Q0 * phi * e_x + J_phi, grad(r)) * dxg(r) \
        + exchange_potentials(f, ((nu_g, nu_l), ((Pg, Gg), (Pl, Gl))), (vg, vl))
    if not local:
        residual += weak_derivative(f, D, Gd, e)
    phi_s = 1 - phi
    s0 = uniaxial_state(Pg, Pl, 0, 0, D, 0, p, solid=True)
    f_local = energy.psi(s0, p, terms) / s0.J
    return Forms(residual=residual, energy=discrete_energy(f, f_local, q),
                 totals={"gas": phi_g * ufl.dx, "solid": phi_s * ufl.dx},
                 outputs={"phi_g": phi_g, "phi": phi, "phi_l": phi_l, "phi_s": phi_s, "d": d,
                          "sigma_xx": effective_stress(phi, d, p), "nu_g": nu_g, "nu_l": nu_l},
                 positive={"phi_g": phi_g, "phi_l": phi_l, "phi_s": phi_s})


def initial(p, init, eta):
    """Section "Numerical Simulations": slightly precompressed, phi_g = S0 phi0 + eta."""
    mean = p["S0"] * p["phi0"]
    return {"phi_g": lambda x: mean + eta(x), "phi": p["phi0"] - abs(p["phi_star"])}


def metrics(snap, scene):
    """Cavities (periodic connected regions with phi_s < threshold), their widths and spacing,
    the solid fraction of the compressed packing (median phi_s where phi_s >= threshold), extrema."""
    x, phi_s = snap.profile("phi_s")
    periodic = snap.periodic[0]
    x0, x1 = snap.domain[0]
    cav = phi_s < scene.metrics["threshold"]
    widths = run_widths(x, cav, x1 - x0, periodic)
    packing = phi_s[~cav]
    r = runs(cav, periodic)
    centres = sorted(((s0 + ((e - s0) % x.size or x.size) / 2) % x.size) * (x1 - x0) / x.size + x0 for s0, e in r)
    if len(centres) > 1:
        gaps = np.diff(centres + [centres[0] + (x1 - x0)]) if periodic else np.diff(centres)
        spacing = float(np.mean(gaps))
    else:
        spacing = float(x1 - x0) if centres else 0.0
    out = {"cavities": len(widths), "cavity_widths": widths,
           "cavity_width_mean": float(np.mean(widths)) if widths else 0.0,
           "cavity_spacing_mean": spacing,
           "packing_phi_s": float(np.median(packing)) if packing.size else float("nan")}
    out.update(extrema(snap, ("phi_g", "phi_s", "d", "sigma_xx")))
    return out


PARAMETERS = ("phi0", "phi_star", "S0", "Theta", "Mr", "D", "varsigma", "chi_gl", "chi_gs",
              "Gamma1", "Gamma2", "Gamma3", "kappa_c", "Lambda_d")

#: solver.linear = "fieldsplit": multiplicative, transport (fractions and potentials) by LU, then
#: damage by Jacobi (its block is diagonal: lumped)
FIELDSPLIT = {"pc_fieldsplit_type": "multiplicative",
              "fieldsplit_transport_ksp_type": "preonly", "fieldsplit_transport_pc_type": "lu",
              "fieldsplit_damage_ksp_type": "preonly", "fieldsplit_damage_pc_type": "jacobi"}

#: the damage as a field, Eq. d ND with its gradient term (kappa_c Lambda_d)
MODEL = Model(
    name="three-phase", fields=("phi_g", "phi", "nu_g", "nu_l", "d"), algebraic=("nu_g", "nu_l", "d"),
    terms=("mix", "elastic", "damage", "interface"), parameters=PARAMETERS,
    build=build, initial=initial, metrics=metrics, dims=(1,), periodic_only=True,
    potentials=("derived", "as-printed"),
    splits={"transport": ("phi_g", "phi", "nu_g", "nu_l"), "damage": ("d",)}, bounds={"d": (0.0, 1.0)}, fieldsplit_options=FIELDSPLIT,
    columns=("cavities", "cavity_width_mean", "packing_phi_s", "phi_g_max", "d_max"),
    compared_fields=("phi_g", "phi_s"),
    compared_metrics=(("cavities", "count"), ("cavity_width_mean", "relative"), ("packing_phi_s", "absolute")),
    analyses=("lsa", "cavity-size"))

#: the damage eliminated (local_damage): four unknowns, no Lambda_d. A scene that does not need the
#: damage gradient (its length below the mesh size) models only what it needs (issue 13)
MODEL_LOCAL = dataclasses.replace(
    MODEL, name="three-phase-local", fields=MODEL.fields[:4], algebraic=("nu_g", "nu_l"),
    parameters=tuple(k for k in PARAMETERS if k != "Lambda_d"), splits=None, bounds={},
    fieldsplit_options={}, analyses=())
