"""Checkpoints (adios4dolfinx): mesh + every unknown, readable on any number of ranks.

Layout in the output directory:
    checkpoints/step-00001234/state.bp   mesh and one function per unknown
    checkpoints/step-00001234/meta.json  time, step size, counters, scene, records, and the
                                         size and sha256 of every file of state.bp
    checkpoints/latest                   name of the newest complete checkpoint
A checkpoint is written under a temporary name and renamed when complete, and
`latest` is replaced atomically, so a kill at any moment leaves the previous
checkpoint intact and readable. A write that fails (a full disk) removes the temporary
checkpoint and is an IOFailure on every rank. Before a restart reads a checkpoint, its files
are checked against meta.json (check); a damaged one is skipped for the newest intact one (find).
"""
from __future__ import annotations

import errno
import hashlib
import os
import re
import shutil
from pathlib import Path

import adios4dolfinx
import dolfinx

from engine import collective, records
from engine.errors import IOFailure
from adios4dolfinx.adios2_helpers import adios2 as _adios2

Mode = _adios2.Mode
from mpi4py import MPI

ENGINE = "BP4"
#: free space a checkpoint needs, checked before it is written (ADIOS2 cannot fail a collective
#: write cleanly): 1.1 times the last one written here, or BYTES_PER_DOF per unknown for the
#: first (measured: 40 to 75), plus MARGIN
BYTES_PER_DOF, MARGIN = 128, 16 * 1024
_last_size: dict[str, int] = {}   # rank 0: checkpoints/ directory -> size of the last checkpoint
#: what meta.json must have for a restart (besides the file list)
META_KEYS = ("t", "dt", "counts", "scene", "start_totals", "files")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files(ckpt: Path) -> dict:
    """relative path -> {size, sha256} of every file of state.bp."""
    return {str(p.relative_to(ckpt)): {"size": p.stat().st_size, "sha256": _sha256(p)}
            for p in sorted((ckpt / "state.bp").rglob("*")) if p.is_file()}


def _prepare(root: Path, tmp: Path, dofs: int) -> None:
    root.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(tmp, ignore_errors=True)
    last = _last_size.get(str(root))
    need = (int(1.1 * last) if last else BYTES_PER_DOF * dofs) + MARGIN
    free = shutil.disk_usage(root).free
    if free < need:
        raise OSError(errno.ENOSPC, f"No space left on device ({free} bytes free, a checkpoint needs "
                                    f"about {need})", str(root))


def _complete(root: Path, tmp: Path, final: Path, meta: dict, keep: int) -> None:
    files = _files(tmp)
    records.write_meta(tmp, {**meta, "files": files})
    _last_size[str(root)] = sum(f["size"] for f in files.values())
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    records.atomic_write_text(root / "latest", final.name + "\n")
    # a later step than this one is of a timeline a restart from an earlier checkpoint left
    done = sorted(p for p in root.glob("step-*") if p.is_dir() and _STEP.match(p.name))
    for old in done[:done.index(final) + 1][:-keep] + done[done.index(final) + 1:]:
        shutil.rmtree(old, ignore_errors=True)


def write(problem, outdir: Path, meta: dict, keep: int = 2) -> Path:
    """Write a checkpoint (collective). On any failure the temporary checkpoint is removed
    and IOFailure is raised on every rank; the earlier checkpoints are untouched."""
    comm = problem.comm
    root = Path(outdir) / "checkpoints"
    name = f"step-{meta['counts']['steps']:08d}"
    final = root / name
    tmp = root / (name + ".tmp")
    bp = tmp / "state.bp"
    imap = problem.W.dofmap.index_map
    collective.on_rank0(comm, f"writing checkpoint {final}", _prepare, root, tmp,
                        imap.size_global * problem.W.dofmap.index_map_bs)
    try:
        collective.agree(comm, f"writing checkpoint {final}", adios4dolfinx.write_mesh, bp, problem.mesh,
                         engine=ENGINE, mode=Mode.Write)
        for i, field in enumerate(problem.model.fields):
            f = problem.u.sub(i).collapse()
            f.name = field
            collective.agree(comm, f"writing checkpoint {final}", adios4dolfinx.write_function, bp, f,
                             engine=ENGINE, mode=Mode.Append, time=0.0, name=field)
        collective.on_rank0(comm, f"writing checkpoint {final}", _complete, root, tmp, final, meta, keep)
    except IOFailure:
        if comm.rank == 0:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def check(ckpt: Path) -> str | None:
    """None if the checkpoint at ckpt is intact (meta.json complete, every file of state.bp of
    the size and sha256 recorded in it), else what is wrong, in a few words."""
    ckpt = Path(ckpt)
    if not ckpt.is_dir():
        return "does not exist"
    if not (ckpt / "state.bp").is_dir():
        return "state.bp is missing"
    try:
        meta = records.read_meta(ckpt)
    except (OSError, ValueError) as e:
        return f"meta.json is unreadable ({type(e).__name__})"
    missing = [k for k in META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        return f"meta.json lacks {', '.join(missing)}" + (" (written before checksums were recorded)"
                                                          if missing == ["files"] else "")
    if not meta["files"]:
        return "meta.json lists no files"
    for rel, rec in meta["files"].items():
        p = ckpt / rel
        if not p.is_file():
            return f"{rel} is missing"
        if p.stat().st_size != rec["size"]:
            return f"{rel} has {p.stat().st_size} bytes, {rec['size']} were written"
        if _sha256(p) != rec["sha256"]:
            return f"{rel} does not match its checksum"
    return None


_STEP = re.compile(r"step-\d+$")


def find(path: str | Path) -> tuple[Path, list[str]]:
    """The checkpoint to restart from and a line for each newer one skipped (why).

    path: a checkpoint directory (used only if intact), a checkpoints/ directory or a run's
    output directory (the one `latest` names if intact, else the newest intact one there).
    FileNotFoundError (one line) if none."""
    p = Path(path)
    if _STEP.match(p.name) or records.has_meta(p) or (p / "state.bp").exists():
        why = check(p)
        if why:
            raise FileNotFoundError(f"checkpoint {p} is not intact: {why}")
        return p, []
    for root in (p, p / "checkpoints"):
        steps = sorted((c for c in root.glob("step-*") if c.is_dir() and _STEP.match(c.name)), reverse=True)
        latest = root / "latest"
        if not steps and not latest.is_file():
            continue
        skipped = []
        if latest.is_file():
            named = latest.read_text(errors="replace").strip()
            if _STEP.match(named) and (root / named).is_dir():
                steps.sort(key=lambda c: c.name != named)   # latest first, then the newest
            else:
                skipped.append(f"{latest} names {named!r}, which does not exist")
        for c in steps:
            why = check(c)
            if why is None:
                return c, skipped
            skipped.append(f"{c}: {why}")
        raise FileNotFoundError(f"no intact checkpoint in {root}: " + "; ".join(skipped))
    raise FileNotFoundError(f"no checkpoint found at {p} (expected a directory with meta.json and "
                            "state.bp, a checkpoints/ directory or a run's output directory)")


def locate(path: str | Path) -> Path:
    """The checkpoint find() chooses (without the lines of what it skipped)."""
    return find(path)[0]


def read_mesh(path: Path, comm=MPI.COMM_WORLD) -> dolfinx.mesh.Mesh:
    return adios4dolfinx.read_mesh(Path(path) / "state.bp", comm, engine=ENGINE)


def read_state(problem, path: Path) -> None:
    """Read every unknown into problem.u (the mesh must come from read_mesh of the same checkpoint)."""
    bp = Path(path) / "state.bp"
    fns = {}
    for i, field in enumerate(problem.model.fields):
        Vi, _ = problem.W.sub(i).collapse()
        fns[field] = dolfinx.fem.Function(Vi, name=field)
        adios4dolfinx.read_function(bp, fns[field], engine=ENGINE, time=0.0, name=field)
    problem.assign_fields(fns)
