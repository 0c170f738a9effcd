"""Regenerate the golden outputs for review (`make golden`; never run by tests).

Runs the reduced arm pipeline (tests/golden/arm_small.yaml) into a temporary folder with
`muscle run`, prints how the new outputs differ from the committed golden ones (the same
comparison as tests/test_golden.py), and writes the compared meshes and figures to
tests/golden/arm_small/. Review the printed differences and `git diff --stat tests/golden`
before committing them.

    python tests/golden/make_golden.py              # regenerate
    python tests/golden/make_golden.py --check      # compare only; exit 1 on a difference
    python tests/golden/make_golden.py --check --set placed.contact-stiffness=3000   # try a change
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import golden_lib as g  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="compare with the golden outputs only; write nothing")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="TAG.OPTION=VALUE",
                    help="passed to muscle run (to see what a change does)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="muscle-golden-") as tmp:
        out = Path(tmp) / "run"
        r = g.run_pipeline(out, tuple(a.sets))
        if r.returncode != 0:
            print(f"make golden: the pipeline failed (exit {r.returncode}):\n{r.stdout}{r.stderr}", file=sys.stderr)
            return r.returncode
        have = (g.GOLDEN / "figures.json").is_file()
        diffs = g.compare(out) if have else []
        if have:
            print(f"{len(diffs)} difference(s) beyond tolerance against the committed golden outputs"
                  + (":" if diffs else "."))
            for d in diffs:
                print("  " + d)
        if a.check:
            return 1 if diffs or not have else 0
        if a.sets:
            print("make golden: refusing to write golden outputs made with --set; use --check", file=sys.stderr)
            return 2
        written = g.save_golden(out)
        from preview_image import GOLDEN_PNG, render  # the cached preview of tests/test_preview_image.py

        render(GOLDEN_PNG)
        written.append(GOLDEN_PNG)
        total = sum(p.stat().st_size for p in written)
        for p in written:
            print(f"wrote {p.relative_to(g.ROOT)} ({p.stat().st_size / 1024:.0f} KB)")
        print(f"{total / 1024:.0f} KB in all; review with: git diff --stat {g.GOLDEN.relative_to(g.ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
