"""Linear stability of the homogeneous, precompressed base state of the cavity scene.

Base state (section "Linear Stability Analysis"): phi_g0 = S0 phi0, phi = phi0' = phi0 - |phi_star|,
d = 0. It is compressed (J0 < 1), so W+ and its derivative vanish and the damage stays zero to
first order. For a mode exp(s t + i k x) of (phi_g, phi_l) the model linearises to

    s dphi = k^2 (dJ/dmu') [B (H + k^2 G) + E] dphi,   dJ/dmu' = -C W

with everything derived from the solver's own forms by ufl.diff at the base state:
  H = Hessian of the homogeneous energy f = psi/J in (phi_g, phi_l),
  G = Hessian of f in the gradients (the interface energy),
  B = d mu'/d nu'  (mechanical equilibrium, forms.gradient_flow.flux_potentials),
  dJ/dmu' = -C W, W = diag(Mr phi_g, phi_l)  (fluxes, forms.gradient_flow.relative_fluxes),
  E = d c/d phi of the printed-Pi_l correction c (zero for the derived model).
For the derived model C W B = B^T W B is symmetric positive definite, so s is real and the
state is unstable exactly when H is not positive definite; the band is then [0, k_c).

`printed_closed_form` is the paper's appendix (h_ab, nu_ab, a_i, b_i, Eq. growth) as printed,
for comparison (ERRATA item 5).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np
import ufl

from analysis.pointwise import Batch
from forms import energy
from forms.gradient_flow import flux_potentials, printed_Pi_l_correction, relative_fluxes
from forms.uniaxial import uniaxial_state

#: parameters that may vary across a batch of base states (phase plane)
VARYING = ("S0", "D", "chi_gs")


class Linearisation:
    """Coefficient matrices of the linearised model, compiled once, evaluated on arrays of
    (S0, D, chi_gs); the other parameters are fixed numbers."""

    def __init__(self, params: dict, terms, potentials: str = "derived"):
        self.params = dict(params)
        self.potentials = potentials
        self.batch = Batch(len(VARYING))
        sym = dict(zip(VARYING, self.batch.symbols))
        p = {**self.params, **sym}
        z = self.batch.zero
        phi0p = p["phi0"] - abs(p["phi_star"])
        Pg = ufl.variable(p["S0"] * p["phi0"] + z)
        Pl = ufl.variable(phi0p - p["S0"] * p["phi0"] + z)
        Gg, Gl = ufl.variable(z), ufl.variable(z)
        s = uniaxial_state(Pg, Pl, Gg, Gl, 0, 0, p, solid=True)
        f = energy.psi(s, p, [t for t in terms if t != "damage"]) / s.J
        fg, fl = ufl.diff(f, Pg), ufl.diff(f, Pl)
        H = [[ufl.diff(fg, Pg), ufl.diff(fg, Pl)], [ufl.diff(fl, Pg), ufl.diff(fl, Pl)]]
        dg, dl = ufl.diff(f, Gg), ufl.diff(f, Gl)
        G = [[ufl.diff(dg, Gg), ufl.diff(dg, Gl)], [ufl.diff(dl, Gg), ufl.diff(dl, Gl)]]
        Ng, Nl = ufl.variable(z), ufl.variable(z)      # nu_g', nu_l'
        mu_g, mu_l = flux_potentials(Pg, Pl, Ng, Nl)
        B = [[ufl.diff(mu_g, Ng), ufl.diff(mu_g, Nl)], [ufl.diff(mu_l, Ng), ufl.diff(mu_l, Nl)]]
        Mg, Ml = ufl.variable(z), ufl.variable(z)      # mu_g', mu_l'
        J_g, J_phi = relative_fluxes(Pg, Pg + Pl, Mg, Ml, p)
        J_l = J_phi - J_g
        CW = [[ufl.diff(J_g, Mg), ufl.diff(J_g, Ml)], [ufl.diff(J_l, Mg), ufl.diff(J_l, Ml)]]
        if potentials == "as-printed":
            c = printed_Pi_l_correction(Pg, Pl, p)
            E = [[z, z], [ufl.diff(c, Pg), ufl.diff(c, Pl)]]
        else:
            E = [[z] * 2] * 2
        J0 = s.J
        self._compiled = {name: [[self.batch.compile(e) for e in row] for row in mat]
                          for name, mat in (("H", H), ("G", G), ("B", B), ("CW", CW), ("E", E))}
        self._J0 = self.batch.compile(J0)

    def matrices(self, **values):
        """{'H','G','B','CW','E'}: arrays of shape (..., 2, 2); values: arrays of S0, D, chi_gs."""
        args = [np.asarray(values.get(k, self.params[k]), dtype=float) for k in VARYING]
        out = {}
        for name, mat in self._compiled.items():
            out[name] = np.stack([np.stack([self.batch(e, *args) for e in row], -1) for row in mat], -2)
        out["J0"] = self.batch(self._J0, *args)
        return out

    @staticmethod
    def operator(m, k):
        """L(k) = k^2 (dJ/dmu') [B (H + k^2 G) + E] (shape (..., nk, 2, 2)), in (phi_g, phi_l)."""
        k = np.asarray(k, dtype=float)
        k2 = (k**2)[(None,) * (m["H"].ndim - 2) + (slice(None), None, None)]
        S = m["B"][..., None, :, :] @ (m["H"][..., None, :, :] + k2 * m["G"][..., None, :, :]) \
            + m["E"][..., None, :, :]
        return k2 * (m["CW"][..., None, :, :] @ S)

    @staticmethod
    def growth_rates(m, k):
        """Eigenvalues s(k) (complex, shape (..., nk, 2)) of k^2 (dJ/dmu') [B (H + k^2 G) + E]:
        phi_t = -J_x with J = (dJ/dmu') mu' gives s dphi = -(ik)(ik) (dJ/dmu') dmu."""
        L = Linearisation.operator(m, k)
        tr = L[..., 0, 0] + L[..., 1, 1]
        det = L[..., 0, 0] * L[..., 1, 1] - L[..., 0, 1] * L[..., 1, 0]
        disc = np.sqrt((tr**2 / 4 - det).astype(complex))
        return np.stack([tr / 2 + disc, tr / 2 - disc], -1)


@dataclass
class Result:
    model: str
    s_star: float
    k_star: float
    k_cutoff: float | None
    band: list | None          # [k_a, k_b] of the unstable band, or None
    stable: bool
    oscillatory: bool          # complex s with positive real part somewhere in the band
    classification: str
    cavity_size_estimate: float | None
    k: list = field(default_factory=list, repr=False)
    s: list = field(default_factory=list, repr=False)


def _bands(k, s_max):
    pos = s_max > 0
    if not pos.any():
        return None
    idx = np.flatnonzero(pos)
    return [float(k[idx[0]]), float(k[idx[-1]])]


def analyse(k, s, model: str) -> Result:
    """s*, k*, cut-off, band and classification from s(k) on a fine k grid (s: (nk, 2) complex)."""
    s_max = s.real.max(axis=-1)
    i = int(np.argmax(s_max))
    band = _bands(k, s_max)
    stable = band is None
    osc = bool(not stable and np.any((np.abs(s.imag) > 1e-12 * np.abs(s).max()).any(axis=-1) & (s_max > 0)))
    if stable:
        cls, k_c = "stable", None
    else:
        k_c = band[1]
        cls = "unstable band [k_a, k_b] away from 0" if band[0] > 2 * k[0] else "unstable long waves [0, k_c]"
        if osc:
            cls += ", oscillatory"
    return Result(model=model, s_star=float(s_max[i]), k_star=float(k[i]), k_cutoff=k_c, band=band,
                  stable=stable, oscillatory=osc, classification=cls,
                  cavity_size_estimate=None if stable else float(np.pi / k[i]),
                  k=k.tolist(), s=s_max.tolist())


def k_grid(m, n=4000):
    """A k grid that resolves the band: up to a few times sqrt(max|H| / min G)."""
    h = np.abs(m["H"]).max()
    g = max(np.abs(np.linalg.eigvalsh(np.asarray(m["G"]).reshape(-1, 2, 2))).min(), 1e-300)
    kmax = 4 * np.sqrt(h / g) + 10
    return np.linspace(kmax / n, kmax, n)


def derived(params: dict, terms, potentials="derived", lin: Linearisation | None = None) -> Result:
    lin = lin or Linearisation(params, terms, potentials)
    m = lin.matrices()
    if not m["J0"] < 1:
        raise ValueError(f"the base state is not compressed (J0 = {float(m['J0']):.4f}); "
                         "the linearisation assumes an undamaged base (phi_star != 0)")
    k = k_grid(m)
    s = Linearisation.growth_rates(m, k)
    # refine around the maximum and the cut-off on a finer local grid
    res = analyse(k, s, f"exact linearisation ({potentials} potentials)")
    if not res.stable:
        kk = np.linspace(max(res.k_star - 2 * (k[1] - k[0]), k[0] / 10), res.k_star + 2 * (k[1] - k[0]), 801)
        ss = Linearisation.growth_rates(m, kk).real.max(axis=-1)
        j = int(np.argmax(ss))
        res.k_star, res.s_star = float(kk[j]), float(ss[j])
        res.cavity_size_estimate = float(np.pi / kk[j])
        res.k_cutoff = _refine_root(lambda q: Linearisation.growth_rates(m, [q]).real.max(), res.band[1],
                                    res.band[1] + (k[1] - k[0]))
        res.band[1] = res.k_cutoff
    return res


def _refine_root(fun, a, b, it=60):
    fa = fun(a)
    for _ in range(it):
        c = 0.5 * (a + b)
        fc = fun(c)
        if (fc > 0) == (fa > 0):
            a, fa = c, fc
        else:
            b = c
    return float(0.5 * (a + b))


def printed_closed_form(params: dict, k=None) -> Result:
    """The paper's appendix formulas, as printed (h_ab, nu_ab, M_i, a_i, b_i, Eq. growth)."""
    p = params
    phi0, pst, S0, D, vs = p["phi0"], abs(p["phi_star"]), p["S0"], p["D"], p["varsigma"]
    cgl, cgs, Mr = p["chi_gl"], p["chi_gs"], p["Mr"]
    G1, G2, G3 = p["Gamma1"], p["Gamma2"], p["Gamma3"]
    f0 = phi0 - pst
    g0 = S0 * phi0
    el = (2 + vs) / (2 * D) * (1 / (1 - f0) + 1 / (1 - phi0))
    hgg = 1 / g0 - (1 + f0 - 2 * g0) * cgl - (1 - f0) * cgs
    hgf = -1 + (1 - g0) * (cgl - cgs) + el
    hlg = -1 / (f0 - g0) + 2 * g0 * cgl - (1 - f0) * cgs
    hlf = 1 / (f0 - g0) - 1 + g0 * cgs + el
    ngg = -(1 - g0) * G1 - (f0 - g0) * G2 - (2 * g0 - f0 - 1) * G3 / 2
    ngf = -(g0 - f0) * G2 - (1 - g0) * G3 / 2
    nlg = g0 * G1 - (f0 - g0 - 1) * G2 - (2 * g0 - f0 + 1) * G3 / 2
    nlf = -(g0 - f0 + 1) * G2 + g0 * G3 / 2
    M1, M2 = Mr * (1 - g0) * g0, -(f0 - g0) * g0
    M3, M4 = Mr * (1 - f0) * g0, (1 - f0) * (f0 - g0)
    a1 = M1 * hgg + M2 * hlg + M3 * hgf + M4 * hlf
    a2 = -M1 * ngg - M2 * nlg - M3 * ngf - M4 * nlf
    dM = M1 * M4 - M2 * M3
    b1 = dM * (hgg * hlf - hgf * hlg)
    b2 = dM * (hlg * ngf + hgf * nlg - hgg * nlf - hlf * ngg)
    b3 = dM * (ngg * nlf - nlg * ngf)
    if k is None:
        kmax = 4 * np.sqrt(max(abs(hgg), abs(hlf), 1.0) / min(G1, G2)) + 10
        k = np.linspace(kmax / 4000, kmax, 4000)
    z1 = a1 + a2 * k**2
    z2 = b1 + b2 * k**2 + b3 * k**4
    disc = np.sqrt((z1**2 - 4 * z2).astype(complex))
    s = np.stack([-z1 * k**2 / 2 + k**2 / 2 * disc, -z1 * k**2 / 2 - k**2 / 2 * disc], -1)
    res = analyse(k, s, "paper's printed closed form")
    res.coefficients = {"a1": a1, "a2": a2, "b1": b1, "b2": b2, "b3": b3}
    return res


def to_json(results: dict) -> str:
    out = {}
    for name, r in results.items():
        d = asdict(r)
        d.pop("k"), d.pop("s")
        if hasattr(r, "coefficients"):
            d["coefficients"] = r.coefficients
        out[name] = d
    return json.dumps(out, indent=1)


def max_growth(lin: Linearisation, k, **values) -> np.ndarray:
    """max over k of Re s(k) for arrays of base states (S0, D, chi_gs)."""
    m = lin.matrices(**values)
    return Linearisation.growth_rates(m, k).real.max(axis=(-1, -2))


def phase_plane(params: dict, terms, chi_gs_list=(2.0, 3.0, 4.0), potentials="derived",
                D=None, S0=None, nk=300):
    """max Re s on a (D, S0) grid for each chi_gs, the neutral curves (every branch) and the
    critical D below which no S0 is unstable."""
    D = np.geomspace(0.1, 10.0, 161) if D is None else np.asarray(D)
    phi0p = params["phi0"] - abs(params["phi_star"])
    S0 = np.linspace(0.005, phi0p / params["phi0"] - 0.005, 161) if S0 is None else np.asarray(S0)
    lin = Linearisation(params, terms, potentials)
    m0 = lin.matrices()
    kmax = k_grid(m0)[-1] * 3
    k = np.geomspace(kmax / 1e5, kmax, nk)
    DD, SS = np.meshgrid(D, S0, indexing="ij")
    out = {}
    for chi in chi_gs_list:
        grid = max_growth(lin, k, S0=SS, D=DD, chi_gs=np.full_like(DD, chi))
        unstable = grid > 0
        crit = float(D[np.flatnonzero(unstable.any(axis=1))[0]]) if unstable.any() else None
        if crit is not None and crit > D[0]:   # refine the critical D between grid values
            j = int(np.flatnonzero(D == crit)[0])
            lo, hi = D[j - 1], D[j]
            for _ in range(40):
                mid = np.sqrt(lo * hi)
                g = max_growth(lin, k, S0=S0, D=np.full_like(S0, mid), chi_gs=np.full_like(S0, chi))
                lo, hi = (lo, mid) if (g > 0).any() else (mid, hi)
            crit = float(hi)
        out[chi] = {"max_growth": grid, "critical_D": crit}
    return D, S0, out
