"""The one owner of the run's record files: summary.json in the output directory and
meta.json in each checkpoint. Every writer and reader goes through here.

summary.json is rewritten atomically (temporary file, then rename) at the start, at every
output time and at the end, so that it always describes the run so far; its status is
"running", "completed", "stopped", "failed" or "interrupted". A checkpoint's meta.json holds
what a restart needs to continue the run and its records (time, step size, counters, the
scene, the free-energy and metric rows, the bound minima)."""
from __future__ import annotations

import errno
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np

from engine import collective

SUMMARY = "summary.json"
META = "meta.json"

#: the PETSc options this process started PETSc with (the command line after '--', set by the
#: CLI): not part of any scene, so each segment of a run records them in summary.json
PETSC_COMMAND_LINE: list[str] = []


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
    """path.tmp, then renamed to path; on any error the temporary file is removed."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json(path: Path, data: dict, comm=None) -> None:
    """Rank 0 (or the caller, without a communicator) writes data to path atomically; an error
    there is an IOFailure on every rank (engine.collective)."""
    collective.on_rank0(comm, f"writing {path}", atomic_write_text, Path(path), json.dumps(clean(data), indent=1))


#: the bulk of a summary, left out of the compact one written when the disk is full
ROWS = ("free_energy", "metrics")


def _write_summary(path: Path, data: dict) -> None:
    try:
        atomic_write_text(path, json.dumps(clean(data), indent=1))
    except OSError as e:
        if e.errno != errno.ENOSPC or data.get("status", "running") == "running" or not path.is_file():
            raise
        # A full disk at the end of a run: its final status matters more than the rows (which
        # free_energy.csv and the checkpoint's meta.json keep). A compact summary, written in
        # place over the old one, needs no new blocks.
        small = {k: v for k, v in data.items() if k not in ROWS}
        small["compact"] = "the disk was full: free_energy and metrics left out (see free_energy.csv)"
        text = json.dumps(clean(small), indent=1).encode()
        if len(text) > path.stat().st_size:
            raise
        with open(path, "r+b") as f:
            f.write(text)
            f.truncate()
            f.flush()
            os.fsync(f.fileno())


def write_summary(outdir: Path, data: dict, comm=None) -> None:
    """summary.json, atomically, by rank 0; IOFailure on every rank if it cannot be written."""
    path = Path(outdir) / SUMMARY
    collective.on_rank0(comm, f"writing {path}", _write_summary, path, data)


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


def energy_rises(rows, rel: float = 1e-10) -> dict:
    """Where the free energy rose from one accepted step to the next by more than rel |E| (the
    gradient flows dissipate: dE/dt <= 0, exactly in the discrete forms of the skeleton models,
    tests/test_energy_law.py; BDF's own error may leave rises of its size): the number of such
    steps, the largest rise relative to |E| and its time, and the sum of the rises. rows: [t, E]."""
    steps, largest, at, total = 0, 0.0, None, 0.0
    for (_, e0), (t1, e1) in zip(rows, rows[1:]):
        rise = e1 - e0
        if rise > rel * max(abs(e0), abs(e1)):
            steps += 1
            total += rise
            if rise / max(abs(e0), 1e-300) > largest:
                largest, at = rise / max(abs(e0), 1e-300), t1
    return {"steps": steps, "largest_relative": largest, "at": at, "total": total}


#: the packages whose code makes a run's numbers (a change in any of them may change the result)
SOURCE_PACKAGES = ("forms", "engine", "solver", "analysis")


def source_identity(root: Path | None = None) -> dict:
    """Which code ran: the commit checked out at the project's root (read from .git, no git
    binary needed; "unknown" outside a clone) and a SHA-256 of the Python sources of
    SOURCE_PACKAGES (16 hex digits), which also tells an edited tree from its commit."""
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    digest = hashlib.sha256()
    for path in sorted(p for pkg in SOURCE_PACKAGES for p in (root / pkg).rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return {"porous-pf": _commit(root / ".git"), "source_sha256": digest.hexdigest()[:16]}


def _commit(git: Path) -> str:
    try:
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref: "):
            return head
        ref = head[5:]
        if (git / ref).is_file():
            return (git / ref).read_text().strip()
        for line in (git / "packed-refs").read_text().splitlines():
            if line.endswith(" " + ref):
                return line.split()[0]
    except OSError:
        pass
    return "unknown"
