"""Scene loading and validation: every bad input is refused with a message naming the key."""
import tomllib

import pytest

from engine import scene
from engine.scene import SceneError


def test_builtin_scenes_are_valid():
    found = scene.available()
    assert scene.DEFAULT_SCENE in found
    for name, path in found.items():
        s = scene.load(str(path))
        assert s.name == name


def base():
    import tomllib
    return tomllib.loads(scene.available()["gas-liquid"].read_text())


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["mesh"].update(cels=10), "mesh.cels"),
    (lambda d: d["parameters"].update(Mr="fifty"), "parameters.Mr"),
    (lambda d: d["mesh"].update(cells=10.5), "mesh.cells"),
    (lambda d: d["mesh"].update(cells=0), "mesh.cells"),
    (lambda d: d["parameters"].update(Gamma1=-1e-4), "parameters.Gamma1"),
    (lambda d: d["parameters"].update(Mr=0.0), "parameters.Mr"),
    (lambda d: d["parameters"].pop("chi_gl"), "parameters.chi_gl"),
    (lambda d: d["parameters"].update(chi_gs=3.0), "parameters.chi_gs"),   # not in this model
    (lambda d: d["parameters"].update(kappa=3.0), "parameters.kappa"),     # not a paper name
    (lambda d: d["initial"].update(phi_g=0.0), "initial.phi_g"),
    (lambda d: d["initial"].update(phi_g=1.0), "initial.phi_g"),
    (lambda d: d["initial"].update(phi_g=0.995), "initial.phi_g"),        # + amplitude crosses 1
    (lambda d: d["time"].update(t_end=-1.0), "time.t_end"),
    (lambda d: d["time"].update(t0=0.5, t_end=0.1), "time.t_end"),
    (lambda d: d["solver"].update(ts_type="euler-forward"), "solver.ts_type"),
    (lambda d: d["mesh"].update(periodic=False), "mesh.periodic"),
    (lambda d: d.update(model="magic"), "model"),
    (lambda d: d.update(energy_terms=["mix", "interface", "sparkle"]), "energy_terms"),
    # known terms but not this model's (their parameters are not its parameters)
    (lambda d: d.update(energy_terms=["mix", "interface", "floor"]), "energy_terms"),
    (lambda d: d.update(energy_terms=["mix", "interface", "polynomial"]), "energy_terms"),
])
def test_bad_input_names_the_key(mutate, key):
    d = base()
    mutate(d)
    with pytest.raises(SceneError) as e:
        scene.validate(d)
    assert key in str(e.value)
    assert "\n" not in str(e.value)


def test_set_overrides_and_types():
    s = scene.load("gas-liquid", ["Mr=20", "mesh.cells=64", "solver.petsc.snes_monitor=true",
                                  "time.output_times=[0.1, 0.2]"])
    assert s.parameters["Mr"] == 20.0 and isinstance(s.parameters["Mr"], float)
    assert s.mesh["cells"] == 64
    assert s.solver["petsc"]["snes_monitor"] is True
    assert s.output_times() == [0.1, 0.2, s.time["t_end"]]
    with pytest.raises(SceneError, match="nosuchkey"):
        scene.load("gas-liquid", ["nosuchkey=1"])
    with pytest.raises(SceneError, match="expected key=value"):
        scene.load("gas-liquid", ["Mr"])


def test_output_times_log_and_linear():
    s = scene.load("gas-liquid", ["time.outputs=5", "time.first_output=1e-4", "time.t_end=1.0"])
    t = s.output_times()
    assert len(t) == 5 and abs(t[0] - 1e-4) < 1e-18 and abs(t[-1] - 1.0) < 1e-12
    s = scene.load("gas-liquid", ["time.outputs=4", "time.spacing='linear'", "time.t_end=1.0"])
    assert s.output_times() == [0.25, 0.5, 0.75, 1.0]


def test_output_every_is_an_arithmetic_window():
    # every 1e-5 from 5e-4 to 1e-3: 51 times, each equal to 5e-4 + i 1e-5 (computed by hand, no drift)
    s = scene.load("gas-liquid", ["time.t_end=1e-3", "time.output_every=1e-5", "time.output_from=5e-4"])
    t = s.output_times()
    assert len(t) == 51 and t[0] == 5e-4 and t[-1] == 1e-3
    assert max(abs(a - (5e-4 + i * 1e-5)) for i, a in enumerate(t)) < 1e-18
    # joined with time.output_times; from t0 (not written itself) when output_from is not set
    s = scene.load("gas-liquid", ["time.t_end=1.0", "time.output_every=0.25", "time.output_times=[0.1]"])
    assert s.output_times() == [0.1, 0.25, 0.5, 0.75, 1.0]
    # the window's last time 8e-5 + 40 x 2e-6 is 1.5999999999999999e-4 in floating point: one output
    # at t_end = 1.6e-4, not two (cavity-size study at D = 5); distinct times close together stay
    s = scene.load("gas-liquid", ["time.t_end=1.6e-4", "time.output_every=2e-6", "time.output_from=8e-5"])
    t = s.output_times()
    assert len(t) == 41 and t[-1] == 1.6e-4 and min(b - a for a, b in zip(t, t[1:])) > 1.9e-6
    s = scene.load("gas-liquid", ["time.t_end=1.0", "time.output_times=[0.5, 0.5000001]"])
    assert s.output_times() == [0.5, 0.5000001, 1.0]
    # a window that ends before t_end: time.output_until, its last output included
    s = scene.load("gas-liquid", ["time.t_end=1.0", "time.output_every=1e-5", "time.output_from=4e-4",
                                  "time.output_until=1e-3", "time.output_times=[0.5]"])
    t = s.output_times()
    assert len(t) == 63 and t[59] == 4e-4 + 59 * 1e-5 and t[60] == 4e-4 + 60 * 1e-5 and t[-2:] == [0.5, 1.0]
    s = scene.load("gas-liquid", ["time.t_end=1e-3", "time.output_every=1e-4", "time.output_until=5"])
    assert len(s.output_times()) == 10                   # past t_end: the window ends at t_end
    for bad, key in ((["time.output_from=0.5"], "time.output_from"),              # a start without an interval
                     (["time.output_until=0.5"], "time.output_until"),            # an end without an interval
                     (["time.t_end=1", "time.output_every=0.1", "time.output_from=0.5", "time.output_until=0.5"],
                      "time.output_until"),                                       # an end before the start
                     (["time.t_end=1", "time.output_every=1e-9"], "time.output_every"),   # 1e9 outputs
                     (["time.t_end=1", "time.output_every=0.1", "time.output_from=2"], "time.output_from"),
                     (["time.output_every=-1"], "time.output_every")):
        with pytest.raises(SceneError, match=key):
            scene.load("gas-liquid", bad)


def test_unknown_scene_lists_builtins():
    with pytest.raises(SceneError, match="gas-liquid"):
        scene.load("no-such-scene")


def test_presets_overlay_numerics_and_set_wins():
    """A preset overlays the scene's mesh/solver values; --set applies on top; physics never changes."""
    for name in scene.available():
        data = tomllib.loads(scene.available()[name].read_text())
        default = scene.load(name)
        for preset in data.get("presets", {}):
            s = scene.load(name, [f"preset={preset}"])
            assert s.preset == preset and s.parameters == default.parameters
            for section, values in data["presets"][preset].items():
                for key, value in values.items():
                    assert getattr(s, section)[key] == value
    fast = scene.load("cavity", ["preset=fast", "mesh.cells=640"])
    assert fast.mesh["cells"] == 640 and fast.solver["rtol"] == scene.load("cavity", ["preset=fast"]).solver["rtol"]
    assert scene.load("cavity", ["preset=default"]).mesh == scene.load("cavity").mesh


@pytest.mark.parametrize("presets, match", [
    ({"fast": {"parameters": {"D": 3.0}}}, "numerics only"),
    ({"fast": {"mesh": {"cels": 10}}}, "presets.fast.mesh.cels"),
    ({"default": {"mesh": {"cells": 10}}}, "presets.default"),
    ({"fast": {"mesh": {"cells": 0}}}, "mesh.cells"),
])
def test_bad_presets_are_refused(presets, match):
    d = base()
    d["presets"] = presets
    d["preset"] = "fast"
    with pytest.raises(SceneError, match=match):
        scene.apply_preset(d, d["preset"])
        scene.validate(d)


def test_unknown_preset_lists_the_scene_presets():
    with pytest.raises(SceneError, match="default, fast"):
        scene.load("cavity", ["preset=turbo"])


def test_a_scene_based_on_another(tmp_path):
    """based_on: the base scene's file, then this file's keys over it table by table; unset removes
    keys of the base. cavity-2d-local is cavity-2d with another model and without Lambda_d: every
    other resolved key equal, read from cavity-2d.toml itself (not through the loader)."""
    base = tomllib.loads((scene.RUN_DIR / "cavity-2d.toml").read_text())
    local = scene.load("cavity-2d-local").as_dict()
    assert local["model"] == "three-phase-poromechanics-local" and "Lambda_d" not in local["parameters"]
    for k, v in base["parameters"].items():
        if k not in ("Lambda_d", "lambda_lat"):          # lambda_lat: an expression, resolved
            assert local["parameters"][k] == v, k
    for section in ("mesh", "initial", "time", "solver", "checkpoint", "metrics"):
        for k, v in base[section].items():
            assert local[section][k] == v, (section, k)
    # a table key by key: one mesh key changed, the others kept; a chain of two
    (tmp_path / "a.toml").write_text('name = "a"\nmodel = "cahn-hilliard"\nbased_on = "pfhub-1a"\n'
                                     '[mesh]\ncells = [10, 10]\n[parameters]\nM = 2.5\n')
    (tmp_path / "b.toml").write_text('name = "b"\nmodel = "cahn-hilliard"\nbased_on = "a.toml"\n'   # beside it
                                     '[time]\nt_end = 3.0\n')
    pf = scene.load("pfhub-1a")
    b = scene.load(str(tmp_path / "b.toml"))
    assert b.name == "b" and b.mesh["cells"] == [10, 10] and b.mesh["domain"] == pf.mesh["domain"]
    assert b.parameters["M"] == 2.5 and b.parameters["kappa"] == pf.parameters["kappa"] and b.time["t_end"] == 3.0


@pytest.mark.parametrize("text, says", [
    ('name = "x"\nmodel = "cahn-hilliard"\nbased_on = "no-such-scene"\n', "unknown scene 'no-such-scene'"),
    ('name = "x"\nmodel = "cahn-hilliard"\nunset = ["parameters.M"]\n', "unset needs based_on"),
    ('name = "x"\nmodel = "cahn-hilliard"\nbased_on = "pfhub-1a"\nunset = ["parameters.nope"]\n', "unset 'parameters.nope'"),
    ('model = "cahn-hilliard"\nbased_on = "pfhub-1a"\n', "needs its own name"),
    ('name = "x"\nmodel = "cahn-hilliard"\nbased_on = "SELF"\n', "cycle"),
])
def test_based_on_errors(tmp_path, text, says):
    f = tmp_path / "x.toml"
    f.write_text(text.replace("SELF", str(f)))
    with pytest.raises(SceneError, match=says):
        scene.load(str(f))
