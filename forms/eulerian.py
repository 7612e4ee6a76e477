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

import dataclasses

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


@dataclasses.dataclass(frozen=True)
class Skeleton:
    """The skeleton's terms of a model's residual (integrands of the nodal rule), for a change
    zeta of u_s as the equilibrium's test and q as the continuity equation's."""

    porosity: object        # g = 1 - (1 - phi0) det(I - grad u_s), the constraint's
    zeta_s: object          # the solid's motion under zeta: F zeta
    v_s: object             # the solid velocity F du_s/dt
    equilibrium: object     # nu_l dg[zeta] + df/dgrad(u_s) : grad zeta + zeta_s . grad mu_l
    continuity: object      # (v_s + w) . grad q: div(v_s + w) = 0 tested with -q, by parts


def skeleton(f, G, p, zeta, du_dt, nu_l, mu_l, w, q) -> Skeleton:
    """The equilibrium and the continuity equation (Eqs. momentumconservation, Q equation) with
    the discrete energy law exact: the equilibrium is tested with the changes zeta of the
    discrete u_s (du = du_s/dt is one), and the pressure mu_l enters both through one bilinear
    form, b(q, v) = integral v . grad q (tests/test_energy_law.py). f: the free energy per
    current volume as a function of the ufl.variable G = grad u_s (+ the base state's); w: the
    fluxes relative to the solid."""
    g = porosity(G, p)
    zeta_s, v_s = solid_velocity(G, zeta), solid_velocity(G, du_dt)
    dG = ufl.grad(zeta)
    return Skeleton(g, zeta_s, v_s,
                    nu_l * ufl.inner(ufl.diff(g, G), dG) + ufl.inner(ufl.diff(f, G), dG)
                    + ufl.inner(zeta_s, ufl.grad(mu_l)),
                    ufl.inner(v_s + w, ufl.grad(q)))


def moving_face(sk: Skeleton, mu_l, q, n):
    """The same pair on a face the solid crosses (free or plate, not drained): the continuity's
    solid flux v_s . n q and the pressure's mu_l zeta_s . n (so that the traction that vanishes
    on a free face is the total one)."""
    return ufl.inner(sk.v_s, n) * q + mu_l * ufl.inner(sk.zeta_s, n)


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
