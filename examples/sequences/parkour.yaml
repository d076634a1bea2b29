# Parkour: trot, jump onto a 10 cm step, trot, jump over a 30 cm gap (down off the step; every foot
# clears it), trot
primitives:
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: jump, distance: 0.65, height: 0.10}
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: jump, distance: 0.8, gap: 0.3, height: -0.10}
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: stand, duration: 0.5}
