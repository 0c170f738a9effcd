"""`make bench`: run every benchmark module in this folder and write benchmarks/RESULTS.md.

Each ``bench_*.py`` defines ``run() -> str`` returning a Markdown section (its tables, with
medians and the settings used). Timing lives here, never in tests.
"""

from __future__ import annotations

import datetime
import importlib.util
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(next(l for l in Path("/proc/meminfo").read_text().splitlines() if l.startswith("MemTotal")).split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, StopIteration):
        pass
    import numba
    import numpy
    import scipy

    return (f"{cpu}, {os.cpu_count()} cores{mem}; Python {platform.python_version()}, numpy {numpy.__version__}, "
            f"scipy {scipy.__version__}, numba {numba.__version__}")


def main() -> int:
    only = sys.argv[1:]
    sections = []
    for f in sorted(HERE.glob("bench_*.py")):
        if only and f.stem not in only:
            continue
        spec = importlib.util.spec_from_file_location(f.stem, f)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        print(f"== {f.stem}", flush=True)
        sections.append(mod.run())
    if not sections:
        print("no benchmarks found", file=sys.stderr)
        return 2
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True).stdout.strip()
    head = (f"# Benchmark results\n\nMachine: {machine()}.\nDate: {datetime.date.today().isoformat()}; commit {rev or '?'}.\n"
            "Regenerate with `make bench`. Medians of repeated runs unless stated.\n")
    (HERE / "RESULTS.md").write_text(head + "\n" + "\n".join(sections))
    print(f"wrote {HERE / 'RESULTS.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
