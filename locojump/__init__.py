"""LocoJump: controlled versatile jumping from locomotion for the Unitree Go2.

Data flow: reference -> tracker -> env (observations) -> policy -> residual -> controller -> sim.
"""

__version__ = "0.1.0"

LEG_NAMES = ("FL", "FR", "RL", "RR")
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in LEG_NAMES for part in ("hip", "thigh", "calf"))
