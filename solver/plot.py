"""python -m solver plot OUTPUT_DIR: profiles at the output times (light to dark), like the paper's figures."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from engine import fields, records  # noqa: E402

def _save(fig, png: Path) -> Path:
    fig.tight_layout()
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return png


LABELS = {"phi_g": r"$\phi_g$", "phi_l": r"$\phi_l$", "phi_s": r"$\phi_s$", "phi": r"$\phi$",
          "d": r"$d$", "sigma_xx": r"$\sigma'_{xx}$", "nu_g": r"$\nu_g$", "nu_l": r"$\nu_l$"}


def _triangles(cells: np.ndarray) -> np.ndarray:
    """Triangles of a triangle or quadrilateral mesh (XDMF stores a quad's nodes counter-clockwise)."""
    if cells.shape[1] == 3:
        return cells
    return np.concatenate([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]])


def fields2d(outdir: Path, names=None, times=None, max_frames: int = 4) -> Path:
    """A 2D run's fields at up to max_frames output times (columns), one field per row."""
    outdir = Path(outdir)
    written = fields.names(outdir)
    names = names or [n for n in written if not n.startswith(("nu_", "mu", "X_", "w_")) and n != "phi_l"]
    t, x, _, cells = fields.read(outdir, names[0], with_cells=True)
    # the skeleton's reference coordinates X = x - u_s as contour lines: the deformed grid
    grid = [fields.read(outdir, f"X_{a}")[2] for a in (0, 1)] if {"X_0", "X_1"} <= set(written) else None
    idx = np.unique(np.linspace(0, len(t) - 1, min(max_frames, len(t))).round().astype(int)) \
        if times is None else [int(np.argmin(abs(t - s))) for s in times]
    tri = _triangles(cells)
    fig, axes = plt.subplots(len(names), len(idx), figsize=(3.2 * len(idx), 3.0 * len(names)), squeeze=False)
    for row, name in zip(axes, names):
        _, _, v = fields.read(outdir, name)
        lo, hi = float(v.min()), float(v.max())
        for ax, i in zip(row, idx):
            im = ax.tripcolor(x[:, 0], x[:, 1], tri, v[i], shading="gouraud", vmin=lo, vmax=hi, cmap="RdBu_r")
            if grid is not None:
                for a, X in enumerate(grid):
                    lo_a, hi_a = float(x[:, a].min()), float(x[:, a].max())
                    ax.tricontour(x[:, 0], x[:, 1], tri, X[i], levels=np.linspace(lo_a, hi_a, 21)[1:-1],
                                  colors="k", linewidths=0.35)
            ax.set_aspect("equal"), ax.set_xticks([]), ax.set_yticks([])
            ax.set_title(f"{LABELS.get(name, name)}, t = {t[i]:.3g}", fontsize=9)
        fig.colorbar(im, ax=row.tolist(), shrink=0.8)
    s = records.read_summary(outdir)
    fig.suptitle(f"{s['scene'] if s else ''} ({outdir.name})")
    fig.savefig(outdir / "fields.png", dpi=110)
    plt.close(fig)
    return outdir / "fields.png"


def profiles(outdir: Path, names=None, times=None, max_curves: int = 8) -> Path:
    outdir = Path(outdir)
    given = bool(names)
    names = names or [n for n in fields.names(outdir) if not n.startswith("nu_")]
    x = fields.read(outdir, names[0])[1]
    if x.ndim == 2 and x.shape[1] == 3:      # a box: the isosurface of phi_g (or the first field asked)
        return isosurface3d(outdir, names[0] if given else "phi_g", times=times)
    if x.ndim == 2:
        return fields2d(outdir, names, times)
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.2 * len(names)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        t, x, v = fields.read(outdir, name)
        idx = np.unique(np.linspace(0, len(t) - 1, min(max_curves, len(t))).round().astype(int)) \
            if times is None else [int(np.argmin(abs(t - s))) for s in times]
        cmap = plt.get_cmap("Blues" if name != "phi_g" else "Reds")
        for j, i in enumerate(idx):
            ax.plot(x, v[i], color=cmap(0.3 + 0.7 * j / max(len(idx) - 1, 1)), lw=1.2, label=f"t = {t[i]:.3g}")
        ax.set_ylabel(LABELS.get(name, name))
    axes[0, 0].legend(fontsize=7, ncol=4, loc="best")
    axes[-1, 0].set_xlabel("x")
    title = outdir.name
    s = records.read_summary(outdir)
    if s is not None:
        title = f"{s['scene']} ({outdir.name})"
    fig.suptitle(title)
    return _save(fig, outdir / "profiles.png")


def energy(outdir: Path) -> Path | None:
    s = records.read_summary(outdir)
    rows = np.array(s.get("free_energy", []), dtype=float)
    mets = s.get("metrics", [])
    if rows.size == 0:
        return None
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    pos = rows[:, 0] > 0
    ax[0].semilogx(rows[pos, 0], rows[pos, 1])
    ax[0].set_xlabel("t"), ax[0].set_ylabel("free energy E")
    if mets and "domains" in mets[0]:
        ax[1].semilogx([m["t"] for m in mets], [m["domains"] for m in mets], "o-")
        ax[1].set_xlabel("t"), ax[1].set_ylabel("domains")
    return _save(fig, Path(outdir) / "energy.png")


def sweep(outdir: Path, rows, parameter: str) -> Path:
    """Final phi_g (red) and phi_s (blue) of each member, one panel each (Fig. Deformability)."""
    n = len(rows)
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.5 * n + 0.6), sharex=True, squeeze=False)
    for ax, r in zip(axes[:, 0], rows):
        try:
            t, x, g = fields.read(r["output"], "phi_g")
            _, _, s = fields.read(r["output"], "phi_s")
            ax.plot(x, g[-1], color="tab:red", lw=1.1, label=r"$\phi_g$")
            ax.plot(x, s[-1], color="tab:blue", lw=1.1, label=r"$\phi_s$")
            label = f"{r['member']}, t = {t[-1]:.3g}, {r['metrics'].get('cavities', '?')} cavities"
        except (FileNotFoundError, KeyError, OSError):
            label = f"{r['member']}: {r['status']}"
        ax.set_ylim(-0.02, 1.02)
        ax.text(0.01, 0.92, label, transform=ax.transAxes, fontsize=8, va="top")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("x")
    return _save(fig, Path(outdir) / "sweep.png")


def compaction(outdirs, target: Path) -> Path:
    """Steady compaction profiles (dark to light: decreasing Gamma2), the sharp-interface
    solution dashed, and an inset of the RMS difference against Gamma2 (Fig. FDD)."""
    from analysis import sharp_interface as si
    runs = []
    for d in outdirs:
        s = records.read_summary(d)
        t, x, phi = fields.read(d, "phi")
        runs.append((s["parameters"]["Gamma2"], x, phi[-1], s["metrics"][-1].get("rms_sharp_interface"),
                     s["parameters"]))
    runs.sort(key=lambda r: -r[0])
    fig, ax = plt.subplots(figsize=(7, 4.2))
    cmap = plt.get_cmap("Blues")
    for j, (g, x, phi, rms, p) in enumerate(runs):
        ax.plot(x, phi, color=cmap(0.35 + 0.65 * j / max(len(runs) - 1, 1)), lw=1.4,
                label=rf"$\Gamma_2$ = {g:.0e}")
    ref = si.quadrature(runs[0][4])
    xf = np.linspace(0, 1, 4001)
    ax.plot(xf, ref.profile(xf), "k--", lw=1.2, label="sharp interface")
    ax.set_xlabel("x"), ax.set_ylabel(r"$\phi$")
    ax.legend(fontsize=8, loc="upper right")
    gam = [r[0] for r in runs if r[3] is not None]
    if len(gam) > 1:
        ins = ax.inset_axes([0.45, 0.35, 0.3, 0.3])
        ins.loglog(gam, [r[3] for r in runs if r[3] is not None], "o-", color="tab:blue")
        ins.set_xlabel(r"$\Gamma_2$", fontsize=8), ins.set_ylabel(r"$\bar e_{rms}$", fontsize=8)
        ins.tick_params(labelsize=7)
    return _save(fig, Path(target) / "compaction.png")


#: figures of several runs of one model (forms.models: Model.ensemble_figure)
ENSEMBLE = {"compaction": compaction}


def cavity_size(outdir: Path, table, dim: int = 1, box=None, members=()) -> Path:
    """Cavity size against D: ensemble mean and standard deviation (band), LSA pi/k* (Fig. Size);
    in 2D/3D cavity_size_nd (box: the periodic box's side lengths, members: the member records)."""
    if dim > 1:
        return cavity_size_nd(outdir, table, box, members)
    D = np.array([t["D"] for t in table])
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for key, label, color in (("width", "mean cavity width (phi_s < 0.05)", "black"),
                              ("spacing", "half the mean spacing", "tab:blue")):
        m = np.array([t[f"{key}_mean"] for t in table]) * (0.5 if key == "spacing" else 1)
        sd = np.array([t[f"{key}_std"] for t in table]) * (0.5 if key == "spacing" else 1)
        ax.plot(D, m, "o-", color=color, label=label)
        ax.fill_between(D, m - sd, m + sd, color=color, alpha=0.2)
    ax.plot(D, [t["lsa_pi_over_kstar"] for t in table], "s--", color="tab:orange", label=r"LSA $\pi/k^*$")
    ax.set_xlabel(r"$\mathcal{D}$"), ax.set_ylabel(r"$\Delta_g$")
    ax.legend(fontsize=8)
    return _save(fig, Path(outdir) / "cavity_size.png")


def cavity_size_study(study_dir: Path) -> Path:
    """cavity_size.png of a cavity-size study's directory again, from its cavity_size.json (a study
    written before the json held its box: the box of its scene with the study's --set)."""
    from engine import mesh, scene
    study = json.loads((Path(study_dir) / "cavity_size.json").read_text())
    box = study.get("box")
    if box is None:
        cfg = scene.load(study["scene"], study.get("set") or []).mesh
        box = [hi - lo for lo, hi in mesh.axes(cfg)]
    return cavity_size(study_dir, study["table"], len(box), box, study.get("member_records") or ())


def _when(members, key: str) -> str:
    """'t = T' if every member's `key` time is the same T, else "each member's end"."""
    ts = {round(float(m[key]), 12) for m in members if m.get(key) not in (None, "")}
    return f"t = {ts.pop():g}" if len(ts) == 1 else "each member's end"


def cavity_size_nd(outdir: Path, table, box, members=()) -> Path:
    """The 2D/3D study against D (cavity_size.png): left, half the nearest-neighbour spacing (over
    the members with two or more centred cavities, how many beside each point) at the most cavities
    and at the end, the equivalent diameter at the end and the LSA's pi/k*, with the largest half
    spacing two cavities can have in the periodic box (L/sqrt(2) apart in a square: centre and
    corner); right, the cavity count at its most and at the end against (L k*/2 pi)^dim, the
    cavities of a square lattice of the LSA wavelength in the box."""
    box = [float(b) for b in box]
    dim = len(box)
    D = np.array([t["D"] for t in table], dtype=float)
    col = lambda key: np.array([float(t[key]) for t in table])   # noqa: E731
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for key, label, style in (("most_neighbours", "half the nearest-neighbour spacing, most cavities", "o-"),
                              ("neighbours", f"half the nearest-neighbour spacing, {_when(members, 't')}", "o:")):
        m, sd = col(f"{key}_mean") / 2, col(f"{key}_std") / 2
        ax.errorbar(D, m, yerr=sd, fmt=style, color="tab:blue", capsize=3, label=label,
                    mfc="tab:blue" if key == "most_neighbours" else "white")
        for d, y, n in zip(D, m, col(f"{key}_members")):
            if np.isfinite(y):
                ax.annotate(f"{int(n)}", (d, y), textcoords="offset points",
                            xytext=(5, -10) if ":" in style else (-14, 4), fontsize=7, color="tab:blue")
    ax.errorbar(D, col("width_mean"), yerr=col("width_std"), fmt="s-", color="black", capsize=3,
                label=f"equivalent diameter, {_when(members, 't')}")
    ax.plot(D, col("lsa_pi_over_kstar"), "^--", color="tab:orange", label=r"LSA $\pi/k^*$")
    ax.axhline(min(box) / (2 * np.sqrt(dim)), color="grey", ls=":", lw=1)
    ax.annotate(r"the box's largest half spacing, $L/(2\sqrt{%d})$" % dim, (D.max(), min(box) / (2 * np.sqrt(dim))),
                textcoords="offset points", xytext=(0, 3), fontsize=7, color="grey", ha="right")
    ax.set_xlabel(r"$\mathcal{D}$"), ax.set_ylabel("length")
    ax.legend(fontsize=7, loc="upper right")
    lattice = np.prod(box) * (col("lsa_wavelength") ** -float(dim))
    lattice[col("lsa_wavelength") <= 0] = np.nan
    bx.errorbar(D, col("most_cavities_mean"), yerr=col("most_cavities_std"), fmt="o-", color="tab:blue",
                capsize=3, label="most cavities")
    bx.errorbar(D, col("cavities_mean"), yerr=col("cavities_std"), fmt="o:", color="tab:blue", mfc="white",
                capsize=3, label=f"cavities, {_when(members, 't')}")
    bx.plot(D, lattice, "^--", color="tab:orange",
            label=r"$(L k^*/2\pi)^{%d}$: a square lattice of the LSA wavelength" % dim)
    bx.set_xlabel(r"$\mathcal{D}$"), bx.set_ylabel("cavities per box")
    bx.set_ylim(bottom=0)
    bx.legend(fontsize=7)
    return _save(fig, Path(outdir) / "cavity_size.png")


def coarsening(outdir: Path, curves, dim: int) -> Path | None:
    """Cavities per box and their mean size against t, per D (cavity_coarsening.png), from the
    rows of studies.coarsening_curves (the mean and standard deviation over the members at each
    output time). None: no rows."""
    if not curves:
        return None
    label = {1: "mean width", 2: "mean area", 3: "mean volume"}[dim]
    Ds = sorted({r["D"] for r in curves})
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for i, D in enumerate(Ds):
        rows = [r for r in curves if r["D"] == D]
        t = np.array([r["t"] for r in rows])
        col = lambda key: np.array([r[key] for r in rows], dtype=float)   # noqa: E731
        color = plt.cm.viridis(i / max(1, len(Ds) - 1))
        mean, sd = col("cavities_mean"), col("cavities_std")
        ax.plot(t, mean, "o-", ms=3, color=color,
                label=rf"$\mathcal{{D}}$ = {D:g} ({max(r['members'] for r in rows)} members)")
        ax.fill_between(t, mean - sd, mean + sd, color=color, alpha=0.15)
        size, ss = col("size_mean"), col("size_std")
        keep = np.isfinite(size)
        bx.plot(t[keep], size[keep], "o-", ms=3, color=color)
        bx.fill_between(t[keep], (size - ss)[keep], (size + ss)[keep], color=color, alpha=0.15)
    for a in (ax, bx):
        if a.lines and any(len(line.get_xdata()) for line in a.lines):
            a.set_xscale("log")
        a.set_xlabel("t")
    ax.set_ylabel("cavities per box (phi_s < 0.05)")
    ax.set_ylim(bottom=0)
    bx.set_ylabel(f"{label} of a cavity (members with one)")
    ax.legend(fontsize=7)
    return _save(fig, Path(outdir) / "cavity_coarsening.png")


def work_precision(outdir: Path, table, times, field: str = "phi_s") -> Path:
    """L2 error of a field against wall time, one panel per checked time (work-precision);
    markers: BDF order (P2 variants hollow), colour: time tolerance, labels: cells."""
    fig, axes = plt.subplots(1, len(times), figsize=(5 * len(times), 3.8), squeeze=False)
    for ax, t in zip(axes[0], times):
        rows = [r for r in table if r["t"] == t and r["variant"] != "reference"]
        for order, marker in ((1, "v"), (2, "o"), (3, "^")):
            for tol, color in ((1e-3, "tab:red"), (1e-4, "tab:blue"), (1e-5, "tab:green")):
                for degree in (1, 2, 3):
                    sel = [r for r in rows if r["bdf_order"] == order and r["tol"] == tol
                           and r.get("degree", 1) == degree]
                    if not sel:
                        continue
                    key = f"L2_{field}"
                    ax.loglog([r["wall_time"] for r in sel], [max(r[key], 1e-16) for r in sel],
                              marker=marker, color=color, ls="-" if order == 2 and degree == 1 else "none",
                              mfc=color if degree == 1 else "none",
                              label=f"BDF{order}, tol {tol:g}" + (f", P{degree}" if degree > 1 else ""))
                    for r in sel:
                        ax.annotate(str(r["cells"]), (r["wall_time"], max(r[key], 1e-16)), fontsize=6)
        ax.set_xlabel("wall time [s]"), ax.set_ylabel(f"L2 error of {field}")
        ax.set_title(f"t = {t:g}", fontsize=9)
        ax.legend(fontsize=7)
    return _save(fig, Path(outdir) / "work_precision.png")


# --- isosurfaces of a 3D run (marching tetrahedra, numpy only) ---------------------------

#: a hexahedron (XDMF/VTK node order: 0-1-2-3 bottom face counter-clockwise, 4-5-6-7 the top
#: face above it) as 6 tetrahedra around its main diagonal 0-6, one per edge of the cycle
#: 1-2-3-7-4-5 of the nodes not on that diagonal; every face is cut by the diagonal through
#: node 0 or node 6, so neighbouring hexahedra of a structured grid share their face triangles
HEX_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]])

#: the 6 edges of a tetrahedron as pairs of its local nodes
TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


def _tet_case_table() -> np.ndarray:
    """(16, 2, 3) edges (-1: none) of the up-to-2 triangles of each above-level pattern of a tet."""
    edge = {tuple(sorted(e)): i for i, e in enumerate(TET_EDGES.tolist())}
    e = lambda a, b: edge[tuple(sorted((a, b)))]  # noqa: E731
    table = -np.ones((16, 2, 3), dtype=int)
    for code in range(16):
        above = [i for i in range(4) if code >> i & 1]
        below = [i for i in range(4) if not code >> i & 1]
        if len(above) in (1, 3):     # one node apart: a triangle on its 3 edges
            lone, rest = (above[0], below) if len(above) == 1 else (below[0], above)
            table[code, 0] = [e(lone, r) for r in rest]
        elif len(above) == 2:        # two and two: the quad ac-ad-bd-bc as two triangles
            (a, b), (c, d) = above, below
            table[code, 0] = [e(a, c), e(a, d), e(b, d)]
            table[code, 1] = [e(a, c), e(b, d), e(b, c)]
    return table


TET_CASES = _tet_case_table()


def _tetrahedra(cells: np.ndarray) -> np.ndarray:
    """Tetrahedra (n, 4) of a tetrahedral or hexahedral (XDMF node order) mesh."""
    if cells.shape[1] == 4:
        return cells
    if cells.shape[1] == 8:
        return cells[:, HEX_TETS].reshape(-1, 4)
    raise ValueError(f"isosurface needs tetrahedra or hexahedra, not cells of {cells.shape[1]} nodes")


def isosurface(x, cells, values, level: float) -> np.ndarray:
    """Triangles (n_tri, 3, 3) where the P1 field `values` (per node) equals `level`: marching
    tetrahedra on the mesh (x (n_nodes, 3), cells (n_cells, 4 or 8)), hexahedra split by HEX_TETS.
    A node counts as above the level if its value is > level; each crossing point is interpolated
    linearly along its edge taken in increasing node order, so neighbouring cells give bit-identical
    points; each triangle's normal (p1 - p0) x (p2 - p0) points towards the values above the level;
    triangles with two coincident corners (the level at a node) are left out."""
    x, cells, values = np.asarray(x, dtype=float), np.asarray(cells), np.asarray(values, dtype=float)
    vc = values[cells]
    crossed = (vc > level).any(axis=1) & ~(vc > level).all(axis=1)
    tets = _tetrahedra(cells[crossed])
    v = values[tets]
    code = ((v > level) << np.arange(4)).sum(axis=1)
    out = []
    for slot in range(2):
        edges = TET_CASES[code, slot]
        sel = edges[:, 0] >= 0
        t_sel, edges = tets[sel], edges[sel]
        ends = np.sort(t_sel[np.arange(len(t_sel))[:, None, None], TET_EDGES[edges]], axis=-1)  # (m, 3, 2)
        va, vb = values[ends[..., 0]], values[ends[..., 1]]
        s = (level - va) / (vb - va)
        p = (1 - s[..., None]) * x[ends[..., 0]] + s[..., None] * x[ends[..., 1]]   # exact at s = 0, 1
        x_above = x[t_sel[np.arange(len(t_sel)), np.argmax(v[sel], axis=1)]]
        normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        flip = np.einsum("ij,ij->i", normal, x_above - p[:, 0]) < 0
        p[flip] = p[flip][:, [0, 2, 1]]
        same = (p[:, 0] == p[:, 1]).all(1) | (p[:, 1] == p[:, 2]).all(1) | (p[:, 0] == p[:, 2]).all(1)
        out.append(p[~same])
    return np.concatenate(out)


def default_level(name: str, values) -> float:
    """0.5 for a volume fraction (name phi*) whose values at the last time straddle it,
    else the mean of the field's min and max at the last time."""
    lo, hi = float(np.min(values[-1])), float(np.max(values[-1]))
    return 0.5 if name.startswith("phi") and lo < 0.5 < hi else 0.5 * (lo + hi)


def _view_light(elev: float, azim: float) -> np.ndarray:
    """A unit light direction from the upper left of the viewer at view angles elev, azim (degrees)."""
    e, a = np.radians(elev), np.radians(azim)
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    right = np.cross([0.0, 0.0, 1.0], eye)
    right /= np.linalg.norm(right)
    up = np.cross(eye, right)
    light = eye + 0.8 * up - 0.6 * right
    return light / np.linalg.norm(light)


def _shade(tri: np.ndarray, light: np.ndarray, color) -> np.ndarray:
    """RGBA per triangle: `color` scaled by an ambient term plus |normal . light|^1.5 (two-sided)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    k = 0.25 + 0.75 * np.abs(n @ light) ** 1.5
    rgba = np.tile(np.array(matplotlib.colors.to_rgba(color)), (len(tri), 1))
    rgba[:, :3] *= k[:, None]
    return rgba


def _box_edges(ax, lo, hi) -> None:
    """The 12 edges of the box [lo, hi] (3 corners each) as thin black lines."""
    for a in range(3):
        b, c = [i for i in range(3) if i != a]
        for ub in (lo[b], hi[b]):
            for uc in (lo[c], hi[c]):
                p = np.empty((2, 3))
                p[:, a], p[:, b], p[:, c] = (lo[a], hi[a]), ub, uc
                ax.plot(p[:, 0], p[:, 1], p[:, 2], color="k", lw=0.6)


def isosurface3d(outdir, name: str = "phi_g", level: float | None = None, times=None,
                 max_frames: int = 3) -> Path:
    """A 3D run's isosurface value(name) = level at up to max_frames output times (one panel
    each, picked as in fields2d); level defaults to default_level; writes <name>_isosurface.png."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    outdir = Path(outdir)
    t, x, v, cells = fields.read(outdir, name, with_cells=True)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"isosurface3d needs a 3D run; {outdir} has {1 if x.ndim == 1 else x.shape[1]}D fields")
    level = default_level(name, v) if level is None else float(level)
    idx = np.unique(np.linspace(0, len(t) - 1, min(max_frames, len(t))).round().astype(int)) \
        if times is None else [int(np.argmin(abs(t - s))) for s in times]
    lo, hi = x.min(axis=0), x.max(axis=0)
    elev, azim = 25.0, -55.0
    light = _view_light(elev, azim)
    color = "tab:red" if name == "phi_g" else "tab:blue"
    fig = plt.figure(figsize=(4.2 * len(idx), 4.4))
    for j, i in enumerate(idx):
        ax = fig.add_subplot(1, len(idx), j + 1, projection="3d")
        tri = isosurface(x, cells, v[i], level)
        if len(tri):
            rgba = _shade(tri, light, color)
            ax.add_collection3d(Poly3DCollection(tri, facecolors=rgba, edgecolors=rgba, linewidths=0.3))
        _box_edges(ax, lo, hi)
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1]), ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x", labelpad=-8), ax.set_ylabel("y", labelpad=-8), ax.set_zlabel("z", labelpad=-8)
        ax.tick_params(labelsize=6, pad=0)
        ax.set_title(f"{LABELS.get(name, name)} = {level:.3g}, t = {t[i]:.3g}"
                     + ("" if len(tri) else "\n(the field does not cross this level)"), fontsize=9)
    s = records.read_summary(outdir)
    fig.suptitle(f"{s['scene'] if s else ''} ({outdir.name})", fontsize=10)
    return _save(fig, outdir / f"{name}_isosurface.png")
