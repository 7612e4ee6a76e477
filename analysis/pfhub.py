"""PFHub benchmark 1 (spinodal decomposition): the statement's constants, initial condition and
free energy, and the other codes' published free-energy curves. Pure numpy.

The statement is the PFHub page "Benchmark Problem 1: Spinodal Decomposition"
(https://pages.nist.gov/pfhub/benchmarks/benchmark1.ipynb, source benchmarks/benchmark1.ipynb of
github.com/usnistgov/pfhub, read at commit 2f9c54e3; revision 1 of the benchmark, the one of the
paper "Benchmark problems for numerical implementations of phase field models",
doi:10.1016/j.commatsci.2016.09.022). In its words and symbols:

* one field c (atomic fraction of solute); F = int_V ( f_chem(c) + kappa/2 |grad c|^2 ) dV with
  f_chem(c) = rho_s (c - c_alpha)^2 (c_beta - c)^2 ("Free energy and dynamics");
* dc/dt = div( M grad( df_chem/dc - kappa lap c ) ) (Cahn-Hilliard);
* c_alpha = 0.3, c_beta = 0.7, rho_s = 5, kappa = 2, M = 5, epsilon = 0.01, c0 = 0.5
  ("Parameter values");
* (a) square 200 x 200, periodic; (b) the same square, no flux ("Domain geometries and boundary
  conditions"); the same initial condition for both, so that under periodic conditions it is
  discontinuous across the boundary;
* c(x, y) = c0 + epsilon [cos(0.105 x) cos(0.11 y) + (cos(0.13 x) cos(0.087 y))^2
  + cos(0.025 x - 0.15 y) cos(0.07 x - 0.02 y)] ("Initial conditions for (a), (b) and (c)");
* upload: the total free energy at each time step in `free_energy_1a.csv` (`free_energy_1b.csv`),
  columns `time,free_energy`, no spaces; run "to equilibrium"; fields (optional) at t = 1e3, 1e4,
  1e5, 1e6 ("Submission Guidelines"). Quantities are dimensionless.

The uploads of other codes live, one CSV per upload (`<variant>_<upload-name>.csv`, header
`time,free_energy`, at most ~300 rows on a log-time grid), in the directory `uploads_dir()` finds;
docs/pfhub/SOURCES.md says where each came from.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STATEMENT = "https://pages.nist.gov/pfhub/benchmarks/benchmark1.ipynb"
VARIANTS = ("1a", "1b")


@dataclass(frozen=True)
class Benchmark1:
    """Constants of PFHub benchmark 1, revision 1 ("Parameter values", "Domain geometries")."""
    rho_s: float = 5.0       # height of the double well
    c_alpha: float = 0.3     # minimum (alpha phase)
    c_beta: float = 0.7      # minimum (beta phase)
    kappa: float = 2.0       # gradient energy coefficient
    M: float = 5.0           # mobility
    c0: float = 0.5          # mean of the initial condition
    epsilon: float = 0.01    # amplitude of the initial perturbation
    L: float = 200.0         # side of the square domain of (a) and (b)

    def as_dict(self) -> dict:
        return asdict(self)


PARAMS = Benchmark1()

#: boundary conditions of the two square variants ("Domain geometries and boundary conditions")
BOUNDARY = {"1a": "periodic", "1b": "no-flux"}

#: stored uploads whose runs did not solve the stated problem, left out of spread() by default
#: (docs/pfhub/SOURCES.md): the MMSP Travis-CI runs used the code at a commit with M = 2
NOT_TO_SPEC = {
    "mmsp_1a_travis": "mobility M = 2 in the code at the uploaded commit (statement: M = 5)",
    "mmsp_1b_travis": "mobility M = 2 in the code at the uploaded commit (statement: M = 5)",
}


def initial_c(x, y, c0: float = PARAMS.c0, epsilon: float = PARAMS.epsilon):
    """The initial condition of (a), (b) and (c), vectorised over arrays x, y (any broadcastable
    shapes): c0 + epsilon [cos(0.105x)cos(0.11y) + (cos(0.13x)cos(0.087y))^2
    + cos(0.025x - 0.15y)cos(0.07x - 0.02y)]."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return c0 + epsilon * (np.cos(0.105 * x) * np.cos(0.11 * y)
                           + (np.cos(0.13 * x) * np.cos(0.087 * y)) ** 2
                           + np.cos(0.025 * x - 0.15 * y) * np.cos(0.07 * x - 0.02 * y))


def f_chem(c, p: Benchmark1 = PARAMS):
    """Chemical free energy density rho_s (c - c_alpha)^2 (c_beta - c)^2."""
    c = np.asarray(c, dtype=float)
    return p.rho_s * (c - p.c_alpha) ** 2 * (p.c_beta - c) ** 2


def df_chem(c, p: Benchmark1 = PARAMS):
    """d f_chem / dc = 2 rho_s (c - c_alpha)(c_beta - c)(c_alpha + c_beta - 2c)."""
    c = np.asarray(c, dtype=float)
    return 2.0 * p.rho_s * (c - p.c_alpha) * (p.c_beta - c) * (p.c_alpha + p.c_beta - 2.0 * c)


# ---------------------------------------------------------------------------------------------
# the uploads


def uploads_dir() -> Path:
    """Directory of the upload CSVs: $PFHUB_UPLOADS if set, else the first that exists of
    <repo>/docs/pfhub/uploads, <repo>/../shared/pfhub/uploads, <repo>/shared/pfhub/uploads
    (the last one is returned, existing or not, if none does)."""
    env = os.environ.get("PFHUB_UPLOADS")
    if env:
        return Path(env)
    candidates = [ROOT / "docs/pfhub/uploads", ROOT.parent / "shared/pfhub/uploads",
                  ROOT / "shared/pfhub/uploads"]
    for d in candidates:
        if d.is_dir() and any(d.glob("1?_*.csv")):
            return d
    return candidates[0]


def read_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """(t, F) of one `time,free_energy` file."""
    path = Path(path)
    header = path.open().readline().strip()
    if header != "time,free_energy":
        raise ValueError(f"{path}: header {header!r}, expected 'time,free_energy'")
    d = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return d[:, 0].copy(), d[:, 1].copy()


def uploads(variant: str, directory=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{upload name: (t, F)} of every `<variant>_<name>.csv` in `directory` (default
    uploads_dir()), sorted by name; empty if there are none."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, not {variant!r}")
    d = Path(directory) if directory is not None else uploads_dir()
    out = {}
    for f in sorted(d.glob(f"{variant}_*.csv")):
        out[f.stem[len(variant) + 1:]] = read_csv(f)
    return out


def at(t_query, t, F):
    """F interpolated at t_query, linearly in log10(t) between the recorded positive times; below
    the first positive time, linearly in t from a t = 0 sample if there is one. NaN outside the
    recorded range. Scalar in, scalar out."""
    t = np.asarray(t, dtype=float)
    F = np.asarray(F, dtype=float)
    q = np.asarray(t_query, dtype=float)
    out = np.full(q.shape, np.nan)
    pos = t > 0
    tp, Fp = t[pos], F[pos]
    if len(tp):
        inside = (q >= tp[0]) & (q <= tp[-1])
        out[inside] = np.interp(np.log10(q[inside]), np.log10(tp), Fp)
        if t[0] == 0.0:
            early = (q >= 0.0) & (q < tp[0])
            out[early] = np.interp(q[early], [0.0, tp[0]], [F[0], Fp[0]])
    elif len(t) and t[0] == 0.0:
        out[q == 0.0] = F[0]
    return float(out) if out.ndim == 0 else out


def spread(variant: str, times, directory=None, exclude=tuple(NOT_TO_SPEC)) -> dict[str, np.ndarray]:
    """Per time of `times`: min, max and median of F over the uploads whose record covers that
    time (at() not NaN), and how many (n), leaving out the uploads named in `exclude` (default:
    those of NOT_TO_SPEC). Keys: time, min, max, median, n."""
    times = np.atleast_1d(np.asarray(times, dtype=float))
    ups = {k: v for k, v in uploads(variant, directory).items() if k not in set(exclude)}
    vals = np.array([at(times, t, F) for t, F in ups.values()]).reshape(len(ups), len(times))
    n = np.sum(~np.isnan(vals), axis=0)
    res = {"time": times, "n": n}
    with np.errstate(all="ignore"):
        for key, fn in (("min", np.nanmin), ("max", np.nanmax), ("median", np.nanmedian)):
            col = np.full(len(times), np.nan)
            ok = n > 0
            if ok.any():
                col[ok] = fn(vals[:, ok], axis=0)
            res[key] = col
    return res


def plateau(t, F, rel: float = 1e-3) -> float:
    """The first recorded time t_i after which F varies by at most rel |F(t_i)| over the rest of
    the record: max F - min F over {t_j >= t_i} <= rel |F(t_i)|. NaN if only the last sample
    satisfies it (the record shows no plateau).

    The criterion is relative to the end of the record, so it finds the final flat stretch that
    was recorded, not necessarily equilibrium: benchmark-1 curves have long flat stretches between
    coarsening events (the statement asks to run "to equilibrium" without defining it)."""
    t = np.asarray(t, dtype=float)
    F = np.asarray(F, dtype=float)
    if len(t) < 2:
        return float("nan")
    hi = np.maximum.accumulate(F[::-1])[::-1]    # max over j >= i
    lo = np.minimum.accumulate(F[::-1])[::-1]    # min over j >= i
    ok = (hi - lo) <= rel * np.abs(F)
    # first i from which every later start also satisfies it (suffix of True)
    bad = np.flatnonzero(~ok)
    i = bad[-1] + 1 if len(bad) else 0
    if i >= len(t) - 1:
        return float("nan")
    return float(t[i])
