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
echo "== 3. place the biceps against the humerus (SDF) and the brachialis (BVH)"
"$muscle" place "$out/biceps.vtu" --constraints sample_data/place_biceps.json \
  --bone sample_data/humerus.obj --muscle "$out/brachialis.vtu" \
  -o "$out/biceps_placed.vtu" --render-out "$out/biceps_placed.obj" --overwrite \
  --report "$out/place.json" --preview "$out/place.png"
echo "== 4. a scripted sculpt op pushing the placed biceps back towards the brachialis, then resolve"
"$muscle" brush "$out/biceps_placed.obj" -o "$out/biceps_sculpt.obj" --center 0.0,0.022,-0.215 --radius 0.025 \
  --amount -0.006 --direction 0,1,0 --overwrite
"$muscle" sculpt-resolve "$out/biceps_placed.obj" "$out/biceps_sculpt.obj" -o "$out/biceps_resolved.obj" \
  --collider "$out/brachialis.render.obj" --collider sample_data/humerus.obj --offset 0.001 --overwrite \
  --report "$out/resolve.json"
echo
echo "Previews: $out/biceps_tetra.png $out/brachialis_tetra.png $out/place.png"
echo "Not built yet: wrap, simulate, run (see README, Status)."
