"""Read what a run wrote (fields*.h5 next to fields*.xdmf) back as sorted 1D profiles.

Serial (h5py), for plotting, tests and post-processing on one process.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np


def _time_of(key: str) -> float:
    return float(key.replace("_", "."))


def segments(outdir) -> list[Path]:
    """The h5 files of a run in order (the first run, then each restart segment)."""
    outdir = Path(outdir)
    s = outdir / "summary.json"
    names = json.loads(s.read_text()).get("fields_files", ["fields.xdmf"]) if s.is_file() else ["fields.xdmf"]
    return [outdir / Path(n).with_suffix(".h5").name for n in names if (outdir / Path(n).with_suffix(".h5")).is_file()]


def read(outdir, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, x, values[time, x]) of field `name`, sorted by x; a later segment
    replaces the output times it shares with an earlier one."""
    by_time = {}
    x_sorted = None
    for h5 in segments(outdir):
        with h5py.File(h5, "r") as f:
            x = f["Mesh/mesh/geometry"][:, 0]
            order = np.argsort(x, kind="stable")
            x_sorted = x[order]
            if f"Function/{name}" not in f:
                raise KeyError(f"{h5} has no field {name!r}; it has {sorted(f['Function'])}")
            for key, ds in f[f"Function/{name}"].items():
                by_time[_time_of(key)] = ds[:, 0][order]
    if x_sorted is None:
        raise FileNotFoundError(f"no fields*.h5 in {outdir}")
    times = np.array(sorted(by_time))
    return times, x_sorted, np.array([by_time[t] for t in times])


def names(outdir) -> list[str]:
    with h5py.File(segments(outdir)[0], "r") as f:
        return sorted(f["Function"])
