#!/usr/bin/env bash
# The sample arm workflow, run with the steps that exist so far (the full pipeline becomes
# `muscle run pipelines/arm.yaml` when the runner lands, issue #8).
set -euo pipefail
out=${1:-build/arm}
here=$(cd "$(dirname "$0")/.." && pwd)
muscle=${MUSCLE:-$here/.venv/bin/muscle}
mkdir -p "$out"
cd "$here"
echo "== 1. check the sample inputs"
"$muscle" check sample_data/humerus.obj sample_data/forearm.obj sample_data/biceps.obj sample_data/brachialis.obj \
  sample_data/place_biceps.json sample_data/simulate_arm.json sample_data/activation.json > "$out/check.txt"
echo "   wrote $out/check.txt"
echo "== 2. tetra: cages for the biceps and the brachialis"
for m in biceps brachialis; do
  "$muscle" tetra "sample_data/$m.obj" -o "$out/$m.vtu" --target-tets 2000 --overwrite \
    --report "$out/${m}_tetra.json" --preview "$out/${m}_tetra.png"
done
echo "== 3. selectors of the placement constraints on the biceps cage"
"$muscle" check sample_data/place_biceps.json --cage "$out/biceps.vtu"
echo
echo "Previews: $out/biceps_tetra.png $out/brachialis_tetra.png"
echo "Not built yet: place, brush, sculpt-resolve, wrap, simulate (see README, Status)."
