"""Uniaxial (1D) kinematics: the reduction of the tensor-form free energy on an interval.

F = diag(J, 1, 1) with J = (1 - phi0)/phi_s (Eq. Incompressibility), principal stretches
(J, 1, 1), Eulerian gradients (d/dx, 0, 0) and the Lagrangian damage gradient
grad0 d = F^T grad d = (J d_x, 0, 0) (ERRATA item 7). Gradients may be given as scalars
(d/dx) or as the 1-vectors ufl.grad gives on an interval.

A plane wave on a laterally pre-stretched base state (cavity-2d with lambda_lat != 1) is
uniaxial with fixed lateral stretches: parameters lambda_lat and lateral_dims (the number of
lateral directions that carry it: 1 in a plane-strain box, 2 in a 3D box) give
F = diag(J/lambda_lat^m, lambda_lat (m times), 1); both absent: the paper's F = diag(J, 1, 1).
"""
from __future__ import annotations

from typing import Mapping

import ufl

from forms import energy


def _x(a):
    """The x-component of a gradient given as a scalar or a 1-vector."""
    if isinstance(a, (int, float)):
        return a
    return a[0] if ufl.shape(a) == (1,) else a


def _vec(a):
    a = _x(a)
    if isinstance(a, (int, float)) and a == 0:
        return ufl.zero((3,))
    return ufl.as_vector([a, 0, 0])


def uniaxial_state(phi_g, phi_l, grad_g, grad_l, d, grad_d, p: Mapping, solid: bool) -> energy.State:
    """Substitute the uniaxial kinematics into the tensor-form state.

    phi_g, phi_l and their gradients may be the number 0 for a phase that the scene does not
    model; without solid (solid=False) F is the identity."""
    if solid:
        phi_s = 1 - phi_g - phi_l
        J = (1 - p["phi0"]) / phi_s
    else:
        phi_s, J = 0, 1
    stretches = _stretches(J, p)
    F = ufl.as_matrix([[stretches[i] if i == j else 0 for j in range(3)] for i in range(3)])
    return energy.State(phi_g=phi_g, phi_l=phi_l, phi_s=phi_s,
                        grad_phi_g=_vec(grad_g), grad_phi_l=_vec(grad_l),
                        F=F, stretches=stretches, d=d, grad0_d=_vec(stretches[0] * _x(grad_d)))


def _stretches(J, p: Mapping):
    """The principal stretches at the volume ratio J: (J, 1, 1), or with a lateral pre-stretch
    (J / lambda_lat^m, lambda_lat x m, 1 x (2 - m)), m = lateral_dims."""
    if "lambda_lat" not in p:
        return (J, 1, 1)
    lat, m = p["lambda_lat"], int(p.get("lateral_dims", 1))
    return (J / lat**m,) + (lat,) * m + (1,) * (2 - m)


def J_of(phi, p):
    """J = (1 - phi0)/(1 - phi) (Eq. Incompressibility)."""
    return (1 - p["phi0"]) / (1 - phi)


def effective_stress(phi, d, p: Mapping):
    """sigma'_xx = d psi_elastic / dF_xx at F = diag(J,1,1) (Eqs. Stress definition, stressND)."""
    Jv = ufl.variable(J_of(phi, p))
    F = ufl.as_matrix([[Jv, 0, 0], [0, 1, 0], [0, 0, 1]])
    s = energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=_vec(0), grad_phi_l=_vec(0),
                     F=F, stretches=(Jv, 1, 1), d=d, grad0_d=_vec(0))
    return ufl.diff(energy.psi_elastic(s, p), Jv)
