"""`muscle wrap` (issue #6) on a ~50,000-tet cage of the sample biceps: wall time by phase.

Set-up (not timed): `muscle tetra sample_data/biceps.obj --target-tets 50000` in a temporary
folder, and the sample sculpt of pipelines/demo.sh (brush at 0.0,0.022,-0.215, radius 25 mm,
-6 mm along +y) on its render mesh. Timed: the wrap's numerics on arrays
(`muscle_cli.workflows.wrap_arrays.wrap_cage`: rigid part, closest points and falloff, quality, fibres,
containment before/after, the new embedding), median of 5 after a warm-up; the whole command
in-process (reading and writing the VTU and OBJs too), median of 3; and a sculpt big enough to
need the repair (a 15 mm inward push), median of 3.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import muscle  # noqa: E402

SRC = ROOT / "sample_data" / "biceps.obj"
TARGET = 50000
CENTER, RADIUS, DIRECTION = [0.0, 0.022, -0.215], 0.025, np.array([0.0, 1.0, 0.0])


def run() -> str:
    if not SRC.is_file():
        return f"## wrap\n\nskipped: {SRC} missing (run `make sample`).\n"
    from muscle_cli.geometry.brush import brush
    from muscle_cli.io.cage import read_cage, render_sidecar
    from muscle_cli.workflows.wrap_arrays import wrap_cage

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cage_p = tmp / "b.vtu"
        muscle("tetra", "-q", SRC, "-o", cage_p, "--target-tets", TARGET)
        cage = read_cage(cage_p)
        V1, F = cage.render.vertices, cage.render.triangles     # the sidecar: S1 of the command below
        V2 = brush(V1, F, CENTER, RADIUS, -0.006, DIRECTION)
        Vbig = brush(V1, F, CENTER, RADIUS, 0.015, DIRECTION)
        args = (cage.points, cage.rest_points(), cage.tets, cage.fibre, V1)

        wrap_cage(*args, V2, F)                       # warm-up: numba cache loads
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            w = wrap_cage(*args, V2, F)
            runs.append((time.perf_counter() - t0, w.timings))
        big = []
        for _ in range(3):
            t0 = time.perf_counter()
            wb = wrap_cage(*args, Vbig, F)
            big.append((time.perf_counter() - t0, wb.timings))

        s2 = tmp / "s2.obj"
        s2.write_text(cage.render.copy_with(V2).to_text())
        cmd = []
        for k in range(3):
            rp = tmp / f"r{k}.json"
            muscle("wrap", "-q", cage_p, "--from", render_sidecar(cage_p), "--to", s2, "-o", tmp / f"w{k}.vtu",
                    "--report", rp)
            cmd.append(json.loads(rp.read_text()))

    med = statistics.median(t for t, _ in runs)
    phases = list(runs[0][1])
    bmed = statistics.median(t for t, _ in big)
    bphases = list(big[0][1])
    r0 = cmd[-1]
    c = r0["containment"]
    lines = [
        "## wrap (issue #6)",
        "",
        f"Cage: `muscle tetra sample_data/biceps.obj --target-tets {TARGET}`: {len(cage.tets):,} tets, "
        f"{len(cage.points):,} nodes ({int(w.boundary.sum()):,} on the surface), render mesh {len(V1):,} vertices. "
        f"Sculpt: the sample brush (pipelines/demo.sh step 4, 6 mm bulge), {int(np.any(V2 != V1, axis=1).sum())} "
        f"render vertices moved; {int(np.any(w.x != cage.points, axis=1).sum())} nodes moved, falloff "
        f"{1000 * w.nodes.falloff:.1f} mm (auto), {w.quality_wrapped['inverted_tets']} inverted tets, "
        f"no repair needed ({int(w.bad_wrapped.sum())} bad tets); render vertices inside the cage "
        f"{100 * c['before']['inside_fraction']:.1f} % -> {100 * c['after']['inside_fraction']:.1f} % "
        f"(a default cage, not --enclose).",
        "",
        f"**Wrap numerics (`wrap_cage`), median of 5: {med:.3f} s** (target under 1 s on 2 cores). "
        f"Whole command in-process (read + wrap + write VTU and sidecar), median of 3: "
        f"{statistics.median(r['wall_time_s'] for r in cmd):.3f} s.",
        "",
        "| phase | median s |",
        "|---|---|",
    ]
    for ph in phases:
        lines.append(f"| {ph} | {statistics.median(t[ph] for _, t in runs):.3f} |")
    lines += [
        "",
        "Command phases (median of 3, from its report's `timings_s`):",
        "",
        "| phase | median s |",
        "|---|---|",
    ]
    for ph in ("read", "wrap", "write"):
        lines.append(f"| {ph} | {statistics.median(r['timings_s'][ph] for r in cmd):.3f} |")
    lines += [
        "",
        f"Repair case (15 mm inward push, same cage): {wb.quality_wrapped['inverted_tets']} tets inverted by the wrap, "
        f"{wb.quality_after['inverted_tets']} after {wb.repair.rounds} relaxation rounds "
        f"({', '.join(map(str, wb.repair.free_nodes))} free nodes, Newton iterations "
        f"{', '.join(map(str, wb.repair.newton_iterations))}); median of 3: **{bmed:.3f} s** in all.",
        "",
        "| phase | median s |",
        "|---|---|",
    ]
    for ph in bphases:
        lines.append(f"| {ph} | {statistics.median(t.get(ph, 0.0) for _, t in big):.3f} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
