# The paper's workflow on real, segmentation-derived anatomy: the BodyParts3D right arm
# (sample_data/bodyparts3d/, millimetres, CC-BY-SA 2.1 JP: see its README). `make demo-real` runs
# it into build/arm_bodyparts3d/:
#   tetra both biceps heads and the brachialis straight from the scan meshes -> place the
#   brachialis against the humerus and the forearm bones -> place the long head against the
#   humerus, the radius and the placed brachialis, then the short head against the humerus and
#   both placed muscles -> a scripted sculpt
#   op pushing the long head's belly into its neighbours -> sculpt-resolve -> wrap the long head to
#   its sculpted rest shape -> simulate the contraction of all three while the radius and ulna
#   flex 90 degrees about the elbow axis fitted to the humerus' trochlea and capitulum.
#   muscle run pipelines/arm_bodyparts3d.yaml             # a second run skips every step
#   muscle run pipelines/arm_bodyparts3d.yaml --dry-run   # the same as shell commands
# Every length in this file and the constraint files is in mm (the meshes' unit); the cages carry
# their unit, so only the steps that read the STL meshes first say --units mm.
version: 1
description: The BodyParts3D right arm, from scan meshes to contracting biceps heads and brachialis.
index: ${out}/index.html
vars:
  out: build/arm_bodyparts3d
  data: sample_data/bodyparts3d
  tets: 2000

steps:
  # 1. check the inputs: shells, self-intersections and slivers, and what tetra does about them
  - run: check
    tag: inputs
    in: [ "${data}/FMA37686.stl", "${data}/FMA37684.stl", "${data}/FMA37668.stl", "${data}/FMA23130.stl",
          "${data}/FMA23464.stl", "${data}/FMA23467.stl", "${data}/place_long.json", "${data}/place_short.json",
          "${data}/place_brachialis.json", "${data}/simulate_arm.json", "${data}/activation.json" ]
    units: mm
    stdout: ${out}/check.txt

  # 2. tetra from the raw scan meshes; tendons where the muscle is thin (--tendon auto)
  - run: tetra
    tag: long
    in: ${data}/FMA37686.stl
    out: ${out}/long.vtu
    units: mm
    target-tets: ${tets}
    tendon: auto
    report: ${out}/long_tetra.json
    preview: ${out}/long_tetra.png

  - run: tetra
    tag: short
    in: ${data}/FMA37684.stl
    out: ${out}/short.vtu
    units: mm
    target-tets: ${tets}
    tendon: auto
    report: ${out}/short_tetra.json
    preview: ${out}/short_tetra.png

  - run: tetra
    tag: brachialis
    in: ${data}/FMA37668.stl
    out: ${out}/brachialis.vtu
    units: mm
    target-tets: ${tets}
    tendon: auto
    report: ${out}/brachialis_tetra.json
    preview: ${out}/brachialis_tetra.png

  # 3. placement, one muscle at a time against the bones and the muscles already placed (each a
  #    grid SDF: see muscle_cli/workflows/colliders.py): the brachialis held where it arises from
  #    the humerus and at the ulna, then each biceps head's origin moved 5 mm up; run until at rest
  #    (mass damping settles it in seconds). Segmented from one scan, these meshes touch each
  #    other and the bones over thousands of vertices (overlapping by up to 0.73 mm): the paper's
  #    1 mm offset hull would push each muscle 1 mm off everything it touches, and the pushes add
  #    up (the brachialis moved 5.3 mm at the elbow into the long head, which then could not
  #    settle), so the hull here is 0.2 mm; the contact ramp eases the overlaps out over 0.1 s.
  #    Attachments (render vertices in a tet with a hard node) do not collide with other muscles:
  #    the heads share their distal tendon, and their scans overlap there by up to 2 mm.
  - run: place
    tag: brachialis_placed
    in: ${brachialis.out}
    constraints: ${data}/place_brachialis.json
    bone: [ "${data}/FMA23130.stl", "${data}/FMA23464.stl", "${data}/FMA23467.stl" ]
    material: fixed_corotated
    collision-offset: 0.2         # mm (the run's unit, the cages' marker), see above
    settle: auto
    damping-mass: 5
    tol: 0.001
    out: ${out}/brachialis_placed.vtu
    render-out: ${out}/brachialis_placed.obj
    report: ${out}/place_brachialis.json
    preview: ${out}/place_brachialis.png

  - run: place
    tag: long_placed
    in: ${long.out}
    constraints: ${data}/place_long.json
    bone: [ "${data}/FMA23130.stl", "${data}/FMA23464.stl" ]
    muscle: ${brachialis_placed.out}
    material: fixed_corotated
    collision-offset: 0.2         # mm (the run's unit, the cages' marker), see above
    settle: auto
    damping-mass: 5
    tol: 0.001
    out: ${out}/long_placed.vtu
    render-out: ${out}/long_placed.obj
    report: ${out}/place_long.json
    preview: ${out}/place_long.png

  - run: place
    tag: short_placed
    in: ${short.out}
    constraints: ${data}/place_short.json
    bone: ${data}/FMA23130.stl
    muscle: [ "${brachialis_placed.out}", "${long_placed.out}" ]
    material: fixed_corotated
    collision-offset: 0.2         # mm (the run's unit, the cages' marker), see above
    settle: auto
    damping-mass: 5
    tol: 0.001
    out: ${out}/short_placed.vtu
    render-out: ${out}/short_placed.obj
    report: ${out}/place_short.json
    preview: ${out}/place_short.png

  # 4. a scripted sculpt op pushing the long head's belly 4 mm back into the brachialis, then
  #    stop every sculpted vertex at the first collider it meets, 0.2 mm short (the offset hull)
  - run: brush
    tag: sculpt
    in: ${long_placed.render-out}
    out: ${out}/long_sculpt.obj
    units: mm
    center: -209,-72,1140
    radius: 25
    amount: 4
    direction: 0,1,0

  - run: sculpt-resolve
    tag: resolved
    in:
      - ${long_placed.render-out}
      - ${sculpt.out}
    out: ${out}/long_resolved.obj
    collider:
      - ${brachialis_placed.render-out}
      - ${short_placed.render-out}
      - ${data}/FMA23130.stl
    units: mm
    offset: 0.2
    report: ${out}/resolve.json

  # 5. the sculpted shape becomes the long head's new rest shape
  - run: wrap
    tag: rest
    in: ${long_placed.out}
    from: ${long_placed.render-out}
    to: ${resolved.out}
    out: ${out}/long_rest.vtu
    report: ${out}/wrap.json
    preview: ${out}/wrap.png

  # 6. contraction of the three: the short head tied into the long head's distal tendon and the
  #    heads to each other (fascia), the brachialis gliding on the humerus, the radius and ulna
  #    flexing 90 degrees about the elbow axis with the insertions riding on them
  - run: simulate
    tag: sim
    in:
      - ${rest.out}
      - ${short_placed.out}
      - ${brachialis_placed.out}
    name: [long, short, brachialis]
    constraints: ${data}/simulate_arm.json
    activation: ${data}/activation.json
    bone: [ "${data}/FMA23130.stl", "${data}/FMA23464.stl", "${data}/FMA23467.stl" ]
    fps: 12
    out: ${out}/sim
    report: ${out}/simulate.json
    preview: ${out}/simulate.png
    plot: ${out}/simulate_plot.png
    collision-offset: 0.2         # mm: the placements' 0.2 mm hull (with 1 mm, every vertex placed
                                  # 0.2-1 mm from a bone is pushed at step 1: 81 of 100 steps
                                  # unconverged against 3, and twice the time)
    muscle-collisions: false
