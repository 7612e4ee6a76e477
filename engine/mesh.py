"""Meshes and boundaries from a scene's [mesh] table.

    cells     int (1D) or [nx, ny(, nz)]
    domain    [x0, x1] (1D) or [[x0, x1], [y0, y1](, [z0, z1])]
    cell_type "auto" (interval / quadrilateral / hexahedron), "triangle", "quadrilateral",
              "tetrahedron", "hexahedron"
    periodic  true / false, or one flag per direction
    file      an XDMF mesh file (mesh named "mesh"); cells/cell_type are then unused and the
              domain is its bounding box (a periodic direction needs matching faces)

Non-periodic faces are walls: no-flux (natural) unless a model imposes a flux there; they are
tagged left/right (x), bottom/top (y), back/front (z) for boundary conditions (facet_tags).
Periodicity is one dolfinx_mpc relation mapping each upper face onto the lower one (corners
and edges onto the origin's), applied to every scalar sub-space of the unknowns."""
from __future__ import annotations

import numpy as np
from mpi4py import MPI

# dolfinx is imported where a mesh is made, so that validating a scene does not start PETSc
# before the command line's PETSc options are known

CELL_TYPES = {1: ("interval",), 2: ("quadrilateral", "triangle"), 3: ("hexahedron", "tetrahedron")}
#: facet tag of each face: (axis, upper)
FACES = {"left": (0, False), "right": (0, True), "bottom": (1, False), "top": (1, True),
         "back": (2, False), "front": (2, True)}
TAGS = {name: i + 1 for i, name in enumerate(FACES)}


def dim(cfg: dict) -> int:
    """Dimension of the mesh a [mesh] table describes (from its domain)."""
    d = cfg["domain"]
    return 1 if all(isinstance(v, (int, float)) for v in d) else len(d)


def axes(cfg: dict) -> list[list[float]]:
    """[[lo, hi], ...] per direction."""
    d = cfg["domain"]
    return [[float(d[0]), float(d[1])]] if dim(cfg) == 1 else [[float(a), float(b)] for a, b in d]


def cells(cfg: dict) -> list[int]:
    c = cfg["cells"]
    return [c] * dim(cfg) if isinstance(c, int) else list(c)


def periodic(cfg: dict) -> list[bool]:
    p = cfg["periodic"]
    return [bool(p)] * dim(cfg) if isinstance(p, bool) else [bool(v) for v in p]


def cell_type(cfg: dict) -> str:
    t = cfg.get("cell_type", "auto")
    return CELL_TYPES[dim(cfg)][0] if t == "auto" else t


def create(cfg: dict, comm=MPI.COMM_WORLD):
    import dolfinx
    if cfg.get("file"):
        with dolfinx.io.XDMFFile(comm, cfg["file"], "r") as f:
            return f.read_mesh(name="mesh")
    n, box = cells(cfg), axes(cfg)
    if len(n) == 1:
        return dolfinx.mesh.create_interval(comm, n[0], box[0])
    ct = getattr(dolfinx.mesh.CellType, cell_type(cfg))
    lo, hi = [b[0] for b in box], [b[1] for b in box]
    if len(n) == 2:
        return dolfinx.mesh.create_rectangle(comm, [lo, hi], n, ct)
    return dolfinx.mesh.create_box(comm, [lo, hi], n, ct)


def bounding_box(mesh) -> list[list[float]]:
    x = mesh.geometry.x[:, : mesh.geometry.dim]
    gd = mesh.geometry.dim
    lo_loc = x.min(axis=0) if x.size else np.full(gd, np.inf)
    hi_loc = x.max(axis=0) if x.size else np.full(gd, -np.inf)
    lo, hi = np.empty(gd), np.empty(gd)
    mesh.comm.Allreduce(np.ascontiguousarray(lo_loc, dtype=float), lo, op=MPI.MIN)
    mesh.comm.Allreduce(np.ascontiguousarray(hi_loc, dtype=float), hi, op=MPI.MAX)
    return [[float(a), float(b)] for a, b in zip(lo, hi)]


def periodic_relation(mesh, flags):
    """(indicator, relation) of dolfinx_mpc's geometrical periodic constraint for the periodic
    directions, or None: slaves on every upper periodic face, each mapped by one period per
    direction it is upper in."""
    box = bounding_box(mesh)
    per = [a for a, f in enumerate(flags) if f]
    if not per:
        return None
    scale = max(hi - lo for lo, hi in box)

    def upper(x, a):
        return np.isclose(x[a], box[a][1], atol=1e-10 * scale)

    def indicator(x):
        return np.logical_or.reduce([upper(x, a) for a in per])

    def relation(x):
        out = x.copy()
        for a in per:
            out[a] = np.where(upper(x, a), x[a] - (box[a][1] - box[a][0]), x[a])
        return out
    return indicator, relation


def facet_tags(mesh):
    import dolfinx
    """Boundary facets tagged by face (TAGS: left=1, right=2, bottom=3, top=4, back=5, front=6)."""
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim - 1, tdim)
    box = bounding_box(mesh)
    scale = max(hi - lo for lo, hi in box)
    found, values = [], []
    for name, (a, up) in FACES.items():
        if a >= mesh.geometry.dim:
            continue
        where = box[a][1] if up else box[a][0]
        f = dolfinx.mesh.locate_entities_boundary(
            mesh, tdim - 1, lambda x, a=a, w=where: np.isclose(x[a], w, atol=1e-10 * scale))
        found.append(f)
        values.append(np.full(f.size, TAGS[name], dtype=np.int32))
    facets = np.concatenate(found) if found else np.zeros(0, dtype=np.int32)
    vals = np.concatenate(values) if values else np.zeros(0, dtype=np.int32)
    # a facet on an edge of two faces keeps its first tag
    facets, first = np.unique(facets, return_index=True)
    return dolfinx.mesh.meshtags(mesh, tdim - 1, facets.astype(np.int32), vals[first])
