"""The linear stability analysis (analysis/lsa.py) against the solver itself: the eigenvalues
of the Jacobian of the discretised periodic operator at the base state, and the growth of a
single small Fourier mode in the PDE solver. In-process, serial (dense eigenvalues).

Both compare with s at the discrete wave number k_h = (2/h) sin(k h/2), not at k: with P1
elements, the lumped mass and exactly integrated gradients a Fourier mode is an exact
eigenvector of the discrete operator, whose symbol is k_h^2 (tests/test_lsa_closed_form.py,
docs/lsa.md). The Jacobian eigenvalues are then s(k_h) to round-off; against s(k) they would
differ by the O(h^2) discretisation error (0.98 % at 256 cells, n = 12), which an earlier
version of this test allowed with a 1 % tolerance. The PDE growth rate is measured over
[T/2, T] (after the start-up transient), with time tolerance 1e-10; its deviation from s(k_h)
shrinks with the tolerance (n = 9: 2.5e-4, 7.8e-5, 4.2e-5 at 1e-9, 1e-10, 1e-11; n = 20:
3.5e-4, 7.9e-5 at 1e-10, 1e-11), so 1e-3 is that study's value at 1e-10 with a margin of 3;
the continuum s(k) differs by 0.26 % (n = 9) and 18 % (n = 20) at 128 cells."""
import numpy as np
import pytest
from mpi4py import MPI

from analysis import lsa
from conftest import jacobian_eigenvalues, step_to
from engine import scene, stepping
from engine.initial import interpolate_fields
from engine.problem import build

pytestmark = pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="dense serial eigenvalue problem")


def base_problem(cells, extra=()):
    sc = scene.load("cavity", [f"mesh.cells={cells}", "initial.amplitude=0.0", *extra])
    pb = build(sc, MPI.COMM_SELF)
    p = sc.parameters
    interpolate_fields(pb, {"phi_g": p["S0"] * p["phi0"], "phi": p["phi0"] - abs(p["phi_star"])})
    pb.solve_algebraic()
    return sc, pb


def k_h(n, cells):
    """The discrete wave number of mode n on a periodic mesh of `cells` P1 cells of [0, 1]."""
    return 2 * cells * np.sin(np.pi * np.asarray(n) / cells)


def test_lsa_equals_jacobian_eigenvalues():
    N = 64
    sc, pb = base_problem(N)
    s = jacobian_eigenvalues(pb)
    lin = lsa.Linearisation(sc.parameters, sc.energy_terms)
    m = lin.matrices()
    # every mode n = 0 .. N-1 (cos and sin of n and N - n share k_h), both branches
    s_lsa = np.sort(lsa.Linearisation.growth_rates(m, k_h(np.arange(N), N)).real.ravel())
    assert s.size == s_lsa.size == 2 * N
    err = np.abs(s - s_lsa).max() / np.abs(s_lsa).max()
    r = lsa.derived(sc.parameters, sc.energy_terms)
    print(f"{s.size} finite Jacobian eigenvalues = s(k_h) to {err:.1e} of max |s|; largest {s.max():.6g}, "
          f"LSA s* = {r.s_star:.6g}")
    assert err < 1e-9
    assert abs(s.max() - r.s_star) < 0.01 * r.s_star          # most unstable discrete mode ~ s*


@pytest.mark.parametrize("n", [9, 20], ids=["unstable k=2pi*9", "stable k=2pi*20"])
def test_pde_single_mode_grows_at_lsa_rate(n):
    N = 128
    sc, pb = base_problem(N, ["solver.rtol=1e-10", "solver.atol=1e-10"])
    p = sc.parameters
    lin = lsa.Linearisation(p, sc.energy_terms)
    k, kh = 2 * np.pi * n, float(k_h(n, N))
    L = lsa.Linearisation.operator(lin.matrices(), [kh])[0]
    w, V = np.linalg.eig(L)
    i = int(np.argmax(w.real))
    s_k, vec = float(w[i].real), V[:, i].real / np.abs(V[:, i].real).max()
    eps = 1e-4
    g0, f0 = p["S0"] * p["phi0"], p["phi0"] - abs(p["phi_star"])
    interpolate_fields(pb, {"phi_g": lambda x: g0 + eps * vec[0] * np.cos(k * x[0]),
                            "phi": lambda x: f0 + eps * (vec[0] + vec[1]) * np.cos(k * x[0])})
    pb.solve_algebraic()
    T = 2.0 / abs(s_k)
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, T / 1000)
    V0, dofs = pb.W.sub(0).collapse()
    xs = V0.tabulate_dof_coordinates()[:, 0]
    amp = {}
    for target in (T / 2, T):
        step_to(ts, target)
        pb.set_state(x)
        amp[target] = 2 * np.mean((pb.u.x.array[dofs] - g0) * np.cos(k * xs)) / (vec[0] * eps)
    rate = np.log(amp[T] / amp[T / 2]) / (T / 2)
    ts.destroy()
    s_cont = lsa.Linearisation.growth_rates(lin.matrices(), [k]).real.max()
    print(f"k = {k:.4g}: PDE growth rate {rate:.6g}, LSA s(k_h) = {s_k:.6g} (s(k) = {s_cont:.6g})")
    assert abs(rate - s_k) < 1e-3 * abs(s_k), (rate, s_k)
