"""The one owner of the run's record files: summary.json in the output directory and
meta.json in each checkpoint. Every writer and reader goes through here.

summary.json is rewritten atomically (temporary file, then rename) at the start, at every
output time and at the end, so that it always describes the run so far; its status is
"running", "completed", "stopped", "failed" or "interrupted". A checkpoint's meta.json holds
what a restart needs to continue the run and its records (time, step size, counters, the
scene, the free-energy and metric rows, the bound minima)."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

SUMMARY = "summary.json"
META = "meta.json"


def clean(obj):
    """JSON without NaN: non-finite numbers become strings, numpy scalars become Python."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json(path: Path, data: dict, comm=None) -> None:
    """Rank 0 (or the caller, without a communicator) writes data to path atomically."""
    if comm is not None and comm.rank != 0:
        return
    atomic_write_text(Path(path), json.dumps(clean(data), indent=1))


def write_summary(outdir: Path, data: dict, comm=None) -> None:
    write_json(Path(outdir) / SUMMARY, data, comm)


def read_summary(outdir: Path) -> dict | None:
    """The run's summary, or None if the directory has none."""
    p = Path(outdir) / SUMMARY
    return json.loads(p.read_text()) if p.is_file() else None


def has_summary(outdir: Path) -> bool:
    return (Path(outdir) / SUMMARY).is_file()


def fields_files(outdir: Path) -> list[str]:
    s = read_summary(outdir)
    return (s or {}).get("fields_files", ["fields.xdmf"])


def write_meta(ckpt_dir: Path, meta: dict) -> None:
    atomic_write_text(Path(ckpt_dir) / META, json.dumps(clean(meta), indent=1))


def read_meta(ckpt_dir: Path) -> dict:
    return json.loads((Path(ckpt_dir) / META).read_text())


def has_meta(ckpt_dir: Path) -> bool:
    return (Path(ckpt_dir) / META).is_file()
