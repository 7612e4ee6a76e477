"""Eulerian kinematics of the skeleton in any dimension (section Kinematics, Eq. F in u).

The solid's Eulerian displacement u_s(x, t) = x - X(x, t) is an unknown on the fixed mesh;
F = (I - grad u_s)^-1, J = det F. The solid is incompressible (Eq. Incompressibility), so the
porosity the deformation leaves is phi = 1 - (1 - phi0) det(I - grad u_s). A change du of u_s
moves the solid by F du, so the solid velocity is v_s = F du_s/dt (the material derivative of X
vanishes); the models test their equilibrium with the changes du of the discrete u_s, so that
du = du_s/dt is a test function and the discrete energy law is exact (tests/test_energy_law.py).

On an n-dimensional mesh (n < 3) the skeleton is in plane strain: F is embedded in 3 x 3
with unit out-of-plane stretches, which add nothing to the neo-Hookean energy (h(1) = 0).
"""
from __future__ import annotations

import ufl

from forms import energy


def embed_matrix(A):
    """An n x n tensor as the upper-left block of a 3 x 3 one with 1 on the rest of the diagonal."""
    n = ufl.shape(A)[0]
    return ufl.as_matrix([[A[i, j] if i < n and j < n else (1.0 if i == j else 0.0) for j in range(3)]
                          for i in range(3)])


def embed_vector(a):
    n = ufl.shape(a)[0]
    return ufl.as_vector([a[i] if i < n else 0.0 for i in range(3)])


def inverse_gradient(G):
    """F^-1 = I - grad u_s, with G = grad u_s (n x n)."""
    return ufl.Identity(ufl.shape(G)[0]) - G


def deformation(G):
    """F = (I - grad u_s)^-1 (Eq. F in u)."""
    return ufl.inv(inverse_gradient(G))


def porosity(G, p):
    """phi = 1 - (1 - phi0) det(I - grad u_s): the incompressible solid's share is its reference
    fraction 1 - phi0 divided by J (Eq. Incompressibility)."""
    return 1 - (1 - p["phi0"]) * ufl.det(inverse_gradient(G))


def solid_velocity(G, du_dt):
    """v_s = F du_s/dt."""
    return deformation(G) * du_dt


def state(phi_l, grad_l, G, d, grad_d, phi_g=0, grad_g=0) -> energy.State:
    """The tensor-form state of the mixture: liquid fraction phi_l, gas fraction phi_g (0: a
    liquid-solid mixture, phi_l the porosity), F from G = grad u_s, grad0 d = F^T grad d (the
    Lagrangian gradient)."""
    F = deformation(G)
    zero = ufl.zero((3,))
    return energy.State(phi_g=phi_g, phi_l=phi_l, phi_s=1 - phi_l - phi_g,
                        grad_phi_g=zero if _is_number(grad_g) else embed_vector(grad_g),
                        grad_phi_l=embed_vector(grad_l), F=embed_matrix(F), stretches=None,
                        d=d, grad0_d=embed_vector(F.T * grad_d) if not _is_number(grad_d) else zero,
                        C=F.T * F)


def _is_number(a) -> bool:
    return isinstance(a, (int, float))
