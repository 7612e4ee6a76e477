"""The admissible predictor (engine.stepping.admissible_predictor): a Newton start outside the
domain of the logarithms is pulled back along the segment toward the last accepted state, to
the farthest admissible point of the halving sequence; an admissible start is left alone. The
admissible step (engine.stepping.admissible_step, the Newton pre-check) shortens a step the
same way. Checked against states set by hand (the segment and its admissible part known exactly)."""
import numpy as np
import pytest
from mpi4py import MPI

from engine import bounds, scene, stepping
from engine.initial import interpolate_fields
from engine.problem import build

COMM = MPI.COMM_WORLD


class _TS:
    """What the predictor asks of TS: the last accepted state."""

    def __init__(self, x):
        self.x = x

    def getSolution(self):
        return self.x


@pytest.fixture(scope="module")
def problem():
    return build(scene.load("cavity", ["mesh.cells=40", "initial.amplitude=0.0"]), COMM)


def _state(pb, phi_g):
    interpolate_fields(pb, {"phi_g": phi_g, "phi": 0.5})
    x = pb.create_vector()
    pb.get_state(x)
    return x


def test_inadmissible_start_is_pulled_back(problem):
    x_n = _state(problem, 0.275)                      # phi_l = 0.225 everywhere
    x = _state(problem, lambda x: 0.275 + 0.6 * np.exp(-((x[0] - 0.4) / 0.05) ** 2))   # phi_l < 0
    x0 = x.copy()
    guess = stepping.admissible_predictor(problem, _TS(x_n))
    guess(None, x)
    # phi_l = 0.225 - lam 0.6 g(x) at the nodes, max g = 1 at x = 0.4: admissible for lam < 0.375,
    # so the halving sequence stops at lam = 0.25
    expected = x_n.copy()
    expected.axpy(0.25, x0 - x_n)
    assert np.allclose(x.getArray(), expected.getArray(), atol=1e-14)
    problem.set_state(x)
    assert min(m for m, _ in bounds.minima(problem).values()) > 0
    assert problem.assemblies["predictor_cuts"] == 1


def test_admissible_start_is_kept(problem):
    x_n = _state(problem, 0.275)
    x = _state(problem, lambda x: 0.275 + 0.1 * np.sin(2 * np.pi * x[0]))
    x0 = x.copy()
    before = problem.assemblies.get("predictor_cuts", 0)
    stepping.admissible_predictor(problem, _TS(x_n))(None, x)
    assert np.array_equal(x.getArray(), x0.getArray())
    assert problem.assemblies["predictor_cuts"] == before


def test_inadmissible_newton_step_is_shortened(problem):
    """The pre-check y -> lam y (the iterate x - lam y): phi_l = 0.225 - lam 0.6 g(x) is
    admissible for lam < 0.375, so lam = 0.25; a step that stays admissible is left alone.
    Each shortened step is counted."""
    x = _state(problem, 0.275)
    bad = _state(problem, lambda x: 0.275 + 0.6 * np.exp(-((x[0] - 0.4) / 0.05) ** 2))
    y = x - bad                                       # x - y = bad: phi_l < 0 near x = 0.4
    y0 = y.copy()
    check = stepping.admissible_step(problem)
    before = problem.assemblies["precheck_cuts"]
    check(x, y)
    assert np.allclose(y.getArray(), 0.25 * y0.getArray(), atol=1e-14)
    assert problem.assemblies["precheck_cuts"] == before + 1
    small = _state(problem, lambda x: 0.275 + 0.1 * np.sin(2 * np.pi * x[0]))
    y = x - small
    y0 = y.copy()
    check(x, y)
    assert np.array_equal(y.getArray(), y0.getArray())
    assert problem.assemblies["precheck_cuts"] == before + 1
