"""The bound checks of engine/bounds.py on states set by hand: a positive quantity <= 0 or a
non-finite unknown at a known node must be reported with its name, value and place; an
admissible state must not be. In-process, serial and under mpirun -n 2 (the bad node is then
owned by one rank only)."""
import numpy as np
import pytest
from mpi4py import MPI

from engine import bounds, scene
from engine.initial import interpolate_fields
from engine.problem import build

COMM = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def problem():
    sc = scene.load("cavity", ["mesh.cells=40", "initial.amplitude=0.0"])
    return build(sc, COMM)


def set_state(pb, phi_g, phi):
    interpolate_fields(pb, {"phi_g": phi_g, "phi": phi})


def bump_at(x0, base, value):
    """base everywhere, value at the node x0 (nodes at multiples of 1/40)."""
    return lambda x: np.where(np.isclose(x[0], x0, atol=1e-9), value, base)


def test_admissible_state_passes(problem):
    set_state(problem, 0.275, 0.5)
    bad, mins = bounds.violation(problem)
    assert bad is None
    assert mins["phi_g"] == pytest.approx(0.275) and mins["phi_l"] == pytest.approx(0.225)
    assert mins["phi_s"] == pytest.approx(0.5)


@pytest.mark.parametrize("name,phi_g,phi,value", [
    ("phi_g", bump_at(0.3, 0.275, -1e-3), 0.5, -1e-3),            # no gas left at x = 0.3
    ("phi_l", bump_at(0.3, 0.275, 0.5), 0.5, 0.0),                 # gas fills the pores: phi_l = 0
    ("phi_s", 0.275, bump_at(0.3, 0.5, 1.0 + 2e-3), -2e-3),        # porosity above 1
], ids=["phi_g", "phi_l", "phi_s"])
def test_violation_is_named_and_placed(problem, name, phi_g, phi, value):
    set_state(problem, phi_g, phi)
    bad, mins = bounds.violation(problem)
    assert bad is not None and bad.startswith(f"{name} = ") and "<= 0 at x = 0.300000" in bad, bad
    assert mins[name] == pytest.approx(value, abs=1e-12)


def test_non_finite_unknown_is_reported(problem):
    set_state(problem, bump_at(0.6, 0.275, np.nan), 0.5)
    bad, _ = bounds.violation(problem)
    assert bad is not None and "non-finite phi_g" in bad


# -- a quantity of a gradient is checked in every cell at its own nodes ----------------------------

H = 0.25      # the cell width of a 4 x 1 strip on [0, 1]


def _slope_in(cell: int, rising: bool):
    """u_x with du_x/dx = 0 except in cell `cell`, where it runs linearly between 0 and 1.2
    (rising: 1.2 at the cell's right edge, else at its left edge): det(I - grad u_s) = 1 - du_x/dx
    is -0.2 at that edge's nodes in this cell only, 1 there in the neighbour (sharing the nodes)."""
    a, b = cell * H, (cell + 1) * H

    def u(x):
        s = np.clip((x[0] - a) / H, 0.0, 1.0)          # 0 -> 1 across the cell
        val = 1.2 * H * (s**2 / 2 if rising else s - s**2 / 2)
        return np.vstack([val, np.zeros_like(val)])
    return u, (b if rising else a)


@pytest.fixture(scope="module")
def strip():
    sc = scene.load("compaction-2d", ["mesh.cells=[4, 1]", "mesh.domain=[[0.0, 1.0], [0.0, 0.25]]"])
    return build(sc, COMM)


@pytest.mark.parametrize("cell,rising", [(1, True), (2, False)], ids=["right-edge", "left-edge"])
def test_det_negative_at_the_nodes_of_one_cell_is_found(strip, cell, rising):
    """A continuous interpolant of det(I - grad u_s) keeps one cell's value at a shared node, so
    one of these two states would pass the check (found in the cavity box: the residual was NaN
    after the admissibility checks had passed)."""
    u, edge = _slope_in(cell, rising)
    interpolate_fields(strip, {"u_s": u, "phi": 0.5})
    bad, mins = bounds.violation(strip)
    assert mins["det_F_inv"] == pytest.approx(-0.2, abs=1e-9)
    assert bad is not None and bad.startswith("det_F_inv = ") and f"x = ({edge:.6f}" in bad, bad


# -- where a run that cannot step is changing: the fastest unknown ----------------------------------

def _node(x0, y0, value):
    return lambda x: np.where(np.isclose(x[0], x0, atol=1e-9) & np.isclose(x[1], y0, atol=1e-9), value, 0.0)


def _two_states(strip):
    """u_s moved by 1e-3 (x component, free on the rollers) at the vertex (0.5, H) only, phi by 1e-4
    at the vertex (0.25, 0) only: a vector field's component at a known node against a smaller
    change elsewhere."""
    interpolate_fields(strip, {"u_s": lambda x: np.zeros((2, x.shape[1])), "phi": 0.5})
    before = strip.create_vector(); strip.get_state(before)
    bump = _node(0.5, H, 1e-3)
    interpolate_fields(strip, {"u_s": lambda x: np.vstack([bump(x), np.zeros(x.shape[1])]),
                               "phi": lambda x: 0.5 + _node(0.25, 0.0, 1e-4)(x)})
    after = strip.create_vector(); strip.get_state(after)
    return before, after


def test_largest_residual_is_named_and_placed(strip):
    """bounds.largest_residual (what a failed Newton solve reports): the field and node of the
    largest |entry|, the sign ignored; a NaN entry is the largest (inf) at its node. And
    bounds.residual_norms: each field's part of |F|, largest first."""
    before, after = _two_states(strip)
    F = before.copy()
    F.axpy(-1.0, after)                          # -1e-3 in u_s at (0.5, H), -1e-4 in phi at (0.25, 0)
    said = bounds.largest_residual(strip, F)
    assert said == "largest residual u_s at x = (0.500000, 0.250000) (1.000e-03)", said
    said = bounds.residual_norms(strip, F)      # the other fields' parts are 0: left out
    assert said == "|F| by field: u_s 1.000e-03, phi 1.000e-04", said
    a = F.getArray()                             # owned entries (on the rank that owns the node)
    phi_dofs = strip.field_dofs("phi")
    phi_dofs = phi_dofs[phi_dofs < a.size]
    a[phi_dofs[np.abs(a[phi_dofs]) > 0]] = np.nan
    said = bounds.largest_residual(strip, F)
    assert said == "largest residual phi at x = (0.250000, 0.000000) (inf)", said
    assert bounds.residual_norms(strip, F) == "|F| by field: phi inf, u_s 1.000e-03"


def test_fastest_change_is_named_and_placed(strip):
    before, after = _two_states(strip)
    said = bounds.fastest(strip, after, before, 1e-2)
    assert said.startswith("fastest change u_s at x = (0.500000, 0.250000)"), said
    assert "(1.000e-01 per unit time)" in said, said
    # the other way round, the change of phi is the larger one
    interpolate_fields(strip, {"u_s": lambda x: np.zeros((2, x.shape[1])), "phi": 0.5})
    strip.get_state(before)
    interpolate_fields(strip, {"u_s": lambda x: np.vstack([_node(0.5, H, 1e-5)(x), np.zeros(x.shape[1])]),
                               "phi": lambda x: 0.5 + _node(0.25, 0.0, 1e-4)(x)})
    strip.get_state(after)
    said = bounds.fastest(strip, after, before, 1e-2)
    assert said.startswith("fastest change phi at x = (0.250000, 0.000000)") and "(1.000e-02 per" in said, said


def test_dt_floor_stops_with_the_fastest_change(strip):
    """solver.dt_min held for the guard's count of steps: RunFailure naming the step, the fastest
    unknown and the bounds; one step longer than the floor resets the count."""
    from types import SimpleNamespace
    from engine.errors import RunFailure
    from engine.guards import DtFloor
    before, after = _two_states(strip)
    state = SimpleNamespace(problem=strip, x=after, x_prev=before, t=1.0 + 1e-12, t_prev=1.0,
                            ts=SimpleNamespace(getStepNumber=lambda: 7))
    guard = DtFloor(1e-12, steps=3)
    assert guard.check(state) is None and guard.check(state) is None
    state.t_prev = 1.0 - 1e-9                        # a longer step: the count starts again
    assert guard.check(state) is None
    state.t_prev = 1.0
    assert guard.check(state) is None and guard.check(state) is None
    with pytest.raises(RunFailure) as err:
        guard.check(state)
    msg = str(err.value)
    assert "time step stuck at solver.dt_min = 1e-12 for 3 steps" in msg and "(step 7)" in msg, msg
    assert "fastest change u_s at x = (0.500000, 0.250000)" in msg and "min phi_s = " in msg, msg


def test_crawl_stops_a_collapsed_step_with_the_fastest_change(strip):
    """engine.guards.Crawl: `steps` consecutive steps each below ratio x the largest of the last
    accepted ones fail the run, naming the collapse, the step and the fastest unknown; one step
    at the ratio resets the count; the accepted steps are seeded from the free-energy record
    (a restart); a step landing on an output time is not counted; ratio 0 is off."""
    from types import SimpleNamespace
    from engine.errors import RunFailure
    from engine.guards import Crawl
    before, after = _two_states(strip)
    history = {"free_energy": [[0.0, 1.0], [1e-6, 0.9], [3e-6, 0.8], [4e-6, 0.7]]}   # largest step 2e-6
    state = SimpleNamespace(problem=strip, x=after, x_prev=before, t=4e-6 + 1e-10, t_prev=4e-6, extra=history,
                            ts=SimpleNamespace(getStepNumber=lambda: 9))
    guard = Crawl(1e-3, steps=3, window=10, output_times=[5e-6])
    guard.start(state)
    assert guard.check(state) is None and guard.check(state) is None
    state.t = 4e-6 + 2e-9                           # = 1e-3 x 2e-6: not shorter, the count starts again
    assert guard.check(state) is None
    state.t = 4e-6 + 1e-10
    assert guard.check(state) is None and guard.check(state) is None
    state.t_prev, state.t = 5e-6 - 1e-10, 5e-6      # lands on an output time: neither counted nor reset
    assert guard.check(state) is None
    state.t_prev, state.t = 4e-6, 4e-6 + 1e-10
    with pytest.raises(RunFailure) as err:
        guard.check(state)
    msg = str(err.value)
    assert "time step collapsed: 3 consecutive steps shorter than solver.crawl_ratio = 0.001" in msg, msg
    assert "(2.000e-06; this one 1.000e-10)" in msg and "(step 9)" in msg, msg
    assert "fastest change u_s at x = (0.500000, 0.250000)" in msg and "min phi_s = " in msg, msg
    # the window forgets: after ten accepted steps of 1e-10 the largest is 1e-10, no collapse
    for _ in range(10):
        guard.accepted(state)
    guard.count = 0
    assert all(guard.check(state) is None for _ in range(5))
    off = Crawl(0.0, steps=1, window=10)
    off.start(state)
    assert off.check(state) is None
