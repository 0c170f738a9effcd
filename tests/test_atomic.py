"""Outputs are declared up front, written to temp files and renamed together."""

from __future__ import annotations

import pytest

from muscle_cli.errors import InputError
from muscle_cli.io.atomic import Outputs, atomic_write


def test_failure_mid_write_leaves_no_file_and_old_output_intact(tmp_path):
    out = tmp_path / "out.obj"
    out.write_text("old result\n")

    def bad_writer(tmp):
        tmp.write_text("half a mesh")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(out, bad_writer)
    assert out.read_text() == "old result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.obj"]   # no temp file left


def test_step_commits_all_or_nothing(tmp_path):
    a, b = tmp_path / "a.vtu", tmp_path / "b.obj"
    outs = Outputs(overwrite=False)
    pa, pb = outs.add(a), outs.add(b)
    outs.write(pa, lambda t: t.write_text("A"))
    with pytest.raises(RuntimeError):
        outs.write(pb, lambda t: (_ for _ in ()).throw(RuntimeError("solver blew up")))
    assert list(tmp_path.iterdir()) == []                              # A was discarded too
    outs = Outputs(overwrite=False)
    pa, pb = outs.add(a), outs.add(b)
    outs.write(pa, lambda t: t.write_text("A"))
    outs.write(pb, lambda t: t.write_text("B"))
    assert not a.exists()                                              # nothing visible before commit
    outs.commit()
    assert a.read_text() == "A" and b.read_text() == "B"


def test_refuses_existing_without_overwrite_and_never_an_input(tmp_path):
    inp = tmp_path / "in.obj"
    inp.write_text("input")
    out = tmp_path / "out.obj"
    out.write_text("x")
    with pytest.raises(InputError, match="file exists; pass --overwrite to replace it"):
        Outputs(overwrite=False).add(out)
    Outputs(overwrite=True).add(out)
    with pytest.raises(InputError, match="refusing to write over the input file"):
        Outputs(overwrite=True, inputs=[inp]).add(tmp_path / "." / "in.obj")
    outs = Outputs(overwrite=True)
    outs.add(out)
    with pytest.raises(InputError, match="the same file is named as two outputs"):
        outs.add(out)
    assert inp.read_text() == "input"


def test_context_manager_discards_on_error(tmp_path):
    out = tmp_path / "o.txt"
    with pytest.raises(ValueError):
        with Outputs(overwrite=False) as outs:
            outs.write(outs.add(out), lambda t: t.write_text("partial"))
            raise ValueError("later failure")
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_ordinary_permissions(tmp_path):
    import os
    import stat

    out = tmp_path / "o.txt"
    outs = Outputs(overwrite=False)
    outs.write(outs.add(out), lambda t: t.write_text("x"))
    outs.commit()
    um = os.umask(0)
    os.umask(um)
    # temp files are created 0600; a published output must be readable like any file written
    # with open() (0666 minus the umask), e.g. by a render farm user
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~um
