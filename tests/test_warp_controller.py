"""The one-kernel Warp controller against its torch oracle, LocoJumpController (CPU). (Over 400 lines: one
test per @wp.func of warp_controller.py beside the whole-step comparison, so the kernel has one oracle file.)

Per piece: each ``@wp.func`` of warp_controller.py, called from a tiny kernel, against the torch function it
mirrors on random inputs. Whole step: N envs driven by the torch controller inside a real TrackedGo2 over a
trot, a jump onto a step and a jump over a gap, with random residuals; at every physics step the Warp
controller (its state started equal, then evolving on its own) gets the identical robot state, tracker
pointer and residual, and its outputs and state must match. Its stance QP is warm-started from the previous
step's active set (the default), the oracle's fused QP solves cold: the force comparison checks the warm
start along a closed loop too, and the warm start must be taken at most steps.

Tolerances, and why:
  * exact (bool / int / identical float32 op sequences): schedule flags, qp status, landed flags, time in
    state, swing progress and the stance / swing durations (1e-6 s is allowed for compilers that contract
    a multiply-add);
  * ulp level (1e-5): COM, lift-off points, foot targets, reference (sums of a few float32 products, with
    the transcendental functions of another libm);
  * desired acceleration 1e-4: the ulp-level differences of the COM and the rotation error times the gains
    (kp up to 150);
  * QP forces 0.25 N absolute (1.7e-3 of m g): the stance QP is ill-conditioned (reg 1e-4 in the null space
    of the wrench map, weights 1 ... 100), so 1-ulp input noise moves its answer: re-solving the torch
    controller's own QP inputs with 1.2e-7 relative noise moved its forces by up to 0.085 N over a run like
    this one (a one-off measurement, not repeated here);
  * stance-leg torques: 2e-3 N m plus ||J_leg|| times that leg's force difference (tau = -J^T R^T f, so
    the torque difference must be explained by the force difference);
  * swing-leg torques: 2e-3 N m plus 8 kd times the spread of the torch oracle's own swing joint velocity
    when 1-ulp noise is put on the inputs of its float32 chain foot target -> IK -> J -> dq = J^T (J J^T +
    d^2 I)^-1 v (against float64, 4 samples). Where a swing target lies on the IK's hip-axis cylinder (a
    robot low over the pit or the step) J is singular (sigma_min ~ 1e-9) and that chain is ill-posed in
    float32: torch's own answer moves by up to ~0.05 rad/s, and the two controllers' torques by up to
    0.25 N m (at most 3.6 times the spread over the seeds tried); elsewhere the term is ~1e-5.

SEED=<int> in the environment changes the residuals of the step-by-step test.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import torch
import warp as wp
from graph_safety import OpRecorder

from locojump.assets.go2_description import go2_description
from locojump.controllers import swing as swing_module
from locojump.controllers.centroidal_qp import PDGains
from locojump.controllers.centroidal_qp import desired_acceleration as torch_desired_acceleration
from locojump.controllers.gait import contact_timing_from_horizon, shift_liftoff
from locojump.controllers.gait import progress_from_times as torch_progress_from_times
from locojump.controllers.kinematics import (
    Go2LegKinematics,
)
from locojump.controllers.kinematics import (
    joint_torques_from_forces as torch_joint_torques,
)
from locojump.controllers.limits import available_torque as torch_available_torque
from locojump.controllers.locojump_controller import ControllerConfig
from locojump.controllers.qp_solver import QPStatus
from locojump.controllers.rotations import quat_to_matrix as torch_quat_to_matrix
from locojump.controllers.rotations import rotation_error as torch_rotation_error
from locojump.controllers.stance_qp_kernel import WarmStart
from locojump.controllers.swing import raibert_foothold as torch_raibert
from locojump.controllers.swing import swing_trajectory as torch_swing_trajectory
from locojump.controllers.swing import terrain_swing_shape as torch_terrain_swing_shape
from locojump.controllers.warp_controller import (
    ControllerParams,
    WarpLocoJumpController,
    available_torque,
    contact_timing,
    damped_solve,
    desired_acceleration,
    foot_jacobian_in_base,
    foot_position_and_jacobian_in_base,
    ground_height,
    joint_torques_from_forces,
    leg_inverse_kinematics,
    make_controller_params,
    progress_from_times,
    quat_to_matrix,
    raibert_foothold,
    rotation_error,
    swing_trajectory,
    terrain_swing_shape,
    vec16f,
)
from locojump.envs.terrain import ground_height as torch_ground_height

wp.init()
DESC = go2_description()
CFG = ControllerConfig()
PARAMS, _ = make_controller_params(CFG, horizon_steps=50, horizon_spacing=5, contact_threshold=5.0,
                                   control_dt=0.002)
GEN = torch.Generator().manual_seed(7)


def _rand(*shape: int, lo: float = -1.0, hi: float = 1.0) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(*shape, generator=GEN)


def _w(t: torch.Tensor, dtype=None):
    return wp.from_torch(t.contiguous(), dtype=dtype)


def _launch(kernel, dim, inputs) -> None:
    wp.launch(kernel, dim=dim, inputs=inputs, device="cpu")


# ---------------------------------------------------------------------------------------------------
# tiny kernels around the pieces
# ---------------------------------------------------------------------------------------------------


@wp.kernel
def _kinematics_kernel(p: ControllerParams, q: wp.array2d(dtype=wp.vec3), target: wp.array2d(dtype=wp.vec3),
                       force: wp.array2d(dtype=wp.vec3), quat: wp.array(dtype=wp.vec4),
                       velocity: wp.array2d(dtype=wp.vec3), foot: wp.array2d(dtype=wp.vec3),
                       jac: wp.array2d(dtype=wp.mat33), ik: wp.array2d(dtype=wp.vec3),
                       tau: wp.array2d(dtype=wp.vec3), dq: wp.array2d(dtype=wp.vec3)):
    i, leg = wp.tid()
    kin = foot_position_and_jacobian_in_base(q[i, leg], p.hip_offsets[leg], p.thigh_offsets[leg], p.thigh_length,
                                             p.calf_length)
    foot[i, leg] = kin[0]
    J = wp.matrix_from_rows(kin[1], kin[2], kin[3])
    jac[i, leg] = J
    ik[i, leg] = leg_inverse_kinematics(target[i, leg], p.hip_offsets[leg], p.thigh_offsets[leg], p.thigh_length,
                                        p.calf_length, p.ik_thigh_sq, p.ik_calf_sq, p.ik_two_thigh_calf,
                                        p.calf_cos_lo[leg], p.calf_cos_hi[leg])
    tau[i, leg] = joint_torques_from_forces(J, force[i, leg], quat_to_matrix(quat[i]))
    dq[i, leg] = damped_solve(J, velocity[i, leg], p.jacobian_damping_sq)


@wp.kernel
def _stance_and_swing_jacobian_kernel(p: ControllerParams, q: wp.array2d(dtype=wp.vec3),
                                      jac: wp.array2d(dtype=wp.mat33), stance_jac: wp.array2d(dtype=wp.mat33)):
    i, leg = wp.tid()
    jac[i, leg] = foot_jacobian_in_base(q[i, leg], p.thigh_offsets[leg], p.thigh_length, p.calf_length)
    kin = foot_position_and_jacobian_in_base(q[i, leg], p.hip_offsets[leg], p.thigh_offsets[leg], p.thigh_length,
                                             p.calf_length)
    stance_jac[i, leg] = wp.matrix_from_rows(kin[1], kin[2], kin[3])


@wp.kernel
def _rotation_kernel(quat: wp.array(dtype=wp.vec4), quat_ref: wp.array(dtype=wp.vec4),
                     rot: wp.array(dtype=wp.mat33), err: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    R = quat_to_matrix(quat[i])
    rot[i] = R
    err[i] = rotation_error(R, quat_to_matrix(quat_ref[i]))


@wp.kernel
def _pd_kernel(p: ControllerParams, com_pos: wp.array(dtype=wp.vec3), com_vel: wp.array(dtype=wp.vec3),
               quat: wp.array(dtype=wp.vec4), ang_vel: wp.array(dtype=wp.vec3), ref: wp.array2d(dtype=wp.vec3),
               joint_vel: wp.array2d(dtype=wp.float32), acc: wp.array2d(dtype=wp.float32),
               lower: wp.array2d(dtype=wp.float32), upper: wp.array2d(dtype=wp.float32)):
    i = wp.tid()
    a_lin, a_ang = desired_acceleration(p, com_pos[i], com_vel[i], quat_to_matrix(quat[i]), ang_vel[i], ref[i, 0],
                                        ref[i, 1], ref[i, 2], ref[i, 3], ref[i, 4])
    for c in range(3):
        acc[i, c] = a_lin[c]
        acc[i, 3 + c] = a_ang[c]
    for j in range(12):
        lo, hi = available_torque(joint_vel[i, j], p.torque_max[j], p.speed_max[j])
        lower[i, j] = lo
        upper[i, j] = hi


@wp.kernel
def _ground_kernel(terrain: wp.array3d(dtype=wp.float32), mask: wp.array2d(dtype=wp.bool),
                   x: wp.array2d(dtype=wp.float32), out: wp.array2d(dtype=wp.float32)):
    r, i = wp.tid()
    out[r, i] = ground_height(terrain, mask, r, x[r, i])


@wp.kernel
def _swing_kernel(start: wp.array(dtype=wp.vec3), target: wp.array(dtype=wp.vec3),
                  scalars: wp.array2d(dtype=wp.float32), path_z: wp.array2d(dtype=wp.float32), samples: int,
                  obstacle_clearance: float, k_v: float, shape: wp.array2d(dtype=wp.float32),
                  pos: wp.array(dtype=wp.vec3), dpos: wp.array(dtype=wp.vec3), foothold: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    z = vec16f()
    for k in range(samples):
        z[k] = path_z[i, k]
    # scalars: progress, clearance, target ground z, then the Raibert stance duration and ground height
    apex_min, rise_end, fall_start = terrain_swing_shape(start[i][2], scalars[i, 2], z, samples,
                                                         1.0 / float(samples), scalars[i, 1], obstacle_clearance)
    shape[i, 0] = apex_min
    shape[i, 1] = rise_end
    shape[i, 2] = fall_start
    p, dp = swing_trajectory(start[i], target[i], scalars[i, 0], scalars[i, 1], apex_min, rise_end, fall_start)
    pos[i] = p
    dpos[i] = dp
    foothold[i] = raibert_foothold(start[i], target[i], start[i] - target[i], scalars[i, 3], scalars[i, 4],
                                   k_v, 0.15, 0.08, 0.022)


@wp.kernel
def _timing_kernel(contact: wp.array3d(dtype=wp.bool), ptr: wp.array(dtype=wp.int32),
                   shift: wp.array(dtype=wp.int32), spacing: int, horizon_len: int, dt: float,
                   elapsed: wp.array2d(dtype=wp.float32),
                   now: wp.array2d(dtype=wp.bool), switch_time: wp.array2d(dtype=wp.float32),
                   next_duration: wp.array2d(dtype=wp.float32), progress: wp.array2d(dtype=wp.float32)):
    i, leg = wp.tid()
    flag, s, r = contact_timing(contact, 0, ptr[i], contact.shape[1] - 1, spacing, horizon_len, shift[i], leg)
    now[i, leg] = flag
    switch_time[i, leg] = float(s) * dt
    next_duration[i, leg] = float(r - s) * dt
    progress[i, leg] = progress_from_times(elapsed[i, leg], float(s) * dt)


# ---------------------------------------------------------------------------------------------------
# per-piece tests
# ---------------------------------------------------------------------------------------------------


def _random_quat(n: int) -> torch.Tensor:
    q = torch.randn(n, 4, generator=GEN)
    return q / q.norm(dim=-1, keepdim=True) * _rand(n, 1, lo=0.9, hi=1.1)   # not unit: normalised inside


def test_kinematics_match_torch():
    n = 64
    kin = Go2LegKinematics()
    lo, hi = kin.joint_lower, kin.joint_upper
    q = lo + (hi - lo) * torch.rand(n, 4, 3, generator=GEN)
    q[:8, :, 2] = hi[:, 2] - 1e-3 * torch.rand(8, 4, generator=GEN)     # nearly stretched: near singular
    # IK targets: inside, outside and inside-out of the reachable shell, and near the hip axis
    target = kin.fk(q) + 0.15 * torch.randn(n, 4, 3, generator=GEN)
    target[:4] = kin.hip_offsets + 0.01 * torch.randn(4, 4, 3, generator=GEN)
    force = 80.0 * torch.randn(n, 4, 3, generator=GEN)
    quat = _random_quat(n)
    velocity = torch.randn(n, 4, 3, generator=GEN)
    outs = [torch.zeros(n, 4, 3) for _ in range(5)]
    outs[1] = torch.zeros(n, 4, 3, 3)
    _launch(_kinematics_kernel, (n, 4), [PARAMS, _w(q, wp.vec3), _w(target, wp.vec3), _w(force, wp.vec3),
                                         _w(quat, wp.vec4), _w(velocity, wp.vec3), _w(outs[0], wp.vec3),
                                         _w(outs[1], wp.mat33), _w(outs[2], wp.vec3), _w(outs[3], wp.vec3),
                                         _w(outs[4], wp.vec3)])
    foot, jac, ik, tau, dq = outs
    torch.testing.assert_close(foot, kin.fk(q), atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(jac, kin.jacobian(q), atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(ik, kin.ik(target), atol=2e-6, rtol=1e-6)
    rot = torch_quat_to_matrix(quat)
    torch.testing.assert_close(tau.reshape(n, 12), torch_joint_torques(kin.jacobian(q), force, rot),
                               atol=1e-4, rtol=1e-5)
    # the damped least-squares joint velocity: as close to float64 as torch's own float32 solve
    J = kin.jacobian(q)
    exact = swing_module._damped_solve(J.double(), velocity.double(), CFG.swing.jacobian_damping)
    torch32 = swing_module._damped_solve(J, velocity, CFG.swing.jacobian_damping)
    ok = slice(8, None)   # away from the singularity both are accurate ...
    torch.testing.assert_close(dq[ok].double(), exact[ok], atol=1e-4, rtol=1e-4)
    # ... near it both lose digits to the conditioning of J J^T + d^2 I, by the same order
    warp_err = (dq.double() - exact).abs().max().item()
    torch_err = (torch32.double() - exact).abs().max().item()
    assert warp_err <= 10 * torch_err + 1e-4


def test_the_stance_legs_jacobian_is_the_swing_legs_bit_for_bit():
    """The controller kernel's stance legs take their Jacobian from the one-call forward kinematics
    (foot_position_and_jacobian_in_base, checked against torch above), its swing legs at the desired angles
    from foot_jacobian_in_base: the same function of q, to the bit, wherever q lies."""
    n = 64
    kin = Go2LegKinematics()
    q = kin.joint_lower + (kin.joint_upper - kin.joint_lower) * torch.rand(n, 4, 3, generator=GEN)
    q[:8] = 20.0 * torch.randn(8, 4, 3, generator=GEN)  # far outside the limits: sin / cos's slow reduction
    jac, stance_jac = torch.zeros(n, 4, 3, 3), torch.zeros(n, 4, 3, 3)
    _launch(_stance_and_swing_jacobian_kernel, (n, 4), [PARAMS, _w(q, wp.vec3), _w(jac, wp.mat33),
                                                        _w(stance_jac, wp.mat33)])
    assert torch.equal(stance_jac, jac)


def _axis_angle_quat(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    axis = axis / axis.norm(dim=-1, keepdim=True)
    return torch.cat([torch.cos(angle / 2), torch.sin(angle / 2) * axis], dim=-1)


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    w1, x1, y1, z1 = a.unbind(-1)
    w2, x2, y2, z2 = b.unbind(-1)
    return torch.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], dim=-1)


def test_rotation_error_matches_torch_including_near_pi():
    n = 96
    quat = _random_quat(n).double()
    quat = quat / quat.norm(dim=-1, keepdim=True)
    angle = torch.cat([_rand(32, 1, lo=0.0, hi=2.5),                     # the log map's generic branch
                       _rand(48, 1, lo=2.70, hi=math.pi - 0.02),          # cos < -0.9: the near-pi branch
                       torch.zeros(8, 1), 1e-8 * torch.ones(8, 1)]).double()  # identical, and below 1e-7
    delta = _axis_angle_quat(torch.randn(n, 3, generator=GEN).double(), angle)
    quat_ref = _quat_mul(delta, quat)
    quat, quat_ref = quat.float(), quat_ref.float()
    rot, err = torch.zeros(n, 3, 3), torch.zeros(n, 3)
    _launch(_rotation_kernel, n, [_w(quat, wp.vec4), _w(quat_ref, wp.vec4), _w(rot, wp.mat33), _w(err, wp.vec3)])
    R = torch_quat_to_matrix(quat)
    torch.testing.assert_close(rot, R, atol=1e-6, rtol=1e-6)
    expected = torch_rotation_error(R, torch_quat_to_matrix(quat_ref))
    torch.testing.assert_close(err, expected, atol=2e-5, rtol=1e-5)
    # and the near-pi rows really ran that branch: |e| is the rotation angle
    torch.testing.assert_close(err[32:80].norm(dim=-1).double(), angle[32:80, 0], atol=1e-3, rtol=0)


def test_desired_acceleration_and_torque_envelope_match_torch():
    n = 64
    com_pos, com_vel, ang_vel = _rand(n, 3), _rand(n, 3, lo=-2, hi=2), _rand(n, 3, lo=-3, hi=3)
    quat = _random_quat(n)
    ref = torch.stack([_rand(n, 3), _rand(n, 3, lo=-2, hi=2), _rand(n, 3, lo=-20, hi=20), _rand(n, 3, lo=-0.5, hi=0.5),
                       _rand(n, 3, lo=-3, hi=3)], dim=1)
    joint_vel = _rand(n, 12, lo=-35.0, hi=35.0)
    acc, lower, upper = torch.zeros(n, 6), torch.zeros(n, 12), torch.zeros(n, 12)
    _launch(_pd_kernel, n, [PARAMS, _w(com_pos, wp.vec3), _w(com_vel, wp.vec3), _w(quat, wp.vec4),
                            _w(ang_vel, wp.vec3), _w(ref, wp.vec3), _w(joint_vel), _w(acc), _w(lower), _w(upper)])
    t = lambda v: torch.tensor(v, dtype=torch.float32)  # noqa: E731
    expected = torch_desired_acceleration(
        com_pos, com_vel, torch_quat_to_matrix(quat), ang_vel, ref[:, 0], ref[:, 1], ref[:, 2], ref[:, 3], ref[:, 4],
        gains=PDGains(t(CFG.kp_pos), t(CFG.kd_vel), t(CFG.kp_rot), t(CFG.kd_rot), t(CFG.lin_acc_min),
                      t(CFG.lin_acc_max), CFG.ang_acc_max))
    torch.testing.assert_close(acc, expected, atol=1e-4, rtol=1e-5)
    lo, hi = torch_available_torque(joint_vel, t(DESC.torque_limits), t(DESC.velocity_limits))
    assert torch.equal(lower, lo) and torch.equal(upper, hi)


def test_ground_height_matches_torch():
    # blocks with gaps and a step, some masked out; points over blocks, gaps, edges and past the ends
    terrain = torch.tensor([[[-1.0, 1.0, 0.0], [1.0, 2.0, 0.1], [2.3, 3.7, 0.1], [4.0, 5.0, 0.3]],
                            [[-1.0, 0.5, 0.0], [0.8, 2.0, -0.1], [9.0, 9.5, 2.0], [0.0, 0.0, 0.0]],
                            [[0.0, 0.0, 0.7], [0.0, 0.0, 0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    mask = torch.tensor([[True, True, True, True], [True, True, False, False], [False, False, False, False]])
    x = torch.cat([_rand(3, 200, lo=-2.0, hi=6.0), terrain[:, :, 0], terrain[:, :, 1]], dim=1)
    out = torch.zeros_like(x)
    _launch(_ground_kernel, tuple(x.shape), [_w(terrain), _w(mask), _w(x), _w(out)])
    assert torch.equal(out, torch_ground_height(terrain, mask, x))


def test_swing_trajectory_terrain_shape_and_foothold_match_torch():
    n, samples = 256, 8
    start = torch.stack([_rand(n), _rand(n), _rand(n, lo=0.0, hi=0.15)], dim=-1)
    target = torch.stack([start[:, 0] + _rand(n, lo=0.0, hi=0.4), _rand(n), _rand(n, lo=-0.05, hi=0.15)], dim=-1)
    tops = torch.tensor([0.0, 0.1, -0.5]) + DESC.foot_radius
    path_z = tops[torch.randint(0, 3, (n, samples), generator=GEN)]
    path_z[: n // 4] = start[: n // 4, 2:] - 0.002     # flat ground: the plain curve
    progress = _rand(n, lo=-0.1, hi=1.1)                # clamped to [0, 1]
    clearance = _rand(n, lo=0.02, hi=0.1)
    target_ground = tops[torch.randint(0, 2, (n,), generator=GEN)]
    raibert = torch.stack([_rand(n, lo=0.0, hi=0.3), _rand(n, lo=-0.1, hi=0.2)], -1)   # stance time, ground
    scalars = torch.cat([torch.stack([progress, clearance, target_ground], -1), raibert], -1)
    shape, pos, dpos, foothold = torch.zeros(n, 3), torch.zeros(n, 3), torch.zeros(n, 3), torch.zeros(n, 3)
    k_v = CFG.swing.raibert_velocity_gain
    _launch(_swing_kernel, n, [_w(start, wp.vec3), _w(target, wp.vec3), _w(scalars), _w(path_z), samples,
                               CFG.swing.obstacle_clearance, k_v, _w(shape), _w(pos, wp.vec3), _w(dpos, wp.vec3),
                               _w(foothold, wp.vec3)])
    frac = (torch.arange(samples, dtype=torch.float32) + 0.5) / samples
    apex_min, rise_end, fall_start = torch_terrain_swing_shape(start[:, 2], target_ground, path_z, frac, clearance,
                                                               CFG.swing.obstacle_clearance)
    torch.testing.assert_close(shape, torch.stack([apex_min, rise_end, fall_start], -1), atol=1e-6, rtol=1e-6)
    assert (rise_end < 0.5).any() and (fall_start > 0.5).any() and torch.isinf(apex_min).any()  # every branch
    p, dp = torch_swing_trajectory(start, target, progress, clearance, apex_min, rise_end, fall_start)
    torch.testing.assert_close(pos, p, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(dpos, dp, atol=1e-5, rtol=1e-5)
    expected = torch_raibert(start.unsqueeze(1), target, start - target, raibert[:, 0:1], raibert[:, 1:2],
                             k_v=k_v, foot_height_above_ground=0.022).squeeze(1)
    torch.testing.assert_close(foothold, expected, atol=1e-6, rtol=1e-6)


def test_contact_timing_and_progress_match_torch():
    n, T, spacing, steps = 40, 300, 5, 50
    # blocky random flags (runs of 20-120 steps), as references have
    runs = torch.randint(20, 120, (4, 16), generator=GEN)
    flags = torch.zeros(1, T, 4, dtype=torch.bool)
    for leg in range(4):
        edges = torch.cumsum(runs[leg], 0)
        flags[0, :, leg] = (torch.searchsorted(edges, torch.arange(T), right=True) % 2) == 0
    ptr = torch.randint(0, T + 20, (n,), generator=GEN, dtype=torch.int32)   # past the end too: clamped
    ptr[:3] = torch.tensor([0, 2, T - 3])            # shifts that reach before the start and past the end
    # lift-offs moved by -20..20 entries (the first 10 envs unshifted, today's schedule)
    shift = torch.randint(-20, 21, (n,), generator=GEN, dtype=torch.int32)
    shift[3:10] = 0
    shift[:3] = torch.tensor([-20, -7, 20], dtype=torch.int32)
    dt = spacing * 0.002
    elapsed = _rand(n, 4, lo=0.0, hi=0.3)
    elapsed[:4] = 0.0
    now, switch = torch.zeros(n, 4, dtype=torch.bool), torch.zeros(n, 4)
    nxt, progress = torch.zeros(n, 4), torch.zeros(n, 4)
    _launch(_timing_kernel, (n, 4), [_w(flags), _w(ptr), _w(shift), spacing, steps + 1, dt, _w(elapsed), _w(now),
                                     _w(switch), _w(nxt), _w(progress)])
    index = torch.minimum(ptr.long()[:, None] + spacing * torch.arange(steps + 1), torch.tensor(T - 1))
    # the torch twin: the whole reference's flags shifted, then the horizon gathered
    horizon = shift_liftoff(flags.expand(n, T, 4), shift).gather(1, index[..., None].expand(n, steps + 1, 4))
    timing = contact_timing_from_horizon(horizon, dt, dtype=torch.float32)
    assert torch.equal(now, timing.contact)
    assert torch.equal(switch, timing.time_to_switch) and torch.equal(nxt, timing.next_state_duration)
    assert torch.equal(progress, torch_progress_from_times(elapsed, timing.time_to_switch))
    assert timing.switches_in_horizon.any() and (~timing.switches_in_horizon).any()
    # the shift does move the schedule: against the unshifted one, some switch times differ
    plain = contact_timing_from_horizon(flags[0, index], dt, dtype=torch.float32)
    moved = (timing.time_to_switch != plain.time_to_switch).any(-1)
    assert moved[shift != 0].any() and not moved[shift == 0].any()


# ---------------------------------------------------------------------------------------------------
# the whole step against LocoJumpController in a TrackedGo2
# ---------------------------------------------------------------------------------------------------

SEQUENCE = {"primitives": [{"type": "trot", "duration": 1.0, "speed": 0.8},
                           {"type": "jump", "distance": 0.6, "height": 0.1},
                           {"type": "jump", "distance": 0.9, "gap": 0.3}]}
# Each env starts at its own reference step (placed standing at the reference state there), so 520 steps cover
# the trot, the take-off, flight and landing of the step-up jump, and the gap jump's take-off, flight and
# landing beyond the gap.
START_STEPS = (0, 100, 250, 400, 450, 480, 500, 520)
PHYSICS_STEPS = 520
F_TOL = 0.25            # N, see the module docstring


@pytest.fixture(scope="module")
def library():
    from locojump.reference.library import ReferenceLibrary

    return ReferenceLibrary.build([SEQUENCE], device="cpu")


def _start_world(library, starts: tuple[int, ...]):
    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2, TrackingConfig
    from locojump.reference.library import POS, VEL

    n = len(starts)
    from locojump.controllers.locojump_controller import ControllerConfig

    # the torch composition drives the robots; the Warp kernel is fed the same states alongside
    world = TrackedGo2(library, SimConfig(num_envs=n, device="cpu", use_graph=True),
                       ControllerConfig(backend="torch"), tracking=TrackingConfig(capture_graph=False))
    world.reset()
    # TrackedGo2.reset at chosen reference steps: the robot standing at the reference state there
    ids = torch.arange(n)
    world.tracker.ptr.copy_(torch.tensor(starts))
    state = world.tracker.current()["state"]
    qpos = world.sim.stand_qpos.expand(n, -1).clone()
    qpos[:, 0:3] = state[:, POS] - world.controller.com_offset
    qvel = torch.zeros(n, world.sim.qvel.shape[1])
    qvel[:, 0:3] = state[:, VEL]
    world.sim.reset_worlds(ids, qpos, qvel)
    world.controller.reset(ids, world.sim.foot_pos[ids].clone())
    return world


@pytest.mark.slow
def test_warp_controller_matches_the_torch_controller_step_by_step(library, monkeypatch):
    world = _start_world(library, START_STEPS)
    n = world.num_envs
    torch_ctrl = world.controller
    warp_ctrl = WarpLocoJumpController.from_tracked(world)
    warp_ctrl.reset(torch.arange(n), world.sim.foot_pos.clone())

    # How far the torch oracle's own swing joint velocity moves under 1-ulp noise on the inputs of its float32
    # chain foot target (base frame) -> IK -> Jacobian -> dq = J^T (J J^T + d^2 I)^-1 v (module docstring).
    kin = torch_ctrl.swing.kinematics
    ik, jacobian, damped = kin.ik, kin.jacobian, swing_module._damped_solve
    noise = torch.Generator().manual_seed(11)
    recorded: dict[str, torch.Tensor] = {}

    def ik_recorded(foot_pos_base):
        recorded["target"] = foot_pos_base
        return ik(foot_pos_base)

    def damped_solve_recorded(jac, velocity, damping):
        out = damped(jac, velocity, damping)
        target = recorded["target"].double()
        exact = damped(jacobian(ik(target)), velocity.double(), damping)
        spread = (out.double() - exact).abs()
        for _ in range(4):
            noisy_target, noisy_velocity = (x * (1.0 + 1.2e-7 * torch.randn(x.shape, generator=noise, dtype=x.dtype))
                                            for x in (target.float(), velocity))
            noisy = damped(jacobian(ik(noisy_target)), noisy_velocity, damping)
            spread = torch.maximum(spread, (noisy.double() - exact).abs())
        recorded["dq_spread"] = spread.amax(-1).float()   # [B,4]
        return out

    monkeypatch.setattr(kin, "ik", ik_recorded)
    monkeypatch.setattr(swing_module, "_damped_solve", damped_solve_recorded)

    kd = CFG.swing.kd
    gen = torch.Generator().manual_seed(int(os.environ.get("SEED", 3)))
    worst: dict[str, float] = {}
    seen = {"stance": 0, "swing": 0, "flight": 0, "late": 0, "touchdown": 0, "on_step": 0, "over_gap": 0}
    gap_start, gap_end = float(library.terrain[0, 1, 1]), float(library.terrain[0, 2, 0])  # between blocks 1, 2
    prev_contact = None
    warm_outcomes = torch.zeros(len(WarmStart), dtype=torch.long)

    def check(name: str, actual: torch.Tensor, expected: torch.Tensor, atol: float, rtol: float = 0.0) -> None:
        diff = (actual.double() - expected.double()).abs()
        worst[name] = max(worst.get(name, 0.0), float(diff.max()))
        bad = diff > atol + rtol * expected.double().abs()
        assert not bad.any(), f"{name}: step {step}, max diff {float(diff.max()):.3g} at {bad.nonzero()[0].tolist()}"

    for step in range(PHYSICS_STEPS):
        if step % 5 == 0:   # a policy step: a new residual, held for 5 physics steps
            # and a lift-off shift of -10..10 reference entries per env (env 0 keeps the reference's schedule)
            shift = torch.randint(-10, 11, (n,), generator=gen, dtype=torch.int32)
            shift[0] = 0
            _random_residual(world, gen, shift)
        jac_norm = torch.linalg.matrix_norm(torch_ctrl.kinematics.jacobian(world.sim.joint_pos), ord=2)  # [B,4]
        w = warp_ctrl.step_tracked(world, world.delta_state, world.delta_feet)   # before the sim moves
        t = world.physics_step(world.delta_state, world.delta_feet)
        sched = t.schedule
        has_qp = w.forces[..., 2].abs().sum(-1) > 0   # a stance leg carries at least f_min
        warm_outcomes += torch.bincount(warp_ctrl.qp_warm[has_qp].long(), minlength=len(WarmStart))

        assert torch.equal(w.schedule.contact, sched.contact)
        assert torch.equal(w.qp_status, t.qp_status)
        assert torch.equal(warp_ctrl.landed, torch_ctrl.landed)
        check("time_in_state", warp_ctrl.time_in_state, torch_ctrl.schedule.time_in_state, 1e-6)
        for k in ("swing_progress", "stance_duration", "swing_duration"):
            check(k, getattr(w.schedule, k), getattr(sched, k), 1e-6)
        check("com_pos", w.com_pos, t.com_pos, 1e-5, 1e-5)
        check("com_vel", w.com_vel, t.com_vel, 1e-5, 1e-5)
        check("reference", torch.cat(warp_ctrl.reference, -1), torch.cat(world.last_reference[:5], -1), 0.0)
        check("desired_acc", w.desired_acc, t.desired_acc, 1e-4, 1e-5)
        check("foot_target", w.foot_target, t.foot_target, 1e-5, 1e-5)
        check("liftoff_pos", warp_ctrl.liftoff_pos, torch_ctrl.swing.liftoff_pos, 1e-5, 1e-5)
        check("forces", w.forces, t.forces, F_TOL)
        check("last_forces", warp_ctrl.last_forces, torch_ctrl.last_forces, F_TOL)
        # torques: stance legs within ||J|| |df| of each other, swing legs within the oracle's own dq error
        stance = sched.contact & torch_ctrl.landed
        force_diff = (w.forces - t.forces).norm(dim=-1)
        extra = torch.where(stance, 1.01 * jac_norm * force_diff, 8.0 * kd * recorded["dq_spread"])
        tol = 2e-3 + 1e-4 * t.torque.abs() + extra.repeat_interleave(3, dim=-1)
        diff = (w.torque - t.torque).abs()
        worst["torque"] = max(worst.get("torque", 0.0), float(diff.max()))
        worst["torque_beyond_2e-3"] = max(worst.get("torque_beyond_2e-3", 0.0), float((diff - 2e-3).clamp(min=0).max()))
        swing_j = (~stance).repeat_interleave(3, dim=-1)
        ratio = ((diff - 2e-3).clamp(min=0) / (kd * recorded["dq_spread"].repeat_interleave(3, dim=-1)))[swing_j]
        if ratio.numel():
            worst["swing_ratio"] = max(worst.get("swing_ratio", 0.0), float(ratio.max()))
        assert (diff <= tol).all(), f"torque: step {step}, diff {diff.max():.3g}, tol there {tol[diff > tol]}"

        seen["stance"] += int(stance.all(-1).sum())
        seen["swing"] += int((~sched.contact).any(-1).sum())
        seen["flight"] += int((~sched.contact).all(-1).sum())
        seen["late"] += int((sched.contact & ~torch_ctrl.landed).sum())
        if prev_contact is not None:
            seen["touchdown"] += int((sched.contact & ~prev_contact).sum())
        prev_contact = sched.contact.clone()
        swing_legs = ~sched.contact
        seen["on_step"] += int((swing_legs & (t.foot_target[..., 2] > 0.1)).sum())   # landing on the 10 cm step
        ref_x = world.last_reference.pos[:, 0]
        seen["over_gap"] += int(((ref_x > gap_start) & (ref_x < gap_end) & (~sched.contact).all(-1)).sum())

    assert all(v > 0 for v in seen.values()), seen
    assert seen["flight"] >= 200 and seen["touchdown"] >= 50, seen
    hit_rate = float(warm_outcomes[WarmStart.ACCEPTED] / warm_outcomes.sum())
    print("\nworst differences:", {k: f"{v:.3g}" for k, v in worst.items()}, "\nphases (env-steps):", seen,
          f"\nstance QP warm start (none, accepted, rejected): {warm_outcomes.tolist()}, hit rate {hit_rate:.3f}")
    assert hit_rate >= 0.8


_STATE_NAMES = ("time_in_state", "last_contact", "started", "landed", "last_forces", "liftoff_pos", "liftoff_set",
                "qp_active_set")
_STEP_NAMES = ("torque", "forces", "qp_status", "qp_iterations", "qp_warm", "desired_acc", "foot_target", "com_pos",
               "com_vel", "contact", "swing_progress", "stance_duration", "swing_duration", *_STATE_NAMES)


def _world_and_twin(library, n: int, twin_option: dict | None = None, **option):
    """An `n`-env closed loop driven by a Warp controller with the ControllerConfig `option` set, and a second
    controller of the same world with it unset (boolean options) or set to `twin_option`: (world, driving
    controller, twin)."""
    import dataclasses

    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2, TrackingConfig

    world = TrackedGo2(library, SimConfig(num_envs=n, device="cpu", use_graph=True), ControllerConfig(**option),
                       tracking=TrackingConfig(capture_graph=False))
    world.reset(random_start=True)
    twin = WarpLocoJumpController.from_tracked(
        world, dataclasses.replace(world.controller.cfg, **(twin_option or {k: False for k in option})))
    twin.reset(None, world.sim.foot_pos.clone())
    return world, world.warp_controller, twin


def _random_residual(world, gen: torch.Generator, liftoff_shift: torch.Tensor | None = None) -> None:
    """A policy step's residual, as the closed-loop tests draw it: small random reference and foot offsets."""
    n = world.num_envs
    world.set_residual(0.02 * torch.randn(n, 12, generator=gen), 0.01 * torch.randn(n, 4, 3, generator=gen),
                       liftoff_shift)


def _step_twin_beside(world, driving, twin):
    """One physics step: the twin computes from the driving controller's state (copied in), then the driving
    controller steps the robots. Returns the twin's output."""
    for name in _STATE_NAMES:
        getattr(twin, name).copy_(getattr(driving, name))
    expected = twin.step_tracked(world, world.delta_state, world.delta_feet, write_ctrl=False)
    world.physics_step(world.delta_state, world.delta_feet)
    return expected


def _step_both_and_compare(world, driving, twin, step: int):
    """_step_twin_beside, then every output and state tensor must be equal bit for bit. Returns the twin's
    output."""
    expected = _step_twin_beside(world, driving, twin)
    for name in _STEP_NAMES:
        assert torch.equal(getattr(driving, name), getattr(twin, name)), f"{name} differs at step {step}"
    for a, b in zip(driving.reference, twin.reference, strict=True):
        assert torch.equal(a, b)
    return expected


@pytest.mark.slow
def test_two_pass_step_equals_one_pass_bit_for_bit(library):
    """The two-launch step (a warm pass deferring every env whose QP needs the interior point, then a cold
    pass over those alone) writes exactly what one launch writes, every output and every state tensor, along
    a closed loop with stance changes, jumps and flights; the deferred list holds exactly the envs solved
    cold."""
    n = 12
    world, two, one = _world_and_twin(library, n, twin_option={"qp_deferred_cold_solves": False}, qp_solver="fused",
                                      qp_deferred_cold_solves=True)
    assert two.two_pass and not one.two_pass
    gen = torch.Generator().manual_seed(5)
    deferred_steps = 0
    for step in range(300):
        if step % 5 == 0:
            _random_residual(world, gen)
        expected = _step_both_and_compare(world, two, one, step)   # the two-pass controller drives the robots
        has_qp = expected.forces[..., 2].abs().sum(-1) > 0
        cold = has_qp & (one.qp_warm != int(WarmStart.ACCEPTED))
        count = int(two.deferred_count[0])
        assert count == int(cold.sum()), f"step {step}: {count} deferred, {int(cold.sum())} cold solves"
        assert sorted(two.deferred_envs[:count].tolist()) == cold.nonzero().flatten().tolist()
        deferred_steps += 0 < count < n
    assert deferred_steps >= 10, deferred_steps


@pytest.mark.slow
def test_grouped_threads_step_every_env_as_the_identity_order_does(library):
    """`group_alike` (ControllerConfig.qp_group_threads) reorders which thread steps which env, by contact
    pattern and last QP iterations; along a closed loop with stance changes, jumps and flights every output
    and state tensor is bit for bit what the identity order writes, while the order really is another
    permutation of the envs."""
    n = 12
    world, grouped, plain = _world_and_twin(library, n, qp_group_threads=True)
    assert grouped.group_threads and not plain.group_threads
    gen = torch.Generator().manual_seed(7)
    reordered = 0
    for step in range(200):
        if step % 5 == 0:      # a policy step: a new residual, and the threads regrouped as TrackedGo2.step does
            _random_residual(world, gen)
            grouped.group_alike()
            order = grouped.thread_env
            assert sorted(order.tolist()) == list(range(n))
            reordered += not torch.equal(order, torch.arange(n))
        _step_both_and_compare(world, grouped, plain, step)       # the grouped controller drives the robots
    assert reordered >= 20, reordered


@pytest.mark.slow
def test_warm_tries_across_leg_switches_find_the_cold_optimum(library):
    """ControllerConfig.qp_warm_across_leg_switches: where a touchdown or lift-off changed the stance legs,
    the previous active set moved to the new legs (warm_set_on_legs) is tried instead of a cold solve. Along a
    closed loop with stance changes, jumps and flights, fed the same states, the forces are those of the
    controller without the option: bit for bit where the legs did not change (the same word), to the
    solver's tolerance at the switches (both answers are verified KKT points); and the switches take the
    warm set, half of them in this loop."""
    n = 12
    world, across, plain = _world_and_twin(library, n, qp_warm_across_leg_switches=True)
    gen = torch.Generator().manual_seed(9)
    switches = accepted = 0
    for step in range(300):
        if step % 5 == 0:
            _random_residual(world, gen)
        had_set = across.qp_active_set != 0
        _step_twin_beside(world, across, plain)   # the controller with the option drives
        solved = plain.qp_status == int(QPStatus.SOLVED)
        assert torch.equal(across.qp_status[solved], plain.qp_status[solved]), f"step {step}"
        same_legs = plain.qp_warm != int(WarmStart.NONE)
        assert torch.equal(across.forces[same_legs], plain.forces[same_legs]), f"step {step}"
        assert torch.equal(across.qp_warm[same_legs], plain.qp_warm[same_legs]), f"step {step}"
        torch.testing.assert_close(across.forces, plain.forces, atol=1e-3, rtol=1e-4, msg=f"step {step}")
        has_qp = plain.forces[..., 2].abs().sum(-1) > 0
        switch = has_qp & had_set & ~same_legs
        switches += int(switch.sum())
        accepted += int((switch & (across.qp_warm == int(WarmStart.ACCEPTED))).sum())
    # the option really tries there: 53 of 109 switches took the warm set in this loop (the rest were rejected
    # and solved cold, with the same forces)
    assert switches >= 20, switches
    assert accepted >= 0.3 * switches, (accepted, switches)


@pytest.mark.slow
def test_tiled_qp_step_equals_the_fused_one_to_solver_tolerance(library):
    """ControllerConfig.qp_solver "tiled": the step is three launches (the QP's data, tiled_stance_qp_kernel,
    the step with its forces). Along a closed loop with stance changes, jumps and flights that it drives, fed
    the same states, the fused controller (one thread per env, warm-started) computes the same step: every
    output that does not depend on the QP bit for bit, the forces and torques to the solvers' tolerance (both
    are the QP's optimum), the same statuses; the tiled QP has no warm start (no set, no warm try)."""
    n = 12
    world, tiled, fused = _world_and_twin(library, n, twin_option={"qp_solver": "fused"}, qp_solver="tiled")
    assert tiled.tiled_qp and not fused.tiled_qp
    gen = torch.Generator().manual_seed(11)
    loaded = unsolved = 0
    for step in range(300):
        if step % 5 == 0:
            _random_residual(world, gen)
        _step_twin_beside(world, tiled, fused)   # the tiled controller drives the robots
        for name in ("desired_acc", "foot_target", "com_pos", "com_vel", "contact", "swing_progress",
                     "stance_duration", "swing_duration", "time_in_state", "last_contact", "landed"):
            assert torch.equal(getattr(tiled, name), getattr(fused, name)), f"{name} differs at step {step}"
        assert torch.equal(tiled.qp_status, fused.qp_status), f"step {step}"
        solved = tiled.qp_status == int(QPStatus.SOLVED)
        torch.testing.assert_close(tiled.forces[solved], fused.forces[solved], atol=1e-3, rtol=1e-4,
                                   msg=f"step {step}")
        torch.testing.assert_close(tiled.torque[solved], fused.torque[solved], atol=1e-3, rtol=1e-4,
                                   msg=f"step {step}")
        assert (tiled.qp_active_set == 0).all() and (tiled.qp_warm == int(WarmStart.NONE)).all()
        loaded += int(((tiled.forces[..., 2] > 0).any(-1) & solved).sum())
        unsolved += int((~solved).sum())
    assert loaded > 0.5 * 300 * n, loaded  # most steps have legs in stance (the QP is exercised)
    assert unsolved < 0.01 * 300 * n, unsolved  # (infeasible QPs, both solvers alike: the same status)


def test_lanes_qp_step_equals_the_fused_one(library):
    """ControllerConfig.qp_solver "lanes": the step is three launches (the QP's data and warm set, the lanes
    kernel, the step with its forces). Along a closed loop it drives, fed the same states, the fused controller
    computes the same step: every output that does not depend on the QP bit for bit, the forces and torques to
    the solvers' tolerance, and the same statuses, warm-start outcomes and active sets (the two kernels run
    the same algorithm; only the Newton systems are solved another way)."""
    n = 8
    world, lanes, fused = _world_and_twin(library, n, twin_option={"qp_solver": "fused"}, qp_solver="lanes")
    assert lanes.lanes_qp and not fused.lanes_qp and lanes.params.qp_warm_start
    gen = torch.Generator().manual_seed(12)
    accepted = 0
    for step in range(150):
        if step % 5 == 0:
            _random_residual(world, gen)
        _step_twin_beside(world, lanes, fused)
        for name in ("desired_acc", "foot_target", "com_pos", "com_vel", "contact", "swing_progress",
                     "stance_duration", "swing_duration", "time_in_state", "last_contact", "landed"):
            assert torch.equal(getattr(lanes, name), getattr(fused, name)), f"{name} differs at step {step}"
        assert torch.equal(lanes.qp_status, fused.qp_status), f"step {step}"
        assert torch.equal(lanes.qp_warm, fused.qp_warm), f"step {step}"
        assert torch.equal(lanes.qp_active_set, fused.qp_active_set), f"step {step}"
        torch.testing.assert_close(lanes.forces, fused.forces, atol=1e-3, rtol=1e-4, msg=f"step {step}")
        torch.testing.assert_close(lanes.torque, fused.torque, atol=1e-3, rtol=1e-4, msg=f"step {step}")
        accepted += int((lanes.qp_warm == int(WarmStart.ACCEPTED)).sum())
    assert accepted > 0.5 * 150 * n, accepted  # the warm start is taken on most steps


# ---------------------------------------------------------------------------------------------------
# graph safety
# ---------------------------------------------------------------------------------------------------


def test_step_allocates_nothing_and_reuses_its_outputs(library):
    """step() runs no torch op at all (so no allocation, no host sync, no host-to-device copy) and returns
    the same ControllerOutput of the same tensors every call; resets by index or by mask are graph-safe.
    Absent residuals and bias torques mean zeros."""
    n = 3
    ctrls = [WarpLocoJumpController(n, library, device="cpu") for _ in range(2)]
    q = torch.tensor(DESC.stand_joint_pos, dtype=torch.float32).expand(n, 12).contiguous()
    qpos = torch.zeros(n, 19)
    qpos[:, 2] = DESC.stand_base_height
    qpos[:, 3] = 1.0
    qpos[:, 7:] = q
    qvel = torch.zeros(n, 18)
    force = torch.full((n, 4), 40.0)
    ref, ptr = torch.zeros(n, dtype=torch.int64), torch.tensor([0, 5, 10])   # the opening stand
    feet = Go2LegKinematics().foot_position_in_world(qpos[:, 0:3], torch.eye(3).expand(n, 3, 3), q)
    inputs = (qpos[:, 0:3], qpos[:, 3:7], qvel[:, 0:3], qvel[:, 3:6], qpos[:, 7:], qvel[:, 6:], None, force, ref, ptr)
    for c in ctrls:
        c.reset(None, feet)
    first = ctrls[0].step(*inputs)
    ptrs = [x.data_ptr() for x in (*first[:4], *first.schedule, *first[5:], *ctrls[0].reference)]
    zeros = (torch.zeros(n, 12), torch.zeros(n, 12), torch.zeros(n, 4, 3))
    ctrl = torch.zeros(n, 12)   # e.g. sim.ctrl: the kernel writes the torque there too
    ctrls[1].step(*inputs[:6], zeros[0], *inputs[7:], zeros[1], zeros[2], ctrl)
    for _ in range(3):
        rec = OpRecorder()
        with rec:
            out = ctrls[0].step(*inputs)
            ctrls[1].step(*inputs[:6], zeros[0], *inputs[7:], zeros[1], zeros[2], ctrl)
        assert rec.ops == [], rec.ops
        assert out is first
        assert [x.data_ptr() for x in (*out[:4], *out.schedule, *out[5:], *ctrls[0].reference)] == ptrs
    for a, b in zip(ctrls[0].output, ctrls[1].output, strict=True):
        for x, y in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,), strict=True):
            assert torch.equal(x, y)
    assert torch.equal(ctrl, ctrls[1].torque)
    assert (first.qp_status == 1).all()
    # the same state again: the stance QP's warm start (on by default) is accepted, with no interior point
    assert (ctrls[0].qp_warm == WarmStart.ACCEPTED).all() and (ctrls[0].qp_iterations == 0).all()
    assert (ctrls[0].qp_active_set != 0).all()
    np.testing.assert_allclose(first.forces[:, :, 2].sum(-1).numpy(), DESC.mass * 9.81, rtol=0.2)
    # resets: by index and by a [B] mask with [B,4,3] feet run no graph-unsafe op and touch only their envs
    c = ctrls[0]
    before = c.time_in_state.clone()
    index, mask, feet1, feet2 = torch.tensor([1]), torch.tensor([False, False, True]), feet[1:2] + 1.0, feet + 2.0
    rec = OpRecorder()
    with rec:
        c.reset(index, feet1)
        c.reset(mask, feet2)
    assert not [op for op in rec.ops if any(bad in op for bad in ("_local_scalar_dense", "nonzero", "lift_fresh"))]
    assert torch.equal(c.time_in_state[0], before[0]) and (c.time_in_state[1:] == 0).all()
    assert not c.started[1:].any() and c.started[0]
    assert c.qp_active_set[0] != 0 and (c.qp_active_set[1:] == 0).all()  # a new episode solves cold
    torch.testing.assert_close(c.liftoff_pos[1:], feet[1:] + torch.tensor([1.0, 2.0]).view(2, 1, 1))
