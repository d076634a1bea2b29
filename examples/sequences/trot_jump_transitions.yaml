# Transitions between trotting and jumping (report Fig. 9)
start: {speed: 0.0}
primitives:
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: jump, distance: 0.5}
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: jump, distance: 0.4, repeat: 2}
  - {type: trot, duration: 2.0, speed: 0.6}
  - {type: stand, duration: 0.5}
