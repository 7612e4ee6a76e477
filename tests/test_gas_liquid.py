"""The gas-liquid scene end to end: conservation, energy decay, spinodal decomposition
and coarsening, outputs, serial = 2 ranks."""
import json

import numpy as np
import pytest

from conftest import SMALL, run_cli, serial_only, summary
from engine import fields


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("gl")
    run_cli("run", "gas-liquid", *SMALL, "--quiet", "--output", str(base / "serial"))
    run_cli("run", "gas-liquid", *SMALL, "--quiet", "--output", str(base / "mpi2"), ranks=2)
    return base


@serial_only
def test_outputs_written(small_runs):
    out = small_runs / "mpi2"
    s = summary(out)
    assert s["status"] == "completed" and s["ranks"] == 2
    for key in ("parameters", "versions", "steps", "rejected", "newton_iterations", "linear_iterations",
                "wall_time", "conserved", "free_energy", "metrics", "t_final"):
        assert key in s
    assert s["t_final"] == pytest.approx(0.01, rel=1e-12)
    assert (out / "fields.xdmf").is_file() and (out / "fields.h5").is_file()
    assert (out / "checkpoints" / "latest").is_file()
    t, x, phi_g = fields.read(out, "phi_g")
    assert len(t) == 12 + 1 and x.size == 201
    assert np.all(np.isfinite(phi_g))
    assert set(fields.names(out)) == {"phi_g", "phi_l", "nu_g"}


@serial_only
@pytest.mark.parametrize("run", ["serial", "mpi2"])
def test_gas_conserved_and_energy_decreases(small_runs, run):
    s = summary(small_runs / run)
    assert abs(s["conserved"]["relative_drift"]["gas"]) < 1e-10
    E = np.array(s["free_energy"])[:, 1]
    assert np.all(np.diff(E) <= 1e-9 * abs(E[0])), np.diff(E).max()
    assert E[-1] < 0.8 * E[0]


@serial_only
def test_domains_form_then_coarsen(small_runs):
    d = [m["domains"] for m in summary(small_runs / "mpi2")["metrics"]]
    peak = int(np.argmax(d))
    # spinodal decomposition into 6 domains, coarsening to 4 by t = 0.01 (measured; the same
    # counts at 400 cells and at time tolerance 1e-6)
    assert d[peak] == 6
    assert d[-1] == 4
    assert all(a >= b for a, b in zip(d[peak:], d[peak + 1:]))


@serial_only
def test_serial_equals_two_ranks(small_runs):
    t1, x1, v1 = fields.read(small_runs / "serial", "phi_g")
    t2, x2, v2 = fields.read(small_runs / "mpi2", "phi_g")
    np.testing.assert_allclose(x1, x2, atol=1e-14)
    np.testing.assert_allclose(t1, t2, rtol=1e-12)
    # same steps up to round-off, so agreement to far below the time tolerance (1e-4)
    assert np.max(np.abs(v1 - v2)) < 1e-6
    s1, s2 = summary(small_runs / "serial"), summary(small_runs / "mpi2")
    assert abs(s1["steps"] - s2["steps"]) <= 2
