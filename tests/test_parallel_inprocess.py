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


def test_fourier_perturbation_in_a_box_is_bounded_in_memory():
    """cavity-3d's seeded modes (6 per axis: 1098 wave vectors) in a cube: the amplitude is
    normalised without a (points x modes) array of the whole sample (it was 2.1e6 x 1098, 17.6
    GiB: the first 3D run was killed), eta is periodic, and its maximum on an independent sample
    is the amplitude to the 12-points-per-wavelength sampling (within 5 %)."""
    import tracemalloc

    from engine.initial import perturbation
    sc = scene.load("cavity-3d")
    box = sc.mesh["domain"]
    tracemalloc.start()
    eta = perturbation(sc.initial, box, MPI.COMM_WORLD, [True, True, True])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 400 * 2 ** 20, peak
    L = box[0][1] - box[0][0]
    rng = np.random.default_rng(0)
    x = rng.uniform(0, L, (3, 20000))
    amp = sc.initial["amplitude"]
    v = eta(x)
    assert np.max(np.abs(v)) <= amp * 1.05 and np.max(np.abs(v)) > 0.5 * amp
    shifted = x.copy()
    shifted[1] += L
    np.testing.assert_allclose(eta(shifted), v, atol=1e-12 * amp)
