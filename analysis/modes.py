"""Amplitudes of a periodic field's Fourier modes, and the formation time they predict.

A seeded perturbation eta grows, in the linear regime, as the sum of its Fourier modes, each at
the LSA's rate s(|k|); where only a few wave vectors of a periodic box are unstable (cavity-2d at
D = 1.5: |k| = 2 pi/L alone), the time for the first cavity to form is set by the amplitude
A = max over those modes of |eta_k|: t_f = C - ln(A)/s, C the same for every seed."""
from __future__ import annotations

import itertools

import numpy as np


def mode_amplitudes(f, lengths, waves, n: int = 256) -> np.ndarray:
    """|eta_k| of f (callable on (dim, m) points) for each integer wave vector n_a in waves, the
    mode amplitude of a cos(2 pi n.x/L + phase): sampled on an n^dim periodic grid of the box
    [0, L_a] (exact for modes with |n_a| < n/2)."""
    L = np.asarray(lengths, dtype=float)
    axes = [np.arange(n) * La / n for La in L]
    X = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")])
    values = np.asarray(f(X), dtype=float)
    out = []
    for w in waves:
        phase = 2 * np.pi * (np.asarray(w, dtype=float) / L) @ X
        out.append(2 * abs(np.mean(values * np.exp(-1j * phase))))
    return np.array(out)


def unstable_waves(lengths, band) -> list[tuple[int, ...]]:
    """The integer wave vectors n of the box (one of n, -n) with 2 pi |n/L| inside band [k_a, k_b]."""
    L = np.asarray(lengths, dtype=float)
    top = [int(np.ceil(band[1] * La / (2 * np.pi))) for La in L]
    waves = []
    for w in itertools.product(*[range(-t, t + 1) for t in top]):
        if w <= (0,) * len(w):
            continue
        k = 2 * np.pi * np.linalg.norm(np.asarray(w) / L)
        if band[0] <= k <= band[1]:
            waves.append(tuple(int(v) for v in w))
    return waves


def formation_fit(t_f, amplitudes) -> tuple[float, float, float]:
    """Least-squares t_f = C - ln(A)/s over the members: (s, C, rms residual)."""
    a = np.log(np.asarray(amplitudes, dtype=float))
    t = np.asarray(t_f, dtype=float)
    slope, C = np.polyfit(a, t, 1)
    return float(-1 / slope), float(C), float(np.sqrt(np.mean((t - (C + slope * a)) ** 2)))
