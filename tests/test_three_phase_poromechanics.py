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

from conftest import run_scenes
from engine import records, scene

SMOOTH = ['initial.spectrum="modes"', "initial.modes=50"]
EARLY = SMOOTH + ["time.t_end=0.004", "time.output_times=[0.001, 0.002, 0.004]"]


@pytest.fixture(scope="module")
def interval_runs(tmp_path_factory):
    return run_scenes(tmp_path_factory, "tpp1d", {
        "uniaxial": scene.load("cavity", EARLY),
        "eulerian": scene.load("cavity-2d", EARLY + ["mesh.domain=[0.0, 1.0]", "mesh.cells=400"])})


def _by_time(summary):
    return {round(m["t"], 12): m for m in summary["metrics"]}


def test_interval_equals_the_1d_cavity_model(interval_runs):
    """400 Q3 cells against the scene's 1000 P1 cells, through the cavities' opening (t = 1e-3:
    packing 0.675) to t = 4e-3. Measured: 6 = 6 cavities at each time; packing 0.67530 / 0.67548,
    0.69262 / 0.69253, 0.69301 / 0.69292; mean widths 0.0283 / 0.0288, 0.0304 / 0.0312, 0.0308 /
    0.0312 (the Eulerian widths are counted on 401 output vertices: +-0.0025). The gas and the
    solid conserved (1e-10), the free energy falls."""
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
    # the free energy falls: overall, and at every step to 1e-4 |E| (measured: 7 of 276 steps rise,
    # by up to 2.4e-5 |E|: the semi-discrete identity is not exact in this form, docs/model.md)
    E = np.array([e for _, e in s2["free_energy"]])
    assert E[-1] < E[0] - 0.1
    assert np.all(np.diff(E) <= 1e-4 * np.abs(E).max())
