# Transitions between trotting and jumping (report Fig. 9): trot -> jump -> trot -> two jumps -> trot.
start: {speed: 0.0}
primitives:
  - {type: trot, duration: 2.0, speed: 0.6}
  - {type: jump, distance: 0.3}
  - {type: trot, duration: 2.0, speed: 0.6}
  - {type: jump, distance: 0.3, repeat: 2}
  - {type: trot, duration: 2.0, speed: 0.4}
  - {type: stand, duration: 0.5}
