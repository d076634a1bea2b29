"""The generated Go2 MJCF against Pinocchio loading the same URDF."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from locojump import JOINT_NAMES, LEG_NAMES
from locojump.assets import go2_description, go2_mjcf_path
from locojump.assets.go2 import main as generator_main
from locojump.assets.go2_description import load_pinocchio_go2


@pytest.fixture(scope="module")
def stand(go2_mjcf):
    data = mujoco.MjData(go2_mjcf)
    mujoco.mj_resetDataKeyframe(go2_mjcf, data, mujoco.mj_name2id(go2_mjcf, mujoco.mjtObj.mjOBJ_KEY, "stand"))
    mujoco.mj_forward(go2_mjcf, data)
    return go2_mjcf, data


def mujoco_com_inertia(model, data):
    """Composite inertia of all bodies about the whole-body COM, world axes."""
    com = data.subtree_com[1]
    total = np.zeros((3, 3))
    for b in range(1, model.nbody):
        r_mat = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - com
        m = model.body_mass[b]
        total += r_mat @ np.diag(model.body_inertia[b]) @ r_mat.T + m * (r @ r * np.eye(3) - np.outer(r, r))
    return total


def test_total_mass_matches_pinocchio(go2_mjcf):
    model, _, _ = load_pinocchio_go2()
    assert abs(go2_mjcf.body_subtreemass[1] - sum(i.mass for i in model.inertias)) < 1e-3
    assert abs(go2_mjcf.body_subtreemass[1] - 16.085) < 1e-3


def test_composite_inertia_at_stand_matches_ccrba(stand):
    mjm, mjd = stand
    model, data, q = load_pinocchio_go2()
    pin.ccrba(model, data, q, np.zeros(model.nv))
    ref = data.Ig.inertia
    ours = mujoco_com_inertia(mjm, mjd)
    # 1 % of each diagonal entry, and the off-diagonal Ixz (the only sizeable one) to 1 % of Ixx.
    np.testing.assert_allclose(np.diag(ours), np.diag(ref), rtol=1e-2)
    assert abs(ours[0, 2] - ref[0, 2]) < 1e-2 * ref[0, 0]
    np.testing.assert_allclose(data.com[0], mjd.subtree_com[1], atol=1e-6)


def test_foot_positions_at_stand_match_pinocchio(stand):
    mjm, mjd = stand
    model, data, q = load_pinocchio_go2()
    pin.framesForwardKinematics(model, data, q)
    for leg in LEG_NAMES:
        ref = data.oMf[model.getFrameId(f"{leg}_foot")].translation
        ours = mjd.site(f"{leg}_foot").xpos
        assert np.abs(ours - ref).max() < 1e-3, leg


def test_joints_actuators_and_keyframe(go2_mjcf):
    desc = go2_description()
    m = go2_mjcf
    assert m.opt.timestep == 0.002
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for i, name in enumerate(JOINT_NAMES):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        np.testing.assert_allclose(m.jnt_range[j], [desc.joint_lower[i], desc.joint_upper[i]], atol=1e-6)
        assert m.actuator_trnid[i, 0] == j, "actuators must follow FL FR RL RR x hip thigh calf"
        np.testing.assert_allclose(m.actuator_ctrlrange[i], [-desc.torque_limits[i], desc.torque_limits[i]])
        assert m.dof_armature[m.jnt_dofadr[j]] > 0
    np.testing.assert_allclose(m.actuator_ctrlrange[:3, 1], [23.7, 23.7, 45.43])
    key = m.key("stand")
    np.testing.assert_allclose(key.qpos[2], 0.335)
    np.testing.assert_allclose(key.qpos[7:10], [0.068, 0.785, -1.44])
    np.testing.assert_allclose(key.qpos[10:13], [-0.068, 0.785, -1.44])


def test_collision_is_primitives_that_touch_ground_not_each_other(go2_mjcf):
    m = go2_mjcf
    robot = np.flatnonzero(m.geom_contype == 2)
    ground = np.flatnonzero(m.geom_contype == 1)
    assert len(robot) == 1 + 4 * 3  # base box, thigh and calf capsules, foot spheres
    assert not np.isin(m.geom_type[robot], [mujoco.mjtGeom.mjGEOM_MESH]).any()
    for a in robot:
        for b in robot:
            assert not (m.geom_contype[a] & m.geom_conaffinity[b])
        for g in ground:
            assert m.geom_contype[a] & m.geom_conaffinity[g] or m.geom_contype[g] & m.geom_conaffinity[a]
    for leg in LEG_NAMES:
        foot = m.geom(f"{leg}_foot")
        assert foot.type == mujoco.mjtGeom.mjGEOM_SPHERE and foot.size[0] == pytest.approx(0.022)
        assert foot.condim == 3


def test_standing_keyframe_rests_on_the_feet(stand):
    mjm, mjd = stand
    lowest = min(mjd.site(f"{leg}_foot").xpos[2] for leg in LEG_NAMES) - 0.022
    assert 0 <= lowest < 1e-3  # SRDF pose: feet just above the floor


def test_committed_model_is_what_the_generator_writes():
    assert go2_mjcf_path().is_file()
    generator_main(["--check"])
