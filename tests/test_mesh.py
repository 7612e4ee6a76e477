"""Meshes and boundaries (engine.mesh): rectangles and boxes of each cell type, a mesh read from
an XDMF file, faces tagged by position, and periodic maps in a subset of the directions."""
import tempfile
from pathlib import Path

import dolfinx
import numpy as np
import pytest
from mpi4py import MPI

from engine import mesh as meshes
from engine import records, scene
from solver.run import run


def _cfg(**kw):
    cfg = {"cells": [4, 3], "domain": [[0.0, 2.0], [0.0, 1.0]], "periodic": False, "cell_type": "auto", "file": ""}
    cfg.update(kw)
    return cfg


@pytest.mark.parametrize("cfg,cell,n_cells", [
    (_cfg(), "quadrilateral", 12), (_cfg(cell_type="triangle"), "triangle", 24),
    (_cfg(cells=[2, 2, 2], domain=[[0, 1], [0, 1], [0, 1]]), "hexahedron", 8),
    (_cfg(cells=[2, 2, 2], domain=[[0, 1], [0, 1], [0, 1]], cell_type="tetrahedron"), "tetrahedron", 48)])
def test_cell_types_and_counts(cfg, cell, n_cells):
    m = meshes.create(cfg, MPI.COMM_WORLD)
    assert m.topology.cell_name() == cell
    assert m.comm.allreduce(m.topology.index_map(m.topology.dim).size_local) == n_cells
    assert meshes.bounding_box(m) == [[float(a), float(b)] for a, b in cfg["domain"]]


def test_faces_are_tagged_by_position():
    m = meshes.create(_cfg(), MPI.COMM_WORLD)
    tags = meshes.facet_tags(m)
    m.topology.create_connectivity(1, 0)
    for name, (axis, upper) in meshes.FACES.items():
        if axis > 1:
            continue
        facets = tags.find(meshes.TAGS[name])
        x = dolfinx.mesh.compute_midpoints(m, 1, facets)
        where = (2.0 if axis == 0 else 1.0) if upper else 0.0
        assert np.allclose(x[:, axis], where)
        n = m.comm.allreduce(len([f for f in facets if f < m.topology.index_map(1).size_local]))
        assert n == (3 if axis == 0 else 4)      # 3 cells along y, 4 along x


def test_periodic_in_one_direction_only():
    """A channel: periodic in x, walls in y. The relation maps x = 2 onto x = 0, nothing in y."""
    m = meshes.create(_cfg(), MPI.COMM_WORLD)
    indicator, relation = meshes.periodic_relation(m, [True, False])
    x = np.array([[2.0, 2.0, 1.0, 0.0], [0.5, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert list(indicator(x)) == [True, True, False, False]
    np.testing.assert_allclose(relation(x)[:, :2], [[0.0, 0.0], [0.5, 1.0], [0.0, 0.0]])
    assert meshes.periodic_relation(m, [False, False]) is None


def _tmp():
    comm = MPI.COMM_WORLD
    return Path(comm.bcast(tempfile.mkdtemp(prefix="ppf-mesh-") if comm.rank == 0 else None, root=0))


def test_mesh_from_xdmf_file_runs_and_equals_the_built_in_mesh():
    comm = MPI.COMM_WORLD
    base = _tmp()
    m = dolfinx.mesh.create_rectangle(comm, [[0.0, 0.0], [1.0, 1.0]], [12, 12], dolfinx.mesh.CellType.quadrilateral)
    with dolfinx.io.XDMFFile(comm, str(base / "square.xdmf"), "w") as f:
        f.write_mesh(m)
    sets = ["mesh.cells=[12, 12]", "initial.grid=12", "Gamma1=3e-3", "time.t_end=2e-4", "time.outputs=2",
            "solver.linear='direct'"]
    built = scene.load("gas-liquid-2d", sets)
    read = scene.load("gas-liquid-2d", sets + [f"mesh.file='{base / 'square.xdmf'}'"])
    assert run(built, base / "built", quiet=True, comm=comm) == 0
    assert run(read, base / "read", quiet=True, comm=comm) == 0
    a, b = records.read_summary(base / "built"), records.read_summary(base / "read")
    assert a["steps"] == b["steps"]
    assert abs(a["free_energy"][-1][1] - b["free_energy"][-1][1]) < 1e-12 * abs(a["free_energy"][-1][1])


def test_a_3d_box_runs():
    """The same model in 3D: a periodic box of hexahedra conserves gas and dissipates energy."""
    comm = MPI.COMM_WORLD
    base = _tmp()
    sc = scene.load("gas-liquid-2d", ["mesh.domain=[[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]]", "mesh.cells=[6, 6, 6]",
                                      "initial.grid=6", "Gamma1=1e-2", "time.t_end=1e-3", "time.outputs=2"])
    assert run(sc, base / "box", quiet=True, comm=comm) == 0
    s = records.read_summary(base / "box")
    assert s["status"] == "completed" and abs(s["conserved"]["relative_drift"]["gas"]) < 1e-12
    E = np.array(s["free_energy"])[:, 1]
    assert np.all(np.diff(E) <= 1e-10 * abs(E[0])) and E[-1] < E[0]
