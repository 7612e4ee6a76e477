"""The solid's floor (forms.energy.psi_floor, not in the paper) against its definition by hand:
per unit current volume floor_scale H(x), x = phi_s_floor J / (1 - phi0), where x > 1, else 0;
H(x) = x - 1 - log x. Its stress, derived by ufl.diff in the solver, is a pure pressure: with
psi = floor_scale J H(x) per reference volume, P = dpsi/dF = dpsi/dJ J F^-T and the Cauchy
stress sigma = P F^T / J = dpsi/dJ I = floor_scale (2 x - 2 - log x) I for x > 1 (dpsi/dJ =
floor_scale (H(x) + x H'(x)), H'(x) = 1 - 1/x). It must vanish below J_floor = (1 - phi0) /
phi_s_floor and for phi_s_floor = 0 (the paper's model), and resist the dilation (a tensile
stress, growing without bound as J -> infinity)."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from analysis.pointwise import Batch
from forms import energy

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: pointwise evaluation")

P = {"phi0": 0.5, "phi_s_floor": 5e-3, "floor_scale": 1e-2}


def _state(F):
    z = ufl.as_ufl(0.0)
    zero = ufl.zero((3,))
    return energy.State(phi_g=z, phi_l=z, phi_s=z, grad_phi_g=zero, grad_phi_l=zero, F=F,
                        stretches=None, d=z, grad0_d=zero)


def _floor_and_stress(params):
    """Batch callables of (F11, F22, F12, F21): the floor per unit reference volume and the two
    diagonal Cauchy stresses and one shear stress, all derived from psi_floor by ufl.diff."""
    b = Batch(4)
    a, d, o, q = b.symbols
    F = ufl.variable(ufl.as_matrix([[a, o, 0], [q, d, 0], [0, 0, 1]]))
    psi = energy.psi_floor(_state(F), params)
    sigma = ufl.diff(psi, F) * F.T / ufl.det(F)
    return [b.function(e) for e in (psi, sigma[0, 0], sigma[1, 1], sigma[0, 1])]


def _samples(rng, n=3000):
    """F = R diag(l1, l2) Q: J from 0.5 to 1000 (across J_floor = 100), shear included."""
    logs = rng.uniform(np.log(0.7), np.log(32.0), size=(n, 2))
    lam = np.exp(logs)
    def rot(t):
        return np.stack([np.stack([np.cos(t), -np.sin(t)], -1), np.stack([np.sin(t), np.cos(t)], -1)], -2)
    F = rot(rng.uniform(0, np.pi, n)) @ (lam[..., None] * rot(rng.uniform(0, np.pi, n)))
    return F


def test_floor_and_its_pressure_are_the_definition():
    F = _samples(np.random.default_rng(11))
    psi, s11, s22, s12 = _floor_and_stress(P)
    args = (F[:, 0, 0], F[:, 1, 1], F[:, 0, 1], F[:, 1, 0])
    J = np.linalg.det(F)
    x = P["phi_s_floor"] * J / (1 - P["phi0"])
    on = x > 1
    assert on.sum() > 500 and (~on).sum() > 500
    want_psi = np.where(on, P["floor_scale"] * J * (x - 1 - np.log(np.where(on, x, 1))), 0.0)
    want_p = np.where(on, P["floor_scale"] * (2 * x - 2 - np.log(np.where(on, x, 1))), 0.0)
    assert np.abs(psi(*args) - want_psi).max() < 1e-12 * max(1.0, np.abs(want_psi).max())
    assert np.abs(s11(*args) - want_p).max() < 1e-10
    assert np.abs(s22(*args) - want_p).max() < 1e-10
    assert np.abs(s12(*args)).max() < 1e-10
    assert np.all(want_p[on] > 0)          # tensile: it resists the dilation


def test_no_floor_is_the_paper_model():
    psi, s11, _, _ = _floor_and_stress({**P, "phi_s_floor": 0.0})
    F = _samples(np.random.default_rng(12))
    args = (F[:, 0, 0], F[:, 1, 1], F[:, 0, 1], F[:, 1, 0])
    assert np.all(psi(*args) == 0.0) and np.all(s11(*args) == 0.0)
