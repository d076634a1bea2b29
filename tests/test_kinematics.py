"""The analytic Go2 leg kinematics against Pinocchio and MuJoCo, IK round trips and the torque sign."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from locojump import JOINT_NAMES, LEG_NAMES
from locojump.assets import go2_description, go2_mjcf_path
from locojump.assets.go2_description import load_pinocchio_go2
from locojump.controllers.kinematics import (
    Go2LegKinematics,
    foot_jacobian_in_base,
    foot_position_in_base,
    joint_torques_from_forces,
    leg_inverse_kinematics,
)

pin = pytest.importorskip("pinocchio")

NUM_CONFIGS = 256


@pytest.fixture(scope="module")
def pinocchio_go2():
    model, data, q_stand = load_pinocchio_go2()
    joint_ids = [model.getJointId(n) for n in JOINT_NAMES]
    idx_q = np.array([model.joints[j].idx_q for j in joint_ids])
    idx_v = np.array([model.joints[j].idx_v for j in joint_ids])
    foot_ids = [model.getFrameId(f"{leg}_foot") for leg in LEG_NAMES]
    return model, data, q_stand, idx_q, idx_v, foot_ids


def random_joint_configs(n: int, seed: int) -> np.ndarray:
    """[n, 12] joint angles uniform within the URDF limits."""
    desc = go2_description()
    rng = np.random.default_rng(seed)
    return rng.uniform(desc.joint_lower, desc.joint_upper, size=(n, 12))


def pinocchio_feet_and_jacobians(pinocchio_go2, joint_configs: np.ndarray):
    """Foot positions [n,4,3] and per-leg LOCAL_WORLD_ALIGNED Jacobians [n,4,3,3], base at identity."""
    model, data, q_stand, idx_q, idx_v, foot_ids = pinocchio_go2
    positions, jacobians = [], []
    for joints in joint_configs:
        q = pin.neutral(model)  # base at the origin, identity orientation
        q[idx_q] = joints
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        positions.append([data.oMf[f].translation.copy() for f in foot_ids])
        legs = []
        for leg, frame_id in enumerate(foot_ids):
            jac = pin.getFrameJacobian(model, data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            legs.append(jac[:3, idx_v[3 * leg:3 * leg + 3]])
        jacobians.append(legs)
    return np.array(positions), np.array(jacobians)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fk_and_jacobian_match_pinocchio(pinocchio_go2, dtype):
    joints = random_joint_configs(NUM_CONFIGS, seed=0)
    pin_pos, pin_jac = pinocchio_feet_and_jacobians(pinocchio_go2, joints)
    kin = Go2LegKinematics(dtype=dtype)
    q = torch.as_tensor(joints, dtype=dtype)
    pos = kin.fk(q)
    jac = kin.jacobian(q)
    assert pos.dtype == dtype and jac.dtype == dtype
    assert pos.shape == (NUM_CONFIGS, 4, 3) and jac.shape == (NUM_CONFIGS, 4, 3, 3)
    np.testing.assert_allclose(pos.double().numpy(), pin_pos, atol=1e-5, rtol=0)
    np.testing.assert_allclose(jac.double().numpy(), pin_jac, atol=1e-5, rtol=0)
    # [B,12] and [B,4,3] inputs give the same answer
    torch.testing.assert_close(kin.fk(q.reshape(-1, 4, 3)), pos)


def test_jacobian_matches_autograd():
    """An independent check of the closed-form Jacobian, at random joint angles outside the limits too."""
    desc = go2_description()
    q = torch.empty(32, 4, 3, dtype=torch.float64).uniform_(-math.pi, math.pi)

    def fk(qq):
        return foot_position_in_base(qq, desc.hip_offsets, desc.thigh_offsets, desc.thigh_length,
                                     desc.calf_length)

    full = torch.autograd.functional.jacobian(fk, q)  # [32,4,3, 32,4,3]
    idx = torch.arange(32)
    legs = torch.arange(4)
    auto = full[idx[:, None], legs[None, :], :, idx[:, None], legs[None, :], :]  # [32,4,3,3]
    analytic = foot_jacobian_in_base(q, desc.thigh_offsets, desc.thigh_length, desc.calf_length)
    torch.testing.assert_close(analytic, auto, atol=1e-12, rtol=0)


def test_standing_pose_matches_description():
    desc = go2_description()
    kin = Go2LegKinematics(dtype=torch.float64)
    pos = kin.fk(torch.as_tensor(desc.stand_joint_pos)[None])
    np.testing.assert_allclose(pos[0].numpy(), desc.stand_foot_pos_base, atol=1e-9)


def test_fk_and_jacobian_match_mujoco():
    mujoco = pytest.importorskip("mujoco")
    path = go2_mjcf_path()
    if not path.is_file():
        pytest.skip(f"{path} is not generated yet")
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    qpos_adr = np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES])
    dof_adr = np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES])
    site_ids = [model.site(f"{leg}_foot").id for leg in LEG_NAMES]
    joints = random_joint_configs(64, seed=1)
    kin = Go2LegKinematics(dtype=torch.float64)
    pos = kin.fk(torch.as_tensor(joints)).numpy()
    jac = kin.jacobian(torch.as_tensor(joints)).numpy()
    jacp = np.zeros((3, model.nv))
    for n, q in enumerate(joints):
        data.qpos[:] = 0.0
        data.qpos[3] = 1.0  # base at the origin, identity quaternion (w, x, y, z)
        data.qpos[qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for leg, site in enumerate(site_ids):
            np.testing.assert_allclose(data.site_xpos[site], pos[n, leg], atol=1e-5, rtol=0)
            mujoco.mj_jacSite(model, data, jacp, None, site)
            np.testing.assert_allclose(jacp[:, dof_adr[3 * leg:3 * leg + 3]], jac[n, leg], atol=1e-5, rtol=0)


def foot_below_hip_axis(joints: np.ndarray) -> np.ndarray:
    """[n, 4] mask of the legs on the IK branch: the foot below its hip axis in the leg plane."""
    desc = go2_description()
    q = joints.reshape(-1, 4, 3)
    z = -desc.thigh_length * np.cos(q[..., 1]) - desc.calf_length * np.cos(q[..., 1] + q[..., 2])
    return z < -0.02


@pytest.mark.parametrize("dtype,tol_pos,tol_q", [(torch.float64, 1e-6, 1e-6), (torch.float32, 1e-5, 2e-4)])
def test_ik_round_trips(dtype, tol_pos, tol_q):
    kin = Go2LegKinematics(dtype=dtype)
    joints = random_joint_configs(4 * NUM_CONFIGS, seed=2)
    q = torch.as_tensor(joints, dtype=dtype).reshape(-1, 4, 3)
    # fk(ik(p)) == p for every point the legs reach within their joint limits
    feet = kin.fk(q)
    solved = kin.ik(feet)
    assert solved.dtype == dtype and torch.isfinite(solved).all()
    torch.testing.assert_close(kin.fk(solved), feet, atol=tol_pos, rtol=0)
    # ik(fk(q)) == q on the branch the IK picks (knee backward, which all Go2 calf angles are, foot below
    # the hip axis); the knee of branch samples stays inside the calf range
    branch = torch.as_tensor(foot_below_hip_axis(joints))
    assert branch.sum() > NUM_CONFIGS
    assert (solved[..., 2] <= 0).all()
    torch.testing.assert_close(solved[branch], q[branch], atol=tol_q, rtol=0)


def test_ik_projects_unreachable_targets_onto_the_shell():
    desc = go2_description()
    kin = Go2LegKinematics(dtype=torch.float64)
    hip = kin.hip_offsets
    rho_max = math.sqrt(desc.thigh_length**2 + desc.calf_length**2
                        + 2 * desc.thigh_length * desc.calf_length * math.cos(desc.joint_upper[2]))
    rho_min = math.sqrt(desc.thigh_length**2 + desc.calf_length**2
                        + 2 * desc.thigh_length * desc.calf_length * math.cos(desc.joint_lower[2]))
    targets = torch.stack([
        hip + torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64),     # far below
        hip + torch.tensor([0.3, 0.1, -0.6], dtype=torch.float64),     # far ahead and below
        hip + kin.thigh_offsets + torch.tensor([0.01, 0.0, -0.02], dtype=torch.float64),  # at the thigh
    ])
    solved = kin.ik(targets)
    assert torch.isfinite(solved).all()
    reached = kin.fk(solved)
    # the thigh joint of the solved hip angle; foot - thigh joint must point along target - thigh joint
    q0 = solved[..., 0]
    ty = kin.thigh_offsets[:, 1]
    thigh_joint = hip + torch.stack([torch.zeros_like(q0), ty * torch.cos(q0), ty * torch.sin(q0)], dim=-1)
    to_target = targets - thigh_joint
    to_reached = reached - thigh_joint
    cross = torch.linalg.cross(to_target, to_reached)
    torch.testing.assert_close(cross, torch.zeros_like(cross), atol=1e-9, rtol=0)
    assert ((to_target * to_reached).sum(-1) > 0).all()
    dist = to_reached.norm(dim=-1)
    torch.testing.assert_close(dist[:2], torch.full_like(dist[:2], rho_max), atol=1e-9, rtol=0)
    torch.testing.assert_close(dist[2], torch.full_like(dist[2], rho_min), atol=1e-9, rtol=0)
    knee = solved[..., 2]
    assert ((knee >= kin.joint_lower[:, 2] - 1e-12) & (knee <= kin.joint_upper[:, 2])).all()


def test_ik_never_returns_nan():
    desc = go2_description()
    generator = torch.Generator().manual_seed(3)
    targets = (torch.rand(512, 4, 3, generator=generator, dtype=torch.float64) - 0.5) * 3.0
    degenerate = torch.as_tensor(desc.hip_offsets + desc.thigh_offsets)[None].expand(2, 4, 3).clone()
    degenerate[1] = torch.as_tensor(desc.hip_offsets)  # exactly on the hip axis
    for dtype in (torch.float32, torch.float64):
        for points in (targets, degenerate):
            q = leg_inverse_kinematics(points.to(dtype), desc.hip_offsets, desc.thigh_offsets,
                                       desc.thigh_length, desc.calf_length)
            assert torch.isfinite(q).all()


def test_torques_match_pinocchio_rnea_with_external_foot_forces(pinocchio_go2):
    """tau = -J^T R^T f equals the joint torques RNEA needs to hold the external forces f on the feet."""
    model, data, q_stand, idx_q, idx_v, foot_ids = pinocchio_go2
    model = model.copy()
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    rng = np.random.default_rng(4)
    kin = Go2LegKinematics(dtype=torch.float64)
    for trial in range(8):
        q = q_stand.copy()
        if trial > 0:
            q[idx_q] = random_joint_configs(1, seed=10 + trial)[0]
            q[3:7] = pin.Quaternion(pin.exp3(rng.normal(scale=0.5, size=3))).coeffs()  # (x, y, z, w)
        forces_world = rng.normal(size=(4, 3)) * np.array([20.0, 20.0, 60.0]) + np.array([0.0, 0.0, 40.0])
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        for leg, frame_id in enumerate(foot_ids):
            frame = model.frames[frame_id]
            rot = data.oMi[frame.parentJoint].rotation
            linear_local = rot.T @ forces_world[leg]
            angular_local = np.cross(frame.placement.translation, linear_local)
            fext[frame.parentJoint] = pin.Force(linear_local, angular_local)
        tau_pin = pin.rnea(model, data, q, np.zeros(model.nv), np.zeros(model.nv), fext)[idx_v]
        base_rotation = torch.as_tensor(data.oMi[1].rotation)[None]
        tau = kin.joint_torques_from_forces(torch.as_tensor(q[idx_q])[None],
                                            torch.as_tensor(forces_world)[None], base_rotation)
        np.testing.assert_allclose(tau[0].numpy(), tau_pin, atol=1e-9)


def test_torque_sign_for_a_standing_pose():
    """Upward ground forces on a standing Go2 need torques that push the feet down (-J^T f), i.e. the same
    as Pinocchio's Jacobian transpose applied to the leg's push -f, and they oppose the knee folding."""
    desc = go2_description()
    kin = Go2LegKinematics(dtype=torch.float64)
    q = torch.as_tensor(desc.stand_joint_pos)[None]
    weight = desc.mass * 9.81 / 4
    forces = torch.tensor([[0.0, 0.0, weight]] * 4, dtype=torch.float64)[None]
    jac = kin.jacobian(q)
    tau = joint_torques_from_forces(jac, forces)
    expected = torch.einsum("blji,blj->bli", jac, -forces).reshape(1, 12)
    torch.testing.assert_close(tau, expected)
    # the knee (calf) torque pushes the calf angle up (less folded) against the weight
    assert (tau.reshape(4, 3)[:, 2] > 0).all()
    # base_rotation=None means base axes; identity rotation is the same thing
    identity = torch.eye(3, dtype=torch.float64)[None]
    torch.testing.assert_close(joint_torques_from_forces(jac, forces, identity), tau)


def test_foot_position_in_world_applies_the_base_pose():
    desc = go2_description()
    kin = Go2LegKinematics(dtype=torch.float64)
    q = torch.as_tensor(desc.stand_joint_pos)[None]
    yaw = 0.7
    rot = torch.tensor([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                        [0.0, 0.0, 1.0]], dtype=torch.float64)[None]
    base_pos = torch.tensor([[1.0, -2.0, 0.3]], dtype=torch.float64)
    world = kin.foot_position_in_world(base_pos, rot, q)
    expected = base_pos[:, None] + (rot[0] @ torch.as_tensor(desc.stand_foot_pos_base).T).T[None]
    torch.testing.assert_close(world, expected)
