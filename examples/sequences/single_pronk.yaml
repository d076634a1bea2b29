# One pronk from standing and back to standing (report Figs. 5/6; compare with --no-optimize-transitions)
primitives:
  - {type: stand, duration: 0.5}
  - {type: jump, distance: 0.4}
  - {type: stand, duration: 1.0}
