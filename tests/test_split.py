"""The tension/compression split of the neo-Hookean shear part in 2D (forms.energy.shear_split:
invariants where the principal values of C lie on one side of 1, the closed-form eigenvalues
where they straddle it) against its definition evaluated with numpy's eigenvalues:
S+ = sum of h(c_i) over the principal values c_i > 1 of C, S- over those below,
h(c) = c - 1 - log c (Tang et al., appendix Solid Mechanics)."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from analysis.pointwise import Batch
from forms import energy

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: pointwise evaluation")


def h(c):
    return c - 1 - np.log(c)


def samples(rng, n=4000):
    """SPD C with principal values in (0.5, 2): all below 1, all above, straddling, equal, one at 1."""
    c = np.exp(rng.uniform(-0.7, 0.7, size=(n, 2)))
    c[:200, 1] = c[:200, 0]                      # equal principal values
    c[200:300, 1] = 1.0                          # on the switch (the uniaxial base state's lateral one)
    angle = rng.uniform(0, np.pi, n)
    R = np.stack([np.stack([np.cos(angle), -np.sin(angle)], -1), np.stack([np.sin(angle), np.cos(angle)], -1)], -2)
    return R @ (c[..., None] * np.swapaxes(R, -1, -2)), c


def test_shear_split_is_its_definition():
    b = Batch(3)
    a, d, o = b.symbols
    plus, minus = (b.function(e) for e in energy.shear_split(ufl.as_matrix([[a, o], [o, d]])))
    C, c = samples(np.random.default_rng(3))
    args = (C[:, 0, 0], C[:, 1, 1], C[:, 0, 1])
    want_plus = np.where(c > 1, h(c), 0).sum(-1)
    want_minus = np.where(c <= 1, h(c), 0).sum(-1)
    assert np.abs(plus(*args) - want_plus).max() < 1e-12
    assert np.abs(minus(*args) - want_minus).max() < 1e-12
    straddle = (c.max(-1) > 1) & (c.min(-1) < 1)
    assert straddle.sum() > 1000 and (~straddle).sum() > 1000


def _tension_oracle(F, D, varsigma):
    """(W+, W-) by the definition (docs/model.md), with numpy's eigenvalues of C = F^T F (any n):
    Tang's W+ = [sum_{c_i > 1} h(c_i) + varsigma log^2 max(J, 1)] / 2D, weighted by
    omega = t^2 (3 - 2t), t = log J^2 / sum_{c_i > 1} log c_i (0 for J <= 1); W- = W_el - W+."""
    c = np.linalg.eigvalsh(np.swapaxes(F, -1, -2) @ F)
    J = np.linalg.det(F)
    W_el = (h(c).sum(-1) + varsigma * np.log(J) ** 2) / (2 * D)
    tang = (np.where(c > 1, h(c), 0).sum(-1) + varsigma * np.log(np.maximum(J, 1)) ** 2) / (2 * D)
    log_P = np.where(c > 1, np.log(c), 0).sum(-1)
    t = np.where(J > 1, 2 * np.log(np.maximum(J, 1)) / np.where(J > 1, log_P, 1), 0)
    plus = t**2 * (3 - 2 * t) * tang
    return plus, W_el - plus


def _deformations(rng, n, count=3000):
    """F = R diag(lambda) Q with principal stretches in (0.6, 1.6): dilating and compressed, shear
    at J near 1, and uniaxial states (the 1D kinematics, lateral stretches exactly 1)."""
    lam = np.exp(rng.uniform(-0.5, 0.5, size=(count, n)))
    lam[:300, 1:] = 1.0                                           # uniaxial
    lam[300:600, -1] = 1 / np.prod(lam[300:600, :-1], axis=-1) * np.exp(rng.uniform(-1e-3, 1e-3, 300))
    Q = np.linalg.qr(rng.normal(size=(count, n, n)))[0]
    R = np.linalg.qr(rng.normal(size=(count, n, n)))[0]
    return R @ (lam[..., None] * Q), lam


@pytest.mark.parametrize("n", [2, 3])
def test_tension_is_the_dilating_share(n):
    """W+ and W- of forms.energy.tension_compression (the in-plane C path) against the definition;
    uniaxial states give the paper's 1D split (W+ = W_el^0(J) for J > 1, 0 below), and nothing
    compressed (J <= 1) is tensile."""
    b = Batch(n * n)
    Fs = ufl.as_matrix([[b.symbols[n * i + j] for j in range(n)] for i in range(n)])
    F3 = ufl.as_matrix([[Fs[i, j] if i < n and j < n else (1.0 if i == j else 0.0) for j in range(3)]
                        for i in range(3)])
    p = {"D": 2.0, "varsigma": 0.1, "dilation_split": 1}
    s = energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=0, grad_phi_l=0, F=F3, stretches=None,
                     d=0, grad0_d=0, C=Fs.T * Fs)
    plus, minus = (b.function(e) for e in energy.tension_compression(s, p))
    F, lam = _deformations(np.random.default_rng(n), n)
    args = [F[:, i, j] for i in range(n) for j in range(n)]
    got_plus, got_minus = plus(*args), minus(*args)
    want_plus, want_minus = _tension_oracle(F, p["D"], p["varsigma"])
    assert np.abs(got_plus - want_plus).max() < 1e-10
    assert np.abs(got_minus - want_minus).max() < 1e-10
    J = np.prod(lam, axis=-1)
    uni = slice(0, 300)
    w0 = (J[uni] ** 2 - 1 - 2 * np.log(J[uni]) + p["varsigma"] * np.log(J[uni]) ** 2) / (2 * p["D"])
    assert np.abs(got_plus[uni] - np.where(J[uni] > 1, w0, 0)).max() < 1e-12
    assert np.all(got_plus[J <= 1] == 0)
    mixed = (lam.max(-1) > 1) & (lam.min(-1) < 1) & (J > 1)
    assert mixed.sum() > 500 and np.all(got_plus[mixed] > 0)       # dilating shear: partly tensile
