"""In-process runs on MPI.COMM_WORLD: the same test is run serially and under mpirun -n 2."""
import json
import tempfile
from pathlib import Path

import numpy as np
from mpi4py import MPI

from engine import records, scene
from solver.run import run

SMALL = ["mesh.cells=128", "initial.grid=128", "Gamma1=1e-3", "time.t_end=2e-3", "time.outputs=4"]


def _shared_tmp():
    comm = MPI.COMM_WORLD
    d = tempfile.mkdtemp(prefix="ppf-test-") if comm.rank == 0 else None
    return Path(comm.bcast(d, root=0))


def test_run_in_process_conserves_gas_and_writes_outputs():
    comm = MPI.COMM_WORLD
    out = _shared_tmp() / "gl"
    sc = scene.load("gas-liquid", SMALL)
    assert run(sc, out, quiet=True, comm=comm) == 0
    s = records.read_summary(out)
    assert s["status"] == "completed" and s["ranks"] == comm.size
    assert abs(s["conserved"]["relative_drift"]["gas"]) < 1e-10
    E = np.array(s["free_energy"])[:, 1]
    assert np.all(np.diff(E) <= 1e-9 * abs(E[0]))
    assert s["metrics"][-1]["domains"] == 5   # measured; the same at 256 cells and at time tolerance 1e-7


def test_partition_independent_initial_condition():
    """The seeded perturbation does not depend on the number of ranks or the mesh."""
    from engine.initial import perturbation
    sc = scene.load("gas-liquid", SMALL)
    eta = perturbation(sc.initial, [sc.mesh["domain"]], MPI.COMM_WORLD, [True])

    def at(x):
        x = np.atleast_1d(np.asarray(x, dtype=float))
        return eta(np.vstack([x, 0 * x, 0 * x]))
    x = np.linspace(0, 1, 7)
    ref = MPI.COMM_WORLD.bcast(at(x), root=0)
    np.testing.assert_array_equal(at(x), ref)
    assert np.max(np.abs(at(np.linspace(0, 1, 5001)))) <= sc.initial["amplitude"] * (1 + 1e-12)
    assert abs(at(0.0) - at(1.0))[0] < 1e-15  # periodic
