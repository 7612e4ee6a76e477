"""Extract the PFHub benchmark-1 (a, b) free-energy uploads into docs/pfhub/uploads/.

Reads local git snapshots of the public repositories that hold the uploads (the PFHub
repository's own meta.yaml files for the uploads whose data are stored inline, and the
uploaders' repositories for those whose meta.yaml points to a raw GitHub file), and writes
one CSV per upload, `<variant>_<upload-name>.csv` with header `time,free_energy`,
downsampled on a logarithmic time grid to at most MAX_ROWS rows (actual samples are kept,
nothing is interpolated). docs/pfhub/SOURCES.md says where each file came from.

Needs git and PyYAML (run it with the host's python3, not inside run/env):

    python3 bench/pfhub_uploads.py --mirrors /work/.mirror [--out docs/pfhub/uploads]

Each mirror is a bare git directory <mirrors>/<owner>+<name>/repo (or .../repo/.git).
"""
from __future__ import annotations

import argparse
import csv
import io
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAX_ROWS = 300
PFHUB = ("usnistgov/pfhub", "2f9c54e34e8c91772fcb12a88a6b3edb6172451f")


@dataclass(frozen=True)
class Upload:
    variant: str          # "1a" or "1b"
    name: str             # the upload's directory name under _data/simulations
    repo: str             # owner/name of the repository holding the data
    commit: str           # commit (or ref) read
    path: str             # file in that repository
    time_col: str
    energy_col: str
    inline: bool = False  # data stored in the PFHub meta.yaml itself


UPLOADS = [
    # inline in the PFHub meta.yaml (usnistgov/pfhub)
    Upload("1a", "prismspf_1a", *PFHUB, "_data/simulations/prismspf_1a/meta.yaml", "time", "value", True),
    Upload("1b", "prismspf_1b", *PFHUB, "_data/simulations/prismspf_1b/meta.yaml", "time", "value", True),
    Upload("1a", "fipy_1a_travis", *PFHUB, "_data/simulations/fipy_1a_travis/meta.yaml", "time",
           "free_energy", True),
    Upload("1b", "fipy_1b_travis", *PFHUB, "_data/simulations/fipy_1b_travis/meta.yaml", "time",
           "free_energy", True),
    Upload("1a", "mmsp_1a_travis", *PFHUB, "_data/simulations/mmsp_1a_travis/meta.yaml", "time", "energy", True),
    Upload("1b", "mmsp_1b_travis", *PFHUB, "_data/simulations/mmsp_1b_travis/meta.yaml", "time", "energy", True),
    # raw files in the uploaders' repositories (the meta.yaml "url" of each upload)
    Upload("1a", "memphis_1a", "memphis-snl/memphis", "e168825d7e01db8a0ff136281911ef1cf0b2612e",
           "benchmark/BM_001/1a_free-energy_explicit-euler.csv", "time", "total_energy"),
    Upload("1b", "memphis_1b", "memphis-snl/memphis", "e168825d7e01db8a0ff136281911ef1cf0b2612e",
           "benchmark/BM_001/1b_free-energy_explicit-euler.csv", "time", "total_energy"),
    Upload("1a", "moose_1a_mpf", "mfrichtl/PFHub_benchmarks", "e8e96c25e69256ae0b9c7fe9f5fdfd6eb5ab70fc",
           "problems/pfhub_benchmark_1.a1_csv.csv", "time", "total_energy"),
    Upload("1b", "moose_1b_mpf", "mfrichtl/PFHub_benchmarks", "7d2181e6b121462798e881da1fc76bb9e5bb2f97",
           "problems/pfhub_benchmark_1.b1_csv.csv", "time", "total_energy"),
    Upload("1b", "moose_1b_guan", "xiaoyuguan/Spinodal", "8299991eef68e98b816cf9832aec47fdc00414f4",
           "peacock_run_exe_tmp_ch_sqrnpbc_Guan_out.csv", "time", "total_energy"),
    Upload("1a", "itg_moose_1a", "itgreenquist/moose", "fa4420cebe6b639251a3934ef991e45b5d5b68cd",
           "benchmark_uploads/prob_1/a_energy.csv", "time", "total_energy"),
    Upload("1b", "itg_moose_1b", "itgreenquist/moose", "fa4420cebe6b639251a3934ef991e45b5d5b68cd",
           "benchmark_uploads/prob_1/b_energy.csv", "time", "total_energy"),
]


def git_dir(mirrors: Path, repo: str) -> Path:
    base = mirrors / repo.replace("/", "+") / "repo"
    return base / ".git" if (base / ".git").is_dir() else base


def git_show(mirrors: Path, repo: str, commit: str, path: str) -> str:
    return subprocess.run(["git", "-C", str(git_dir(mirrors, repo)), "show", f"{commit}:{path}"],
                          check=True, capture_output=True, text=True).stdout


def read_raw(mirrors: Path, up: Upload) -> tuple[np.ndarray, np.ndarray]:
    text = git_show(mirrors, up.repo, up.commit, up.path)
    if up.inline:
        import yaml
        meta = yaml.safe_load(text)
        rows = next(d for d in meta["data"] if d.get("name") == "free_energy")["values"]
        pairs = [(float(r[up.time_col]), float(r[up.energy_col])) for r in rows]
    else:
        reader = csv.DictReader(io.StringIO(text))
        pairs = [(float(r[up.time_col]), float(r[up.energy_col])) for r in reader]
    t, F = (np.array(v) for v in zip(*pairs))
    # MOOSE postprocessors not evaluated at the initial step are written as 0 in the t = 0 row
    keep = ~((t == 0.0) & (F == 0.0))
    return t[keep], F[keep]


def log_downsample(t: np.ndarray, F: np.ndarray, max_rows: int = MAX_ROWS) -> tuple[np.ndarray, np.ndarray]:
    """Keep at most max_rows samples: t = 0 (if present), the first sample in each of the
    log-spaced time bins between the first positive and the last time, and the last sample."""
    if len(t) <= max_rows:
        return t, F
    idx = [0] if t[0] == 0.0 else []
    pos = np.flatnonzero(t > 0)
    lt = np.log10(t[pos])
    edges = np.linspace(lt[0], lt[-1], max_rows - len(idx) - 1)
    bins = np.searchsorted(edges, lt, side="right")
    _, first = np.unique(bins, return_index=True)
    idx += list(pos[first])
    idx.append(len(t) - 1)
    idx = np.unique(idx)
    return t[idx], F[idx]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mirrors", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "docs/pfhub/uploads")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for up in UPLOADS:
        t, F = read_raw(args.mirrors, up)
        n_raw = len(t)
        order_ok = bool(np.all(np.diff(t) > 0))
        rises = np.diff(F)
        worst = float(rises.max() / F[0]) if len(rises) else 0.0
        ts, Fs = log_downsample(t, F)
        out = args.out / f"{up.variant}_{up.name}.csv"
        with out.open("w") as fh:
            fh.write("time,free_energy\n")
            for a, b in zip(ts, Fs):
                fh.write(f"{a:.10g},{b:.10g}\n")
        print(f"{out.name}: {n_raw} raw rows -> {len(ts)}, t in [{t[0]:g}, {t[-1]:g}], F {F[0]:.6g} -> "
              f"{F[-1]:.6g}, times increasing: {order_ok}, largest rise / F0: {worst:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
