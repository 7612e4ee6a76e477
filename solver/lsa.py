"""python -m solver lsa: the linear stability analysis of a scene's base state (I/O and CLI side)."""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from analysis import lsa  # noqa: E402


def base_parameters(sc) -> dict:
    """The scene's parameters for the LSA of its base state: in 2D/3D a plane wave along x on the
    base state stretched by lambda_lat in each of the other dim - 1 directions (forms.uniaxial:
    the 1D dispersion relation with those lateral stretches)."""
    from engine import mesh as meshes
    p = dict(sc.parameters)
    dim = meshes.dim(sc.mesh)
    if dim > 1:
        p["lateral_dims"] = dim - 1
    return p


def single(sc, outdir: Path, quiet=False) -> dict:
    """s(k) of the scene's base state; in 1D beside it the other potentials' and the paper's
    printed closed form (both of the 1D model only: no lateral stretch, so not in 2D/3D)."""
    t0 = time.perf_counter()
    p = base_parameters(sc)
    exact = lsa.derived(p, sc.energy_terms, sc.potentials)
    results = {"exact": exact}
    if "lateral_dims" not in p:
        other = "as-printed" if sc.potentials == "derived" else "derived"
        results[f"exact_{other}"] = lsa.derived(p, sc.energy_terms, other)
        results["printed_closed_form"] = lsa.printed_closed_form(p)
    wall = time.perf_counter() - t0
    outdir.mkdir(parents=True, exist_ok=True)
    data = json.loads(lsa.to_json(results))
    summary = {"scene": sc.name, "parameters": p, "potentials": sc.potentials,
               "s_star": exact.s_star, "k_star": exact.k_star, "k_cutoff": exact.k_cutoff,
               "stable": exact.stable, "band": exact.band, "oscillatory": exact.oscillatory,
               "classification": exact.classification, "cavity_size_estimate": exact.cavity_size_estimate,
               "wavelength": None if exact.stable else 2 * np.pi / exact.k_star,
               "variants": data, "wall_time": wall}
    (outdir / "lsa.json").write_text(json.dumps(summary, indent=1))
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for r, style in zip(results.values(), ("-", "--", ":")):
        k, s = np.array(r.k), np.array(r.s)
        ax.plot(k, s, style, label=f"{r.model}: s* = {r.s_star:.4g} at k* = {r.k_star:.4g}")
    ax.axhline(0, color="k", lw=0.6)
    top = max(max(r.s_star for r in results.values()), 1.0)
    ax.set_ylim(-1.2 * top, 1.3 * top)
    ax.set_xlim(0, 2.5 * max(x.k_cutoff or x.k_star for x in results.values()))
    ax.set_xlabel("k"), ax.set_ylabel("max Re s(k)")
    ax.set_title(f"{sc.name}: {exact.classification}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(outdir / "lsa.png", dpi=130)
    plt.close(fig)
    if not quiet:
        for r in results.values():
            kc = f"{r.k_cutoff:.5g}" if r.k_cutoff else "-"
            size = f"{r.cavity_size_estimate:.5g}" if r.cavity_size_estimate else "-"
            print(f"{r.model:42s} s* = {r.s_star:11.5g}  k* = {r.k_star:9.5g}  k_c = {kc:>9s}  "
                  f"pi/k* = {size:>8s}  {r.classification}")
        print(f"{outdir / 'lsa.json'}\n{outdir / 'lsa.png'}   ({wall:.2f} s)")
    return summary


def phase_plane(sc, outdir: Path, chi_gs_list, quiet=False) -> dict:
    t0 = time.perf_counter()
    D, S0, res = lsa.phase_plane(base_parameters(sc), sc.energy_terms, chi_gs_list, sc.potentials)
    wall = time.perf_counter() - t0
    outdir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    rows = []
    colors = plt.get_cmap("viridis")(np.linspace(0, 0.85, len(chi_gs_list)))
    for c, chi in zip(colors, chi_gs_list):
        cs = ax.contour(D, S0, res[chi]["max_growth"].T, levels=[0.0], colors=[c])
        for b, seg in enumerate(cs.allsegs[0]):
            for d, s in seg:
                rows.append((chi, b, d, s))
        ax.plot([], [], color=c, label=rf"$\chi_{{gs}}$ = {chi:g}: critical D = {res[chi]['critical_D']:.4g}"
                if res[chi]["critical_D"] else rf"$\chi_{{gs}}$ = {chi:g}: stable")
    ax.set_xscale("log")
    ax.set_xlabel(r"deformability $\mathcal{D}$"), ax.set_ylabel(r"$S_0$")
    ax.set_title(f"neutral stability (unstable to the right), {sc.potentials} potentials", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "phase_plane.png", dpi=130)
    plt.close(fig)
    with open(outdir / "phase_plane.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["chi_gs", "branch", "D", "S0"])
        w.writerows(rows)
    crit = {str(chi): res[chi]["critical_D"] for chi in chi_gs_list}
    (outdir / "phase_plane.json").write_text(json.dumps({"critical_D": crit, "potentials": sc.potentials,
                                                         "wall_time": wall}, indent=1))
    if not quiet:
        for chi in chi_gs_list:
            print(f"chi_gs = {chi:g}: critical D = {res[chi]['critical_D']}")
        print(f"{outdir / 'phase_plane.csv'}\n{outdir / 'phase_plane.png'}   ({wall:.1f} s)")
    return crit
