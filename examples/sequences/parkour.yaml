# Parkour: trot, jump onto a 10 cm step, trot, jump over a 30 cm gap (down off the step; every foot
# clears it), trot.
# 0.9 m for the gap jump: the gap must fit between the front feet's last stance and the rear feet's
# touchdown (less ReferenceConfig.touchdown_margin), which a 0.8 m jump leaves no room for. Both jumps
# are entered from a crouch at the end of the trot before them (ReferenceConfig.jump_crouch_max).
primitives:
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: jump, distance: 0.6, height: 0.10}
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: jump, distance: 0.9, gap: 0.3, height: -0.10}
  - {type: trot, duration: 2.0, speed: 0.8}
  - {type: stand, duration: 0.5}
