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
