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

With `cfg.control.delta_liftoff` > 0 (seconds per output unit; 0, the default, leaves it out) the policy
has one more output, the last: a lift-off timing offset. The residual cannot move WHEN a leg lifts off (the
controller's schedule is the reference's contact flags at the tracker's pointer; touchdowns already adapt,
through the tracker's hold/skip rule), so this output shifts every leg's lift-offs in the controller's
schedule by k = round(delta_liftoff * a / physics_dt) reference entries, earlier for k > 0 and later for
k < 0 (gait.liftoff_shifted_flags), touchdowns unchanged. It is no residual entry: its column of
`residual_map` is zero.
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
MAX_LIFTOFF_SHIFT = 20
"""Most reference entries (2 ms each) a lift-off may move: the shifted schedule is exact only while every
stance and swing phase is longer than the shift (references' are >= 50 entries), and a lift-off later by
|k| must not make the tracker's skip rule fire (it looks `touchdown_window` = 25 entries ahead)."""


def _scales(control: object) -> dict[str, float]:
    return {"pos": float(control.delta_pos), "rpy": float(control.delta_rpy), "vel": float(control.delta_vel),
            "omega": float(control.delta_omega), "feet": float(control.delta_feet),
            "feet_z": float(control.delta_feet_z)}


def _foot_scale(s: dict[str, float], axis: int) -> float:
    return s["feet_z"] if axis == 2 else s["feet"]


def num_liftoff_outputs(control: object) -> int:
    """1 where `cfg.control.delta_liftoff` > 0 (the policy's last output is the lift-off offset), else 0.
    Configs from before the field have none: 0."""
    return int(float(getattr(control, "delta_liftoff", 0.0)) > 0.0)


def liftoff_scale(control: object, physics_dt: float) -> float:
    """Reference entries per policy output unit of the lift-off offset, `delta_liftoff / physics_dt` (0: no
    such output); a one-line error for a delta_liftoff that is negative or moves lift-offs by more than
    MAX_LIFTOFF_SHIFT entries at the clip."""
    delta = float(getattr(control, "delta_liftoff", 0.0))
    clip = float(control.action_clip)
    limit = MAX_LIFTOFF_SHIFT * physics_dt / clip
    if not 0.0 <= delta <= limit * (1.0 + 1e-9):     # not-in-range also catches a NaN
        raise ValueError(f"cfg.control.delta_liftoff {delta} s is out of range; allowed: 0 (off) to {limit:.4g} s "
                         f"(at most {MAX_LIFTOFF_SHIFT} reference entries of {physics_dt} s at action_clip {clip})")
    return delta / physics_dt


def liftoff_shift(action: torch.Tensor, scale: float) -> torch.Tensor:
    """[N] int32 reference entries from the lift-off output [N] (clipped, filtered): round(scale * action),
    halves to even (torch.round)."""
    return torch.round(action * scale).to(torch.int32)


def residual_map(control: object) -> torch.Tensor:
    """[RESIDUAL_SIZE, num_actions] float32: residual = residual_map @ action, from `cfg.control`'s
    `action_space` and `delta_*` scales; with `delta_liftoff` > 0 a last, zero column for the lift-off
    output (`liftoff_shift` reads it)."""
    out = _residual_columns(control)
    return torch.cat([out, torch.zeros(RESIDUAL_SIZE, num_liftoff_outputs(control))], dim=1)


def _residual_columns(control: object) -> torch.Tensor:
    """The residual map of the action space's own outputs (`residual_map` without a lift-off column)."""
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
