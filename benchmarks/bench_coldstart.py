"""Cold start (issue #18): `make demo` (pipelines/arm.yaml, 9 steps) with an empty numba cache,
after `muscle warmup`, and warm.

Each run is a subprocess with its own ``NUMBA_CACHE_DIR`` and ``XDG_CACHE_HOME`` (so the SDFs
are built every time, as on a fresh machine) and its own output folder. Cold: an empty numba
cache, every kernel compiled during the demo. Warmup: `muscle warmup` (2 processes) into a
second empty cache. After warmup: the demo on that cache. Warm: the demo again on it. One run
each (the three demos take 3-5 minutes together); the ratio that matters is after-warmup / warm,
issue #18's bound is 1.3.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _timed(args: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "muscle_cli", *args], cwd=ROOT, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"muscle {args[0]} exited {p.returncode}: {p.stderr.strip().splitlines()[-1:]}")
    return time.perf_counter() - t0


def _demo(tmp: Path, cache: Path, tag: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "XDG_CACHE_HOME": str(tmp / f"xdg_{tag}")}
    return _timed(["run", "pipelines/arm.yaml", "-q", "--set", f"vars.out={tmp / tag}"], env)


def run() -> str:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cold = _demo(tmp, tmp / "numba_cold", "cold")
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba")}
        warmup = _timed(["warmup", "-q"], env)
        first = _demo(tmp, tmp / "numba", "first")
        warm = _demo(tmp, tmp / "numba", "warm")
    rows = [("demo, empty numba cache (cold)", cold), ("`muscle warmup` (2 processes)", warmup),
            ("demo after `muscle warmup`", first), ("demo again (warm)", warm)]
    table = "\n".join(f"| {name} | {t:.1f} | {t / warm:.2f} |" for name, t in rows)
    return ("## Cold start: `make demo` with and without `muscle warmup`\n\n"
            "`muscle run pipelines/arm.yaml` (tetra x2, place x2, brush, sculpt-resolve, wrap, simulate of both "
            "muscles, previews), each run a fresh process with its own numba cache and SDF cache; one run each.\n\n"
            "| run | wall s | / warm |\n|---|---|---|\n" + table + "\n\n"
            f"After warmup the first demo is {first / warm:.2f}x a warm one (issue #18: at most 1.3x); without it "
            f"{cold / warm:.2f}x. `make setup` runs the warmup once after installing.\n")
