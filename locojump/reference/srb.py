"""The sagittal single-rigid-body planning model (report section II-A), built from the Go2 model.

The reference generator treats the robot as a point mass driven by foot forces (eq. 2 without the
rotational part: the body stays upright). Every number here comes from the Go2 description
(URDF/SRDF through Pinocchio) or is an explicit, named fraction of such a number, so the planner
cannot ask for forces, heights or speeds the robot's joints cannot deliver.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from locojump.assets.go2_description import GRAVITY, go2_description


@dataclass(frozen=True)
class PlanningModel:
    """Point-mass planning model in the world frame (x forward, z up, ground at z = 0 at the start).

    Gravity convention: `gravity` is the positive magnitude g; the COM acceleration is
    a_COM = a_ground - g e_z, where a_ground = (sum of foot forces)/m is the *ground-force*
    acceleration of eq. (4). All heights are COM heights above the ground under the robot.
    """

    mass: float                 # kg
    gravity: float              # m/s^2, positive magnitude
    stance_height: float        # nominal COM height above the ground (SRDF standing pose)
    f_max: np.ndarray           # [4] per-leg vertical force limit (FL, FR, RL, RR), N, fraction applied
    z_min: float                # lowest COM height above ground the legs allow (with crouch fraction)
    z_max: float                # highest COM height above ground with feet still on it (lift-off reach)
    mu: float                   # friction coefficient used for the horizontal-acceleration check
    takeoff_speed_max: float    # leg extension speed limit at the standing pose (calf speed limit), m/s
    stance_travel_max: float    # COM travel over planted feet: twice the straight leg's horizontal reach, m
    foot_x_front: float         # front feet x relative to the COM at the standing pose, m
    foot_x_rear: float          # rear feet x relative to the COM at the standing pose (negative), m
    foot_radius: float          # m
    leg_length_extended: float  # thigh joint to foot centre with the knee at its extension limit, m
    com_above_thigh: float      # COM height above the thigh joints at the standing pose (negative: below), m

    def reach_height(self, foot_behind_hip: float | np.ndarray) -> float | np.ndarray:
        """Highest COM height above the ground that a leg still touching it allows, with its foot
        `foot_behind_hip` (m, horizontal, either sign) from its thigh joint and the knee at its
        extension limit. Why: a foot planted early in a jump's stance ends far behind its hip, and
        the COM cannot lift off higher than this while that leg pushes."""
        dx = np.minimum(np.abs(foot_behind_hip), self.leg_length_extended)
        return np.sqrt(self.leg_length_extended**2 - dx * dx) + self.foot_radius + self.com_above_thigh

    @property
    def f_max_total(self) -> float:
        return float(np.sum(self.f_max))


def _leg_length(l1: float, l2: float, q_calf: float) -> float:
    """Distance from the thigh joint to the foot of a two-link leg with knee angle q_calf."""
    return float(np.sqrt(l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * np.cos(q_calf)))


@lru_cache(maxsize=8)
def planning_model_from_go2(
    force_fraction: float = 0.8,
    reach_fraction: float = 0.8,
    crouch_fraction: float = 0.4,
    mu: float = 0.6,
) -> PlanningModel:
    """Derive the planning model from the Go2 description.

    f_max,i: the largest vertical foot force leg i can hold at the standing pose without any of its
    joints exceeding its torque limit, f = min_j tau_max,j / |J_zj| (J: the foot's world-aligned
    translational Jacobian from Pinocchio, stored in the description), times `force_fraction` to leave torque for the
    controller's feedback. The height band comes from the two-link leg lengths at the calf limits
    with the feet kept at their standing horizontal offsets: `reach_fraction` of the extension
    range above the stance height, `crouch_fraction` of the flexion range below it. The take-off
    speed limit is the foot extension speed the calf speed limit allows at the standing knee angle.
    """
    for name, val in (("force_fraction", force_fraction), ("reach_fraction", reach_fraction),
                      ("crouch_fraction", crouch_fraction)):
        if not 0.0 < val <= 1.0:
            raise ValueError(f"{name} must be in (0, 1], got {val}")
    if mu <= 0.0:
        raise ValueError(f"mu must be positive, got {mu}")
    desc = go2_description()
    f_max = np.array(desc.stand_foot_force_limit, dtype=float)
    f_max *= force_fraction

    l1, l2 = desc.thigh_length, desc.calf_length
    calf_idx = np.arange(2, 12, 3)
    q_calf_stand = float(np.mean(desc.stand_joint_pos[calf_idx]))
    # the calf angle is negative; the upper limit (closest to zero) is the most extended knee
    q_calf_ext = float(np.max(desc.joint_upper[calf_idx]))
    q_calf_flex = float(np.min(desc.joint_lower[calf_idx]))
    thigh_x = desc.hip_offsets[:, 0] + desc.thigh_offsets[:, 0]
    dx = float(np.mean(np.abs(desc.stand_foot_pos_base[:, 0] - thigh_x)))

    def vertical(q_c: float) -> float:
        length = _leg_length(l1, l2, q_c)
        return float(np.sqrt(max(length * length - dx * dx, 0.0)))

    h_stand = vertical(q_calf_stand)
    up = vertical(q_calf_ext) - h_stand
    down = h_stand - vertical(q_calf_flex)
    l_stand = _leg_length(l1, l2, q_calf_stand)
    dl_dq = l1 * l2 * abs(np.sin(q_calf_stand)) / l_stand
    calf_speed = float(np.min(desc.velocity_limits[calf_idx]))
    l_ext = _leg_length(l1, l2, q_calf_ext)
    return PlanningModel(
        mass=desc.mass,
        gravity=GRAVITY,
        stance_height=desc.stand_com_height,
        f_max=f_max,
        z_min=desc.stand_com_height - crouch_fraction * down,
        z_max=desc.stand_com_height + reach_fraction * up,
        mu=mu,
        takeoff_speed_max=calf_speed * dl_dq,
        stance_travel_max=2.0 * float(np.sqrt(max(l_ext * l_ext - h_stand * h_stand, 0.0))),
        foot_x_front=float(np.mean(desc.stand_foot_pos_base[:2, 0]) - desc.com_offset_stand[0]),
        foot_x_rear=float(np.mean(desc.stand_foot_pos_base[2:, 0]) - desc.com_offset_stand[0]),
        foot_radius=desc.foot_radius,
        leg_length_extended=l_ext,
        com_above_thigh=float(desc.com_offset_stand[2] - np.mean(desc.hip_offsets[:, 2] + desc.thigh_offsets[:, 2])),
    )
