"""The Python API (`muscle_cli.api`, issue 16): the same bits as the CLI, in memory without
touching the disk, and configs validated once with one-line errors naming the field."""

from __future__ import annotations

import builtins
import io
import math
import os
import re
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
    (tmp_path / "sample_data").symlink_to(SAMPLE)
    code = readme_api_example()
    assert f"target_tets={TETS}" in code  # the settings cli_cage uses
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md (Python API)", "exec"), {"__name__": "__readme__"})
    out = tmp_path / "build" / "biceps.vtu"
    assert out.read_bytes() == cli_cage.read_bytes()
    side = out.with_name("biceps.render.obj")
    assert side.read_bytes() == cli_cage.with_name("biceps.render.obj").read_bytes()


def forbid_writes(mp: pytest.MonkeyPatch) -> None:
    """Make any attempt to open a file for writing, make a temp, a folder or rename fail, except
    in a ``__pycache__`` folder (numba's ``cache=True`` compiled kernels, not an output)."""
    real_open = builtins.open
    real = {(mod, name): getattr(mod, name) for mod, name in ((os, "replace"), (os, "rename"), (os, "link"),
                                                              (os, "mkdir"), (tempfile, "mkstemp"),
                                                              (tempfile, "mkdtemp"))}

    def guarded_open(file, mode="r", *a, **k):
        if any(c in mode for c in "wax+") and "__pycache__" not in str(file):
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
        assert msg.startswith(f"TetraConfig.{name}: ") and "\n" not in msg, msg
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
    with pytest.raises(api.InputError, match="TetraConfig.mesher: 'gmsh'"):
        api.TetraConfig(mesher="gmsh")
    assert api.TetraConfig().target == 2000 and api.TetraConfig(max_volume=1e-7).target is None
