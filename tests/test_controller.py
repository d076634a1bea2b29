"""The composed controller: statics against closed forms, limits, and the torque rows of the QP."""

import numpy as np
import pytest
import torch
from graph_safety import OpRecorder, graph_unsafe

from locojump.assets import go2_description
from locojump.controllers.kinematics import Go2LegKinematics
from locojump.controllers.limits import available_torque, torque_speed_limits
from locojump.controllers.locojump_controller import (
    ControllerConfig,
    LocoJumpController,
    ReferenceCommand,
    RobotState,
)
from locojump.controllers.stance_qp_kernel import FusedStanceQP
from locojump.controllers.stance_qp_lanes import LanesStanceQP
from locojump.controllers.stance_qp_tiled import TiledStanceQP

DESC = go2_description()


def standing_inputs(n: int, contact_horizon: torch.Tensor | None = None, dz: float = 0.0):
    q = torch.tensor(DESC.stand_joint_pos, dtype=torch.float32).expand(n, 12).clone()
    base = torch.tensor([[0.0, 0.0, DESC.stand_base_height]]).expand(n, 3).clone()
    robot = RobotState(base, torch.tensor([[1.0, 0, 0, 0]]).expand(n, 4), torch.zeros(n, 3), torch.zeros(n, 3),
                       q, torch.zeros(n, 12), torch.zeros(n, 12), torch.ones(n, 4, dtype=torch.bool))
    com = base + torch.tensor(DESC.com_offset_stand, dtype=torch.float32)
    horizon = torch.ones(n, 11, 4, dtype=torch.bool) if contact_horizon is None else contact_horizon
    ref = ReferenceCommand(com + torch.tensor([0.0, 0.0, dz]), torch.zeros(n, 3), torch.zeros(n, 3),
                           torch.zeros(n, 3), torch.zeros(n, 3), horizon, 0.01)
    return robot, ref


QP_SOLVERS = ("fused", "tiled", "lanes", "torch")   # every stance QP the torch composition can run


@pytest.mark.parametrize("qp_solver", QP_SOLVERS)
def test_standing_forces_carry_the_weight_and_torques_are_minus_jt_f(qp_solver):
    controller = LocoJumpController(2, ControllerConfig(qp_solver=qp_solver))
    robot, ref = standing_inputs(2)
    out = controller.compute(robot, ref)
    assert (out.qp_status == 1).all()
    total = out.forces.sum(dim=1)
    np.testing.assert_allclose(total[:, 2].numpy(), DESC.mass * 9.81, rtol=1e-4)
    np.testing.assert_allclose(total[:, :2].numpy(), 0.0, atol=1e-2)
    # moment balance about the COM: the foot forces make no net torque when standing still
    feet = Go2LegKinematics().foot_position_in_world(robot.base_pos, torch.eye(3).expand(2, 3, 3), robot.joint_pos)
    lever = feet - out.com_pos.unsqueeze(1)
    np.testing.assert_allclose(torch.linalg.cross(lever, out.forces).sum(1).numpy(), 0.0, atol=2e-2)
    jac = Go2LegKinematics().jacobian(robot.joint_pos)
    expected = -torch.einsum("blji,blj->bli", jac, out.forces).reshape(2, 12)
    torch.testing.assert_close(out.torque, expected, atol=1e-4, rtol=1e-4)


def test_a_higher_reference_asks_for_more_force():
    controller = LocoJumpController(1)
    low = controller.compute(*standing_inputs(1, dz=-0.02)).forces[..., 2].sum()
    controller = LocoJumpController(1)
    high = controller.compute(*standing_inputs(1, dz=0.02)).forces[..., 2].sum()
    kp_z = ControllerConfig().kp_pos[2]
    assert high - low == pytest.approx(DESC.mass * kp_z * 0.04, rel=1e-3)


def test_swing_legs_get_no_force_and_a_late_leg_reaches_down():
    horizon = torch.ones(1, 11, 4, dtype=torch.bool)
    horizon[:, :, 1] = horizon[:, :, 2] = False     # FR and RL swing for the whole horizon
    controller = LocoJumpController(1)
    robot, ref = standing_inputs(1, horizon)
    out = controller.compute(robot, ref)
    assert torch.equal(out.forces[0, [1, 2]], torch.zeros(2, 3))
    assert (out.forces[0, [0, 3], 2] > 0).all()
    # the schedule now says FR and RL are in stance, but their feet do not touch: no force for them
    late = robot._replace(foot_contact=torch.tensor([[True, False, False, True]]))
    out = controller.compute(late, ref._replace(contact_horizon=torch.ones(1, 11, 4, dtype=torch.bool)))
    assert torch.equal(out.forces[0, [1, 2]], torch.zeros(2, 3))
    assert (out.foot_target[0, [1, 2], 2] < DESC.foot_radius).all()  # aiming below the ground


def test_a_late_foot_reads_the_ground_where_it_will_land():
    """The terrain under a swing foot is read at its (clipped) Raibert target, not further ahead: at
    2 m/s the unclipped look-ahead lies past the target, and a late foot short of a step edge aimed at
    the step's height and hovered above the ground it was over."""
    v = torch.tensor([[2.0, 0.0, 0.0]])
    swing = torch.ones(1, 50, 4, dtype=torch.bool)   # 0.5 s of horizon: a long stance ahead
    swing[:, :, 1] = swing[:, :, 2] = False
    stance = torch.ones(1, 50, 4, dtype=torch.bool)
    late_contact = torch.tensor([[True, False, False, True]])

    def late_target(ground):
        controller = LocoJumpController(1)
        robot, ref = standing_inputs(1, swing)
        robot, ref = robot._replace(base_lin_vel=v), ref._replace(vel=v)
        controller.compute(robot, ref, ground_height=ground)            # FR and RL lift off
        out = controller.compute(robot._replace(foot_contact=late_contact), ref._replace(contact_horizon=stance),
                                 ground_height=ground)                  # scheduled down, not touching
        return out.foot_target[0, 1]                                    # FR

    flat = late_target(lambda xy: torch.zeros(xy.shape[:-1]))
    for edge_offset, height in ((0.01, 0.0), (-0.01, 0.1)):    # the edge just past / just short of the target
        edge = float(flat[0]) + edge_offset
        target = late_target(lambda xy, e=edge: torch.where(xy[..., 0] > e, 0.1, 0.0))
        assert target[2].item() == pytest.approx(flat[2].item() + height, abs=1e-6)
        assert target[0].item() == pytest.approx(flat[0].item(), abs=1e-6)


def test_a_foot_that_lifts_off_early_leaves_the_qp():
    """A stance foot without contact within `early_lift_off_window` of its scheduled lift-off gets no
    force, and the other three carry the weight with no net moment; further from the lift-off (a bounce,
    a slip) it keeps its share."""
    cfg = ControllerConfig()
    soon = torch.ones(1, 11, 4, dtype=torch.bool)
    soon[:, 3:] = False                    # every leg lifts off in 0.03 s (a push-off)
    robot, ref = standing_inputs(1, soon)
    lost = robot._replace(foot_contact=torch.tensor([[True, True, False, True]]))
    out = LocoJumpController(1, cfg).compute(lost, ref)
    assert torch.equal(out.forces[0, 2], torch.zeros(3))
    assert (out.qp_status == 1).all()
    np.testing.assert_allclose(out.forces[0].sum(0)[2].item(), DESC.mass * 9.81, rtol=1e-3)
    feet = Go2LegKinematics().foot_position_in_world(robot.base_pos, torch.eye(3).expand(1, 3, 3), robot.joint_pos)
    moment = torch.linalg.cross(feet - out.com_pos.unsqueeze(1), out.forces).sum(1)
    assert moment[0, :2].abs().max() < 0.5   # three legs balance roll and pitch
    late = torch.ones(1, 11, 4, dtype=torch.bool)
    late[:, 9:] = False                    # lift-off in 0.09 s: outside the window
    kept = LocoJumpController(1, cfg).compute(lost, standing_inputs(1, late)[1])
    assert kept.forces[0, 2, 2] > cfg.f_min - 1e-3
    never = LocoJumpController(1, ControllerConfig(early_lift_off_window=None)).compute(lost, ref)
    assert never.forces[0, 2, 2] > cfg.f_min - 1e-3


def test_torque_speed_envelope():
    tau_max, speed_max = torch.tensor([20.0]), torch.tensor([10.0])
    lower, upper = available_torque(torch.tensor([[0.0, 4.0, 7.5, 10.0, -7.5]]).T, tau_max, speed_max)
    np.testing.assert_allclose(upper.squeeze().numpy(), [20.0, 20.0, 10.0, 0.0, 20.0])   # full torque to 50 %
    np.testing.assert_allclose(lower.squeeze().numpy(), [-20.0, -20.0, -20.0, -20.0, -10.0])
    clipped = torque_speed_limits(torch.tensor([[30.0]]), torch.tensor([[7.5]]), tau_max, speed_max)
    assert float(clipped) == pytest.approx(10.0)


@pytest.mark.parametrize("qp_solver", QP_SOLVERS)
def test_qp_torque_rows_keep_stance_torques_inside_the_envelope(qp_solver):
    # A fast-extending knee leaves little torque: without the rows the QP would ask for more.
    robot, ref = standing_inputs(1)
    ref = ref._replace(acc=torch.tensor([[0.0, 0.0, 15.0]]))  # a push-off: 2.5 body weights
    fast = robot.joint_vel.clone()
    fast[:, 2::3] = 0.9 * torch.tensor(DESC.velocity_limits[2::3], dtype=torch.float32)
    robot = robot._replace(joint_vel=fast)
    controller = LocoJumpController(1, ControllerConfig(torque_speed_limit=False, qp_solver=qp_solver))
    with_rows = controller.compute(robot, ref)
    if qp_solver != "torch":   # the kernel named is the one that ran
        kernel = {"tiled": TiledStanceQP, "lanes": LanesStanceQP}.get(qp_solver, FusedStanceQP)
        assert isinstance(controller.stance_qp, kernel)
    lower, upper = available_torque(fast, torch.tensor(DESC.torque_limits, dtype=torch.float32),
                                    torch.tensor(DESC.velocity_limits, dtype=torch.float32))
    assert (with_rows.qp_status == 1).all()
    assert (with_rows.torque <= upper + 1e-3).all() and (with_rows.torque >= lower - 1e-3).all()
    without = LocoJumpController(1, ControllerConfig(torque_speed_limit=False, qp_torque_limits=False,
                                                     qp_solver=qp_solver))
    raw = without.compute(robot, ref).torque
    assert ((raw > upper + 1e-3) | (raw < lower - 1e-3)).any()  # the rows are what made the difference


def test_a_control_step_is_graph_capturable():
    """compute() must neither read the device (`_local_scalar_dense`, `nonzero`) nor copy host data to it
    (`lift_fresh`: torch.tensor of constants, Python scalars written by index), so that the whole step
    can be captured in one CUDA graph; and a second step runs the same ops as the first."""
    controller = LocoJumpController(3)
    robot, ref = standing_inputs(3)
    controller.compute(robot, ref)
    recs = []
    for dz in (0.0, 0.03):
        inputs = standing_inputs(3, dz=dz)
        rec = OpRecorder()
        with rec:
            controller.compute(*inputs)
        recs.append(rec.ops)
    assert recs[0] == recs[1]
    assert not graph_unsafe(recs[0])
    # and with terrain: swing feet read the ground at their landing points and along their paths
    step_edge = torch.zeros(3, 1)   # a 5 cm step at x = 0.1 (a device tensor: no host data in the step)

    def ground(xy):
        return torch.where(xy[..., 0] > step_edge + 0.1, step_edge + 0.05, step_edge)

    inputs = standing_inputs(3)
    rec = OpRecorder()
    with rec:
        controller.compute(*inputs, ground_height=ground)
    assert not graph_unsafe(rec.ops)


def test_controller_config_names_are_checked():
    with pytest.raises(ValueError, match="qp_solver must be 'fused', 'tiled', 'lanes' or 'torch', got 'qpoases'"):
        LocoJumpController(1, ControllerConfig(qp_solver="qpoases"))
    with pytest.raises(ValueError, match="qp_deferred_cold_solves needs qp_solver 'fused'.*got qp_solver 'lanes'"):
        LocoJumpController(1, ControllerConfig(qp_solver="lanes", qp_deferred_cold_solves=True))
