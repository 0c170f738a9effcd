# The sample arm workflow (pipelines/demo.sh, step for step) as a muscle run spec.
#   muscle run pipelines/arm.yaml                 # into build/arm/; a second run skips every step
#   muscle run pipelines/arm.yaml --dry-run       # the same as shell commands
#   muscle run pipelines/arm.yaml -j 2 --set vars.out=build/arm_fast --set vars.tets=500
# Paths are relative to the folder muscle run starts in (the repository root). In YAML's [a, b]
# lists a ${...} must be quoted ("${x.out}"): a block list (- item per line) needs no quotes.
# wrap and simulate come next: each is one more step below, reading ${resolved.out} and ${placed.out}.
version: 1
vars:
  out: build/arm
  tets: 2000

steps:
  # 1. check the sample inputs
  - run: check
    tag: inputs
    in: [sample_data/humerus.obj, sample_data/forearm.obj, sample_data/biceps.obj, sample_data/brachialis.obj,
         sample_data/place_biceps.json, sample_data/simulate_arm.json, sample_data/activation.json]
    stdout: ${out}/check.txt

  # 2. tetra: cages for the biceps and the brachialis
  - run: tetra
    tag: biceps
    in: sample_data/biceps.obj
    out: ${out}/biceps.vtu
    target-tets: ${tets}
    report: ${out}/biceps_tetra.json
    preview: ${out}/biceps_tetra.png

  - run: tetra
    tag: brachialis
    in: sample_data/brachialis.obj
    out: ${out}/brachialis.vtu
    target-tets: ${tets}
    report: ${out}/brachialis_tetra.json
    preview: ${out}/brachialis_tetra.png

  # 3. place the biceps against the humerus (SDF) and the brachialis (BVH)
  - run: place
    tag: placed
    in: ${biceps.out}
    constraints: sample_data/place_biceps.json
    bone: sample_data/humerus.obj
    muscle: ${brachialis.out}
    out: ${out}/biceps_placed.vtu
    render-out: ${out}/biceps_placed.obj
    report: ${out}/place.json
    preview: ${out}/place.png

  # 4. a scripted sculpt op pushing the placed biceps back towards the brachialis, then resolve
  - run: brush
    tag: sculpt
    in: ${placed.render-out}
    out: ${out}/biceps_sculpt.obj
    center: 0.0,0.022,-0.215
    radius: 0.025
    amount: -0.006
    direction: 0,1,0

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
