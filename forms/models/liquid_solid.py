"""Liquid-solid in 1D: porosity, liquid exchange potential and damage under an imposed flux Q0
(section "Liquid-Solid System", Eq. LSCase, d ND), uniaxial kinematics."""
from __future__ import annotations

import functools

import numpy as np
import ufl

from analysis.snapshot import extrema
from forms import energy
from forms.gradient_flow import (darcy_fluxes, discrete_energy, dxg, exchange_potentials, flux_potentials, lumped,
                                 weak_derivative)
from forms.models.base import Forms, Model
from forms.uniaxial import effective_stress, uniaxial_state

grad, inner = ufl.grad, ufl.inner


def build(u, u_t, v, p, terms):
    """The relative liquid flux w_l = Q0 at both ends enters as the natural flux condition: the
    total flux Q0 phi + (1 - phi) w_l equals Q0 there, so the boundary term is
    Q0 [r]_0^1 = integral of Q0 r_x."""
    phi, nu_l, d = u
    r, vl, e = v
    Pl, Gl = ufl.variable(phi), ufl.variable(grad(phi))
    D, Gd = ufl.variable(d), ufl.variable(grad(d))
    s = uniaxial_state(0, Pl, 0, Gl, D, Gd, p, solid=True)
    f = energy.psi(s, p, terms) / s.J
    _, dmu_l = flux_potentials(0, phi, 0, grad(nu_l))
    _, w_l = darcy_fluxes(0, phi, 0, dmu_l, p)
    Q0 = p["Q0"]
    e_x = ufl.as_vector([1.0])
    residual = u_t[0] * r * lumped(r) - inner((Q0 * phi - Q0) * e_x + (1 - phi) * w_l, grad(r)) * dxg(r) \
        + exchange_potentials(f, ((nu_l,), ((Pl, Gl),)), (vl,)) \
        + weak_derivative(f, D, Gd, e)
    s0 = uniaxial_state(0, Pl, 0, 0, D, 0, p, solid=True)
    f_local = energy.psi(s0, p, terms) / s0.J
    return Forms(residual=residual, energy=discrete_energy(f, f_local, r),
                 totals={"solid": (1 - phi) * ufl.dx},
                 outputs={"phi": phi, "phi_s": 1 - phi, "d": d, "sigma_xx": effective_stress(phi, d, p),
                          "nu_l": nu_l},
                 positive={"phi_l": phi, "phi_s": 1 - phi})


def initial(p, init, eta):
    """Section "Liquid-Solid System": the relaxed packing."""
    return {"phi": p["phi0"]}


@functools.lru_cache(maxsize=8)
def _reference(items):
    """The steady sharp-interface solution for these parameters, or None without flow (Q0 = 0)
    or when no steady sharp-interface state exists."""
    from analysis import sharp_interface as si   # imports dolfinx: not before PETSc has its options
    p = dict(items)
    if not p.get("Q0", 0) > 0:
        return None
    try:
        return si.quadrature(p)
    except ValueError:
        return None


def metrics(snap, scene):
    """Edge of the packing delta (first x where phi_s reaches half its relaxed value 1 - phi0),
    the porosity at the outlet phi(1) and the RMS difference to the sharp-interface solution."""
    x, phi = snap.profile("phi")
    phi0 = scene.parameters["phi0"]
    phi_s = 1 - phi
    half = 0.5 * (1 - phi0)
    i = int(np.argmax(phi_s >= half))
    if phi_s[i] < half:
        delta = None   # the packing has no edge (no node reaches half the relaxed solid fraction)
    elif i == 0:
        delta = float(x[0])
    else:  # linear interpolation between the nodes around the crossing
        delta = float(x[i - 1] + (half - phi_s[i - 1]) * (x[i] - x[i - 1]) / (phi_s[i] - phi_s[i - 1]))
    out = {"delta": delta, "phi_at_1": float(phi[-1])}
    ref = _reference(tuple(sorted(scene.parameters.items())))
    if ref is not None:
        from analysis import sharp_interface as si
        out["rms_sharp_interface"] = si.rms_difference(x, phi, ref)
    out.update(extrema(snap, ("phi", "d", "sigma_xx")))
    return out


#: solver.linear = "fieldsplit": multiplicative, transport (fractions and potentials) by LU, then
#: damage by Jacobi (its block is diagonal: lumped)
FIELDSPLIT = {"pc_fieldsplit_type": "multiplicative",
              "fieldsplit_transport_ksp_type": "preonly", "fieldsplit_transport_pc_type": "lu",
              "fieldsplit_damage_ksp_type": "preonly", "fieldsplit_damage_pc_type": "jacobi"}

MODEL = Model(
    name="liquid-solid", fields=("phi", "nu_l", "d"), algebraic=("nu_l", "d"),
    terms=("elastic", "damage", "interface"),
    parameters=("phi0", "Theta", "D", "varsigma", "Gamma2", "kappa_c", "Lambda_d", "Q0"),
    build=build, initial=initial, metrics=metrics, dims=(1,),
    splits={"transport": ("phi", "nu_l"), "damage": ("d",)}, bounds={"d": (0.0, 1.0)}, fieldsplit_options=FIELDSPLIT,
    columns=("delta", "phi_at_1", "rms_sharp_interface", "d_max"), ensemble_figure="compaction")
