"""Stance-force QP: solver accuracy on random Go2 instances (vs proxsuite), physics of the solution,
and the PD law."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from proxsuite_oracle import proxsuite_solve
from qp_instances import D64, NOMINAL_FEET, SRB_INERTIA, SRB_MASS, centroidal_instances

from locojump.controllers.centroidal_qp import (
    ROWS_PER_LEG,
    CentroidalQPController,
    CentroidalQPParams,
    PDGains,
    StanceProblem,
    build_centroidal_qp,
    desired_acceleration,
    solve_centroidal_qp,
    wrench_matrix,
)
from locojump.controllers.qp_solver import QPStatus, kkt_residual, solve_qp
from locojump.controllers.rotations import rotation_error, rpy_to_matrix

MASS, INERTIA = SRB_MASS, SRB_INERTIA


@pytest.fixture(scope="module")
def centroidal():
    inst = centroidal_instances(1200, seed=0)
    qp = build_centroidal_qp(**inst)
    return inst, qp


def test_float64_matches_proxsuite_and_kkt(centroidal):
    inst, (H, g, C, l, u) = centroidal
    res = solve_qp(H, g, C, l, u)
    assert (res.status == QPStatus.SOLVED).all()
    kkt = kkt_residual(H, g, C, l, u, res.x, res.y)
    assert kkt.max() <= 1e-6

    # the instances exercise the constraints
    B = g.shape[0]
    Cx = torch.einsum("bij,bj->bi", C, res.x).view(B, 4, ROWS_PER_LEG)
    lv, uv = l.view(B, 4, ROWS_PER_LEG), u.view(B, 4, ROWS_PER_LEG)
    stance = inst["problem"].contact
    fric = (((Cx[..., :4] - uv[..., :4]).abs() < 1e-6) | ((Cx[..., :4] - lv[..., :4]).abs() < 1e-6)).any(-1)
    at_max = (Cx[..., 4] - uv[..., 4]).abs() < 1e-6
    at_min = (Cx[..., 4] - lv[..., 4]).abs() < 1e-6
    assert ((fric & stance).any(-1)).float().mean() > 0.3
    assert ((at_max & stance).any(-1)).float().mean() > 0.2
    assert ((at_min & stance).any(-1)).float().mean() > 0.1
    assert ((~stance).any(-1)).float().mean() > 0.5

    xs, solved = proxsuite_solve(H, g, C, l, u, cost_scale=1.0 / (MASS * 9.81) ** 2)
    assert solved.mean() > 0.8  # compare only where proxsuite reports success
    x = res.x.numpy()
    err = np.abs(x - xs).max(1) / np.maximum(1.0, np.abs(xs).max(1))
    assert err[solved].max() <= 1e-4


def test_float32_kkt(centroidal):
    _, (H, g, C, l, u) = centroidal
    res = solve_qp(H.float(), g.float(), C.float(), l.float(), u.float())
    assert res.x.dtype == torch.float32
    kkt = kkt_residual(H, g, C, l, u, res.x.double(), res.y.double())
    assert kkt.max() <= 1e-4
    assert (res.status == QPStatus.SOLVED).float().mean() >= 0.99


def test_solution_physics(centroidal):
    inst, _ = centroidal
    sol = solve_centroidal_qp(**inst)
    forces = sol.forces
    assert (sol.status == QPStatus.SOLVED).all()
    stance = inst["problem"].contact
    assert (forces[~stance] == 0.0).all()  # swing legs: exactly zero
    f = forces[stance]
    fz = f[:, 2]
    assert (fz >= 10.0 - 1e-6).all()
    assert (fz <= inst["params"].f_max[stance] + 1e-6).all()
    assert (f[:, 0].abs() <= 0.6 * fz + 1e-6).all() and (f[:, 1].abs() <= 0.6 * fz + 1e-6).all()


def test_modest_acceleration_is_tracked_exactly():
    """Four feet down and a desired acceleration well inside the cone: the optimum realises the
    wrench A f = b exactly (up to the tiny reg bias), and it is the minimum-norm such f."""
    B = 64
    gen = torch.Generator().manual_seed(5)
    feet = NOMINAL_FEET + 0.02 * (torch.rand(B, 4, 3, generator=gen, dtype=D64) - 0.5)
    acc = torch.cat([0.5 * (torch.rand(B, 3, generator=gen, dtype=D64) - 0.5),
                     1.0 * (torch.rand(B, 3, generator=gen, dtype=D64) - 0.5)], dim=-1)
    contact = torch.ones(B, 4, dtype=torch.bool)
    I_w = INERTIA.expand(B, 3, 3)
    params = CentroidalQPParams(mass=MASS, f_max=200.0, reg=1e-8)
    sol = solve_centroidal_qp(StanceProblem(feet, contact, acc, I_w), params)
    forces = sol.forces
    assert (sol.status == QPStatus.SOLVED).all()
    A = wrench_matrix(feet)
    b = torch.cat([MASS * (acc[:, :3] + torch.tensor([0.0, 0.0, 9.81], dtype=D64)),
                   torch.einsum("bij,bj->bi", I_w, acc[:, 3:])], dim=-1)
    wrench = torch.einsum("bij,bj->bi", A, forces.reshape(B, 12))
    torch.testing.assert_close(wrench, b, atol=1e-4, rtol=0)
    # closed form: min-norm solution of A f = b (weights do not matter when A f = b is attainable)
    f_ls = torch.linalg.lstsq(A, b.unsqueeze(-1), driver="gelsd").solution.squeeze(-1)
    torch.testing.assert_close(forces.reshape(B, 12), f_ls, atol=1e-3, rtol=0)
    # total vertical force carries the weight plus m a_z
    torch.testing.assert_close(forces[..., 2].sum(-1), MASS * (acc[:, 2] + 9.81), atol=1e-4, rtol=0)


def test_flight_phase_and_swing_rows_are_well_posed():
    inst = centroidal_instances(8, seed=1)
    inst["problem"].contact[:] = False
    inst["problem"].contact[4:, 0] = True
    H, g, C, l, u = build_centroidal_qp(**inst)
    eq = (l == u)
    # swing legs: three equality rows (f_x, f_y, f_z = 0) and two free zero rows per leg
    assert eq.view(8, 4, ROWS_PER_LEG).sum(-1)[:4].eq(3).all()
    sol = solve_centroidal_qp(**inst)
    forces = sol.forces
    assert (sol.status == QPStatus.SOLVED).all()
    assert (forces[:4] == 0).all()
    assert (forces[4:, 1:] == 0).all() and (forces[4:, 0, 2] >= 10.0 - 1e-6).all()


def test_desired_acceleration_gains_and_clips():
    z = torch.zeros(3, 3, dtype=D64)
    eye = torch.eye(3, dtype=D64).expand(3, 3, 3)
    com_vel = torch.tensor([[0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=D64)
    ref_vel = torch.tensor([[0.3, 0.0, 0.0], [5.0, -5.0, -5.0], [0.0, 0.0, 0.0]], dtype=D64)
    ref_acc = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=D64)
    ref_pos = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=D64)
    ref_rpy = torch.tensor([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0], [0.0, 2.0, 0.0]], dtype=D64)
    ref_w = torch.tensor([[0.0, 0.2, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=D64)
    a = desired_acceleration(z, com_vel, eye, z, ref_pos, ref_vel, ref_acc, ref_rpy, ref_w)
    # row 0: kp_pos = 0 by default, kd_vel 10 on a 0.2 m/s error, feed-forward 1 on z
    torch.testing.assert_close(a[0, :3], torch.tensor([2.0, 0.0, 1.0], dtype=D64))
    # kp_rot 50 on a 0.1 rad yaw error, kd_rot 10 on 0.2 rad/s pitch rate
    torch.testing.assert_close(a[0, 3:], torch.tensor([0.0, 2.0, 5.0], dtype=D64))
    # row 1: clipped to [-30, 30] x [-30, 30] x [-10, 30]
    torch.testing.assert_close(a[1, :3], torch.tensor([30.0, -30.0, -10.0], dtype=D64))
    # row 2: 50 * 2 rad = 100 -> clipped to 20
    torch.testing.assert_close(a[2, 3:], torch.tensor([0.0, 20.0, 0.0], dtype=D64))
    gains = PDGains(kp_pos=7.0, lin_acc_max=(1.5, 30.0, 30.0), ang_acc_max=(100.0, 100.0, 100.0))
    a = desired_acceleration(z, com_vel, eye, z, ref_pos, ref_vel, ref_acc, ref_rpy, ref_w, gains=gains)
    torch.testing.assert_close(a[0, :3], torch.tensor([1.5, 0.0, 1.0], dtype=D64))
    torch.testing.assert_close(a[2, 3:], torch.tensor([0.0, 100.0, 0.0], dtype=D64))


def test_a_feed_forward_acceleration_residual_is_what_the_position_and_rate_residuals_already_give():
    """Why go2_locojump has no separate Δa residual (README, issue 13): in the PD law a reference moved by Δp
    (linear) or Δω (angular) changes the desired acceleration by exactly kp_pos Δp and kd_rot Δω, the same
    as a feed-forward Δa of that size, at any state, with the Go2 controller's gains. The clips are opened
    here: they act on the sum, the same in both, so what is compared is the law they act on."""
    from locojump.controllers.locojump_controller import ControllerConfig

    cfg = ControllerConfig()
    wide = (1e6, 1e6, 1e6)
    gains = PDGains(kp_pos=torch.tensor(cfg.kp_pos, dtype=D64), kd_vel=torch.tensor(cfg.kd_vel, dtype=D64),
                    kp_rot=torch.tensor(cfg.kp_rot, dtype=D64), kd_rot=torch.tensor(cfg.kd_rot, dtype=D64),
                    lin_acc_min=tuple(-v for v in wide), lin_acc_max=wide, ang_acc_max=wide)
    gen = torch.Generator().manual_seed(4)

    def draw(scale):
        return scale * (2 * torch.rand(256, 3, generator=gen, dtype=D64) - 1)

    com_pos, com_vel, rpy, omega = draw(0.02), draw(0.1), draw(0.1), draw(0.3)
    ref_pos, ref_vel, ref_acc, ref_rpy, ref_omega = draw(0.02), draw(0.1), draw(1.0), draw(0.1), draw(0.3)
    d_pos, d_omega = draw(0.05), draw(0.5)       # the residual's clip: delta_pos 5 cm, delta_omega 0.5 rad/s
    state = (com_pos, com_vel, rpy_to_matrix(rpy), omega)
    moved = desired_acceleration(*state, ref_pos + d_pos, ref_vel, ref_acc, ref_rpy, ref_omega + d_omega,
                                 gains=gains)
    feed_forward = desired_acceleration(*state, ref_pos, ref_vel, ref_acc + gains.kp_pos * d_pos, ref_rpy,
                                        ref_omega, ref_ang_acc=gains.kd_rot * d_omega, gains=gains)
    torch.testing.assert_close(moved, feed_forward, atol=1e-12, rtol=0)
    unmoved = desired_acceleration(*state, ref_pos, ref_vel, ref_acc, ref_rpy, ref_omega, gains=gains)
    assert (moved - unmoved).abs().max() > 1.0    # the residuals did move it


def test_rotation_error_is_world_frame_log():
    gen = torch.Generator().manual_seed(2)
    e = torch.randn(500, 3, generator=gen, dtype=D64)
    e = e / e.norm(dim=-1, keepdim=True) * torch.rand(500, 1, generator=gen, dtype=D64) * 3.14
    e[:5] *= 1e-9
    x, y, zc = e.unbind(-1)
    o = torch.zeros_like(x)
    K = torch.stack([o, -zc, y, zc, o, -x, -y, x, o], -1).view(-1, 3, 3)
    R0 = rpy_to_matrix(torch.randn(500, 3, generator=gen, dtype=D64))
    torch.testing.assert_close(rotation_error(R0, torch.matrix_exp(K) @ R0), e, atol=1e-9, rtol=0)


def test_controller_class_end_to_end():
    B = 32
    ctrl = CentroidalQPController(params=CentroidalQPParams(mass=MASS, f_max=150.0), inertia_body=INERTIA)
    feet = NOMINAL_FEET.expand(B, 4, 3)
    contact = torch.ones(B, 4, dtype=torch.bool)
    contact[::2, 1] = False
    contact[::2, 2] = False  # trot pair FL + RR
    z = torch.zeros(B, 3, dtype=D64)
    eye = torch.eye(3, dtype=D64).expand(B, 3, 3)
    acc = desired_acceleration(z, z, eye, z, z, z, z, z, z, gains=ctrl.gains)
    sol = ctrl.solve(StanceProblem(feet, contact, acc, ctrl.inertia_world(eye), z))
    forces = sol.forces
    assert (sol.status == QPStatus.SOLVED).all()
    assert torch.equal(acc, torch.zeros(B, 6, dtype=D64))
    # standing still: the vertical forces carry the weight
    torch.testing.assert_close(forces[..., 2].sum(-1), torch.full((B,), MASS * 9.81, dtype=D64), atol=1e-3,
                               rtol=0)
    assert (forces[~contact] == 0).all()
    # warm start from the previous solution gives the same answer
    forces2 = ctrl.solve(StanceProblem(feet, contact, acc, ctrl.inertia_world(eye), z), x0=forces).forces
    torch.testing.assert_close(forces2, forces, atol=1e-6, rtol=0)
