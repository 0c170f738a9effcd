#!/usr/bin/env bash
# The sample arm workflow, run with the steps that exist so far (the full pipeline becomes
# `muscle run pipelines/arm.yaml` when the runner lands, issue #8).
set -euo pipefail
out=${1:-build/arm}
here=$(cd "$(dirname "$0")/.." && pwd)
muscle=${MUSCLE:-$here/.venv/bin/muscle}
mkdir -p "$out"
cd "$here"
echo "== check the sample inputs =="
"$muscle" check sample_data/humerus.obj sample_data/forearm.obj sample_data/biceps.obj sample_data/brachialis.obj \
  sample_data/place_biceps.json sample_data/simulate_arm.json sample_data/activation.json | tee "$out/check.txt"
echo
echo "Wrote $out/check.txt. Steps not built yet: tetra, place, brush, sculpt-resolve, wrap, simulate (see README, Status)."
