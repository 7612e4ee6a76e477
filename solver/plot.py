"""python -m solver plot OUTPUT_DIR: profiles at the output times (light to dark), like the paper's figures."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from solver import fields  # noqa: E402

LABELS = {"phi_g": r"$\phi_g$", "phi_l": r"$\phi_l$", "phi_s": r"$\phi_s$", "phi": r"$\phi$",
          "d": r"$d$", "sigma_xx": r"$\sigma'_{xx}$", "nu_g": r"$\nu_g$", "nu_l": r"$\nu_l$"}


def profiles(outdir: Path, names=None, times=None, max_curves: int = 8) -> Path:
    outdir = Path(outdir)
    names = names or [n for n in fields.names(outdir) if not n.startswith("nu_")]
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
    s = outdir / "summary.json"
    if s.is_file():
        title = f"{json.loads(s.read_text())['scene']} ({outdir.name})"
    fig.suptitle(title)
    fig.tight_layout()
    png = outdir / "profiles.png"
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return png


def energy(outdir: Path) -> Path | None:
    s = json.loads((Path(outdir) / "summary.json").read_text())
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
        ax[1].set_xlabel("t"), ax[1].set_ylabel("gas-rich domains")
    fig.tight_layout()
    png = Path(outdir) / "energy.png"
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return png
