# Continuous jumping: five pronks with optimised landing transitions between them (report Fig. 8)
primitives:
  - {type: stand, duration: 0.5}
  - {type: jump, distance: 0.4, repeat: 3}
  - {type: jump, distance: 0.5, repeat: 2}
  - {type: stand, duration: 0.5}
