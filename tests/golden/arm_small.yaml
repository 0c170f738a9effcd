# The reduced arm pipeline of the golden regression (tests/test_golden.py; `make golden`
# regenerates tests/golden/arm_small/ from it). The steps of pipelines/arm.yaml, smaller: ~500
# and ~300 tets, 30 placement steps, no previews. Run from the repository root:
#   muscle run tests/golden/arm_small.yaml --set vars.out=/tmp/golden
version: 1
vars:
  out: build/golden
steps:
  - run: tetra
    tag: biceps
    in: sample_data/biceps.obj
    out: ${out}/biceps.vtu
    target-tets: 500           # 300 leaves no cage node inside place_biceps.json's insertion sphere
    report: ${out}/biceps_tetra.json

  - run: tetra
    tag: brachialis
    in: sample_data/brachialis.obj
    out: ${out}/brachialis.vtu
    target-tets: 300
    report: ${out}/brachialis_tetra.json

  - run: place
    tag: placed
    in: ${biceps.out}
    constraints: sample_data/place_biceps.json
    bone: sample_data/humerus.obj
    muscle: ${brachialis.out}
    out: ${out}/biceps_placed.vtu
    render-out: ${out}/biceps_placed.obj
    dt: 0.02
    duration: 0.6              # the keys end at 0.5 s
    report: ${out}/place.json

  - run: brush
    tag: sculpt
    in: ${placed.render-out}
    out: ${out}/biceps_sculpt.obj
    center: 0.0,0.022,-0.215
    radius: 0.025
    amount: -0.006
    direction: 0,1,0
    report: ${out}/brush.json

  - run: sculpt-resolve
    tag: resolved
    in:
      - ${placed.render-out}
      - ${sculpt.out}
    out: ${out}/biceps_resolved.obj
    collider:
      - ${brachialis.render}
      - sample_data/humerus.obj
    offset: 0.001
    report: ${out}/resolve.json
