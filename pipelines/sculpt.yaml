# A scripted sculpt of the brachialis that stops at the humerus (the README's brush and
# sculpt-resolve example as a spec; a few seconds). From the repository root:
#   muscle run pipelines/sculpt.yaml                               # into build/sculpt/
#   muscle run pipelines/sculpt.yaml --set sculpt.amount=-0.004    # re-runs brush and resolve only
version: 1
vars:
  out: build/sculpt
steps:
  - run: check
    tag: inputs
    in: [sample_data/brachialis.obj, sample_data/humerus.obj]
    stdout: ${out}/check.txt

  - run: brush
    tag: sculpt
    in: sample_data/brachialis.obj
    out: ${out}/brachialis_s2.obj
    center: 0.0,0.02,-0.22
    radius: 0.03
    amount: -0.006
    direction: 0,1,0
    report: ${out}/brush.json

  - run: sculpt-resolve
    tag: resolved
    in:
      - sample_data/brachialis.obj
      - ${sculpt.out}
    out: ${out}/brachialis_resolved.obj
    collider: sample_data/humerus.obj
    offset: 0.0005
    report: ${out}/resolve.json
