"""Scene metrics computed from gathered 1D profiles (rank 0 holds the whole profile)."""
from __future__ import annotations

import numpy as np

from analysis import sharp_interface as si


def gather_profile(fn, periodic: bool):
    """(x, values) of a scalar Lagrange function, sorted by x, on rank 0 (None elsewhere).

    On a periodic domain the duplicate end point is dropped."""
    V = fn.function_space
    n = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n, 0]
    v = fn.x.array[:n]
    comm = V.mesh.comm
    xs = comm.gather(x, root=0)
    vs = comm.gather(v, root=0)
    if comm.rank != 0:
        return None, None
    x = np.concatenate(xs)
    v = np.concatenate(vs)
    order = np.argsort(x, kind="stable")
    x, v = x[order], v[order]
    if periodic:
        x, v = x[:-1], v[:-1]
    return x, v


def runs(mask: np.ndarray, periodic: bool) -> list[tuple[int, int]]:
    """Maximal runs [start, stop) of True in mask; on a periodic domain a run may wrap."""
    m = np.asarray(mask, dtype=bool)
    n = m.size
    if n == 0 or not m.any():
        return []
    if m.all():
        return [(0, n)]
    if periodic:
        shift = int(np.argmin(m))          # start the scan at a False entry
        mm = np.roll(m, -shift)
    else:
        shift, mm = 0, m
    edges = np.diff(np.concatenate([[0], mm.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [((s + shift) % n, (e + shift - 1) % n + 1) for s, e in zip(starts, stops)]


def count_domains(values: np.ndarray, threshold: float, periodic: bool) -> int:
    """Number of connected regions where values > threshold (periodic runs joined)."""
    return len(runs(values > threshold, periodic))


def run_widths(x: np.ndarray, mask: np.ndarray, length: float, periodic: bool) -> list[float]:
    """Widths of the runs of mask, in units of x (node spacing times run length)."""
    h = length / x.size if periodic else (x[-1] - x[0]) / max(x.size - 1, 1)
    widths = []
    for s, e in runs(mask, periodic):
        k = (e - s) % x.size or x.size
        widths.append(k * h)
    return widths


def gas_liquid(problem, profiles: dict, threshold: float) -> dict:
    """Metrics of the gas-liquid scene: gas-rich domains (phi_g > threshold)."""
    x, phi_g = profiles["phi_g"]
    if x is None:
        return {}
    periodic = problem.scene.mesh["periodic"]
    return {"domains": count_domains(phi_g, threshold, periodic),
            "phi_g_min": float(phi_g.min()), "phi_g_max": float(phi_g.max())}


def _extrema(profiles, names):
    out = {}
    for name in names:
        if name in profiles and profiles[name][0] is not None:
            v = profiles[name][1]
            out[f"{name}_min"], out[f"{name}_max"] = float(v.min()), float(v.max())
    return out


def three_phase(problem, profiles: dict, threshold: float) -> dict:
    """Cavities (periodic connected regions with phi_s < threshold), their widths, the solid
    fraction of the compressed packing (median phi_s where phi_s >= threshold), extrema."""
    x, phi_s = profiles["phi_s"]
    if x is None:
        return {}
    periodic = problem.scene.mesh["periodic"]
    x0, x1 = problem.scene.mesh["domain"]
    cav = phi_s < threshold
    widths = run_widths(x, cav, x1 - x0, periodic)
    packing = phi_s[~cav]
    r = runs(cav, periodic)
    centres = sorted(((s0 + ((e - s0) % x.size or x.size) / 2) % x.size) * (x1 - x0) / x.size + x0 for s0, e in r)
    if len(centres) > 1:
        gaps = np.diff(centres + [centres[0] + (x1 - x0)]) if periodic else np.diff(centres)
        spacing = float(np.mean(gaps))
    else:
        spacing = float(x1 - x0) if centres else 0.0
    out = {"cavities": len(widths), "cavity_widths": widths,
           "cavity_width_mean": float(np.mean(widths)) if widths else 0.0,
           "cavity_spacing_mean": spacing,
           "packing_phi_s": float(np.median(packing)) if packing.size else float("nan")}
    out.update(_extrema(profiles, ("phi_g", "phi_s", "d", "sigma_xx")))
    return out


def liquid_solid(problem, profiles: dict, threshold: float) -> dict:
    """Edge of the packing delta (first x where phi_s reaches half its relaxed value 1 - phi0)
    and the porosity at the outlet phi(1)."""
    x, phi = profiles["phi"]
    if x is None:
        return {}
    phi0 = problem.scene.parameters["phi0"]
    phi_s = 1 - phi
    half = 0.5 * (1 - phi0)
    i = int(np.argmax(phi_s >= half))
    if phi_s[i] < half:
        delta = None   # the packing has no edge (no node reaches half the relaxed solid fraction)
    elif i == 0:
        delta = float(x[0])
    else:  # linear interpolation between the nodes around the crossing
        delta = float(x[i - 1] + (half - phi_s[i - 1]) * (x[i] - x[i - 1]) / (phi_s[i] - phi_s[i - 1]))
    out = {"delta": delta, "phi_at_1": float(phi[-1])}
    ref = sharp_interface_reference(problem)
    if ref is not None:
        out["rms_sharp_interface"] = si.rms_difference(x, phi, ref)
    out.update(_extrema(profiles, ("phi", "d", "sigma_xx")))
    return out


def sharp_interface_reference(problem):
    """The steady sharp-interface solution for the scene's parameters (cached), or None
    when there is no imposed flow (Q0 = 0)."""
    cache = problem.__dict__.setdefault("_cache", {})
    if "sharp_interface" not in cache:
        p = problem.scene.parameters
        ok = p.get("Q0", 0) > 0 and problem.comm.rank == 0
        try:
            cache["sharp_interface"] = si.quadrature(p) if ok else None
        except ValueError:   # no steady sharp-interface state for these parameters: no reference
            cache["sharp_interface"] = None
    return cache["sharp_interface"]


SCENE_METRICS = {"gas-liquid": gas_liquid, "three-phase": three_phase, "liquid-solid": liquid_solid}


def compute(problem, threshold: float) -> dict:
    """Gather the output fields and evaluate the model's metrics (result on rank 0)."""
    fields = problem.update_outputs()
    periodic = problem.scene.mesh["periodic"]
    profiles = {k: gather_profile(f, periodic) for k, f in fields.items()}
    fn = SCENE_METRICS.get(problem.model.name)
    out = fn(problem, profiles, threshold) if fn else {}
    return problem.comm.bcast(out, root=0)
