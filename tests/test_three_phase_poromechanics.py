"""The three-phase model with the skeleton as a field (three-phase-poromechanics, scene
cavity-2d) against the 1D cavity model (three-phase: J eliminated, uniaxial kinematics, the
potentials from the 1D equilibrium; itself checked against the printed equations and the
finite-difference oracle).

A perturbation along x only makes the periodic box the 1D problem (the base state is
compressed uniaxially along x): on an interval and on a strip one cell wide the cavities that
open must be the 1D model's, in number, packing and width. Both start from the same smooth
seeded perturbation (a Fourier series of 50 modes: white noise at the node scale is not
resolved by the Q3 element, and its undrained start moves the skeleton by the discretisation's
own incompatibility, measured 0.5 % in phi)."""
import numpy as np
import pytest
from mpi4py import MPI

from conftest import (cli_runs_1_and_2_ranks, kill9_restart_on_one_rank, ranks_agree, run_cli, run_scenes,
                      serial_only, step_to, summary)
from engine import records, scene

SMOOTH = ['initial.spectrum="modes"', "initial.modes=50"]
EARLY = SMOOTH + ["time.t_end=0.004", "time.output_times=[0.001, 0.002, 0.004]"]
#: the 1D cavity scene's damage length: the 1D reductions are compared there (cavity-2d's box uses
#: a resolved 1e-5; on the strip 1e-5 gives a second cavity 3 nodes narrower than 1D, docs/model.md)
PAPER_LAMBDA_D = scene.load("cavity").parameters["Lambda_d"]


@pytest.fixture(scope="module")
def interval_runs(tmp_path_factory):
    p = scene.load("cavity-2d").parameters     # its Theta, 1e-3 (the 1D scene's is 1e-4: docstring below)
    return run_scenes(tmp_path_factory, "tpp1d", {
        "uniaxial": scene.load("cavity", EARLY + [f"Theta={p['Theta']}", f"Lambda_d={PAPER_LAMBDA_D}"]),
        "eulerian": scene.load("cavity-2d", EARLY + ["mesh.domain=[0.0, 1.0]", "mesh.cells=400", "eta_s=0",
                                                     f"Lambda_d={PAPER_LAMBDA_D}"])})


def _by_time(summary):
    return {round(m["t"], 12): m for m in summary["metrics"]}


def test_interval_equals_the_1d_cavity_model(interval_runs):
    """400 Q3 cells against the scene's 1000 P1 cells at cavity-2d's Theta, through the
    cavities' opening (t = 1e-3: packing 0.674) to t = 4e-3. Measured (Theta = 1e-3): 6 = 6
    cavities at each time; packing 0.67412 / 0.67366, 0.69117 / 0.69112, 0.69156 / 0.69151; mean
    widths 0.0285 / 0.0283, 0.0308 / 0.0304, 0.0310 / 0.0304 (session 28; the Eulerian widths
    are counted on 401 output vertices: +-0.0025). At Theta = 1e-4 it agreed within 2e-4 and
    3 % with exact linear solves (session 28), and collapses at t = 9e-4 under cavity-2d's
    inexact Newton (session 30, docs/model.md). The gas and the solid conserved (1e-10), the
    free energy falls."""
    if MPI.COMM_WORLD.rank != 0:
        return
    s1, s2 = (records.read_summary(f"{interval_runs}/{k}") for k in ("uniaxial", "eulerian"))
    assert s1["status"] == s2["status"] == "completed", (s1["reason"], s2["reason"])
    m1, m2 = _by_time(s1), _by_time(s2)
    for t in (0.001, 0.002, 0.004):
        a, b = m1[t], m2[t]
        width = np.mean(b["cavity_areas"])          # an interval: the areas are lengths
        print(f"t = {t}: cavities {a['cavities']} / {b['cavities']}, packing {a['packing_phi_s']:.5f} / "
              f"{b['packing_phi_s']:.5f}, width {a['cavity_width_mean']:.4f} / {width:.4f}")
        assert b["cavities"] == a["cavities"] >= 4
        assert abs(b["packing_phi_s"] - a["packing_phi_s"]) < 1e-3
        assert abs(width / a["cavity_width_mean"] - 1) < 0.06
    for k in ("gas", "solid"):
        assert abs(s2["conserved"]["relative_drift"][k]) < 1e-10
    # the free energy falls: overall, and at every step (by more than 1e-10 |E|: engine.records.
    # energy_rises). Measured: none of 227 steps rises. With the forms before session 28 (the
    # semi-discrete law not exact: tests/test_energy_law.py) 7 of 276 rose, by up to 2.4e-5 |E|
    E = np.array([e for _, e in s2["free_energy"]])
    print("energy rises:", s2["energy_rises"], "of", len(E) - 1, "steps")
    assert E[-1] < E[0] - 0.1
    assert s2["energy_rises"]["steps"] == 0, s2["energy_rises"]
    assert np.all(np.diff(E) <= 1e-10 * np.abs(E).max())


# --- the quasi-1D strip: a 2D mesh, the state uniform across it, through the cavities' opening ----
STRIP_L = 0.256                        # two of the 1D scene's cavities; 250 Q3 cells per unit length
STRIP = SMOOTH[:1] + ["initial.modes=13", "time.t_end=0.002", "time.output_times=[0.0005, 0.001, 0.002]"]


# the base state compressed uniaxially along x: the 1D state itself; the 1D model has no skeleton viscosity
ON_STRIP = STRIP + [f"mesh.domain=[[0.0, {STRIP_L}], [0.0, 0.004]]", "mesh.cells=[64, 1]", "initial.axes=[0]",
                    "lambda_lat=1", "eta_s=0"]
UNIAXIAL_STRIP = STRIP + [f"mesh.domain=[0.0, {STRIP_L}]", "mesh.cells=256", f"Lambda_d={PAPER_LAMBDA_D}"]


@pytest.fixture(scope="module")
def strip_runs(tmp_path_factory):
    p = scene.load("cavity-2d").parameters
    return run_scenes(tmp_path_factory, "tppstrip", {
        "uniaxial": scene.load("cavity", UNIAXIAL_STRIP + [f"Theta={p['Theta']}"]),
        "eulerian": scene.load("cavity-2d", ON_STRIP + [f"Lambda_d={PAPER_LAMBDA_D}"]),
        "local": scene.load("cavity-2d-local", ON_STRIP)})


@serial_only
@pytest.mark.parametrize("run", ["eulerian", "local"])
def test_strip_equals_the_1d_cavity_scene(strip_runs, run):
    """cavity-2d (and cavity-2d-local: the damage eliminated) on a strip one Q3 cell wide,
    64 x 1 cells on [0, 0.256] x [0, 0.004], the perturbation along x only, against the 1D
    cavity scene (P1, the same cells per unit length as its 1000 on the unit interval, the same
    seeded modes and parameters, cavity-2d's Theta) through the opening of its two cavities to
    t = 0.002. Measured (field / local / 1D): 2 / 2 / 2 cavities at 5e-4, 1e-3, 2e-3; packing at
    1e-3 0.69125 / 0.69122 / 0.69123, at 2e-3 0.69191 / 0.69208 / 0.69231; widths 0.0155, 0.0272
    / 0.015, 0.027 (the 1D widths at 256, 512, 1024 cells equal to their node spacing 1e-3:
    tolerance 1.5e-3 each). At the 1D model's Theta = 1e-4 it failed at t = 8.4e-4 with the forms
    before session 28; it runs now (the next test)."""
    if MPI.COMM_WORLD.rank == 0:
        _assert_strip_is_the_1d_model(strip_runs, run)


def _assert_strip_is_the_1d_model(base, run):
    """The strip's run against the 1D model's (base/uniaxial): 2 = 2 cavities at each output, and
    once formed the packing within 1e-3 and each width within 1.5e-3; the gas and solid conserved."""
    s1, s2 = (records.read_summary(f"{base}/{k}") for k in ("uniaxial", run))
    assert s1["status"] == s2["status"] == "completed", (s1["reason"], s2["reason"])
    m1, m2 = _by_time(s1), _by_time(s2)
    for t in (0.0005, 0.001, 0.002):
        a, b = m1[t], m2[t]
        widths = sorted(area / 0.004 for area in b["cavity_areas"])
        print(f"t = {t}: cavities {a['cavities']} / {b['cavities']}, packing {a['packing_phi_s']:.5f} / "
              f"{b['packing_phi_s']:.5f}, widths {sorted(a['cavity_widths'])} / {np.round(widths, 4)}")
        assert b["cavities"] == a["cavities"] == 2
        if t >= 0.001:                   # formed (at 5e-4 the cavities are still opening)
            assert abs(b["packing_phi_s"] - a["packing_phi_s"]) < 1e-3
            assert np.allclose(widths, sorted(a["cavity_widths"]), atol=1.5e-3)
    for k in ("gas", "solid"):
        assert abs(s2["conserved"]["relative_drift"][k]) < 1e-10


@serial_only
def test_strip_at_the_papers_theta_equals_the_1d_cavity_scene(tmp_path_factory):
    """The same strip at the 1D scene's (the paper's) Theta = 1e-4, against the 1D model at that
    Theta. With the forms before session 28 it failed at t = 8.4e-4 (the layers that span the
    strip are slip planes held by Theta alone). Measured (session 29, strip / 1D): 2 / 2 cavities
    at 5e-4, 1e-3, 2e-3; packing 0.69262 / 0.69263 at 1e-3, 0.6936 / 0.69388 at 2e-3; widths
    0.016, 0.028 / 0.016, 0.027."""
    base = run_scenes(tmp_path_factory, "tppstrip4", {
        "uniaxial": scene.load("cavity", UNIAXIAL_STRIP + ["Theta=1e-4"]),
        "eulerian": scene.load("cavity-2d", ON_STRIP + [f"Lambda_d={PAPER_LAMBDA_D}", "Theta=1e-4"])})
    if MPI.COMM_WORLD.rank == 0:
        _assert_strip_is_the_1d_model(base, "eulerian")


def mode_growth(sets, n, axis=0, name="cavity-2d"):
    """(measured growth rate, LSA s(k)) of a small Fourier mode of wave number 2 pi n along
    `axis` of scene `name` with `sets` (a unit length along that axis): the LSA's eigenvector in
    (phi_g, phi_l), the skeleton carrying phi's part (phi - phi_b = (1 - phi0) du_axis/dx_axis),
    the rate over [T/2, T] after the start-up transient, T = 2/|s|."""
    import dolfinx
    import ufl
    from analysis import lsa
    from engine import stepping
    from engine.initial import interpolate_fields
    from engine.problem import build
    sc = scene.load(name, sets + ["initial.amplitude=0.0", "solver.rtol=1e-10", "solver.atol=1e-10",
                                         "eta_s=0"])     # the LSA's model: no skeleton viscosity
    p = sc.parameters
    dim = len(sc.mesh["cells"]) if isinstance(sc.mesh["cells"], list) else 1
    from forms.models.three_phase_poromechanics import mean_gradient
    inverse = [1 - float(mean_gradient(p, dim)[i, i]) for i in range(dim)]        # the diagonal of F0^-1
    # the plane wave is uniaxial along `axis` on the base state's stretch across it (forms.uniaxial)
    across = {1 / inverse[i] for i in range(dim) if i != axis} or {1.0}
    assert len(across) == 1
    lin = lsa.Linearisation({**p, "lambda_lat": across.pop(), "lateral_dims": dim - 1}, sc.energy_terms)
    k = 2 * np.pi * n
    w, V = np.linalg.eig(lsa.Linearisation.operator(lin.matrices(), [k])[0])
    i = int(np.argmax(w.real))
    s_k, vec = float(w[i].real), V[:, i].real / np.abs(V[:, i].real).max()
    eps = 1e-4
    g0, f0 = p["S0"] * p["phi0"], p["phi0"] - abs(p["phi_star"])
    dphi = eps * (vec[0] + vec[1])
    pb = build(sc, MPI.COMM_SELF)
    assert pb.mesh.geometry.dim == dim
    lateral = np.prod(inverse) / inverse[axis]       # phi - phi_b = (1 - phi0) lateral du_axis/dx_axis

    def displacement(x):
        u = np.zeros((dim, x.shape[1]))
        u[axis] = dphi * np.sin(k * x[axis]) / ((1 - p["phi0"]) * lateral * k)
        return u
    interpolate_fields(pb, {"phi_g": lambda x: g0 + eps * vec[0] * np.cos(k * x[axis]), "u_s": displacement,
                            "phi": lambda x: f0 + dphi * np.cos(k * x[axis])})
    pb.initialise()
    T = 2.0 / abs(s_k)
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, T / 1000)
    X = ufl.SpatialCoordinate(pb.mesh)
    phi_g = ufl.split(pb.u)[1]
    dx = ufl.dx(metadata={"quadrature_degree": 12})
    size = dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * dx(domain=pb.mesh)))
    proj = [dolfinx.fem.form(2 * (phi_g - g0) * trig(k * X[axis]) / size * dx) for trig in (ufl.cos, ufl.sin)]
    amp = {}
    for target in (T / 2, T):
        step_to(ts, target)
        pb.set_state(x)
        amp[target] = np.hypot(*[dolfinx.fem.assemble_scalar(f) for f in proj]) / abs(vec[0] * eps)
    ts.destroy()
    return np.log(amp[T] / amp[T / 2]) / (T / 2), s_k


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: a dense 2 x 2 eigenproblem and a 1D run")
@pytest.mark.parametrize("n", [9, 20], ids=["unstable-n9", "stable-n20"])
def test_single_mode_grows_at_lsa_rate(n):
    """A small Fourier mode on the interval grows at the rate of the linear stability analysis
    (analysis/lsa.py: the hand-derived 1D dispersion relation, tests/test_lsa_closed_form.py),
    the continuum s(k) (Q3 on 128 cells). Measured, relative to s(k): n = 9: 7.98e-3 (128
    cells), 2.24e-3 (256: second order, the nodal tie of phi to the deformation); n = 20:
    -1.73e-3, -3.6e-4; time tolerance 1e-11 changes nothing. Tolerance 1.6 %: twice the
    128-cell error."""
    rate, s_k = mode_growth(["mesh.domain=[0.0, 1.0]", "mesh.cells=128"], n)
    print(f"n = {n}: growth rate {rate:.6g}, LSA s(k) = {s_k:.6g}, relative {rate / s_k - 1:.2e}")
    assert abs(rate - s_k) < 0.016 * abs(s_k), (rate, s_k)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: a dense 2 x 2 eigenproblem")
def test_mode_growth_in_2d_and_its_direction():
    """In 2D, on strips one cell wide (128 Q3 cells along the mode), the base state compressed
    uniaxially along x (lambda_lat = 1): a mode along x grows at the interval's rate, i.e. the 1D
    dispersion relation (measured 4372.27 against 4372.23; LSA 4337.6). A mode along y is
    uniaxial along y with the stretch across it (along x) 1/r = (1 - phi0)/(1 - phi0 + |phi_star|)
    instead of 1: the 1D relation with that lateral stretch (forms.uniaxial) gives 3552.8, 18 %
    slower. Measured 3577.83 (0.70 %). With Tang's split as printed it was 3627 (2.1 % off): the
    lateral direction of this base sits on the switch c = 1 and the mode stretched it; the
    dilation weight leaves a compressed state (J < 1) undamaged."""
    h = 1 / 128
    rate_x, s_x = mode_growth([f"mesh.domain=[[0.0, 1.0], [0.0, {h}]]", "mesh.cells=[128, 1]", "lambda_lat=1"], 9,
                              axis=0)
    rate_y, s_y = mode_growth([f"mesh.domain=[[0.0, {h}], [0.0, 1.0]]", "mesh.cells=[1, 128]", "lambda_lat=1"], 9,
                              axis=1)
    print(f"along x {rate_x:.6g} (LSA {s_x:.6g}), along y {rate_y:.6g} (LSA {s_y:.6g})")
    assert abs(s_x - 4337.6) < 0.1 and abs(s_y - 3552.8) < 0.1
    assert abs(rate_x - s_x) < 0.016 * s_x
    assert abs(rate_y - s_y) < 0.016 * s_y


ISOTROPIC = "lambda_lat=((1 - phi0) / (1 - phi0 - phi_star)) ** 0.5"    # cavity-2d's own


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: a dense 2 x 2 eigenproblem")
def test_mode_growth_on_the_isotropic_base_state():
    """The base state compressed isotropically in the plane (lambda_lat = 0.98058 both ways): a
    plane wave along any direction is uniaxial along it with the lateral stretch lambda_lat, so
    it grows at the 1D dispersion relation with that lateral stretch (forms.uniaxial,
    lateral_dims = 1), the same along x and y. Measured (128 Q3 cells along the mode, n = 9):
    3965.99 along x and along y, the LSA 3936.3 (0.75 %, the 128-cell error of the uniaxial
    base's 0.8 %; with lateral stretch 1 the LSA is 4337.6)."""
    h = 1 / 128
    rate_x, s_k = mode_growth([f"mesh.domain=[[0.0, 1.0], [0.0, {h}]]", "mesh.cells=[128, 1]", ISOTROPIC], 9, axis=0)
    rate_y, s_y = mode_growth([f"mesh.domain=[[0.0, {h}], [0.0, 1.0]]", "mesh.cells=[1, 128]", ISOTROPIC], 9, axis=1)
    print(f"along x {rate_x:.6g}, along y {rate_y:.6g}, LSA {s_k:.6g}")
    assert s_y == s_k and abs(s_k - 3936.3) < 0.1
    assert abs(rate_x - s_k) < 0.016 * s_k and abs(rate_y - s_k) < 0.016 * s_k
    assert abs(rate_x - rate_y) < 1e-4 * s_k          # isotropic: the same discretisation both ways


# --- the periodic box: the 2D code path on a tiny mesh, before any cavity opens ---------------
BOX = ["cavity-2d", "--set", "mesh.cells=[8, 8]", "--set", "time.t_end=2e-4",
       "--set", "time.output_times=[1e-4, 2e-4]", "--set", "solver.rtol=1e-5", "--set", "solver.atol=1e-5",
       "--quiet"]


@pytest.fixture(scope="module")
def box_runs(tmp_path_factory):
    return cli_runs_1_and_2_ranks(tmp_path_factory, "tppbox", BOX)


@serial_only
def test_box_serial_equals_two_ranks_and_conserves(box_runs):
    """cavity-2d on 8 x 8 Q3 cells of the periodic box to t = 2e-4 (the seeded modes growing and
    decaying, the skeleton moving): 1 rank = 2 ranks (the periodic map, the frame's multipliers,
    their dofs tied across the partition, and the undrained start; measured 8e-16), gas and solid
    conserved, the free energy falls, the fractions stay positive."""
    s1, s2 = summary(box_runs / "r1"), summary(box_runs / "r2")
    assert s1["status"] == s2["status"] == "completed", (s1["reason"], s2["reason"])
    for s in (s1, s2):
        for k in ("gas", "solid"):
            assert abs(s["conserved"]["relative_drift"][k]) < 1e-10
        E = np.array([e for _, e in s["free_energy"]])
        assert E[-1] < E[0] and np.all(np.diff(E) <= 1e-4 * np.abs(E).max())
        assert min(s["bounds_min"][k] for k in ("phi_g", "phi_l", "phi_s")) > 0.1
    ranks_agree(box_runs, ("phi_g", "phi_s", "X_0", "X_1"), 1e-8, 1e-6)


@serial_only
def test_output_resolve_on_the_default_box(tmp_path):
    """The algebraic re-solve at an output between two steps, on the default 32 x 32 box: with
    MUMPS' threshold pivoting it ran out of working space at every output (INFO(1) = -9) and the
    run wrote TS's interpolant there; without pivoting (the model's algebraic_mumps) it solves."""
    run_cli("run", "cavity-2d", "--set", "time.t_end=3e-8", "--set", "time.output_times=[1.5e-8]", "--quiet",
            "--output", str(tmp_path / "box"))
    s = summary(tmp_path / "box")
    assert s["status"] == "completed" and s["outputs_interpolated"] == []
    assert [m["t"] for m in s["metrics"]] == [0.0, 1.5e-8, 3e-8]


@serial_only
def test_box_kill9_restart_on_one_rank(box_runs, tmp_path):
    """kill -9 of a 2-rank box run after a checkpoint, restart on 1 rank: it ends where the
    unbroken run does, to the time tolerance (the restart begins a new BDF history; measured
    8.5e-5 in phi_g, whose change is 1.2e-2, at time tolerance 1e-5)."""
    kill9_restart_on_one_rank(BOX, tmp_path / "killed", box_runs / "r1", ("phi_g", "X_0"), 3e-4)


@serial_only
def test_a_restart_moves_the_pin_without_a_jump(pinned_runs, tmp_path):
    """solver.pin_at moves the frame's pin on a restart (a cavity forming at the default centre
    node slows the steps: docs/cavity-notes.md, *To t = 1 at D = 1.5*). The node there keeps the value the
    state has (Problem.hold_pins), so the run goes on as with the pin where it was: the fields
    at 3e-4 within 1e-4 of the unmoved restart's (the frames differ by a uniform drift; measured
    1.6e-5 in phi_g, 3.2e-5 in X_0). Held at 0 instead, the restart starts from an inconsistent
    state and fails (measured: 26 rejected steps at t = 2e-4). The same for a restart into
    solver.frame = "mean": its means held at the state's (Problem.hold_frames); held at 0, the
    run fails the same way."""
    from engine import fields
    args = ["--restart", str(pinned_runs / "r1"), "--set", "time.t_end=3e-4", "--set", "time.output_times=[3e-4]",
            "--quiet"]
    run_cli("run", *args, "--output", str(tmp_path / "centre"))
    run_cli("run", *args, "--output", str(tmp_path / "moved"), "--set", "solver.pin_at=[0.03, 0.09]")
    s = summary(tmp_path / "moved")
    assert s["status"] == "completed", s["reason"]
    assert s["segments"][-1]["changed"].get("solver.pin_at") == [[], [0.03, 0.09]], s["segments"][-1]
    for name in ("phi_g", "phi_s", "X_0", "X_1"):
        _, _, a = fields.read(tmp_path / "centre", name)
        _, _, b = fields.read(tmp_path / "moved", name)
        assert np.abs(a[-1] - b[-1]).max() < 1e-4, name
    # the frame of the means from the pinned state: held at the means the state has
    # (Problem.hold_frames), not at 0 (a jump of the whole solid by the pinned frame's mean,
    # 4.2e-5 along x)
    run_cli("run", *args, "--output", str(tmp_path / "mean"), "--set", "solver.frame=mean")
    assert summary(tmp_path / "mean")["status"] == "completed"
    for name in ("phi_g", "phi_s", "X_0", "X_1"):
        _, _, a = fields.read(tmp_path / "centre", name)
        _, _, b = fields.read(tmp_path / "mean", name)
        assert np.abs(a[-1] - b[-1]).max() < 1e-4, name      # measured 2.1e-5 (X_0), 1.0e-5 (phi_g)


#: the box with its frame pinned at the centre node (solver.frame = "pin"; the scene's default is
#: the frame of the means)
PINNED = BOX + ["--set", "solver.frame=pin"]


@pytest.fixture(scope="module")
def pinned_runs(tmp_path_factory):
    return cli_runs_1_and_2_ranks(tmp_path_factory, "tpppin", PINNED)


def _box_mean(values, x):
    """The mean over the periodic box of a field given at the output vertices (each node once:
    the images on the upper faces dropped; the trapezoidal rule of the periodic grid)."""
    keep = np.all(x[:, :2] < 0.125 - 1e-9, axis=1)
    return values[..., keep].mean(axis=-1)


@serial_only
def test_the_mean_frame_is_the_pinned_one_moved(pinned_runs, box_runs):
    """solver.frame = "mean": the means of u_s and mu_l held by multipliers (a uniform load and a
    uniform pressure) instead of one pinned node. The same physics in another frame: the free
    energy and the totals are the pinned run's (to the time tolerance), the fields differ by a
    uniform drift of the solid (phi_g within 1e-4: measured 1.8e-5), mu_l by a constant (0.17 of
    its range; what is left, the drift, 2.3e-3 of it) and mu_l's mean is 0 (5e-6 of its range at
    the vertices); the frame's displacement has mean 0: (I - E0) x - X averages to 1.3e-13 of its
    range over the vertices (the pinned run's to 1.7e-2). Energies equal to 1.2e-9. The pinned
    run on 1 rank = 2 ranks (the pin across a partition; the default frame's: the box test)."""
    from engine import fields
    pin, mean = summary(pinned_runs / "r1"), summary(box_runs / "r1")
    assert pin["status"] == mean["status"] == "completed", mean["reason"]
    (tp, Ep), (tm, Em) = pin["free_energy"][-1], mean["free_energy"][-1]
    print("energy at", tp, tm, Ep, Em)
    assert tp == tm == 2e-4 and abs(Em - Ep) < 1e-6 * abs(Ep)
    for k in ("gas", "solid"):
        assert abs(mean["conserved"]["relative_drift"][k]) < 1e-10
    _, x, g_pin = fields.read(pinned_runs / "r1", "phi_g")
    _, _, g_mean = fields.read(box_runs / "r1", "phi_g")
    print("phi_g pin - mean", np.abs(g_pin - g_mean).max())
    assert np.abs(g_pin - g_mean).max() < 1e-4
    _, _, m_pin = fields.read(pinned_runs / "r1", "mu_l")
    _, _, m_mean = fields.read(box_runs / "r1", "mu_l")
    diff = m_mean[-1] - m_pin[-1]
    spread, scale = np.ptp(diff), np.ptp(m_pin[-1])
    print("mu_l: shift", diff.mean(), "spread", spread, "of", scale, "means", _box_mean(m_mean[-1], x), _box_mean(m_pin[-1], x))
    assert spread < 1e-2 * scale and abs(_box_mean(m_mean[-1], x)) < 1e-4 * scale
    E0 = 1 - (1 - 0.5 + 0.02) / 0.5 * 0.9805806756909201       # cavity-2d's I - E0 along x
    for d in (pinned_runs, box_runs):
        _, _, X0 = fields.read(d / "r1", "X_0")
        print(d.name, "mean u_x", _box_mean(x[:, 0] * (1 - E0) - X0[-1], x), "range", np.ptp(X0[-1] - x[:, 0]))
    _, _, X0 = fields.read(box_runs / "r1", "X_0")
    u_x = x[:, 0] * (1 - E0) - X0[-1]
    assert abs(_box_mean(u_x, x)) < 1e-9 * np.ptp(u_x)
    ranks_agree(pinned_runs, ("phi_g", "phi_s", "X_0", "X_1"), 1e-8, 1e-6)


def test_pin_at_is_checked():
    """solver.pin_at: a point strictly inside the box, one coordinate per direction, and only where
    something is pinned; solver.frame "pin" or "mean", the mean without a pin or fieldsplit."""
    from engine import scene
    pin = ["solver.frame=pin"]
    assert scene.load("cavity-2d", pin + ["solver.pin_at=[0.03, 0.09]"]).solver["pin_at"] == [0.03, 0.09]
    for bad, says in (("[0.03]", "2 numbers"), ("[0.03, 0.125]", "strictly inside"), ("[-0.01, 0.05]", "strictly inside")):
        with pytest.raises(scene.SceneError, match=says):
            scene.load("cavity-2d", pin + [f"solver.pin_at={bad}"])
    with pytest.raises(scene.SceneError, match="pins nothing"):
        scene.load("compaction-2d", ["solver.pin_at=[0.5, 0.5]"])
    # the frame of the means pins no node, and its dense multiplier rows are for a direct solver
    with pytest.raises(scene.SceneError, match="pins no node"):
        scene.load("cavity-2d", ["solver.frame=mean", "solver.pin_at=[0.03, 0.09]"])
    with pytest.raises(scene.SceneError, match="dense row"):
        scene.load("cavity-2d", ["solver.frame=mean", "solver.linear=fieldsplit"])
    with pytest.raises(scene.SceneError, match="frame"):
        scene.load("cavity-2d", ["solver.frame=centre"])


#: the first interior Gauss-Lobatto node of a Q3 cell of side 0.125/4: h (1 - 1/sqrt(5))/2
H = 0.125 / 4
GLL3 = H * (1 - 5 ** -0.5) / 2


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: the node of one rank")
@pytest.mark.parametrize("at, node, node_mu", [([], [0.0625, 0.0625], None), ([0.03, 0.09], [0.03125, 0.09375], None),
                                               ([0.001, 0.124], [GLL3, 0.125 - GLL3], [H / 2, 0.125 - H / 2])])
def test_the_pin_is_at_the_node_nearest_pin_at(at, node, node_mu):
    """Every pinned component (u_s x, y and mu_l) held at the node nearest solver.pin_at (the box's
    centre by default) that is off the periodic faces: 4 x 4 Q3 cells of the 0.125 box (their
    nodes at the Gauss-Lobatto points; mu_l's Q2); next to a corner, each field's first interior
    node."""
    from engine.problem import build
    sc = scene.load("cavity-2d", ["mesh.cells=[4, 4]", "solver.frame=pin", f"solver.pin_at={at}"])
    p = build(sc, MPI.COMM_SELF)
    assert len(p.pins) == 3
    for (_, dofs), (name, comp) in zip(p.pins, [("u_s", 0), ("u_s", 1), ("mu_l", None)]):
        sub = p.W.sub(p.model.fields.index(name))
        sub = sub if comp is None else sub.sub(comp)
        V, m = sub.collapse()
        where = V.tabulate_dof_coordinates()[np.nonzero(np.isin(m, dofs))[0], :2]
        expected = node_mu if name == "mu_l" and node_mu else node
        assert len(dofs) == 1 and np.allclose(where, [expected], atol=1e-6), (name, where)


#: cavity-3d on 4 x 4 x 4 Q2 cells (Q3 on so small a periodic box couples nearly every node with
#: every other: 1.4e8 nonzeros); Q2 warns (not consistent below degree 2), the code path is the same
BOX3D = ["cavity-3d", "--set", "mesh.cells=[4, 4, 4]", "--set", "mesh.degree=1", "--set", "time.t_end=4e-5",
         "--set", "time.output_times=[2e-5, 4e-5]", "--set", "solver.rtol=1e-5", "--set", "solver.atol=1e-5",
         "--quiet"]


@serial_only
def test_box_3d_conserves_and_descends(tmp_path):
    """cavity-3d in a periodic box (the 3D split of the principal values, the isotropic base state
    with three equal stretches, the periodic map in three directions, the undrained start): gas
    and solid conserved, the free energy falls in every step, the fractions stay positive, the
    skeleton moves. Measured (to 1e-4): 27 steps, gas 6e-16, solid 5.7e-11; 1.2 s per Jacobian
    (64 cells: the 3D kernel costs ~18 ms per Q2 cell)."""
    from engine import fields
    # the run itself takes seconds; compiling the 3D forms into an empty JIT cache (a new
    # machine) took more than the default 600 s beside two other runs (session 34)
    run_cli("run", *BOX3D, "--output", str(tmp_path / "box3d"), timeout=3600)
    s = summary(tmp_path / "box3d")
    assert s["status"] == "completed", s["reason"]
    for k in ("gas", "solid"):
        assert abs(s["conserved"]["relative_drift"][k]) < 1e-10
    E = np.array([e for _, e in s["free_energy"]])
    assert E[-1] < E[0] and np.all(np.diff(E) <= 1e-4 * np.abs(E).max())
    assert min(s["bounds_min"][k] for k in ("phi_g", "phi_l", "phi_s")) > 0.1
    t, x, X = fields.read(tmp_path / "box3d", "X_2")
    assert x.shape[1] == 3
    moved = np.abs(X[-1] - X[0]).max()            # the skeleton's reference coordinates at fixed nodes
    assert moved > 1e-6, moved


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: an energy evaluation")
def test_the_split_switch_reaches_the_forms():
    """dilation_split chooses the form in a built box (the engine hands it to the forms as a
    number: as a dolfinx Constant, always truthy, 0 took the weight too). A damaged (d = 0.5)
    box sheared at J < 1 (the isotropic base): Tang's split (0) degrades the tensile shear that
    the dilation weight (1) keeps, so E(0) < E(1) by (1 - g(d)) times that tension; unsheared,
    nothing is tensile and E(0) = E(1)."""
    from engine.initial import interpolate_fields
    from engine.problem import build
    L = 0.125

    def energy_of(split, shear):
        sc = scene.load("cavity-2d", [f"dilation_split={split}", "mesh.cells=[4, 4]", "initial.amplitude=0.0"])
        pb = build(sc, MPI.COMM_SELF)
        k = 2 * np.pi / L
        interpolate_fields(pb, {"phi_g": lambda x: 0.27 + 0 * x[0], "phi": lambda x: 0.48 + 0 * x[0],
                                "d": lambda x: 0.5 + 0 * x[0],
                                "u_s": lambda x: np.stack([shear / k * np.sin(k * x[1]), 0 * x[0]])})
        return pb.free_energy()

    sheared = {split: energy_of(split, 0.3) for split in (0, 1)}
    plain = {split: energy_of(split, 0.0) for split in (0, 1)}
    assert plain[0] == pytest.approx(plain[1], rel=1e-13, abs=1e-15)
    assert sheared[1] - sheared[0] > 1e-3 * abs(sheared[1])


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: a small box")
def test_skeleton_viscosity_relaxes_a_shear_mode():
    """eta_s, the Kelvin-Voigt viscosity of the skeleton, against the Rayleighian by hand: the
    isochoric shear u_x = a sin(k y) of the undamaged base (F^-1 = [[q, -a k cos], [0, q]]) changes
    neither phi nor the potentials, so no fluid moves; its energy is a^2 k^2 cos^2/(2 D q^2) per unit
    area and its dissipation eta_s |sym grad v_s|^2 = eta_s (da/dt)^2 k^2 cos^2/(2 q^2), so
    da/dt = -2 a/(eta_s D) exactly, for any a, k and base stretch q (docs/model.md)."""
    import dolfinx
    import ufl
    from engine import stepping
    from engine.initial import interpolate_fields
    from engine.problem import build
    eta_s, L = 1e-3, 0.125
    sc = scene.load("cavity-2d", [f"eta_s={eta_s}", "mesh.cells=[4, 4]", "initial.amplitude=0.0",
                                  "solver.rtol=1e-10", "solver.atol=1e-12"])
    p = sc.parameters
    k, a0 = 2 * np.pi / L, 0.05 / (2 * np.pi / L)              # a k = 0.05: a finite shear
    pb = build(sc, MPI.COMM_SELF)
    interpolate_fields(pb, {"phi_g": lambda x: p["S0"] * p["phi0"] + 0 * x[0],
                            "phi": lambda x: p["phi0"] - abs(p["phi_star"]) + 0 * x[0],
                            "u_s": lambda x: np.stack([a0 * np.sin(k * x[1]), 0 * x[0]])})
    pb.solve_algebraic()          # u held (the undrained start would relax the shear at once)
    x = pb.create_vector()
    pb.get_state(x)
    rate = 2 / (eta_s * p["D"])
    ts = stepping.make_ts(pb, x, 0.0, 1e-3 / rate)
    X = ufl.SpatialCoordinate(pb.mesh)
    proj = dolfinx.fem.form(2 / L**2 * ufl.split(pb.u)[0][0] * ufl.sin(k * X[1])
                            * ufl.dx(metadata={"quadrature_degree": 12}))
    amp = {}
    for t in (0.5 / rate, 2.0 / rate):
        step_to(ts, t)
        pb.set_state(x)
        amp[t] = dolfinx.fem.assemble_scalar(proj)
    ts.destroy()
    measured = np.log(amp[0.5 / rate] / amp[2.0 / rate]) / (1.5 / rate)
    assert measured == pytest.approx(rate, rel=1e-5)       # measured: 3.3e-6 (4 x 4 and 8 x 8 Q3)
    d = pb.u.sub(6).collapse().x.array
    assert np.abs(d).max() < 1e-10                  # compressed (J < 1): nothing tensile, no damage


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="serial: the CLI, one subprocess per scene")
def test_lsa_command_on_the_2d_and_3d_base_states(tmp_path):
    """`solver lsa cavity-2d / cavity-3d`: s(k) of a plane wave on the box's base state, the 1D
    dispersion relation with lambda_lat in each of the dim - 1 lateral directions (the relation
    test_mode_growth_on_the_isotropic_base_state checks against the solver's own growth). With
    lambda_lat = 1 the base state is the 1D one: the same s(k) as the 1D cavity scene at the
    box's parameters. Measured: 1D and lambda_lat = 1 s* = 4373.2 at k* = 59.64; the plane's
    isotropic base 3955.5 at 58.91."""
    import json
    from analysis import lsa
    from conftest import run_cli

    def cli(*args):
        out = tmp_path / str(len(list(tmp_path.iterdir())))
        run_cli("lsa", *args, "--quiet", "--output", str(out), timeout=120)
        return json.loads((out / "lsa.json").read_text())

    p2 = scene.load("cavity-2d").parameters
    flat = cli("cavity", "--set", f"Theta={p2['Theta']}", "--set", f"Lambda_d={p2['Lambda_d']}")
    for name in ("cavity-2d", "cavity-3d"):
        sc = scene.load(name)
        uni = cli(name, "--set", "lambda_lat=1")
        assert uni["s_star"] == pytest.approx(flat["s_star"], rel=1e-9)
        assert uni["k_star"] == pytest.approx(flat["k_star"], rel=1e-9)
        iso = cli(name)
        dim = len(sc.mesh["cells"])
        expected = lsa.derived({**sc.parameters, "lateral_dims": dim - 1}, sc.energy_terms)
        assert iso["parameters"]["lateral_dims"] == dim - 1 and list(iso["variants"]) == ["exact"]
        assert iso["s_star"] == pytest.approx(expected.s_star, rel=1e-9)
        assert iso["k_star"] == pytest.approx(expected.k_star, rel=1e-9)
        assert abs(iso["s_star"] / flat["s_star"] - 1) > 0.05       # the lateral stretch matters
