"""analysis.modes: Fourier amplitudes of a periodic field against fields built from known modes,
the box's unstable wave vectors against a hand count, and the formation-time fit against exact
data (pure numpy)."""
import numpy as np
import pytest

from analysis.modes import formation_fit, mode_amplitudes, unstable_waves


def test_amplitudes_of_known_modes_on_a_rectangle():
    L = (0.125, 0.25)

    def f(x):
        u, v = x[0] / L[0], x[1] / L[1]
        return (0.3 * np.cos(2 * np.pi * u + 0.7) + 0.1 * np.sin(2 * np.pi * 2 * v)
                + 0.05 * np.cos(2 * np.pi * (u - 3 * v) - 1.0) + 0.02)
    a = mode_amplitudes(f, L, [(1, 0), (0, 2), (1, -3), (-1, 3), (0, 1), (2, 2)], n=64)
    assert a == pytest.approx([0.3, 0.1, 0.05, 0.05, 0.0, 0.0], abs=1e-12)


def test_unstable_waves_of_the_box():
    """0.125 box: |k| = 50.3 (n = (1, 0), (0, 1)), 71.1 (the diagonals (1, 1), (1, -1)), 100.5."""
    assert unstable_waves((0.125, 0.125), [0.0, 69.98]) == [(0, 1), (1, 0)]
    assert unstable_waves((0.125, 0.125), [60.0, 80.0]) == [(1, -1), (1, 1)]
    assert unstable_waves((0.125, 0.125), [0.0, 40.0]) == []
    assert sorted(unstable_waves((0.125, 0.125, 0.125), [0.0, 60.0])) == [(0, 0, 1), (0, 1, 0), (1, 0, 0)]
    assert unstable_waves((0.25, 0.125), [0.0, 30.0]) == [(1, 0)]


def test_formation_fit_recovers_the_rate():
    A = np.array([1e-4, 3e-4, 9e-4, 5e-5])
    s, C, rms = formation_fit(0.004 - np.log(A) / 600.0, A)
    assert s == pytest.approx(600.0) and C == pytest.approx(0.004) and rms < 1e-12
