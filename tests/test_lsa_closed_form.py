"""The linear stability analysis pinned independently: a dispersion relation derived by hand
(tests/oracle/lsa_closed.py, derivation in docs/lsa.md; numpy only, from the paper's printed
1D equations with ERRATA 1 and the exact elastic slope), against

* analysis/lsa.py (UFL-derived, used by `python -m solver lsa`): s(k) pointwise to round-off;
  k*, s*, k_c to the resolution of its k grid (bounds computed from that grid below);
  the critical D of its phase plane to the resolution of its S0 and k grids;
* the paper's appendix as printed (analysis.lsa.printed_closed_form against a transcription
  written here), and the numbers the README quotes for the cavity base state;
* the discretised operator of the solver (engine.problem, P1, mass-lumped, periodic): at a
  homogeneous base state the Fourier modes are exact eigenvectors, and with the lumped mass
  and exactly integrated P1 gradients the discrete symbol of -d^2/dx^2 is
  k_h^2 = (2/h)^2 sin^2(k h/2). So every finite eigenvalue of the linearised FE system is
  s(k_h) of the hand closed form, to round-off: no tolerance to tune. The difference to the
  continuum s(k) is then the O(h^2) of k_h^2 - k^2 = -k^4 h^2/12 + ... (checked: order 2.00).
  The same holds for the gas-liquid model, in 1D and on Q1 quadrilaterals in 2D (symbol
  (2 - 2 cos k_x h)/h^2 (2 + cos k_y h)/3 + (x <-> y)).

The paper prints no value of k*, s* or k_c (only formulas), so "its printed digits" are the
formulas themselves, reproduced to round-off.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI

from analysis import lsa
from engine import scene
from engine.initial import interpolate_fields
from engine.problem import build
from conftest import jacobian_eigenvalues
from oracle import lsa_closed as C

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: rank-local closed forms and dense eigenvalue problems")

TERMS = ["mix", "elastic", "damage", "interface"]
P = C.CAVITY

#: base states off the scene's: deformability, saturation, gas-solid interaction, mobility
#: ratio and unequal interface coefficients (all compressed, phi_star < 0)
POINTS = [dict(), dict(D=1.2, S0=0.7), dict(D=5.0, S0=0.3, chi_gs=4.0),
          dict(D=0.7, Mr=3.0, Gamma1=3e-4, Gamma2=1e-4, Gamma3=-5e-5, phi_star=-0.05),
          dict(D=2.5, chi_gl=2.5, varsigma=1.0, S0=0.85)]
POINT_IDS = ["cavity", "D1.2-S0.7", "D5-S0.3-chi4", "D0.7-Mr3-Gammas", "D2.5-chigl2.5-vs1"]


# --- the closed form against analysis/lsa.py ----------------------------------------------

@pytest.mark.parametrize("potentials", ["derived", "as-printed"])
@pytest.mark.parametrize("point", POINTS, ids=POINT_IDS)
def test_dispersion_relation_equals_hand_closed_form(point, potentials):
    p = {**P, **point}
    lin = lsa.Linearisation(p, TERMS, potentials)
    m = lin.matrices()
    c = C.coefficients(p, potentials)
    # stable or not: the same verdict (the paper's stability condition is exact for the quadratic)
    assert lsa.derived(p, TERMS, potentials, lin=lin).stable == (not C.unstable_by_printed_condition(c))
    k = np.geomspace(1e-2, 2e3, 400)
    s_ufl = lsa.Linearisation.growth_rates(m, k)
    s_ufl = s_ufl[np.arange(k.size)[:, None], np.argsort(-s_ufl.real, axis=-1)]
    s_hand = C.growth(c, k)
    scale = np.abs(s_hand).max(axis=-1, keepdims=True)
    err = np.abs(s_ufl - s_hand) / scale
    print(f"{potentials}: max |s_lsa - s_hand| / max |s| over k = {err.max():.2e}")
    assert err.max() < 1e-12


@pytest.mark.parametrize("potentials", ["derived", "as-printed"])
@pytest.mark.parametrize("point", [POINTS[0], POINTS[2]], ids=[POINT_IDS[0], POINT_IDS[2]])
def test_fastest_mode_and_cutoff_to_the_k_grid(point, potentials):
    """analysis.lsa.derived finds k* on a grid of 4000 points refined by 801 points over four
    spacings (spacing hk = 4 dk/800): |k* - k*_exact| <= hk/2 and s* is within
    |s''(k*)| (hk/2)^2 / 2 of the exact maximum; k_c is bisected 60 times (round-off)."""
    p = {**P, **point}
    c = C.coefficients(p, potentials)
    r = lsa.derived(p, TERMS, potentials)
    assert not r.stable and c["b1"] < 0          # a long-wave band [0, k_c) in both
    k_star, s_star = C.fastest(c, 2 * r.k_cutoff)
    m = lsa.Linearisation(p, TERMS, potentials).matrices()
    grid = lsa.k_grid(m)
    hk = 4 * (grid[1] - grid[0]) / 800
    d = 1e-3 * k_star
    s2 = abs(C.s_max(c, k_star + d) - 2 * s_star + C.s_max(c, k_star - d)) / d**2
    bound_s = 0.5 * s2 * (hk / 2) ** 2
    print(f"{potentials}: k* {r.k_star:.8g} vs {k_star:.8g} (grid bound {hk / 2:.2e}), "
          f"s* {r.s_star:.10g} vs {s_star:.10g} (bound {bound_s:.2e}), k_c {r.k_cutoff:.12g} vs {C.cutoff(c):.12g}")
    assert abs(r.k_star - k_star) <= hk / 2 * (1 + 1e-6)
    assert 0 <= s_star - r.s_star <= bound_s * (1 + 1e-3) + 1e-12 * s_star
    assert r.k_cutoff == pytest.approx(C.cutoff(c), rel=1e-10)
    assert r.cavity_size_estimate == pytest.approx(np.pi / r.k_star, rel=1e-12)


def test_critical_D_of_the_phase_plane():
    """The phase plane's critical D (chi_gs = 3) against the closed form D*(S0) =
    c_e (h_gg - h_lg)/(-det A0), minimised over the phase plane's own S0 grid (161 values).
    The phase plane detects instability only where the band [0, k_c) reaches the smallest k
    of its grid, k_min = 1e-5 k_max, which puts its critical D above D* by the dD at which
    k_c(D* + dD) = k_min: computed here from the closed form (zeta2(k_min) = 0), it is the
    tolerance. The grid minimum lies above the continuous one by O(dS0^2)."""
    D, S0, res = lsa.phase_plane(P, TERMS, (3.0,), D=np.geomspace(0.5, 2.0, 41))
    crit = res[3.0]["critical_D"]
    grid_min = C.critical_D(P, S0)
    cont = C.critical_D(P)
    s_arg = S0[int(np.argmin([C.critical_D_of_S0(P, s) for s in S0]))]
    kmax = 3 * lsa.k_grid(lsa.Linearisation(P, TERMS).matrices())[-1]
    kmin = kmax / 1e5
    lo, hi = grid_min, 2 * grid_min       # the D at which zeta2(k_min) = 0 for that S0

    def z2(Dv):
        c = C.coefficients({**P, "D": Dv, "S0": s_arg})
        return c["b1"] + c["b2"] * kmin**2 + c["b3"] * kmin**4
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if z2(mid) < 0 else (mid, hi)
    detect = hi
    print(f"critical D: phase plane {crit:.10g}, closed form on its S0 grid {grid_min:.10g}, "
          f"detection limit {detect:.10g}, continuous minimum {cont:.10g}")
    assert grid_min <= crit <= detect * (1 + 1e-9)
    assert 0 <= grid_min - cont < 1e-5                     # O(dS0^2) of the 161-point grid


# --- the paper's printed closed form and the README's numbers ---------------------------------

@pytest.mark.parametrize("point", POINTS, ids=POINT_IDS)
def test_printed_closed_form_is_the_appendix(point):
    """analysis.lsa.printed_closed_form against the appendix transcribed here; and the
    appendix's a_i, b_i equal the hand closed form with the printed Pi_l and the paper's
    approximate elastic slope: the printed dispersion relation is consistent (only the
    displayed linearised equations carry the +nu k^4 sign slip of ERRATA 5), and it differs
    from the exact one by exactly those two substitutions."""
    p = {**P, **point}
    r = lsa.printed_closed_form(p)
    printed = C.printed_coefficients(p)
    hand = C.coefficients(p, "as-printed", exact_elastic=False)
    for key in ("a1", "a2", "b1", "b2", "b3"):
        assert r.coefficients[key] == pytest.approx(printed[key], rel=1e-13, abs=1e-300), key
        assert hand[key] == pytest.approx(printed[key], rel=1e-12), key
    assert not np.allclose(list(C.coefficients(p, "derived").values()), list(printed.values()), rtol=1e-3)


def test_readme_numbers_of_the_cavity_base_state():
    """README (table 'Where the derived model and the printed paper differ'; section 'Linear
    stability analysis'), to the digits printed there, from the hand closed form."""
    out = {}
    for name, pot, exact in (("derived", "derived", True), ("exact-printed", "as-printed", True),
                             ("printed", "as-printed", False)):
        c = C.coefficients(P, pot, exact)
        ks, ss = C.fastest(c, 2 * C.cutoff(c))
        out[name] = (ss, ks, C.cutoff(c))
    print({k: tuple(round(v, 4) for v in t) for k, t in out.items()})
    s, k, kc = out["derived"]
    assert (round(s), round(k, 1), round(np.pi / k, 3), round(kc, 1)) == (4373, 59.6, 0.053, 94.4)
    s, k, _ = out["exact-printed"]
    assert (round(s), round(k, 1), round(np.pi / k, 3)) == (1955, 44.4, 0.071)
    s, k, _ = out["printed"]
    assert (round(s), round(k, 1), round(np.pi / k, 3)) == (1644, 42.8, 0.073)
    # critical D below which no S0 is unstable (derived): 2.40, 0.975, 0.548 for chi_gs = 2, 3, 4
    # (the phase plane's S0 grid puts 0.5475 at 0.548)
    assert round(C.critical_D({**P, "chi_gs": 2.0}), 2) == 2.40
    assert round(C.critical_D(P), 3) == 0.975
    assert abs(C.critical_D({**P, "chi_gs": 4.0}) - 0.548) < 1e-3


# --- the discretised operator: eigenvalues = s(k_h) ---------------------------------------------

def jacobian_spectrum(name, sets, values):
    """Finite eigenvalues s of -J_u v = s J_ut v at the homogeneous state `values` (dense)."""
    sc = scene.load(name, ["initial.amplitude=0.0", *sets])
    pb = build(sc, MPI.COMM_SELF)
    interpolate_fields(pb, values)
    pb.solve_algebraic()
    return sc.parameters, jacobian_eigenvalues(pb)


def symbol_1d(N):
    """k_h^2 of every Fourier mode of the periodic N-cell P1 mesh on [0, 1] (h = 1/N)."""
    n = np.arange(N)
    return (2 * N * np.sin(np.pi * n / N)) ** 2


def compare(s_fe, s_expected):
    s_expected = np.sort(np.asarray(s_expected).real)
    assert s_fe.size == s_expected.size, (s_fe.size, s_expected.size)
    scale = np.abs(s_expected).max()
    err = np.abs(s_fe - s_expected).max() / scale
    return err, scale


@pytest.mark.parametrize("potentials", ["derived", "as-printed"])
@pytest.mark.parametrize("N", [48, 64])
def test_three_phase_jacobian_spectrum_is_s_of_k_h(N, potentials):
    sets = [f"mesh.cells={N}", f"potentials=\"{potentials}\""]
    g, f = P["S0"] * P["phi0"], P["phi0"] - abs(P["phi_star"])
    p, s_fe = jacobian_spectrum("cavity", sets, {"phi_g": g, "phi": f})
    c = C.coefficients(p, potentials)
    kh = np.sqrt(symbol_1d(N))
    err, scale = compare(s_fe, C.growth(c, kh).ravel())
    # the continuum at the same modes differs at O(h^2): that is the whole discretisation error
    n = np.arange(1, 8)
    rel = np.abs(C.s_max(c, 2 * np.pi * n) - C.s_max(c, 2 * N * np.sin(np.pi * n / N))) / np.abs(C.s_max(c, 2 * np.pi * n))
    print(f"three-phase ({potentials}), N = {N}: {s_fe.size} eigenvalues, max |s_FE - s(k_h)| / max|s| = {err:.1e} "
          f"(max|s| = {scale:.3g}); |s(k_h) - s(k)|/|s(k)| for n = 1..7: max {rel.max():.2e}")
    assert err < 1e-9


def test_gas_liquid_jacobian_spectrum_1d_and_2d():
    g0 = 0.55
    N = 64
    p, s_fe = jacobian_spectrum("gas-liquid", [f"mesh.cells={N}", "Gamma1=1e-3"], {"phi_g": g0})
    err1, _ = compare(s_fe, C.gas_liquid_growth(p, g0, symbol_1d(N)))
    n = 12
    h = 1 / n
    p2, s_fe2 = jacobian_spectrum("gas-liquid-2d", [f"mesh.cells=[{n}, {n}]", "solver.linear=\"direct\""],
                                  {"phi_g": g0})
    kx, ky = np.meshgrid(2 * np.pi * np.arange(n), 2 * np.pi * np.arange(n), indexing="ij")
    lam = ((2 - 2 * np.cos(kx * h)) / h**2 * (2 + np.cos(ky * h)) / 3
           + (2 - 2 * np.cos(ky * h)) / h**2 * (2 + np.cos(kx * h)) / 3).ravel()
    err2, _ = compare(s_fe2, C.gas_liquid_growth(p2, g0, lam))
    # the tensor-product symbol is the Q1 one: the sum of the 1D symbols would not do
    err_wrong, _ = compare(s_fe2, C.gas_liquid_growth(p2, g0, ((2 - 2 * np.cos(kx * h)) / h**2
                                                            + (2 - 2 * np.cos(ky * h)) / h**2).ravel()))
    print(f"gas-liquid: 1D N = {N}: {err1:.1e}; 2D {n} x {n} Q1: {err2:.1e} (sum of 1D symbols: {err_wrong:.1e})")
    assert err1 < 1e-9 and err2 < 1e-9 and err_wrong > 1e-3


def test_discretisation_error_is_second_order():
    """The mesh-convergence study behind the tolerances of tests/test_lsa.py: s(k_h) - s(k)
    for the fastest modes of the cavity base state, N = 128 ... 1024 cells: order 2."""
    c = C.coefficients(P)
    n = np.array([5, 9, 12, 20])
    errs = []
    for N in (128, 256, 512, 1024):
        kh = 2 * N * np.sin(np.pi * n / N)
        errs.append(np.abs(C.s_max(c, kh) - C.s_max(c, 2 * np.pi * n)) / np.abs(C.s_max(c, 2 * np.pi * n)))
    errs = np.array(errs)
    rates = np.log2(errs[:-1] / errs[1:])
    print(f"relative |s(k_h) - s(k)| at n = {n.tolist()}:\n{errs}\norders {rates}")
    assert np.all(np.abs(rates - 2) < 0.1) and np.all(np.abs(rates[-1] - 2) < 0.01)
    # tests/test_lsa.py compares n = 1 ... 12 at 256 cells with 1 %: the largest deviation it
    # sees (0.98 % at n = 12) is exactly this discretisation error
    assert errs[1][2] == pytest.approx(0.00975, abs=5e-5)
