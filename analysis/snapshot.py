"""Output fields gathered on one process, and the connected regions of a thresholded field.

Pure numpy: the engine gathers a Snapshot, the models' metrics read it. In 1D the nodes are
sorted by x (on a periodic interval the duplicate end point is dropped), so a field is a
profile; in 2D/3D regions are the connected components of the node graph of the cells, with
the nodes on opposite periodic faces identified."""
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

def _identify_periodic(snap: Snapshot) -> np.ndarray:
    """Representative node of each node: nodes at the same position modulo the periodic
    lengths are one node."""
    key = snap.x.copy()
    scale = max(hi - lo for lo, hi in snap.domain)
    for a, ((lo, hi), per) in enumerate(zip(snap.domain, snap.periodic)):
        if per:
            L = hi - lo
            key[:, a] = np.where(np.isclose(key[:, a], hi, atol=1e-9 * scale), lo, key[:, a])
            key[:, a] = lo + np.mod(key[:, a] - lo, L)
    rounded = np.round(key / (1e-7 * scale)).astype(np.int64)
    _, rep = np.unique(rounded, axis=0, return_inverse=True)
    return rep.ravel()


def regions(snap: Snapshot, mask: np.ndarray) -> list[np.ndarray]:
    """Connected regions of the nodes where mask holds (nodes of a cell are neighbours), as
    arrays of node indices; periodic images are joined."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    if snap.dim == 1:
        x, _ = snap.profile(next(iter(snap.values)))
        return [np.arange(s, e) % x.size if e > s else np.r_[np.arange(s, x.size), np.arange(0, e)]
                for s, e in runs(mask, snap.periodic[0])]
    rep = _identify_periodic(snap)
    n = int(rep.max()) + 1
    m = np.zeros(n, dtype=bool)
    m[rep[mask]] = True
    c = rep[snap.cells]
    k = c.shape[1]
    rows = np.concatenate([c[:, i] for i in range(k) for j in range(k) if i != j])
    cols = np.concatenate([c[:, j] for i in range(k) for j in range(k) if i != j])
    keep = m[rows] & m[cols]
    g = coo_matrix((np.ones(keep.sum()), (rows[keep], cols[keep])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    out = []
    for lab in np.unique(labels[m]):
        nodes = np.flatnonzero(m & (labels == lab))
        out.append(np.flatnonzero(np.isin(rep, nodes)))
    return out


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
