# The paper's workflow on the sample arm (`make demo` runs it into build/arm/):
#   tetra both muscles -> place the brachialis out of the humerus -> place the biceps against the
#   humerus and the brachialis -> a scripted sculpt op towards the brachialis -> sculpt-resolve ->
#   wrap the biceps to its sculpted rest shape -> simulate the contraction of both, with fascia,
#   while the forearm flexes 90 degrees.
#   muscle run pipelines/arm.yaml                 # into build/arm/; a second run skips every step
#   muscle run pipelines/arm.yaml --dry-run       # the same as shell commands
#   muscle run pipelines/arm.yaml -j 2 --set vars.out=build/arm_fast --set vars.tets=1000
# Paths are relative to the folder muscle run starts in (the repository root). In YAML's [a, b]
# lists a ${...} must be quoted ("${x.out}"): a block list (- item per line) needs no quotes.
version: 1
description: The sample arm, from templates to a contracting biceps and brachialis.
index: ${out}/index.html
vars:
  out: build/arm
  tets: 2000

steps:
  # 1. check the sample inputs
  - run: check
    tag: inputs
    in: [sample_data/humerus.obj, sample_data/forearm.obj, sample_data/biceps.obj, sample_data/brachialis.obj,
         sample_data/place_biceps.json, sample_data/place_brachialis.json, sample_data/simulate_arm.json,
         sample_data/activation.json]
    stdout: ${out}/check.txt

  # 2. tetra: cages that enclose the render meshes (no extrapolated render vertices)
  - run: tetra
    tag: biceps
    in: sample_data/biceps.obj
    out: ${out}/biceps.vtu
    target-tets: ${tets}
    enclose: true
    report: ${out}/biceps_tetra.json
    preview: ${out}/biceps_tetra.png

  - run: tetra
    tag: brachialis
    in: sample_data/brachialis.obj
    out: ${out}/brachialis.vtu
    target-tets: ${tets}
    enclose: true
    report: ${out}/brachialis_tetra.json
    preview: ${out}/brachialis_tetra.png

  # 3. place the brachialis out of the humerus it sinks into (ends held; fixed corotated: StVK
  #    inverts tets of this thin muscle under the contact push)
  - run: place
    tag: brachialis_placed
    in: ${brachialis.out}
    constraints: sample_data/place_brachialis.json
    bone: sample_data/humerus.obj
    material: fixed_corotated
    out: ${out}/brachialis_placed.vtu
    render-out: ${out}/brachialis_placed.obj
    report: ${out}/place_brachialis.json
    preview: ${out}/place_brachialis.png

  # 4. place the biceps against the humerus (SDF) and the placed brachialis (BVH)
  - run: place
    tag: placed
    in: ${biceps.out}
    constraints: sample_data/place_biceps.json
    bone: sample_data/humerus.obj
    muscle: ${brachialis_placed.out}
    out: ${out}/biceps_placed.vtu
    render-out: ${out}/biceps_placed.obj
    report: ${out}/place.json
    preview: ${out}/place.png

  # 5. a scripted sculpt op pushing the placed biceps back towards the brachialis, then resolve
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
      - ${brachialis_placed.render-out}
      - sample_data/humerus.obj
    offset: 0.001
    report: ${out}/resolve.json

  # 6. the sculpted shape becomes the biceps' new rest shape
  - run: wrap
    tag: rest
    in: ${placed.out}
    from: ${placed.render-out}
    to: ${resolved.out}
    out: ${out}/biceps_rest.vtu
    report: ${out}/wrap.json
    preview: ${out}/wrap.png

  # 7. contraction of both muscles: fascia ties, the brachialis gliding on the humerus, the
  #    forearm flexing 90 degrees with both insertions riding on it
  - run: simulate
    tag: sim
    in:
      - ${rest.out}
      - ${brachialis_placed.out}
    name: [biceps, brachialis]
    constraints: sample_data/simulate_arm.json
    activation: sample_data/activation.json
    bone: [sample_data/humerus.obj, sample_data/forearm.obj]
    fps: 12
    out: ${out}/sim
    usd: ${out}/arm.usdc
    report: ${out}/simulate.json
    preview: ${out}/simulate.png
    plot: ${out}/simulate_plot.png
