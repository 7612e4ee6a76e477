"""Scene metrics: the output fields gathered on rank 0 as an analysis.snapshot.Snapshot, then
the model's own metrics (forms.models) evaluated there and broadcast."""
from __future__ import annotations

import numpy as np

from analysis.snapshot import Snapshot
from engine import mesh as meshes
from forms.models import MODELS


def snapshot(problem, fields: dict) -> Snapshot | None:
    """Gather the P1 output functions on rank 0 (None elsewhere). 1D: nodes sorted by x and,
    on a periodic interval, the duplicate end point dropped; nD: nodes by global index and
    the cells' nodes."""
    fn0 = next(iter(fields.values()))
    V = fn0.function_space
    comm = V.mesh.comm
    im = V.dofmap.index_map
    n = im.size_local
    gdim = V.mesh.geometry.dim
    tdim = V.mesh.topology.dim
    x = V.tabulate_dof_coordinates()[:n, :gdim]
    vals = {k: f.x.array[:n].copy() for k, f in fields.items()}
    cells = None
    if tdim > 1:
        nc = V.mesh.topology.index_map(tdim).size_local
        cells = im.local_to_global(V.dofmap.list[:nc].ravel()).reshape(nc, -1)
    parts = comm.gather((im.local_range[0], x, vals, cells), root=0)
    box, per = meshes.bounding_box(V.mesh), meshes.periodic(problem.scene.mesh)
    if comm.rank != 0:
        return None
    N = im.size_global
    X = np.zeros((N, gdim))
    values = {k: np.zeros(N) for k in fields}
    for start, xp, vp, _ in parts:
        X[start:start + xp.shape[0]] = xp
        for k in values:
            values[k][start:start + xp.shape[0]] = vp[k]
    if tdim == 1:
        order = np.argsort(X[:, 0], kind="stable")
        if per[0]:
            order = order[:-1]
        return Snapshot(x=X[order], values={k: v[order] for k, v in values.items()}, cells=None,
                        domain=box, periodic=per)
    C = np.concatenate([c for *_, c in parts])
    return Snapshot(x=X, values=values, cells=C, domain=box, periodic=per)


def compute(problem) -> dict:
    """Gather the output fields and evaluate the model's metrics (the same dict on every rank)."""
    snap = snapshot(problem, problem.update_outputs())
    out = MODELS[problem.model.name].metrics(snap, problem.scene) if snap is not None else {}
    return problem.comm.bcast(out, root=0)
