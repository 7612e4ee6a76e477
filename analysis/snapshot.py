"""Output fields gathered on one process, and the connected regions of a thresholded field.

Pure numpy: the engine gathers a Snapshot, the models' metrics read it. In 1D the nodes are
sorted by x (on a periodic interval the duplicate end point is dropped), so a field is a
profile; in 2D/3D regions are the connected components of the node graph of the cells, with
the nodes on opposite periodic faces identified; their shapes (region_shapes: size, centroid,
gyration tensor, aspect ratio, circularity, whether they wind around the periodic box) and the
nearest-neighbour distances of their centroids (minimum image)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Snapshot:
    x: np.ndarray              # (n, gdim) node coordinates
    values: dict               # name -> (n,) nodal values
    cells: np.ndarray | None   # (n_cells, nodes per cell) node indices (None in 1D)
    domain: list               # [[lo, hi], ...] per axis
    periodic: list             # per axis

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    def profile(self, name):
        """(x, values): in 1D the field; in 2D/3D its mean over the nodes of each x (a strip or a
        box with flow along x), sorted by x."""
        if self.dim == 1:
            return self.x[:, 0], self.values[name]
        scale = max(hi - lo for lo, hi in self.domain)
        key = np.round(self.x[:, 0] / scale, 10)
        xs, inverse = np.unique(key, return_inverse=True)
        mean = np.bincount(inverse, weights=self.values[name]) / np.bincount(inverse)
        return xs * scale, mean


# --- 1D: runs of a mask along a (periodic) line -----------------------------------

def runs(mask: np.ndarray, periodic: bool) -> list[tuple[int, int]]:
    """Maximal runs [start, stop) of True in mask; on a periodic domain a run may wrap."""
    m = np.asarray(mask, dtype=bool)
    n = m.size
    if n == 0 or not m.any():
        return []
    if m.all():
        return [(0, n)]
    if periodic:
        shift = int(np.argmin(m))          # start the scan at a False entry
        mm = np.roll(m, -shift)
    else:
        shift, mm = 0, m
    edges = np.diff(np.concatenate([[0], mm.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [((s + shift) % n, (e + shift - 1) % n + 1) for s, e in zip(starts, stops)]


def run_widths(x: np.ndarray, mask: np.ndarray, length: float, periodic: bool) -> list[float]:
    """Widths of the runs of mask, in units of x (node spacing times run length)."""
    h = length / x.size if periodic else (x[-1] - x[0]) / max(x.size - 1, 1)
    widths = []
    for s, e in runs(mask, periodic):
        k = (e - s) % x.size or x.size
        widths.append(k * h)
    return widths


# --- any dimension: connected regions ---------------------------------------------

def _into_period(v: np.ndarray, lo: float, hi: float, scale: float) -> np.ndarray:
    """Coordinates along a periodic axis mapped into [lo, hi): the nodes at hi (and within round-off
    of it, on either side) are those at lo. The mod comes first: a node at lo - 2e-19 (the
    round-off of tabulate_dof_coordinates, more of them on a mesh read back from a checkpoint)
    has mod = hi - lo exactly."""
    v = lo + np.mod(v - lo, hi - lo)
    return np.where(np.isclose(v, hi, atol=1e-9 * scale), lo, v)


def identify_periodic(snap: Snapshot) -> np.ndarray:
    """Representative node of each node: nodes at the same position modulo the periodic
    lengths are one node."""
    key = snap.x.copy()
    scale = max(hi - lo for lo, hi in snap.domain)
    for a, ((lo, hi), per) in enumerate(zip(snap.domain, snap.periodic)):
        if per:
            key[:, a] = _into_period(key[:, a], lo, hi, scale)
    rounded = np.round(key / (1e-7 * scale)).astype(np.int64)
    _, rep = np.unique(rounded, axis=0, return_inverse=True)
    return rep.ravel()


def _cell_edges(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols): every ordered pair of distinct nodes of a cell, c the (n_cells, k) nodes."""
    k = c.shape[1]
    rows = np.concatenate([c[:, i] for i in range(k) for j in range(k) if i != j])
    cols = np.concatenate([c[:, j] for i in range(k) for j in range(k) if i != j])
    return rows, cols


def regions(snap: Snapshot, mask: np.ndarray) -> list[np.ndarray]:
    """Connected regions of the nodes where mask holds (nodes of a cell are neighbours), as
    arrays of node indices; periodic images are joined."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    if snap.dim == 1:
        x, _ = snap.profile(next(iter(snap.values)))
        return [np.arange(s, e) % x.size if e > s else np.r_[np.arange(s, x.size), np.arange(0, e)]
                for s, e in runs(mask, snap.periodic[0])]
    rep = identify_periodic(snap)
    n = int(rep.max()) + 1
    m = np.zeros(n, dtype=bool)
    m[rep[mask]] = True
    rows, cols = _cell_edges(rep[snap.cells])
    keep = m[rows] & m[cols]
    g = coo_matrix((np.ones(keep.sum()), (rows[keep], cols[keep])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    out = []
    for lab in np.unique(labels[m]):
        nodes = np.flatnonzero(m & (labels == lab))
        out.append(np.flatnonzero(np.isin(rep, nodes)))
    return out


# --- 2D/3D: shapes and arrangement of regions ---------------------------------------

def grid_spacing(snap: Snapshot) -> np.ndarray:
    """Node spacing per axis of a uniform tensor grid: the box length over the number of distinct
    node coordinates (periodic axis: the nodes at hi are those at lo) or over that number less one."""
    scale = max(hi - lo for lo, hi in snap.domain)
    h = []
    for a, ((lo, hi), per) in enumerate(zip(snap.domain, snap.periodic)):
        v = snap.x[:, a]
        if per:
            v = _into_period(v, lo, hi, scale)
        n = np.unique(np.round(v / (1e-7 * scale))).size
        h.append((hi - lo) / (n if per else max(n - 1, 1)))
    return np.array(h)


def _unwrap(y: np.ndarray, rows: np.ndarray, cols: np.ndarray, lengths: np.ndarray):
    """(z, wraps): positions z of a connected region's nodes, y shifted by whole periods so that
    every edge (rows, cols) of the region's node graph is its minimum image, and per axis whether
    that is impossible (a cycle of the graph winds around the periodic box).

    z is propagated along a breadth-first spanning tree from node 0 (a tree edge p -> v adds the
    minimum image of y_v - y_p; the periods are summed down the tree by pointer jumping); then
    every edge is checked: an edge whose z difference is off its minimum image by a period closes
    a winding cycle. lengths: the period per axis, inf on a non-periodic axis; a cell's edges are
    shorter than half of it (at least 3 cells per periodic axis)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order
    n = y.shape[0]
    per = np.isfinite(lengths)
    L = np.where(per, lengths, 1.0)

    def periods(d):
        """Whole periods in the displacements d (0 on a non-periodic axis)."""
        return np.where(per, np.round(d / L), 0.0)

    g = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n)).tocsr()
    _, pred = breadth_first_order(g, 0, directed=False, return_predecessors=True)
    parent = np.where(pred < 0, np.arange(n), pred)           # the root (and any unreached node): itself
    k = -periods(y - y[parent])            # periods added along the tree edge parent -> v
    anc = parent.copy()
    while np.any(anc != anc[anc]):      # k[v]: the sum from v up to (excluding) anc[v]
        k, anc = k + k[anc], anc[anc]
    z = y + k * L
    dy = y[cols] - y[rows]
    off = periods(z[cols] - z[rows] - (dy - L * periods(dy)))   # 0 on every edge unless it winds
    return z, np.any(off != 0, axis=0)


def region_shapes(snap: Snapshot, regs) -> list[dict]:
    """Shape of each region of regions(snap, mask) (2D/3D), as a dict:
      size         unique nodes times the node cell measure prod(grid_spacing) (area / volume)
      spanning     the region winds around the periodic box (a cycle of its node graph does:
                   a stripe, a percolating cluster); then its centroid and moments are NaN
      wraps        per axis, whether it winds around along that axis
      centroid     mean of the unwrapped node positions (see _unwrap), mapped into the box
      eigenvalues  ascending, of the gyration tensor C: the covariance of the unwrapped node
                   positions plus h_a^2/12 on the diagonal, i.e. the second moment of the union of
                   the nodes' cells (a one-node region: a cell, not a point)
      aspect       sqrt(lambda_max / lambda_min): 1 for a disc or sphere, a/b for an ellipse
      thickness    2 sqrt((dim + 2) lambda_min): the smallest diameter of the ellipse (ellipsoid)
                   with the same second moments (its semi-axes are sqrt((dim + 2) lambda_i)): the
                   width of a band-like cavity across it, comparable with a 1D cavity's width
      circularity  the moment compactness: size over that of the ellipse (ellipsoid) with the same
                   second moments. A filled ellipse of semi-axes a, b has C eigenvalues a^2/4,
                   b^2/4, so area pi a b = 4 pi sqrt(det C); a filled ellipsoid has a^2/5, b^2/5,
                   c^2/5, so volume 4/3 pi a b c = 4/3 pi 5^(3/2) sqrt(det C). 1 for any filled
                   ellipse/ellipsoid, < 1 otherwise (the ellipse minimises det C at a given area):
                   low for non-convex, ragged, hollow or branched shapes."""
    if snap.dim < 2:
        raise ValueError("region_shapes needs a 2D/3D snapshot (cells)")
    dim = snap.dim
    rep = identify_periodic(snap)
    n_rep = int(rep.max()) + 1
    first = np.empty(n_rep, dtype=np.int64)
    first[rep] = np.arange(rep.size)                # one node per representative
    y = snap.x[first]
    lo = np.array([a for a, _ in snap.domain])
    lengths = np.array([hi - a if per else np.inf for (a, hi), per in zip(snap.domain, snap.periodic)])
    per, L = np.isfinite(lengths), np.where(np.isfinite(lengths), lengths, 1.0)
    h = grid_spacing(snap)
    cell = float(np.prod(h))
    const = 4 * np.pi if dim == 2 else 4 / 3 * np.pi * 5 ** 1.5
    label, local = np.full(n_rep, -1), np.zeros(n_rep, dtype=np.int64)
    members = []
    for i, nodes in enumerate(regs):
        r = np.unique(rep[np.asarray(nodes, dtype=np.int64)])
        label[r], local[r] = i, np.arange(r.size)
        members.append(r)
    rows, cols = _cell_edges(rep[snap.cells])
    keep = (label[rows] >= 0) & (label[rows] == label[cols])
    rows, cols = rows[keep], cols[keep]
    order = np.argsort(label[rows], kind="stable")
    rows, cols = rows[order], cols[order]
    bounds = np.searchsorted(label[rows], np.arange(len(members) + 1))
    out = []
    for i, r in enumerate(members):
        e = slice(bounds[i], bounds[i + 1])
        z, wraps = _unwrap(y[r], local[rows[e]], local[cols[e]], lengths)
        nan = np.full(dim, np.nan)
        shape = {"size": r.size * cell, "nodes": int(r.size), "spanning": bool(wraps.any()),
                 "wraps": [bool(w) for w in wraps], "centroid": nan, "eigenvalues": nan,
                 "aspect": float("nan"), "circularity": float("nan"), "thickness": float("nan")}
        if not shape["spanning"]:
            c = z.mean(axis=0)
            C = (z - c).T @ (z - c) / r.size + np.diag(h ** 2 / 12)
            lam = np.linalg.eigvalsh(C)
            shape.update(centroid=np.where(per, lo + np.mod(c - lo, L), c), eigenvalues=lam,
                aspect=float(np.sqrt(lam[-1] / lam[0])),
                circularity=float(shape["size"] / (const * np.sqrt(np.prod(lam)))),
                thickness=float(2 * np.sqrt((dim + 2) * lam[0])))
        out.append(shape)
    return out


def layer_width(snap: Snapshot, name: str, threshold: float, nodes, wraps) -> float:
    """Width of a layer where snap.values[name] < threshold: a region (nodes, as regions() gives
    it) that winds around the periodic box along every axis but one (wraps: region_shapes'), a
    band in 2D, a slab in 3D. On every grid line along the remaining axis, the length of the
    region's runs of nodes, each run's two ends moved out to where the linear interpolant between
    its end node and the next (at or above threshold) crosses threshold; the mean over the lines.
    The band's width for a band along a grid axis, free of the node count's steps of one node
    spacing (the area's); NaN for any other region (a pocket, a region winding along every axis)."""
    dim = snap.dim
    if dim < 2 or sum(bool(w) for w in wraps) != dim - 1:
        return float("nan")
    b = next(a for a in range(dim) if not wraps[a])          # the axis across the layer
    h = grid_spacing(snap)
    scale = max(hi - lo for lo, hi in snap.domain)
    idx = []
    for a, ((lo, hi), per) in enumerate(zip(snap.domain, snap.periodic)):
        v = _into_period(snap.x[:, a], lo, hi, scale) if per else snap.x[:, a]
        idx.append(np.round((v - lo) / h[a]).astype(np.int64))
    shape = [int(i.max()) + 1 for i in idx]
    field = np.full(shape, np.nan)
    field[tuple(idx)] = snap.values[name]
    inside = np.zeros(shape, dtype=bool)
    inside[tuple(i[np.asarray(nodes, dtype=np.int64)] for i in idx)] = True
    field, inside = np.moveaxis(field, b, -1), np.moveaxis(inside, b, -1)
    per, n = snap.periodic[b], shape[b]
    widths = []
    for line, m in zip(field.reshape(-1, n), inside.reshape(-1, n)):
        w = 0.0
        for s, e in runs(m, per):
            k = (e - s) % n or n
            if k == n:                  # the whole line: no ends
                w += n * h[b] if per else (n - 1) * h[b]
                continue
            w += (k - 1) * h[b]
            for end, out in ((s, s - 1), ((e - 1) % n, e)):
                if per or 0 <= out < n:
                    f0, f1 = line[end], line[out % n]
                    w += h[b] * float(np.clip((threshold - f0) / (f1 - f0), 0.0, 1.0)) if f1 > f0 else 0.0
        widths.append(w)
    return float(np.mean(widths))


def nearest_neighbour_distances(centroids, domain, periodic) -> np.ndarray:
    """Distance from each centroid to the nearest other one, with the minimum-image convention on
    the periodic axes, the centroid's own periodic images included: one region in a periodic box
    (a periodic array of one region per box) has its nearest neighbour at the smallest periodic
    box length (inf if no axis is periodic). No centroids: an empty array."""
    c = np.asarray(centroids, dtype=float).reshape(-1, len(domain))
    if c.shape[0] == 0:
        return np.zeros(0)
    L = np.array([hi - lo for lo, hi in domain], dtype=float)
    per = np.asarray(periodic, dtype=bool)
    d = c[:, None, :] - c[None, :, :]
    d = np.where(per, d - L * np.round(d / L), d)
    dist = np.sqrt((d ** 2).sum(axis=-1))
    np.fill_diagonal(dist, L[per].min() if per.any() else np.inf)
    return dist.min(axis=1)


def count_regions(snap: Snapshot, name: str, threshold: float, above: bool = True) -> int:
    v = snap.values[name]
    return len(regions(snap, v > threshold if above else v < threshold))


def extrema(snap: Snapshot, names) -> dict:
    out = {}
    for name in names:
        if name in snap.values:
            v = snap.values[name]
            out[f"{name}_min"], out[f"{name}_max"] = float(v.min()), float(v.max())
    return out
