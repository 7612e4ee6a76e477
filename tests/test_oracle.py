"""The FE solver against an independent oracle (tests/oracle/fd1d.py): a finite-difference
method of lines written from the paper's printed 1D equations with the ERRATA applied,
sharing no code with forms/, engine/ or solver/.

For each scene variant the FE solver runs through the CLI at N = 100, 200, 400 cells on a
smooth, deterministic initial state at short times, and its nodal fields are compared with
the oracle's continuum limit R, the Richardson extrapolation (4 O_800 - O_400)/3 of the
oracle at 400 and 800 nodes (its own errors are O(h^2) with a smooth expansion, so R is
accurate to O(h^4), far below the FE errors compared here).

Tolerances.  Each tolerance is TOL_FACTOR (100/N)^2 times the difference observed at
N = 100 (OBSERVED_100): the observed convergence is second order (ratios 4.0 +- 0.3 per
halving of h in both norms, all fields and times), so this bound is the observed error
curve with a margin of 3.  The convergence tests check the order itself (>= 1.7).  A wrong
term in the FE equations gives a difference that does not shrink with h, so it fails the
tolerance at N = 400 (16 times tighter than at 100) and the order.

The same-N difference FE(N) - O_N is much smaller than FE(N) - R (the two schemes share
their leading truncation error: P1 with vertex quadrature is the 3-point stencil); it is
not asserted, since a legitimate change of the FE quadrature would change it.

Planted bugs (one at a time in forms/, then reverted; all caught):
    liquid flux -(phi - phi_g) nu_l' -> -phi nu_l'        cavity x2 (match, order)
    gas-liquid mobility Mr phi_g (1 - phi_g) -> Mr phi_g   gas-liquid (match, order)
    three-phase gas flux without Mr                        cavity x2
    sign of the Gamma3 cross (Korteweg/capillary) term     cavity x2
    sign of the cross term of mu_g' = (1 - phi_g) nu_g' - phi_l nu_l'   cavity x2
    damage energy kappa_c d^2/4 -> d^2/2                   cavity x2, compaction
    Eulerian d_x instead of d_X = J d_x (ERRATA 7)         cavity x2, compaction (6-40 x tol)
    sign of the printed-Pi_l correction (ERRATA 1 option)  cavity as-printed only
    no inflow Q0 at the ends (natural flux term dropped)   compaction
    g(d) = (1 - d)^2 + Theta (the (1 - Theta) factor lost, a 1e-4 effect): only the
        order tests of the cavity (1.2-1.5 instead of 2), not the tolerances.

Slow?  None: the four fixtures take about 5-15 s each (3 FE runs + the oracle), the file
about 40 s on the 2-core box.  Run: run/env python3 -m pytest -q tests/test_oracle.py;
print the difference tables with run/env env PPF_ORACLE_REPORT=1 python3 -m pytest -s ...
"""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import run_cli, serial_only
from oracle import fd1d

NS = (100, 200, 400)
REF = (400, 800)           # oracle resolutions for the Richardson extrapolation


def fe_numerics(N: int) -> list[str]:
    """FE time tolerance 1e-9 (100/N)^2: its time error then shrinks with the spatial one
    (with 1e-9 at every N it was 1e-5 of max |d| at N = 400, half the spatial difference)."""
    tol = 1e-9 * (100 / N) ** 2
    return ["--set", f"solver.rtol={tol:.3e}", "--set", f"solver.atol={tol:.3e}", "--set", "solver.dt0=1e-8",
            "--set", "checkpoint.every_steps=0", "--set", "checkpoint.every_seconds=0"]

# ---------------------------------------------------------------- the cases

#: three-phase, periodic: the cavity scene's parameters with wider interfaces (Gamma_i = 1e-3),
#: a cohesive, wide damage zone (kappa_c = 1e-2, Lambda_d = 1e-3, so the Lagrangian d_XX of
#: ERRATA 7 matters) and a slight precompression (phi_star = -0.005).  Over t <= 1.2e-3 the
#: perturbation grows 3.6-fold (ptp phi_g 0.020 -> 0.073), the porosity rises above phi0 = 0.5
#: (J > 1, tension) and damage switches on (max d = 0.13 derived, 0.11 as printed) -- just
#: before the cavities open explosively (t ~ 1.6e-3).
CAVITY = dict(phi0=0.5, phi_star=-0.005, S0=0.55, Theta=1e-4, Mr=50.0, D=2.0, varsigma=0.1,
              chi_gl=3.5, chi_gs=3.0, Gamma1=1e-3, Gamma2=1e-3, Gamma3=1e-3, kappa_c=1e-2, Lambda_d=1e-3)
CAVITY_INITIAL = dict(amplitude=0.01, modes=3, seed=1)
CAVITY_TIMES = (4e-4, 8e-4, 1.2e-3)

#: liquid-solid on [0, 1], flux Q0 at both ends (the compaction scene: elastic, damage and
#: interface energy, no mixing term, ERRATA 4), with Gamma2 = 1e-3, Lambda_d = 0.1 Gamma2 as
#: in the scene and kappa_c = 1e-2 so that the damage front is resolved.  From the relaxed
#: packing phi = phi0 the inflow dilates the left end (J > 1, max d 0.12, 0.53, 0.96 at the
#: output times) and compacts the right end (phi 0.451 .. 0.634 at t = 0.1).
COMPACTION = dict(phi0=0.5, Q0=0.2, D=2.0, varsigma=0.1, Theta=1e-4, Gamma2=1e-3, kappa_c=1e-2, Lambda_d=1e-4)
COMPACTION_TIMES = (0.01, 0.03, 0.1)

#: gas-liquid limit (no solid), periodic: the scene's Mr, chi_gl with Gamma = 1e-3; the
#: perturbation grows 4-fold by t = 2e-4 (ptp phi_g 0.020 -> 0.081), before the domains
#: saturate (t ~ 4e-4).
GAS_LIQUID = dict(Mr=50.0, chi_gl=3.5, Gamma1=1e-3, Gamma2=0.0, Gamma3=0.0)
GAS_LIQUID_INITIAL = dict(phi_g=0.55, amplitude=0.01, modes=3, seed=1)
GAS_LIQUID_TIMES = (5e-5, 1e-4, 2e-4)


def modes_eta(amplitude: float, modes: int, seed: int, x0: float = 0.0, x1: float = 1.0):
    """The FE scene's initial perturbation for initial.spectrum = "modes" (input data, the
    generator of engine/initial.py reproduced): sum_k a_k cos(2 pi k (x - x0)/L + ph_k),
    a_k ~ N(0, 1), ph_k ~ U(0, 2 pi) from PCG64(seed), shifted to zero mean and scaled to
    max |eta| = amplitude on a 20001-point sample."""
    rng = np.random.Generator(np.random.PCG64(seed))
    k = np.arange(1, modes + 1)
    a = rng.normal(size=k.size)
    ph = rng.uniform(0, 2 * np.pi, k.size)
    length = x1 - x0

    def raw(x):
        return (np.cos(2 * np.pi * np.outer((np.asarray(x) - x0) / length, k) + ph) * a).sum(axis=1)
    fine = np.linspace(x0, x1, 20001)
    mean = np.trapezoid(raw(fine), fine) / length
    scale = np.max(np.abs(raw(fine) - mean))
    return lambda x: amplitude * (raw(x) - mean) / scale


def _sets(params: dict) -> list[str]:
    out = []
    for k, v in params.items():
        out += ["--set", f"{k}={v!r}"]
    return out


def read_fe(outdir: Path, names, n: int) -> tuple[np.ndarray, dict]:
    """Nodal values from fields.h5: {name: {t: values at the n first nodes by x}}."""
    with h5py.File(Path(outdir) / "fields.h5", "r") as f:
        x = f["Mesh/mesh/geometry"][:, 0]
        order = np.argsort(x, kind="stable")
        data = {}
        for name in names:
            grp = f[f"Function/{name}"]
            data[name] = {float(key.replace("_", ".")): grp[key][:, 0][order][:n] for key in grp}
    return x[order][:n], data


def at_time(series: dict, t: float) -> np.ndarray:
    key = min(series, key=lambda s: abs(s - t))
    assert abs(key - t) <= 1e-9 * t, f"no output at t = {t} (have {sorted(series)})"
    return series[key]


def norms(e: np.ndarray) -> tuple[float, float]:
    """(max, discrete L2 = RMS over the unit interval) of a nodal difference."""
    return float(np.abs(e).max()), float(np.sqrt(np.mean(e ** 2)))


def richardson(coarse: np.ndarray, fine: np.ndarray) -> np.ndarray:
    """(4 fine - coarse)/3 at the coarse nodes (fine has twice the cells)."""
    return (4.0 * fine[..., ::2] - coarse) / 3.0


# ---------------------------------------------------------------- runs (module fixtures)

def _cavity(tmp_path_factory, potentials: str) -> dict:
    base = tmp_path_factory.mktemp(f"oracle-cavity-{potentials}")
    p, ini = CAVITY, CAVITY_INITIAL
    eta = modes_eta(**ini)
    initial = {"phi_g": lambda x: p["S0"] * p["phi0"] + eta(x), "phi": p["phi0"] - abs(p["phi_star"])}
    oracle = {N: fd1d.three_phase(p, initial, N, CAVITY_TIMES[-1], list(CAVITY_TIMES), potentials=potentials)
              for N in REF + tuple(n for n in NS if n not in REF)}
    ref = {k: richardson(oracle[REF[0]][k], oracle[REF[1]][k]) for k in ("phi_g", "phi", "d")}
    fe = {}
    for N in NS:
        out = base / f"N{N}"
        run_cli("run", "cavity", "--quiet", "--output", str(out), "--set", f'potentials="{potentials}"',
                *_sets(p), "--set", f"mesh.cells={N}", "--set", 'initial.spectrum="modes"',
                "--set", f"initial.modes={ini['modes']}", "--set", f"initial.seed={ini['seed']}",
                "--set", f"initial.amplitude={ini['amplitude']}", "--set", f"time.t_end={CAVITY_TIMES[-1]}",
                "--set", f"time.output_times={list(CAVITY_TIMES[:-1])}", *fe_numerics(N))
        x, data = read_fe(out, ("phi_g", "phi", "d"), N)
        np.testing.assert_allclose(x, oracle[N]["x"], atol=1e-12)
        # the same initial state (the generator above reproduces the scene's)
        np.testing.assert_allclose(data["phi_g"][0.0], initial["phi_g"](x), rtol=0, atol=1e-13)
        fe[N] = data
    return dict(oracle=oracle, ref=ref, fe=fe, times=CAVITY_TIMES, fields=("phi_g", "phi", "d"))


@pytest.fixture(scope="module")
def cavity_derived(tmp_path_factory):
    return _cavity(tmp_path_factory, "derived")


@pytest.fixture(scope="module")
def cavity_printed(tmp_path_factory):
    return _cavity(tmp_path_factory, "as-printed")


@pytest.fixture(scope="module")
def compaction(tmp_path_factory):
    base = tmp_path_factory.mktemp("oracle-compaction")
    p = COMPACTION
    oracle = {N: fd1d.liquid_solid(p, p["phi0"], N, COMPACTION_TIMES[-1], list(COMPACTION_TIMES))
              for N in REF + tuple(n for n in NS if n not in REF)}
    ref = {k: richardson(oracle[REF[0]][k], oracle[REF[1]][k]) for k in ("phi", "d")}
    fe = {}
    for N in NS:
        out = base / f"N{N}"
        run_cli("run", "compaction", "--quiet", "--output", str(out), *_sets(p), "--set", f"mesh.cells={N}",
                "--set", f"time.t_end={COMPACTION_TIMES[-1]}",
                "--set", f"time.output_times={list(COMPACTION_TIMES[:-1])}", *fe_numerics(N))
        x, data = read_fe(out, ("phi", "d"), N + 1)
        np.testing.assert_allclose(x, oracle[N]["x"], atol=1e-12)
        fe[N] = data
    return dict(oracle=oracle, ref=ref, fe=fe, times=COMPACTION_TIMES, fields=("phi", "d"))


@pytest.fixture(scope="module")
def gas_liquid(tmp_path_factory):
    base = tmp_path_factory.mktemp("oracle-gas-liquid")
    p, ini = GAS_LIQUID, GAS_LIQUID_INITIAL
    eta = modes_eta(ini["amplitude"], ini["modes"], ini["seed"])
    oracle = {N: fd1d.gas_liquid(p, lambda x: ini["phi_g"] + eta(x), N, GAS_LIQUID_TIMES[-1], list(GAS_LIQUID_TIMES))
              for N in REF + tuple(n for n in NS if n not in REF)}
    ref = {"phi_g": richardson(oracle[REF[0]]["phi_g"], oracle[REF[1]]["phi_g"])}
    fe = {}
    for N in NS:
        out = base / f"N{N}"
        run_cli("run", "gas-liquid", "--quiet", "--output", str(out), *_sets(p), "--set", f"mesh.cells={N}",
                "--set", 'initial.spectrum="modes"',
                *[a for k, v in ini.items() for a in ("--set", f"initial.{k}={v}")],
                "--set", f"time.t_end={GAS_LIQUID_TIMES[-1]}",
                "--set", f"time.output_times={list(GAS_LIQUID_TIMES[:-1])}", *fe_numerics(N))
        x, data = read_fe(out, ("phi_g",), N)
        np.testing.assert_allclose(x, oracle[N]["x"], atol=1e-12)
        np.testing.assert_allclose(data["phi_g"][0.0], ini["phi_g"] + eta(x), rtol=0, atol=1e-13)
        fe[N] = data
    return dict(oracle=oracle, ref=ref, fe=fe, times=GAS_LIQUID_TIMES, fields=("phi_g",))


def differences(case: dict) -> dict:
    """{(field, t, N): (max, L2) of FE(N) - R} and the same-N {(field, t, N, "same"): ...}."""
    out = {}
    for name in case["fields"]:
        for i, t in enumerate(case["times"]):
            for N in NS:
                fe = at_time(case["fe"][N][name], t)
                ref = case["ref"][name][i][:: REF[0] // N]
                out[name, t, N] = norms(fe - ref)
                out[name, t, N, "same"] = norms(fe - case["oracle"][N][name][i])
    return out


def table(diff: dict) -> str:
    return "\n".join(f"{k}: max {v[0]:.3e}  L2 {v[1]:.3e}" for k, v in diff.items())


if os.environ.get("PPF_ORACLE_REPORT"):    # print the tables (to set/justify the constants)
    @pytest.fixture(autouse=True)
    def _report(request):
        yield
        for name in ("cavity_derived", "cavity_printed", "compaction", "gas_liquid"):
            if name in request.fixturenames:
                print(f"\n[{name}]\n" + table(differences(request.getfixturevalue(name))))




# ---------------------------------------------------------------- observed differences at N = 100

#: max and L2 norms of FE(100) - R as measured (FE solver of commit 09b09a4, this file's
#: settings); at N = 200 and 400 every entry was 4.0 +- 0.3 and 16 +- 1.5 times smaller
#: (second order).  Tolerance at N: TOL_FACTOR * observed * (100/N)^2.
OBSERVED_100 = {
    "cavity_derived": {
        ("phi_g", 4e-4): (1.25e-5, 6.34e-6), ("phi_g", 8e-4): (2.18e-5, 1.15e-5), ("phi_g", 1.2e-3): (7.21e-5, 2.49e-5),
        ("phi", 4e-4): (9.16e-6, 4.56e-6), ("phi", 8e-4): (1.51e-5, 7.94e-6), ("phi", 1.2e-3): (4.77e-5, 1.67e-5),
        ("d", 4e-4): (6.54e-6, 2.24e-6), ("d", 8e-4): (8.64e-5, 3.01e-5), ("d", 1.2e-3): (2.59e-4, 8.81e-5)},
    "cavity_printed": {
        ("phi_g", 4e-4): (1.12e-5, 5.73e-6), ("phi_g", 8e-4): (1.75e-5, 9.23e-6), ("phi_g", 1.2e-3): (5.50e-5, 1.95e-5),
        ("phi", 4e-4): (8.91e-6, 4.47e-6), ("phi", 8e-4): (1.36e-5, 7.15e-6), ("phi", 1.2e-3): (3.88e-5, 1.41e-5),
        ("d", 4e-4): (6.52e-6, 2.24e-6), ("d", 8e-4): (7.46e-5, 2.53e-5), ("d", 1.2e-3): (2.43e-4, 6.69e-5)},
    "compaction": {
        ("phi", 0.01): (1.53e-4, 2.22e-5), ("phi", 0.03): (3.90e-4, 5.41e-5), ("phi", 0.1): (5.47e-4, 9.66e-5),
        ("d", 0.01): (1.39e-3, 1.85e-4), ("d", 0.03): (4.20e-3, 6.55e-4), ("d", 0.1): (4.39e-3, 7.88e-4)},
    "gas_liquid": {
        ("phi_g", 5e-5): (9.20e-6, 5.17e-6), ("phi_g", 1e-4): (3.32e-5, 1.78e-5), ("phi_g", 2e-4): (2.89e-4, 1.28e-4)},
}
#: margin over the observed differences: room for a legitimate change of the FE
#: discretisation (quadrature, mass lumping) that changes its error constant, none for a
#: change of the equations, whose effect does not shrink with h (the planted bugs listed in
#: the module docstring exceeded the N = 400 tolerance by factors 6 to 13000).
TOL_FACTOR = 3.0
MIN_ORDER = 1.7            # observed 1.9 .. 2.1 in both norms


def check_against_oracle(case: dict, observed: dict) -> None:
    diff = differences(case)
    bad = []
    for (name, t), (omax, ol2) in observed.items():
        for N in NS:
            scale = TOL_FACTOR * (100 / N) ** 2
            emax, el2 = diff[name, t, N]
            if not (emax <= scale * omax and el2 <= scale * ol2):
                bad.append(f"{name} at t = {t}, N = {N}: max {emax:.3e} (tol {scale * omax:.3e}), "
                           f"L2 {el2:.3e} (tol {scale * ol2:.3e})")
    assert not bad, "FE differs from the oracle beyond the discretisation error:\n" + "\n".join(bad)


def check_order(case: dict) -> None:
    diff = differences(case)
    bad = []
    for name in case["fields"]:
        for t in case["times"]:
            for k, norm in enumerate(("max", "L2")):
                e = [diff[name, t, N][k] for N in NS]
                orders = [np.log2(a / b) for a, b in zip(e, e[1:])]
                if min(orders) < MIN_ORDER:
                    bad.append(f"{name} at t = {t} ({norm}): differences {e} -> orders {np.round(orders, 2)}")
    assert not bad, "FE - oracle does not converge at second order:\n" + "\n".join(bad)


# ---------------------------------------------------------------- FE against the oracle

@serial_only
def test_cavity_derived_matches_oracle(cavity_derived):
    """Three-phase model, potentials derived from psi_mix (ERRATA 1), periodic.
    Catches any change of the transport equations PhiGND/PhiND (mobilities Mr phi_g (1 -
    phi_g), phi_g phi_l, (1 - phi) phi_g, (1 - phi) phi_l, their signs), of Pi_g/Pi_l
    (e.g. the ERRATA 1 term lost or doubled), of the stress (sigma0, the tension split J > 1,
    g(d)), of the Korteweg terms, and of the damage equation (kappa_c d/4 vs d/2, (1 -
    Theta), the Lagrangian d_XX = J (J d_x)_x) -- in phi_g, phi and d at three times."""
    check_against_oracle(cavity_derived, OBSERVED_100["cavity_derived"])


@serial_only
def test_cavity_derived_converges(cavity_derived):
    """FE - oracle shrinks at second order: both converge to the same continuum solution
    (a wrong term would stall the difference at its own size)."""
    check_order(cavity_derived)


@serial_only
def test_cavity_printed_matches_oracle(cavity_printed):
    """potentials = "as-printed": the FE option must be the paper's printed Pi_l (without
    + chi_gl phi_g phi_s) and nothing else; catches the option being ignored (the two
    variants differ by far more than the tolerance, test_potential_variants_differ) or
    applied with the wrong sign/factor, besides everything the derived case catches."""
    check_against_oracle(cavity_printed, OBSERVED_100["cavity_printed"])


@serial_only
def test_cavity_printed_converges(cavity_printed):
    check_order(cavity_printed)


@serial_only
def test_potential_variants_differ(cavity_derived, cavity_printed):
    """The comparison can tell the variants apart: derived and as-printed solutions differ
    by more than 20 times the N = 400 tolerance in phi_g and d."""
    for name in ("phi_g", "d"):
        gap = np.abs(cavity_derived["ref"][name][-1] - cavity_printed["ref"][name][-1]).max()
        tol = TOL_FACTOR * OBSERVED_100["cavity_derived"][name, CAVITY_TIMES[-1]][0] / 16
        assert gap > 20 * tol, (name, gap, tol)


@serial_only
def test_compaction_matches_oracle(compaction):
    """Liquid-solid model on [0, 1] with w_l = Q0 at both ends (compaction scene, no mixing
    term, ERRATA 4).  Catches a changed liquid mobility (1 - phi) phi, a lost or wrong
    boundary flux (the inflow drives everything here), the mixing term switched back on,
    a wrong Gamma2 potential (1 - phi) phi'' + phi'^2/2, and the stress/damage errors as
    above (damage reaches 0.96 at the inlet)."""
    check_against_oracle(compaction, OBSERVED_100["compaction"])


@serial_only
def test_compaction_converges(compaction):
    check_order(compaction)


@serial_only
def test_gas_liquid_matches_oracle(gas_liquid):
    """Gas-liquid limit: the printed Eq. (CH full) with the printed mu_g (Eq. CH mug),
    i.e. the gradient flow of F with mobility Mr phi_g (1 - phi_g) (ERRATA 6).  Catches a
    changed mobility (Mr phi_g instead of Mr phi_g (1 - phi_g) in the FE's nu form, or Mr
    dropped), a wrong Gamma = Gamma1 + Gamma2 - Gamma3 or chi_gl term."""
    check_against_oracle(gas_liquid, OBSERVED_100["gas_liquid"])


@serial_only
def test_gas_liquid_converges(gas_liquid):
    check_order(gas_liquid)


# ---------------------------------------------------------------- the oracle's own checks

def test_oracle_potentials_are_derivatives_of_the_mixing_energy():
    """ERRATA 1 from first principles: Pi_a = d psi_mix / d varphi_a with varphi_a = phi_a J,
    J = varphi_s^0 + varphi_g + varphi_l (psi_mix of Eq. Psi3 per reference volume), by
    central differences.  The derived Pi_l matches; the printed one misses chi_gl phi_g phi_s."""
    chi_gl, chi_gs, phis0 = 3.5, 3.0, 0.5

    def psi(vg, vl):
        J = phis0 + vg + vl
        g, l = vg / J, vl / J
        s = 1 - g - l
        return (g * np.log(g) + l * np.log(l) + chi_gs * g * s + chi_gl * g * l) * J

    for g, l in ((0.2, 0.3), (0.05, 0.6), (0.4, 0.15)):
        J = phis0 / (1 - g - l)
        vg, vl, h = g * J, l * J, 1e-6
        dg = (psi(vg + h, vl) - psi(vg - h, vl)) / (2 * h)
        dl = (psi(vg, vl + h) - psi(vg, vl - h)) / (2 * h)
        s = 1 - g - l
        pg, pl = fd1d.pi_potentials(np.array(g), np.array(l), np.array(s), chi_gl, chi_gs, "derived")
        _, pl_printed = fd1d.pi_potentials(np.array(g), np.array(l), np.array(s), chi_gl, chi_gs, "as-printed")
        assert abs(pg - dg) < 1e-8 and abs(pl - dl) < 1e-8
        assert abs(pl_printed - dl - (-chi_gl * g * s)) < 1e-8


def test_oracle_stress_and_damage_follow_from_the_energy():
    """sigma0 = dW/dJ (Eq. 1D elastic law from W_el0), and the discrete damage solution
    minimises the discrete damage + degraded elastic energy (Eq. d ND with ERRATA 3, 7):
    perturbing it in any direction raises the energy."""
    D, vs, Theta, kappa, Lam = 2.0, 0.1, 1e-4, 1e-2, 1e-3
    J = np.linspace(0.7, 1.6, 19)
    dW = (fd1d.W_el0(J + 1e-6, D, vs) - fd1d.W_el0(J - 1e-6, D, vs)) / 2e-6
    assert np.abs(dW - fd1d.sigma0(J, D, vs)).max() < 1e-8
    grid = fd1d.Grid(64, periodic=False)
    J = 1.0 + 0.1 * np.cos(3 * np.pi * grid.x)
    Wp = fd1d.W_plus(J, D, vs)
    d = fd1d.solve_damage(grid, J, Wp, kappa, Lam, Theta)
    assert 0 <= d.min() and d.max() < 1 and d.max() > 0.1

    def energy(d):   # integral over X of g(d) W+ + kappa (d^2/4 + Lambda d_X^2), dX = dx/J
        w = grid.weights() / J
        dX = np.diff(d) / grid.h * grid.face_mean(J)         # d_X = J d_x
        return (np.sum(w * (fd1d.degradation(d, Theta) * Wp + kappa * d ** 2 / 4))
                + kappa * Lam * np.sum(grid.h / grid.face_mean(J) * dX ** 2))
    E0 = energy(d)
    rng = np.random.default_rng(0)
    for _ in range(5):
        v = rng.normal(size=d.size)
        for eps in (1e-3, -1e-3):
            assert energy(d + eps * v) > E0
    # first-order optimality to the accuracy of the quadratures: the gradient is ~0
    grad = np.array([(energy(d + 1e-7 * e) - energy(d - 1e-7 * e)) / 2e-7 for e in np.eye(d.size)])
    assert np.abs(grad).max() < 1e-6 * np.abs(kappa * d).max()


@serial_only
def test_oracle_conserves_and_dissipates(cavity_derived, compaction, gas_liquid):
    """The oracle itself: gas and solid conserved, and for the derived potentials the free
    energy decreases (a gradient flow; ERRATA 1); solid conserved with the flux conditions;
    the printed gas-liquid equation decreases F (ERRATA 6)."""
    o = cavity_derived["oracle"][400]
    gas, solid = o["phi_g"].mean(axis=1), o["phi_s"].mean(axis=1)
    assert np.ptp(gas) < 1e-12 and np.ptp(solid) < 1e-12
    assert np.all(np.diff(o["energy"]) < 0), o["energy"]
    c = compaction["oracle"][400]
    assert np.abs(c["solid"] - (1 - COMPACTION["phi0"])).max() < 1e-12
    g = gas_liquid["oracle"][400]
    assert np.ptp(g["phi_g"].mean(axis=1)) < 1e-12
    assert np.all(np.diff(g["energy"]) < 0), g["energy"]

