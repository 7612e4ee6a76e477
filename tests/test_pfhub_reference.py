"""PFHub benchmark 1 reference material (analysis.pfhub): the initial condition and f_chem against
hand values, and the stored uploads of other codes against the free energy of the initial
condition computed here by quadrature. Pure numpy, fast."""
from __future__ import annotations

from math import cos

import numpy as np
import pytest

from analysis import pfhub

UPLOAD_FILES = sorted(pfhub.uploads_dir().glob("1?_*.csv"))


def test_constants_are_the_statement():
    p = pfhub.PARAMS
    assert (p.rho_s, p.c_alpha, p.c_beta, p.kappa, p.M) == (5.0, 0.3, 0.7, 2.0, 5.0)
    assert (p.c0, p.epsilon, p.L) == (0.5, 0.01, 200.0)
    assert pfhub.BOUNDARY == {"1a": "periodic", "1b": "no-flux"}


def test_initial_condition_hand_values():
    # at the origin every cosine is 1: 0.5 + 0.01 * (1 + 1 + 1)
    assert pfhub.initial_c(0.0, 0.0) == pytest.approx(0.53, abs=1e-15)
    # (10, 0): cos(1.05) = 0.4975710, cos(1.3)^2 = 0.0715556, cos(0.25) cos(0.7) = 0.7410651
    assert pfhub.initial_c(10.0, 0.0) == pytest.approx(0.5 + 0.01 * (0.4975710 + 0.0715556 + 0.7410651),
                                                       abs=1e-9)
    # (100, 50), term by term with scalar math
    a = cos(10.5) * cos(5.5)
    b = (cos(13.0) * cos(4.35)) ** 2
    c = cos(2.5 - 7.5) * cos(7.0 - 1.0)
    assert pfhub.initial_c(100.0, 50.0) == pytest.approx(0.5 + 0.01 * (a + b + c), abs=1e-15)
    assert pfhub.initial_c(100.0, 50.0) == pytest.approx(0.5003886, abs=1e-7)
    # vectorised: broadcasting a column against a row
    x = np.array([[0.0], [10.0]])
    y = np.array([0.0, 0.0, 0.0])
    assert pfhub.initial_c(x, y).shape == (2, 3)
    assert np.allclose(pfhub.initial_c(x, y)[:, 0], [0.53, pfhub.initial_c(10.0, 0.0)])


def test_f_chem():
    assert pfhub.f_chem(0.3) == 0.0
    assert pfhub.f_chem(0.7) == 0.0
    # 5 * 0.2^2 * 0.2^2
    assert pfhub.f_chem(0.5) == pytest.approx(0.008, rel=1e-14)
    # df_chem against a central difference
    c = np.linspace(0.0, 1.0, 11)
    h = 1e-6
    assert np.allclose(pfhub.df_chem(c), (pfhub.f_chem(c + h) - pfhub.f_chem(c - h)) / (2 * h), atol=1e-8)


def initial_free_energy(cells: int = 300, order: int = 3) -> float:
    """F(t=0) = int (f_chem + kappa/2 |grad c|^2) over the open square, composite Gauss-Legendre
    quadrature of the IC, gradient by central differences of pfhub.initial_c."""
    p = pfhub.PARAMS
    g, w = np.polynomial.legendre.leggauss(order)
    h = p.L / cells
    x = (np.arange(cells)[:, None] * h + (g + 1) * h / 2).ravel()
    wx = np.tile(w * h / 2, cells)
    X, Y = x[:, None], x[None, :]
    d = 1e-4
    cx = (pfhub.initial_c(X + d, Y) - pfhub.initial_c(X - d, Y)) / (2 * d)
    cy = (pfhub.initial_c(X, Y + d) - pfhub.initial_c(X, Y - d)) / (2 * d)
    density = pfhub.f_chem(pfhub.initial_c(X, Y)) + 0.5 * p.kappa * (cx ** 2 + cy ** 2)
    return float(wx @ density @ wx)


@pytest.fixture(scope="module")
def F0():
    return initial_free_energy()


def test_initial_free_energy(F0):
    # converged in the quadrature, and equal to 319.0433 (318.9726 chemical + 0.0706 gradient),
    # computed separately with the analytic gradient
    assert initial_free_energy(cells=200) == pytest.approx(F0, rel=1e-10)
    assert F0 == pytest.approx(319.0433, abs=1e-3)


def test_uploads_present():
    if not UPLOAD_FILES:
        pytest.skip(f"no upload CSVs in {pfhub.uploads_dir()} (see docs/pfhub/SOURCES.md)")
    for v in pfhub.VARIANTS:
        assert len(pfhub.uploads(v)) >= 3


@pytest.mark.parametrize("path", UPLOAD_FILES, ids=[p.stem for p in UPLOAD_FILES])
def test_upload_curve(path, F0):
    t, F = pfhub.read_csv(path)
    assert len(t) <= 310
    assert np.all(np.diff(t) > 0), "time not strictly increasing"
    assert np.all(np.isfinite(F)) and np.all(F > 0)
    # non-increasing, up to rises of 1e-5 F(0) (adaptive MOOSE runs have ~5e-7)
    assert np.max(np.diff(F), initial=0.0) <= 1e-5 * F0
    # starts at t <= 1 near F of the initial condition: the uploads' F(0) differ from the
    # continuous value by their discretisation (about +0.05 for the periodic jump of 1a) and,
    # when the first row is t = 1, by the early decay (about -0.2)
    assert t[0] <= 1.0
    assert F[0] == pytest.approx(F0, rel=1e-3)


def test_interpolation_spread_plateau(tmp_path):
    t = np.array([0.0, 1.0, 10.0, 100.0, 1000.0])
    F = np.array([320.0, 310.0, 200.0, 100.0, 99.95])
    assert pfhub.at(0.5, t, F) == pytest.approx(315.0)
    assert pfhub.at(np.sqrt(10.0), t, F) == pytest.approx(255.0)    # half-way in log t
    assert np.isnan(pfhub.at(2000.0, t, F))
    assert pfhub.plateau(t, F, rel=1e-3) == 100.0
    assert np.isnan(pfhub.plateau(t, F, rel=1e-6))
    for name, scale, tend in (("x", 1.0, 1000.0), ("y", 1.1, 10.0), ("z", 0.9, 1000.0)):
        rows = [(a, b * scale) for a, b in zip(t, F) if a <= tend]
        (tmp_path / f"1a_{name}.csv").write_text("time,free_energy\n" + "".join(f"{a},{b}\n" for a, b in rows))
    s = pfhub.spread("1a", [1.0, 100.0], directory=tmp_path)
    assert list(s["n"]) == [3, 2]
    assert s["min"][1] == pytest.approx(90.0) and s["max"][1] == pytest.approx(100.0)
    assert s["median"][0] == pytest.approx(310.0)
    assert list(pfhub.spread("1a", [1.0, 100.0], directory=tmp_path, exclude=("y",))["n"]) == [2, 2]
