"""Gas, liquid and a deforming, damageable skeleton in 2D/3D on a fixed Eulerian mesh: the
cavity formation of the paper (section "Numerical Simulations", Fig. Cavity Formation) with
the solid's displacement a field, in a periodic box (appendix Model Summary in tensor form).

Unknowns: the periodic part u of the solid's Eulerian displacement u_s = E0 x + u (E0 the
mean displacement gradient of the compressed base state, below), the gas fraction phi_g, the
porosity phi, the exchange potentials nu_g = delta E/delta phi_g and nu_l = delta E/delta phi_l
(phi_l = phi - phi_g; the derivatives at fixed deformation, as in 1D), the liquid's chemical
potential mu_l = p + Psi_l (the multiplier of the no-void constraint) and the damage d; all on
the nodes of u's element but mu_l (one degree lower). E = integral of f dx, f = psi/J.

The equations are the stationarity conditions of the Rayleighian
    dE/dt + integral (|w_g|^2/(2 Mr phi_g) + |w_l|^2/(2 phi_l) + eta_s |sym grad v_s|^2/2)
          - integral mu_l div(v_s + w_g + w_l)
over v_s, the fluxes relative to the solid w_g, w_l and mu_l, with the kinematics of
forms.eulerian and the gas carried by the solid (d phi_g/dt = -div(phi_g v_s + w_g)):
  constraint   phi = 1 - (1 - phi0) det(I - grad u_s)                      (Eq. Incompressibility)
  potentials   nu_a = df/dphi_a - div df/dgrad(phi_a), a = g, l            (Eqs. Capillary definition)
  fluxes       w_g = -Mr phi_g grad mu_g, w_l = -phi_l grad mu_l,
               mu_g = nu_g - nu_l + mu_l                                  (Eq. Darcy-like)
  gas          d phi_g/dt + div(phi_g v_s + w_g) = 0                       (Eq. Gas evolution)
  equilibrium  phi_g zeta.grad(nu_g - nu_l) + nu_l dphi[du] + df/dgrad(u_s) : grad du
               + zeta.grad mu_l + eta_s sym grad v_s : sym grad zeta = 0
               for every change du of u_s, the solid moving by zeta = F du  (Eqs. momentumconservation)
  continuity   div(v_s + w_g + w_l) = 0, v_s = F du/dt, tested as -(v_s + w_g + w_l).grad q   (Eq. Q equation)
  damage       delta E/delta d = 0                                          (Eq. d elliptic)
so that dE/dt = -integral (Mr phi_g |grad mu_g|^2 + phi_l |grad mu_l|^2 + eta_s |sym grad v_s|^2).
The discrete forms keep this law exactly (forms.eulerian.skeleton; tests/test_energy_law.py): the
equilibrium is tested with the changes du of the discrete u_s (so du = du_s/dt is a test function: the discrete Rayleighian's
stationarity over the discrete rate) and the pressure enters it as zeta.grad mu_l, the continuity
equation's own bilinear form. Tested with the solid's motion zeta itself (F du/dt is no discrete
function) and with mu_l div zeta, the scheme created energy at the under-resolved tips of the 2D
cavities, where the runs crawled (docs/cavity-notes.md, "The energy law of the discrete scheme").
eta_s, a Kelvin-Voigt viscosity of the skeleton, is not in the paper (eta_s = 0 is its model): its
skeleton moves instantly, which the damaged box cannot follow (docs/model.md). With phi_g = 0 this
is the poromechanics model; in 1D its mu_g - mu_l = nu_g - nu_l is the 1D model's (Eqs. PhiGND,
PhiND: the potentials there come from eliminating mu_l with the uniaxial equilibrium).

Base state: the packing compressed uniaxially along x to the porosity phi0 - |phi_star| of the
1D scene, I - grad(E0 x) = diag((1 - phi0 + |phi_star|)/(1 - phi0), 1, 1): a perturbation along x
only is then the 1D problem (lateral stretches 1). Along another direction the base state is
not uniaxial and a plane wave sees other moduli.

The box is periodic: a uniform translation of everything and a constant added to mu_l change
nothing (the dissipation sees relative motion only), so u and mu_l need a frame (Model.pinned):
held at one node (solver.frame = "pin": the solid at that node does not move) or their means
held by a multiplier each (solver.frame = "mean", engine.problem.frame_terms: the mean
displacement does not change). The 1D model's frame is a zero mixture velocity; they differ by
a uniform drift.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import ufl

from analysis.snapshot import (extrema, identify_periodic, layer_width, nearest_neighbour_distances, region_shapes,
                               regions)
from forms import energy, eulerian
from forms.gradient_flow import darcy_fluxes, exchange_potentials, lumped, weak_derivative
from forms.models.base import Forms, Model

grad, inner = ufl.grad, ufl.inner


def mean_gradient(p, n):
    """E0: the displacement gradient of the base state (n x n), I - E0 = F0^-1 with
    det F0^-1 = (1 - phi0 + |phi_star|)/(1 - phi0) (the porosity phi0 - |phi_star|), the lateral
    principal stretches lambda_lat (1: uniaxial along x, the 1D model's state) and the stretch
    along x what the porosity leaves."""
    r = (1 - p["phi0"] + abs(p["phi_star"])) / (1 - p["phi0"])
    lat = p["lambda_lat"]
    inv = [r * lat ** (n - 1)] + [1 / lat] * (n - 1)      # the diagonal of F0^-1
    return ufl.as_matrix([[1 - inv[i] if i == j else 0.0 for j in range(n)] for i in range(n)])


def build(u, u_t, v, p, terms):
    """d an unknown (model three-phase-poromechanics) or, with six unknowns, eliminated
    (three-phase-poromechanics-local)."""
    local = len(u) == 6
    us, phi_g, phi, nu_g, nu_l, mu_l = u[:6]
    zeta, q, r, sg, sl, qq = v[:6]
    n = ufl.shape(us)[0]
    G = ufl.variable(mean_gradient(p, n) + grad(us))
    Pg, Gg = ufl.variable(phi_g), ufl.variable(grad(phi_g))
    Pl, Gl = ufl.variable(phi - phi_g), ufl.variable(grad(phi) - grad(phi_g))
    if local:
        # the minimiser at the current state, held fixed in the derivatives of f below: they are
        # the partial ones at fixed d, equal to the total ones where d minimises f
        solid = [t for t in terms if t in ("elastic", "damage")]
        G0 = mean_gradient(p, n) + grad(us)
        d = D = energy.local_damage(lambda D0: energy.psi(
            eulerian.state(phi - phi_g, ufl.zero((n,)), G0, D0, 0, phi_g=phi_g), p, solid))
        Gd = 0
    else:
        d, e = u[6], v[6]
        D, Gd = ufl.variable(d), ufl.variable(grad(d))
    st = eulerian.state(Pl, Gl, G, D, Gd, phi_g=Pg, grad_g=Gg)
    f = energy.psi(st, p, terms) / st.J
    dxn = lumped(zeta)

    phi_l = phi - phi_g
    drained = p.get("drained", 1.0)           # 0: the undrained start (engine)
    w_g, w_l = (drained * w for w in darcy_fluxes(phi_g, phi_l, grad(nu_g - nu_l + mu_l), grad(mu_l), p))
    sk = eulerian.skeleton(f, G, p, zeta, u_t[0], nu_l, mu_l, w_g + w_l, qq)
    zeta_s, v_s = sk.zeta_s, sk.v_s
    residual = (phi - sk.porosity) * r * dxn \
        + exchange_potentials(f, ((nu_g, nu_l), ((Pg, Gg), (Pl, Gl))), (sg, sl), dxn) \
        + (phi_g * inner(zeta_s, grad(nu_g - nu_l)) + sk.equilibrium
           + p["eta_s"] * inner(ufl.sym(grad(v_s)), ufl.sym(grad(zeta_s)))) * dxn \
        + (u_t[1] * q - inner(phi_g * v_s + w_g, grad(q))) * dxn \
        + sk.continuity * dxn
    if not local:
        residual += weak_derivative(f, D, Gd, e, dxn)
    x = ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(phi))
    J = (1 - p["phi0"]) / (1 - phi)
    outputs = {"phi_g": phi_g, "phi": phi, "phi_l": phi_l, "phi_s": 1 - phi, "d": d, "J": J,
               "mu_l": mu_l, "nu_g": nu_g, "nu_l": nu_l}
    u_full = mean_gradient(p, n) * x + us
    for i in range(n):                   # the solid's reference coordinates: deformed grid lines
        outputs[f"X_{i}"] = x[i] - u_full[i]
    return Forms(residual=residual, energy=f * dxn,
                 totals={"gas": phi_g * dxn, "solid": (1 - phi) * dxn},
                 outputs=outputs,
                 positive={"phi_g": phi_g, "phi_l": phi_l, "phi_s": 1 - phi,
                           "det_F_inv": ufl.det(eulerian.inverse_gradient(G))})


def initial(p, init, eta):
    """The compressed base state at rest (u = 0), phi_g = S0 phi0 + eta (the 1D scene's)."""
    mean = p["S0"] * p["phi0"]
    return {"phi_g": lambda x: mean + eta(x), "phi": p["phi0"] - abs(p["phi_star"])}


def metrics(snap, scene):
    """Cavities: the connected regions with phi_s < threshold (periodic images joined), their
    number, areas (node count times the node area of the uniform grid) and equivalent radii;
    the packing (median phi_s outside them); extrema. In 2D/3D also their shapes and arrangement
    (analysis.snapshot.region_shapes): per cavity the centroid and aspect ratio (None for a cavity
    spanning the periodic box), the number spanning it, and over the others the mean aspect
    ratio, circularity, thickness (the minor diameter of the moment ellipse) and
    nearest-neighbour centroid distance (minimum image; one cavity: the box length); 0.0 for a mean over no cavities.
    Over the cavities that are layers (a band spanning a 2D box, a slab in 3D) their mean width
    between the crossings of the threshold (analysis.snapshot.layer_width; None without a layer)."""
    phi_s = snap.values["phi_s"]
    cav = phi_s < scene.metrics["threshold"]
    regs = regions(snap, cav)
    lengths = [hi - lo for lo, hi in snap.domain]
    rep = identify_periodic(snap)                 # periodic images are one node
    node_area = float(np.prod(lengths)) / (int(rep.max()) + 1)
    areas = [np.unique(rep[nodes]).size * node_area for nodes in regs]
    dim = snap.dim
    radius = [(a / np.pi) ** 0.5 if dim == 2 else (3 * a / (4 * np.pi)) ** (1 / 3) for a in areas]
    packing = phi_s[~cav]
    out = {"cavities": len(areas), "cavity_areas": areas,
           "cavity_area_mean": float(np.mean(areas)) if areas else 0.0,
           "cavity_radius_mean": float(np.mean(radius)) if radius else 0.0,
           "packing_phi_s": float(np.median(packing)) if packing.size else float("nan")}
    if dim >= 2:                 # plain floats, ints and lists (summary.json)
        shapes = region_shapes(snap, regs)
        whole = [s for s in shapes if not s["spanning"]]
        nn = nearest_neighbour_distances([s["centroid"] for s in whole], snap.domain, snap.periodic)
        nn = nn[np.isfinite(nn)]
        layers = [w for w in (layer_width(snap, "phi_s", scene.metrics["threshold"], nodes, s["wraps"])
                              for nodes, s in zip(regs, shapes) if s["spanning"]) if np.isfinite(w)]
        out.update({
            "cavity_band_width_mean": float(np.mean(layers)) if layers else None,
            "cavity_aspect_mean": float(np.mean([s["aspect"] for s in whole])) if whole else 0.0,
            "cavity_circularity_mean": float(np.mean([s["circularity"] for s in whole])) if whole else 0.0,
            "cavity_thickness_mean": float(np.mean([s["thickness"] for s in whole])) if whole else 0.0,
            "cavity_spacing_mean": float(np.mean(nn)) if nn.size else 0.0,
            "cavity_spanning": len(shapes) - len(whole),
            "cavity_centroids": [None if s["spanning"] else [float(c) for c in s["centroid"]] for s in shapes],
            "cavity_aspects": [None if s["spanning"] else float(s["aspect"]) for s in shapes]})
    out.update(extrema(snap, ("phi_g", "phi_s", "d", "J")))
    return out


PARAMETERS = ("phi0", "phi_star", "S0", "Theta", "Mr", "D", "varsigma", "chi_gl", "chi_gs",
              "Gamma1", "Gamma2", "Gamma3", "kappa_c", "Lambda_d", "lambda_lat", "dilation_split", "dilation_band",
              "eta_s",
              "phi_s_floor", "floor_scale", "tie_scale")

MODEL = Model(
    name="three-phase-poromechanics", fields=("u_s", "phi_g", "phi", "nu_g", "nu_l", "mu_l", "d"),
    algebraic=("phi", "nu_g", "nu_l", "mu_l", "d"),
    terms=("mix", "elastic", "damage", "interface", "floor", "tie"), parameters=PARAMETERS,
    build=build, initial=initial, metrics=metrics, dims=(1, 2, 3), periodic_only=True,
    splits={"mech": ("u_s",), "transport": ("phi_g", "phi", "nu_g", "nu_l", "mu_l", "d")},
    columns=("cavities", "cavity_radius_mean", "cavity_spacing_mean", "packing_phi_s", "phi_g_max", "d_max"),
    elements={"u_s": ("vector", 1), "phi_g": ("scalar", 1), "phi": ("scalar", 1), "nu_g": ("scalar", 1),
              "nu_l": ("scalar", 1), "d": ("scalar", 1)},
    pinned=("u_s", "mu_l"), undrained_start=True, safe_step=True, consistent_degree=2,
    analyses=("lsa",),           # a plane wave on the base state (solver.lsa.base_parameters)
    # the algebraic re-solve at an output: MUMPS' threshold pivoting delays so many pivots on this
    # system that it runs out of working space (INFO(1) = -9 at every output of the 32 x 32 box);
    # without pivoting it converges in one Newton iteration (measured, session 15)
    algebraic_mumps={"cntl_1": 0.0})

#: the damage eliminated (energy.local_damage): six unknowns, no Lambda_d (the limit of the paper's
#: damage length 1e-8, l_d = 1e-4, far below the box's node spacing 1.3e-3)
MODEL_LOCAL = dataclasses.replace(
    MODEL, name="three-phase-poromechanics-local", fields=MODEL.fields[:6], algebraic=MODEL.algebraic[:4],
    parameters=tuple(k for k in PARAMETERS if k != "Lambda_d"),
    splits={"mech": ("u_s",), "transport": MODEL.fields[1:6]},
    elements={k: v for k, v in MODEL.elements.items() if k != "d"})
