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


def _ell(c, band):
    """The tensile log of one principal value (docs/model.md): ln max(c, 1), or with band > 0
    ln(c) s^2 (3 - 2s), s = (c - 1)/band, for 1 < c < 1 + band."""
    s = np.clip((c - 1) / band, 0, 1) if band else (c > 1).astype(float)
    return np.where(c > 1, np.log(c) * s**2 * (3 - 2 * s), 0)


def _tension_oracle(F, D, varsigma, band=0.0):
    """(W+, W-) by the definition (docs/model.md), with numpy's eigenvalues of C = F^T F (any n):
    Tang's W+ = [sum_{c_i > 1} h(c_i) + varsigma log^2 max(J, 1)] / 2D, weighted by
    omega = t^2 (3 - 2t), t = min(log J^2 / sum_i ell(c_i), 1) (0 for J <= 1); W- = W_el - W+."""
    c = np.linalg.eigvalsh(np.swapaxes(F, -1, -2) @ F)
    J = np.linalg.det(F)
    W_el = (h(c).sum(-1) + varsigma * np.log(J) ** 2) / (2 * D)
    tang = (np.where(c > 1, h(c), 0).sum(-1) + varsigma * np.log(np.maximum(J, 1)) ** 2) / (2 * D)
    log_P = _ell(c, band).sum(-1)
    log_J2 = 2 * np.log(np.maximum(J, 1))
    t = np.where(J > 1, np.minimum(log_J2 / np.where(J > 1, np.maximum(log_P, 1e-300), 1), 1), 0)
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


def _split_functions(n, p):
    """W+ and W- of forms.energy.tension_compression on the in-plane C path, as numpy callables of
    the n x n entries of F (row by row)."""
    b = Batch(n * n)
    Fs = ufl.as_matrix([[b.symbols[n * i + j] for j in range(n)] for i in range(n)])
    F3 = ufl.as_matrix([[Fs[i, j] if i < n and j < n else (1.0 if i == j else 0.0) for j in range(3)]
                        for i in range(3)])
    s = energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=0, grad_phi_l=0, F=F3, stretches=None,
                     d=0, grad0_d=0, C=Fs.T * Fs)
    return [b.function(e) for e in energy.tension_compression(s, p)]


@pytest.mark.parametrize("n, band", [(2, 0.0), (3, 0.0), (2, 0.05), (3, 0.05)])
def test_tension_is_the_dilating_share(n, band):
    """W+ and W- of forms.energy.tension_compression (the in-plane C path) against the definition;
    uniaxial states give the paper's 1D split (W+ = W_el^0(J) for J > 1, 0 below), and nothing
    compressed (J <= 1) is tensile; with a dilation band too."""
    p = {"D": 2.0, "varsigma": 0.1, "dilation_split": 1, "dilation_band": band}
    plus, minus = _split_functions(n, p)
    F, lam = _deformations(np.random.default_rng(n), n)
    if band:                          # a principal value in the band beside a slightly compressed one
        rng = np.random.default_rng(10 + n)
        lam[600:1200, 0] = np.sqrt(1 + band * rng.uniform(0, 1, 600))
        lam[600:1200, -1] = np.exp(rng.uniform(-0.02, 0, 600))
        Q = np.linalg.qr(rng.normal(size=(600, n, n)))[0]
        F[600:1200] = np.swapaxes(Q, -1, -2) @ (lam[600:1200, :, None] * Q)
    args = [F[:, i, j] for i in range(n) for j in range(n)]
    got_plus, got_minus = plus(*args), minus(*args)
    want_plus, want_minus = _tension_oracle(F, p["D"], p["varsigma"], band)
    assert np.abs(got_plus - want_plus).max() < 1e-10
    assert np.abs(got_minus - want_minus).max() < 1e-10
    J = np.prod(lam, axis=-1)
    uni = slice(0, 300)
    w0 = (J[uni] ** 2 - 1 - 2 * np.log(J[uni]) + p["varsigma"] * np.log(J[uni]) ** 2) / (2 * p["D"])
    assert np.abs(got_plus[uni] - np.where(J[uni] > 1, w0, 0)).max() < 1e-12
    assert np.all(got_plus[J <= 1] == 0)
    mixed = (lam.max(-1) > 1) & (lam.min(-1) < 1) & (J > 1)
    assert mixed.sum() > 500 and np.all(got_plus[mixed] > 0)       # dilating shear: partly tensile
    if band:
        c = lam**2
        in_band = ((c > 1) & (c < 1 + band)).any(-1) & mixed
        assert in_band.sum() > 50                                   # the band is sampled


def _slopes_across_a_crossing(n, band, h=1e-6):
    """One-sided slopes of W+ along a path on which a principal value c_2 = 1 + e crosses 1 at
    e = 0 beside a tensile one (c_1 = 1.21) and, in 3D, a compressed one (c_3 = 0.94): dilated
    (J = 1.1 and 1.066), t = 1 at the crossing in 2D, t in (0, 1) in 3D. Rotated, so no axis is
    special."""
    p = {"D": 2.0, "varsigma": 0.1, "dilation_split": 1, "dilation_band": band}
    plus, _ = _split_functions(n, p)
    rng = np.random.default_rng(7)
    R = np.linalg.qr(rng.normal(size=(n, n)))[0]
    e = np.array([-h, 0.0, h])
    lam = np.stack([np.full(3, 1.1), np.sqrt(1 + e)] + [np.full(3, np.sqrt(0.94))] * (n - 2), -1)
    F = R @ (lam[..., None] * R.T)
    w = plus(*[F[:, i, j] for i in range(n) for j in range(n)])
    return (w[1] - w[0]) / h, (w[2] - w[1]) / h


def test_the_band_makes_the_3d_tension_smooth_where_a_middle_stretch_crosses_1():
    """Without the band t = log J^2 / log P has a kink where c_2 crosses 1 between a tensile and a
    compressed principal value (log P gains log c_2 there), so W+ is only C^0 and the stress
    jumps (the 3D stall of session 20); with dilation_band > 0 the one-sided slopes agree. In 2D
    a crossing is where t = 1 (omega'(1) = 0): smooth without the band."""
    left, right = _slopes_across_a_crossing(3, 0.0)
    assert abs(right - left) > 0.05 * abs(left)                  # the kink, O(1)
    left, right = _slopes_across_a_crossing(3, 0.01)
    assert abs(right - left) < 1e-3 * abs(left)
    left, right = _slopes_across_a_crossing(2, 0.0)
    assert abs(right - left) < 1e-3 * abs(left)
