"""Seeded initial conditions, independent of the mesh and of the number of ranks.

The perturbation eta is drawn on rank 0 from numpy's PCG64 with the scene's seed, on a fixed
grid (initial.grid points per direction, "white") or as a Fourier series (initial.modes modes
per direction, "modes"), never per dof, so the same seed gives the same field on any mesh and
any partition; it has zero mean and max |eta| = amplitude. It varies along initial.axes (all
directions if empty): a 2D strip with axes = [0] gets exactly the 1D perturbation.
Deterministic profiles: "mode" (amplitude cos(2 pi n.(x - x0)/L + phase), n = initial.wave)
and "pfhub1" (the PFHub benchmark 1 initial condition, amplitude = its epsilon).
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

import dolfinx


def _line(initial: dict, x0: float, x1: float, data, periodic: bool):
    """The 1D profile (unnormalised) and its sample points."""
    if initial["spectrum"] == "white":
        grid = np.linspace(x0, x1, data.size)
        return (lambda x: np.interp(x, grid, data)), grid
    kk = np.arange(1, initial["modes"] + 1)
    a, ph = data[: kk.size], data[kk.size:]

    def raw(x):
        arg = 2 * np.pi * np.outer((np.asarray(x) - x0) / (x1 - x0), kk) + ph
        return (np.cos(arg) * a).sum(axis=1)
    return raw, np.linspace(x0, x1, 20001)


def _draw(initial: dict, n_axes: int, comm, periodic):
    data = None
    if comm.rank == 0:
        rng = np.random.Generator(np.random.PCG64(initial["seed"]))
        if initial["spectrum"] == "white":
            n = initial["grid"]
            vals = rng.uniform(-1.0, 1.0, (n + 1,) * n_axes)
            for a in range(n_axes):       # periodic: the last grid plane is the first
                if periodic[a]:
                    idx = [slice(None)] * n_axes
                    idx[a], src = -1, [slice(None)] * n_axes
                    src[a] = 0
                    vals[tuple(idx)] = vals[tuple(src)]
            data = vals
        elif n_axes == 1:
            k = np.arange(1, initial["modes"] + 1)
            data = np.concatenate([rng.normal(size=k.size), rng.uniform(0, 2 * np.pi, k.size)])
        else:   # wave vectors with components in [-modes, modes], half of them (k and -k are one mode)
            m = initial["modes"]
            ks = np.array(np.meshgrid(*[np.arange(-m, m + 1)] * n_axes, indexing="ij")).reshape(n_axes, -1).T
            ks = ks[[tuple(k) > (0,) * n_axes for k in ks]]
            data = (ks, rng.normal(size=len(ks)), rng.uniform(0, 2 * np.pi, len(ks)))
    return comm.bcast(data, root=0)


#: points per chunk of the sum of modes
CHUNK = 4096


def perturbation(initial: dict, box, comm=MPI.COMM_WORLD, periodic=(True,)):
    """eta(x) (numpy-vectorised, x of shape (3, n)) for the scene's [initial] table on the
    domain box [[lo, hi], ...]."""
    amp, spectrum = initial["amplitude"], initial["spectrum"]
    gdim = len(box)
    axes = list(initial.get("axes") or range(gdim))
    if spectrum == "mode":
        n = np.array(initial["wave"], dtype=float)
        L = np.array([box[a][1] - box[a][0] for a in axes])
        lo = np.array([box[a][0] for a in axes])
        return lambda x: amp * np.cos(2 * np.pi * ((x[axes].T - lo) / L) @ n + initial["phase"])
    if spectrum == "pfhub1":   # the benchmark's cosines, amplitude its epsilon (analysis.pfhub)
        from analysis.pfhub import initial_c
        return lambda x: initial_c(x[0], x[1], c0=0.0, epsilon=amp)
    per = [periodic[a] for a in axes]
    data = _draw(initial, len(axes), comm, per)
    if len(axes) == 1:
        (x0, x1), a = box[axes[0]], axes[0]
        raw1, xs = _line(initial, x0, x1, data, per[0])
        # zero mean and max |eta| = amp, both measured on a fine sample of the profile
        fine = np.linspace(x0, x1, 20001)
        mean = np.trapezoid(raw1(fine), fine) / (x1 - x0)
        scale = np.max(np.abs(raw1(np.concatenate([xs, fine])) - mean))
        scale = scale if scale > 0 else 1.0
        return lambda x: amp * (raw1(x[a]) - mean) / scale
    sub = [box[a] for a in axes]
    if spectrum == "white":
        from scipy.interpolate import RegularGridInterpolator
        grids = [np.linspace(lo, hi, data.shape[i]) for i, (lo, hi) in enumerate(sub)]
        interp = RegularGridInterpolator(grids, data)
        w = data.copy()   # the multilinear interpolant: trapezoid mean, maximum at the grid points
        for i in range(len(axes)):
            w = np.trapezoid(w, grids[i], axis=0)
        mean = w / np.prod([hi - lo for lo, hi in sub])
        scale = np.max(np.abs(data - mean)) or 1.0

        def eta(x):
            pts = np.clip(x[axes].T, [lo for lo, _ in sub], [hi for _, hi in sub])
            return amp * (interp(pts) - mean) / scale
        return eta
    ks, a_k, ph = data
    L = np.array([hi - lo for lo, hi in sub])
    lo = np.array([lo for lo, _ in sub])

    def raw(pts):      # in chunks: a (points x modes) array of a 3D box would not fit in memory
        out = np.empty(pts.shape[0])
        for i in range(0, pts.shape[0], CHUNK):
            out[i:i + CHUNK] = (np.cos(2 * np.pi * ((pts[i:i + CHUNK] - lo) / L) @ ks.T + ph) * a_k).sum(axis=1)
        return out
    # the maximum sampled on a fine grid: 129 points per direction in a plane; in a box 12 per
    # shortest wavelength (129^3 points x 1098 modes is 2.3e9 cosines)
    n_fine = 129 if len(axes) <= 2 else 12 * int(np.abs(ks).max()) + 1
    fine = np.stack(np.meshgrid(*[np.linspace(l, h, n_fine) for l, h in sub], indexing="ij"), -1).reshape(-1, len(axes))
    scale = np.max(np.abs(raw(fine))) or 1.0    # every mode has zero mean
    return lambda x: amp * raw(x[axes].T) / scale


def interpolate_fields(problem, values: dict) -> None:
    """Set the unknowns of `problem` from {field: callable(x) (x: (3, n) coordinates) or number}
    (others: 0)."""
    fns = {}
    for i, name in enumerate(problem.model.fields):
        Vi, _ = problem.W.sub(i).collapse()
        fns[name] = fi = dolfinx.fem.Function(Vi)
        value = values.get(name, 0.0)
        if callable(value):
            fi.interpolate(value)
        else:
            fi.x.array[:] = value
    problem.assign_fields(fns)


def initial_values(scene, eta) -> dict:
    """The scene's initial state as {field: value or callable} (the model's own initial state;
    potentials start at 0: they are algebraic, solved for before the first step)."""
    from forms.models import MODELS
    return dict(MODELS[scene.model].initial(scene.parameters, scene.initial, eta))
