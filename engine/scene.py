"""Scenes: TOML files in run/, loaded and validated before anything is computed.

A scene names its model (which fields and energy terms it uses), the paper's
dimensionless parameters under the paper's names, the mesh, a seeded initial
condition, the time span and output times, and solver settings. Every error
names the key and the allowed range, and is raised before any output exists.
"""
from __future__ import annotations

import copy
import math
import warnings
import os
import tomllib
import ast
import operator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine import mesh as meshes
from forms.models import MODELS

RUN_DIR = Path(__file__).resolve().parent.parent / "run"
DEFAULT_SCENE = "cavity"
MAX_OUTPUTS = 100_000   # time.output_every: more outputs than this is a mistyped interval


class SceneError(ValueError):
    """Bad scene input: the message names the key and what is allowed."""


def _open(lo, hi):
    return lambda v: lo < v < hi, f"in ({lo}, {hi})"


def _ge(lo):
    return lambda v: v >= lo, f">= {lo}"


def _gt(lo):
    return lambda v: v > lo, f"> {lo}"


_ANY = (lambda v: math.isfinite(v), "a finite number")

#: the paper's dimensionless groups: name -> (allowed range, meaning)
PARAMETERS = {
    "phi0": (_open(0, 1), "relaxed porosity phi_0"),
    "phi_star": (_ANY, "initial precompression phi^* (phi = phi0 - |phi_star|)"),
    "S0": (_open(0, 1), "initial gas saturation"),
    "Theta": (_open(0, 1), "residual stiffness in g(d)"),
    "Mr": (_gt(0), "gas/liquid mobility ratio M_r"),
    "D": (_gt(0), "deformability E_mix/G"),
    "varsigma": (_ge(0), "bulk/shear modulus ratio K/G"),
    "chi_gl": (_ANY, "gas-liquid interaction chi_gl"),
    "chi_gs": (_ANY, "gas-solid interaction chi_gs"),
    "Gamma1": (_ge(0), "interfacial coefficient Gamma_1"),
    "Gamma2": (_ge(0), "interfacial coefficient Gamma_2"),
    "Gamma3": (_ge(0), "interfacial coefficient Gamma_3"),
    "kappa_c": (_gt(0), "cohesion kappa_c"),
    "Lambda_d": (_ge(0), "damage length Lambda_d = l_d^2/L^2"),
    "Q0": (_ANY, "imposed mixture flux Q_0"),
    # cavity-2d (not in the paper: its base state is 1D): the base state's lateral stretch
    "lambda_lat": (_gt(0), "lateral principal stretch of the compressed base state (1: uniaxial)"),
    "dilation_split": ((lambda v: v in (0, 1), "0 or 1"), "0: Tang's tension/compression split (the paper's); 1: its tensile "
                       "part weighted by the dilation (forms.energy.dilation_weight)"),
    "dilation_band": ((lambda v: 0 <= v <= 0.5, "in [0, 0.5]"), "width in c = lambda^2 above 1 over which the dilation weight's "
                      "log P takes in a principal value smoothly (forms.energy.band_correction; 0: exact)"),
    "eta_s": (_ge(0), "viscosity of the skeleton eta_s (Kelvin-Voigt: eta_s sym grad v_s in its stress; "
                      "0: the paper's)"),
    # cavity-2d/3d (not in the paper): the floor of the solid fraction in a cavity (forms.energy.psi_floor)
    "phi_s_floor": ((lambda v: 0 <= v < 1, "in [0, 1)"), "solid fraction below which the floor's barrier acts (0: none, the paper's)"),
    "floor_scale": (_ge(0), "energy scale of the floor's barrier, per unit volume in units of E_mix"),
    "tie_scale": (_ge(0), "energy scale of the tie of each cell's deformation to the porosity field "
                          "(forms.energy.psi_tie; 0: none, the paper's)"),
    # poromechanics: where the inflow Q0 enters the left face (not in the paper: its flow is 1D)
    "inlet_y": (_ANY, "centre y of the inlet on the left face"),
    "inlet_width": (_gt(0), "width of the inlet on the left face"),
    # PFHub benchmark 1 (cahn-hilliard model), the benchmark's own names
    "rho_s": (_gt(0), "height of the double well rho_s"),
    "c_alpha": (_ANY, "composition of the alpha phase c_alpha"),
    "c_beta": (_ANY, "composition of the beta phase c_beta"),
    "kappa": (_gt(0), "gradient energy coefficient kappa"),
    "M": (_gt(0), "mobility M"),
}

#: section -> key -> (type, default (None = required), check or None)
SCHEMA: dict[str, dict[str, tuple]] = {
    "": {"name": (str, None, None), "description": (str, "", None), "model": (str, None, None),
         "energy_terms": (list, [], None), "potentials": (str, "derived", None),
         "preset": (str, "default", None), "presets": (dict, {}, None)},
    "mesh": {"cells": ((int, list), 1000, None), "domain": (list, [0.0, 1.0], None),
             "degree": (int, 1, _open(0, 4)), "periodic": ((bool, list), True, None),
             "cell_type": (str, "auto", None), "file": (str, "", None)},
    "initial": {"phi_g": (float, 0.0, None), "c": (float, 0.5, None), "amplitude": (float, 0.01, _ge(0)),
                "spectrum": (str, "white", None), "grid": (int, 1000, _gt(1)),
                "modes": (int, 50, _gt(0)), "seed": (int, 1, _ge(0)),
                "wave": (list, [1], None), "phase": (float, 0.0, None), "axes": (list, [], None)},
    "time": {"t0": (float, 0.0, _ge(0)), "t_end": (float, None, None),
             "outputs": (int, 20, _gt(0)), "spacing": (str, "log", None),
             "first_output": (float, 1e-5, _gt(0)), "output_times": (list, [], None),
             "steady_tol": (float, 0.0, _ge(0)), "stop_when": (str, "", None),
             "stop_after": (float, 0.0, _ge(0)), "output_every": (float, 0.0, _ge(0)),
             "output_from": (float, 0.0, _ge(0)), "output_until": (float, 0.0, _ge(0))},
    "solver": {"ts_type": (str, "bdf", None), "order": (int, 2, _open(0, 7)),
               "rtol": (float, 1e-3, _gt(0)), "atol": (float, 1e-4, _gt(0)),
               "dt0": (float, 1e-7, _gt(0)), "dt_min": (float, 1e-14, _gt(0)),
               "crawl_ratio": (float, 1e-4, (lambda v: 0 <= v < 1, "in [0, 1) (0: no collapse guard)")),
               "dt_max": (float, 0.0, _ge(0)), "max_steps": (int, 1_000_000, _gt(0)),
               "linear": (str, "direct", None), "jacobian": (str, "fresh", None),
               "refresh_its": (int, 8, _gt(0)), "project_bounds": (bool, True, None),
               "newton_atol_ratio": (float, 1e-4, _gt(0)),
               "fail_cap": (float, 0.0, (lambda v: 0 <= v < 1, "in [0, 1) (0: off)")),
               "fail_cap_growth": (float, 1.2, (lambda v: v > 1, "greater than 1")),
               "pin_at": (list, [], None), "frame": (str, "pin", None),
               "petsc": (dict, {}, None)},
    "checkpoint": {"every_steps": (int, 500, _ge(0)), "every_seconds": (float, 300.0, _ge(0)),
                   "keep": (int, 2, _gt(0))},
    "metrics": {"threshold": (float, 0.5, _open(0, 1))},
}
_CHOICES = {("initial", "spectrum"): ("white", "modes", "mode", "pfhub1"),
            ("mesh", "cell_type"): ("auto", "interval", "triangle", "quadrilateral", "tetrahedron", "hexahedron"), ("time", "spacing"): ("log", "linear"),
            ("solver", "ts_type"): ("bdf", "beuler", "cn", "arkimex", "rosw"),
            ("solver", "linear"): ("direct", "fieldsplit"), ("solver", "jacobian"): ("fresh", "reuse-lu", "matrix-free", "modified-newton"),
            ("solver", "frame"): ("pin", "mean")}


@dataclass
class Scene:
    """A validated scene: plain data (sections as dicts) plus where it came from."""

    name: str
    model: str
    description: str
    energy_terms: list
    potentials: str
    parameters: dict
    mesh: dict
    initial: dict
    time: dict
    solver: dict
    checkpoint: dict
    metrics: dict
    source: str
    parameter_expressions: dict = field(default_factory=dict)
    preset: str = "default"
    presets: dict = field(default_factory=dict)
    boundary: dict = field(default_factory=dict)   # face -> {role: kind, value: number}, resolved

    def output_times(self) -> list[float]:
        return output_schedule(self.time)

    def as_dict(self) -> dict:
        return {"name": self.name, "model": self.model, "description": self.description,
                "energy_terms": self.energy_terms, "potentials": self.potentials, "parameters": self.parameters,
                "mesh": self.mesh, "initial": self.initial, "time": self.time,
                "solver": self.solver, "checkpoint": self.checkpoint, "metrics": self.metrics,
                "source": self.source, "parameter_expressions": self.parameter_expressions,
                "preset": self.preset, "presets": self.presets, "boundary": self.boundary}


#: The time.* keys that only say when a run writes its outputs (output_schedule reads them).
OUTPUT_KEYS = ("outputs", "spacing", "first_output", "output_times", "output_every", "output_from", "output_until")


def output_schedule(t: dict) -> list[float]:
    """The output times of a resolved time table: time.output_times joined with time.output_every's
    window, or else time.outputs spaced by time.spacing; t_end is always the last."""
    if t["output_times"] or t["output_every"]:   # times past t_end are dropped, t_end is always written
        times = sorted({float(x) for x in [*t["output_times"], *_every(t)] if x < t["t_end"]} | {t["t_end"]})
        # one output for times that differ by round-off only (8e-5 + 40 x 2e-6 = 1.5999999999999999e-4
        # beside t_end = 1.6e-4), the later one kept: t_end itself
        return [a for a, b in zip(times, times[1:]) if b - a > 1e-12 * abs(b)] + [t["t_end"]]
    n, t0, t1 = t["outputs"], t["t0"], t["t_end"]
    if t["spacing"] == "linear" or n == 1:
        return [t0 + (t1 - t0) * (i + 1) / n for i in range(n)]
    a = max(t["first_output"], t0 + 1e-300)
    if a >= t1:
        return [t1]
    return [a * (t1 / a) ** (i / (n - 1)) for i in range(n)]


def _every(t: dict) -> list[float]:
    """time.output_every: every that much from time.output_from (or t0) to time.output_until (or
    t_end), the times computed from the index (no accumulated round-off), t0 itself not written."""
    if not t["output_every"]:
        return []
    start, every = max(t["output_from"], t["t0"]), t["output_every"]
    n = math.floor((_until(t) - start) / every * (1 + 1e-12))
    return [start + i * every for i in range(n + 1) if start + i * every > t["t0"]]


def _until(t: dict) -> float:
    """The end of time.output_every's window: time.output_until, or t_end (0, or past t_end)."""
    u = t.get("output_until", 0.0)
    return min(u, t["t_end"]) if u else t["t_end"]


def same_outputs(a: dict, b: dict) -> bool:
    """Whether two resolved time tables write their outputs at the same times (to round-off: a
    window given as a list and the same window as time.output_every agree). Keys a stored table
    predates count as their defaults."""
    full = [{**{k: v[1] for k, v in SCHEMA["time"].items()}, **x} for x in (a, b)]
    ta, tb = (output_schedule(x) for x in full)
    return len(ta) == len(tb) and all(abs(x - y) <= 1e-12 * max(abs(x), abs(y)) for x, y in zip(ta, tb))


def available() -> dict[str, Path]:
    """Built-in scenes: name -> file."""
    return {p.stem: p for p in sorted(RUN_DIR.glob("*.toml"))}


def resolve_path(name_or_path: str | None) -> Path:
    """A built-in scene name or a path to a scene file (a regular, existing file)."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENE
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in str(name_or_path):
        if p.is_dir():
            raise SceneError(f"scene: {p} is a directory; give a scene file (.toml) or a built-in scene "
                             f"name ({', '.join(available())})")
        if not p.exists():
            raise SceneError(f"scene: scene file {p} does not exist")
        if not p.is_file():
            raise SceneError(f"scene: {p} is not a regular file; give a scene file (.toml)")
        return p
    scenes = available()
    if name_or_path not in scenes:
        raise SceneError(f"unknown scene '{name_or_path}'; built-in scenes: {', '.join(scenes)}")
    return scenes[name_or_path]


def parse_set(items: list[str]) -> list[tuple[str, Any]]:
    """--set key=value (key: 'section.key' or a parameter name); value parsed as TOML."""
    out = []
    for item in items or []:
        if "=" not in item:
            raise SceneError(f"--set {item!r}: expected key=value")
        key, raw = (s.strip() for s in item.split("=", 1))
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        out.append((key, value))
    return out


def _apply_set(data: dict, key: str, value):
    if key.startswith("boundary."):          # boundary.FACE.KEY
        parts = key.split(".")
        if len(parts) != 3:
            raise SceneError(f"--set {key}: expected boundary.FACE.KEY, e.g. boundary.top.load")
        data.setdefault("boundary", {}).setdefault(parts[1], {})[parts[2]] = value
        return
    if "." in key:
        section, sub = key.split(".", 1)
        if section not in SCHEMA and section != "parameters":
            raise SceneError(f"--set {key}: unknown section '{section}'")
        target = data.setdefault(section, {})
        if section == "solver" and sub.startswith("petsc."):
            target.setdefault("petsc", {})[sub[len("petsc."):]] = value
            return
        target[sub] = value
    elif key in PARAMETERS:
        data.setdefault("parameters", {})[key] = value
    elif key in SCHEMA[""]:
        data[key] = value
    else:
        raise SceneError(f"--set {key}: unknown key (use section.key, e.g. mesh.cells, "
                         f"or a parameter name: {', '.join(PARAMETERS)})")


def _finite_or_raise(where: str, value) -> None:
    """Every float of a scene is finite: no key accepts inf or nan (lists: every element)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise SceneError(f"{where}: {value!r} is not allowed: must be a finite number")
    if isinstance(value, list):
        for i, x in enumerate(value):
            _finite_or_raise(f"{where}[{i}]", x)


def _coerce(where: str, typ, value):
    if isinstance(typ, tuple):   # one of several types (e.g. an int or a list of ints)
        if any(isinstance(value, t) and not (t is int and isinstance(value, bool)) for t in typ):
            return value
        raise SceneError(f"{where}: expected {' or '.join(t.__name__ for t in typ)}, got "
                         f"{type(value).__name__} ({value!r})")
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        try:
            value = float(value)
        except OverflowError:
            raise SceneError(f"{where}: {value} is too large: must be a finite number") from None
    if typ is float and isinstance(value, float) or isinstance(value, typ) and not (
            typ is int and isinstance(value, bool)):
        _finite_or_raise(where, value)
        return value
    raise SceneError(f"{where}: expected {typ.__name__}, got {type(value).__name__} ({value!r})")


def _check(where, check, value):
    if check is not None:
        ok, allowed = check
        if not ok(value):
            raise SceneError(f"{where} = {value!r} is out of range: must be {allowed}")


_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.")


def _check_name(name: str) -> None:
    """The scene name is the default output directory output/<name>: a plain name only."""
    if not name or name in (".", "..") or len(name) > 100 or not set(name) <= _NAME_CHARS:
        raise SceneError(f"name: {name!r} is not a plain name: must be 1 to 100 letters, digits, '-', '_' "
                         "or '.' (no path separators), not '.' or '..'")


#: what a preset may change: numerics, never physics
PRESET_SECTIONS = ("mesh", "solver")


def _check_presets(presets) -> None:
    if not isinstance(presets, dict):
        raise SceneError("[presets] must be a table of named presets, e.g. [presets.fast]")
    for name, table in presets.items():
        if name == "default":
            raise SceneError("presets.default: 'default' is the scene's own values and cannot be redefined")
        if not isinstance(table, dict):
            raise SceneError(f"presets.{name} must be a table")
        for section, values in table.items():
            if section not in PRESET_SECTIONS or not isinstance(values, dict):
                raise SceneError(f"presets.{name}.{section}: a preset sets numerics only, in tables "
                                 f"{', '.join(PRESET_SECTIONS)}")
            for key in values:
                if key not in SCHEMA[section]:
                    raise SceneError(f"presets.{name}.{section}.{key}: unknown key (allowed: "
                                     f"{', '.join(SCHEMA[section])})")


def apply_preset(data: dict, name: str) -> None:
    """Overlay preset `name` of the scene data on its mesh/solver tables ('default': nothing)."""
    presets = data.get("presets", {})
    _check_presets(presets)
    if name == "default":
        return
    if name not in presets:
        raise SceneError(f"preset = {name!r}: scene '{data.get('name', '?')}' defines "
                         f"{', '.join(['default', *presets])}")
    for section, values in presets[name].items():
        target = data.setdefault(section, {})
        for key, value in values.items():
            if key == "petsc":
                target.setdefault("petsc", {}).update(value)
            else:
                target[key] = value


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise SceneError(f"scene: {path} is not a text (UTF-8) file; give a scene file (.toml)") from None
    except OSError as e:
        raise SceneError(f"scene: cannot read {path}: {e.strerror}") from None


def _merge(base: dict, top: dict) -> dict:
    """top's keys over base's, tables key by key (recursively)."""
    out = copy.deepcopy(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _inherit(data: dict, path: Path, chain: tuple = ()) -> dict:
    """A scene file may start from another: `based_on = "NAME"` (a built-in scene, or a path
    relative to this file) takes that scene's file (its own based_on resolved first), then this
    file's keys over it, tables key by key; `unset = ["section.key", ...]` then removes keys of
    the base this scene does not use (e.g. a parameter its model does not have). The result is
    an ordinary scene."""
    base_name, unset = data.pop("based_on", None), data.pop("unset", [])
    if base_name is None:
        if unset:
            raise SceneError(f"{path}: unset needs based_on (the scene whose keys it removes)")
        return data
    if not isinstance(base_name, str) or not isinstance(unset, list) or not all(isinstance(u, str) for u in unset):
        raise SceneError(f"{path}: based_on is a scene name or path, unset a list of 'section.key' strings")
    if "name" not in data:
        raise SceneError(f"{path}: a scene based on '{base_name}' needs its own name")
    if (base_name.endswith(".toml") or "/" in base_name) and not Path(base_name).is_absolute():
        base_name = str(path.parent / base_name)          # a path: relative to this file
    base_path = resolve_path(base_name)
    here = chain + (path.resolve(),)
    if base_path.resolve() in here:
        raise SceneError(f"{path}: based_on makes a cycle: {' -> '.join(str(p) for p in here + (base_path.resolve(),))}")
    merged = _merge(_inherit(_read_toml(base_path), base_path, here), data)
    for key in unset:
        section, _, name = key.rpartition(".")
        table = merged.get(section) if section else merged
        if not isinstance(table, dict) or name not in table:
            raise SceneError(f"{path}: unset '{key}': the scene it is based on ('{base_name}') has no such key")
        del table[name]
    return merged


def load(name_or_path: str | None = None, overrides: list[str] | None = None) -> Scene:
    """Scene file (after the scene it is based_on, if any), then its preset (the file's `preset`
    key or --set preset=NAME), then --set."""
    path = resolve_path(name_or_path)
    data = _inherit(_read_toml(path), path)
    sets = parse_set(overrides or [])
    for key, value in sets:
        if key == "preset":
            data["preset"] = value
    if not isinstance(data.get("preset", "default"), str):
        raise SceneError(f"preset = {data['preset']!r}: expected a preset name")
    apply_preset(data, data.get("preset", "default"))
    for key, value in sets:
        if key != "preset":
            _apply_set(data, key, value)
    sc = validate(data, source=str(path))
    check_memory(sc)
    return sc


#: Memory of a run: BASE_BYTES + BYTES_PER_NONZERO x the nonzeros of its Jacobian (nonzeros(scene)),
#: the matrix and what its factorisation holds. Fitted to the peak RSS of 1-rank 1D cavity runs
#: (three-phase: 5 fields, P1, PETSc LU, 15 nonzeros per row): 1e3 cells: 154 MiB; 1e5: 936 MiB;
#: 1e6: 7.75 GiB; slope 1630 bytes per unknown, 109 per nonzero; intercept (the interpreter,
#: dolfinx, PETSc, the JIT-compiled forms) 158 MiB. Against other measured runs (1 rank; tested in
#: tests/test_validation.py): cavity-2d 8 x 8 to 32 x 32 (MUMPS) 1.06-1.12 times the peak, 64 x 64 0.95, 48 x 48
#: 1.02-1.37; cavity-3d 0.56-0.67 (the 3D factorisation fills more); pfhub-1a (fieldsplit) 0.39-0.63.
BYTES_PER_NONZERO = 1630 / 15
BASE_BYTES = 158 * 2 ** 20


def _field_counts(scene) -> list[tuple[int, int]]:
    """(unknowns, stencil) per field: its nodes (per direction cells x its degree, + 1 where not
    periodic) x components, and the nodes a node of it reaches, (2 degree + 1)^dim; then the
    frame of the means' multipliers (their dense rows are left out of the stencils)."""
    model = MODELS[scene.model]
    dims = meshes.cells(scene.mesh)     # an int is the number of cells in every direction
    per = meshes.periodic(scene.mesh)
    per = per if len(per) == len(dims) else [per[0]] * len(dims)
    out = []
    for name in model.fields:
        degree = int(scene.mesh["degree"]) + model.elements.get(name, ("scalar", 0))[1]
        nodes = 1
        for c, p in zip(dims, per):
            nodes *= c * degree + (0 if p else 1)
        out.append((nodes * model.components(name, len(dims)), (2 * degree + 1) ** len(dims)))
    # solver.frame = "mean": one multiplier per component of each held mean (engine.problem.frame_terms)
    out += [(model.components(name, len(dims)), 0)
            for name in model.held_means(scene.solver.get("frame", "pin"), per)]
    return out


def unknowns(scene) -> int:
    """Number of unknowns: per field its nodes on the mesh (mesh.cells per direction, the field's
    degree: mesh.degree + the model's offset) x its components, summed."""
    return sum(n for n, _ in _field_counts(scene))


def nonzeros(scene) -> int:
    """The Jacobian's nonzeros as if every unknown reached a vertex's stencil of every field's
    components (every field coupled to every other): an upper bound, 1.67 times the assembled
    count on the 8 x 8 cavity-2d box, 2.1 times on 6 x 4 compaction-2d."""
    counts = _field_counts(scene)
    dim = len(meshes.cells(scene.mesh))
    row = sum(st * MODELS[scene.model].components(f, dim)
              for f, (_, st) in zip(MODELS[scene.model].fields, counts))
    return sum(n for n, _ in counts) * row


def _memory_terms(scene) -> dict:
    """Estimated bytes by the key that causes them: {key: (bytes, how)}."""
    init, n, nz = scene.initial, unknowns(scene), nonzeros(scene)
    terms = {"mesh.cells": (int(BYTES_PER_NONZERO * nz),
                            f"{n:,} unknowns, {nz:,} Jacobian nonzeros x {BYTES_PER_NONZERO:.0f} bytes")}
    if init["spectrum"] == "white":   # the perturbation on its grid: a few float arrays
        n_axes = len(init["axes"] or range(meshes.dim(scene.mesh)))
        terms["initial.grid"] = (64 * init["grid"] ** n_axes, f"initial.grid = {init['grid']:,} points per direction")
    else:                             # the modes sampled on 20001 points (engine/initial.py)
        terms["initial.modes"] = (3 * 8 * 20001 * init["modes"], f"initial.modes = {init['modes']:,}")
    terms["time.outputs"] = (64 * scene.time["outputs"], f"time.outputs = {scene.time['outputs']:,}")
    return terms


def estimate_memory(scene) -> int:
    """Estimated peak memory of a run of the scene in bytes (all ranks together):
    BASE_BYTES + BYTES_PER_NONZERO x nonzeros(scene) + the initial perturbation and output times."""
    return BASE_BYTES + sum(b for b, _ in _memory_terms(scene).values())


def available_memory() -> int:
    """Memory this machine can give a new process now: MemAvailable of /proc/meminfo, else
    the free (else all) physical pages."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    for pages in ("SC_AVPHYS_PAGES", "SC_PHYS_PAGES"):
        try:
            return os.sysconf(pages) * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError):
            continue
    return 2 ** 62


def _gib(n: int) -> str:
    return f"{n / 2 ** 30:.3g} GiB" if n < 2 ** 40 else f"{n / 2 ** 40:.3g} TiB"


def check_memory(scene) -> None:
    """Refuse a scene whose estimated memory exceeds what the machine has available."""
    est, avail = estimate_memory(scene), available_memory()
    if est > avail:
        key, (_, how) = max(_memory_terms(scene).items(), key=lambda kv: kv[1][0])
        raise SceneError(f"{key}: the run needs an estimated {_gib(est)} ({how}), more than the "
                         f"{_gib(avail)} available on this machine: use a smaller value")


def validate(data: dict, source: str = "<dict>") -> Scene:
    data = copy.deepcopy(data)
    out: dict[str, Any] = {}
    sections = set(SCHEMA) - {""} | {"parameters", "boundary"}
    for key in data:
        if key not in SCHEMA[""] and key not in sections:
            raise SceneError(f"unknown key '{key}' (allowed: {', '.join(sorted(set(SCHEMA['']) | sections))})")
    for key, (typ, default, check) in SCHEMA[""].items():
        if key not in data:
            if default is None:
                raise SceneError(f"missing required key '{key}'")
            out[key] = copy.deepcopy(default)
        else:
            out[key] = _coerce(key, typ, data[key])
    _check_name(out["name"])
    _check_presets(out["presets"])
    if out["preset"] != "default" and out["preset"] not in out["presets"]:
        raise SceneError(f"preset = {out['preset']!r}: this scene defines {', '.join(['default', *out['presets']])}")
    if out["model"] not in MODELS:
        raise SceneError(f"model = {out['model']!r}: unknown model; known: {', '.join(MODELS)}")
    model = MODELS[out["model"]]
    if out["potentials"] not in model.potentials:
        raise SceneError(f"potentials = {out['potentials']!r}: model '{model.name}' offers "
                         f"{', '.join(repr(x) for x in model.potentials)}")

    for section, spec in SCHEMA.items():
        if not section:
            continue
        given = data.get(section, {})
        if not isinstance(given, dict):
            raise SceneError(f"[{section}] must be a table")
        for key in given:
            if key not in spec:
                raise SceneError(f"unknown key '{section}.{key}' (allowed: {', '.join(spec)})")
        sec = {}
        for key, (typ, default, check) in spec.items():
            where = f"{section}.{key}"
            if key in given:
                value = _coerce(where, typ, given[key])
            elif default is None:
                raise SceneError(f"missing required key '{where}'")
            else:
                value = copy.deepcopy(default)
            _check(where, check, value)
            if (section, key) in _CHOICES and value not in _CHOICES[(section, key)]:
                raise SceneError(f"{where} = {value!r}: must be one of {', '.join(_CHOICES[(section, key)])}")
            sec[key] = value
        out[section] = sec

    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise SceneError("[parameters] must be a table")
    for key in params:
        if key not in PARAMETERS:
            raise SceneError(f"unknown parameter 'parameters.{key}' (the paper's names: {', '.join(PARAMETERS)})")
        if key not in model.parameters:
            raise SceneError(f"parameters.{key} is not used by model '{model.name}' "
                             f"(it uses: {', '.join(model.parameters)})")
    resolved, expressions = {}, {}
    for key in model.parameters:
        where = f"parameters.{key}"
        if key not in params:
            raise SceneError(f"missing required parameter '{where}' ({PARAMETERS[key][1]})")
        if isinstance(params[key], str):
            expressions[key] = params[key]
        else:
            resolved[key] = _coerce(where, float, params[key])
    resolved.update(_evaluate_all(expressions, resolved))   # e.g. Lambda_d = "0.1 * Gamma2"
    for key in model.parameters:
        _check(f"parameters.{key}", PARAMETERS[key][0], resolved[key])
    out["parameters"] = {k: resolved[k] for k in model.parameters}
    out["parameter_expressions"] = expressions

    terms = out["energy_terms"] or list(model.terms)
    from forms.energy import TERMS
    for t in terms:
        if t not in TERMS:
            raise SceneError(f"energy_terms: unknown term {t!r}; known: {', '.join(TERMS)}")
        if t not in model.terms:     # its parameters are not the model's (a KeyError in the forms)
            raise SceneError(f"energy_terms: {t!r} is not a term of model {model.name} "
                             f"(its terms: {', '.join(model.terms)})")
    out["energy_terms"] = terms

    _check_cross(out, model)
    out["boundary"] = _check_boundary(data.get("boundary", {}), model, out["mesh"], out["parameters"])
    return Scene(source=source, **out)


def _check_boundary(given, model, mesh: dict, p: dict) -> dict:
    """The [boundary] table resolved against the model's choices: every non-periodic face of the
    mesh gets each role's kind (the scene's or the model's default) and its values.

        [boundary.top]
        skeleton = "plate"   # the model's kinds, e.g. fixed / rollers / free / plate
        liquid = "sealed"    # e.g. sealed / drained / inflow
        load = 1e-4          # a value of the model's (boundary_values)
    """
    if not isinstance(given, dict):
        raise SceneError("[boundary] must be a table of faces, e.g. [boundary.top]")
    if given and not model.boundary_kinds:
        raise SceneError(f"[boundary]: model '{model.name}' has no boundary conditions to choose")
    if not model.boundary_kinds:
        return {}
    d, flags = meshes.dim(mesh), meshes.periodic(mesh)
    faces = [f for f, (a, _) in meshes.FACES.items() if a < d and not flags[a]]
    for face, table in given.items():
        if face not in meshes.FACES or meshes.FACES[face][0] >= d:
            raise SceneError(f"boundary.{face}: not a face of a {d}D box (faces: "
                             f"{', '.join(f for f, (a, _) in meshes.FACES.items() if a < d)})")
        if face not in faces:
            raise SceneError(f"boundary.{face}: the mesh is periodic in that direction (it has no such face)")
        if not isinstance(table, dict):
            raise SceneError(f"boundary.{face} must be a table, e.g. {{ skeleton = \"rollers\" }}")
        for key in table:
            if key not in model.boundary_kinds and key not in model.boundary_values:
                raise SceneError(f"unknown key 'boundary.{face}.{key}' (allowed: "
                                 f"{', '.join([*model.boundary_kinds, *model.boundary_values])})")
    out = {}
    for face in faces:
        table = given.get(face, {})
        default = model.boundary_defaults.get(face, model.boundary_defaults.get("*", {}))
        res = {}
        for role, kinds in model.boundary_kinds.items():
            kind = table.get(role, default.get(role))
            if kind not in kinds:
                raise SceneError(f"boundary.{face}.{role} = {kind!r}: must be one of {', '.join(kinds)}")
            res[role] = kind
        for key, (dflt, check, _) in model.boundary_values.items():
            value = _coerce(f"boundary.{face}.{key}", float, table.get(key, dflt))
            _check(f"boundary.{face}.{key}", check, value)
            res[key] = value
        out[face] = res
    if model.boundary_check is not None:
        problem = model.boundary_check(out, d, flags, p)
        if problem:
            raise SceneError(f"[boundary]: {problem}")
    return out


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
        ast.Pow: operator.pow, ast.USub: operator.neg, ast.UAdd: operator.pos}

#: bounds of a parameter expression: its length, its number of syntax nodes, |exponent| of **
EXPR_MAX_CHARS, EXPR_MAX_NODES, EXPR_MAX_EXPONENT = 200, 100, 100


def _parse_expression(where: str, text: str) -> ast.Expression:
    if len(text) > EXPR_MAX_CHARS:
        raise SceneError(f"{where}: the expression is too long ({len(text)} characters): at most {EXPR_MAX_CHARS}")
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise SceneError(f"{where}: {text!r} is not a number or an arithmetic expression") from None
    if sum(1 for _ in ast.walk(tree)) > EXPR_MAX_NODES:
        raise SceneError(f"{where}: {text!r}: the expression is too large: at most {EXPR_MAX_NODES} "
                         "numbers, names and operators")
    return tree


def _evaluate(where: str, text: str, values: dict, tree: ast.Expression | None = None) -> float:
    """A parameter given as arithmetic of other (numeric) parameters: "0.1 * Gamma2".
    Numbers (not booleans), parameter names, + - * / and ** with |exponent| <= EXPR_MAX_EXPONENT;
    every intermediate value must be a finite real number."""
    def bad(what):
        return SceneError(f"{where}: {text!r}: {what}")

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, bool):
            raise bad(f"{node.value} is not a number (booleans are not allowed)")
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            try:
                r = float(node.value)
            except OverflowError:
                raise bad("a number is too large: every value must be finite") from None
        elif isinstance(node, ast.Name):
            if node.id not in values:
                raise bad(f"'{node.id}' is not a numeric parameter of this scene")
            r = values[node.id]
        elif isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            a, b = ev(node.left), ev(node.right)
            if isinstance(node.op, ast.Pow) and abs(b) > EXPR_MAX_EXPONENT:
                raise bad(f"exponent {b:g} is out of range: |exponent| must be <= {EXPR_MAX_EXPONENT}")
            try:
                r = _OPS[type(node.op)](a, b)
            except ZeroDivisionError:
                raise bad("division by zero") from None
            except OverflowError:
                raise bad("the value overflows: every value must be finite") from None
        elif isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
            r = _OPS[type(node.op)](ev(node.operand))
        else:
            raise bad("only numbers, parameter names and + - * / ** are allowed")
        if isinstance(r, complex):
            raise bad("not a real number (a negative number to a fractional power)")
        if not math.isfinite(r):
            raise bad("the value overflows: every value must be finite")
        return r
    return float(ev(tree if tree is not None else _parse_expression(where, text)))


def _evaluate_all(expressions: dict, values: dict) -> dict:
    """Evaluate parameters given as expressions {key: text}, which may refer to numeric
    parameters (values) and to each other, in dependency order; a cycle is an error naming its keys."""
    trees = {k: _parse_expression(f"parameters.{k}", t) for k, t in expressions.items()}
    deps = {k: sorted({n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id in expressions})
            for k, tree in trees.items()}
    out = {}
    state: dict[str, int] = {}   # 1: on the current path, 2: evaluated

    def visit(k, path):
        if state.get(k) == 2:
            return
        if state.get(k) == 1:
            cycle = path[path.index(k):] + [k]
            raise SceneError(f"parameters.{cycle[0]}: the expressions of "
                             f"{', '.join('parameters.' + c for c in cycle[:-1])} refer to each other in a "
                             f"cycle ({' -> '.join(cycle)}): they must resolve to numbers")
        state[k] = 1
        for d in deps[k]:
            visit(d, path + [k])
        out[k] = _evaluate(f"parameters.{k}", expressions[k], {**values, **out}, trees[k])
        state[k] = 2

    for k in expressions:
        visit(k, [])
    return out


#: Parameters added after runs were stored, with the value that reproduces the physics those runs
#: had without them: a checkpoint written before a model gained one restarts with this value.
NEUTRAL = {"lambda_lat": 1.0, "dilation_split": 0.0, "dilation_band": 0.0, "eta_s": 0.0, "phi_s_floor": 0.0, "floor_scale": 0.0, "tie_scale": 0.0}

#: parameters that choose between forms (branches taken when the forms are built): handed to the
#: forms as numbers, every other parameter as a dolfinx Constant (a Constant is always truthy)
SWITCHES = frozenset({"dilation_split", "dilation_band", "tie_scale"})


def upgrade_stored(stored: dict) -> list[str]:
    """Fill in, in place, the NEUTRAL parameters the stored scene's model now uses but the stored
    scene predates; returns their names (to be reported)."""
    model = MODELS.get(stored.get("model"))
    params = stored.setdefault("parameters", {})
    added = [k for k in (model.parameters if model else ()) if k not in params and k in NEUTRAL]
    for k in added:
        params[k] = NEUTRAL[k]
    return added


def from_resolved(data: dict) -> dict:
    """Scene input from a resolved scene (Scene.as_dict(), as stored in checkpoints):
    parameters given as expressions become expressions again, so --set still propagates."""
    data = copy.deepcopy(data)
    data.pop("source", None)
    data.setdefault("parameters", {}).update(data.pop("parameter_expressions", {}) or {})
    return data


#: What a restart continues unchanged: the physics and the mesh the checkpoint holds, and what
#: the records of the run mean (its initial condition, the metric threshold, its name). A restart
#: that changes one of these is refused (start a new run instead).
RESTART_FIXED = ("name", "description", "model", "potentials", "energy_terms", "parameters",
                 "parameter_expressions", "mesh", "initial", "metrics", "boundary")
#: The numerics a restart may change (time span and output times, solver settings and PETSc
#: options, checkpoint cadence); each restart's changes are recorded in summary.json "segments".
RESTART_FREE = ("time", "solver", "checkpoint")


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def restart_changes(old: dict, new: dict) -> tuple[dict, dict]:
    """(fixed, free): the values that differ between two resolved scenes (Scene.as_dict(), e.g. the
    checkpoint's and the restart's), {"section.key": [old, new]}, in RESTART_FIXED and RESTART_FREE."""
    import json
    a, b = (_flat(json.loads(json.dumps({k: d.get(k) for k in RESTART_FIXED + RESTART_FREE})))
            for d in (old, new))
    diff = {k: [a.get(k), b.get(k)] for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}
    fixed = {k: v for k, v in diff.items() if k.split(".")[0] in RESTART_FIXED}
    return fixed, {k: v for k, v in diff.items() if k not in fixed}


def stored_default(key: str):
    """The value of `key` (section.name, as restart_changes names it) in a scene stored before the
    key existed: the schema's default, or a neutral parameter's value (upgrade_stored); a
    sentinel equal to nothing if there is none."""
    section, _, name = key.rpartition(".")
    if section == "parameters":
        return NEUTRAL.get(name, object())
    return SCHEMA.get(section, {}).get(name, (None, object()))[1]


def _check_cross(s: dict, model) -> None:
    mesh, time, init, p = s["mesh"], s["time"], s["initial"], s["parameters"]
    if s["solver"]["linear"] == "fieldsplit" and not model.splits:
        raise SceneError(f"solver.linear = 'fieldsplit': model '{model.name}' has no block split")
    _check_mesh(mesh, model)
    _check_pin(s["solver"]["pin_at"], mesh, model)
    if s["solver"]["frame"] == "mean" and s["solver"]["pin_at"]:
        raise SceneError(f"solver.pin_at = {s['solver']['pin_at']!r} with solver.frame = 'mean': the mean frame "
                         "pins no node (set one of them)")
    if s["solver"]["linear"] == "fieldsplit" and model.held_means(s["solver"]["frame"], meshes.periodic(mesh)):
        raise SceneError("solver.frame = 'mean' with solver.linear = 'fieldsplit': the mean's multiplier is a "
                         "dense row and column, which the blocks' AMG cannot take (use solver.frame = 'pin')")
    if mesh["degree"] < model.consistent_degree:
        warnings.warn(f"mesh.degree = {mesh['degree']}: model '{model.name}' is not consistent below degree "
                      f"{model.consistent_degree} (its fourth-order term misses the boundary layers by an error "
                      "that refinement does not remove; docs/model.md)", stacklevel=2)
    if s["solver"]["jacobian"] == "modified-newton" and min(s["solver"]["rtol"], s["solver"]["atol"]) < 1e-6:
        warnings.warn(f"solver.jacobian = 'modified-newton' at solver.rtol/atol = {s['solver']['rtol']:g}/"
                      f"{s['solver']['atol']:g}: its linear contraction stops Newton just inside its tolerance, "
                      "and below 1e-6 the time adaptor can reject every step (measured: the cavity scene on 4000 "
                      "cells at 1e-7 stops at t = 0); solver.jacobian = 'fresh' is the robust choice there",
                      stacklevel=2)
    if not time["t_end"] > time["t0"]:
        raise SceneError(f"time.t_end = {time['t_end']!r}: the time span ends before it starts "
                         f"(must be > time.t0 = {time['t0']})")
    if time["stop_after"] and not time["stop_when"]:
        raise SceneError("time.stop_after: a delay after time.stop_when's event, but time.stop_when is not set")
    if time["stop_when"] and time["stop_when"] not in model.columns:
        raise SceneError(f"time.stop_when = {time['stop_when']!r}: not a metric of model '{model.name}' "
                         f"(the run stops at the first output where it is > 0; its metrics: "
                         f"{', '.join(model.columns) or 'none'})")
    for key, what in (("output_from", "start"), ("output_until", "end")):
        if time[key] and not time["output_every"]:
            raise SceneError(f"time.{key}: the {what} of time.output_every's outputs, but time.output_every is not set")
    if time["output_every"] and time["output_from"] >= time["t_end"]:
        raise SceneError(f"time.output_from = {time['output_from']!r}: no output of time.output_every before "
                         f"time.t_end = {time['t_end']!r}")
    if time["output_until"] and time["output_until"] <= max(time["output_from"], time["t0"]):
        raise SceneError(f"time.output_until = {time['output_until']!r}: the window of time.output_every ends "
                         f"before it starts (time.output_from = {time['output_from']!r}, t0 = {time['t0']!r})")
    if time["output_every"] and (_until(time) - max(time["output_from"], time["t0"])) / time["output_every"] > MAX_OUTPUTS:
        raise SceneError(f"time.output_every = {time['output_every']!r}: more than {MAX_OUTPUTS:,} outputs "
                         f"from {max(time['output_from'], time['t0'])!r} to {_until(time)!r}")
    for x in time["output_times"]:
        if not isinstance(x, (int, float)) or isinstance(x, bool) or not x > time["t0"]:
            raise SceneError(f"time.output_times: {x!r} is not a time after t0 = {time['t0']}")
    _check_initial(init, mesh)
    # the initial gas fraction must lie strictly inside (0, porosity)
    if "phi_g" not in model.fields:
        if init["phi_g"] != 0.0:
            raise SceneError(f"initial.phi_g: model '{model.name}' has no gas")
        return
    if "phi0" in p and abs(p.get("phi_star", 0.0)) >= p["phi0"]:
        raise SceneError(f"parameters.phi_star = {p['phi_star']}: |phi_star| must be < phi0 = {p['phi0']}")
    porosity = 1.0 if "phi0" not in p else p["phi0"] - abs(p.get("phi_star", 0.0))
    if "S0" in p:
        if init["phi_g"] != 0.0:
            raise SceneError("initial.phi_g: the initial gas fraction of this model is S0*phi0; set parameters.S0")
        mean, key = p["S0"] * p["phi0"], "parameters.S0"
    else:
        mean, key = init["phi_g"], "initial.phi_g"
    amp = init["amplitude"]
    if not 0 < mean - amp or not mean + amp < porosity:
        raise SceneError(f"{key} = {p.get('S0', mean)} with initial.amplitude = {amp}: the initial gas fraction "
                         f"must stay in (0, {porosity:g}) (the porosity), it spans "
                         f"[{mean - amp:g}, {mean + amp:g}]")


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_pin(at: list, mesh: dict, model) -> None:
    """solver.pin_at: a point strictly inside the box (the node nearest it holds the model's pinned
    fields: the frame), one coordinate per direction; only for a model that pins, on a box
    periodic in every direction (otherwise nothing is pinned)."""
    if not at:
        return
    dom = mesh["domain"]
    boxes = dom if isinstance(dom[0], list) else [dom]
    per = mesh["periodic"] if isinstance(mesh["periodic"], list) else [mesh["periodic"]] * len(boxes)
    if not model.pinned or not all(per) or mesh["file"]:
        raise SceneError(f"solver.pin_at = {at!r}: model '{model.name}' on this mesh pins nothing (a pin "
                         "fixes the frame of a model with pinned fields on a box periodic in every direction)")
    if len(at) != len(boxes) or not all(_number(x) for x in at):
        raise SceneError(f"solver.pin_at = {at!r}: must be {len(boxes)} numbers (a point of the box)")
    for x, (lo, hi) in zip(at, boxes):
        if not lo < x < hi:
            raise SceneError(f"solver.pin_at = {at!r}: {x!r} is not strictly inside [{lo}, {hi}] (a pin on a "
                             "periodic face is not allowed: engine.problem.pinned_conditions)")


def _check_mesh(mesh: dict, model) -> None:
    """mesh.domain [x0, x1] or [[x0, x1], ...]; mesh.cells an int or one per direction;
    mesh.periodic one flag or one per direction; the model's dimensions."""
    dom = mesh["domain"]
    if all(_number(x) for x in dom):
        boxes = [dom]
    elif all(isinstance(a, list) for a in dom) and 2 <= len(dom) <= 3:
        boxes = dom
    else:
        raise SceneError(f"mesh.domain = {dom!r}: must be [x0, x1] (1D) or [[x0, x1], [y0, y1](, [z0, z1])]")
    for b in boxes:
        if len(b) != 2 or not all(_number(x) for x in b) or not b[1] > b[0]:
            raise SceneError(f"mesh.domain = {dom!r}: each direction must be [lo, hi] with hi > lo (finite)")
    mesh["domain"] = [float(x) for x in dom] if boxes is not dom else [[float(a), float(b)] for a, b in dom]
    d = len(boxes)
    cells = mesh["cells"]
    if isinstance(cells, list):
        if len(cells) != d or not all(isinstance(c, int) and not isinstance(c, bool) and c > 0 for c in cells):
            raise SceneError(f"mesh.cells = {cells!r}: must be a positive int or {d} positive ints (one per direction)")
    elif not cells > 0:
        raise SceneError(f"mesh.cells = {cells!r} is out of range: must be > 0")
    per = mesh["periodic"]
    if isinstance(per, list) and (len(per) != d or not all(isinstance(p, bool) for p in per)):
        raise SceneError(f"mesh.periodic = {per!r}: must be true/false or {d} flags (one per direction)")
    ct = mesh["cell_type"]
    if ct != "auto" and ct not in meshes.CELL_TYPES[d]:
        raise SceneError(f"mesh.cell_type = {ct!r}: a {d}D mesh has cells {', '.join(meshes.CELL_TYPES[d])}")
    if mesh["file"]:
        if not Path(mesh["file"]).is_file():
            raise SceneError(f"mesh.file = {mesh['file']!r}: no such file")
    if not mesh["file"] and d not in model.dims:
        raise SceneError(f"mesh.domain: a {d}D domain, but model '{model.name}' is set in "
                         f"{' or '.join(f'{k}D' for k in model.dims)}")
    flags = meshes.periodic(mesh)
    if model.periodic_only and not all(flags):
        raise SceneError(f"mesh.periodic = {per!r}: model '{model.name}' is set on a periodic domain")


def _check_initial(init: dict, mesh: dict) -> None:
    d = meshes.dim(mesh)
    if init["spectrum"] == "mode" and (len(init["wave"]) != len(init["axes"] or range(d))
                                       or not all(isinstance(k, int) for k in init["wave"])):
        raise SceneError(f"initial.wave = {init['wave']!r}: one integer wave number per direction of "
                         f"initial.axes (all {d} directions if empty)")
    if not all(isinstance(a, int) and 0 <= a < d for a in init["axes"]):
        raise SceneError(f"initial.axes = {init['axes']!r}: directions 0..{d - 1}")
    if init["spectrum"] == "pfhub1" and d != 2:
        raise SceneError("initial.spectrum = 'pfhub1': the PFHub benchmark 1 initial condition is 2D")
