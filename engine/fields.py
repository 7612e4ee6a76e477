"""Read what a run wrote (fields*.h5 next to fields*.xdmf) back, nodes sorted by position.

Serial (h5py), for plotting, tests and post-processing on one process.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from engine import records


def _time_of(key: str) -> float:
    return float(key.replace("_", "."))


def segments(outdir) -> list[Path]:
    """The h5 files of a run in order (the first run, then each restart segment)."""
    outdir = Path(outdir)
    names = records.fields_files(outdir)
    return [outdir / Path(n).with_suffix(".h5").name for n in names if (outdir / Path(n).with_suffix(".h5")).is_file()]


def _order(x: np.ndarray) -> np.ndarray:
    """Nodes sorted by x (then y, z): the same order whatever the partition that wrote them."""
    r = np.round(x, 12)
    return np.lexsort(tuple(r[:, a] for a in reversed(range(x.shape[1]))))


def read(outdir, name: str, with_cells: bool = False):
    """(times, x, values[time, node]) of field `name`, nodes sorted by x (then y, z); x is (n,)
    in 1D and (n, gdim) otherwise; with_cells also returns the cells as sorted-node indices.
    A later segment replaces the output times it shares with an earlier one."""
    by_time = {}
    x_sorted = cells = None
    for h5 in segments(outdir):
        with h5py.File(h5, "r") as f:
            if "Function" not in f or f"Function/{name}" not in f:
                continue    # a segment that wrote no output time holds the mesh only
            x = f["Mesh/mesh/geometry"][...]
            gdim = 1 if np.allclose(x[:, 1:], 0) else (2 if np.allclose(x[:, 2:], 0) else 3)
            x = x[:, :gdim]
            order = _order(x)
            x_sorted = x[order]
            if with_cells:
                inverse = np.empty_like(order)
                inverse[order] = np.arange(order.size)
                cells = inverse[f["Mesh/mesh/topology"][...]]
            for key, ds in f[f"Function/{name}"].items():
                by_time[_time_of(key)] = ds[:, 0][order]
    if x_sorted is None:
        raise FileNotFoundError(f"no field {name!r} in the fields*.h5 of {outdir}")
    times = np.array(sorted(by_time))
    x_out = x_sorted[:, 0] if x_sorted.shape[1] == 1 else x_sorted
    out = (times, x_out, np.array([by_time[t] for t in times]))
    return out + (cells,) if with_cells else out


def names(outdir) -> list[str]:
    for h5 in segments(outdir):
        with h5py.File(h5, "r") as f:
            if "Function" in f:
                return sorted(f["Function"])
    return []
