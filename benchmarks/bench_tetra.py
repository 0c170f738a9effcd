"""`muscle tetra` on the sample biceps at 5,000 tets, with embedding and fibres: wall time by phase.

Runs the command in-process (as `make bench` does for every benchmark) three times after one
warm-up (numba's cached kernels load on the first), and reports the median of each phase as the
command's report gives them (``timings_s``), with the tet count and quality it reached.
"""

from __future__ import annotations

import json
import statistics
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "sample_data" / "biceps.obj"
TARGET = 5000
REPEATS = 3


def _once(tmp: Path, k: int) -> dict:
    from muscle_cli.cli import main

    out, rep = tmp / f"b{k}.vtu", tmp / f"b{k}.json"
    try:
        main(["tetra", "-q", str(SRC), "-o", str(out), "--target-tets", str(TARGET), "--report", str(rep)])
    except SystemExit as e:
        if e.code:
            raise RuntimeError(f"muscle tetra exited {e.code}")
    return json.loads(rep.read_text())


def run() -> str:
    if not SRC.is_file():
        return f"## tetra\n\nskipped: {SRC} missing (run `make sample`).\n"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        _once(tmp, 0)  # warm-up: imports and numba cache loads
        reps = [_once(tmp, k + 1) for k in range(REPEATS)]
    wall = statistics.median(r["wall_time_s"] for r in reps)
    phases = sorted(reps[0]["timings_s"])
    r0 = reps[-1]
    lines = [
        "## tetra",
        "",
        f"`muscle tetra sample_data/biceps.obj --target-tets {TARGET}` (cage surface remesh, TetGen, quality, "
        f"harmonic fibres, embedding of all {r0['embedding']['vertices']} render vertices, VTU + sidecar written); "
        f"median of {REPEATS} runs after a warm-up.",
        "",
        f"Result: {r0['tets']} tets, {r0['nodes']} nodes; cage surface {r0['cage_surface']['faces']} faces "
        f"(edge {1000 * r0['cage_surface']['edge_length_m']:.3g} mm, from {r0['cage_surface']['input_triangles']} triangles); "
        f"{r0['mesher_runs']} TetGen runs; min dihedral {r0['dihedral_min_deg']:.1f} deg; volume error "
        f"{100 * r0['volume_error']:+.2f} %; {r0['embedding']['outside']} render vertices outside the cage "
        f"(max {1000 * r0['embedding']['outside_max_m']:.2f} mm).",
        "",
        "| phase | median s |",
        "|---|---|",
    ]
    for ph in phases:
        lines.append(f"| {ph} | {statistics.median(r['timings_s'][ph] for r in reps):.3f} |")
    lines += [f"| **wall time (whole command)** | **{wall:.3f}** |", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
