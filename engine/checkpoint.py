"""Checkpoints (adios4dolfinx): mesh + every unknown, readable on any number of ranks.

Layout in the output directory:
    checkpoints/step-00001234/state.bp   mesh and one function per unknown
    checkpoints/step-00001234/meta.json  time, step size, counters, scene
    checkpoints/latest                   name of the newest complete checkpoint
A checkpoint is written under a temporary name and renamed when complete, and
`latest` is replaced atomically, so a kill at any moment leaves the previous
checkpoint intact and readable.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import adios4dolfinx
import dolfinx

from engine import records
from adios4dolfinx.adios2_helpers import adios2 as _adios2

Mode = _adios2.Mode
from mpi4py import MPI

ENGINE = "BP4"


def write(problem, outdir: Path, meta: dict, keep: int = 2) -> Path:
    comm = problem.comm
    root = Path(outdir) / "checkpoints"
    name = f"step-{meta['counts']['steps']:08d}"
    final = root / name
    tmp = root / (name + ".tmp")
    if comm.rank == 0:
        root.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
    comm.barrier()
    bp = tmp / "state.bp"
    adios4dolfinx.write_mesh(bp, problem.mesh, engine=ENGINE, mode=Mode.Write)
    for i, field in enumerate(problem.model.fields):
        f = problem.u.sub(i).collapse()
        f.name = field
        adios4dolfinx.write_function(bp, f, engine=ENGINE, mode=Mode.Append, time=0.0, name=field)
    comm.barrier()
    if comm.rank == 0:
        records.write_meta(tmp, meta)
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        records.atomic_write_text(root / "latest", name + "\n")
        done = sorted(p for p in root.glob("step-*") if p.is_dir() and not p.name.endswith(".tmp"))
        for old in done[:-keep]:
            shutil.rmtree(old, ignore_errors=True)
    comm.barrier()
    return final


def locate(path: str | Path) -> Path:
    """Accept a checkpoint directory, a checkpoints/ directory or a run's output directory."""
    p = Path(path)
    for cand in (p, p / "checkpoints"):
        if records.has_meta(cand) and (cand / "state.bp").exists():
            return cand
        latest = cand / "latest"
        if latest.is_file():
            c = cand / latest.read_text().strip()
            if records.has_meta(c):
                return c
    raise FileNotFoundError(f"no checkpoint found at {p} (expected a directory with meta.json and "
                            "state.bp, a checkpoints/ directory or a run's output directory)")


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
