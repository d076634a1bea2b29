# One trotting run: accelerate, cruise, stop (report Fig. 7)
primitives:
  - {type: stand, duration: 0.5}
  - {type: trot, duration: 3.0, speed: 1.0}
  - {type: stand, duration: 0.5}
