"""Seeded initial conditions, independent of the mesh and of the number of ranks.

The perturbation eta is drawn on rank 0 from numpy's PCG64 with the scene's
seed, on a fixed grid (initial.grid points) or as a Fourier series
(initial.modes modes), never per dof, so the same seed gives the same field on
any mesh and any partition. eta has zero mean and max |eta| = amplitude.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

import dolfinx


def perturbation(initial: dict, domain, comm=MPI.COMM_WORLD, periodic: bool = True):
    """Return eta(x) (a numpy-vectorised function of x) for the scene's [initial] table."""
    x0, x1 = domain
    length = x1 - x0
    amp, spectrum = initial["amplitude"], initial["spectrum"]
    data = None
    if comm.rank == 0:
        rng = np.random.Generator(np.random.PCG64(initial["seed"]))
        if spectrum == "white":
            n = initial["grid"]
            vals = rng.uniform(-1.0, 1.0, n + 1)
            if periodic:
                vals[-1] = vals[0]
            data = vals
        else:  # "modes": random phases and amplitudes of the first `modes` Fourier modes
            k = np.arange(1, initial["modes"] + 1)
            data = np.concatenate([rng.normal(size=k.size), rng.uniform(0, 2 * np.pi, k.size)])
    data = comm.bcast(data, root=0)

    if spectrum == "white":
        grid = np.linspace(x0, x1, data.size)

        def raw(x):
            return np.interp(x, grid, data)
        xs = grid
    else:
        kk = np.arange(1, initial["modes"] + 1)
        a, ph = data[: kk.size], data[kk.size:]

        def raw(x):
            arg = 2 * np.pi * np.outer((np.asarray(x) - x0) / length, kk) + ph
            return (np.cos(arg) * a).sum(axis=1)
        xs = np.linspace(x0, x1, 20001)
    # zero mean and max |eta| = amp, both measured on a fine sample of the profile
    fine = np.linspace(x0, x1, 20001)
    mean = np.trapezoid(raw(fine), fine) / length
    scale = np.max(np.abs(raw(np.concatenate([xs, fine])) - mean))
    scale = scale if scale > 0 else 1.0

    def eta(x):
        return amp * (raw(x) - mean) / scale
    return eta


def interpolate_fields(problem, values: dict) -> None:
    """Set the unknowns of `problem` from {field: callable(x[0]) or number} (others: 0)."""
    fns = {}
    for i, name in enumerate(problem.model.fields):
        Vi, _ = problem.W.sub(i).collapse()
        fns[name] = fi = dolfinx.fem.Function(Vi)
        value = values.get(name, 0.0)
        if callable(value):
            fi.interpolate(lambda x, value=value: value(x[0]))
        else:
            fi.x.array[:] = value
    problem.assign_fields(fns)


def initial_values(scene, eta) -> dict:
    """The scene's initial state as {field: value or callable}; potentials start at 0
    (they are algebraic: the first implicit step solves for them)."""
    p = scene.parameters
    if scene.model == "gas-liquid":
        mean = scene.initial["phi_g"]
        return {"phi_g": lambda x: mean + eta(x)}
    if scene.model == "three-phase":   # section "Numerical Simulations": slightly precompressed
        mean = p["S0"] * p["phi0"]
        return {"phi_g": lambda x: mean + eta(x), "phi": p["phi0"] - abs(p["phi_star"])}
    if scene.model == "liquid-solid":  # section "Liquid-Solid System": relaxed packing
        return {"phi": p["phi0"]}
    raise ValueError(f"no initial condition for model {scene.model}")
