"""The deforming skeleton in 2D/3D (model poromechanics, forms.eulerian, energy.shear_split).

Oracles outside the code: the principal values of C from numpy's eigensolver for the
tension/compression split; the 1D uniaxial reduction (forms.uniaxial, checked against the
printed Eqs. stressND in test_potentials) for uniaxial states; rigid rotations (frame
indifference); the 1D liquid-solid model for the strip; the linear consolidation equation
u_t = c u_xx (Terzaghi) for small strains."""
import dolfinx
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from conftest import (cli_runs_1_and_2_ranks, kill9_restart_on_one_rank, ranks_agree, run_scenes,
                      serial_only, summary)
from engine import fields, records, scene
from forms import energy, eulerian
from forms.uniaxial import effective_stress, uniaxial_state

P = {"phi0": 0.5, "Theta": 1e-4, "D": 2.0, "varsigma": 0.1, "kappa_c": 1e-2, "Lambda_d": 1e-3, "Gamma2": 1e-3}
MESHES = {n: (dolfinx.mesh.create_unit_square(MPI.COMM_WORLD, 1, 1) if n == 2 else
              dolfinx.mesh.create_unit_cube(MPI.COMM_WORLD, 1, 1, 1)) for n in (2, 3)}


def value(expr, n):
    """A spatially constant UFL expression evaluated on the unit square/cube."""
    return _compiled(expr, n)()


_FORMS = {}


def _compiled(expr, n):
    form = dolfinx.fem.form(expr * ufl.dx(domain=MESHES[n], metadata={"quadrature_degree": 0}))
    return lambda: MESHES[n].comm.allreduce(dolfinx.fem.assemble_scalar(form), op=MPI.SUM)


def _state(F, d=0):
    return energy.State(phi_g=0, phi_l=0, phi_s=0, grad_phi_g=ufl.zero((3,)), grad_phi_l=ufl.zero((3,)),
                        F=eulerian.embed_matrix(F), stretches=None, d=d, grad0_d=ufl.zero((3,)), C=F.T * F)


def split_of(Fm):
    """(W+, W-) of energy.tension_compression for the n x n deformation gradient Fm (numbers):
    compiled once per dimension, F a Constant."""
    n = Fm.shape[0]
    if n not in _FORMS:
        Fc = dolfinx.fem.Constant(MESHES[n], np.eye(n))
        Wp, Wm = energy.tension_compression(_state(ufl.as_matrix([[Fc[i, j] for j in range(n)] for i in range(n)])), P)
        _FORMS[n] = (Fc, _compiled(Wp, n), _compiled(Wm, n))
    Fc, Wp, Wm = _FORMS[n]
    Fc.value[:] = Fm
    return Wp(), Wm()


def split_oracle(Fm):
    """The split from the eigenvalues of C = F^T F (numpy) and the neo-Hookean W_el in stretches."""
    c = np.linalg.eigvalsh(Fm.T @ Fm)
    J = np.linalg.det(Fm)
    h = c - 1 - np.log(c)
    vol = lambda j: P["varsigma"] * np.log(j) ** 2   # noqa: E731
    Wp = (h[c > 1].sum() + vol(max(J, 1.0))) / (2 * P["D"])
    Wm = (h[c < 1].sum() + vol(min(J, 1.0))) / (2 * P["D"])
    return Wp, Wm


def samples(n, seed=3):
    rng = np.random.default_rng(seed)
    out = [np.eye(n) + 0.3 * rng.standard_normal((n, n)) for _ in range(8)]
    out = [F if np.linalg.det(F) > 0.2 else F @ np.diag([-1] + [1] * (n - 1)) for F in out]
    out += [np.diag([1.3] + [0.8] * (n - 1)), np.diag([0.7] + [1.2] * (n - 1)),    # coincident pairs
            np.eye(n) * 1.1, np.eye(n) * 0.9]                                     # all equal
    if n == 3:
        out += [np.diag([1.2, 1.2, 0.7]), np.diag([0.8, 0.8, 1.4])]
    return [F for F in out if np.linalg.det(F) > 0]


@pytest.mark.parametrize("n", [2, 3])
def test_split_against_eigenvalues(n):
    """energy.shear_split (invariants where the c_i lie on one side of 1, the lone eigenvalue
    where they straddle it) against numpy's eigenvalues, including coincident eigenvalues."""
    for F in samples(n):
        got, want = split_of(F), split_oracle(F)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12, err_msg=f"F = {F.tolist()}")


@pytest.mark.parametrize("n", [2, 3])
def test_split_frame_indifferent(n):
    """A rigid rotation R F changes neither W+ nor W-."""
    rng = np.random.default_rng(5)
    for F in samples(n)[:6]:
        A = rng.standard_normal((n, n))
        Q, _ = np.linalg.qr(A)
        Q = Q if np.linalg.det(Q) > 0 else -Q if n % 2 else Q @ np.diag([-1] + [1] * (n - 1))
        np.testing.assert_allclose(split_of(Q @ F), split_of(F), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n", [2, 3])
def test_uniaxial_equals_1d(n):
    """F = diag(J, 1, ...): the tensor-form W+, W-, elastic energy and stress sigma'_xx equal the
    1D uniaxial ones (forms.uniaxial, which test_potentials checks against Eq. stressND), on both
    sides of J = 1, damaged or not."""
    mesh = MESHES[n]
    Jc, dc = dolfinx.fem.Constant(mesh, 1.0), dolfinx.fem.Constant(mesh, 0.0)
    Jv = ufl.variable(Jc)
    F = ufl.as_matrix([[Jv if (i, j) == (0, 0) else float(i == j) for j in range(n)] for i in range(n)])
    s_n = _state(F, dc)
    phi = 1 - (1 - P["phi0"]) / Jc          # the porosity of this J in 1D (Eq. Incompressibility)
    s_1 = uniaxial_state(0, phi, 0, 0, dc, 0, P, solid=True)
    pairs = [(_compiled(a, n), _compiled(b, n)) for a, b in
             zip(energy.tension_compression(s_n, P), energy.tension_compression(s_1, P))]
    # sigma'_xx = (1/J) dpsi/dF F^T = dpsi/dF_xx at F = diag(J, 1, ...)
    pairs.append((_compiled(ufl.diff(energy.psi_elastic(s_n, P), Jv), n),
                  _compiled(effective_stress(phi, dc, P), n)))
    for J in (0.6, 0.95, 1.0, 1.05, 3.0, 40.0):
        for d in (0.0, 0.7):
            Jc.value, dc.value = J, d
            for a, b in pairs:
                assert a() == pytest.approx(b(), rel=1e-10, abs=1e-13), (J, d)


# --- small strains: linear consolidation (Terzaghi's equation) -------------------------------
LINEAR = ["Q0=0", "kappa_c=1e4", "Gamma2=1e-6", "Lambda_d=1e-8", "solver.rtol=1e-8", "solver.atol=1e-10",
          "solver.dt0=1e-5", "time.first_output=0.01", "time.outputs=2"]


def consolidate(dim, A=1e-4, T=0.1, n=40):
    """Relax u_s = A sin(pi x) e_x (no inflow, drained right face, damage off: kappa_c large).
    Returns (mode amplitude at T, the problem)."""
    from engine.initial import interpolate_fields
    from engine.loop import RunState, advance
    from engine.problem import build
    from engine import stepping
    mesh = ["mesh.cells=40", "mesh.domain=[0.0, 1.0]"] if dim == 1 else \
        [f"mesh.cells=[{n}, 1]", "mesh.domain=[[0.0, 1.0], [0.0, 0.025]]"]
    sc = scene.load("compaction-2d", LINEAR + mesh + [f"time.t_end={T}"])
    pb = build(sc, MPI.COMM_WORLD)
    interpolate_fields(pb, {"u_s": lambda x: np.vstack([A * np.sin(np.pi * x[0])] + [0 * x[0]] * (dim - 1)),
                            "phi": sc.parameters["phi0"]})
    pb.solve_algebraic()
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, 1e-5)
    E0 = pb.free_energy()
    solid0 = pb.conserved()["solid"]
    state = advance(RunState(problem=pb, ts=ts, x=x, t=0.0, t_end=T))
    assert state.status == "completed", state.reason
    pb.set_state(x)
    X = ufl.SpatialCoordinate(pb.mesh)
    us = ufl.split(pb.u)[0]
    amp = 2 * dolfinx.fem.assemble_scalar(dolfinx.fem.form(us[0] * ufl.sin(ufl.pi * X[0]) * ufl.dx(metadata={"quadrature_degree": 6})))
    width = 1.0 if dim == 1 else 0.025
    amp = pb.comm.allreduce(amp, op=MPI.SUM) / width
    ts.destroy()
    return amp, pb, E0, solid0


@pytest.mark.parametrize("dim", [1, 2])
def test_linear_consolidation(dim):
    """Small strains: u_t = phi0 [M u_xx - Gamma2 (1 - phi0)^2 u_xxxx] with M = (2 + varsigma)/D
    the uniaxial modulus of W_el at J = 1 (continuity u_t = -w_l = phi0 dmu/dx; equilibrium
    dmu/dx = d(sigma' + K)/dx + dPsi_l/dx). A sin(pi x) mode decays at
    s = phi0 pi^2 (M + Gamma2 (1 - phi0)^2 pi^2). The energy falls, the solid is conserved."""
    A, T = 1e-4, 0.1
    amp, pb, E0, solid0 = consolidate(dim, A, T)
    p = pb.scene.parameters
    M = (2 + p["varsigma"]) / p["D"]
    k = np.pi
    s = p["phi0"] * k**2 * (M + p["Gamma2"] * (1 - p["phi0"]) ** 2 * k**2)
    want = A * np.exp(-s * T)
    print(f"{dim}D: amplitude {amp:.6e}, Terzaghi {want:.6e} (decay {amp / A:.4f}), rel. error {amp / want - 1:.2e}")
    assert abs(amp / want - 1) < 5e-4            # measured 5e-5 (1D), 7e-5 (2D); strain 3e-4
    assert amp / A < 0.65                        # it did decay
    assert pb.free_energy() < E0
    assert abs(pb.conserved()["solid"] / solid0 - 1) < 1e-9


# --- the 2D strip against the 1D compaction scene ---------------------------------------------
STEADY = ["Gamma2=1e-3", "time.outputs=6"]


@pytest.fixture(scope="module")
def strip_runs(tmp_path_factory):
    return run_scenes(tmp_path_factory, "strip", {
        "1d": scene.load("compaction", STEADY + ["mesh.cells=200"]),
        "2d": scene.load("compaction-2d", STEADY + ["mesh.cells=[100, 1]", "mesh.domain=[[0.0, 1.0], [0.0, 0.01]]"])})


def test_strip_steady_state_equals_1d(strip_runs):
    """compaction-2d on a 100 x 1 strip of Q3 cells (rollers) reaches the steady state of the 1D
    compaction scene (model liquid-solid, phi and d unknowns, no u_s, 200 P1 cells): measured RMS
    against the sharp-interface solution 0.05079 against 0.05076, packing edge 0.17243 against
    0.17238, profiles within 5.7e-4 (the 1D model's own mesh error at 200 cells is 1.7e-4 away
    from the edge). With u_s in Q2 (mesh.degree = 1) the strip was 3 % off in RMS."""
    if MPI.COMM_WORLD.rank != 0:
        return
    s1, s2 = records.read_summary(f"{strip_runs}/1d"), records.read_summary(f"{strip_runs}/2d")
    assert s1["status"] == s2["status"] == "completed"
    assert "steady state" in s2["reason"]
    m1, m2 = s1["metrics"][-1], s2["metrics"][-1]
    print(f"1D: {m1['rms_sharp_interface']:.5f}, delta {m1['delta']:.5f}; strip: {m2['rms_sharp_interface']:.5f}, "
          f"delta {m2['delta']:.5f}")
    assert abs(m2["rms_sharp_interface"] / m1["rms_sharp_interface"] - 1) < 5e-3
    assert abs(m2["delta"] - m1["delta"]) < 5e-4
    t1, x1, v1 = fields.read(f"{strip_runs}/1d", "phi")
    t2, x2, v2 = fields.read(f"{strip_runs}/2d", "phi")
    bottom = np.isclose(x2[:, 1], 0.0)
    np.testing.assert_allclose(v2[:, bottom], v2[:, ~bottom], atol=1e-9)   # uniform across the strip
    diff = np.max(np.abs(v2[-1, bottom] - np.interp(x2[bottom, 0], x1, v1[-1])))
    print(f"steady phi: max |strip - 1D| = {diff:.2e}")
    assert diff < 2e-3


def test_strip_transient_equals_1d(strip_runs):
    """On the way to the steady state (the output times both runs reach) the strip's porosity
    follows the 1D liquid-solid model: the solid moves (v_s = F du_s/dt, finite strains up to
    J ~ 600 at the inlet) as the 1D model's phi_s is transported."""
    if MPI.COMM_WORLD.rank != 0:
        return
    t1, x1, v1 = fields.read(f"{strip_runs}/1d", "phi")
    t2, x2, v2 = fields.read(f"{strip_runs}/2d", "phi")
    bottom = np.isclose(x2[:, 1], 0.0)
    common = [(i, j) for i, a in enumerate(t1) for j, b in enumerate(t2) if np.isclose(a, b) and 0 < a < 0.99 * min(t1[-1], t2[-1])]
    assert len(common) >= 2
    for i, j in common:
        diff = np.max(np.abs(v2[j, bottom] - np.interp(x2[bottom, 0], x1, v1[i])))
        change = np.max(np.abs(v1[i] - v1[0]))
        print(f"t = {t1[i]:.4g}: max |strip - 1D| = {diff:.2e} (phi changed by {change:.3f})")
        assert diff < 0.015 * change               # measured at most 0.5 %


def test_strip_conserves_solid(strip_runs):
    if MPI.COMM_WORLD.rank != 0:
        return
    s = records.read_summary(f"{strip_runs}/2d")
    print(s["conserved"])
    assert abs(s["conserved"]["relative_drift"]["solid"]) < 1e-8


# --- a genuinely 2D run: the inlet scene on a coarse mesh, 1 and 2 ranks ----------------------
# degree 1 (u_s in Q2) on 8 x 8 cells: this checks ranks and restarts, not accuracy
INLET = ["inlet-2d", "--set", "mesh.cells=[8, 8]", "--set", "mesh.degree=1", "--set", "time.t_end=0.3", "--set", "time.outputs=3",
         "--set", "solver.rtol=1e-5", "--set", "solver.atol=1e-5", "--quiet"]


@pytest.fixture(scope="module")
def inlet_runs(tmp_path_factory):
    return cli_runs_1_and_2_ranks(tmp_path_factory, "inlet", INLET)


@serial_only
def test_inlet_serial_equals_two_ranks_and_conserves(inlet_runs):
    s1, s2 = summary(inlet_runs / "r1"), summary(inlet_runs / "r2")
    assert s1["status"] == s2["status"] == "completed"
    assert abs(s1["conserved"]["relative_drift"]["solid"]) < 1e-9
    ranks_agree(inlet_runs, ("phi_s", "d", "X_0", "X_1"), 1e-8, 1e-3)
    t, x, phi_s = fields.read(inlet_runs / "r1", "phi_s")
    inlet = np.argmin(np.hypot(x[:, 0], x[:, 1] - 0.5))
    assert phi_s[-1][inlet] < 0.35 < phi_s[0][inlet]    # the packing opens at the inlet


@serial_only
def test_inlet_kill9_restart_on_one_rank(inlet_runs, tmp_path):
    """kill -9 of a 2-rank inlet-2d run after a checkpoint, restart on 1 rank: the vector field
    u_s and the Q2/Q1 fields come back from the checkpoint and the run ends where the unbroken
    one does (to the time tolerance: the restart begins a new BDF history)."""
    kill9_restart_on_one_rank(INLET, tmp_path / "killed", inlet_runs / "r1", ("phi_s", "X_0"), 1e-3)


def test_column_3d_equals_1d(tmp_path_factory):
    """compaction-3d on a 20 x 1 x 1 column (rollers on the four long faces) = the same model on
    an interval with 20 cells: the 3D kinematics (3 x 3 F, the 3D split) reduce to the 1D ones;
    the solution is uniform across the column, and equal to the 1D one to the time tolerance
    (the time-error norm counts the transverse components of u_s, which are zero, so the step
    sequences differ)."""
    # degree 1: both sides share the discretisation, and the 3D Q3 kernel takes ~3 minutes to compile
    sets = ["Gamma2=1e-2", "time.t_end=0.05", "time.outputs=2", "solver.rtol=1e-6", "solver.atol=1e-6",
            "mesh.degree=1"]
    base = run_scenes(tmp_path_factory, "column", {
        "3d": scene.load("compaction-3d", sets + ["mesh.cells=[20, 1, 1]", "mesh.domain=[[0, 1], [0, 0.05], [0, 0.05]]"]),
        "1d": scene.load("compaction-3d", sets + ["mesh.cells=20", "mesh.domain=[0, 1]"])})
    if MPI.COMM_WORLD.rank != 0:
        return
    t1, x1, v1 = fields.read(f"{base}/1d", "phi")
    t3, x3, v3 = fields.read(f"{base}/3d", "phi")
    corner = np.isclose(x3[:, 1], 0) & np.isclose(x3[:, 2], 0)
    for other in ((0.05, 0), (0, 0.05), (0.05, 0.05)):
        o = np.isclose(x3[:, 1], other[0]) & np.isclose(x3[:, 2], other[1])
        np.testing.assert_allclose(v3[:, o], v3[:, corner], atol=1e-10)
    change, diff = np.max(np.abs(v1[-1] - v1[0])), np.max(np.abs(v3[-1, corner] - v1[-1]))
    print(f"3D column vs 1D: {diff:.1e} (change {change:.2e})")
    assert change > 1e-2 and diff < 5e-5     # measured 6.4e-6 at the time tolerance 1e-6, 5.4e-7 at 1e-8


# --- the mechanics block for AMG: rigid-body near-nullspace ----------------------------------
@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_body_modes_span_rigid_motions(dim):
    """The near-nullspace attached to the 'mech' split spans the rigid motions of u_s: the
    translations and rotations interpolated by dolfinx onto u_s's element lie in the span of
    the (orthonormal) modes; 3 modes in 2D, 6 in 3D."""
    from engine.problem import build
    from engine.stepping import rigid_body_modes
    name, cells = ("inlet-2d", "mesh.cells=[3, 2]") if dim == 2 else ("compaction-3d", "mesh.cells=[3, 2, 2]")
    sc = scene.load(name, [cells, "mesh.degree=1"] + ([] if dim == 2 else ["mesh.domain=[[0, 1], [0, 1], [0, 1]]"]))
    pb = build(sc, MPI.COMM_WORLD)
    dofs = pb.field_dofs("u_s")
    dofs = np.sort(dofs[dofs < pb.n_owned()])
    nsp = rigid_body_modes(pb, "u_s", dofs)
    modes = [v.getArray(readonly=True).copy() for v in nsp.getVecs()]
    assert len(modes) == (3 if dim == 2 else 6)
    gram = np.array([[MPI.COMM_WORLD.allreduce(a @ b) for b in modes] for a in modes])
    np.testing.assert_allclose(gram, np.eye(len(modes)), atol=1e-12)
    c = [0.3, -0.2, 0.5][:dim]
    motions = [lambda x, i=i: np.vstack([np.full(x.shape[1], float(i == j)) for j in range(dim)]) for i in range(dim)]
    if dim == 2:
        motions.append(lambda x: np.vstack([-(x[1] - c[1]), x[0] - c[0]]))
    else:
        w = np.array([0.4, -1.0, 0.7])     # a rotation about c: w x (x - c)
        motions.append(lambda x: np.cross(w, (x[:3].T - c)).T)
    for motion in motions:
        fn = dolfinx.fem.Function(pb.W)
        fn.sub(0).interpolate(motion)
        v = fn.x.array[dofs]
        rest = v - sum(MPI.COMM_WORLD.allreduce(v @ m) * m for m in modes)
        norm = np.sqrt(MPI.COMM_WORLD.allreduce(v @ v))
        assert np.sqrt(MPI.COMM_WORLD.allreduce(rest @ rest)) < 1e-10 * norm


def test_fieldsplit_equals_direct(tmp_path_factory):
    """solver.linear = fieldsplit (Schur complement of mech by GAMG with the near-nullspace)
    solves the same Newton systems as LU: inlet-2d on 6 x 6 to t = 0.002, the same fields."""
    sets = ["mesh.cells=[6, 6]", "mesh.degree=1", "time.t_end=0.002", "time.outputs=1"]
    base = run_scenes(tmp_path_factory, "fs", {linear: scene.load("inlet-2d", sets + [f"solver.linear={linear}"])
                                               for linear in ("direct", "fieldsplit")})
    if MPI.COMM_WORLD.rank != 0:
        return
    s = records.read_summary(f"{base}/fieldsplit")
    assert s["linear_iterations"] > 2 * s["newton_iterations"]      # it did iterate
    for name in ("phi_s", "X_0", "mu_l"):
        t1, x1, v1 = fields.read(f"{base}/direct", name)
        t2, x2, v2 = fields.read(f"{base}/fieldsplit", name)
        np.testing.assert_allclose(t1, t2)
        print(f"{name}: |fieldsplit - direct| = {np.max(np.abs(v1 - v2)):.1e}")
        np.testing.assert_allclose(v2, v1, atol=1e-7)


# --- a closed 2D packing relaxes: the free energy never rises ---------------------------------
def test_energy_non_increasing_2d():
    """inlet-2d (6 x 6 Q2 cells) injects to t = 0.1 (a compacted, damaged, genuinely 2D state,
    J up to ~2 at the inlet), then the inflow stops (Q0 = 0; the right face stays drained at
    mu_l = 0, where the boundary work mu_l w_l.n vanishes): dE/dt = -integral phi |grad mu_l|^2
    <= 0, so E falls at every accepted step while the packing relaxes; the solid is conserved.
    (A displacement imposed out of equilibrium is not a consistent initial state of the DAE:
    equilibrium is algebraic in u_s, and a non-gradient div sigma' cannot be balanced by mu_l.)"""
    from engine.loop import RunState, advance
    from engine.problem import build
    from engine import stepping
    from engine.initial import interpolate_fields
    sc = scene.load("inlet-2d", ["mesh.cells=[6, 6]", "mesh.degree=1", "solver.rtol=1e-5", "solver.atol=1e-5"])
    pb = build(sc, MPI.COMM_WORLD)
    interpolate_fields(pb, {"phi": sc.parameters["phi0"]})
    pb.solve_algebraic()
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, 1e-6)
    state = advance(RunState(problem=pb, ts=ts, x=x, t=0.0, t_end=0.1))
    assert state.status == "completed", state.reason
    pb.constants["Q0"].value = 0.0
    energies = [pb.free_energy()]
    solid0 = pb.conserved()["solid"]

    class Record:
        def accepted(self, state):
            energies.append(state.problem.free_energy())

    state.t_end = 0.4
    state = advance(state, hooks=[Record()])
    ts.destroy()
    assert state.status == "completed", state.reason
    e = np.array(energies)
    rises = np.diff(e)
    print(f"{len(e) - 1} steps: E {e[0]:.6e} -> {e[-1]:.6e}, largest change {rises.max():.1e}")
    assert len(e) > 5
    assert e[-1] < 0.99 * e[0]                    # it relaxed
    assert rises.max() <= 1e-12 * abs(e[0])
    assert abs(pb.conserved()["solid"] / solid0 - 1) < 1e-10
