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
