"""What a policy output means: the linear map from policy units to the controller's residual.

The residual is report section II.E's [dx_ref, dr]: d pos, d rpy, d vel, d omega on the reference state
(12) and d position on the four swing landing targets (4 feet x 3, in LEG_NAMES order), all in the world
frame. `cfg.control.action_space` picks which of those the policy sets:
- "full": all 24, one policy output each;
- "sagittal": the 10 of the x-z plane the references move in (they run along world x): x, z and pitch
  and their rates, and the x and z of the front and of the hind feet, the left and right foot of a pair
  moved together (a mirrored gait). Lateral, roll and yaw residuals are then zero.
A policy output of 1 moves its entries by the `cfg.control.delta_*` scales: a foot's x and y by
`delta_feet`, its z by `delta_feet_z`. The vertical scale is its own because a landing target's height
does not move where the foot lands (the terrain does), only when: a target below the ground touches down
early and the tracker skips reference ahead, one above it touches down late and the tracker holds.
"""

from __future__ import annotations

import torch

from locojump import LEG_NAMES

RESIDUAL_SIZE = 24
"""d pos 3, d rpy 3, d vel 3, d omega 3 on the reference; 4 feet x 3 on the landing targets."""
_STATE_BLOCKS = ("pos", "rpy", "vel", "omega")   # 3 entries each, in this order
_FOOT_OFFSET = 12

# (what the output moves, its residual entries); an entry is (block, axis) of the state or (legs, axis)
_SAGITTAL = (
    ("pos", 0), ("pos", 2), ("rpy", 1), ("vel", 0), ("vel", 2), ("omega", 1),
    (("FL", "FR"), 0), (("FL", "FR"), 2), (("RL", "RR"), 0), (("RL", "RR"), 2),
)
ACTION_SPACES = ("full", "sagittal")


def _scales(control: object) -> dict[str, float]:
    return {"pos": float(control.delta_pos), "rpy": float(control.delta_rpy), "vel": float(control.delta_vel),
            "omega": float(control.delta_omega), "feet": float(control.delta_feet),
            "feet_z": float(control.delta_feet_z)}


def _foot_scale(s: dict[str, float], axis: int) -> float:
    return s["feet_z"] if axis == 2 else s["feet"]


def residual_map(control: object) -> torch.Tensor:
    """[RESIDUAL_SIZE, num_actions] float32: residual = residual_map @ action, from `cfg.control`'s
    `action_space` and `delta_*` scales."""
    space = control.action_space
    if space not in ACTION_SPACES:
        raise ValueError(f"cfg.control.action_space {space!r} is unknown; allowed: {', '.join(ACTION_SPACES)}")
    s = _scales(control)
    if space == "full":
        per_entry = [s[block] for block in _STATE_BLOCKS for _ in range(3)]
        per_entry += [_foot_scale(s, axis) for _ in LEG_NAMES for axis in range(3)]
        return torch.diag(torch.tensor(per_entry, dtype=torch.float32))
    out = torch.zeros(RESIDUAL_SIZE, len(_SAGITTAL))
    for col, (what, axis) in enumerate(_SAGITTAL):
        if isinstance(what, str):
            out[3 * _STATE_BLOCKS.index(what) + axis, col] = s[what]
        else:
            for leg in what:
                out[_FOOT_OFFSET + 3 * LEG_NAMES.index(leg) + axis, col] = _foot_scale(s, axis)
    return out
