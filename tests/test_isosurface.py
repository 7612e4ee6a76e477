"""solver.plot.isosurface (marching tetrahedra on hexahedra / tetrahedra) and isosurface3d."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from solver import plot

N = 20                      # cells per direction on [0, 1]^3
H = 1.0 / N
C = np.array([0.513, 0.494, 0.502])    # a sphere's centre


def hex_grid(n: int):
    """Nodes of [0, 1]^3 sorted by x, then y, then z (as engine.fields.read returns them) and
    the hexahedra in XDMF/VTK node order (bottom face counter-clockwise, then the top face)."""
    g = np.linspace(0.0, 1.0, n + 1)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    i, j, k = (a.ravel() for a in np.meshgrid(*[np.arange(n)] * 3, indexing="ij"))
    node = lambda a, b, c: (a * (n + 1) + b) * (n + 1) + c  # noqa: E731
    cells = np.stack([node(i, j, k), node(i + 1, j, k), node(i + 1, j + 1, k), node(i, j + 1, k),
                      node(i, j, k + 1), node(i + 1, j, k + 1), node(i + 1, j + 1, k + 1),
                      node(i, j + 1, k + 1)], axis=1)
    return x, cells


def tet_grid(n: int):
    """The same grid cut into 6 tetrahedra per cube around the other diagonal 1-7 (not HEX_TETS)."""
    x, hexes = hex_grid(n)
    ring = [0, 3, 2, 6, 5, 4]
    six = np.array([[1, 7, a, b] for a, b in zip(ring, ring[1:] + ring[:1])])
    return x, hexes[:, six].reshape(-1, 4)


def relabel(x, cells, seed: int = 0):
    """The same mesh with its nodes numbered at random (each cell's node order kept)."""
    perm = np.random.default_rng(seed).permutation(len(x))
    inverse = np.empty_like(perm)
    inverse[perm] = np.arange(len(x))
    return x[perm], inverse[cells]


def areas(tri: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def enclosed_volume(tri: np.ndarray) -> float:
    """Signed volume bounded by the triangles (divergence theorem), oriented normals."""
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


@pytest.fixture(scope="module")
def grid():
    return hex_grid(N)


def test_hex_split_fills_the_cube():
    """The 6 tetrahedra of HEX_TETS tile the unit cube: positive volumes summing to 1."""
    x, cells = hex_grid(1)
    tets = x[plot._tetrahedra(cells)]
    vol = np.abs(np.linalg.det(tets[:, 1:] - tets[:, :1])) / 6.0
    assert len(tets) == 6 and np.all(vol > 0.1) and vol.sum() == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("mesh", [hex_grid, tet_grid])
def test_sphere(mesh):
    """Distance to a centre off the grid's symmetry (no node at distance r): area near
    4 pi r^2, vertices at distance r, a closed surface whose oriented normals enclose the ball;
    nodes numbered at random, so that neighbouring cells see a shared edge in either direction."""
    x, cells = relabel(*mesh(N))
    r = 0.3
    dist = np.linalg.norm(x - C, axis=1)
    tri = plot.isosurface(x, cells, dist, r)
    assert tri.shape[1:] == (3, 3) and len(tri) > 1000
    assert areas(tri).sum() == pytest.approx(4 * np.pi * r ** 2, rel=0.02)
    d = np.linalg.norm(tri - C, axis=2)
    assert np.all(np.abs(d - r) < H ** 2 / r)        # distance interpolated along an edge
    assert enclosed_volume(tri - C) == pytest.approx(4 / 3 * np.pi * r ** 3, rel=0.02)   # normals outward
    # watertight: every edge (vertices are bit-identical across cells) is shared by 2 triangles
    _, vid = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    vid = vid.reshape(-1, 3)
    keep = (vid[:, 0] != vid[:, 1]) & (vid[:, 1] != vid[:, 2]) & (vid[:, 0] != vid[:, 2])
    e = np.sort(np.concatenate([vid[keep][:, [0, 1]], vid[keep][:, [1, 2]], vid[keep][:, [2, 0]]]), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    assert np.all(count == 2)


def test_normals_point_up_the_field(grid):
    """Each triangle's normal points to where the field is above the level."""
    x, cells = grid
    dist = np.linalg.norm(x - C, axis=1)
    tri = plot.isosurface(x, cells, dist, 0.3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    outward = tri.mean(axis=1) - C
    assert np.all(np.einsum("ij,ij->i", normal, outward) > 0)


@pytest.mark.parametrize("mesh", [hex_grid, tet_grid])
def test_plane_is_exact(mesh):
    """A linear field: the level set is the plane x + 0.3 y + 0.2 z = 0.7, a parallelogram over
    the (y, z) square of area |(1, 0.3, 0.2)|; every vertex on the plane."""
    x, cells = mesh(N)
    n = np.array([1.0, 0.3, 0.2])
    tri = plot.isosurface(x, cells, x @ n, 0.7)
    assert areas(tri).sum() == pytest.approx(np.linalg.norm(n), rel=1e-10)
    assert np.abs(tri @ n - 0.7).max() < 1e-12
    assert np.allclose(tri.reshape(-1, 3).min(axis=0), [0.2, 0, 0]) and \
        np.allclose(tri.reshape(-1, 3).max(axis=0), [0.7, 1, 1])


def test_level_through_nodes(grid):
    """A level equal to node values (x = 0.5 on a grid plane) counts the plane once."""
    x, cells = grid
    tri = plot.isosurface(x, cells, x[:, 0], 0.5)
    assert areas(tri).sum() == pytest.approx(1.0, rel=1e-12)
    assert np.all(tri[..., 0] == 0.5) and len(tri) == 2 * N ** 2   # the degenerate ones left out


def test_no_crossing(grid):
    """A field entirely above or below the level gives no triangles."""
    x, cells = grid
    for level in (-1.0, 2.0):
        assert plot.isosurface(x, cells, x[:, 0], level).shape == (0, 3, 3)


def test_default_level():
    v = np.array([[0.0, 0.2], [0.1, 0.9]])
    assert plot.default_level("phi_g", v) == 0.5
    assert plot.default_level("phi_g", v * 0.5) == pytest.approx(0.25)
    assert plot.default_level("p", v) == pytest.approx(0.5)
    assert plot.default_level("p", v + 1.0) == pytest.approx(1.5)


def test_isosurface3d_writes_png(tmp_path, monkeypatch):
    """A synthetic fields.h5 (nodes shuffled, as a parallel run writes them) read by
    engine.fields.read: a PNG, titled with the level and 'does not cross' at the empty time."""
    x, cells = relabel(*hex_grid(8))
    with h5py.File(tmp_path / "fields.h5", "w") as f:
        f["Mesh/mesh/geometry"] = x
        f["Mesh/mesh/topology"] = cells
        dist = np.linalg.norm(x - 0.5, axis=1)
        f["Function/phi_g/0"] = np.full((len(x), 1), 0.1)               # nothing at 0.5
        f["Function/phi_g/1_5"] = (1.0 - dist)[:, None]                 # a sphere r = 0.5
    figs = []
    monkeypatch.setattr(plot.plt, "close", lambda fig: figs.append(fig))
    png = plot.isosurface3d(tmp_path)
    assert png == tmp_path / "phi_g_isosurface.png" and png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    titles = [ax.get_title() for ax in figs[0].axes]
    assert len(titles) == 2 and "does not cross" in titles[0] and "does not cross" not in titles[1]
    assert "0.5" in titles[1] and "t = 1.5" in titles[1]
    polys = [c for c in figs[0].axes[1].collections if len(c.get_paths())]
    assert sum(len(c.get_paths()) for c in polys) > 100


def test_isosurface3d_needs_3d(tmp_path):
    x = np.linspace(0, 1, 5)
    with h5py.File(tmp_path / "fields.h5", "w") as f:
        f["Mesh/mesh/geometry"] = np.stack([x, np.zeros(5), np.zeros(5)], axis=1)
        f["Mesh/mesh/topology"] = np.stack([np.arange(4), np.arange(1, 5)], axis=1)
        f["Function/phi_g/0"] = x[:, None]
    with pytest.raises(ValueError, match="3D"):
        plot.isosurface3d(tmp_path)
