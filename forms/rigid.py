"""Rigid-medium kinematics (any dimension): no solid deformation, F = I, J = 1.

The state of a model whose solid (if any) does not move: the fluid fractions and their
Eulerian gradients, which may be vectors of any length (the energy uses only their dot
products)."""
from __future__ import annotations

import ufl

from forms import energy


def rigid_state(phi_g, phi_l, grad_g, grad_l) -> energy.State:
    """phi_g, phi_l and their gradients (0 for a phase the model does not have); no solid."""
    return energy.State(phi_g=phi_g, phi_l=phi_l, phi_s=0, grad_phi_g=grad_g, grad_phi_l=grad_l,
                        F=ufl.Identity(3), stretches=(1, 1, 1), d=0, grad0_d=0)
