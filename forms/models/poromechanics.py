"""Liquid-solid poromechanics with damage in 1D, 2D and 3D: the deforming skeleton on a fixed
Eulerian mesh (section "Liquid-Solid System" in tensor form; appendix Model Summary).

Unknowns: the solid's Eulerian displacement u_s (vector), the porosity phi, its exchange
potential nu_l = delta E/delta phi at fixed deformation, the damage d (all four on the same
nodes, degree mesh.degree + 1), and the liquid's chemical potential mu_l = p + Psi_l (the
pressure of the no-void constraint plus the capillary potential; degree mesh.degree). The
scenes use mesh.degree = 2: with u_s in Q2 the fourth-order term is inconsistent (docs/model.md).
E = integral of f dx, f = psi/J the free energy per current volume.

The equations are the stationarity conditions of the Rayleighian (Onsager) of the gradient flow
    dE/dt [v_s] + integral |w_l|^2/(2 phi) - integral mu_l div(v_s + w_l)
over the solid velocity v_s and the relative liquid flux w_l, with the kinematics of forms.eulerian:
  constraint   phi = 1 - (1 - phi0) det(I - grad u_s)                 (Eq. Incompressibility)
  potential    nu_l = df/dphi - div df/dgrad(phi)                     (Eq. Capillary definition)
  equilibrium  nu_l dphi[du] + df/dgrad(u_s) : grad du + zeta.grad mu_l = 0 for every change du
               of u_s, the solid moving by zeta = F du (Eqs. momentumconservation, Stress
               decomposition: the Korteweg stress comes out of the nu_l term, the effective
               stress out of the second)
  continuity   div(v_s + w_l) = 0, v_s = F du_s/dt, w_l = -phi grad mu_l   (Eqs. Q equation, Darcy-like),
               tested as -(v_s + w_l).grad q
so that dE/dt = -integral phi |grad mu_l|^2 + boundary work, exactly in the discrete forms too
(forms.eulerian.skeleton, forms.models.three_phase_poromechanics; tests/test_energy_law.py).
The solid's mass balance holds through the constraint.

Damage d is a field as in 1D (Eq. d elliptic: delta E/delta d = 0, nodal rule) but its Newton
steps are not projected into [0, 1]: projecting d alone breaks the coupled (u_s, d) Newton
direction (1D compaction, 200 cells: Newton stagnates at a fixed residual and the run fails at
t = 3.2e-3; unprojected it completes, d_max = 1.0003, harmless as g(d) is even about 1). Eliminating it as the local minimiser of f (f is quadratic in d when
its gradient term is dropped: d = 4(1 - Theta) W+/(4(1 - Theta) W+ + kappa_c)) was measured
on the 1D compaction (200 cells, Gamma2 = 1e-3): Newton stagnates at residuals 1e-8 where
the damage switches on (the eliminated energy softens within W+ ~ kappa_c = 1e-8) and the run
fails at t = 1.9e-3 with every line search; with d a field it runs to steady state.

Boundaries: each face has a skeleton kind and a liquid kind (the scene's [boundary] table;
periodic directions have no faces). Skeleton: "fixed" (u_s = 0), "rollers" (u_s.n = 0, no
shear traction), "free" (no traction) or "plate" (a rigid, frictionless plate: u_s.n one
unknown along the face, pressed with the mean normal stress `load`, which rises linearly from
0 over the time `ramp` so that the packing starts at rest in equilibrium). Liquid: "sealed"
(w_l.n = 0), "drained" (mu_l = 0) or "inflow" (w_l.n = -Q0 where the face's tangential
coordinate, y on left/right and x on the others, is within inlet_width/2 of inlet_y; the whole
face in 1D; sealed elsewhere). The defaults are the compaction of Fig. FDD (flow along x):
inflow and fixed on the left, drained and fixed on the right, rollers and sealed elsewhere.
The mesh is Eulerian: on a free or plate face the solid crosses the fixed boundary (u_s.n != 0),
exact to first order in the strain only (the small-strain problems, e.g. Mandel's); there the
continuity equation's boundary term is the solid's own flux v_s.n, so that the liquid's flux
relative to the solid is what the liquid kind sets, and the equilibrium's is the pressure's
mu_l zeta.n (the same bilinear form), so that the traction that vanishes on a free face is the
total one.
"""
from __future__ import annotations

import ufl

from engine.mesh import TAGS
from forms import energy, eulerian
from forms.gradient_flow import darcy_fluxes, exchange_potentials, lumped, weak_derivative
from forms.models.base import Forms, Model

grad, inner = ufl.grad, ufl.inner


def build(u, u_t, v, p, terms, ds, boundary):
    us, phi, nu_l, mu_l, d = u
    zeta, r, s, q, e = v
    domain = ufl.domain.extract_unique_domain(phi)
    G = ufl.variable(grad(us))
    Pl, Gl = ufl.variable(phi), ufl.variable(grad(phi))
    D, Gd = ufl.variable(d), ufl.variable(grad(d))
    st = eulerian.state(Pl, Gl, G, D, Gd)
    f = energy.psi(st, p, terms) / st.J

    dxn = lumped(zeta)

    drained = p.get("drained", 1.0)           # 0: the undrained start (engine)
    w_l = drained * darcy_fluxes(0, phi, 0, grad(mu_l), p)[1]
    sk = eulerian.skeleton(f, G, p, zeta, u_t[0], nu_l, mu_l, w_l, q)
    e_x = ufl.unit_vector(0, ufl.shape(us)[0])
    residual = (phi - sk.porosity) * r * dxn \
        + exchange_potentials(f, ((nu_l,), ((Pl, Gl),)), (s,), dxn) \
        + (sk.equilibrium + sk.continuity) * dxn + weak_derivative(f, D, Gd, e, dxn)
    n = ufl.FacetNormal(domain)
    for face, b in boundary.items():
        where = ds(TAGS[face])
        if b["liquid"] == "inflow":
            residual += drained * p["Q0"] * inlet(domain, p, face) * q * where
        if b["skeleton"] in ("free", "plate") and b["liquid"] != "drained":
            residual -= eulerian.moving_face(sk, mu_l, q, n) * where
        if b["skeleton"] == "plate" and b["load"] != 0:
            residual += plate_load(b, p["t"]) * inner(sk.zeta_s, n) * where
    x = ufl.SpatialCoordinate(domain)
    J = (1 - p["phi0"]) / (1 - phi)      # = det F by the constraint; continuous, unlike det F itself
    outputs = {"phi": phi, "phi_s": 1 - phi, "d": d, "J": J, "mu_l": mu_l,
               "w_l_x": inner(w_l, e_x)}
    for i in range(ufl.shape(us)[0]):     # the solid's reference coordinates: deformed grid lines
        outputs[f"X_{i}"] = x[i] - us[i]
    return Forms(residual=residual, energy=f * dxn,
                 totals={"solid": (1 - phi) * dxn, "liquid": phi * dxn},
                 outputs=outputs,
                 positive={"phi_l": phi, "phi_s": 1 - phi, "det_F_inv": ufl.det(eulerian.inverse_gradient(G))})


def inlet(domain, p, face):
    """1 on the inlet of an inflow face (its tangential coordinate, y on left/right and x on the
    others, within inlet_width/2 of inlet_y), 0 elsewhere; the whole face in 1D."""
    x = ufl.SpatialCoordinate(domain)
    if ufl.shape(x)[0] == 1:
        return 1.0
    along = x[1] if face in ("left", "right") else x[0]
    return ufl.conditional(ufl.le(abs(along - p["inlet_y"]), p["inlet_width"] / 2), 1.0, 0.0)


def plate_load(b, t):
    """The plate's mean normal stress (compressive > 0) at time t: load min(1, t/ramp)."""
    if b["ramp"] == 0:
        return b["load"]
    return b["load"] * ufl.min_value(1.0, t / b["ramp"])


def check_boundary(faces, dim, periodic, p):
    """What makes a [boundary] table unusable, or None."""
    from engine.mesh import FACES
    if not any(b["liquid"] == "drained" for b in faces.values()):
        return ("no face is drained (liquid = \"drained\"): the liquid is incompressible and its "
                "pressure would be defined only up to a constant")
    for a in range(dim):
        if not any(b["skeleton"] == "fixed" or (b["skeleton"] in ("rollers", "plate") and FACES[f][0] == a)
                   for f, b in faces.items()):
            return (f"nothing holds the skeleton along direction {a}: fix a face (skeleton = \"fixed\") "
                    "or put rollers on a face normal to it")
    for f, b in faces.items():
        if b["skeleton"] != "plate":
            if b["load"] != 0 or b["ramp"] != 0:
                return f"boundary.{f}: load and ramp belong to a plate (skeleton = \"plate\")"
            continue
        if any(periodic):
            return f"boundary.{f}: a plate needs a mesh without periodic directions"
        if b["load"] != 0 and b["ramp"] == 0:
            return (f"boundary.{f}: a load applied at once cannot start from rest (the equilibrium is "
                    "algebraic in u_s): set ramp > 0, the time over which the load rises")
        a = FACES[f][0]
        for g, c in faces.items():
            if FACES[g][0] != a and c["skeleton"] == "fixed":
                return (f"boundary.{g}: a fixed face next to the plate on {f} would pin the plate "
                        "(use rollers)")
    return None


def initial(p, init, eta):
    """A relaxed, undamaged packing at rest: u_s = 0, phi = phi0."""
    return {"phi": p["phi0"]}


def metrics(snap, scene):
    """The 1D compaction metrics on the profile along x (averaged over the other directions)."""
    from forms.models import liquid_solid
    return liquid_solid.metrics(snap, scene)


#: solver.linear = "fieldsplit": a Schur complement of the mechanics block (u_s, one GAMG V-cycle
#: with the rigid-body near-nullspace) against the rest (phi, nu_l, mu_l, d; the Schur
#: complement preconditioned by its diagonal-mass approximation, LU). Measured (inlet-2d, 8 x 8
#: Q3, to t = 0.005): 101 GMRES per Newton iteration (LU on mech: 66); a multiplicative split
#: over mech / transport / damage does not converge in 200 (bench/poromech_solvers.py, README)
FIELDSPLIT = {"pc_fieldsplit_type": "schur", "pc_fieldsplit_schur_fact_type": "full",
              "pc_fieldsplit_schur_precondition": "selfp",
              "fieldsplit_mech_ksp_type": "preonly", "fieldsplit_mech_pc_type": "gamg",
              "fieldsplit_transport_ksp_type": "preonly", "fieldsplit_transport_pc_type": "lu"}

MODEL = Model(
    name="poromechanics", fields=("u_s", "phi", "nu_l", "mu_l", "d"), algebraic=("phi", "nu_l", "mu_l", "d"),
    terms=("elastic", "damage", "interface"),
    parameters=("phi0", "Theta", "D", "varsigma", "Gamma2", "kappa_c", "Lambda_d", "Q0",
                "inlet_y", "inlet_width"),
    build=build, initial=initial, metrics=metrics, dims=(1, 2, 3),
    splits={"mech": ("u_s",), "transport": ("phi", "nu_l", "mu_l", "d")},
    fieldsplit_options=FIELDSPLIT,
    columns=("delta", "phi_at_1", "rms_sharp_interface", "d_max"), 
    elements={"u_s": ("vector", 1), "phi": ("scalar", 1), "nu_l": ("scalar", 1), "d": ("scalar", 1)},
    boundary_kinds={"skeleton": {"fixed": (("fix", "u_s", None),), "rollers": (("fix", "u_s", "normal"),),
                                 "free": (), "plate": (("tie", "u_s", "normal"),)},
                    "liquid": {"sealed": (), "drained": (("fix", "mu_l", None),), "inflow": ()}},
    boundary_defaults={"left": {"skeleton": "fixed", "liquid": "inflow"},
                       "right": {"skeleton": "fixed", "liquid": "drained"},
                       "*": {"skeleton": "rollers", "liquid": "sealed"}},
    boundary_values={"load": (0.0, None, "plate: mean compressive normal stress"),
                     "ramp": (0.0, (lambda v: v >= 0, ">= 0"), "plate: time over which the load rises from 0")},
    boundary_check=check_boundary, boundary=True, undrained_start=True, safe_step=True, consistent_degree=2)
