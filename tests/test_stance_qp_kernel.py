"""The fused Warp stance-QP kernel against proxsuite and the torch solver, on random Go2 instances with
active friction, force-bound and joint-torque rows; status reporting; the torch wrapper."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp
from graph_safety import OpRecorder, graph_unsafe
from proxsuite_oracle import proxsuite_solve

from locojump.assets import go2_description
from locojump.controllers.centroidal_qp import ROWS_PER_LEG, build_centroidal_qp, rpy_to_matrix, solve_centroidal_qp
from locojump.controllers.kinematics import Go2LegKinematics
from locojump.controllers.qp_solver import QPStatus, kkt_residual_parts, solve_qp
from locojump.controllers.stance_qp_kernel import (
    NUM_DUALS,
    FusedStanceQP,
    StanceQPParams,
    make_stance_qp_params,
    mat43f,
    mat123f,
    solve_stance_qp,
    stance_qp_kernel,
    vec12f,
    vec32f,
)

DESC = go2_description()
D64 = torch.float64
MASS = float(DESC.mass)
MU = 0.6
F_MIN = 10.0
F_MAX = (90.0, 110.0, 130.0, 150.0)  # per leg, so that f_max binds at different loads
WEIGHTS = (1.0, 1.0, 10.0, 100.0, 30.0, 1.0)  # the controller's (ControllerConfig.qp_weights)
REG = 1e-4
COST_SCALE = 1.0 / (MASS * 9.81) ** 2
TORQUE_MAX = torch.tensor(DESC.torque_limits, dtype=D64)  # (23.7, 23.7, 45.43) per leg


def stance_instances(B: int, seed: int) -> dict:
    """Random Go2 stance problems with joint-torque rows.

    Joint angles around the SRDF standing pose and base orientations give the feet (through the leg
    kinematics) and the torque-map blocks -J_leg^T R^T. The torque bounds are the motor limits scaled
    down (a joint at speed, see limits.available_torque) minus a random bias torque, so that the torque
    rows bind on a good fraction of the legs; each leg's bounds are then widened just enough that
    f = (0, 0, f_min) stays strictly feasible, so every instance is feasible. Contact patterns include
    swing legs, trot pairs, three-leg stances and flight; desired accelerations go up to the CAJun clips
    (a quarter of them small).
    """
    gen = torch.Generator().manual_seed(seed)

    def U(*shape):
        return torch.rand(*shape, generator=gen, dtype=D64)

    kin = Go2LegKinematics(DESC, dtype=D64)
    q = torch.tensor(DESC.stand_joint_pos, dtype=D64).view(4, 3) + (U(B, 4, 3) - 0.5) * torch.tensor(
        [0.3, 0.8, 0.8], dtype=D64)
    R = rpy_to_matrix((U(B, 3) - 0.5) * torch.tensor([0.5, 0.5, 6.28], dtype=D64))
    com = torch.tensor(DESC.com_offset_stand, dtype=D64)
    feet_base = kin.fk(q) - com
    feet = torch.einsum("bij,blj->bli", R, feet_base)
    blocks = -kin.jacobian(q).transpose(-1, -2) @ R.transpose(-1, -2).unsqueeze(1)  # [B,4,3,3]
    inertia = R @ torch.tensor(DESC.com_inertia_stand, dtype=D64) @ R.mT

    pattern = torch.randint(0, 5, (B,), generator=gen)
    contact = U(B, 4) < 0.7
    trot = torch.tensor([[True, False, False, True], [False, True, True, False]])
    contact[pattern == 1] = trot[torch.randint(0, 2, (int((pattern == 1).sum()),), generator=gen)]
    contact[pattern == 2] = True
    contact[::97] = False  # flight

    lo = torch.tensor([-30.0, -30.0, -10.0, -20.0, -20.0, -20.0], dtype=D64)
    hi = torch.tensor([30.0, 30.0, 40.0, 20.0, 20.0, 20.0], dtype=D64)
    acc = lo + (hi - lo) * U(B, 6)
    acc[: B // 4] *= 0.2

    frac = 0.35 + 0.65 * U(B, 12)
    bias = (U(B, 12) - 0.5) * torch.tensor([6.0, 6.0, 12.0], dtype=D64).repeat(4)
    upper = TORQUE_MAX * frac - bias
    lower = -TORQUE_MAX * frac.flip(-1) - bias
    tau_min_force = torch.einsum("blij,j->bli", blocks, torch.tensor([0.0, 0.0, F_MIN], dtype=D64)).reshape(B, 12)
    upper = torch.maximum(upper, tau_min_force + 1.0)
    lower = torch.minimum(lower, tau_min_force - 1.0)
    return dict(foot_pos_rel=feet, contact=contact, desired_acc=acc, inertia_world=inertia,
                torque_map_blocks=blocks, torque_lower=lower, torque_upper=upper)


def block_diagonal(blocks: torch.Tensor) -> torch.Tensor:
    """[B,4,3,3] per-leg blocks -> the [B,12,12] torque_map of build_centroidal_qp."""
    out = torch.zeros(blocks.shape[0], 12, 12, dtype=blocks.dtype)
    for leg in range(4):
        out[:, 3 * leg:3 * leg + 3, 3 * leg:3 * leg + 3] = blocks[:, leg]
    return out


def build(inst: dict, torque: bool = True, **overrides) -> tuple[torch.Tensor, ...]:
    """build_centroidal_qp of an instance set, with the constants of this file."""
    kw = dict(mass=MASS, mu=MU, f_min=F_MIN, f_max=torch.tensor(F_MAX, dtype=D64), weights=WEIGHTS, reg=REG)
    kw.update(overrides)
    if torque:
        kw.update(torque_map=block_diagonal(inst["torque_map_blocks"]), torque_lower=inst["torque_lower"],
                  torque_upper=inst["torque_upper"])
    return build_centroidal_qp(inst["foot_pos_rel"], inst["contact"], inst["desired_acc"],
                               inertia_world=inst["inertia_world"], **kw)


def kernel_solve(inst: dict, torque: bool = True, **overrides) -> FusedStanceQP:
    kw = dict(mass=MASS, mu=MU, f_min=F_MIN, f_max=F_MAX, weights=WEIGHTS, reg=REG)
    kw.update(overrides)
    B = inst["contact"].shape[0]
    qp = FusedStanceQP(B, "cpu", **kw)
    f32 = {k: v.float() if v.is_floating_point() else v for k, v in inst.items()}
    if not torque:
        f32["torque_map_blocks"] = f32["torque_lower"] = f32["torque_upper"] = None
    qp.solve(f32["foot_pos_rel"], f32["contact"], f32["desired_acc"], f32["inertia_world"],
             f32["torque_map_blocks"], f32["torque_lower"], f32["torque_upper"])
    return qp
