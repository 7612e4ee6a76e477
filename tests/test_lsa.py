"""The linear stability analysis against the solver itself: the eigenvalues of the Jacobian
of the discretised periodic operator at the base state, and the growth of a single small
Fourier mode in the PDE solver. In-process, serial (dense eigenvalues)."""
import numpy as np
import pytest
import scipy.linalg
from mpi4py import MPI

from analysis import lsa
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


def test_lsa_equals_jacobian_eigenvalues():
    sc, pb = base_problem(256)
    x = pb.create_vector()
    pb.get_state(x)
    A = pb.create_matrix()

    def jac(shift):
        pb.ijacobian(None, 0.0, x, x * 0, shift, A, A)
        return A.convert("dense").getDenseArray().copy()

    Ju = jac(0.0)
    Jt = jac(1.0) - Ju
    s = scipy.linalg.eigvals(-Ju, Jt)
    s = s[np.isfinite(s)].real
    lin = lsa.Linearisation(sc.parameters, sc.energy_terms)
    m = lin.matrices()
    n = np.arange(1, 13)
    s_lsa = lsa.Linearisation.growth_rates(m, 2 * np.pi * n).real    # (12, 2)
    for row in s_lsa:
        for v in row:
            nearest = s[np.argmin(np.abs(s - v))]
            assert abs(nearest - v) < 0.01 * max(abs(v), 50.0), (v, nearest)
    r = lsa.derived(sc.parameters, sc.energy_terms)
    print(f"largest Jacobian eigenvalue {s.max():.6g}, LSA s* = {r.s_star:.6g}")
    assert abs(s.max() - r.s_star) < 0.01 * r.s_star          # most unstable discrete mode ~ s*


@pytest.mark.parametrize("n", [9, 20], ids=["unstable k=2pi*9", "stable k=2pi*20"])
def test_pde_single_mode_grows_at_lsa_rate(n):
    sc, pb = base_problem(512, ["solver.rtol=1e-8", "solver.atol=1e-10"])
    p = sc.parameters
    lin = lsa.Linearisation(p, sc.energy_terms)
    k = 2 * np.pi * n
    L = lsa.Linearisation.operator(lin.matrices(), [k])[0]
    w, V = np.linalg.eig(L)
    i = int(np.argmax(w.real))
    s_k, vec = float(w[i].real), V[:, i].real / np.abs(V[:, i].real).max()
    eps = 1e-6
    g0, f0 = p["S0"] * p["phi0"], p["phi0"] - abs(p["phi_star"])
    interpolate_fields(pb, {"phi_g": lambda x: g0 + eps * vec[0] * np.cos(k * x[0]),
                            "phi": lambda x: f0 + eps * (vec[0] + vec[1]) * np.cos(k * x[0])})
    pb.solve_algebraic()
    T = 2.0 / abs(s_k)
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, T / 1000)
    while ts.getTime() < T * (1 - 1e-12):
        ts.setTimeStep(min(ts.getTimeStep(), T - ts.getTime()))
        ts.step()
        assert ts.getConvergedReason() >= 0
    pb.set_state(x)
    V0, dofs = pb.W.sub(0).collapse()
    xs = V0.tabulate_dof_coordinates()[:, 0]
    amp = 2 * np.mean((pb.u.x.array[dofs] - g0) * np.cos(k * xs)) / (vec[0] * eps)
    rate = np.log(abs(amp)) / T
    ts.destroy()
    print(f"k = {k:.4g}: PDE growth rate {rate:.6g}, LSA s(k) = {s_k:.6g}")
    assert abs(rate - s_k) < 0.03 * abs(s_k), (rate, s_k)
