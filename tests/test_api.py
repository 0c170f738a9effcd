"""The Python API (`muscle_cli.api`, issue 16): the same bits as the CLI, in memory without
touching the disk, and configs validated once with one-line errors naming the field."""

from __future__ import annotations

import builtins
import io
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import fields

import numpy as np
import pytest
from conftest import ROOT, SAMPLE

TETS = 400   # a small cage of the sample biceps: ~20 s a run (the brachialis at 150 tets takes minutes)


def readme_api_example() -> str:
    """The ```python block of the README's "Python API" section."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)[0]


@pytest.fixture(scope="module")
def cli_cage(tmp_path_factory):
    """The CLI's cage of the sample biceps with the README example's settings."""
    from muscle_cli.cli import main

    d = tmp_path_factory.mktemp("cli")
    with pytest.raises(SystemExit) as e:   # in process: numba compiles once for the whole module
        main(["tetra", str(SAMPLE / "biceps.obj"), "-o", str(d / "biceps.vtu"), "--target-tets", str(TETS),
              "-q"])
    assert e.value.code in (0, None)
    return d / "biceps.vtu"


def test_readme_example_runs_and_matches_the_cli_bitwise(cli_cage, tmp_path, monkeypatch):
    from muscle_cli.cli import main

    (tmp_path / "sample_data").symlink_to(SAMPLE)
    code = readme_api_example()
    assert f"target_tets={TETS}" in code  # the settings cli_cage uses
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md (Python API)", "exec"), {"__name__": "__readme__"})
    out = tmp_path / "build" / "biceps.vtu"
    assert out.read_bytes() == cli_cage.read_bytes()
    side = out.with_name("biceps.render.obj")
    assert side.read_bytes() == cli_cage.with_name("biceps.render.obj").read_bytes()
    # and its place example: the command's bytes for the same settings
    assert "PlaceConfig(steps=3," in code
    ref = tmp_path / "cli_place"
    with pytest.raises(SystemExit) as e:
        main(["place", str(cli_cage), "--constraints", str(SAMPLE / "place_biceps.json"), "--bone",
              str(SAMPLE / "humerus.obj"), "--steps", "3", "-o", str(ref / "p.vtu"), "--render-out",
              str(ref / "p.obj"), "--sdf-cache", str(tmp_path / "sdf"), "-q"])
    assert e.value.code in (0, None)
    for mine, cli in (("biceps_placed.vtu", "p.vtu"), ("biceps_placed.render.obj", "p.render.obj"),
                      ("biceps_placed.obj", "p.obj")):
        assert (tmp_path / "build" / mine).read_bytes() == (ref / cli).read_bytes(), mine
    # and its simulate example: the command's frames for the same settings, from the CLI's placement
    assert 'SimulateConfig(names=["biceps"], duration=0.05, fps=100, voxel=0.003)' in code
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(ref / "p.vtu"), "--name", "biceps", "--constraints", str(SAMPLE / "simulate_arm.json"),
              "--activation", str(SAMPLE / "activation.json"), "--bone", str(SAMPLE / "humerus.obj"), "--duration",
              "0.05", "--fps", "100", "--voxel", "0.003", "-o", str(ref / "sim"), "--sdf-cache", str(tmp_path / "sdf"),
              "-q"])
    assert e.value.code in (0, None)
    mine, cli = tmp_path / "build" / "sim", ref / "sim"
    files = sorted(p.relative_to(cli) for p in cli.rglob("*") if p.is_file() and p.name != "report.json")
    assert len(files) == 1 + 2 * 6 + 1   # the pvd, 6 frames' VTU and OBJ, the folder's marker
    assert files == sorted(p.relative_to(mine) for p in mine.rglob("*") if p.is_file() and p.name != "report.json")
    for rel in files:
        assert (mine / rel).read_bytes() == (cli / rel).read_bytes(), rel


def _in_ctypes_probe() -> bool:
    """Whether the caller runs inside `ctypes.util.find_library`, whose gcc/ld probe writes a
    temporary file (in $TMPDIR, deleted at once): pypardiso looks up MKL that way each time a
    solver is set up, on the command line as in the API. Not an output."""
    f = sys._getframe(2)
    while f is not None:
        if f.f_code.co_filename.replace(os.sep, "/").endswith("ctypes/util.py"):
            return True
        f = f.f_back
    return False


def forbid_writes(mp: pytest.MonkeyPatch) -> None:
    """Make any attempt to open a file for writing, make a temp, a folder or rename fail, except
    in a ``__pycache__`` folder (numba's ``cache=True`` compiled kernels, not an output) and
    ctypes' library probe (`_in_ctypes_probe`)."""
    real_open = builtins.open
    real = {(mod, name): getattr(mod, name) for mod, name in ((os, "replace"), (os, "rename"), (os, "link"),
                                                              (os, "mkdir"), (tempfile, "mkstemp"),
                                                              (tempfile, "mkdtemp"))}

    def guarded_open(file, mode="r", *a, **k):
        if any(c in mode for c in "wax+") and "__pycache__" not in str(file) and not _in_ctypes_probe():
            raise AssertionError(f"opened {file} for writing ({mode})")
        return real_open(file, mode, *a, **k)

    def refusing(mod, name):
        def refuse(*a, **k):
            if any("__pycache__" in str(x) for x in a + tuple(k.values())):
                return real[(mod, name)](*a, **k)
            raise AssertionError(f"file system write: {name}{a}")
        return refuse

    mp.setattr(builtins, "open", guarded_open)
    mp.setattr(io, "open", guarded_open)
    for mod, name in real:
        mp.setattr(mod, name, refusing(mod, name))


def test_tetra_in_memory_writes_nothing(cli_cage, tmp_path, monkeypatch):
    from muscle_cli import api

    surface = api.read_surface(SAMPLE / "biceps.obj")   # read once, before the guard
    want = api.read_cage(cli_cage)
    cwd = tmp_path / "empty"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    with pytest.MonkeyPatch.context() as mp:
        forbid_writes(mp)
        res = api.tetra(surface, api.TetraConfig(target_tets=TETS))
    assert list(cwd.iterdir()) == []
    assert res.outputs == []
    c = res.cage
    for a, b in ((c.points, want.points), (c.tets, want.tets), (c.fibre, want.fibre), (c.region, want.region),
                 (c.embed_tet, want.embed_tet), (c.embed_weights, want.embed_weights)):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert res.report["tets"] == len(c.tets) and res.report["options"]["target_tets"] == TETS


def float_fields(cls) -> list[str]:
    return [f.name for f in fields(cls) if "range" in f.metadata and not f.metadata["range"].integer]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1.0])
def test_tetra_config_refuses_bad_floats_naming_the_field(value):
    from muscle_cli import api

    names = float_fields(api.TetraConfig)
    assert set(names) == {"max_volume", "min_dihedral", "radius_edge", "tendon_fraction", "tendon_ratio",
                          "enclose_margin"}
    extra = {"tendon_ratio": {"tendon": "auto"}, "enclose_margin": {"enclose": True}}
    for name in names:
        with pytest.raises(api.InputError) as e:
            api.TetraConfig(**{name: value, **extra.get(name, {})})
        msg = str(e.value)
        assert msg.startswith(f"TetraConfig.{name} (--{name.replace('_', '-')}): ") and "\n" not in msg, msg
        assert ("finite" in msg) if not math.isfinite(value) else ("not in the range" in msg), msg


def test_config_ranges_are_the_cli_options_ranges():
    """The CLI's option types are built from the configs' ranges: --help shows the same range."""
    from muscle_cli.commands.tetra import command
    from muscle_cli.workflows.config import field_range
    from muscle_cli.workflows.tetra import TetraConfig

    opts = {p.name: p for p in command.params}
    for name in float_fields(TetraConfig):
        t = opts[name].type
        assert t._describe_range() == field_range(TetraConfig, name).describe(), name


def test_tetra_config_checks_how_options_combine():
    from muscle_cli import api

    with pytest.raises(api.InputError, match="--target-tets and --max-volume both given"):
        api.TetraConfig(target_tets=100, max_volume=1e-7)
    with pytest.raises(api.InputError, match=r"TetraConfig.mesher \(--mesher\): 'gmsh'"):
        api.TetraConfig(mesher="gmsh")
    assert api.TetraConfig().target == 2000 and api.TetraConfig(max_volume=1e-7).target is None


# -- place ----------------------------------------------------------------------------------------
STEPS = 3   # a few steps of the sample biceps against the humerus and a neighbour: seconds


@pytest.fixture(scope="module")
def place_scene(cli_cage, tmp_path_factory):
    """The CLI's placement of the 400-tet biceps (--steps 3) against the humerus and another
    muscle (the same cage moved 15 mm sideways, so that they overlap), with an SDF cache; returns
    (the scene folder, the CLI's outputs folder)."""
    from muscle_cli.cli import main
    from muscle_cli.io.cage import read_cage, render_sidecar, write_cage

    d = tmp_path_factory.mktemp("place")
    c = read_cage(cli_cage)
    shift = np.array([0.015, 0.0, 0.0])
    c.points = c.points + shift
    c.render = c.render.copy_with(c.render.vertices + shift)
    write_cage(d / "other.vtu", c, render_path=render_sidecar(d / "other.vtu"))
    out = d / "cli"
    with pytest.raises(SystemExit) as e:
        main(["place", str(cli_cage), "--constraints", str(SAMPLE / "place_biceps.json"), "--bone",
              str(SAMPLE / "humerus.obj"), "--muscle", str(d / "other.vtu"), "--steps", str(STEPS), "-o",
              str(out / "p.vtu"), "--render-out", str(out / "p.obj"), "--report", str(out / "r.json"),
              "--sdf-cache", str(d / "sdf"), "-q"])
    assert e.value.code in (0, None)
    return d, out


def test_place_in_memory_matches_the_cli_bitwise_and_writes_nothing(cli_cage, place_scene, tmp_path, monkeypatch):
    from muscle_cli import api

    d, out = place_scene
    cage = api.read_cage(cli_cage)                     # everything read before the guard
    constraints = api.read_constraints(SAMPLE / "place_biceps.json")
    hum = api.read_surface(SAMPLE / "humerus.obj")
    other = api.read_cage(d / "other.vtu")
    want = api.read_cage(out / "p.vtu")
    dirs = {k: tmp_path / k for k in ("cwd", "home", "cache", "tmp")}
    for p in dirs.values():
        p.mkdir()
    monkeypatch.chdir(dirs["cwd"])
    monkeypatch.setenv("HOME", str(dirs["home"]))
    monkeypatch.setenv("XDG_CACHE_HOME", str(dirs["cache"]))
    monkeypatch.setattr(tempfile, "tempdir", str(dirs["tmp"]))   # where ctypes' probe makes (and removes) its file
    config = api.PlaceConfig(steps=STEPS)              # sdf_cache None: the SDFs are built in memory
    with pytest.MonkeyPatch.context() as mp:
        forbid_writes(mp)
        res = api.place(cage, constraints, config, bones=[("humerus", hum.vertices, hum.triangles)], muscles=[other])
    assert [list(p.iterdir()) for p in dirs.values()] == [[], [], [], []]
    assert res.outputs == []
    for a, b in ((res.cage.points, want.points), (res.cage.rest, want.rest),
                 (res.render_points, want.render_points())):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    cli_rep = json.loads((out / "r.json").read_text())
    assert res.report["scene"]["colliders"] == ["humerus", "other"] == cli_rep["scene"]["colliders"]
    assert [g["cache_hit"] for g in res.report["scene"]["sdf"]] == [False, False]
    for k in ("max_penetration_m", "max_penetration_before_m", "volume_change", "hard_node_error_m", "steps",
              "newton_iterations", "settled", "options", "components"):
        assert res.report[k] == cli_rep[k], k
    assert res.report["inputs"] == {} and res.report["outputs"] == []
    assert res.summary.startswith(f"{STEPS} steps in ") and res.warnings   # 3 steps: not at rest


def test_place_with_outputs_writes_the_cli_bytes(cli_cage, place_scene, tmp_path):
    from muscle_cli import api

    d, out = place_scene
    config = api.PlaceConfig(steps=STEPS, sdf_cache=d / "sdf")
    res = api.place(str(cli_cage), SAMPLE / "place_biceps.json", config, bones=[SAMPLE / "humerus.obj"],
                    muscles=[d / "other.vtu"], output=tmp_path / "p.vtu", render_out=tmp_path / "p.obj",
                    report=tmp_path / "r.json")
    names = ["p.vtu", "p.render.obj", "p.obj", "r.json"]
    assert res.outputs == [tmp_path / n for n in names]
    for n in names[:3]:
        assert (tmp_path / n).read_bytes() == (out / n).read_bytes(), n
    rep, cli_rep = json.loads((tmp_path / "r.json").read_text()), json.loads((out / "r.json").read_text())
    assert rep == res.report and list(rep) == list(cli_rep)
    assert rep["inputs"] == cli_rep["inputs"] and rep["scene"]["colliders"] == cli_rep["scene"]["colliders"]
    assert [g["cache_hit"] for g in rep["scene"]["sdf"]] == [True, True]     # the CLI's cache, reused
    # nothing is overwritten without overwrite=True, before any computing
    with pytest.raises(api.InputError, match="file exists; pass --overwrite"):
        api.place(str(cli_cage), SAMPLE / "place_biceps.json", config, output=tmp_path / "p.vtu")


PLACE_FLOATS = {"youngs", "poisson", "density", "dt", "duration", "settle_max", "settle_tol", "tol",
                "damping_stiffness", "damping_mass", "collision_offset", "contact_stiffness", "contact_damping",
                "contact_ramp", "voxel"}


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1.0])
def test_place_config_refuses_bad_floats_naming_the_option(value):
    from muscle_cli import api

    names = float_fields(api.PlaceConfig)
    assert set(names) == PLACE_FLOATS
    for name in names:
        with pytest.raises(api.InputError) as e:
            api.PlaceConfig(**{name: value})
        msg = str(e.value)
        assert msg.startswith(f"PlaceConfig.{name} (--{name.replace('_', '-')}): ") and "\n" not in msg, msg
        assert ("finite" in msg) if not math.isfinite(value) else ("not in the range" in msg), msg
    with pytest.raises(api.InputError, match=r"^--settle .*: expected a time in s \(a number >= 0\) or auto$"):
        api.PlaceConfig(settle=value)


def test_place_config_refuses_bad_integers_choices_and_combinations():
    from muscle_cli import api

    cases = [({"steps": 0}, r"PlaceConfig.steps \(--steps\): 0 is not in the range x>=1"),
             ({"steps": 2.5}, r"PlaceConfig.steps \(--steps\): 2.5 is not an integer"),
             ({"max_steps": 0}, r"PlaceConfig.max_steps \(--max-steps\): 0 is not in the range x>=1"),
             ({"newton": 0}, r"--newton 0: expected at least 1"),
             ({"material": "rubber"}, r"PlaceConfig.material \(--material\): 'rubber'; expected one of stvk, "),
             ({"muscle_collider": "mesh"}, r"PlaceConfig.muscle_collider \(--muscle-collider\): 'mesh'"),
             ({"units": "in"}, r"PlaceConfig.units \(--units\): 'in'"),
             ({"steps": 3, "duration": 1.0}, r"--steps and --duration: give one of them"),
             ({"steps": 11, "max_steps": 10}, r"--steps 11: more than --max-steps 10"),
             ({"duration": 1.0, "dt": 1e-3, "max_steps": 10}, r"--duration 1 s: at --dt 0.001 s that is 1e\+03 time"),
             ({"settle": "auto", "duration": 1.0}, r"--settle auto and --duration: give one of them"),
             ({"settle": "soon"}, r"--settle soon: expected a time in s")]
    for kwargs, message in cases:
        with pytest.raises(api.InputError, match=message):
            api.PlaceConfig(**kwargs)
    assert api.PlaceConfig(settle=" Auto ").settle_auto and api.PlaceConfig(settle="0.5").settle == 0.5
    assert api.PlaceConfig().settle == 0.25 and not api.PlaceConfig().settle_auto


def test_place_options_are_the_config_fields():
    """Every `muscle place` setting is a PlaceConfig field with the same default and range."""
    import click

    from muscle_cli.commands.place import command
    from muscle_cli.workflows.config import field_range
    from muscle_cli.workflows.place import PlaceConfig

    ctx = click.Context(command)
    opts = {p.name: p for p in command.params}
    renamed = {"muscle_name": "name", "step_limit": "max_steps"}
    not_settings = {"cage_path", "constraints_path", "output", "render_out", "bones", "muscles", "overwrite",
                    "report_path", "preview_path", "verbose", "quiet"}
    cfg = {f.name: f for f in fields(PlaceConfig)}
    for pname, p in opts.items():
        if pname in not_settings:
            continue
        name = renamed.get(pname, pname)
        assert name in cfg, name
        default, given = cfg[name].default, p.get_default(ctx)
        assert given == default or (name == "settle" and float(given) == default), name
        if "range" in cfg[name].metadata and name != "newton":   # --newton: checked after click, as before
            assert p.type._describe_range() == field_range(PlaceConfig, name).describe(), name
    assert set(cfg) == {renamed.get(n, n) for n in opts} - not_settings


def test_place_refuses_inputs_of_the_wrong_kind(cli_cage):
    from muscle_cli import api

    cs = SAMPLE / "place_biceps.json"
    with pytest.raises(api.InputError, match="^cage: expected a cage file path or a Cage, got int$"):
        api.place(42, cs)
    with pytest.raises(api.InputError, match="^constraints: expected a constraints JSON path or a ConstraintSet"):
        api.place(cli_cage, {"constraints": []})
    with pytest.raises(api.InputError, match=r"^bones\[0\]: expected a surface path or a \(name, V"):
        api.place(cli_cage, cs, bones=[np.zeros((3, 3))])
    with pytest.raises(api.InputError, match=r"^bone b: triangles reference vertices outside 0 to 2$"):
        api.place(cli_cage, cs, bones=[("b", np.eye(3), np.array([[0, 1, 3]]))])
    with pytest.raises(api.InputError, match=r"^muscles\[0\]: expected a cage file path or a Cage, got dict$"):
        api.place(cli_cage, cs, muscles=[{}])


# -- simulate -------------------------------------------------------------------------------------
SIM = ["--duration", "0.05", "--fps", "100"]   # 5 steps of 0.01 s, every one a frame: a few seconds


@pytest.fixture(scope="module")
def sim_cli(cli_cage, tmp_path_factory):
    """The CLI's contraction of the 400-tet biceps against the humerus (simulate_arm.json: the
    insertion rides on the keyed forearm, whose mesh is not given), with an SDF cache; returns
    the folder holding its outputs (out/, r.json, sdf/)."""
    from muscle_cli.cli import main

    d = tmp_path_factory.mktemp("sim")
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(cli_cage), "--constraints", str(SAMPLE / "simulate_arm.json"), "--activation",
              str(SAMPLE / "activation.json"), "--bone", str(SAMPLE / "humerus.obj"), *SIM, "-o", str(d / "out"),
              "--report", str(d / "r.json"), "--sdf-cache", str(d / "sdf"), "-q"])
    assert e.value.code in (0, None)
    return d


def test_simulate_in_memory_matches_the_cli_bitwise_and_writes_nothing(cli_cage, sim_cli, tmp_path, monkeypatch):
    import meshio

    from muscle_cli import api

    cage = api.read_cage(cli_cage)                     # everything read before the guard
    constraints = api.read_constraints(SAMPLE / "simulate_arm.json")
    n_constraints = len(constraints.constraints)
    hum = api.read_surface(SAMPLE / "humerus.obj")
    act = api.read_activation(str(SAMPLE / "activation.json"))
    frames = sorted((sim_cli / "out" / "biceps").glob("biceps.*.vtu"))
    want = [meshio.read(f) for f in frames]
    cli_rep = json.loads((sim_cli / "r.json").read_text())
    dirs = {k: tmp_path / k for k in ("cwd", "home", "cache", "tmp")}
    for p in dirs.values():
        p.mkdir()
    monkeypatch.chdir(dirs["cwd"])
    monkeypatch.setenv("HOME", str(dirs["home"]))
    monkeypatch.setenv("XDG_CACHE_HOME", str(dirs["cache"]))
    monkeypatch.setattr(tempfile, "tempdir", str(dirs["tmp"]))
    config = api.SimulateConfig(duration=0.05, fps=100)   # sdf_cache None: the SDF is built in memory
    with pytest.MonkeyPatch.context() as mp:
        forbid_writes(mp)
        res = api.simulate(cage, constraints, config, bones=[("humerus", hum.vertices, hum.triangles)],
                           activations=act)
    assert [list(p.iterdir()) for p in dirs.values()] == [[], [], [], []]
    assert res.outputs == [] and list(res.muscles) == ["biceps"]
    assert len(constraints.constraints) == n_constraints   # the caller's ConstraintSet is not changed
    m = res.muscles["biceps"]
    assert len(res.times) == len(want) == 6 and m.points.shape == (6, cage.n_nodes, 3)
    for i, w in enumerate(want):   # the frames' VTU points (float64, in m) are the solver's, bit for bit
        assert w.points.dtype == m.points.dtype and np.array_equal(w.points, m.points[i]), i
        for k, mine in (("activation", m.activation), ("stress_vm", m.stress_vm), ("fibre_stretch", m.fibre_stretch)):
            assert np.array_equal(w.cell_data[k][0], mine[i]), (i, k)
    objs = sorted((sim_cli / "out" / "biceps").glob("biceps.*.obj"))
    last = api.read_surface(objs[-1], "m", closed=False).vertices
    # the OBJ holds the render vertices as repr text (lossless), so the last frame's are equal
    assert np.array_equal(last, m.render_points[-1])
    for k in ("max_penetration_m", "volume_change", "hard_node_error_m", "steps", "newton_iterations", "per_frame",
              "options", "components", "energy"):
        assert res.report[k] == cli_rep[k], k
    assert [g["cache_hit"] for g in res.report["scene"]["sdf"]] == [False]
    assert res.report["inputs"] == {} and res.report["outputs"] == []
    assert res.summary.startswith("5 steps, 6 frames in ")


def test_simulate_with_outputs_writes_the_cli_bytes(cli_cage, sim_cli, tmp_path):
    from muscle_cli import api

    config = api.SimulateConfig(duration=0.05, fps=100, sdf_cache=sim_cli / "sdf")
    out = tmp_path / "out"
    res = api.simulate(str(cli_cage), SAMPLE / "simulate_arm.json", config, bones=[SAMPLE / "humerus.obj"],
                       activations=[str(SAMPLE / "activation.json")], output=out, report=tmp_path / "r.json")
    assert res.outputs == [out, tmp_path / "r.json"]
    ref = sim_cli / "out"
    mine = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert mine == sorted(p.relative_to(ref) for p in ref.rglob("*") if p.is_file())
    for rel in mine:
        if rel.name != "report.json":
            assert (out / rel).read_bytes() == (ref / rel).read_bytes(), rel
    rep, cli_rep = json.loads((tmp_path / "r.json").read_text()), json.loads((sim_cli / "r.json").read_text())
    assert rep == res.report and list(rep) == list(cli_rep)
    timing = {"wall_time_s", "solve_time_s", "steps_per_s", "phase_s", "output_time_s", "outputs", "scene"}
    assert {k: v for k, v in rep.items() if k not in timing} == {k: v for k, v in cli_rep.items() if k not in timing}
    assert [g["cache_hit"] for g in rep["scene"]["sdf"]] == [True]     # the CLI's cache, reused
    with pytest.raises(api.InputError, match="folder exists; pass --overwrite"):
        api.simulate(str(cli_cage), SAMPLE / "simulate_arm.json", config, output=out)


SIMULATE_FLOATS = {"youngs", "tendon_youngs", "sigma_max", "poisson", "density", "dt", "duration", "fps", "tol",
                   "damping_stiffness", "damping_mass", "collision_offset", "contact_stiffness", "contact_damping",
                   "voxel"}


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1.0])
def test_simulate_config_refuses_bad_floats_naming_the_option(value):
    from muscle_cli import api

    names = float_fields(api.SimulateConfig)
    assert set(names) == SIMULATE_FLOATS
    for name in names:
        with pytest.raises(api.InputError) as e:
            api.SimulateConfig(**{name: value})
        msg = str(e.value)
        assert msg.startswith(f"SimulateConfig.{name} (--{name.replace('_', '-')}): ") and "\n" not in msg, msg
        assert ("finite" in msg) if not math.isfinite(value) else ("not in the range" in msg), msg


def test_simulate_config_refuses_bad_integers_names_and_materials():
    from muscle_cli import api

    cases = [({"newton": 0}, r"^--newton 0: expected at least 1$"),
             ({"newton": 2.5}, r"SimulateConfig.newton \(--newton\): 2.5 is not an integer"),
             ({"max_steps": 0}, r"SimulateConfig.max_steps \(--max-steps\): 0 is not in the range x>=1"),
             ({"units": "in"}, r"SimulateConfig.units \(--units\): 'in'"),
             ({"names": ["../x"]}, r"^--name '../x': expected a plain name"),
             ({"materials": ["rubber"]}, r"^--material rubber: unknown material 'rubber'; expected one of muscle, "),
             ({"materials": ["a=rubber"]}, r"^--material a=rubber: unknown material 'rubber'")]
    for kwargs, message in cases:
        with pytest.raises(api.InputError, match=message):
            api.SimulateConfig(**kwargs)
    assert api.SimulateConfig(names="a").names == ("a",) and api.SimulateConfig(materials=["a=Neo-Hookean"])


def test_simulate_options_are_the_config_fields():
    """Every `muscle simulate` setting is a SimulateConfig field with the same default and range."""
    import click

    from muscle_cli.commands.simulate import command
    from muscle_cli.workflows.config import field_range
    from muscle_cli.workflows.simulate import SimulateConfig

    ctx = click.Context(command)
    opts = {p.name: p for p in command.params}
    renamed = {"cage_names": "names", "step_limit": "max_steps"}
    not_settings = {"cages", "constraints_path", "activations", "output", "bones", "overwrite", "report_path",
                    "preview_path", "plot_path", "usd_path", "verbose", "quiet"}
    cfg = {f.name: f for f in fields(SimulateConfig)}
    for pname, p in opts.items():
        if pname in not_settings:
            continue
        name = renamed.get(pname, pname)
        assert name in cfg, name
        if p.multiple:   # repeatable (--name, --material): click passes () when none is given
            assert cfg[name].default == (), name
        else:
            assert p.get_default(ctx) == cfg[name].default, name
        if "range" in cfg[name].metadata and name != "newton":   # --newton: checked after click, as before
            assert p.type._describe_range() == field_range(SimulateConfig, name).describe(), name
    assert set(cfg) == {renamed.get(n, n) for n in opts} - not_settings


def test_simulate_refuses_inputs_of_the_wrong_kind(cli_cage):
    from muscle_cli import api

    cs = SAMPLE / "simulate_arm.json"
    with pytest.raises(api.InputError, match=r"^cages\[0\]: expected a cage file path or a Cage, got int$"):
        api.simulate([42], cs)
    with pytest.raises(api.InputError, match="^constraints: expected a constraints JSON path or a ConstraintSet"):
        api.simulate(cli_cage, {"constraints": []})
    with pytest.raises(api.InputError, match=r"^bones\[0\]: expected a surface path or a \(name, V"):
        api.simulate(cli_cage, cs, bones=[np.zeros((3, 3))], config=api.SimulateConfig(duration=0.01))
    with pytest.raises(api.InputError, match=r"^--activation \[0.5\]: expected a value in \[0, 1\]"):
        api.simulate(cli_cage, cs, activations=[[0.5]])
    with pytest.raises(api.InputError, match=r"^--activation nope=\.\.\.: 'nope' is not a muscle of this run"):
        api.simulate(cli_cage, cs, activations={"nope": 0.5})


# the option groups place and simulate share (muscle_cli.commands.options): one declaration each
SHARED = ["youngs", "poisson", "density", "dt", "newton", "tol", "quasistatic", "damping_stiffness", "damping_mass",
          "collision_offset", "contact_stiffness", "contact_damping", "voxel", "sdf_cache", "bones", "allow_inverted",
          "fail_on_nonconvergence", "error_estimate", "step_limit", "units", "overwrite", "report_path",
          "preview_path", "verbose", "quiet"]
OWN_HELP = {"youngs", "poisson", "voxel", "sdf_cache", "bones"}   # what the modulus, the SDFs, the bones are of
OWN_DEFAULT = {"poisson": (0.45, 0.48)}   # place's isotropic solid, simulate's nearly incompressible muscle


def test_place_and_simulate_share_their_option_groups():
    """The options both commands have are declared once: the same flags, type, range and help
    (but for the phrase naming what they are of) and default (but for --poisson's)."""
    import click

    from muscle_cli.commands.place import command as place
    from muscle_cli.commands.simulate import command as simulate

    p, s = ({o.name: o for o in c.params} for c in (place, simulate))
    for name in SHARED:
        a, b = p[name], s[name]
        assert (a.opts, a.secondary_opts, a.multiple, a.is_flag) == (b.opts, b.secondary_opts, b.multiple,
                                                                     b.is_flag), name
        assert type(a.type) is type(b.type), name
        if hasattr(a.type, "_describe_range"):
            assert a.type._describe_range() == b.type._describe_range(), name
        assert (a.default, b.default) == OWN_DEFAULT.get(name, (a.default, a.default)), name
        if name not in OWN_HELP:
            assert a.help == b.help, name
    # and the float options of both refuse NaN and inf (FiniteFloat), with their range
    for cmd in (p, s):
        floats = [o for o in cmd.values() if isinstance(o.type, click.FloatRange)]
        assert {o.name for o in floats} >= {"youngs", "collision_offset", "voxel", "tol"}
        for o in floats:
            for bad in ("nan", "inf"):
                with pytest.raises(click.BadParameter, match="is not a finite number"):
                    o.type.convert(bad, o, None)
