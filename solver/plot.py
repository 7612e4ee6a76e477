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
    names = names or [n for n in fields.names(outdir) if not n.startswith("nu_")]
    if fields.read(outdir, names[0])[1].ndim == 2:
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


def cavity_size(outdir: Path, table) -> Path:
    """Cavity size against D: ensemble mean and standard deviation (band), LSA pi/k* (Fig. Size)."""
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
