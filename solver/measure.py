"""Measure a finished run again: the model's metrics at every output time, from the fields it
wrote (fields*.h5) and its resolved scene (scene.json), with this tree's analysis code.

For a metric added or mended after a run: its summary's metrics are updated time by time (a
stored value this code gives the same to 1e-9 is kept as it was; one that comes out otherwise
is replaced and named; new keys are added), and the measurement is recorded in the summary
(`remeasured`: which code, when, what changed).
"""
from __future__ import annotations

import datetime
import json
import math
from pathlib import Path

import numpy as np

from analysis.snapshot import Snapshot
from engine import fields, records
from engine import mesh as meshes
from engine import scene as scenes
from forms.models import MODELS


class MeasureError(RuntimeError):
    pass


def snapshots(outdir: Path, names, sc):
    """(t, Snapshot) per output time of the run in outdir (its scene sc), from its fields*.h5: the
    nodes as written (nD: with the cells; 1D: sorted, a periodic interval's end point dropped, as
    the run's own snapshots are)."""
    data = {n: fields.read(outdir, n, with_cells=True) for n in names}
    times, x, _, cells = data[names[0]]
    for n, (t, *_rest) in data.items():
        if not np.array_equal(t, times):
            raise MeasureError(f"{outdir}: field {n} is written at other times than {names[0]}")
    box, per = [list(a) for a in meshes.axes(sc.mesh)], list(meshes.periodic(sc.mesh))
    one = x.ndim == 1
    keep = slice(0, x.size - 1 if one and per[0] else None)
    xs, cells = (x[keep, None], None) if one else (x, cells)
    for k, t in enumerate(times):
        yield float(t), Snapshot(x=xs, values={n: d[2][k][keep] for n, d in data.items()}, cells=cells,
                                 domain=box, periodic=per)


def load_scene(outdir: Path):
    path = Path(outdir) / "scene.json"
    if not path.is_file():
        raise MeasureError(f"{outdir}: no scene.json (not a run's output directory)")
    stored = json.loads(path.read_text())
    scenes.upgrade_stored(stored)         # a scene written before a parameter existed: its neutral value
    return scenes.validate(scenes.from_resolved(stored), source=str(path))


def _same(a, b, rel: float = 1e-9) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y, rel) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return abs(a - b) <= rel * max(abs(a), abs(b), 1e-300)
    return a == b


def remeasure(outdir: Path, write: bool = True) -> dict:
    """The run's metrics again at each output time (see the module). Returns what changed: per
    key the number of output times whose value this code gives otherwise ("changed"), the keys it
    adds ("added"), the output times measured, and the recorded ones without a written field
    ("unmatched"). write: replace the summary's metrics and record `remeasured` in it."""
    outdir = Path(outdir)
    summary = records.read_summary(outdir)
    if summary is None:
        raise MeasureError(f"{outdir}: no summary.json (not a run's output directory)")
    model = MODELS[summary["model"]]
    sc = load_scene(outdir)
    names = fields.names(outdir)
    if not names:
        raise MeasureError(f"{outdir}: no fields written (fields*.h5)")
    new = {round(t, 14): {**model.metrics(snap, sc), "t": t} for t, snap in snapshots(outdir, names, sc)}
    old = summary.get("metrics") or []
    changed, added, unmatched, out = {}, set(), [], []
    for m in old:
        fresh = new.get(round(m["t"], 14))
        if fresh is None:
            unmatched.append(m["t"])
            out.append(m)
            continue
        for k, v in m.items():
            if k in fresh and not _same(v, fresh[k]):
                changed[k] = changed.get(k, 0) + 1
        added |= set(fresh) - set(m)
        out.append({**m, **{k: v for k, v in fresh.items() if k not in m or not _same(m[k], v)}})
    report = {"measured": len(new), "changed": changed, "added": sorted(added), "unmatched": unmatched}
    if write:
        summary["metrics"] = out
        summary.setdefault("remeasured", []).append(
            {**records.source_identity(), "at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
             **report})
        records.write_summary(outdir, summary)
    return report
