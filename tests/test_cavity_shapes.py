"""Shapes and arrangement of thresholded regions (analysis.snapshot.region_shapes,
nearest_neighbour_distances) against closed forms, on uniform periodic grids of P1 nodes laid
out as a dolfinx periodic space writes them: nodes at lo and at hi on every periodic axis (the
ones at hi are images of those at lo), quadrilateral / hexahedral cells. Pure numpy but the last
tests (the model's metrics import ufl)."""
from __future__ import annotations

import itertools
import json
import types

import numpy as np
import pytest

from analysis.snapshot import Snapshot, grid_spacing, nearest_neighbour_distances, region_shapes, regions


def grid(cells, lengths):
    """(x, cells) of the tensor grid with cells[a] cells along axis a of [0, lengths[a]]: the
    (cells + 1) nodes per axis, including the periodic duplicates at hi, and the 2^dim-node cells."""
    dim = len(cells)
    axes = [np.linspace(0.0, L, n + 1) for n, L in zip(cells, lengths)]
    x = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    shape = tuple(n + 1 for n in cells)
    index = np.arange(x.shape[0]).reshape(shape)
    corners = []
    for corner in itertools.product((0, 1), repeat=dim):
        sl = tuple(slice(c, c + n) for c, n in zip(corner, cells))
        corners.append(index[sl].ravel())
    return x, np.stack(corners, axis=1)


def snapshot(inside, cells=(64, 64), lengths=(1.0, 1.0)):
    """A periodic Snapshot with phi_s = 0 where inside(x) (x the (n, dim) node positions) and 0.6
    elsewhere."""
    x, c = grid(cells, lengths)
    phi_s = np.where(inside(x), 0.0, 0.6)
    return Snapshot(x=x, values={"phi_s": phi_s}, cells=c, domain=[[0.0, L] for L in lengths],
                    periodic=[True] * len(cells))


def image(x, centre, lengths):
    """Minimum-image displacement of the nodes from centre on the periodic box [0, lengths]."""
    d = x - np.asarray(centre)
    L = np.asarray(lengths)
    return d - L * np.round(d / L)


def ellipse(centre, axes, angle=0.0, lengths=(1.0, 1.0)):
    """The indicator of a filled ellipse (periodic images included), semi-axes axes rotated by
    angle."""
    c, s = np.cos(angle), np.sin(angle)

    def inside(x):
        d = image(x, centre, lengths)
        u, v = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        return (u / axes[0]) ** 2 + (v / axes[1]) ** 2 <= 1
    return inside


def disc(centre, r, lengths=(1.0, 1.0)):
    return ellipse(centre, (r, r), 0.0, lengths)


def shapes(snap):
    return region_shapes(snap, regions(snap, snap.values["phi_s"] < 0.05))


def periodic_distance(a, b, L=1.0):
    d = np.asarray(a) - np.asarray(b)
    return float(np.linalg.norm(d - L * np.round(d / L)))


H = 1 / 64     # node spacing of the default grid


def test_rotated_ellipse_across_both_periodic_boundaries():
    """One region (not four corner pieces), centroid the true centre, aspect a/b, circularity 1,
    area pi a b."""
    a, b, centre = 0.3, 0.15, (0.04, 0.93)
    snap = snapshot(ellipse(centre, (a, b), np.pi / 6))
    (s,) = shapes(snap)
    assert not s["spanning"]
    assert periodic_distance(s["centroid"], centre) < H
    assert np.all((s["centroid"] >= 0) & (s["centroid"] < 1))           # mapped into the box
    assert s["aspect"] == pytest.approx(a / b, rel=0.03)
    assert s["circularity"] == pytest.approx(1.0, rel=0.03)
    assert s["size"] == pytest.approx(np.pi * a * b, rel=0.03)
    assert np.sqrt(s["eigenvalues"]) == pytest.approx([b / 2, a / 2], rel=0.03)   # a^2/4, b^2/4
    assert s["thickness"] == pytest.approx(2 * b, rel=0.03)           # the minor diameter


def test_disc_aspect_one():
    (s,) = shapes(snapshot(disc((0.5, 0.02), 0.2)))
    assert s["aspect"] == pytest.approx(1.0, rel=0.03)
    assert s["circularity"] == pytest.approx(1.0, rel=0.03)
    assert periodic_distance(s["centroid"], (0.5, 0.02)) < H


def _rectangle_moments(x0, x1, y0, y1):
    """(area, first moments, second moments about the origin) of [x0, x1] x [y0, y1]."""
    A = (x1 - x0) * (y1 - y0)
    mx, my = (x1 ** 2 - x0 ** 2) / 2 * (y1 - y0), (y1 ** 2 - y0 ** 2) / 2 * (x1 - x0)
    mxx, myy = (x1 ** 3 - x0 ** 3) / 3 * (y1 - y0), (y1 ** 3 - y0 ** 3) / 3 * (x1 - x0)
    mxy = (x1 ** 2 - x0 ** 2) * (y1 ** 2 - y0 ** 2) / 4
    return A, np.array([mx, my]), np.array([[mxx, mxy], [mxy, myy]])


def test_l_shape_circularity_below_one():
    """An L (two bars 0.6 x 0.15 sharing a corner square): far from an ellipse, circularity about
    0.49 < 0.9. Its edges are midway between nodes, so the union of its nodes' cells is the L
    itself and the circularity its closed form (moments by inclusion-exclusion of rectangles)."""
    h = 1 / 80
    x0, w, arm = 15.5 * h, 12 * h, 48 * h
    parts = [(_rectangle_moments(x0, x0 + arm, x0, x0 + w), 1), (_rectangle_moments(x0, x0 + w, x0, x0 + arm), 1),
             (_rectangle_moments(x0, x0 + w, x0, x0 + w), -1)]
    A = sum(sg * m[0] for m, sg in parts)
    c = sum(sg * m[1] for m, sg in parts) / A
    C = sum(sg * m[2] for m, sg in parts) / A - np.outer(c, c)
    exact = A / (4 * np.pi * np.sqrt(np.linalg.det(C)))

    def inside(x):
        ok = [(x[:, i] > x0) & (x[:, i] < x0 + arm) & (x[:, 1 - i] > x0) & (x[:, 1 - i] < x0 + w) for i in (0, 1)]
        return ok[0] | ok[1]
    (s,) = shapes(snapshot(inside, cells=(80, 80)))
    assert exact < 0.9
    assert s["circularity"] < 0.9
    assert s["circularity"] == pytest.approx(exact, rel=1e-9)
    assert s["size"] == pytest.approx(A, rel=1e-9)
    assert s["centroid"] == pytest.approx(c, abs=1e-12)


def test_annulus_is_hollow_not_spanning():
    """A ring across the boundary: a cycle in its node graph that does not wind around the box
    (not spanning); circularity (r2^2 - r1^2)/(r2^2 + r1^2) (C = (r1^2 + r2^2)/4 I), aspect 1."""
    r1, r2, centre = 0.2, 0.3, (0.95, 0.5)
    snap = snapshot(lambda x: (np.linalg.norm(image(x, centre, (1, 1)), axis=1) <= r2)
                    & (np.linalg.norm(image(x, centre, (1, 1)), axis=1) >= r1))
    (s,) = shapes(snap)
    assert not s["spanning"]
    assert s["circularity"] == pytest.approx((r2 ** 2 - r1 ** 2) / (r2 ** 2 + r1 ** 2), rel=0.05)
    assert s["circularity"] < 0.9
    assert s["aspect"] == pytest.approx(1.0, rel=0.03)
    assert periodic_distance(s["centroid"], centre) < H


def test_two_discs_minimum_image_spacing():
    """Centres 0.75 / 0.8 apart in the box but (0.25, 0.2) apart across both boundaries."""
    c1, c2 = (0.1, 0.1), (0.85, 0.9)
    snap = snapshot(lambda x: disc(c1, 0.08)(x) | disc(c2, 0.08)(x))
    ss = shapes(snap)
    assert len(ss) == 2
    nn = nearest_neighbour_distances([s["centroid"] for s in ss], snap.domain, snap.periodic)
    assert nn == pytest.approx([np.hypot(0.25, 0.2)] * 2, abs=H)


def test_nearest_neighbour_closed_form():
    """Exact centroids: minimum image on the periodic axis only, the own image at the smallest
    periodic length, no centroids: empty."""
    dom = [[0.0, 2.0], [0.0, 1.0]]
    nn = nearest_neighbour_distances([[0.1, 0.1], [1.9, 0.9]], dom, [True, False])
    assert nn == pytest.approx([np.hypot(0.2, 0.8)] * 2)
    assert nearest_neighbour_distances([[0.3, 0.4]], dom, [True, True]) == pytest.approx([1.0])
    assert nearest_neighbour_distances(np.zeros((0, 2)), dom, [True, True]).shape == (0,)


def test_one_disc_spacing_is_box_length():
    """One disc per box: the nearest neighbour is its image one (smallest) box length away."""
    L = (1.0, 0.5)
    snap = snapshot(disc((0.3, 0.25), 0.1, L), cells=(64, 32), lengths=L)
    (s,) = shapes(snap)
    nn = nearest_neighbour_distances([s["centroid"]], snap.domain, snap.periodic)
    assert nn == pytest.approx([0.5])


def test_stripe_spans_and_nearly_spanning_bar_does_not():
    """A stripe along x winds around the box: spanning (along x only), centroid NaN; the stripe
    cut by a gap of three nodes (a bar of extent L - 4h) does not, its centroid the bar's centre."""
    stripe = snapshot(lambda x: np.abs(x[:, 1] - 0.5) < 0.1)
    (s,) = shapes(stripe)
    assert s["spanning"] and s["wraps"] == [True, False]
    assert np.all(np.isnan(s["centroid"]))
    assert s["size"] == pytest.approx(0.2, rel=0.1)
    bar = snapshot(lambda x: (np.abs(x[:, 1] - 0.5) < 0.1) & (np.abs(x[:, 0] - 0.5) > 1.5 * H))
    (s,) = shapes(bar)
    assert not s["spanning"]
    assert periodic_distance(s["centroid"], (0.0, 0.5)) < H


def test_round_off_at_lo_is_still_lo():
    """Node coordinates at lo carrying round-off of either sign, as tabulate_dof_coordinates gives
    them (+-2.2e-19 on cavity-2d, more nodes on a mesh read back from a checkpoint; session 29):
    the nodes at -eps are still the images of those at hi. Before the fix mod(-eps, L) = L: on
    cavity-2d the grid spacing came out L/33, and after a restart a band stopped winding (spanning
    0, aspect 6.6) and the model's areas counted nodes twice."""
    rng = np.random.default_rng(3)

    def rough(snap):
        x = snap.x.copy()
        at_lo = np.isclose(x, 0.0, rtol=0.0, atol=1e-12)
        x[at_lo] = rng.choice([-2.2e-19, 2.2e-19, 0.0], size=int(at_lo.sum()))
        return Snapshot(x=x, values=snap.values, cells=snap.cells, domain=snap.domain, periodic=snap.periodic)

    stripe = rough(snapshot(lambda x: np.abs(x[:, 0] - 0.5) < 0.1))
    (s,) = shapes(stripe)
    assert s["spanning"] and s["wraps"] == [False, True]
    assert s["size"] == pytest.approx(0.2, rel=0.1)
    assert grid_spacing(stripe) == pytest.approx([1 / 64, 1 / 64], rel=1e-12)
    corner = rough(snapshot(ellipse((0.0, 0.0), (0.2, 0.2))))
    (s,) = shapes(corner)                            # one disc, not two or four pieces
    assert not s["spanning"] and s["aspect"] == pytest.approx(1.0, rel=0.03)
    assert s["size"] == pytest.approx(np.pi * 0.04, rel=0.03)
    from forms.models.three_phase_poromechanics import metrics   # the model's metrics alike
    exact = snapshot(lambda x: np.abs(x[:, 0] - 0.5) < 0.1)
    m, m0 = (metrics(sn, types.SimpleNamespace(metrics={"threshold": 0.05})) for sn in (stripe, exact))
    assert m["cavities"] == 1 and m["cavity_spanning"] == 1
    assert m["cavity_area_mean"] == m0["cavity_area_mean"] == pytest.approx(13 * 64 / 64 ** 2)   # 13 columns


def test_3d_rotated_ellipsoid():
    """Semi-axes 0.4, 0.25, 0.2 (h = 1/24), rotated, across the boundaries: aspect a/c, the
    ellipsoid circularity (4/3 pi 5^(3/2) sqrt(det C) its volume) 1, volume 4/3 pi a b c."""
    a, b, c, centre = 0.4, 0.25, 0.2, np.array([0.05, 0.9, 0.5])
    t = 0.4
    R = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]]) \
        @ np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])

    def inside(x):
        u = image(x, centre, (1, 1, 1)) @ R
        return ((u / [a, b, c]) ** 2).sum(axis=1) <= 1
    (s,) = shapes(snapshot(inside, cells=(24, 24, 24), lengths=(1, 1, 1)))
    assert not s["spanning"]
    assert s["aspect"] == pytest.approx(a / c, rel=0.05)
    assert s["circularity"] == pytest.approx(1.0, rel=0.05)
    assert s["thickness"] == pytest.approx(2 * c, rel=0.05)                # the smallest diameter
    assert s["size"] == pytest.approx(4 / 3 * np.pi * a * b * c, rel=0.05)
    assert periodic_distance(s["centroid"], centre) < 1 / 24


def test_3d_joins_across_every_face_pair():
    """A ball centred on the box's corner lies in eight pieces, one in each corner: one region,
    joined across the x, y and z faces, its centroid the corner and its volume 4/3 pi r^3; a
    second ball at the centre is a second region sqrt(3)/2 away (minimum image); a tube along z
    winds around along z only."""
    r, n = 0.2, 24
    corner, centre = np.zeros(3), np.full(3, 0.5)

    def ball(c):
        return lambda x: (image(x, c, (1, 1, 1)) ** 2).sum(axis=1) <= r ** 2
    snap = snapshot(lambda x: ball(corner)(x) | ball(centre)(x), cells=(n,) * 3, lengths=(1, 1, 1))
    ss = sorted(shapes(snap), key=lambda s: periodic_distance(s["centroid"], corner))
    assert len(ss) == 2 and not any(s["spanning"] for s in ss)
    assert periodic_distance(ss[0]["centroid"], corner) < 1e-9
    assert periodic_distance(ss[1]["centroid"], centre) < 1e-9
    for s in ss:
        assert s["size"] == pytest.approx(4 / 3 * np.pi * r ** 3, rel=0.08)
        assert s["aspect"] == pytest.approx(1.0, abs=1e-9)
    nn = nearest_neighbour_distances([s["centroid"] for s in ss], snap.domain, snap.periodic)
    assert nn == pytest.approx([np.sqrt(3) / 2] * 2)
    tube = snapshot(lambda x: (image(x, corner, (1, 1, 1))[:, :2] ** 2).sum(axis=1) <= r ** 2,
                    cells=(n,) * 3, lengths=(1, 1, 1))
    (s,) = shapes(tube)
    assert s["spanning"] and s["wraps"] == [False, False, True]


def test_model_metrics_two_discs():
    """three-phase-poromechanics metrics: two cavities 0.4 apart across x = 0 (0.6 in the box),
    round; the existing keys kept; JSON without NaN."""
    from forms.models.three_phase_poromechanics import MODEL, metrics
    c1, c2 = (0.2, 0.5), (0.8, 0.5)
    snap = snapshot(lambda x: disc(c1, 0.1)(x) | disc(c2, 0.1)(x))
    m = metrics(snap, types.SimpleNamespace(metrics={"threshold": 0.05}))
    assert m["cavities"] == 2 and m["cavity_spanning"] == 0
    assert m["cavity_spacing_mean"] == pytest.approx(0.4, abs=H)
    assert m["cavity_aspect_mean"] == pytest.approx(1.0, rel=0.03)
    assert m["cavity_circularity_mean"] == pytest.approx(1.0, rel=0.03)
    assert len(m["cavity_aspects"]) == len(m["cavity_centroids"]) == 2
    assert sorted(round(c[0], 2) for c in m["cavity_centroids"]) == [0.2, 0.8]
    assert m["cavity_area_mean"] == pytest.approx(np.pi * 0.01, rel=0.05)
    assert m["packing_phi_s"] == pytest.approx(0.6)
    json.dumps(m, allow_nan=False)
    assert "cavity_spacing_mean" in MODEL.columns


def test_model_metrics_spanning_and_1d():
    """A stripe counts as a cavity and as spanning, None in the per-cavity lists; 1D: no new keys."""
    from forms.models.three_phase_poromechanics import metrics
    scene = types.SimpleNamespace(metrics={"threshold": 0.05})
    m = metrics(snapshot(lambda x: (np.abs(x[:, 1] - 0.5) < 0.1) | disc((0.5, 0.05), 0.1)(x)), scene)
    assert m["cavities"] == 2 and m["cavity_spanning"] == 1
    assert m["cavity_centroids"].count(None) == 1 and m["cavity_aspects"].count(None) == 1
    assert m["cavity_spacing_mean"] == pytest.approx(1.0)
    json.dumps(m, allow_nan=False)
    x = np.linspace(0, 1, 100, endpoint=False)[:, None]
    one = Snapshot(x=x, values={"phi_s": np.where(np.abs(x[:, 0] - 0.5) < 0.1, 0.0, 0.6)}, cells=None,
                   domain=[[0.0, 1.0]], periodic=[True])
    m1 = metrics(one, scene)
    assert m1["cavities"] == 1 and not any(k in m1 for k in ("cavity_spacing_mean", "cavity_aspects"))


def _tent(cells, lengths, axis, centre, slope, cap=0.6):
    """A periodic Snapshot with phi_s = min(cap, slope * |minimum-image distance to centre along
    axis|): below the threshold thr on a layer of width exactly 2 thr / slope, and linear between
    the nodes on each side of it (so the interpolated crossings are exact)."""
    x, c = grid(cells, lengths)
    L = lengths[axis]
    d = x[:, axis] - centre
    d = d - L * np.round(d / L)
    return Snapshot(x=x, values={"phi_s": np.minimum(cap, slope * np.abs(d))}, cells=c,
                    domain=[[0.0, Lj] for Lj in lengths], periodic=[True] * len(cells))


@pytest.mark.parametrize("axis", [0, 1])
def test_a_band_s_width_is_between_the_threshold_s_crossings(axis):
    """A straight band on the default box's output grid (32 x 32 vertices of a 0.125 box): its
    width between the crossings of phi_s = 0.05, 0.0187 (4.8 node spacings), for any offset of the
    band against the nodes; the area's node count says 5 or 6 node rows. A pocket, and a cross
    winding around both axes, have no layer width (NaN)."""
    from analysis.snapshot import layer_width
    thr, width, L = 0.05, 0.0187, 0.125
    h = L / 32
    for centre in (0.0611, 0.0625, 0.0631, 0.1249, 0.0003):
        snap = _tent((32, 32), (L, L), 1 - axis, centre, 2 * thr / width)
        [nodes] = regions(snap, snap.values["phi_s"] < thr)
        [s] = region_shapes(snap, [nodes])
        assert s["spanning"] and s["wraps"][axis] and not s["wraps"][1 - axis]
        assert layer_width(snap, "phi_s", thr, nodes, s["wraps"]) == pytest.approx(width, abs=1e-12)
        rows = s["size"] / (L * h)
        assert rows in (4, 5) and abs(rows * h - width) > 0.05 * h
    pocket = snapshot(disc((0.5, 0.5), 0.1))
    [nodes] = regions(pocket, pocket.values["phi_s"] < thr)
    assert np.isnan(layer_width(pocket, "phi_s", thr, nodes, region_shapes(pocket, [nodes])[0]["wraps"]))
    cross = snapshot(lambda x: (np.abs(x[:, 0] - 0.5) < 0.05) | (np.abs(x[:, 1] - 0.5) < 0.05))
    [nodes] = regions(cross, cross.values["phi_s"] < thr)
    [s] = region_shapes(cross, [nodes])
    assert s["wraps"] == [True, True] and np.isnan(layer_width(cross, "phi_s", thr, nodes, s["wraps"]))


def test_a_slab_s_width_in_3d_and_the_model_s_metric():
    """In 3D a slab (winding around two axes) has the width between its crossings too; the model's
    metrics give the bands' mean width as cavity_band_width_mean, and None with no band."""
    from analysis.snapshot import layer_width
    from forms.models.three_phase_poromechanics import metrics
    snap = _tent((8, 8, 16), (1.0, 1.0, 1.0), 2, 0.43, 2 * 0.05 / 0.21)
    [nodes] = regions(snap, snap.values["phi_s"] < 0.05)
    [s] = region_shapes(snap, [nodes])
    assert s["wraps"] == [True, True, False]
    assert layer_width(snap, "phi_s", 0.05, nodes, s["wraps"]) == pytest.approx(0.21, abs=1e-12)
    scene = types.SimpleNamespace(metrics={"threshold": 0.05})
    band = _tent((32, 32), (0.125, 0.125), 0, 0.0611, 2 * 0.05 / 0.0187)
    m = metrics(band, scene)
    assert m["cavity_spanning"] == 1 and m["cavity_band_width_mean"] == pytest.approx(0.0187, abs=1e-12)
    assert metrics(snapshot(disc((0.5, 0.5), 0.1)), scene)["cavity_band_width_mean"] is None
