# Continuous jumping: five pronks with optimised landing transitions between them (report Fig. 8).
# 0.2 m each: the feet stay planted through a landing transition and the next take-off (~0.5 s), and
# at longer jumps (higher speed) the rear feet run out of reach; longer ones are for the residual policy.
primitives:
  - {type: stand, duration: 0.5}
  - {type: jump, distance: 0.2, repeat: 5}
  - {type: stand, duration: 0.5}
