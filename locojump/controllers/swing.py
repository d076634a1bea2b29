"""Swing legs: Raibert foot placement, a smooth swing curve, leg IK and a joint PD, batched in torch.

The pure kernels (`raibert_foothold`, `swing_trajectory`, `terrain_swing_shape`, `swing_joint_pd`) keep
no state. The thin `SwingLegController` composes them as CAJun's Raibert swing-leg controller does:
foothold -> point on the swing curve -> IK -> joint PD; its one piece of state is where each foot lifted
off, the start of its curve.
All positions are in the world frame unless a name says base.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from locojump.assets.go2_description import FOOT_RADIUS, Go2Description
from locojump.controllers.gait import LegSchedule
from locojump.controllers.kinematics import Go2LegKinematics

# CAJun clips the Raibert landing offset to +-0.15 m forward and +-0.08 m sideways of the hip.
LANDING_CLIP_X = 0.15
LANDING_CLIP_Y = 0.08
# The velocity-error gain of Raibert's formula as motion_imitation's swing controller sets it
# (0.01 * 3); CAJun itself uses only the v T / 2 term, i.e. a gain of 0.
RAIBERT_VELOCITY_GAIN = 0.03
# CAJun lifts swing feet to 0.15 m above the ground; we measure clearance from the foot centre at the
# higher end of the swing, which on flat ground sits one foot radius above the ground.
SWING_CLEARANCE = 0.15 - FOOT_RADIUS


def _per_leg(value: torch.Tensor | float, like: torch.Tensor) -> torch.Tensor:
    """Broadcast a float, [B] or [B,4] quantity to [B,4] like `like[..., 0]`."""
    target = like.shape[:-1]
    if not torch.is_tensor(value):   # a fill, not as_tensor: no host-to-device copy (CUDA-graph capture)
        return like.new_full(target, float(value))
    value = value.to(dtype=like.dtype, device=like.device)
    if value.dim() == len(target) - 1 and value.dim() > 0:  # [B] -> [B,1]
        value = value.unsqueeze(-1)
    return value.expand(target)


def _per_leg_vector(vector: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Broadcast a [B,3] (whole body) or [B,4,3] (per leg) vector to [B,4,3]."""
    return vector.unsqueeze(-2).expand_as(like) if vector.dim() == like.dim() - 1 else vector.expand_as(like)


def raibert_foothold(
    hip_pos_world: torch.Tensor,
    base_vel: torch.Tensor,
    desired_vel: torch.Tensor,
    stance_duration: torch.Tensor | float,
    ground_height: torch.Tensor | float = 0.0,
    k_v: float = RAIBERT_VELOCITY_GAIN,
    clip_x: float = LANDING_CLIP_X,
    clip_y: float = LANDING_CLIP_Y,
    foot_height_above_ground: float = 0.0,
) -> torch.Tensor:
    """Landing target [B,4,3] of each swing foot: under the hip, ahead by half the stance stride.

    Raibert's rule, horizontal only: offset = v T_stance / 2 + k_v (v - v_des), so that the hip passes over
    the foot halfway through the coming stance, the second term stepping further when the body moves faster
    than wanted. The offset is clipped to +-clip_x, +-clip_y (world x, y, as CAJun does) and added to the
    hip's ground projection. z is `ground_height` (float, [B] or [B,4]) plus `foot_height_above_ground`
    (the foot radius, when the target is a foot centre, plus any landing clearance).

    hip_pos_world [B,4,3]; base_vel and desired_vel world-frame [B,3] or per-leg (hip velocities, which
    include the yaw-rate term) [B,4,3]; stance_duration float, [B] or [B,4] seconds.
    """
    velocity = _per_leg_vector(base_vel, hip_pos_world)[..., :2]
    desired = _per_leg_vector(desired_vel, hip_pos_world)[..., :2]
    stance = _per_leg(stance_duration, hip_pos_world).unsqueeze(-1)
    offset = velocity * stance / 2 + k_v * (velocity - desired)
    offset = torch.stack([offset[..., 0].clamp(-clip_x, clip_x), offset[..., 1].clamp(-clip_y, clip_y)], -1)
    height = _per_leg(ground_height, hip_pos_world) + foot_height_above_ground
    return torch.cat([hip_pos_world[..., :2] + offset, height.unsqueeze(-1)], dim=-1)


def _smoothstep(s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """3 s^2 - 2 s^3 and its derivative: 0 -> 1 with zero slope at both ends (CAJun's cubic Bezier)."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


def swing_trajectory(
    start: torch.Tensor,
    target: torch.Tensor,
    progress: torch.Tensor,
    clearance: torch.Tensor | float,
    apex_min: torch.Tensor | None = None,
    rise_end: torch.Tensor | float = 0.5,
    fall_start: torch.Tensor | float = 0.5,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Point on the swing curve and its derivative w.r.t. progress, both [B,4,3].

    xy moves from start to target along a smoothstep of the progress s in [0,1] (clamped). z rises on a
    smoothstep from the start height to apex = max(start z, target z) + clearance over s in [0, rise_end],
    stays there until `fall_start`, then falls on another smoothstep to the target height (both 1/2 by
    default: no plateau). `apex_min` [B,4], when given, raises the apex to at least that height (see
    `terrain_swing_shape`). Position and velocity are continuous; the vertical (and horizontal) velocity
    is zero at lift-off, on the apex and at touch-down, and z never exceeds the apex. Divide the
    derivative by the swing duration for a velocity in m/s.
    """
    s = progress.clamp(0.0, 1.0)
    blend, dblend = _smoothstep(s)
    xy = start[..., :2] + (target[..., :2] - start[..., :2]) * blend.unsqueeze(-1)
    dxy = (target[..., :2] - start[..., :2]) * dblend.unsqueeze(-1)
    z0, z1 = start[..., 2], target[..., 2]
    apex = torch.maximum(z0, z1) + _per_leg(clearance, start)
    if apex_min is not None:
        apex = torch.maximum(apex, apex_min)
    rise_end, fall_start = _per_leg(rise_end, start), _per_leg(fall_start, start)
    rising, falling = s < rise_end, s >= fall_start
    u = torch.where(rising, s / rise_end,
                    torch.where(falling, (s - fall_start) / (1.0 - fall_start), torch.zeros_like(s)))
    rate = torch.where(rising, 1.0 / rise_end, torch.where(falling, 1.0 / (1.0 - fall_start), torch.zeros_like(s)))
    part_blend, part_dblend = _smoothstep(u)
    z_from = torch.where(rising, z0, apex)
    z_to = torch.where(rising, apex, torch.where(falling, z1, apex))
    z = z_from + (z_to - z_from) * part_blend
    dz = (z_to - z_from) * part_dblend * rate
    return torch.cat([xy, z.unsqueeze(-1)], -1), torch.cat([dxy, dz.unsqueeze(-1)], -1)


def _progress_at_fraction(fraction: torch.Tensor) -> torch.Tensor:
    """The progress s at which the smoothstep xy blend 3 s^2 - 2 s^3 has covered `fraction` of the path."""
    return 0.5 - torch.sin(torch.asin((1.0 - 2.0 * fraction.clamp(0.0, 1.0)).clamp(-1.0, 1.0)) / 3.0)


def terrain_swing_shape(
    start_z: torch.Tensor,
    target_ground_z: torch.Tensor,
    path_ground_z: torch.Tensor,
    path_fraction: torch.Tensor,
    clearance: torch.Tensor | float,
    obstacle_clearance: float,
    tolerance: float = 0.005,
    rise_min: float = 0.25,
    fall_max: float = 0.8,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(apex_min, rise_end, fall_start), each [B,4], of `swing_trajectory` for a swing over uneven ground.

    start_z [B,4]: foot centre at lift-off; target_ground_z [B,4]: ground + foot radius at the landing
    point (not the target itself, which a late leg moves below the ground); path_ground_z [B,4,K]: ground
    + foot radius at `path_fraction` [K] ((k + 1/2) / K, k < K) of the straight xy path from start to
    landing. Where the path crosses ground above the start (a step up), the foot must be at its apex
    before the sample before it; where it crosses ground above the landing (the near edge of a gap or of
    a step down), it stays at the apex until the sample after it. The apex is then at least
    max(clearance, `obstacle_clearance`) over the highest ground crossed. On flat ground nothing changes
    (apex_min -inf, no plateau). Why: a pronk flight's low swing (3 cm) started its fall halfway along,
    and the rear feet of the parkour gap jump struck the gap's near edge, pitching the body 30 deg
    nose-down before touchdown.
    """
    clearance = _per_leg(clearance, start_z.unsqueeze(-1)).clamp(min=obstacle_clearance)
    high_start = path_ground_z > (start_z + tolerance).unsqueeze(-1)
    high_target = path_ground_z > (target_ground_z + tolerance).unsqueeze(-1)
    step = 1.0 / path_fraction.numel()   # the spacing of the evenly spaced samples
    ones, zeros = torch.ones_like(path_ground_z), torch.zeros_like(path_ground_z)
    first_high = torch.where(high_start, path_fraction * ones, ones).amin(dim=-1)
    last_high = torch.where(high_target, path_fraction * ones, zeros).amax(dim=-1)
    rises_over, falls_past = high_start.any(dim=-1), high_target.any(dim=-1)
    rise_end = torch.where(rises_over,
                           _progress_at_fraction(first_high - step).clamp(rise_min, 0.5),
                           torch.full_like(start_z, 0.5))
    fall_start = torch.where(falls_past,
                             _progress_at_fraction(last_high + step).clamp(0.5, fall_max),
                             torch.full_like(start_z, 0.5))
    apex_min = torch.where(rises_over | falls_past, path_ground_z.amax(dim=-1) + clearance,
                           torch.full_like(start_z, -torch.inf))
    return apex_min, rise_end, fall_start


def swing_joint_pd(
    q: torch.Tensor,
    dq: torch.Tensor,
    q_des: torch.Tensor,
    dq_des: torch.Tensor,
    kp: torch.Tensor | float,
    kd: torch.Tensor | float,
) -> torch.Tensor:
    """Joint PD torque kp (q_des - q) + kd (dq_des - dq): positive when the joint lags its target."""
    return kp * (q_des - q) + kd * (dq_des - dq)


@dataclass  # not frozen: task configs set its fields one by one, legged_gym style
class SwingLegConfig:
    """Gains and shape of the swing. Joint gains are CAJun's swing-leg PD gains."""

    kp: float = 30.0                       # N m / rad
    kd: float = 1.0                        # N m s / rad
    clearance: float = SWING_CLEARANCE     # m above the higher end of the swing, foot centre
    raibert_velocity_gain: float = RAIBERT_VELOCITY_GAIN
    landing_clip_x: float = LANDING_CLIP_X
    landing_clip_y: float = LANDING_CLIP_Y
    landing_clearance: float = 0.0         # m the foot aims above the ground (CAJun's default is 0)
    # over a step or a gap's edge: the apex clears the highest ground the path crosses by at least this
    obstacle_clearance: float = 0.06
    terrain_samples: int = 8               # points along the swing path where the ground is read
    track_swing_velocity: bool = True      # feed the curve's joint velocity forward (else dq_des = 0)
    jacobian_damping: float = 1e-3         # m, damping of the least-squares dq_des = J^+ v near singularity
    clip_to_torque_limits: bool = True


class SwingCommand(NamedTuple):
    """Output of one SwingLegController step; joint quantities are [B,12] in JOINT_NAMES order."""

    torque: torch.Tensor           # PD torque on swing legs, 0 on stance legs
    q_des: torch.Tensor
    dq_des: torch.Tensor
    foot_pos_des: torch.Tensor     # [B,4,3] world, the point on the swing curve now
    foot_target: torch.Tensor      # [B,4,3] world, the landing point
    swing_mask: torch.Tensor       # [B,4] bool, legs the torque applies to


def _damped_solve(jacobian: torch.Tensor, velocity: torch.Tensor, damping: float) -> torch.Tensor:
    """dq = J^T (J J^T + damping^2 I)^-1 v per leg: J^-1 v away from singularities, bounded near them."""
    eye = torch.eye(3, dtype=jacobian.dtype, device=jacobian.device)
    gram = jacobian @ jacobian.transpose(-1, -2) + damping**2 * eye
    # inv_ex, not linalg.solve: batched getrs cannot be captured in a CUDA graph (the Gram matrix is
    # 3x3 and damped, so the explicit inverse is well conditioned)
    return (jacobian.transpose(-1, -2) @ (torch.linalg.inv_ex(gram)[0] @ velocity.unsqueeze(-1))).squeeze(-1)


class SwingLegController:
    """Foothold -> swing curve -> IK -> joint PD for the legs the schedule puts in swing."""

    def __init__(self, num_envs: int, config: SwingLegConfig | None = None,
                 description: Go2Description | None = None, device: torch.device | str = "cpu",
                 dtype: torch.dtype = torch.float32):
        self.config = SwingLegConfig() if config is None else config
        self.kinematics = Go2LegKinematics(description, device=device, dtype=dtype)
        desc = self.kinematics.description
        self.foot_radius = float(desc.foot_radius)
        self.torque_limits = torch.as_tensor(np.asarray(desc.torque_limits), dtype=dtype, device=device)
        self.num_envs = num_envs
        # where along each swing path the ground is read (fractions of the xy path, evenly spaced)
        samples = self.config.terrain_samples
        self.path_fraction = (torch.arange(samples, dtype=dtype, device=device) + 0.5) / samples
        # where each foot lifted off (world); None until the first step or reset sets it
        self.liftoff_pos: torch.Tensor | None = None

    def reset(self, foot_pos_world: torch.Tensor, env_ids: torch.Tensor | None = None) -> None:
        """Take the current foot positions [n,4,3] (world) as lift-off points of the given envs (all)."""
        if env_ids is None:
            if self.liftoff_pos is None:
                self.liftoff_pos = foot_pos_world.clone()
            else:
                self.liftoff_pos.copy_(foot_pos_world)  # keep the address: a captured graph reads it
            return
        if self.liftoff_pos is None:
            self.liftoff_pos = torch.zeros(self.num_envs, 4, 3, dtype=foot_pos_world.dtype,
                                           device=foot_pos_world.device)
        self.liftoff_pos[env_ids] = foot_pos_world

    def reset_masked(self, foot_pos_world: torch.Tensor, mask: torch.Tensor) -> None:
        """Take the foot positions [B,4,3] (world) as lift-off points of the envs of the bool `mask` [B]
        (a masked write: no host sync)."""
        if self.liftoff_pos is None:
            self.liftoff_pos = torch.zeros(self.num_envs, 4, 3, dtype=foot_pos_world.dtype,
                                           device=foot_pos_world.device)
        torch.where(mask[:, None, None], foot_pos_world.to(self.liftoff_pos), self.liftoff_pos, out=self.liftoff_pos)

    def compute(
        self,
        base_pos: torch.Tensor,
        base_rotation: torch.Tensor,
        base_lin_vel: torch.Tensor,
        base_ang_vel: torch.Tensor,
        q: torch.Tensor,
        dq: torch.Tensor,
        schedule: LegSchedule,
        desired_lin_vel: torch.Tensor,
        desired_ang_vel: torch.Tensor | None = None,
        ground_height: torch.Tensor | float | None = None,
        clearance: torch.Tensor | float | None = None,
        target_offset: torch.Tensor | None = None,
        foot_pos_world: torch.Tensor | None = None,
        shoulder_pos_world: torch.Tensor | None = None,
        path_ground_height: Callable[[torch.Tensor], torch.Tensor] | None = None,
    ) -> SwingCommand:
        """One control step. Base state in the world frame: pos [B,3], rotation [B,3,3] (world <- base),
        linear and angular velocity [B,3]; q, dq [B,12] (or [B,4,3]); desired velocities world [B,3].

        Stance legs record their foot as the next lift-off point. `ground_height` (float, [B] or [B,4])
        is where swing feet land; None lands them at the height they lifted off from. `clearance` (float
        or [B]) overrides the config's apex height (a pronk flight wants a low one); `target_offset`
        [B,4,3] shifts the landing targets (the policy's foot residual); `foot_pos_world` and
        `shoulder_pos_world` [B,4,3] are the feet's forward kinematics and the shoulders' world positions
        when the caller already has them. `path_ground_height(xy [B,L,2]) -> [B,L]` reads the terrain
        along each swing path (with `ground_height` given), so the curve clears steps and gap edges
        (`terrain_swing_shape`).
        """
        cfg = self.config
        kin = self.kinematics
        q, dq = q.reshape(*q.shape[:-2], 12) if q.shape[-1] == 3 else q, dq.reshape(q.shape)
        foot_world = (kin.foot_position_in_world(base_pos, base_rotation, q) if foot_pos_world is None
                      else foot_pos_world)
        if self.liftoff_pos is None:
            self.reset(foot_world)
        self.liftoff_pos.copy_(torch.where(schedule.contact.unsqueeze(-1), foot_world, self.liftoff_pos))

        hip_world = (kin.shoulder_position_in_world(base_pos, base_rotation) if shoulder_pos_world is None
                     else shoulder_pos_world)
        lever = hip_world - base_pos.unsqueeze(-2)
        hip_vel = base_lin_vel.unsqueeze(-2) + torch.linalg.cross(base_ang_vel.unsqueeze(-2).expand_as(lever),
                                                                  lever)
        desired_hip_vel = desired_lin_vel.unsqueeze(-2).expand_as(lever)
        if desired_ang_vel is not None:
            desired_hip_vel = desired_hip_vel + torch.linalg.cross(
                desired_ang_vel.unsqueeze(-2).expand_as(lever), lever)
        if ground_height is None:
            ground, above = self.liftoff_pos[..., 2], cfg.landing_clearance
        else:
            ground, above = ground_height, self.foot_radius + cfg.landing_clearance
        target = raibert_foothold(hip_world, hip_vel, desired_hip_vel, schedule.stance_duration, ground,
                                  k_v=cfg.raibert_velocity_gain, clip_x=cfg.landing_clip_x,
                                  clip_y=cfg.landing_clip_y, foot_height_above_ground=above)
        if target_offset is not None:
            target = target + target_offset
        apex = cfg.clearance if clearance is None else clearance
        shape = {}
        if path_ground_height is not None and ground_height is not None:
            start, frac = self.liftoff_pos, self.path_fraction
            xy = start[..., None, :2] + frac[:, None] * (target[..., None, :2] - start[..., None, :2])
            batch, legs, samples = xy.shape[:3]
            path_z = path_ground_height(xy.reshape(batch, legs * samples, 2)).reshape(batch, legs, samples)
            apex_min, rise_end, fall_start = terrain_swing_shape(
                start[..., 2], _per_leg(ground_height, start) + self.foot_radius, path_z + self.foot_radius,
                frac, apex, cfg.obstacle_clearance)
            shape = {"apex_min": apex_min, "rise_end": rise_end, "fall_start": fall_start}
        foot_des, dfoot_ds = swing_trajectory(self.liftoff_pos, target, schedule.swing_progress, apex, **shape)

        rotation_t = base_rotation.transpose(-1, -2).unsqueeze(-3)  # [B,1,3,3] base <- world
        rel = foot_des - base_pos.unsqueeze(-2)
        q_des = kin.ik((rotation_t @ rel.unsqueeze(-1)).squeeze(-1))
        if cfg.track_swing_velocity:
            swing_duration = torch.clamp(schedule.swing_duration, min=torch.finfo(q_des.dtype).eps)
            foot_vel = dfoot_ds / swing_duration.unsqueeze(-1)
            rel_vel = (foot_vel - base_lin_vel.unsqueeze(-2)
                       - torch.linalg.cross(base_ang_vel.unsqueeze(-2).expand_as(rel), rel))
            rel_vel_base = (rotation_t @ rel_vel.unsqueeze(-1)).squeeze(-1)
            dq_des = _damped_solve(kin.jacobian(q_des), rel_vel_base, cfg.jacobian_damping)
        else:
            dq_des = torch.zeros_like(q_des)
        q_des, dq_des = q_des.reshape(q.shape), dq_des.reshape(q.shape)

        swing = ~schedule.contact
        torque = swing_joint_pd(q, dq, q_des, dq_des, cfg.kp, cfg.kd)
        torque = torque * swing.repeat_interleave(3, dim=-1)
        if cfg.clip_to_torque_limits:
            torque = torch.clamp(torque, -self.torque_limits, self.torque_limits)
        return SwingCommand(torque, q_des, dq_des, foot_des, target, swing)
