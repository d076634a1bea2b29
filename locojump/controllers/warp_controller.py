"""The whole controller step of :class:`~locojump.controllers.locojump_controller.LocoJumpController` as one
Warp kernel, one thread per environment. (Over 1000 lines: the kernel sits with the @wp.func twin of each
torch step it fuses, so every pair is read against its twin in one place.)

Why: the torch controller is ~600 small tensor ops per physics step. On an H100 that is launch-bound (even
replayed from a CUDA graph each op costs ~1-2 us, so the step costs ~1 ms whatever the batch), and on the
CPU it is ~3-4 ms for 16 envs. Here every env's step (reference lookup, gait schedule, PD law, stance QP,
swing legs, torque limits) is straight-line code in one thread, so a physics step is three launches:
this kernel -> MuJoCo Warp's step -> the tracker. The torch controller stays the readable reference and
the test oracle (tests/test_warp_controller.py runs both on the same states and compares them).

Numerics follow the torch code op for op, in float32, with the same clamps, branch conditions and epsilons,
so the two agree to float rounding; with ``qp_solver="fused"`` the stance QP is the fused solver's
:func:`solve_stance_qp` (float64 inside), called with exactly the arguments :class:`FusedStanceQP.solve`
builds. With the default ``"lanes"`` (and ``"tiled"``) a step is three launches: this kernel writes the QP's
data and stops (QP_BUILD_PASS), the QP kernel solves it (stance_qp_lanes, four lanes per env), and this
kernel runs again with its forces (QP_APPLY_PASS). Each ``@wp.func`` below
names its torch twin; they are usable from other kernels (the tests call them from tiny kernels).

Per env b the kernel does what ``TrackedGo2.physics_step`` does before the physics step:

1. the reference at (ref[b], ptr[b]) and its contact horizon from the library arrays (the tracker's
   ``current`` / ``horizon``: entries spaced ``horizon_spacing`` steps, clamped at the reference's last
   step), plus the policy residual (``delta_state``, ``delta_feet``);
2. ``ReferenceContactSchedule.update``, the landed / late / early-lift-off logic of ``compute``;
3. ``desired_acceleration`` and the stance QP with the joint-torque rows, warm-started from the env's last
   verified active set (``qp_active_set``, ``ControllerConfig.qp_warm_start``; a reset zeroes it, a
   touchdown or lift-off makes it not fit, and the QP then solves cold);
4. the swing legs (``SwingLegController.compute`` with the terrain of ref[b] for the landing heights and
   the swing path), torque assembly and the torque-speed limits.

With ``ControllerConfig.qp_deferred_cold_solves`` a step is two launches of the kernel (QP_WARM_PASS over all
envs, QP_COLD_PASS over the envs the first deferred to a cold QP solve), bit-identical to one launch; off
by default, since on an H200 it was slower (see the config field).

It updates the controller state in place and writes preallocated outputs; :class:`WarpLocoJumpController`
holds both as torch tensors and launches the kernel on torch's current stream, allocating nothing, so the
step can be captured in a CUDA graph.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
import torch
import warp as wp

from locojump.assets.go2_description import go2_description
from locojump.controllers.gait import LegSchedule
from locojump.controllers.locojump_controller import (
    ControllerConfig,
    ControllerOutput,
    check_controller_config,
    stance_force_max,
)
from locojump.controllers.stance_qp_kernel import (
    NO_WARM_SET,
    NUM_DUALS,
    WP_DEFERRED,
    WP_WARM_REJECTED,
    StanceQPParams,
    StanceQPSolution,
    default_block_dim,
    make_stance_qp_params,
    mat43f,
    mat123f,
    solve_stance_qp,
    vec12f,
    warm_set_on_legs,
)
from locojump.controllers.stance_qp_lanes import default_lanes, default_lanes_block_dim, lanes_qp_kernel
from locojump.controllers.stance_qp_tiled import TiledQPScratch, default_tiled_block_dim, tiled_stance_qp_kernel
from locojump.envs.reset_kernels import controller_reset_masked_kernel
from locojump.reference.srb import planning_model_from_go2
from locojump.warp_streams import current_warp_stream

__all__ = [
    "MAX_PATH_SAMPLES",
    "QP_COLD_PASS",
    "QP_SINGLE_PASS",
    "QP_WARM_PASS",
    "ControllerParams",
    "TrackedReference",
    "WarpLocoJumpController",
    "available_torque",
    "com_from_base",
    "contact_timing",
    "controller_step_kernel",
    "damped_solve",
    "desired_acceleration",
    "foot_jacobian_in_base",
    "foot_position_and_jacobian_in_base",
    "ground_height",
    "inertia_world",
    "joint_torques_from_forces",
    "leg_inverse_kinematics",
    "make_controller_params",
    "progress_at_fraction",
    "progress_from_times",
    "quat_to_matrix",
    "reset_deferred_count_kernel",
    "raibert_foothold",
    "rotation_error",
    "rpy_to_matrix",
    "shifted_flag",
    "smoothstep",
    "swing_joint_pd",
    "swing_trajectory",
    "terrain_swing_shape",
    "vec16f",
]

# The kernel is forward only: no adjoint code (halves the generated code and the compile time).
wp.set_module_options({"enable_backward": False})

MAX_PATH_SAMPLES = 16
"""Most points along a swing path where the ground is read (``SwingLegConfig.terrain_samples``)."""
vec16f = wp.types.vector(length=MAX_PATH_SAMPLES, dtype=wp.float32)

_F32 = np.float32
_EPS32 = float(torch.finfo(torch.float32).eps)    # swing-duration floor of SwingLegController.compute
_TINY32 = float(torch.finfo(torch.float32).tiny)  # denominator floor of gait.progress_from_times
_TINY = wp.constant(_TINY32)
_EPS = wp.constant(_EPS32)


@wp.struct
class ControllerParams:
    """Constants of one controller, shared by all envs; built by :func:`make_controller_params` exactly as
    ``LocoJumpController.__init__`` (and the torch functions' Python-scalar arithmetic) derives them."""

    # ---- robot (Go2 description) ----
    com_offset: wp.vec3            # COM in the base frame at the standing pose
    inertia_body: wp.mat33         # composite inertia about the COM, base frame
    hip_offsets: mat43f            # hip joint in the base frame, row = leg
    thigh_offsets: mat43f          # thigh joint in the hip frame
    shoulder_offsets: mat43f       # hip + thigh offsets (the Raibert "hip"), summed in float32
    thigh_length: wp.float32
    calf_length: wp.float32
    ik_thigh_sq: wp.float32        # float32(l_thigh**2), as leg_inverse_kinematics' Python scalars round
    ik_calf_sq: wp.float32
    ik_two_thigh_calf: wp.float32  # float32(2 l_thigh l_calf)
    calf_cos_lo: wp.vec4           # cos(calf lower limit) per leg, float32 (torch.cos of the float32 limit)
    calf_cos_hi: wp.vec4
    torque_max: vec12f
    speed_max: vec12f
    foot_radius: wp.float32
    # ---- PD law (centroidal_qp.desired_acceleration with CentroidalQPController.gains) ----
    kp_pos: wp.vec3
    kd_vel: wp.vec3
    kp_rot: wp.vec3
    kd_rot: wp.vec3
    lin_acc_min: wp.vec3
    lin_acc_max: wp.vec3
    ang_acc_max: wp.float32
    # ---- schedule and contact ----
    horizon_len: wp.int32          # 1 + horizon_steps: the current flag and the tracker's horizon
    horizon_spacing: wp.int32      # physics steps between horizon entries
    horizon_dt: wp.float32         # horizon_spacing * physics dt, s
    control_dt: wp.float32
    contact_threshold: wp.float32  # N of normal force for a foot to count as touching
    use_early_lift_off: wp.int32
    early_lift_off_window: wp.float32
    qp_torque_limits: wp.int32
    qp_warm_start: wp.int32        # the stance QP starts from the env's previous active set (qp_active_set)
    qp_warm_across_leg_switches: wp.int32  # ... also where the stance legs changed (warm_set_on_legs)
    torque_speed_limit: wp.int32
    # ---- swing legs ----
    flight_clearance: wp.float32
    swing_clearance: wp.float32
    raibert_stance_max: wp.float32
    reach_down: wp.float32
    swing_kp: wp.float32
    swing_kd: wp.float32
    raibert_velocity_gain: wp.float32
    landing_clip_x: wp.float32
    landing_clip_y: wp.float32
    landing_above: wp.float32      # float32(foot_radius + landing_clearance), summed in float64 as in torch
    obstacle_clearance: wp.float32
    terrain_samples: wp.int32
    sample_step: wp.float32        # float32(1 / terrain_samples)
    track_swing_velocity: wp.int32
    jacobian_damping_sq: wp.float32
    clip_to_torque_limits: wp.int32


class TrackedReference(NamedTuple):
    """The reference the last step tracked (before the residual), [B,3] each: what
    ``TrackedGo2.last_reference`` holds, for logs and rewards."""

    pos: torch.Tensor
    vel: torch.Tensor
    acc: torch.Tensor
    rpy: torch.Tensor
    omega: torch.Tensor


# ---------------------------------------------------------------------------------------------------
# pieces (each mirrors one torch function, named in its docstring)
# ---------------------------------------------------------------------------------------------------


@wp.func
def quat_to_matrix(quat: wp.vec4) -> wp.mat33:
    """rotations.quat_to_matrix: wxyz (normalised here) -> body-to-world rotation."""
    n = wp.length(quat)
    w = quat[0] / n
    x = quat[1] / n
    y = quat[2] / n
    z = quat[3] / n
    return wp.mat33(
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )


@wp.func
def rpy_to_matrix(rpy: wp.vec3) -> wp.mat33:
    """rotations.rpy_to_matrix: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr = wp.cos(rpy[0])
    sr = wp.sin(rpy[0])
    cp = wp.cos(rpy[1])
    sp = wp.sin(rpy[1])
    cy = wp.cos(rpy[2])
    sy = wp.sin(rpy[2])
    return wp.mat33(
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    )


@wp.func
def rotation_error(rot: wp.mat33, rot_ref: wp.mat33) -> wp.vec3:
    """rotations.rotation_error: world-frame log(R_ref R^T), with its near-pi branch (the axis from the
    symmetric part, the sign from the skew part)."""
    Re = rot_ref @ wp.transpose(rot)
    vee = wp.vec3(Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1])
    c = (Re[0, 0] + Re[1, 1] + Re[2, 2] - 1.0) * 0.5
    sin2 = wp.length(vee)  # 2 sin(theta)
    theta = wp.atan2(0.5 * sin2, c)
    e = 0.5 * vee
    if not (sin2 < 1e-7):
        e = (theta / sin2) * vee
    if c < -0.9:
        omc = 1.0 - c
        s00 = (0.5 * (Re[0, 0] + Re[0, 0]) - c) / omc
        s11 = (0.5 * (Re[1, 1] + Re[1, 1]) - c) / omc
        s22 = (0.5 * (Re[2, 2] + Re[2, 2]) - c) / omc
        s01 = 0.5 * (Re[0, 1] + Re[1, 0]) / omc
        s02 = 0.5 * (Re[0, 2] + Re[2, 0]) / omc
        s12 = 0.5 * (Re[1, 2] + Re[2, 1]) / omc
        # column k of the symmetric a a^T, k = argmax of its diagonal (the first on ties, as torch.argmax)
        col = wp.vec3(s00, s01, s02)
        dmax = s00
        if s11 > dmax:
            col = wp.vec3(s01, s11, s12)
            dmax = s11
        if s22 > dmax:
            col = wp.vec3(s02, s12, s22)
        nrm = wp.max(wp.length(col), 1e-12)
        axis = wp.vec3(col[0] / nrm, col[1] / nrm, col[2] / nrm)
        sign = 1.0
        if wp.dot(axis, vee) < 0.0:
            sign = -1.0
        e = (sign * theta) * axis
    return e


@wp.func
def com_from_base(base_pos: wp.vec3, base_rot: wp.mat33, ang_vel_world: wp.vec3, lin_vel: wp.vec3,
                  com_offset: wp.vec3):
    """locojump_controller.com_from_base: (SRB COM position, velocity) at a fixed base-frame offset."""
    lever = base_rot @ com_offset
    return base_pos + lever, lin_vel + wp.cross(ang_vel_world, lever)


@wp.func
def desired_acceleration(p: ControllerParams, com_pos: wp.vec3, com_vel: wp.vec3, base_rot: wp.mat33,
                         base_ang_vel: wp.vec3, ref_pos: wp.vec3, ref_vel: wp.vec3, ref_acc: wp.vec3,
                         ref_rpy: wp.vec3, ref_ang_vel: wp.vec3):
    """centroidal_qp.desired_acceleration with the controller's gains: (linear, angular) [3] each, world."""
    a_lin = ref_acc + wp.cw_mul(p.kp_pos, ref_pos - com_pos) + wp.cw_mul(p.kd_vel, ref_vel - com_vel)
    a_lin = wp.min(wp.max(a_lin, p.lin_acc_min), p.lin_acc_max)
    err = rotation_error(base_rot, rpy_to_matrix(ref_rpy))
    a_ang = wp.cw_mul(p.kp_rot, err) + wp.cw_mul(p.kd_rot, ref_ang_vel - base_ang_vel)
    amax = p.ang_acc_max
    a_ang = wp.vec3(wp.clamp(a_ang[0], -amax, amax), wp.clamp(a_ang[1], -amax, amax),
                    wp.clamp(a_ang[2], -amax, amax))
    return a_lin, a_ang


@wp.func
def inertia_world(base_rot: wp.mat33, inertia_body: wp.mat33) -> wp.mat33:
    """CentroidalQPController.inertia_world: R I_body R^T."""
    return (base_rot @ inertia_body) @ wp.transpose(base_rot)


@wp.func
def foot_jacobian_in_base(q: wp.vec3, thigh: wp.vec3, l_thigh: float, l_calf: float) -> wp.mat33:
    """kinematics.foot_jacobian_in_base for one leg: J[i, j] = d foot_i / d q_j, base frame."""
    s0 = wp.sin(q[0])
    c0 = wp.cos(q[0])
    s1 = wp.sin(q[1])
    c1 = wp.cos(q[1])
    s12 = wp.sin(q[1] + q[2])
    c12 = wp.cos(q[1] + q[2])
    py = thigh[1]
    pz = thigh[2] - l_thigh * c1 - l_calf * c12
    dx1 = -l_thigh * c1 - l_calf * c12
    dz1 = l_thigh * s1 + l_calf * s12
    dx2 = -l_calf * c12
    dz2 = l_calf * s12
    return wp.mat33(
        0.0, dx1, dx2,
        -s0 * py - c0 * pz, -s0 * dz1, -s0 * dz2,
        c0 * py - s0 * pz, c0 * dz1, c0 * dz2,
    )


@wp.func
def foot_position_and_jacobian_in_base(q: wp.vec3, hip: wp.vec3, thigh: wp.vec3, l_thigh: float,
                                       l_calf: float) -> mat43f:
    """kinematics.foot_position_in_base (row 0) and foot_jacobian_in_base (rows 1-3) of one leg, with the six
    sines and cosines computed once (the Jacobian bit for bit foot_jacobian_in_base's). Why: the controller
    step needs both for every stance and swing leg, and on a GPU two functions were two calls (NVRTC does not
    inline them: float32 sin / cos with their slow range-reduction path), 24 trigonometric evaluations per
    env of which 12 were repeats. Why one matrix and not a tuple: a Warp tuple
    comes back through references, which put the caller's results in local memory (96 B more per thread)."""
    s0 = wp.sin(q[0])
    c0 = wp.cos(q[0])
    s1 = wp.sin(q[1])
    c1 = wp.cos(q[1])
    s12 = wp.sin(q[1] + q[2])
    c12 = wp.cos(q[1] + q[2])
    x = thigh[0] - l_thigh * s1 - l_calf * s12
    py = thigh[1]
    pz = thigh[2] - l_thigh * c1 - l_calf * c12
    foot = hip + wp.vec3(x, c0 * py - s0 * pz, s0 * py + c0 * pz)
    dx1 = -l_thigh * c1 - l_calf * c12
    dz1 = l_thigh * s1 + l_calf * s12
    dx2 = -l_calf * c12
    dz2 = l_calf * s12
    return mat43f(
        foot[0], foot[1], foot[2],
        0.0, dx1, dx2,
        -s0 * py - c0 * pz, -s0 * dz1, -s0 * dz2,
        c0 * py - s0 * pz, c0 * dz1, c0 * dz2,
    )


@wp.func
def leg_inverse_kinematics(foot_pos_base: wp.vec3, hip: wp.vec3, thigh: wp.vec3, l_thigh: float, l_calf: float,
                           l_thigh_sq: float, l_calf_sq: float, two_thigh_calf: float, cos_lo: float,
                           cos_hi: float) -> wp.vec3:
    """kinematics.leg_inverse_kinematics for one leg: knee-backward branch, knee angle kept in the calf
    range (cos_lo = cos(calf_min), cos_hi = cos(calf_max)); Python-scalar terms come pre-rounded."""
    rel = foot_pos_base - hip
    x = rel[0] - thigh[0]
    y = rel[1]
    z_hip = rel[2]
    ty = thigh[1]
    w = -wp.sqrt(wp.max(y * y + z_hip * z_hip - ty * ty, 0.0))
    q0 = wp.atan2(ty * z_hip - w * y, ty * y + w * z_hip)
    z = w - thigh[2]
    cos_knee = (x * x + z * z - l_thigh_sq - l_calf_sq) / two_thigh_calf
    cos_knee = wp.clamp(wp.min(wp.max(cos_knee, cos_lo), cos_hi), -1.0, 1.0)
    q2 = -wp.acos(cos_knee)
    alpha = wp.atan2(-x, -z)
    beta = wp.atan2(l_calf * wp.sin(q2), l_thigh + l_calf * wp.cos(q2))
    return wp.vec3(q0, alpha - beta, q2)


@wp.func
def joint_torques_from_forces(jacobian: wp.mat33, force_world: wp.vec3, base_rot: wp.mat33) -> wp.vec3:
    """kinematics.joint_torques_from_forces for one leg: tau = -J^T (R^T f)."""
    force_base = wp.transpose(base_rot) @ force_world
    return -(wp.transpose(jacobian) @ force_base)


@wp.func
def available_torque(joint_vel: float, torque_max: float, speed_max: float):
    """limits.available_torque for one joint (knee_fraction 0.5): (lower, upper)."""
    excess = (wp.abs(joint_vel) / speed_max - 0.5) / 0.5
    driving = wp.clamp(1.0 - excess, 0.0, 1.0)
    upper = torque_max
    if joint_vel > 0.0:
        upper = torque_max * driving
    lower = -torque_max
    if joint_vel < 0.0:
        lower = -torque_max * driving
    return lower, upper


@wp.func
def ground_height(terrain: wp.array3d(dtype=wp.float32), terrain_mask: wp.array2d(dtype=wp.bool), r: int,
                  x: float) -> float:
    """envs.terrain.ground_height for one point of reference r: the top of the nearest valid block (the
    first one on ties, as torch.argmin; block 0's top when none is valid)."""
    best = float(wp.inf)
    top = terrain[r, 0, 2]
    for k in range(terrain.shape[1]):
        d = wp.max(terrain[r, k, 0] - x, 0.0) + wp.max(x - terrain[r, k, 1], 0.0)
        if not terrain_mask[r, k]:
            d = wp.inf
        if d < best:
            best = d
            top = terrain[r, k, 2]
    return top


@wp.func
def progress_from_times(elapsed: float, remaining: float) -> float:
    """gait.progress_from_times: elapsed / (elapsed + remaining) in [0, 1]; 0 when both are 0."""
    total = elapsed + remaining
    out = 0.0
    if total > 0.0:
        out = elapsed / wp.max(total, _TINY)
    return wp.clamp(out, 0.0, 1.0)



@wp.func
def shifted_flag(ref_contact: wp.array3d(dtype=wp.bool), r: int, k: int, last: int, shift: int, leg: int) -> bool:
    """gait.liftoff_shifted_flags at entry k of reference r (clamped at its last step): the flag AND the one
    `shift` entries ahead for shift >= 0 (lift-off that much earlier), OR for shift < 0 (later), the entry
    ahead clamped to [0, last] (tracker.horizon / gait.shift_liftoff)."""
    t = wp.min(k, last)
    flag = ref_contact[r, t, leg]
    ahead = ref_contact[r, wp.clamp(t + shift, 0, last), leg]
    out = flag and ahead
    if shift < 0:
        out = flag or ahead
    return out


@wp.func
def contact_timing(ref_contact: wp.array3d(dtype=wp.bool), r: int, ptr: int, last: int, spacing: int,
                   horizon_len: int, shift: int, leg: int):
    """gait.contact_timing_from_horizon for one leg, reading the horizon straight from the library:
    entry 0 at the pointer, entry h at ptr + h spacing, clamped at the reference's last step (the tracker's
    ``current`` and ``horizon``), every flag with its lift-off moved by `shift` entries (`shifted_flag`).
    Returns (contact now, switch index, return index), indices in entries (horizon_len where there is
    none)."""
    now = shifted_flag(ref_contact, r, ptr, last, shift, leg)
    switch_index = int(horizon_len)
    return_index = int(horizon_len)
    for h in range(1, horizon_len):
        k = ptr + h * spacing
        flag = shifted_flag(ref_contact, r, k, last, shift, leg)
        if switch_index == horizon_len:
            if flag != now:
                switch_index = h
        elif return_index == horizon_len:
            if flag == now:
                return_index = h
        # Stop as soon as nothing can change: both indices found, or the horizon clamped at the last step
        # (every later entry reads this same flag, which this entry has already judged; shifted or not, a
        # clamped entry is the last step's). Why: the loop reads the library in global memory, up to
        # 2 x 4 x 50 times per step, mostly to no effect.
        if return_index != horizon_len or k >= last:
            break
    return now, switch_index, return_index


@wp.func
def raibert_foothold(hip: wp.vec3, vel: wp.vec3, desired_vel: wp.vec3, stance_duration: float,
                     ground: float, k_v: float, clip_x: float, clip_y: float, above: float) -> wp.vec3:
    """swing.raibert_foothold for one leg: hip + clip(v T / 2 + k_v (v - v_des)) in xy, ground + above."""
    ox = vel[0] * stance_duration / 2.0 + k_v * (vel[0] - desired_vel[0])
    oy = vel[1] * stance_duration / 2.0 + k_v * (vel[1] - desired_vel[1])
    return wp.vec3(hip[0] + wp.clamp(ox, -clip_x, clip_x), hip[1] + wp.clamp(oy, -clip_y, clip_y), ground + above)


@wp.func
def smoothstep(s: float):
    """swing._smoothstep: (3 s^2 - 2 s^3, its derivative)."""
    return s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s)


@wp.func
def swing_trajectory(start: wp.vec3, target: wp.vec3, progress: float, clearance: float, apex_min: float,
                     rise_end: float, fall_start: float):
    """swing.swing_trajectory for one leg: (point on the swing curve, its derivative w.r.t. progress)."""
    s = wp.clamp(progress, 0.0, 1.0)
    blend, dblend = smoothstep(s)
    x = start[0] + (target[0] - start[0]) * blend
    y = start[1] + (target[1] - start[1]) * blend
    dx = (target[0] - start[0]) * dblend
    dy = (target[1] - start[1]) * dblend
    z0 = start[2]
    z1 = target[2]
    apex = wp.max(wp.max(z0, z1) + clearance, apex_min)
    rising = s < rise_end
    falling = s >= fall_start
    u = 0.0
    rate = 0.0
    z_from = apex
    z_to = apex
    if rising:
        u = s / rise_end
        rate = 1.0 / rise_end
        z_from = z0
    elif falling:
        u = (s - fall_start) / (1.0 - fall_start)
        rate = 1.0 / (1.0 - fall_start)
        z_to = z1
    part_blend, part_dblend = smoothstep(u)
    z = z_from + (z_to - z_from) * part_blend
    dz = (z_to - z_from) * part_dblend * rate
    return wp.vec3(x, y, z), wp.vec3(dx, dy, dz)


@wp.func
def progress_at_fraction(fraction: float) -> float:
    """swing._progress_at_fraction: the s at which the smoothstep xy blend has covered `fraction`."""
    f = wp.clamp(fraction, 0.0, 1.0)
    return 0.5 - wp.sin(wp.asin(wp.clamp(1.0 - 2.0 * f, -1.0, 1.0)) / 3.0)


@wp.func
def terrain_swing_shape(start_z: float, target_ground_z: float, path_ground_z: vec16f, samples: int,
                        sample_step: float, clearance: float, obstacle_clearance: float):
    """swing.terrain_swing_shape for one leg (tolerance 0.005, rise_min 0.25, fall_max 0.8): (apex_min,
    rise_end, fall_start) from the ground (+ foot radius) at path fractions (k + 1/2) / samples."""
    clr = wp.max(clearance, obstacle_clearance)
    first_high = wp.float32(1.0)  # wp.float32(...): a variable the loop may change, not a constant
    last_high = wp.float32(0.0)
    rises_over = wp.int32(0)
    falls_past = wp.int32(0)
    z_max = float(-wp.inf)
    for k in range(samples):
        frac = (float(k) + 0.5) / float(samples)
        z = path_ground_z[k]
        if z > start_z + 0.005:
            first_high = wp.min(first_high, frac)
            rises_over = 1
        if z > target_ground_z + 0.005:
            last_high = wp.max(last_high, frac)
            falls_past = 1
        z_max = wp.max(z_max, z)
    rise_end = 0.5
    if rises_over != 0:
        rise_end = wp.clamp(progress_at_fraction(first_high - sample_step), 0.25, 0.5)
    fall_start = 0.5
    if falls_past != 0:
        fall_start = wp.clamp(progress_at_fraction(last_high + sample_step), 0.5, 0.8)
    apex_min = -wp.inf
    if rises_over != 0 or falls_past != 0:
        apex_min = z_max + clr
    return apex_min, rise_end, fall_start


@wp.func
def damped_solve(jacobian: wp.mat33, velocity: wp.vec3, damping_sq: float) -> wp.vec3:
    """swing._damped_solve for one leg: J^T (J J^T + damping^2 I)^-1 v."""
    gram = jacobian @ wp.transpose(jacobian) + wp.diag(wp.vec3(damping_sq, damping_sq, damping_sq))
    return wp.transpose(jacobian) @ (wp.inverse(gram) @ velocity)


@wp.func
def swing_joint_pd(q: float, dq: float, q_des: float, dq_des: float, kp: float, kd: float) -> float:
    """swing.swing_joint_pd: kp (q_des - q) + kd (dq_des - dq)."""
    return kp * (q_des - q) + kd * (dq_des - dq)


@wp.func
def _row3(a: wp.array2d(dtype=wp.float32), b: int, offset: int) -> wp.vec3:
    return wp.vec3(a[b, offset], a[b, offset + 1], a[b, offset + 2])


@wp.func
def _leg3(a: wp.array3d(dtype=wp.float32), b: int, leg: int) -> wp.vec3:
    return wp.vec3(a[b, leg, 0], a[b, leg, 1], a[b, leg, 2])


@wp.func
def _ref3(states: wp.array3d(dtype=wp.float32), r: int, k: int, offset: int) -> wp.vec3:
    return wp.vec3(states[r, k, offset], states[r, k, offset + 1], states[r, k, offset + 2])


@wp.func
def _store3(a: wp.array2d(dtype=wp.float32), b: int, v: wp.vec3):
    a[b, 0] = v[0]
    a[b, 1] = v[1]
    a[b, 2] = v[2]


@wp.func
def _store_leg3(a: wp.array3d(dtype=wp.float32), b: int, leg: int, v: wp.vec3):
    a[b, leg, 0] = v[0]
    a[b, leg, 1] = v[1]
    a[b, leg, 2] = v[2]


# ---------------------------------------------------------------------------------------------------
# the controller step
# ---------------------------------------------------------------------------------------------------

QP_SINGLE_PASS = 0
"""One launch over all envs, each solving its own QP (warm try, then cold where needed)."""
QP_WARM_PASS = 1
"""First of two launches: envs whose QP needs the interior point are deferred (see WarpLocoJumpController)."""
QP_COLD_PASS = 2
"""Second of two launches, over the deferred envs only."""
QP_BUILD_PASS = 3
"""With the tiled or lanes QP (qp_solver "tiled", "lanes"): the first launch writes each env's QP data (and
its warm set into qp_active_set) and stops there."""
QP_APPLY_PASS = 4
"""With the tiled or lanes QP: the launch after the QP kernel, which takes the forces (status, iterations, active
set, warm-start outcome) it wrote."""
_QP_WARM_PASS = wp.constant(QP_WARM_PASS)
_QP_COLD_PASS = wp.constant(QP_COLD_PASS)
_QP_BUILD_PASS = wp.constant(QP_BUILD_PASS)
_QP_APPLY_PASS = wp.constant(QP_APPLY_PASS)


@wp.kernel(enable_backward=False)
def reset_deferred_count_kernel(deferred_count: wp.array(dtype=wp.int32)):
    """deferred_count[0] = 0 before a warm pass (a kernel, so that it is a node of the captured step)."""
    deferred_count[0] = 0



@wp.kernel(enable_backward=False)
def controller_step_kernel(
    p: ControllerParams,
    qp: StanceQPParams,
    # which pass (QP_SINGLE_PASS, QP_WARM_PASS, QP_COLD_PASS: see WarpLocoJumpController.step), and the
    # envs the warm pass left to the cold one: deferred_envs[:deferred_count[0]]
    qp_pass: wp.int32,
    deferred_count: wp.array(dtype=wp.int32),       # [1]
    deferred_envs: wp.array(dtype=wp.int32),        # [B]
    # the env each thread steps in a single or warm pass (a permutation of 0..B-1; see group_alike)
    thread_env: wp.array(dtype=wp.int64),           # [B]
    # reference library: states [N,T,15] (pos, vel, acc, rpy, omega), contact [N,T,4], lengths [N]
    ref_states: wp.array3d(dtype=wp.float32),
    ref_contact: wp.array3d(dtype=wp.bool),
    ref_lengths: wp.array(dtype=wp.int64),
    terrain: wp.array3d(dtype=wp.float32),          # [N,K,3] x_start, x_end, top
    terrain_mask: wp.array2d(dtype=wp.bool),        # [N,K]
    ref_index: wp.array(dtype=wp.int64),            # [B] tracker.ref
    ref_ptr: wp.array(dtype=wp.int64),              # [B] tracker.ptr
    # robot state
    base_pos: wp.array2d(dtype=wp.float32),         # [B,3]
    base_quat: wp.array2d(dtype=wp.float32),        # [B,4] wxyz
    base_lin_vel: wp.array2d(dtype=wp.float32),     # [B,3] world
    base_ang_vel: wp.array2d(dtype=wp.float32),     # [B,3] base frame
    joint_pos: wp.array2d(dtype=wp.float32),        # [B,12]
    joint_vel: wp.array2d(dtype=wp.float32),        # [B,12]
    bias_torque: wp.array2d(dtype=wp.float32),      # [B,12]
    foot_force: wp.array2d(dtype=wp.float32),       # [B,4] normal contact force
    # residual
    delta_state: wp.array2d(dtype=wp.float32),      # [B,12] d pos, d rpy, d vel, d omega
    delta_feet: wp.array3d(dtype=wp.float32),       # [B,4,3]
    liftoff_shift: wp.array(dtype=wp.int32),        # [B] reference entries the schedule's lift-offs move earlier
    # controller state, updated in place
    time_in_state: wp.array2d(dtype=wp.float32),    # [B,4]
    last_contact: wp.array2d(dtype=wp.bool),        # [B,4]
    started: wp.array(dtype=wp.bool),               # [B]
    landed: wp.array2d(dtype=wp.bool),              # [B,4]
    last_forces: wp.array3d(dtype=wp.float32),      # [B,4,3]
    liftoff_pos: wp.array3d(dtype=wp.float32),      # [B,4,3]
    liftoff_set: wp.array(dtype=wp.bool),           # [B]
    qp_active_set: wp.array(dtype=wp.int64),        # [B] the stance QP's last verified active set (0: none)
    # the stance QP's data, written by a QP_BUILD_PASS for tiled_stance_qp_kernel (see WarpLocoJumpController)
    qp_feet: wp.array2d(dtype=wp.vec3),             # [B,4] foot minus COM
    qp_legs: wp.array2d(dtype=wp.bool),             # [B,4] legs the QP may load
    qp_inertia: wp.array(dtype=wp.mat33),           # [B] inertia about the COM, world frame
    qp_blocks: wp.array2d(dtype=wp.mat33),          # [B,4] -J_leg^T R^T
    qp_lower: wp.array2d(dtype=wp.float32),         # [B,12] joint-torque bounds
    qp_upper: wp.array2d(dtype=wp.float32),
    # outputs
    torque: wp.array2d(dtype=wp.float32),           # [B,12]
    ctrl: wp.array2d(dtype=wp.float32),             # [B,12] a second copy of the torque (MuJoCo's ctrl), or torque
    forces: wp.array3d(dtype=wp.float32),           # [B,4,3]
    qp_status: wp.array(dtype=wp.int64),            # [B]
    qp_iterations: wp.array(dtype=wp.int32),        # [B] interior point iterations (0: warm start accepted)
    qp_warm: wp.array(dtype=wp.int32),              # [B] a WarmStart value
    desired_acc: wp.array2d(dtype=wp.float32),      # [B,6]
    foot_target: wp.array3d(dtype=wp.float32),      # [B,4,3]
    com_pos_out: wp.array2d(dtype=wp.float32),      # [B,3]
    com_vel_out: wp.array2d(dtype=wp.float32),      # [B,3]
    sched_contact: wp.array2d(dtype=wp.bool),       # [B,4]
    sched_progress: wp.array2d(dtype=wp.float32),   # [B,4]
    sched_stance: wp.array2d(dtype=wp.float32),     # [B,4]
    sched_swing: wp.array2d(dtype=wp.float32),      # [B,4]
    out_ref_pos: wp.array2d(dtype=wp.float32),      # [B,3] the reference before the residual
    out_ref_vel: wp.array2d(dtype=wp.float32),
    out_ref_acc: wp.array2d(dtype=wp.float32),
    out_ref_rpy: wp.array2d(dtype=wp.float32),
    out_ref_omega: wp.array2d(dtype=wp.float32),
):
    """One physics step of LocoJumpController.compute (as TrackedGo2.physics_step calls it) for env b.

    In the cold pass thread i does env deferred_envs[i] (i < deferred_count[0]). An env the warm pass defers
    writes nothing but ``qp_warm`` (how its warm try went) and its slot in the list, so the cold pass starts
    from the same state and computes exactly what a single pass would. The build and apply passes of the
    tiled QP work the same way: the build pass writes the QP's data (and ``desired_acc``) and stops before any
    state changes; the apply pass computes everything again and takes ``forces``, ``qp_status`` and
    ``qp_iterations`` from tiled_stance_qp_kernel instead of solving."""
    b = wp.tid()
    if qp_pass == _QP_COLD_PASS:
        if b >= deferred_count[0]:
            return
        b = deferred_envs[b]
    else:
        b = int(thread_env[b])

    # ---- reference at the pointer (tracker.current) + residual ----
    r = wp.int32(ref_index[b])
    ptr = wp.int32(ref_ptr[b])
    last = wp.int32(ref_lengths[r]) - 1
    k0 = wp.min(ptr, last)
    ref_pos = _ref3(ref_states, r, k0, 0)
    ref_vel = _ref3(ref_states, r, k0, 3)
    ref_acc = _ref3(ref_states, r, k0, 6)
    ref_rpy = _ref3(ref_states, r, k0, 9)
    ref_omega = _ref3(ref_states, r, k0, 12)
    _store3(out_ref_pos, b, ref_pos)
    _store3(out_ref_vel, b, ref_vel)
    _store3(out_ref_acc, b, ref_acc)
    _store3(out_ref_rpy, b, ref_rpy)
    _store3(out_ref_omega, b, ref_omega)
    ref_pos = ref_pos + _row3(delta_state, b, 0)
    ref_rpy = ref_rpy + _row3(delta_state, b, 3)
    ref_vel = ref_vel + _row3(delta_state, b, 6)
    ref_omega = ref_omega + _row3(delta_state, b, 9)

    # ---- measured state ----
    pos = _row3(base_pos, b, 0)
    rot = quat_to_matrix(wp.vec4(base_quat[b, 0], base_quat[b, 1], base_quat[b, 2], base_quat[b, 3]))
    lin_vel = _row3(base_lin_vel, b, 0)
    ang_vel = rot @ _row3(base_ang_vel, b, 0)
    com_pos, com_vel = com_from_base(pos, rot, ang_vel, lin_vel, p.com_offset)
    _store3(com_pos_out, b, com_pos)
    _store3(com_vel_out, b, com_vel)

    # ---- schedule (ReferenceContactSchedule.update), landed / late legs, early lift-off ----
    was_started = started[b]
    # the schedule's new state (time in state, contact, landed), written after the QP (see the docstring)
    new_time_in_state = wp.vec4()
    new_contact = wp.vec4i()
    new_landed = wp.vec4i()
    stance = wp.vec4i()        # scheduled and landed
    late = wp.vec4i()          # scheduled, not yet touched
    qp_contact = wp.vec4i()    # legs the QP may load
    progress = wp.vec4()
    stance_dur = wp.vec4()
    swing_dur = wp.vec4()
    foot_rel = mat43f()
    blocks = mat123f()         # rows 3 leg + c: row c of -J_leg^T R^T
    jac_rows = mat123f()       # rows 3 leg + c: row c of J_leg
    lower = vec12f()
    upper = vec12f()
    feet_world = mat43f()
    rot_t = wp.transpose(rot)
    shift = wp.int32(liftoff_shift[b])    # only the schedule moves: the reference states stay at ptr
    for leg in range(4):
        now, switch_index, return_index = contact_timing(ref_contact, r, ptr, last, p.horizon_spacing,
                                                         p.horizon_len, shift, leg)
        tis = 0.0
        if now == last_contact[b, leg] and was_started:
            tis = time_in_state[b, leg] + p.control_dt
        new_time_in_state[leg] = tis
        if now:
            new_contact[leg] = 1
        remaining = float(switch_index) * p.horizon_dt
        next_duration = float(return_index - switch_index) * p.horizon_dt
        current_duration = tis + remaining
        prog = 0.0
        st_d = next_duration
        sw_d = current_duration
        if now:
            st_d = current_duration
            sw_d = next_duration
        else:
            prog = progress_from_times(tis, remaining)
        progress[leg] = prog
        stance_dur[leg] = st_d
        swing_dur[leg] = sw_d
        sched_contact[b, leg] = now
        sched_progress[b, leg] = prog
        sched_stance[b, leg] = st_d
        sched_swing[b, leg] = sw_d

        touching = foot_force[b, leg] > p.contact_threshold
        has_landed = now and (landed[b, leg] or touching)
        if has_landed:
            new_landed[leg] = 1
        if now and not has_landed:
            late[leg] = 1
        if has_landed:
            stance[leg] = 1
            lifted = False
            if p.use_early_lift_off != 0:
                lifted = (not touching) and (st_d - tis < p.early_lift_off_window)
            if not lifted:
                qp_contact[leg] = 1

        # forward kinematics, Jacobian and the QP's torque rows
        q = wp.vec3(joint_pos[b, 3 * leg], joint_pos[b, 3 * leg + 1], joint_pos[b, 3 * leg + 2])
        kin = foot_position_and_jacobian_in_base(q, p.hip_offsets[leg], p.thigh_offsets[leg], p.thigh_length,
                                                 p.calf_length)
        foot_base = kin[0]
        jac = wp.matrix_from_rows(kin[1], kin[2], kin[3])
        fw = pos + rot @ foot_base
        feet_world[leg] = fw
        foot_rel[leg] = fw - com_pos
        blk = (-wp.transpose(jac)) @ rot_t
        for c in range(3):
            jac_rows[3 * leg + c] = jac[c]
            blocks[3 * leg + c] = blk[c]
            j = 3 * leg + c
            lo, hi = available_torque(joint_vel[b, j], p.torque_max[j], p.speed_max[j])
            lower[j] = lo - bias_torque[b, j]
            upper[j] = hi - bias_torque[b, j]

    # ---- PD law and stance QP ----
    acc_lin, acc_ang = desired_acceleration(p, com_pos, com_vel, rot, ang_vel, ref_pos, ref_vel, ref_acc, ref_rpy,
                                            ref_omega)
    for c in range(3):
        desired_acc[b, c] = acc_lin[c]
        desired_acc[b, 3 + c] = acc_ang[c]
    # the warm start: the previous step's active set (it fits only the same QP legs: a touchdown or
    # lift-off solves cold unless qp_warm_across_leg_switches moves the set to the new legs; a reset zeroes it)
    warm_set = wp.int64(NO_WARM_SET)
    if p.qp_warm_start != 0:
        warm_set = qp_active_set[b]
        if p.qp_warm_across_leg_switches != 0:
            warm_set = warm_set_on_legs(warm_set, qp_contact)
    # the cold pass skips a warm try the warm pass rejected (it leaves no trace: the same cold solve)
    rejected = qp_pass == _QP_COLD_PASS and qp_warm[b] == WP_WARM_REJECTED
    if rejected:
        warm_set = wp.int64(NO_WARM_SET)
    defer_cold = wp.int32(0)
    if qp_pass == _QP_WARM_PASS:
        defer_cold = 1
    inertia = inertia_world(rot, p.inertia_body)
    if qp_pass == _QP_BUILD_PASS:
        qp_active_set[b] = warm_set  # what the lanes kernel starts from (the tiled one reads none)
        for leg in range(4):
            qp_feet[b, leg] = foot_rel[leg]
            qp_legs[b, leg] = qp_contact[leg] != 0
            qp_blocks[b, leg] = wp.matrix_from_rows(blocks[3 * leg], blocks[3 * leg + 1], blocks[3 * leg + 2])
        qp_inertia[b] = inertia
        for j in range(12):
            qp_lower[b, j] = lower[j]
            qp_upper[b, j] = upper[j]
        return
    sol = StanceQPSolution()
    if qp_pass == _QP_APPLY_PASS:
        sol.forces = mat43f()
        for leg in range(4):
            sol.forces[leg] = wp.vec3(forces[b, leg, 0], forces[b, leg, 1], forces[b, leg, 2])
        sol.status = wp.int32(qp_status[b])
        sol.iterations = qp_iterations[b]
        sol.active_set = qp_active_set[b]  # the lanes kernel's (the tiled one leaves NO_WARM_SET there)
        sol.warm = qp_warm[b]
    else:
        sol = solve_stance_qp(qp, foot_rel, qp_contact, acc_lin, acc_ang, inertia, p.qp_torque_limits, blocks,
                              lower, upper, warm_set, defer_cold)
    if sol.status == WP_DEFERRED:
        qp_warm[b] = sol.warm
        deferred_envs[wp.atomic_add(deferred_count, 0, 1)] = b
        return
    if rejected:
        sol.warm = WP_WARM_REJECTED
    for leg in range(4):
        time_in_state[b, leg] = new_time_in_state[leg]
        last_contact[b, leg] = new_contact[leg] != 0
        landed[b, leg] = new_landed[leg] != 0
    started[b] = True
    qp_status[b] = wp.int64(sol.status)
    qp_iterations[b] = sol.iterations
    qp_warm[b] = sol.warm
    qp_active_set[b] = sol.active_set

    # ---- swing legs and torques ----
    in_flight = stance[0] == 0 and stance[1] == 0 and stance[2] == 0 and stance[3] == 0
    clearance = p.swing_clearance
    if in_flight:
        clearance = p.flight_clearance
    if not liftoff_set[b]:  # SwingLegController.compute before any reset: the feet now are the lift-off points
        for leg in range(4):
            _store_leg3(liftoff_pos, b, leg, feet_world[leg])
        liftoff_set[b] = True
    for leg in range(4):
        f = sol.forces[leg]
        _store_leg3(forces, b, leg, f)
        _store_leg3(last_forces, b, leg, f)
        is_stance = stance[leg] != 0
        late_f = float(late[leg])
        # the swing schedule: late legs have finished their swing; the Raibert stance is capped
        prog = progress[leg]
        if late[leg] != 0:
            prog = 1.0
        st_d = wp.min(stance_dur[leg], p.raibert_stance_max)
        sw_d = swing_dur[leg]
        shoulder = pos + rot @ p.shoulder_offsets[leg]
        # _predicted_landing_xy: Raibert's target from the hip at touchdown, where the ground is read
        hip_td = shoulder + ref_vel * ((1.0 - prog) * sw_d)
        landing = raibert_foothold(hip_td, ref_vel, ref_vel, st_d, 0.0, 0.0, p.landing_clip_x, p.landing_clip_y,
                                   0.0)
        ground = ground_height(terrain, terrain_mask, r, landing[0])
        # SwingLegController.compute
        if is_stance:
            _store_leg3(liftoff_pos, b, leg, feet_world[leg])
        start = _leg3(liftoff_pos, b, leg)
        lever = shoulder - pos
        hip_vel = lin_vel + wp.cross(ang_vel, lever)
        desired_hip_vel = ref_vel + wp.cross(ref_omega, lever)
        target = raibert_foothold(shoulder, hip_vel, desired_hip_vel, st_d, ground, p.raibert_velocity_gain,
                                  p.landing_clip_x, p.landing_clip_y, p.landing_above)
        df = _leg3(delta_feet, b, leg)
        target = target + wp.vec3(df[0], df[1], -p.reach_down * late_f + df[2])
        _store_leg3(foot_target, b, leg, target)

        tau = wp.vec3()
        if is_stance:
            jac = wp.matrix_from_rows(jac_rows[3 * leg], jac_rows[3 * leg + 1], jac_rows[3 * leg + 2])
            tau = joint_torques_from_forces(jac, f, rot)
        else:
            path_z = vec16f()
            for k in range(p.terrain_samples):
                frac = (float(k) + 0.5) / float(p.terrain_samples)
                x = start[0] + frac * (target[0] - start[0])
                path_z[k] = ground_height(terrain, terrain_mask, r, x) + p.foot_radius
            apex_min, rise_end, fall_start = terrain_swing_shape(start[2], ground + p.foot_radius, path_z,
                                                                 p.terrain_samples, p.sample_step, clearance,
                                                                 p.obstacle_clearance)
            foot_des, dfoot = swing_trajectory(start, target, prog, clearance, apex_min, rise_end, fall_start)
            rel = foot_des - pos
            q_des = leg_inverse_kinematics(rot_t @ rel, p.hip_offsets[leg], p.thigh_offsets[leg], p.thigh_length,
                                           p.calf_length, p.ik_thigh_sq, p.ik_calf_sq, p.ik_two_thigh_calf,
                                           p.calf_cos_lo[leg], p.calf_cos_hi[leg])
            dq_des = wp.vec3()
            if p.track_swing_velocity != 0:
                sd = wp.max(sw_d, _EPS)
                foot_vel = wp.vec3(dfoot[0] / sd, dfoot[1] / sd, dfoot[2] / sd)
                rel_vel = foot_vel - lin_vel - wp.cross(ang_vel, rel)
                jac_des = foot_jacobian_in_base(q_des, p.thigh_offsets[leg], p.thigh_length, p.calf_length)
                dq_des = damped_solve(jac_des, rot_t @ rel_vel, p.jacobian_damping_sq)
            for c in range(3):
                j = 3 * leg + c
                t = swing_joint_pd(joint_pos[b, j], joint_vel[b, j], q_des[c], dq_des[c], p.swing_kp, p.swing_kd)
                if p.clip_to_torque_limits != 0:
                    t = wp.clamp(t, -p.torque_max[j], p.torque_max[j])
                tau[c] = t
        for c in range(3):
            j = 3 * leg + c
            t = tau[c] + bias_torque[b, j]
            tmax = p.torque_max[j]
            if p.torque_speed_limit != 0:
                lo, hi = available_torque(joint_vel[b, j], tmax, p.speed_max[j])
                t = wp.max(wp.min(t, hi), lo)
            t = wp.max(wp.min(t, tmax), -tmax)
            torque[b, j] = t
            ctrl[b, j] = t



# ---------------------------------------------------------------------------------------------------
# constants and the torch-facing class
# ---------------------------------------------------------------------------------------------------


def _vec3(values) -> wp.vec3:
    return wp.vec3(*(float(v) for v in np.asarray(values, dtype=_F32).reshape(3)))


def _mat43(values) -> mat43f:
    return mat43f(*(float(v) for v in np.asarray(values, dtype=_F32).reshape(12)))


def make_controller_params(cfg: ControllerConfig, horizon_steps: int, horizon_spacing: int,
                           contact_threshold: float, control_dt: float) -> tuple[ControllerParams, StanceQPParams]:
    """(ControllerParams, StanceQPParams) for `cfg` and the Go2 description, derived as LocoJumpController does.

    Every constant is rounded to float32 the way the torch code rounds it: tensors made from the description
    are float32 (and sums of them are float32 sums), Python-scalar expressions (l_thigh**2, foot radius +
    landing clearance, horizon_spacing * dt) are evaluated in float64 and rounded once when they meet a
    float32 tensor. The QP constants are those FusedStanceQP gets from LocoJumpController (f_max from the
    planning model's torque-derived per-leg limit unless the config sets one; the solver's default budget).
    """
    if horizon_steps < 1 or horizon_spacing < 1:
        raise ValueError(f"horizon_steps and horizon_spacing must be >= 1, got {horizon_steps}, {horizon_spacing}")
    sw = cfg.swing
    if not 1 <= sw.terrain_samples <= MAX_PATH_SAMPLES:
        raise ValueError(f"SwingLegConfig.terrain_samples must be in [1, {MAX_PATH_SAMPLES}], got {sw.terrain_samples}")
    check_controller_config(cfg)
    desc = go2_description()
    planning = planning_model_from_go2(mu=cfg.mu)
    f32 = lambda a: np.asarray(a, dtype=_F32)  # noqa: E731
    p = ControllerParams()
    p.com_offset = _vec3(desc.com_offset_stand)
    p.inertia_body = wp.mat33(*(float(v) for v in f32(desc.com_inertia_stand).reshape(9)))
    hip, thigh = f32(desc.hip_offsets), f32(desc.thigh_offsets)
    p.hip_offsets = _mat43(hip)
    p.thigh_offsets = _mat43(thigh)
    p.shoulder_offsets = _mat43(hip + thigh)
    l1, l2 = float(desc.thigh_length), float(desc.calf_length)
    p.thigh_length, p.calf_length = float(_F32(l1)), float(_F32(l2))
    p.ik_thigh_sq, p.ik_calf_sq, p.ik_two_thigh_calf = (float(_F32(v)) for v in (l1**2, l2**2, 2.0 * l1 * l2))
    lower, upper = f32(desc.joint_lower).reshape(4, 3), f32(desc.joint_upper).reshape(4, 3)
    # torch.cos of the float32 limits, as leg_inverse_kinematics computes them
    p.calf_cos_lo = wp.vec4(*torch.cos(torch.from_numpy(lower[:, 2].copy())).tolist())
    p.calf_cos_hi = wp.vec4(*torch.cos(torch.from_numpy(upper[:, 2].copy())).tolist())
    p.torque_max = vec12f(*f32(desc.torque_limits).tolist())
    p.speed_max = vec12f(*f32(desc.velocity_limits).tolist())
    p.foot_radius = float(_F32(desc.foot_radius))
    p.kp_pos, p.kd_vel = _vec3(cfg.kp_pos), _vec3(cfg.kd_vel)
    p.kp_rot, p.kd_rot = _vec3(cfg.kp_rot), _vec3(cfg.kd_rot)
    p.lin_acc_min, p.lin_acc_max = _vec3(cfg.lin_acc_min), _vec3(cfg.lin_acc_max)
    p.ang_acc_max = float(cfg.ang_acc_max)
    p.horizon_len = int(horizon_steps) + 1
    p.horizon_spacing = int(horizon_spacing)
    p.horizon_dt = float(horizon_spacing * control_dt)  # TrackedGo2: spacing * sim.dt
    p.control_dt = float(control_dt)
    p.contact_threshold = float(contact_threshold)
    p.use_early_lift_off = int(cfg.early_lift_off_window is not None)
    p.early_lift_off_window = float(cfg.early_lift_off_window or 0.0)
    p.qp_torque_limits = int(cfg.qp_torque_limits)
    p.qp_warm_start = int(cfg.qp_warm_start)
    p.qp_warm_across_leg_switches = int(cfg.qp_warm_across_leg_switches)
    p.torque_speed_limit = int(cfg.torque_speed_limit)
    p.flight_clearance = float(cfg.flight_clearance)
    p.swing_clearance = float(sw.clearance)
    p.raibert_stance_max = float(cfg.raibert_stance_max)
    p.reach_down = float(cfg.reach_down)
    p.swing_kp, p.swing_kd = float(sw.kp), float(sw.kd)
    p.raibert_velocity_gain = float(sw.raibert_velocity_gain)
    p.landing_clip_x, p.landing_clip_y = float(sw.landing_clip_x), float(sw.landing_clip_y)
    p.landing_above = float(desc.foot_radius) + float(sw.landing_clearance)
    p.obstacle_clearance = float(sw.obstacle_clearance)
    p.terrain_samples = int(sw.terrain_samples)
    p.sample_step = 1.0 / sw.terrain_samples
    p.track_swing_velocity = int(sw.track_swing_velocity)
    p.jacobian_damping_sq = float(sw.jacobian_damping) ** 2
    p.clip_to_torque_limits = int(sw.clip_to_torque_limits)
    # FusedStanceQP(mass, mu, f_min, f_max, weights, reg, gravity) as LocoJumpController builds it
    f_max = f32(np.broadcast_to(stance_force_max(cfg, planning), (4,)))
    qp = make_stance_qp_params(float(desc.mass), mu=cfg.mu, f_min=cfg.f_min, f_max=[float(v) for v in f_max],
                               weights=[float(v) for v in f32(cfg.qp_weights)], reg=cfg.qp_reg)
    return p, qp


class WarpLocoJumpController:
    """:class:`LocoJumpController` for `num_envs` Go2s following references of `library`, one kernel launch
    per step.

    State (updated in place by :meth:`step`, reset by :meth:`reset`): ``time_in_state`` [B,4],
    ``last_contact`` [B,4], ``started`` [B] (the gait schedule), ``landed`` [B,4], ``last_forces`` [B,4,3],
    ``liftoff_pos`` [B,4,3] (swing legs; ``liftoff_set`` [B] says it holds lift-off points),
    ``qp_active_set`` [B] int64 (the stance QP's last verified active set, its warm start when
    ``cfg.qp_warm_start``; 0: none, the next solve is cold).

    Outputs (preallocated; :meth:`step` returns ``self.output``, the same :class:`ControllerOutput` of the same
    tensors every call, overwritten by the next step): ``torque`` [B,12] (usable as MuJoCo's ctrl),
    ``forces`` [B,4,3], ``qp_status`` [B] int64, ``desired_acc`` [B,6], the schedule (``contact`` [B,4],
    ``swing_progress``, ``stance_duration``, ``swing_duration`` [B,4]), ``foot_target`` [B,4,3], ``com_pos``,
    ``com_vel`` [B,3], and in ``self.reference`` (:class:`TrackedReference`) the reference tracked, before the
    residual. Beside them (not in ControllerOutput): ``qp_iterations`` [B] int32, the interior point
    iterations of the stance QP (0 where the warm start was accepted), and ``qp_warm`` [B] int32, how it
    used the warm start (:class:`~locojump.controllers.stance_qp_kernel.WarmStart`).

    With ``cfg.qp_solver == "tiled"`` the stance QP is solved by one block of threads per env
    (:mod:`~locojump.controllers.stance_qp_tiled`, no warm start: ``qp_active_set`` stays 0), with
    ``"lanes"`` by four lanes per env (:mod:`~locojump.controllers.stance_qp_lanes`, with the warm start): a
    step writes each env's QP data into ``qp_feet``, ``qp_legs``, ``qp_inertia``, ``qp_blocks``,
    ``qp_lower``, ``qp_upper`` (and ``desired_acc``, and the warm set into ``qp_active_set``), solves them
    into ``forces``, ``qp_status``, ``qp_iterations`` (the multipliers ``qp_duals``; for lanes ``qp_warm``
    and ``qp_active_set``), then runs the step with those forces.

    `library` is a :class:`~locojump.reference.library.ReferenceLibrary` (or anything with its ``states``,
    ``contact``, ``lengths``, ``terrain`` and ``terrain_mask`` tensors); they are moved to `device` once (no
    copy when they are there already). `horizon_steps`, `horizon_spacing` and `contact_threshold` are
    TrackingConfig's; `control_dt` is the physics dt (the reference's dt must equal it, as TrackedGo2 checks).
    """

    def __init__(self, num_envs: int, library, cfg: ControllerConfig | None = None,
                 device: str | torch.device = "cpu", horizon_steps: int = 50, horizon_spacing: int = 5,
                 contact_threshold: float = 5.0, control_dt: float = 0.002, block_dim: int | None = None) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.cfg = cfg = cfg or ControllerConfig()
        self.num_envs = B = num_envs
        self.device = torch.device(device)
        if self.device.type == "cuda" and self.device.index is None:
            self.device = torch.device("cuda", torch.cuda.current_device())
        dev = self.device
        self.params, self.qp_params = make_controller_params(cfg, horizon_steps, horizon_spacing, contact_threshold,
                                                             control_dt)
        wp.init()
        self.wp_device = wp.device_from_torch(dev)
        self.block_dim = default_block_dim(dev, B) if block_dim is None else int(block_dim)

        # reference library (kept as tensors so that the warp views stay valid)
        self.ref_states = library.states.to(dev, torch.float32).contiguous()
        self.ref_contact = library.contact.to(dev, torch.bool).contiguous()
        self.ref_lengths = library.lengths.to(dev, torch.int64).contiguous()
        self.terrain = library.terrain.to(dev, torch.float32).contiguous()
        self.terrain_mask = library.terrain_mask.to(dev, torch.bool).contiguous()
        if self.ref_states.shape[-1] != 15 or self.ref_contact.shape[-1] != 4:
            raise ValueError("library states must be [N,T,15] and contact [N,T,4]")

        f32 = dict(dtype=torch.float32, device=dev)
        # state
        self.time_in_state = torch.zeros(B, 4, **f32)
        self.last_contact = torch.ones(B, 4, dtype=torch.bool, device=dev)
        self.started = torch.zeros(B, dtype=torch.bool, device=dev)
        self.landed = torch.ones(B, 4, dtype=torch.bool, device=dev)
        self.last_forces = torch.zeros(B, 4, 3, **f32)
        self.liftoff_pos = torch.zeros(B, 4, 3, **f32)
        self.liftoff_set = torch.zeros(B, dtype=torch.bool, device=dev)
        self.qp_active_set = torch.zeros(B, dtype=torch.int64, device=dev)
        self._reset_state_args: list | None = None     # Warp views of the state above, for `_reset_masked`
        # the two-pass step's list of envs left to the cold pass (scratch, rewritten at every step)
        self.two_pass = bool(cfg.qp_warm_start and cfg.qp_deferred_cold_solves)
        self.deferred_count = torch.zeros(1, dtype=torch.int32, device=dev)
        self.deferred_envs = torch.zeros(B, dtype=torch.int32, device=dev)
        # the env of each thread (identity unless `group_alike` reorders it), and the sort's scratch
        self.group_threads = bool(cfg.qp_group_threads)
        self.thread_env = torch.arange(B, dtype=torch.int64, device=dev)
        self._group_keys = torch.zeros(B, dtype=torch.int64, device=dev)
        self._group_sorted_keys = torch.zeros(B, dtype=torch.int64, device=dev)
        self._leg_bits = torch.tensor([1, 2, 4, 8], dtype=torch.int64, device=dev)
        # the tiled or lanes QP (qp_solver "tiled", "lanes"): each env's QP data between the build pass and the
        # QP kernel (one-row stand-ins otherwise: only the build pass writes them)
        self.tiled_qp = cfg.qp_solver == "tiled"
        self.lanes_qp = cfg.qp_solver == "lanes"
        nq = B if self.tiled_qp or self.lanes_qp else 1
        self.qp_feet = torch.zeros(nq, 4, 3, **f32)
        self.qp_legs = torch.zeros(nq, 4, dtype=torch.bool, device=dev)
        self.qp_inertia = torch.zeros(nq, 3, 3, **f32)
        self.qp_blocks = torch.zeros(nq, 4, 3, 3, **f32)
        self.qp_lower = torch.zeros(nq, 12, **f32)
        self.qp_upper = torch.zeros(nq, 12, **f32)
        self.qp_duals = torch.zeros(nq, NUM_DUALS, **f32)
        # outputs
        self.torque = torch.zeros(B, 12, **f32)
        self.forces = torch.zeros(B, 4, 3, **f32)
        self.qp_status = torch.zeros(B, dtype=torch.int64, device=dev)
        self.qp_iterations = torch.zeros(B, dtype=torch.int32, device=dev)
        self.qp_warm = torch.zeros(B, dtype=torch.int32, device=dev)
        self.desired_acc = torch.zeros(B, 6, **f32)
        self.foot_target = torch.zeros(B, 4, 3, **f32)
        self.com_pos = torch.zeros(B, 3, **f32)
        self.com_vel = torch.zeros(B, 3, **f32)
        self.contact = torch.zeros(B, 4, dtype=torch.bool, device=dev)
        self.swing_progress = torch.zeros(B, 4, **f32)
        self.stance_duration = torch.zeros(B, 4, **f32)
        self.swing_duration = torch.zeros(B, 4, **f32)
        self.reference = TrackedReference(*(torch.zeros(B, 3, **f32) for _ in range(5)))
        self.output = ControllerOutput(
            self.torque, self.forces, self.qp_status, self.desired_acc,
            LegSchedule(self.contact, self.swing_progress, self.stance_duration, self.swing_duration),
            self.foot_target, self.com_pos, self.com_vel)
        # stand-ins for absent inputs (never written)
        self._zeros12 = torch.zeros(B, 12, **f32)
        self._zeros43 = torch.zeros(B, 4, 3, **f32)
        self._no_shift = torch.zeros(B, dtype=torch.int32, device=dev)

        # ctypes skip a per-launch conversion on CUDA; Warp's CPU graphs (APIC) record array objects only
        self._ctype_args = self.wp_device.is_cuda
        wrap = lambda t: wp.from_torch(t, return_ctype=self._ctype_args)  # noqa: E731
        self._library_args = [wrap(t) for t in (self.ref_states, self.ref_contact, self.ref_lengths, self.terrain,
                                                 self.terrain_mask)]
        self._state_args = [wrap(t) for t in (self.time_in_state, self.last_contact, self.started, self.landed,
                                               self.last_forces, self.liftoff_pos, self.liftoff_set,
                                               self.qp_active_set)]
        self._output_args = [wrap(t) for t in (self.torque, self.forces, self.qp_status, self.qp_iterations,
                                                self.qp_warm, self.desired_acc,
                                                self.foot_target, self.com_pos, self.com_vel, self.contact,
                                                self.swing_progress, self.stance_duration, self.swing_duration,
                                                *self.reference)]
        self._deferred_args = [wrap(self.deferred_count), wrap(self.deferred_envs), wrap(self.thread_env)]
        vec3_view = lambda t: wp.from_torch(t, dtype=wp.vec3, return_ctype=self._ctype_args)  # noqa: E731
        mat33_view = lambda t: wp.from_torch(t, dtype=wp.mat33, return_ctype=self._ctype_args)  # noqa: E731
        self._qp_data_args = [vec3_view(self.qp_feet), wrap(self.qp_legs), mat33_view(self.qp_inertia),
                              mat33_view(self.qp_blocks), wrap(self.qp_lower), wrap(self.qp_upper)]
        # the QP kernels' problem (StanceQPBatch._problem_inputs' order) and outputs, from the build pass's data
        feet, legs, inertia, blocks, lower, upper = self._qp_data_args
        qp_problem = [self.qp_params, feet, legs, wrap(self.desired_acc), inertia, int(self.params.qp_torque_limits),
                      blocks, lower, upper]
        qp_out = [vec3_view(self.forces), wrap(self.qp_status), wrap(self.qp_iterations), wrap(self.qp_duals)]
        if self.tiled_qp:
            self.tiled_block_dim = default_tiled_block_dim(dev)
            self._tiled_scratch = TiledQPScratch(B, self.wp_device)
            self._tiled_args = [*qp_problem, *self._tiled_scratch.arrays(), *qp_out]
        if self.lanes_qp:
            self.lanes = default_lanes(dev)
            self.lanes_kernel = lanes_qp_kernel(self.lanes)
            self.lanes_block_dim = default_lanes_block_dim(dev)
            self._lanes_args = [*qp_problem, int(cfg.qp_warm_start), wrap(self.qp_active_set), *qp_out,
                                wrap(self.qp_warm)]
        self._input_cache: dict[tuple, object] = {}
        # compile (or load from the kernel cache) now: a CUDA graph capture refuses a module load
        wp.load_module(controller_step_kernel.module, device=self.wp_device, block_dim=self.block_dim)
        if self.tiled_qp:
            wp.load_module(tiled_stance_qp_kernel.module, device=self.wp_device, block_dim=self.tiled_block_dim)
        if self.lanes_qp:
            wp.load_module(self.lanes_kernel.module, device=self.wp_device, block_dim=self.lanes_block_dim)

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_tracked(cls, world, cfg: ControllerConfig | None = None) -> WarpLocoJumpController:
        """The Warp twin of a :class:`~locojump.envs.tracking.TrackedGo2`'s controller: its library arrays (the
        tracker's own tensors, not a copy), tracking config and physics dt, and by default its controller's
        config."""
        tracker = world.tracker
        library = SimpleNamespace(states=tracker.states, contact=tracker.contact, lengths=tracker.lengths,
                                  terrain=world.terrain, terrain_mask=world.terrain_mask)
        t = world.tracking
        return cls(world.num_envs, library, cfg if cfg is not None else world.controller.cfg, device=world.device,
                   horizon_steps=t.horizon_steps, horizon_spacing=t.horizon_spacing,
                   contact_threshold=t.contact_threshold, control_dt=world.sim.dt)

    # ------------------------------------------------------------------ state
    def reset(self, env_ids: torch.Tensor | None = None, foot_pos_world: torch.Tensor | None = None) -> None:
        """LocoJumpController.reset (+ SwingLegController.reset with `foot_pos_world`) for the given envs.

        `env_ids`: None (all), int indices [n] or a bool mask [B]. `foot_pos_world` (world, [4,3] per env):
        [n,4,3] for indices, [B,4,3] (rows of the masked envs used) or [n,4,3] for a mask, [B,4,3] for all.
        Indices and a mask with [B,4,3] feet are graph-safe (no host sync, no host data). The stance QP's
        warm start of these envs is forgotten (their next solve is cold: a new episode's first problem has
        nothing to do with the last one's).
        """
        B = self.num_envs
        if env_ids is None:
            self.qp_active_set.zero_()
            self.time_in_state.zero_()
            self.started.fill_(False)
            self.last_forces.zero_()
            self.landed.fill_(True)
            if foot_pos_world is not None:
                self.liftoff_pos.copy_(foot_pos_world.reshape(B, 4, 3))
                self.liftoff_set.fill_(True)
            return
        ids = env_ids.to(self.device)
        if ids.dtype == torch.bool:
            if ids.shape != (B,):
                raise ValueError(f"a reset mask must be [{B}], got {tuple(ids.shape)}")
            if foot_pos_world is not None and foot_pos_world.shape[0] == B:
                self._reset_masked(ids, foot_pos_world)
                return
            self.qp_active_set.masked_fill_(ids, 0)
            self.time_in_state.masked_fill_(ids[:, None], 0.0)
            self.started.masked_fill_(ids, False)
            self.last_forces.masked_fill_(ids[:, None, None], 0.0)
            self.landed.masked_fill_(ids[:, None], True)
            if foot_pos_world is not None:
                feet = foot_pos_world.to(self.device, torch.float32)
                if feet.shape[0] == B:
                    self.liftoff_pos.copy_(torch.where(ids[:, None, None], feet, self.liftoff_pos))
                else:
                    self.liftoff_pos[ids] = feet  # boolean indexing: a host sync
                self.liftoff_set.logical_or_(ids)
            return
        ids = ids.long().reshape(-1)
        self.qp_active_set.index_fill_(0, ids, 0)
        self.time_in_state.index_fill_(0, ids, 0.0)
        self.started.index_fill_(0, ids, False)
        self.last_forces.index_fill_(0, ids, 0.0)
        self.landed.index_fill_(0, ids, True)
        if foot_pos_world is not None:
            self.liftoff_pos.index_copy_(0, ids, foot_pos_world.to(self.device, torch.float32).reshape(-1, 4, 3))
            self.liftoff_set.index_fill_(0, ids, True)

    def _reset_masked(self, mask: torch.Tensor, foot_pos_world: torch.Tensor) -> None:
        """`reset` of the envs of the bool `mask` [B] with their feet `foot_pos_world` [B, 4, 3]: one kernel
        launch in place of a masked write per state buffer (a policy step resets by mask at every step)."""
        feet = foot_pos_world.to(self.device, torch.float32).reshape(self.num_envs, 4, 3)
        if self._reset_state_args is None:      # the state lives in place: wrapped once
            self._reset_state_args = [wp.from_torch(t) for t in (
                self.qp_active_set, self.time_in_state, self.started, self.last_forces, self.landed,
                self.liftoff_pos, self.liftoff_set)]
        wp.launch(controller_reset_masked_kernel, dim=self.num_envs, device=self.wp_device,
                  stream=current_warp_stream(self.device),
                  inputs=[wp.from_torch(mask), wp.from_torch(feet)], outputs=self._reset_state_args)

    # ------------------------------------------------------------------ stepping
    def _input(self, t: torch.Tensor, shape: tuple[int, ...], dtype: torch.dtype, name: str):
        """A warp view of an input tensor (strided views such as sim.qpos[:, 0:3] are fine), cached by address
        and layout so that a step does no per-call wrapping for the tensors a simulator keeps in place."""
        key = (t.data_ptr(), tuple(t.shape), t.stride(), t.dtype, t.device)
        view = self._input_cache.get(key)
        if view is None:
            if tuple(t.shape) != shape or t.dtype != dtype or t.device != self.device:
                raise ValueError(f"{name} must be a {dtype} tensor of shape {shape} on {self.device}, got "
                                 f"{t.dtype} {tuple(t.shape)} on {t.device}")
            if len(self._input_cache) >= 256:  # temporaries with fresh addresses: keep the cache bounded
                self._input_cache.clear()
            view = self._input_cache[key] = wp.from_torch(t, return_ctype=self._ctype_args)
        return view

    def step(self, base_pos: torch.Tensor, base_quat: torch.Tensor, base_lin_vel: torch.Tensor,
             base_ang_vel: torch.Tensor, joint_pos: torch.Tensor, joint_vel: torch.Tensor,
             bias_torque: torch.Tensor | None, foot_contact_force: torch.Tensor, ref_index: torch.Tensor,
             ref_ptr: torch.Tensor, delta_state: torch.Tensor | None = None,
             delta_feet: torch.Tensor | None = None, ctrl: torch.Tensor | None = None,
             liftoff_shift: torch.Tensor | None = None) -> ControllerOutput:
        """One controller step (LocoJumpController.compute as TrackedGo2.physics_step calls it, reference lookup
        included) for all envs, one kernel launch (three with ``qp_solver="tiled"`` or ``"lanes"``: the QP's
        data, the QP kernel, the step with its forces); returns ``self.output``.

        Robot state as ``RobotState`` holds it (float32; strided views are fine): base_pos [B,3], base_quat
        [B,4] wxyz, base_lin_vel [B,3] world, base_ang_vel [B,3] base frame, joint_pos, joint_vel,
        bias_torque [B,12] (None: zeros), foot_contact_force [B,4] N (a foot touches above the threshold).
        ref_index, ref_ptr [B] int64: the tracker's reference and pointer. delta_state [B,12], delta_feet
        [B,4,3]: the residual (None: zeros). `ctrl` [B,12] (e.g. MuJoCo's ``sim.ctrl``): the kernel writes the
        torque there as well, which saves the copy. `liftoff_shift` [B] int32: reference entries by which the
        schedule's lift-offs come earlier (< 0: later; gait.liftoff_shifted_flags), None: zeros, the reference's
        own schedule. No allocation, no host sync: capturable in a CUDA graph.
        """
        B = self.num_envs
        f = torch.float32
        inputs = [
            self.params, self.qp_params, QP_SINGLE_PASS, *self._deferred_args, *self._library_args,
            self._input(ref_index, (B,), torch.int64, "ref_index"),
            self._input(ref_ptr, (B,), torch.int64, "ref_ptr"),
            self._input(base_pos, (B, 3), f, "base_pos"),
            self._input(base_quat, (B, 4), f, "base_quat"),
            self._input(base_lin_vel, (B, 3), f, "base_lin_vel"),
            self._input(base_ang_vel, (B, 3), f, "base_ang_vel"),
            self._input(joint_pos, (B, 12), f, "joint_pos"),
            self._input(joint_vel, (B, 12), f, "joint_vel"),
            self._input(self._zeros12 if bias_torque is None else bias_torque, (B, 12), f, "bias_torque"),
            self._input(foot_contact_force, (B, 4), f, "foot_contact_force"),
            self._input(self._zeros12 if delta_state is None else delta_state, (B, 12), f, "delta_state"),
            self._input(self._zeros43 if delta_feet is None else delta_feet, (B, 4, 3), f, "delta_feet"),
            self._input(self._no_shift if liftoff_shift is None else liftoff_shift, (B,), torch.int32,
                        "liftoff_shift"),
            *self._state_args, *self._qp_data_args, self._output_args[0],
            self._output_args[0] if ctrl is None else self._input(ctrl, (B, 12), f, "ctrl"),
            *self._output_args[1:],
        ]
        stream = current_warp_stream(self.device)
        if self.tiled_qp or self.lanes_qp:
            # the QP's data, the QP by one block of threads (tiled) or four lanes (lanes) per env, then the
            # step with its forces
            wp.launch(controller_step_kernel, dim=B, inputs=[*inputs[:2], QP_BUILD_PASS, *inputs[3:]],
                      device=self.wp_device, stream=stream, block_dim=self.block_dim)
            if self.tiled_qp:
                wp.launch_tiled(tiled_stance_qp_kernel, dim=[B], inputs=self._tiled_args, device=self.wp_device,
                                stream=stream, block_dim=self.tiled_block_dim)
            else:
                wp.launch(self.lanes_kernel, dim=B * self.lanes, inputs=self._lanes_args, device=self.wp_device,
                          stream=stream, block_dim=self.lanes_block_dim)
            wp.launch(controller_step_kernel, dim=B, inputs=[*inputs[:2], QP_APPLY_PASS, *inputs[3:]],
                      device=self.wp_device, stream=stream, block_dim=self.block_dim)
            return self.output
        if not self.two_pass:
            wp.launch(controller_step_kernel, dim=B, inputs=inputs, device=self.wp_device, stream=stream,
                      block_dim=self.block_dim)
            return self.output
        wp.launch(reset_deferred_count_kernel, dim=1, inputs=[self._deferred_args[0]], device=self.wp_device,
                  stream=stream, block_dim=self.block_dim)
        for qp_pass in (QP_WARM_PASS, QP_COLD_PASS):
            # the cold pass launches B threads (a graph keeps its launch size); those past the count return
            wp.launch(controller_step_kernel, dim=B, inputs=[*inputs[:2], qp_pass, *inputs[3:]],
                      device=self.wp_device, stream=stream, block_dim=self.block_dim)
        return self.output

    def group_alike(self) -> None:
        """Reorder the kernel's threads (`thread_env`) so that neighbouring threads, a GPU warp's 32, step alike
        envs: sorted by the schedule's contact pattern, then by the interior point iterations of their last
        QP (0: its warm start was accepted). In place, no host sync; each env's step is the same whatever
        thread runs it. `ControllerConfig.qp_group_threads` calls it once per policy step."""
        pattern = (self.contact.long() * self._leg_bits).sum(-1)
        torch.add(self.qp_iterations.long(), pattern, alpha=4096, out=self._group_keys)
        torch.sort(self._group_keys, stable=True, out=(self._group_sorted_keys, self.thread_env))

    def step_tracked(self, world, delta_state: torch.Tensor | None = None, delta_feet: torch.Tensor | None = None,
                     write_ctrl: bool = True) -> ControllerOutput:
        """:meth:`step` on a TrackedGo2's simulator state and tracker pointers; with `write_ctrl` the torque also
        goes straight into ``sim.ctrl``. The foot touch sensors are TrackedGo2's view of ``sim.sensordata``; the
        lift-off shift is the world's held ``liftoff_shift``."""
        sim, tracker = world.sim, world.tracker
        return self.step(sim.base_pos, sim.base_quat, sim.base_lin_vel, sim.base_ang_vel, sim.joint_pos,
                         sim.joint_vel, sim.joint_bias_torque, world.foot_touch_force, tracker.ref, tracker.ptr,
                         delta_state, delta_feet, sim.ctrl if write_ctrl else None, world.liftoff_shift)
