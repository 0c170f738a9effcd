"""The README is the user's contract: every command in its ```sh blocks runs as written."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

BLOCKS = re.findall(r"```sh\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
COMMANDS = [line.strip() for block in BLOCKS for line in block.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def test_readme_has_runnable_examples():
    assert len(COMMANDS) >= 3


@pytest.mark.parametrize("line", COMMANDS)
def test_readme_command_runs(line, tmp_path):
    argv = shlex.split(line)
    assert argv[0] == "muscle", "README sh blocks hold muscle commands only"
    # run from a scratch folder that sees the repository's sample data, so outputs land there
    (tmp_path / "sample_data").symlink_to(ROOT / "sample_data")
    (tmp_path / "pipelines").symlink_to(ROOT / "pipelines")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    p = subprocess.run([sys.executable, "-m", "muscle_cli", *argv[1:]], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert p.returncode == 0, f"{line}\n{p.stdout}\n{p.stderr}"
