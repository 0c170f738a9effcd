"""Regenerate golden outputs for review (`make golden`; never run by tests).

The golden regression is defined on the reduced arm pipeline, which needs `muscle run`
(issue #8). Until then there is nothing to regenerate, and this says so with exit 2.
"""

import sys

if __name__ == "__main__":
    print("make golden: no golden outputs are defined yet (they come with the pipeline runner, issue #8)", file=sys.stderr)
    sys.exit(2)
