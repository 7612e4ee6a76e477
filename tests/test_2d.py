"""Two dimensions on the same engine: a manufactured solution of the PFHub Cahn-Hilliard
equations (source from the strong form written here by hand, not from the model's forms), a
quasi-1D strip of gas-liquid-2d against the 1D gas-liquid scene, invariants (mass to round-off,
energy non-increasing), 1 rank = 2 ranks with periodic maps and with no-flux walls, and kill -9
+ restart on another rank count."""
import signal

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import dolfinx
from conftest import kill_after_checkpoint, run_cli, run_scenes, serial_only, summary
from engine import checkpoint, fields, records, scene, stepping
from engine.initial import interpolate_fields
from engine.loop import RunState, advance
from engine.problem import build

# --- manufactured solution, strong form by hand ---------------------------------------------
P = {"rho_s": 5.0, "c_alpha": 0.3, "c_beta": 0.7, "kappa": 2e-3, "M": 1.0}
T = 0.05


def c_exact(x, y, t, lib):
    """A smooth periodic composition on the unit square."""
    e = lib.exp(-2 * t) if lib is np else ufl.exp(-2 * t)
    return 0.5 + 0.12 * e * lib.cos(2 * np.pi * x) * lib.sin(2 * np.pi * y) + 0.05 * lib.cos(2 * np.pi * (x + y))


def fprime(c):
    """d/dc of rho_s (c - c_alpha)^2 (c_beta - c)^2, by hand."""
    a, b, r = P["c_alpha"], P["c_beta"], P["rho_s"]
    return 2 * r * (c - a) * (b - c) * (a + b - 2 * c)


def mms_error(n, degree):
    sets = [f"{k}={v}" for k, v in P.items()] + [
        "mesh.domain=[[0.0, 1.0], [0.0, 1.0]]", f"mesh.cells=[{n}, {n}]", f"mesh.degree={degree}",
        "time.t_end=0.05", "solver.rtol=1e-9", "solver.atol=1e-9", "solver.dt0=1e-6", "initial.amplitude=0.0"]
    sc = scene.load("pfhub-1a", sets)

    def source(v, p, time):
        X = ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(v[0]))
        tv = ufl.variable(time)
        c = c_exact(X[0], X[1], tv, ufl)
        mu = fprime(c) - P["kappa"] * ufl.div(ufl.grad(c))
        S = ufl.diff(c, tv) - ufl.div(P["M"] * ufl.grad(mu))
        return -S * v[0] * ufl.dx(metadata={"quadrature_degree": 3 * degree + 4})

    pb = build(sc, MPI.COMM_WORLD, source=source)
    interpolate_fields(pb, {"c": lambda x: c_exact(x[0], x[1], 0.0, np)})
    pb.solve_algebraic()
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, 1e-6)
    state = advance(RunState(problem=pb, ts=ts, x=x, t=0.0, t_end=T))
    assert state.status == "completed", state.reason
    X = ufl.SpatialCoordinate(pb.mesh)
    e = pb.u.sub(0) - c_exact(X[0], X[1], T, ufl)
    val = dolfinx.fem.assemble_scalar(dolfinx.fem.form(e ** 2 * ufl.dx(metadata={"quadrature_degree": 8})))
    ts.destroy()
    return np.sqrt(pb.comm.allreduce(val, op=MPI.SUM))


@pytest.mark.parametrize("degree,order,sizes", [(1, 2, (8, 16, 32)), (2, 3, (4, 8, 16))], ids=["P1", "P2"])
def test_mms_order_2d(degree, order, sizes):
    e = np.array([mms_error(n, degree) for n in sizes])
    rates = np.log2(e[:-1] / e[1:])
    print(f"P{degree}: L2 errors {e}, observed orders {rates}")
    assert np.all(rates > order - 0.2), (e, rates)


# --- the strip: 2D on one periodic row of cells = 1D ------------------------------------------
STRIP = ["Gamma1=1e-3", "time.t_end=0.01", "time.outputs=4", "solver.rtol=1e-6", "solver.atol=1e-6",
         "initial.grid=200"]


def test_strip_reproduces_1d(tmp_path_factory):
    one = scene.load("gas-liquid", STRIP + ["mesh.cells=200"])
    same_controller = [f"solver.petsc.{k}={v}" for k, v in one.solver["petsc"].items()]   # the 1D scene's
    base = run_scenes(tmp_path_factory, "strip", {
        "1d": one,
        "2d": scene.load("gas-liquid-2d", STRIP + same_controller + ["mesh.cells=[200, 1]",
                                                                     "mesh.domain=[[0.0, 1.0], [0.0, 0.005]]",
                                                                     "initial.axes=[0]"])})
    if MPI.COMM_WORLD.rank != 0:
        return
    t1, x1, v1 = fields.read(f"{base}/1d", "phi_g")
    t2, x2, v2 = fields.read(f"{base}/2d", "phi_g")
    bottom = np.isclose(x2[:, 1], 0.0)
    np.testing.assert_allclose(x2[bottom, 0], x1, atol=1e-12)
    np.testing.assert_allclose(v2[:, bottom], v2[:, ~bottom], atol=1e-12)   # constant across the strip
    err = np.max(np.abs(v2[-1, bottom] - v1[-1]))
    growth = np.max(np.abs(v1[-1] - v1[-1].mean())) / np.max(np.abs(v1[0] - v1[0].mean()))
    print(f"strip vs 1D: max |phi_g| difference {err:.2e} at t = 0.01 (perturbation grew {growth:.1f} x)")
    assert growth > 3                      # the dynamics is not trivial
    assert err < 1e-6                      # the same discrete system up to round-off and the error norm
    s1, s2 = records.read_summary(f"{base}/1d"), records.read_summary(f"{base}/2d")
    E1, E2 = s1["free_energy"][-1][1], s2["free_energy"][-1][1] / 0.005    # energy per unit strip width
    assert abs(E1 - E2) < 1e-6 * abs(E1)
    assert s1["metrics"][-1]["domains"] == s2["metrics"][-1]["domains"]


# --- invariants, partitions, restarts: small gas-liquid-2d and pfhub-1b runs -----------------
SMALL2D = ["gas-liquid-2d", "--set", "mesh.cells=[24, 24]", "--set", "initial.grid=24", "--set", "Gamma1=2e-3",
           "--set", "time.t_end=0.002", "--set", "time.outputs=4", "--set", "solver.rtol=1e-5",
           "--set", "solver.atol=1e-5", "--set", "solver.dt0=1e-6", "--quiet"]
WALLS = ["pfhub-1b", "--preset", "fast", "--set", "mesh.cells=[24, 24]", "--set", "time.t_end=60",
         "--set", "time.output_times=[20, 60]", "--set", "solver.rtol=1e-5", "--set", "solver.atol=1e-5", "--quiet"]


@pytest.fixture(scope="module")
def runs2d(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs2d")
    for name, args in (("periodic", SMALL2D), ("walls", WALLS)):
        for ranks in (None, 2):
            run_cli("run", *args, "--output", str(base / f"{name}-{ranks or 1}"), ranks=ranks)
    return base


@serial_only
@pytest.mark.parametrize("name,field,total", [("periodic", "phi_g", "gas"), ("walls", "c", "c")])
def test_2d_conserves_and_dissipates(runs2d, name, field, total):
    s = summary(runs2d / f"{name}-1")
    assert s["status"] == "completed"
    assert abs(s["conserved"]["relative_drift"][total]) < 1e-12       # round-off
    E = np.array(s["free_energy"])[:, 1]
    # at the time tolerance of these runs (1e-5) the discrete energy never rises
    assert np.all(np.diff(E) <= 1e-10 * abs(E[0])), np.diff(E).max()
    assert E[-1] < E[0]


@serial_only
@pytest.mark.parametrize("name,field", [("periodic", "phi_g"), ("walls", "c")])
def test_2d_serial_equals_two_ranks(runs2d, name, field):
    t1, x1, v1 = fields.read(runs2d / f"{name}-1", field)
    t2, x2, v2 = fields.read(runs2d / f"{name}-2", field)
    np.testing.assert_allclose(x1, x2, atol=1e-12)
    np.testing.assert_allclose(t1, t2, rtol=1e-12)
    change = np.max(np.abs(v1[-1] - v1[0]))
    diff = np.max(np.abs(v1 - v2))
    print(f"{name}: 1 vs 2 ranks max difference {diff:.2e} (change over the run {change:.2e})")
    assert diff < 1e-6 and change > 1e-3


@serial_only
def test_2d_periodic_images_agree(runs2d):
    """The periodic map: nodes on opposite faces carry the same value (planted bug: no map)."""
    t, x, v = fields.read(runs2d / "periodic-1", "phi_g")
    for a in (0, 1):
        lo, hi = np.isclose(x[:, a], 0.0), np.isclose(x[:, a], 1.0)
        other = 1 - a
        o_lo, o_hi = np.argsort(x[lo, other]), np.argsort(x[hi, other])
        np.testing.assert_allclose(v[-1][lo][o_lo], v[-1][hi][o_hi], atol=1e-12)
    # and the solution is not the no-flux one: the walls run differs at the boundary
    assert np.std(v[-1]) > 1e-3


@serial_only
def test_2d_kill9_restart_on_other_ranks(tmp_path):
    # tight time tolerance: the spinodal growth amplifies the restart's new BDF history
    # (max difference 2.2e-3, 1.6e-3, 2.2e-6 at rtol 1e-5, 1e-6, 1e-7), so only a tight run tells a
    # correct restart from a wrong one
    args = [a.replace("1e-5", "1e-7") for a in SMALL2D] + ["--set", "checkpoint.every_steps=10"]
    run_cli("run", *args, "--output", str(tmp_path / "reference"))
    out = tmp_path / "killed"
    rc = kill_after_checkpoint(args, out, min_step=100, ranks=2)
    assert rc == -signal.SIGKILL
    meta = records.read_meta(checkpoint.locate(out))
    assert 0 < meta["t"] < 0.002
    run_cli("run", "--restart", str(out), "--quiet")                   # 2 ranks -> 1
    s = summary(out)
    assert s["status"] == "completed" and s["ranks"] == 1
    assert abs(s["conserved"]["relative_drift"]["gas"]) < 1e-12
    _, _, v_ref = fields.read(tmp_path / "reference", "phi_g")
    t, _, v = fields.read(out, "phi_g")
    err = np.max(np.abs(v[-1] - v_ref[-1]))
    print(f"2D restart 2 -> 1 rank: max |phi_g - reference| = {err:.2e}")
    assert err < 1e-4
    # the free-energy history survives the kill (it is carried in the checkpoint)
    E = np.array(s["free_energy"])
    assert np.all(np.diff(E[:, 0]) > 0) and len(E) == s["steps"] + 1
