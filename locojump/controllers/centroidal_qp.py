"""Stance-force QP of a single rigid body (CAJun-style centroidal control), batched over environments.

Conventions (all tensors batched over B environments, legs in the order FL, FR, RL, RR):

* Forces ``f`` [B,4,3] are the ground-reaction forces, the force the ground applies *on* each foot,
  in the world frame; a robot standing still has f_z > 0. The joint torques that realise them are
  ``tau = -J^T f`` (the leg pushes on the ground with -f); that mapping is not done here.
* ``foot_pos_rel`` [B,4,3] is foot position minus COM position, world frame.
* ``desired_acc`` [B,6] = (COM linear acceleration, base angular acceleration), both world frame. The
  linear part is the *kinematic* acceleration of the COM and contains no gravity: zero means "keep the
  current velocity"; gravity compensation is added inside :func:`build_centroidal_qp`.
* Single-rigid-body dynamics: ``sum_i f_i = m (a_lin - g_vec)`` with ``g_vec = (0, 0, -gravity)``, and
  ``sum_i r_i x f_i = I_world dw_des + w x (I_world w)``. The gyroscopic term is included only when the
  base angular velocity is passed (CAJun neglects it, and so does the default).

Why a cost scaling: the objective is ``(||A f - b||_Q^2 + reg ||f||^2) * cost_scale`` with
``cost_scale = 1 / (m * gravity)^2`` by default. It does not change the minimiser, but it makes the
Hessian O(1) and the gradient O(1) instead of O(1e4) in Newtons, so that the absolute KKT residual of
:func:`~locojump.controllers.qp_solver.kkt_residual` is meaningful in float32.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import torch
from torch import Tensor

from locojump.assets.go2_description import GRAVITY
from locojump.controllers.qp_solver import QPResult, solve_qp
from locojump.controllers.rotations import as_rotation_matrix, rotation_error

__all__ = [
    "CAJUN_GAINS",
    "CAJUN_WEIGHTS",
    "CentroidalQPController",
    "CentroidalQPParams",
    "CentroidalQPSolution",
    "PDGains",
    "ROWS_PER_LEG",
    "StanceProblem",
    "TorqueRows",
    "build_centroidal_qp",
    "desired_acceleration",
    "solve_centroidal_qp",
    "torque_map_from_blocks",
    "wrench_matrix",
]

CAJUN_WEIGHTS = (1.0, 1.0, 10.0, 10.0, 10.0, 1.0)
"""Q = diag(wx, wy, wz, w_roll, w_pitch, w_yaw) of CAJun's stance QP."""
ROWS_PER_LEG = 5
"""Constraint rows per leg: f_x - mu f_z <= 0, f_x + mu f_z >= 0, the same for y, and f_z in [f_min, f_max].
For a swing leg rows 0, 2, 4 become f_x = 0, f_y = 0, f_z = 0 and rows 1, 3 become free zero rows, so the
active constraints stay linearly independent (three pyramid rows meeting at f = 0 would not be)."""


def _skew(v: Tensor) -> Tensor:
    """[..., 3] -> [..., 3, 3] with skew(a) b = a x b."""
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(*v.shape[:-1], 3, 3)


def wrench_matrix(foot_pos_rel: Tensor) -> Tensor:
    """A [B,6,12] mapping the stacked forces to the wrench about the COM: (sum f_i, sum r_i x f_i)."""
    B = foot_pos_rel.shape[0]
    eye = torch.eye(3, dtype=foot_pos_rel.dtype, device=foot_pos_rel.device).expand(B, 4, 3, 3)
    top = eye.permute(0, 2, 1, 3).reshape(B, 3, 12)
    bottom = _skew(foot_pos_rel).permute(0, 2, 1, 3).reshape(B, 3, 12)
    return torch.cat([top, bottom], dim=1)


def _per_leg(value: float | Sequence[float] | Tensor, B: int, like: Tensor) -> Tensor:
    """Broadcast a scalar, [4] or [B,4] bound to [B,4]."""
    if isinstance(value, (int, float)):
        return torch.full((B, 4), float(value), dtype=like.dtype, device=like.device)
    return torch.broadcast_to(_coefficient(value, like), (B, 4))


def _coefficient(value: float | Sequence[float] | Tensor, like: Tensor) -> float | Tensor:
    """A gain or bound ready for arithmetic with ``like``: Python scalars stay scalars, the rest become
    tensors. Why: a tensor made from host data inside a captured CUDA graph is a refused host-to-device
    copy, so callers that capture (LocoJumpController) pass tensors made once, and scalars cost nothing.
    """
    if isinstance(value, (int, float)):
        return float(value)
    return torch.as_tensor(value, dtype=like.dtype, device=like.device)


def torque_map_from_blocks(blocks: Tensor) -> Tensor:
    """[B,4,3,3] per-leg blocks M_leg (tau_leg = M_leg f_leg) -> the block-diagonal [B,12,12] `torque_map`
    of :func:`build_centroidal_qp`."""
    B = blocks.shape[0]
    out = blocks.new_zeros(B, 4, 3, 4, 3)
    for leg in range(4):  # 4 static blocks, not a loop over envs
        out[:, leg, :, leg, :] = blocks[:, leg]
    return out.reshape(B, 12, 12)


@dataclass(frozen=True)
class CentroidalQPParams:
    """Constants of the stance-force QP, shared by all environments (defaults: CAJun's)."""

    mass: float
    """Body mass in kg."""
    mu: float = 0.6
    """Friction coefficient of the pyramid |f_x| <= mu f_z, |f_y| <= mu f_z."""
    f_min: float | Sequence[float] | Tensor = 10.0
    """Normal-force lower bound of stance legs, scalar, [4] or [B,4]."""
    f_max: float | Sequence[float] | Tensor = 130.0
    """Normal-force upper bound of stance legs, scalar, [4] or [B,4]."""
    weights: Sequence[float] | Tensor = CAJUN_WEIGHTS
    """Diagonal of Q on (force x, y, z, torque x, y, z)."""
    reg: float = 1e-4
    """Weight of ||f||^2; makes the Hessian positive definite (rank(A) = 6 < 12)."""
    gravity: float = GRAVITY
    """Magnitude of gravity (g_vec = (0, 0, -gravity))."""
    cost_scale: float | None = None
    """Multiplies the objective; None: 1 / (mass * gravity)^2 (see the module docstring)."""


class TorqueRows(NamedTuple):
    """Joint-torque rows of the stance QP: with tau = torque_map @ f the forces keep lower <= tau <= upper.

    Why: the force bound f_max is only a proxy for the torque limits; with the real ones the QP
    redistributes force instead of asking a saturated leg for more.
    """

    torque_map: Tensor
    """[B,12,12], e.g. block-diagonal -J^T R^T per leg (see :func:`torque_map_from_blocks`)."""
    lower: Tensor
    """[B,12] the motor limits minus any torque added outside the QP."""
    upper: Tensor
    """[B,12]"""


class StanceProblem(NamedTuple):
    """What the stance-force QP of one control step is asked (see the module conventions)."""

    foot_pos_rel: Tensor
    """[B,4,3] foot minus COM, world frame."""
    contact: Tensor
    """[B,4] bool, True for stance legs."""
    desired_acc: Tensor
    """[B,6] COM linear acceleration (no gravity) and angular acceleration, world frame."""
    inertia_world: Tensor
    """[B,3,3] (or [3,3]) inertia about the COM, world frame (R I_body R^T)."""
    base_ang_vel: Tensor | None = None
    """Optional [B,3] world-frame angular velocity; if given, w x (I w) is added to the desired torque."""
    torque_rows: TorqueRows | None = None
    """Optional joint-torque rows, 12 more rows after the 20 of the legs. Their bounds are widened to
    contain 0, so f = 0 (and the swing rows) always stays feasible."""


def build_centroidal_qp(problem: StanceProblem, params: CentroidalQPParams) -> tuple[Tensor, Tensor, Tensor,
                                                                                     Tensor, Tensor]:
    """Build the stance-force QP ``min 1/2 f^T H f + g^T f  s.t.  l <= C f <= u`` (12 forces, 20 rows).

    Returns:
        (H [B,12,12], g [B,12], C [B,20(+12),12], l, u) in the dtype of ``problem.foot_pos_rel``.
    """
    foot_pos_rel, contact, desired_acc, inertia_world, base_ang_vel, torque_rows = problem
    mass, mu, gravity, reg = params.mass, params.mu, params.gravity, params.reg
    B = foot_pos_rel.shape[0]
    dtype, device = foot_pos_rel.dtype, foot_pos_rel.device
    contact = contact.to(torch.bool)
    A = wrench_matrix(foot_pos_rel)
    I_w = torch.broadcast_to(inertia_world.to(dtype), (B, 3, 3))
    acc = desired_acc.to(dtype)
    e_x, e_y, e_z = torch.eye(3, dtype=dtype, device=device).unbind(0)
    b_lin = mass * (acc[:, :3] + gravity * e_z)
    b_ang = torch.einsum("bij,bj->bi", I_w, acc[:, 3:])
    if base_ang_vel is not None:
        w = base_ang_vel.to(dtype)
        b_ang = b_ang + torch.linalg.cross(w, torch.einsum("bij,bj->bi", I_w, w))
    b = torch.cat([b_lin, b_ang], dim=-1)
    Q = torch.broadcast_to(_coefficient(params.weights, acc), (6,))
    scale = 1.0 / (mass * gravity) ** 2 if params.cost_scale is None else float(params.cost_scale)
    eye = torch.eye(12, dtype=dtype, device=device)
    At = A.transpose(-1, -2)
    H = 2.0 * scale * (At @ (Q.view(1, 6, 1) * A) + reg * eye)
    g = -2.0 * scale * torch.einsum("bij,bj->bi", At, Q * b)

    # constraint rows of one leg acting on its (f_x, f_y, f_z)
    inf = float("inf")
    # (built from unit vectors rather than torch.tensor, which would copy host data on every call)
    stance_rows = torch.stack([e_x - mu * e_z, e_x + mu * e_z, e_y - mu * e_z, e_y + mu * e_z, e_z])
    swing_rows = torch.stack([e_x, torch.zeros_like(e_x), e_y, torch.zeros_like(e_y), e_z])
    c4 = contact.view(B, 4, 1, 1)
    blocks = torch.where(c4, stance_rows, swing_rows)  # [B,4,5,3]
    eye4 = torch.eye(4, dtype=dtype, device=device)
    C = torch.einsum("blrk,lj->blrjk", blocks, eye4).reshape(B, 4 * ROWS_PER_LEG, 12)

    fmin = _per_leg(params.f_min, B, foot_pos_rel)
    fmax = _per_leg(params.f_max, B, foot_pos_rel)
    zeros = torch.zeros(B, 4, dtype=dtype, device=device)
    ninf = torch.full_like(zeros, -inf)
    pinf = torch.full_like(zeros, inf)
    l_st = torch.stack([ninf, zeros, ninf, zeros, fmin], dim=-1)
    u_st = torch.stack([zeros, pinf, zeros, pinf, fmax], dim=-1)
    l_sw = torch.stack([zeros, ninf, zeros, ninf, zeros], dim=-1)
    u_sw = torch.stack([zeros, pinf, zeros, pinf, zeros], dim=-1)
    c3 = contact.view(B, 4, 1)
    l = torch.where(c3, l_st, l_sw).reshape(B, 4 * ROWS_PER_LEG)
    u = torch.where(c3, u_st, u_sw).reshape(B, 4 * ROWS_PER_LEG)
    if torque_rows is not None:
        C = torch.cat([C, torque_rows.torque_map.to(dtype)], dim=1)
        l = torch.cat([l, torch.clamp(torque_rows.lower.to(dtype), max=0.0)], dim=1)
        u = torch.cat([u, torch.clamp(torque_rows.upper.to(dtype), min=0.0)], dim=1)
    return H, g, C, l, u


@dataclass
class CentroidalQPSolution:
    """Forces and solver diagnostics of :func:`solve_centroidal_qp`."""

    forces: Tensor
    """[B,4,3] ground-reaction forces on the feet, world frame."""
    status: Tensor
    """[B] :class:`~locojump.controllers.qp_solver.QPStatus` values."""
    result: QPResult
    """The raw solver result (flat x, multipliers, residuals, iterations) for warm starts and logging."""


def solve_centroidal_qp(problem: StanceProblem, params: CentroidalQPParams, x0: Tensor | None = None,
                        **solver_options: float | int | bool) -> CentroidalQPSolution:
    """Build and solve the stance-force QP (:func:`build_centroidal_qp`).

    Swing-leg forces are set to exactly zero after the solve (the solver already makes them zero to
    within its tolerance; exact zeros keep downstream torque maps clean).

    Args:
        x0: optional warm start, [B,12] or [B,4,3] forces (e.g. the previous control step's).
        **solver_options: forwarded to :func:`~locojump.controllers.qp_solver.solve_qp`.
    """
    H, g, C, l, u = build_centroidal_qp(problem, params)
    B = problem.foot_pos_rel.shape[0]
    if x0 is not None:
        x0 = x0.reshape(B, 12).to(H.dtype)
    res = solve_qp(H, g, C, l, u, x0=x0, **solver_options)
    forces = res.x.reshape(B, 4, 3) * problem.contact.to(torch.bool).unsqueeze(-1)
    return CentroidalQPSolution(forces=forces, status=res.status, result=res)


@dataclass(frozen=True)
class PDGains:
    """Gains and clips of :func:`desired_acceleration`: scalars, per-axis [3] or [B,3]. Defaults are CAJun's
    (kp_pos = 0: the reference is tracked in velocity, position drift is left to the planner)."""

    kp_pos: float | Sequence[float] | Tensor = 0.0
    kd_vel: float | Sequence[float] | Tensor = 10.0
    kp_rot: float | Sequence[float] | Tensor = 50.0
    kd_rot: float | Sequence[float] | Tensor = 10.0
    lin_acc_min: Sequence[float] | Tensor = (-30.0, -30.0, -10.0)
    lin_acc_max: Sequence[float] | Tensor = (30.0, 30.0, 30.0)
    ang_acc_max: float | Sequence[float] | Tensor = 20.0


CAJUN_GAINS = PDGains()


def desired_acceleration(
    com_pos: Tensor,
    com_vel: Tensor,
    base_rot: Tensor,
    base_ang_vel: Tensor,
    ref_pos: Tensor,
    ref_vel: Tensor,
    ref_acc: Tensor,
    ref_rot: Tensor,
    ref_ang_vel: Tensor,
    ref_ang_acc: Tensor | None = None,
    gains: PDGains = CAJUN_GAINS,
) -> Tensor:
    """PD tracking law plus reference feed-forward, giving the QP's desired_acc [B,6] (world frame).

    ``a_lin = ref_acc + kp_pos (ref_pos - com_pos) + kd_vel (ref_vel - com_vel)`` clipped to
    [lin_acc_min, lin_acc_max]; ``a_ang = ref_ang_acc + kp_rot e_R + kd_rot (ref_ang_vel - base_ang_vel)``
    clipped to +-ang_acc_max, where e_R = :func:`rotation_error`; the gains and clips are those of ``gains``.

    Args:
        com_pos, com_vel: [B,3] world frame.
        base_rot: [B,3,3] body-to-world rotation, or [B,3] roll-pitch-yaw.
        base_ang_vel: [B,3] angular velocity in the world frame (rotate a body-frame gyro reading by R).
        ref_pos, ref_vel, ref_acc: [B,3] reference COM trajectory, world frame (ref_acc is the kinematic
            acceleration, without gravity, the convention of :func:`build_centroidal_qp`).
        ref_rot: [B,3,3] or [B,3] rpy reference orientation; ref_ang_vel, ref_ang_acc: [B,3] world frame.
    """
    like, k = com_pos, gains
    kp_p, kd_v, kp_r, kd_r = (_coefficient(g, like) for g in (k.kp_pos, k.kd_vel, k.kp_rot, k.kd_rot))
    a_lin = ref_acc + kp_p * (ref_pos - com_pos) + kd_v * (ref_vel - com_vel)
    # one bound per clamp call: each may be a Python scalar or a tensor
    a_lin = a_lin.clamp(min=_coefficient(k.lin_acc_min, like)).clamp(max=_coefficient(k.lin_acc_max, like))
    a_ang = kp_r * rotation_error(base_rot, ref_rot) + kd_r * (ref_ang_vel - base_ang_vel)
    if ref_ang_acc is not None:
        a_ang = a_ang + ref_ang_acc
    amax = _coefficient(k.ang_acc_max, like)
    a_ang = torch.clamp(a_ang, -amax, amax)
    return torch.cat([a_lin, a_ang], dim=-1)


def _default_inertia() -> tuple[tuple[float, ...], ...]:
    return ((0.1, 0.0, 0.0), (0.0, 0.25, 0.0), (0.0, 0.0, 0.3))


@dataclass
class CentroidalQPController:
    """The stance-force QP's configuration: constants, body inertia, PD gains and solver options. Holds no
    state between calls; the PD law is :func:`desired_acceleration` with ``gains``.

    ``inertia_body`` is the body-frame inertia about the COM; it is rotated into the world frame with the
    current base orientation at every call. The default mass (``params``) and inertia are placeholders of
    the right order for a Go2 (15 kg) and should be replaced by the values of the robot model in use.
    """

    params: CentroidalQPParams = field(default_factory=lambda: CentroidalQPParams(mass=15.0))
    inertia_body: Sequence[Sequence[float]] | Tensor = field(default_factory=_default_inertia)
    gains: PDGains = CAJUN_GAINS
    gyroscopic: bool = False
    solver_options: dict = field(default_factory=dict)

    def inertia_world(self, base_rot: Tensor) -> Tensor:
        """R I_body R^T, [B,3,3]."""
        R = as_rotation_matrix(base_rot)
        I_b = torch.as_tensor(self.inertia_body, dtype=R.dtype, device=R.device)
        return R @ I_b @ R.transpose(-1, -2)

    def solve(self, problem: StanceProblem, x0: Tensor | None = None) -> CentroidalQPSolution:
        """Stance forces with this controller's constants and solver options; the gyroscopic term only if
        ``gyroscopic`` (CAJun neglects it)."""
        if not self.gyroscopic:
            problem = problem._replace(base_ang_vel=None)
        return solve_centroidal_qp(problem, self.params, x0=x0, **self.solver_options)
