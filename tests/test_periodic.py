"""Periodicity that matters: shift equivariance on the periodic domain.

On a periodic interval (or square) the equations commute with translations: if u(x, t) solves
them, so does u(x - a, t). The uniform mesh used here has a whole number of cells in L/3, so
translating the initial data by L/3 must translate the *discrete* solution by exactly N/3
nodes, whatever the partition, up to round-off and the Newton tolerance. This is a property
of the continuous problem (not of the code) and it fails as soon as the ends are not
identified: a no-flux wall, a wrong period in the periodic map, a constraint on some fields
only.

The initial data are not eigenmodes of a no-flux problem: an asymmetric bump (skewed
Gaussian plus a phase-shifted mode) centred across the boundary x = 0 = 1 (in 2D across both
pairs of faces, at the corner), so that with walls instead of the periodic map the bump is cut
in two and the solutions differ at O(amplitude) (checked here with the same runs made
non-periodic: the equivariance error is then 1e-2 .. 1e-1, against < 1e-8 periodic).

In-process on MPI.COMM_WORLD: run serially and under mpirun -n 2 by run/test (the
partitions of the 2-rank pass put the boundary and the bump on different ranks).
Models: gas-liquid (1D), three-phase (the cavity scene's model, 1D, to the time when the
porosity goes into tension and the damage switches on), gas-liquid-2d (24 x 24, shifts along
x and along y).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mpi4py import MPI

from engine import guards, scene, stepping
from engine.initial import interpolate_fields
from engine.loop import RunState, advance
from engine.problem import build

COMM = MPI.COMM_WORLD


def wrapped(x, c):
    """Signed periodic distance x - c on the unit period, in [-1/2, 1/2)."""
    return np.mod(x - c + 0.5, 1.0) - 0.5


def bump(x, c=0.95, w=0.08, phase=0.7):
    """An asymmetric bump centred at c (across the boundary for c near 0 or 1) plus a
    phase-shifted mode: smooth and periodic (the Gaussian tail at distance 1/2 is e^-39), and
    neither even nor odd about any node, so not a cosine series (no-flux eigenmodes)."""
    r = wrapped(x, c) / w
    return np.exp(-r ** 2) * (1 + 0.8 * r) + 0.3 * np.cos(2 * np.pi * x + phase)


def nodal(pb, name):
    """(coordinates (n, gdim), values (n,)) of the unknown `name` at every node of the mesh,
    gathered on every rank and sorted by x, then y; the periodic images on the upper faces
    are dropped (they are copies of the lower ones)."""
    i = pb.model.fields.index(name)
    V0, dofs = pb.W.sub(i).collapse()
    n = V0.dofmap.index_map.size_local
    gdim = pb.mesh.geometry.dim
    X = V0.tabulate_dof_coordinates()[:n, :gdim]
    v = pb.u.x.array[np.asarray(dofs)[:n]]
    X = np.concatenate(pb.comm.allgather(X))
    v = np.concatenate(pb.comm.allgather(v))
    keep = ~np.any(np.isclose(X, 1.0, atol=1e-12), axis=1)
    X, v = X[keep], v[keep]
    order = np.lexsort(tuple(np.round(X[:, a], 12) for a in reversed(range(gdim))))
    return X[order], v[order]


def evolve(name, sets, values, T, periodic=None):
    """Run scene `name` (with --set overrides `sets`) in-process from the initial fields
    `values` to t = T; returns {field: (X, nodal values)}, the step count. periodic=False
    turns the periodic map off (walls), bypassing the scene check that forbids it."""
    sc = scene.load(name, sets)
    if periodic is not None:
        sc = dataclasses.replace(sc, mesh={**sc.mesh, "periodic": periodic})
    pb = build(sc, COMM)
    interpolate_fields(pb, values)
    pb.solve_algebraic()
    x = pb.create_vector()
    pb.get_state(x)
    ts = stepping.make_ts(pb, x, 0.0, sc.solver["dt0"])
    state = advance(RunState(problem=pb, ts=ts, x=x, t=0.0, t_end=T), [guards.Bounds(12)])
    assert state.status == "completed", state.reason
    pb.set_state(x)
    out = {f: nodal(pb, f) for f in pb.model.fields if f not in pb.model.algebraic}
    steps = ts.getStepNumber()
    ts.destroy()
    return out, steps


def shift_error(ref, shifted, axis, cells):
    """max over the evolving fields of |u_shifted - roll(u_ref, N/3 along axis)| and the
    largest change of u_ref over the run (the roll is a translation by exactly L/3)."""
    err = 0.0
    for f, (X, v) in ref.items():
        Xs, vs = shifted[f]
        np.testing.assert_allclose(X, Xs, atol=1e-12)
        shape = tuple(cells) if len(cells) > 1 else (cells[0],)
        rolled = np.roll(v.reshape(shape), cells[axis] // 3, axis=axis).ravel()
        err = max(err, float(np.abs(vs - rolled).max()))
    return err


# --- 1D: gas-liquid ----------------------------------------------------------------------
GL = ["mesh.cells=192", "Gamma1=1e-3", "solver.rtol=1e-6", "solver.atol=1e-6", "solver.dt0=1e-7",
      "initial.amplitude=0.0"]
GL_T = 2e-3


def gl_init(a):
    return {"phi_g": lambda x: 0.5 + 0.08 * bump(x[0] - a)}


# --- 1D: three phases (the cavity scene's model) -------------------------------------------
#: the cavity scene with the oracle's wider interfaces and cohesive damage zone (tests/test_oracle.py):
#: the bump of gas dilates the packing across the boundary (J > 1) and switches the damage on
TP = ["mesh.cells=240", "Gamma1=1e-3", "Gamma2=1e-3", "Gamma3=1e-3", "kappa_c=1e-2", "Lambda_d=1e-3",
      "phi_star=-0.005", "solver.rtol=1e-6", "solver.atol=1e-6", "solver.dt0=1e-8", "initial.amplitude=0.0"]
TP_T = 1.2e-3


def tp_init(a):
    return {"phi_g": lambda x: 0.275 + 0.03 * bump(x[0] - a),
            "phi": lambda x: 0.495 + 0.01 * bump(x[0] - a, c=0.9, w=0.1, phase=2.0)}


# --- 2D: gas-liquid-2d on 24 x 24 ----------------------------------------------------------
N2 = 24
GL2 = [f"mesh.cells=[{N2}, {N2}]", "Gamma1=2e-3", "solver.rtol=1e-6", "solver.atol=1e-6", "solver.dt0=1e-7",
       "initial.amplitude=0.0"]
GL2_T = 2e-3


def gl2_init(a, b):
    return {"phi_g": lambda x: 0.5 + 0.08 * bump(x[0] - a, c=0.9, w=0.12) * bump(x[1] - b, c=0.05, w=0.15, phase=2.2)}


@pytest.fixture(scope="module")
def gas_liquid_1d():
    return {a: evolve("gas-liquid", GL, gl_init(a), GL_T)[0] for a in (0.0, 1 / 3)}


@pytest.fixture(scope="module")
def three_phase_1d():
    return {a: evolve("cavity", TP, tp_init(a), TP_T) for a in (0.0, 1 / 3)}


@pytest.fixture(scope="module")
def gas_liquid_2d():
    return {ab: evolve("gas-liquid-2d", GL2, gl2_init(*ab), GL2_T)[0] for ab in ((0.0, 0.0), (1 / 3, 0.0), (0.0, 1 / 3))}


def test_gas_liquid_1d_shift_by_a_third(gas_liquid_1d):
    ref, shifted = gas_liquid_1d[0.0], gas_liquid_1d[1 / 3]
    err = shift_error(ref, shifted, 0, [192])
    _, v0 = ref["phi_g"]
    init = 0.5 + 0.08 * bump(np.arange(192) / 192)
    change = np.abs(v0 - init).max()
    print(f"gas-liquid 1D: shift-equivariance error {err:.2e}, change over the run {change:.2e}")
    assert change > 0.02                     # the bump has moved (the test is not trivial)
    assert err < 1e-8


def test_three_phase_1d_shift_by_a_third(three_phase_1d):
    (ref, n0), (shifted, n1) = three_phase_1d[0.0], three_phase_1d[1 / 3]
    err = shift_error(ref, shifted, 0, [240])
    _, phi = ref["phi"]
    print(f"three-phase 1D: shift-equivariance error {err:.2e}; max porosity {phi.max():.4f} (phi0 = 0.5); "
          f"steps {n0}, {n1}")
    assert phi.max() > 0.5                   # tension somewhere: the damage switch is exercised
    assert err < 1e-8


@pytest.mark.parametrize("axis", [0, 1], ids=["x", "y"])
def test_gas_liquid_2d_shift_by_a_third(gas_liquid_2d, axis):
    ref = gas_liquid_2d[(0.0, 0.0)]
    shifted = gas_liquid_2d[(1 / 3, 0.0) if axis == 0 else (0.0, 1 / 3)]
    err = shift_error(ref, shifted, axis, [N2, N2])
    print(f"gas-liquid 2D: shift along {'xy'[axis]}: equivariance error {err:.2e}")
    assert err < 1e-8


def test_walls_break_the_equivariance():
    """The same 1D gas-liquid check with walls (the periodic map removed): the bump across the
    boundary is cut, and the equivariance error is large. This is what the periodic tests
    above must tell apart (a planted 'no periodic constraint' bug)."""
    runs = {a: evolve("gas-liquid", GL, gl_init(a), GL_T, periodic=False)[0] for a in (0.0, 1 / 3)}
    # with walls the node x = 1 is an unknown of its own: compare on the nodes x < 1 as above
    err = shift_error(runs[0.0], runs[1 / 3], 0, [192])
    print(f"gas-liquid 1D with walls: shift-equivariance error {err:.2e}")
    assert err > 1e-3
