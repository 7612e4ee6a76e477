"""The tie of each cell's deformation to the porosity field (forms.energy.psi_tie, not in the
paper) against its definition by hand: per unit current volume tie_scale/2 ln(r)^2, r = phi_s J /
(1 - phi0) (the nodal solid fraction over the one the deformation leaves), so per reference
volume psi = tie_scale/2 J ln(r)^2. By hand, at fixed fractions: dpsi/dJ = tie_scale (ln r +
ln(r)^2/2), a pure pressure sigma = P F^T / J = dpsi/dJ I; at fixed F: dpsi/dphi_s = tie_scale
J ln(r)/phi_s. All three vanish at r = 1 (a deformation the porosity field agrees with: the tie
leaves resolved fields alone), and tie_scale = 0 drops the term (the paper's model)."""
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from analysis.pointwise import Batch
from engine import scene
from forms import energy

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: pointwise evaluation")

P = {"phi0": 0.5, "tie_scale": 0.1}


def _tie(params):
    """Batch callables of (F11, F22, F12, F21, phi_s): psi_tie per unit reference volume, the two
    diagonal Cauchy stresses, one shear stress and dpsi/dphi_s, derived by ufl.diff."""
    b = Batch(5)
    a, d, o, q, s = b.symbols
    F = ufl.variable(ufl.as_matrix([[a, o, 0], [q, d, 0], [0, 0, 1]]))
    phi_s = ufl.variable(s)
    z, zero = ufl.as_ufl(0.0), ufl.zero((3,))
    st = energy.State(phi_g=z, phi_l=1 - phi_s, phi_s=phi_s, grad_phi_g=zero, grad_phi_l=zero, F=F,
                      stretches=None, d=z, grad0_d=zero)
    psi = energy.psi_tie(st, params)
    sigma = ufl.diff(psi, F) * F.T / ufl.det(F)
    return [b.function(e) for e in (psi, sigma[0, 0], sigma[1, 1], sigma[0, 1], ufl.diff(psi, phi_s))]


def _samples(rng, n=3000):
    """F = R diag(l1, l2) Q (J from 0.5 to 1000, shear included) and phi_s around (1 - phi0)/J,
    a factor 1/20 to 20 off."""
    lam = np.exp(rng.uniform(np.log(0.7), np.log(32.0), size=(n, 2)))

    def rot(t):
        return np.stack([np.stack([np.cos(t), -np.sin(t)], -1), np.stack([np.sin(t), np.cos(t)], -1)], -2)
    F = rot(rng.uniform(0, np.pi, n)) @ (lam[..., None] * rot(rng.uniform(0, np.pi, n)))
    J = np.linalg.det(F)
    phi_s = np.minimum((1 - P["phi0"]) / J * np.exp(rng.uniform(-3, 3, n)), 0.99)
    return F, phi_s


def test_tie_and_its_stresses_are_the_definition():
    F, phi_s = _samples(np.random.default_rng(17))
    psi, s11, s22, s12, dphi = _tie(P)
    args = (F[:, 0, 0], F[:, 1, 1], F[:, 0, 1], F[:, 1, 0], phi_s)
    J = np.linalg.det(F)
    lr = np.log(phi_s * J / (1 - P["phi0"]))
    k = P["tie_scale"]
    assert np.abs(psi(*args) - k / 2 * J * lr ** 2).max() < 1e-12 * np.abs(k * J * lr ** 2).max()
    want_p = k * (lr + lr ** 2 / 2)
    assert np.abs(s11(*args) - want_p).max() < 1e-10
    assert np.abs(s22(*args) - want_p).max() < 1e-10
    assert np.abs(s12(*args)).max() < 1e-10
    assert np.abs(dphi(*args) - k * J * lr / phi_s).max() < 1e-9 * np.abs(k * J * lr / phi_s).max()


def test_tie_vanishes_where_the_porosity_agrees():
    """r = 1: no energy, no stress, no potential: the continuum model is unchanged."""
    F, _ = _samples(np.random.default_rng(18))
    J = np.linalg.det(F)
    keep = J > 1 - P["phi0"]
    F, J = F[keep], J[keep]
    args = (F[:, 0, 0], F[:, 1, 1], F[:, 0, 1], F[:, 1, 0], (1 - P["phi0"]) / J)
    for fn in _tie(P):          # round-off of ln(r) near 1, times J/phi_s up to 2e6
        assert np.abs(fn(*args)).max() < 1e-9


def test_no_tie_is_the_paper_model():
    from forms.models import three_phase_poromechanics as tpp
    assert energy.psi_tie(None, {**P, "tie_scale": 0.0}) == 0
    assert energy.psi_tie(None, {"phi0": 0.5}) == 0
    with pytest.raises(TypeError, match="tie_scale"):
        energy.psi_tie(None, {**P, "tie_scale": ufl.as_ufl(0.1)})
    assert "tie" in tpp.MODEL.terms and "tie_scale" in tpp.PARAMETERS


def test_the_tie_reaches_the_forms():
    """In a built box (the engine hands tie_scale to the forms as a number): the base state with
    the porosity field set a factor c off the one its uniform deformation leaves, phi_s = c phi_s0,
    so r = c everywhere and E(tie) - E(no tie) = tie_scale/2 ln(c)^2 L^2 (the integrand is
    constant: any quadrature is exact); c = 1 changes nothing."""
    from engine.initial import interpolate_fields
    from engine.problem import build
    L = 0.125

    def energy_of(tie, c):
        sc = scene.load("cavity-2d", [f"tie_scale={tie}", "mesh.cells=[4, 4]", "initial.amplitude=0.0"])
        p = sc.parameters
        phi_s0 = 1 - p["phi0"] + abs(p["phi_star"])    # the base state (u_s = 0)
        pb = build(sc, MPI.COMM_SELF)
        interpolate_fields(pb, {"phi_g": lambda x: 0.27 + 0 * x[0], "phi": lambda x: 1 - c * phi_s0 + 0 * x[0],
                                "d": lambda x: 0 * x[0], "u_s": lambda x: np.stack([0 * x[0], 0 * x[0]])})
        return pb.free_energy()

    for c in (0.8, 1.3):
        diff = energy_of(0.25, c) - energy_of(0.0, c)
        assert diff == pytest.approx(0.25 / 2 * np.log(c) ** 2 * L ** 2, rel=1e-9)
    assert energy_of(0.25, 1.0) == pytest.approx(energy_of(0.0, 1.0), rel=1e-13, abs=1e-15)
