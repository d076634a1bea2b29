"""Raibert footholds, the swing curve, the swing joint PD and their composition in SwingLegController."""

from __future__ import annotations

import math

import pytest
import torch

from locojump.assets import go2_description
from locojump.controllers.gait import TROT, LegSchedule, contact_from_phase
from locojump.controllers.swing import (
    SwingLegConfig,
    SwingLegController,
    raibert_foothold,
    swing_joint_pd,
    swing_trajectory,
    terrain_swing_shape,
)

DTYPE = torch.float64


def hips(batch: int = 2) -> torch.Tensor:
    hip = torch.tensor([[0.19, 0.14, 0.3], [0.19, -0.14, 0.3], [-0.19, 0.14, 0.3], [-0.19, -0.14, 0.3]],
                       dtype=DTYPE)
    return hip.expand(batch, 4, 3).clone()


def test_raibert_zero_velocity_lands_under_the_hip_on_the_ground():
    hip = hips()
    ground = torch.tensor([[0.0, 0.05, -0.02, 0.1], [0.2, 0.2, 0.2, 0.2]], dtype=DTYPE)
    zero = torch.zeros(2, 3, dtype=DTYPE)
    target = raibert_foothold(hip, zero, zero, torch.tensor([0.25, 0.3], dtype=DTYPE), ground_height=ground)
    torch.testing.assert_close(target[..., :2], hip[..., :2])
    torch.testing.assert_close(target[..., 2], ground)
    lifted = raibert_foothold(hip, zero, zero, 0.25, ground_height=ground, foot_height_above_ground=0.022)
    torch.testing.assert_close(lifted[..., 2], ground + 0.022)


def test_raibert_offset_by_hand():
    hip = hips(1)
    velocity = torch.tensor([[0.4, -0.1, 0.3]], dtype=DTYPE)  # vertical velocity plays no part
    desired = torch.tensor([[0.2, 0.0, 0.0]], dtype=DTYPE)
    target = raibert_foothold(hip, velocity, desired, 0.25, k_v=0.03)
    # x: 0.4 * 0.25 / 2 + 0.03 * (0.4 - 0.2); y: -0.1 * 0.25 / 2 + 0.03 * (-0.1 - 0)
    expected = torch.tensor([0.05 + 0.006, -0.0125 - 0.003], dtype=DTYPE)
    torch.testing.assert_close(target[0, :, :2] - hip[0, :, :2], expected.expand(4, 2))
    # [B] and [B,4] stance durations, [B,3] and per-leg [B,4,3] velocities agree
    per_leg = raibert_foothold(hip, velocity[:, None].expand(1, 4, 3), desired,
                               torch.full((1, 4), 0.25, dtype=DTYPE), k_v=0.03)
    torch.testing.assert_close(per_leg, target)
    # a longer stance on one leg steps that leg further
    stance = torch.tensor([[0.25, 0.5, 0.25, 0.25]], dtype=DTYPE)
    longer = raibert_foothold(hip, velocity, desired, stance, k_v=0.03)
    assert longer[0, 1, 0] - hip[0, 1, 0] > target[0, 1, 0] - hip[0, 1, 0]


def test_raibert_clip_holds():
    hip = hips()
    velocity = torch.tensor([[5.0, -5.0, 0.0], [-3.0, 2.0, 0.0]], dtype=DTYPE)
    target = raibert_foothold(hip, velocity, torch.zeros(2, 3, dtype=DTYPE), 0.3)
    offset = target[..., :2] - hip[..., :2]
    torch.testing.assert_close(offset[0], torch.tensor([0.15, -0.08], dtype=DTYPE).expand(4, 2))
    torch.testing.assert_close(offset[1], torch.tensor([-0.15, 0.08], dtype=DTYPE).expand(4, 2))
    narrow = raibert_foothold(hip, velocity, torch.zeros(2, 3, dtype=DTYPE), 0.3, clip_x=0.05, clip_y=0.02)
    assert (narrow[..., 0] - hip[..., 0]).abs().max() <= 0.05 + 1e-12
    assert (narrow[..., 1] - hip[..., 1]).abs().max() <= 0.02 + 1e-12


def curve_inputs():
    start = torch.tensor([[[0.0, 0.1, 0.02], [0.1, -0.1, 0.02], [-0.2, 0.1, 0.1], [-0.1, -0.1, 0.0]]],
                         dtype=DTYPE)
    target = torch.tensor([[[0.1, 0.12, 0.02], [0.0, -0.1, 0.12], [-0.1, 0.1, 0.0], [-0.1, -0.1, 0.0]]],
                          dtype=DTYPE)
    return start, target


def test_swing_trajectory_endpoints_apex_and_zero_vertical_speed():
    start, target = curve_inputs()
    clearance = 0.08
    ones = torch.ones(1, 4, dtype=DTYPE)
    pos0, vel0 = swing_trajectory(start, target, 0.0 * ones, clearance)
    pos1, vel1 = swing_trajectory(start, target, ones, clearance)
    torch.testing.assert_close(pos0, start)
    torch.testing.assert_close(pos1, target)
    torch.testing.assert_close(vel0, torch.zeros_like(vel0))  # vertical and horizontal speed 0 at both ends
    torch.testing.assert_close(vel1, torch.zeros_like(vel1))
    apex_expected = torch.maximum(start[..., 2], target[..., 2]) + clearance
    mid, mid_vel = swing_trajectory(start, target, 0.5 * ones, clearance)
    torch.testing.assert_close(mid[..., 2], apex_expected)
    torch.testing.assert_close(mid_vel[..., 2], torch.zeros_like(mid_vel[..., 2]))
    # out-of-range progress is clamped to the ends
    torch.testing.assert_close(swing_trajectory(start, target, -0.3 * ones, clearance)[0], start)
    torch.testing.assert_close(swing_trajectory(start, target, 1.7 * ones, clearance)[0], target)


def test_swing_trajectory_is_monotone_and_its_derivative_is_right():
    start, target = curve_inputs()
    s = torch.linspace(0, 1, 401, dtype=DTYPE)
    progress = s[:, None, None].expand(401, 1, 4)
    pos, vel = swing_trajectory(start.expand(401, 4, 3), target.expand(401, 4, 3), progress[:, 0], 0.08)
    z = pos[..., 2]
    apex = torch.maximum(start[..., 2], target[..., 2]) + 0.08
    assert (z <= apex + 1e-12).all()
    rising, falling = z[:201], z[200:]
    assert (rising[1:] >= rising[:-1] - 1e-12).all()
    assert (falling[1:] <= falling[:-1] + 1e-12).all()
    # the horizontal distance to the target never grows
    distance = (pos[..., :2] - target[..., :2]).norm(dim=-1)
    assert (distance[1:] <= distance[:-1] + 1e-12).all()
    # d pos / d progress by central differences
    h = 1e-6
    inner = torch.tensor([0.1, 0.3, 0.45, 0.55, 0.8], dtype=DTYPE)[:, None].expand(5, 4)
    plus = swing_trajectory(start.expand(5, 4, 3), target.expand(5, 4, 3), inner + h, 0.08)[0]
    minus = swing_trajectory(start.expand(5, 4, 3), target.expand(5, 4, 3), inner - h, 0.08)[0]
    analytic = swing_trajectory(start.expand(5, 4, 3), target.expand(5, 4, 3), inner, 0.08)[1]
    torch.testing.assert_close(analytic, (plus - minus) / (2 * h), atol=1e-6, rtol=0)


def test_swing_joint_pd_sign():
    q = torch.tensor([[0.0, 0.5, -1.0]], dtype=DTYPE)
    q_des = torch.tensor([[0.1, 0.4, -1.0]], dtype=DTYPE)
    zero = torch.zeros_like(q)
    tau = swing_joint_pd(q, zero, q_des, zero, kp=30.0, kd=1.0)
    torch.testing.assert_close(tau, torch.tensor([[3.0, -3.0, 0.0]], dtype=DTYPE))  # towards the target
    dq = torch.tensor([[1.0, -2.0, 0.0]], dtype=DTYPE)
    damping = swing_joint_pd(q_des, dq, q_des, zero, kp=30.0, kd=1.0)
    torch.testing.assert_close(damping, -dq)  # opposes the motion


def standing_robot(yaw: float = 0.0, batch: int = 2):
    desc = go2_description()
    base_pos = torch.tensor([[0.3, -0.2, desc.stand_base_height]], dtype=DTYPE).expand(batch, 3).clone()
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=DTYPE).expand(batch, 3, 3)
    q = torch.as_tensor(desc.stand_joint_pos, dtype=DTYPE).expand(batch, 12).clone()
    return base_pos, rotation.clone(), q


def trot_schedule(phase: float, batch: int = 2) -> LegSchedule:
    clock = torch.full((batch,), phase, dtype=DTYPE)
    return contact_from_phase(clock, torch.tensor(TROT.offsets, dtype=DTYPE), TROT.duty, TROT.frequency)


def test_swing_controller_composes_foothold_curve_ik_and_pd():
    desc = go2_description()
    for yaw in (0.0, 0.9):
        base_pos, rotation, q = standing_robot(yaw)
        zero = torch.zeros(2, 3, dtype=DTYPE)
        dq = torch.zeros(2, 12, dtype=DTYPE)
        controller = SwingLegController(num_envs=2, dtype=DTYPE)
        kin = controller.kinematics
        feet = kin.foot_position_in_world(base_pos, rotation, q)
        all_stance = contact_from_phase(torch.zeros(2, dtype=DTYPE), torch.zeros(4, dtype=DTYPE), 1.0, 2.0)
        first = controller.compute(base_pos, rotation, zero, zero, q, dq, all_stance, zero)
        assert (first.torque == 0).all() and not first.swing_mask.any()
        torch.testing.assert_close(controller.liftoff_pos, feet)

        # trot phase 0.25: FR and RL half-way through their swing, FL and RR in stance
        schedule = trot_schedule(0.25)
        command = controller.compute(base_pos, rotation, zero, zero, q, dq, schedule, zero)
        assert command.swing_mask[0].tolist() == [False, True, True, False]
        torque = command.torque.reshape(2, 4, 3)
        assert (torque[:, [0, 3]] == 0).all()
        # zero velocity: land under the shoulder (hip + lateral thigh offset), at the lift-off height
        shoulder = kin.shoulder_position_in_world(base_pos, rotation)
        torch.testing.assert_close(command.foot_target[..., :2], shoulder[..., :2])
        torch.testing.assert_close(command.foot_target[..., 2], feet[..., 2])
        # half-way: apex clearance above the ends, and the IK reproduces the curve point
        swing_legs = [1, 2]
        apex = feet[:, swing_legs, 2] + controller.config.clearance
        torch.testing.assert_close(command.foot_pos_des[:, swing_legs, 2], apex)
        reached = kin.foot_position_in_world(base_pos, rotation, command.q_des)
        torch.testing.assert_close(reached[:, swing_legs], command.foot_pos_des[:, swing_legs], atol=1e-9,
                                   rtol=0)
        # the torque is the joint PD towards q_des (small enough here not to be clipped)
        expected = swing_joint_pd(q, dq, command.q_des, command.dq_des, 30.0, 1.0).reshape(2, 4, 3)
        assert expected.abs().max() < torch.as_tensor(desc.torque_limits).min()
        torch.testing.assert_close(torque[:, swing_legs], expected[:, swing_legs])
        # the swing foot is lifted: the knee folds (calf more negative) and PD pulls it that way
        assert (command.q_des.reshape(2, 4, 3)[:, swing_legs, 2] < q.reshape(2, 4, 3)[:, swing_legs, 2]).all()
        assert (torque[:, swing_legs, 2] < 0).all()


def test_swing_controller_feeds_the_curve_velocity_forward():
    base_pos, rotation, q = standing_robot()
    zero = torch.zeros(2, 3, dtype=DTYPE)
    dq = torch.zeros(2, 12, dtype=DTYPE)
    controller = SwingLegController(num_envs=2, dtype=DTYPE)
    kin = controller.kinematics
    feet = kin.foot_position_in_world(base_pos, rotation, q)
    controller.reset(feet)
    moving = torch.tensor([[0.5, 0.0, 0.0]], dtype=DTYPE).expand(2, 3)
    schedule = trot_schedule(0.1)  # FR, RL 20 % into their swing
    command = controller.compute(base_pos, rotation, zero, zero, q, dq, schedule, zero)
    # the base does not move, so J(q_des) dq_des is the world velocity of the curve point
    _, dpos_ds = swing_trajectory(controller.liftoff_pos, command.foot_target, schedule.swing_progress,
                                  controller.config.clearance)
    curve_vel = dpos_ds / schedule.swing_duration[..., None]
    foot_vel = torch.einsum("blij,blj->bli", kin.jacobian(command.q_des), command.dq_des.reshape(2, 4, 3))
    torch.testing.assert_close(foot_vel[:, [1, 2]], curve_vel[:, [1, 2]], atol=1e-4, rtol=0)
    assert curve_vel[:, [1, 2], 2].min() > 0  # still rising
    # a body moving forward faster than wanted steps further ahead
    faster = SwingLegController(num_envs=2, dtype=DTYPE)
    faster.reset(feet)
    ahead = faster.compute(base_pos, rotation, moving, zero, q, dq, schedule, zero)
    assert (ahead.foot_target[:, [1, 2], 0] > command.foot_target[:, [1, 2], 0]).all()
    # no feed-forward when disabled
    still = SwingLegController(num_envs=2, config=SwingLegConfig(track_swing_velocity=False), dtype=DTYPE)
    still.reset(feet)
    assert (still.compute(base_pos, rotation, zero, zero, q, dq, schedule, zero).dq_des == 0).all()


def _swing_over(ground, x_start, x_target, clearance, obstacle_clearance=0.06, samples=8):
    """Sample the swing curve of one foot from x_start to x_target over the ground profile `ground(x)`,
    shaped by terrain_swing_shape from `samples` ground readings along its path."""
    radius = 0.022
    start = torch.tensor([[[x_start, 0.1, ground(x_start) + radius]]], dtype=DTYPE).expand(1, 4, 3)
    target = torch.tensor([[[x_target, 0.1, ground(x_target) + radius]]], dtype=DTYPE).expand(1, 4, 3)
    frac = (torch.arange(samples, dtype=DTYPE) + 0.5) / samples
    xs = x_start + frac * (x_target - x_start)
    path = torch.tensor([ground(float(x)) for x in xs], dtype=DTYPE).expand(1, 4, samples) + radius
    apex_min, rise_end, fall_start = terrain_swing_shape(start[..., 2], target[..., 2], path, frac, clearance,
                                                         obstacle_clearance)
    s = torch.linspace(0, 1, 2001, dtype=DTYPE)[:, None].expand(2001, 4)
    pos, vel = swing_trajectory(start.expand(2001, 4, 3), target.expand(2001, 4, 3), s, clearance,
                                apex_min.expand(2001, 4), rise_end.expand(2001, 4), fall_start.expand(2001, 4))
    return pos[:, 0], vel[:, 0], (apex_min[0, 0], rise_end[0, 0], fall_start[0, 0])


def test_swing_over_flat_ground_is_the_plain_curve():
    pos, _, (apex_min, rise_end, fall_start) = _swing_over(lambda x: 0.0, 0.0, 0.3, 0.03)
    assert apex_min == -math.inf and rise_end == 0.5 and fall_start == 0.5
    start = torch.tensor([[[0.0, 0.1, 0.022]]], dtype=DTYPE).expand(2001, 4, 3)
    target = torch.tensor([[[0.3, 0.1, 0.022]]], dtype=DTYPE).expand(2001, 4, 3)
    plain, _ = swing_trajectory(start, target, torch.linspace(0, 1, 2001, dtype=DTYPE)[:, None].expand(2001, 4), 0.03)
    torch.testing.assert_close(pos, plain[:, 0])


@pytest.mark.parametrize("edge", [0.25, 0.4, 0.55])
def test_swing_clears_a_gap_edge_and_a_step_riser(edge):
    """A pronk flight's low swing (3 cm) over the near edge of a step down at `edge` (0 -> -0.1 m), and a
    trot step up a 0.1 m riser there: the foot's lowest point (centre - radius) never goes below the
    ground, and it crosses the edge at least half the obstacle clearance above the higher side. (With
    the plain curve the step-down foot starts falling halfway and crosses a late edge low.)"""
    radius = 0.022

    def down(x):
        return 0.0 if x < edge else -0.1

    def up(x):
        return 0.0 if x < edge else 0.1

    for ground, x0, x1 in ((down, 0.0, 0.7), (up, 0.0, 0.7)):
        pos, vel, _ = _swing_over(ground, x0, x1, 0.03)
        x, z = pos[:, 0], pos[:, 2] - radius
        assert (z >= torch.tensor([ground(float(v)) for v in x], dtype=DTYPE) - 1e-9).all()
        k = int(torch.searchsorted(x.contiguous(), torch.tensor(edge, dtype=DTYPE)))
        assert min(z[k - 1], z[k]) >= 0.1 * (ground is up) + 0.03 - 1e-9
        # ends where it should, continuous, with a consistent derivative
        assert pos[-1, 2] == pytest.approx(ground(x1) + radius) and pos[0, 2] == pytest.approx(ground(x0) + radius)
        dz = torch.diff(pos[:, 2]) / (1.0 / 2000)
        torch.testing.assert_close(dz, 0.5 * (vel[1:, 2] + vel[:-1, 2]), atol=2e-3, rtol=0)
