"""MuJoCo Warp simulator on the CPU: shared views, stepping, resets, terrain and overflow."""

import warnings

import pytest
import torch

from locojump.envs.sim import ContactOverflowError, Go2Sim, SimConfig
from locojump.envs.stand_demo import run_stand
from locojump.errors import LocoJumpError


@pytest.fixture(scope="module")
def sim():
    return Go2Sim(SimConfig(num_envs=4, device="cpu"))


def test_views_share_warp_memory(sim):
    import warp as wp

    assert sim.qpos.data_ptr() == wp.to_torch(sim.d.qpos).data_ptr()
    before = sim.d.qpos.numpy()[1, 2]
    sim.qpos[1, 2] += 0.01
    assert sim.d.qpos.numpy()[1, 2] == pytest.approx(before + 0.01)
    sim.qpos[1, 2] -= 0.01
    assert sim.geom_friction.shape[0] == 4  # per-world model field


def test_step_advances_and_falls_under_gravity(sim):
    sim.reset_worlds(torch.arange(4))
    lifted = sim.stand_qpos.expand(4, -1).clone()
    lifted[:, 2] += 0.5
    sim.reset_worlds(torch.arange(4), qpos=lifted)
    t0 = sim.time.clone()
    sim.step(5)
    assert torch.allclose(sim.time - t0, torch.full_like(t0, 5 * sim.dt))
    # 10 ms of free fall from rest, no contact yet: z drops by g t^2 / 2 (implicit integration, 1 %).
    drop = 0.5 + sim.stand_qpos[2] - sim.base_pos[:, 2]
    assert torch.allclose(drop, torch.full_like(drop, 0.5 * 9.81 * (5 * sim.dt) ** 2), rtol=0.25)
    assert (sim.foot_contact_force == 0).all()


def test_reset_subset_only_touches_those_worlds(sim):
    """The other worlds keep their state and also what the controller and the env read of them: after a
    step, sensors, site and body positions, subtree COMs and bias forces belong to the state before the
    step (as MuJoCo's mj_step leaves them), and the reset's forward, which has no world mask, must not
    move them on to the state after it (it did: one env's reset changed every env's next control step)."""
    sim.reset_worlds(torch.arange(4))
    sim.step(10)                                     # mid-fall onto the floor: feet in contact, moving
    other = sim.qpos[[0, 2]].clone()
    derived = {name: getattr(sim, name)[[0, 2]].clone()
               for name in ("sensordata", "site_xpos", "xpos", "subtree_com", "qfrc_bias")}
    assert (derived["sensordata"] > 0).any()         # the touch sensors have something to lose
    moved = sim.stand_qpos.expand(2, -1).clone()
    moved[:, 0] = 1.0
    sim.reset_worlds(torch.tensor([1, 3]), qpos=moved)
    assert torch.equal(sim.qpos[[0, 2]], other)
    for name, value in derived.items():
        assert torch.equal(getattr(sim, name)[[0, 2]], value), name
    assert torch.allclose(sim.foot_pos[[1, 3], :, 0] - sim.foot_pos[[0, 2], :, 0], torch.ones(2, 4), atol=0.05)
    assert torch.allclose(sim.base_pos[[1, 3], 0], torch.ones(2))
    with pytest.raises(ValueError, match="reset states must be"):
        sim.reset_worlds(torch.tensor([0]), qpos=torch.zeros(1, 5))


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(
    not torch.cuda.is_available(), reason="needs a CUDA device"))])
def test_graph_forward_of_a_reset_equals_the_eager_forward(device):
    """A reset's forward replays a captured graph (use_graph) and computes exactly what MuJoCo Warp's eager
    forward does: kinematics, contacts with their forces (the touch sensors need the constraint solve) and
    the bias forces, mid-fall with feet on the floor; and it moves no state."""
    sims = {g: Go2Sim(SimConfig(num_envs=3, device=device, use_graph=g)) for g in (True, False)}
    moved = None
    for s in sims.values():
        s.reset_worlds(torch.arange(3))
        s.step(12)                                   # landing: contacts, forces, motion
        moved = s.stand_qpos.expand(2, -1).clone()
        moved[:, 2] -= torch.tensor([0.01, 0.02], device=moved.device)   # pressed into the floor: contact forces
        moved[:, 7] += 0.1
        s.reset_worlds(torch.tensor([0, 2]), qpos=moved, qvel=torch.full((2, 18), 0.1, device=moved.device))
    graph, eager = sims[True], sims[False]
    assert graph._forward_graph is not None and eager._forward_graph is None
    assert (graph.foot_contact_force[[0, 2]] > 1.0).any()
    for name in ("qpos", "qvel", "sensordata", "site_xpos", "xpos", "subtree_com", "qfrc_bias"):
        if device == "cpu":
            assert torch.equal(getattr(graph, name), getattr(eager, name)), name
        else:
            # Two CUDA sims do not step bit-identically: MuJoCo Warp's contacts gather through atomics, whose
            # order varies run to run (an H200, session 16: the twelve steps before the reset left the qpos
            # of the two sims unequal). The forward itself is checked to float32 round-off there.
            torch.testing.assert_close(getattr(graph, name), getattr(eager, name), rtol=1e-4, atol=1e-4,
                                       msg=lambda m, n=name: f"{n}: {m}")
    qpos = graph.qpos.clone()
    graph.forward()
    assert torch.equal(graph.qpos, qpos)


def test_terrain_boxes_and_floor_height_act_per_world(sim):
    """The unactuated Go2 settles on whatever is under it: a box top at 0 (worlds 0, 3), a 10 cm step
    (world 2), or, with no box, the lowered floor 0.5 m down (world 1). The robot is dropped from 0.15 m
    above each surface and simulated until it rests, so the heights tell the surfaces apart."""
    centers = torch.zeros(4, 1, 3)
    half = torch.tensor([1.0, 1.0, 0.05]).expand(4, 1, 3).clone()
    centers[:, 0, 2] = -0.05           # top at z = 0
    centers[2, 0, 2] = 0.10 - 0.05     # world 2: a 10 cm step under the robot
    valid = torch.ones(4, 1, dtype=torch.bool)
    valid[1] = False                   # world 1: no box, only the floor
    sim.set_terrain(centers, half, valid, floor_height=-0.5)
    surface = torch.tensor([0.0, -0.5, 0.10, 0.0])
    start = sim.stand_qpos.expand(4, -1).clone()
    start[:, 2] += surface + 0.15
    sim.reset_worlds(torch.arange(4), qpos=start)
    for _ in range(600):
        sim.step(1)
    feet_z = sim.foot_pos[..., 2]
    radius = 0.022
    assert torch.allclose(feet_z, (surface + radius).unsqueeze(1).expand(4, 4), atol=0.005)
    rest = sim.base_pos[:, 2] - surface
    assert torch.allclose(rest, rest[0].expand(4), atol=0.005)   # the same pose on every surface
    sim.set_terrain(centers, half, torch.zeros(4, 1, dtype=torch.bool), floor_height=0.0)


def test_standing_demo_holds_com_height_for_ten_seconds():
    result = run_stand(num_envs=4, seconds=10.0, device="cpu")
    assert result["max_com_height_error"] < 0.01
    assert result["overflow_worlds"] == 0


def test_contact_overflow_is_reported(tmp_path):
    small = Go2Sim(SimConfig(num_envs=2, device="cpu", nconmax=1, njmax=8, overflow="raise"))
    with pytest.raises(ContactOverflowError, match="overflow"):
        for _ in range(30):  # the SRDF pose starts the feet 0.6 mm up: contacts come after ~6 steps
            small.step(1)
    small.cfg.overflow = "warn"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        small.step(1)
    assert any("worlds" in str(w.message) for w in caught)
    assert small.overflow_count > 0


def test_bad_input_errors(tmp_path):
    with pytest.raises(LocoJumpError, match="not found"):
        Go2Sim(SimConfig(num_envs=1, device="cpu", model_path=str(tmp_path / "missing.xml")))
    if not torch.cuda.is_available():
        with pytest.raises(LocoJumpError, match="no CUDA GPU"):
            Go2Sim(SimConfig(num_envs=1, device="cuda"))
    with pytest.raises(ValueError, match="num_envs"):
        Go2Sim(SimConfig(num_envs=0, device="cpu"))


def test_payload_matches_mujoco_c_with_the_same_mass():
    """Per-world trunk payloads: gravity (RNE) and the whole-robot COM equal those of MuJoCo C on a model
    whose trunk mass and COM were edited the same way (mj_setConst recomputing what depends on them)."""
    import copy

    import mujoco

    sim = Go2Sim(SimConfig(num_envs=3, device="cpu"))
    mass = torch.tensor([0.0, 2.0, -1.0])
    shift = torch.tensor([[0.0, 0.0, 0.0], [0.03, -0.01, 0.02], [-0.02, 0.0, 0.0]])
    sim.set_base_payload(mass, shift)
    sim.reset_worlds(torch.arange(3))
    for w in range(3):
        m = copy.deepcopy(sim.mjm)
        b = sim.base_body_id
        m.body_mass[b] += float(mass[w])
        m.body_ipos[b] += shift[w].numpy()
        m.body_inertia[b] *= m.body_mass[b] / (m.body_mass[b] - float(mass[w]))
        d = mujoco.MjData(m)
        mujoco.mj_setConst(m, d)          # leaves d at qpos0: set the pose after it
        d.qpos[:] = sim.qpos[w].numpy()
        mujoco.mj_forward(m, d)
        assert sim.qfrc_bias[w].numpy() == pytest.approx(d.qfrc_bias, rel=1e-4, abs=1e-4)
        assert sim.subtree_com[w, b].numpy() == pytest.approx(d.subtree_com[b], abs=1e-5)
    g = 9.81
    total = float(sim.mjm.body_subtreemass[sim.base_body_id])
    assert sim.qfrc_bias[:, 2].numpy() == pytest.approx(((total + mass) * g).numpy(), rel=1e-3)
    with pytest.raises(ValueError, match="no mass"):
        sim.set_base_payload(torch.tensor([-100.0, 0.0, 0.0]), shift)


def test_motor_strength_scales_the_applied_torque():
    import warp as wp

    sim = Go2Sim(SimConfig(num_envs=2, device="cpu"))
    sim.reset_worlds(torch.arange(2))
    strength = torch.tensor([[1.0] * 12, [0.8] * 6 + [1.1] * 6])
    sim.set_motor_strength(strength)
    limit = torch.as_tensor(sim.mjm.actuator_ctrlrange[:, 1], dtype=torch.float32)
    command = torch.linspace(-1.5, 1.5, 12) * limit          # some beyond the torque limits
    sim.ctrl[:] = command
    sim.step(1)
    applied = wp.to_torch(sim.d.qfrc_actuator)[:, 6:]
    expected = strength * torch.clamp(command, -limit, limit)
    assert torch.allclose(applied, expected, rtol=1e-5, atol=1e-4)
