"""The gradient-flow structure shared by every model, in any dimension (grad/div only).

Each model is E = integral of f dx with f the free energy per unit current volume; the
exchange potentials nu_a = delta E/delta phi_a are unknowns of the mixed system, obtained from
f with ufl.diff (weak_derivative); mechanical equilibrium turns them into the flux-driving
potentials (flux_potentials) and the Darcy-like fluxes follow (relative_fluxes).

Quadrature: terms tested with v itself use `lumped(v)` (Gauss-Lobatto points at the nodes of
tensor-product cells, the vertex rule on simplices: a diagonal mass, nodal values decide the
bounds); terms tested with grad v use `dxg(v)`, one fixed Gauss rule for the residual and its
Jacobian.
"""
from __future__ import annotations

import ufl

_TENSOR_CELLS = ("interval", "quadrilateral", "hexahedron")


def _degree(v) -> int:
    """Polynomial degree of a test function, or of the sub-element a component of a mixed test
    function belongs to (the mixed element's degree is its highest sub-element's)."""
    first = v.ufl_operands[0] if isinstance(v, ufl.classes.ListTensor) else v
    if isinstance(first, ufl.classes.Indexed):
        arg, index = first.ufl_operands
        subs = getattr(arg.ufl_element(), "sub_elements", None)
        if isinstance(arg, ufl.classes.Argument) and subs and len(index) == 1:
            flat = int(index[0])
            for sub in subs:
                if flat < sub.reference_value_size:
                    return max(1, sub.embedded_superdegree)
                flat -= sub.reference_value_size
    return max(1, ufl.algorithms.estimate_total_polynomial_degree(v))


def _cellname(v) -> str:
    return ufl.domain.extract_unique_domain(v).ufl_cell().cellname()


def lumped(v):
    """Measure of the terms tested with v itself (not grad v): the nodal (lumped) rule of v's
    GLL-node Lagrange element, so that nodal values decide them (a discrete maximum principle
    for the damage, the logarithms evaluated only at the nodes, where the solver checks the
    bounds). Degree 1: the vertex rule on any cell."""
    k, cell = _degree(v), _cellname(v)
    if cell in _TENSOR_CELLS:
        return ufl.dx(metadata={"quadrature_rule": "GLL", "quadrature_degree": 2 * k - 1})
    if k == 1:
        return ufl.dx(metadata={"quadrature_rule": "vertex", "quadrature_degree": 1})
    raise ValueError(f"lumped (nodal) quadrature of degree {k} on {cell} cells does not exist; "
                     "use degree 1 or quadrilateral/hexahedral cells")


def dxg(v):
    """Measure of the terms tested with grad v: a fixed Gauss rule (k + 1 points per direction
    for degree k), the same for the residual and its Jacobian, so that Newton sees the exact
    derivative of what it solves."""
    return ufl.dx(metadata={"quadrature_degree": 2 * _degree(v)})


def weak_derivative(f, var, grad_var, v, dx=None):
    """Weak form of delta(integral f dx)/delta var in direction v (var, grad_var: ufl.variable);
    dx: one measure for both parts instead of lumped(v) and dxg(v)."""
    return ufl.diff(f, var) * v * (dx or lumped(v)) + ufl.inner(ufl.diff(f, grad_var), ufl.grad(v)) * (dx or dxg(v))


def discrete_energy(f, f_local, v):
    """The free energy the discrete scheme dissipates: its local part f_local (f with every gradient
    set to zero) by the nodal rule, the rest (the gradient terms) by the Gauss rule, as in the
    weak forms. Integrating f with one rule instead is a different functional, which on coarse
    meshes can rise while the scheme's energy falls."""
    return f_local * lumped(v) + (f - f_local) * dxg(v)


def exchange_potentials(f, variables, tests, dx=None):
    """Weak forms nu_a v_a - delta E/delta phi_a [v_a] for (nu_a, (Pa, Ga), v_a) triples."""
    return sum(nu * v * (dx or lumped(v)) - weak_derivative(f, P, G, v, dx)
               for nu, (P, G), v in zip(*variables, tests))


def flux_potentials(phi_g, phi_l, grad_nu_g, grad_nu_l):
    """Gradients of the flux-driving potentials (Psi_a + sigma' + K) from mechanical equilibrium:
    grad mu_g = (1-phi_g) grad nu_g - phi_l grad nu_l, grad mu_l = -phi_g grad nu_g + (1-phi_l) grad nu_l.
    grad_nu_g = 0 for a scene without gas."""
    if isinstance(grad_nu_g, (int, float)) and grad_nu_g == 0:
        return -phi_l * grad_nu_l, (1 - phi_l) * grad_nu_l
    return (1 - phi_g) * grad_nu_g - phi_l * grad_nu_l, -phi_g * grad_nu_g + (1 - phi_l) * grad_nu_l


def darcy_fluxes(phi_g, phi_l, dmu_g, dmu_l, p):
    """The fluxes relative to the solid (Eq. Darcy-like): w_g = -Mr phi_g grad mu_g,
    w_l = -phi_l grad mu_l; without gas (phi_g the number 0) w_g = 0 and Mr need not exist."""
    w_g = 0 if isinstance(phi_g, (int, float)) and phi_g == 0 else -p["Mr"] * phi_g * dmu_g
    return w_g, -phi_l * dmu_l


def relative_fluxes(phi_g, phi, dmu_g, dmu_l, p):
    """Fluxes relative to the mixture of gas and of pore fluid (Eqs. Gas evolution, Porosity
    evolution) from the Darcy fluxes: J_g = (1 - phi_g) w_g - phi_g w_l, J_phi = (1 - phi)(w_g + w_l)."""
    w_g, w_l = darcy_fluxes(phi_g, phi - phi_g, dmu_g, dmu_l, p)
    return (1 - phi_g) * w_g - phi_g * w_l, (1 - phi) * (w_g + w_l)


def printed_Pi_l_correction(phi_g, phi_l, p):
    """Printed Pi_l minus the derived one (ERRATA item 1): -chi_gl phi_g phi_s."""
    return -p["chi_gl"] * phi_g * (1 - phi_g - phi_l)
