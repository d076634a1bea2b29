"""`go2_locojump` env on the CPU: config, observation layout, rewards, residual = 0 is the controller,
resets, time-outs. Two envs and a handful of steps: one controller step costs tens of ms here.
(Over 400 lines: every test shares one module-scoped env, whose set-up costs more than most tests.)"""

import pytest
import torch
from small_configs import small_locojump_cfg

from locojump.envs.go2_locojump_config import Go2LocoJumpCfg
from locojump.envs.locojump_env import (
    NUM_ACTIONS,
    Go2LocoJumpEnv,
    build_library,
    observation_layout_of,
    tracking_config,
)
from locojump.envs.sim import SimConfig
from locojump.envs.tracking import TrackedGo2


@pytest.fixture(scope="module")
def env():
    return Go2LocoJumpEnv(small_locojump_cfg(episode_length_s=5.0), "cpu", seed=3)


def test_config_instances_are_independent_and_round_trip():
    a, b = Go2LocoJumpCfg(), Go2LocoJumpCfg()
    a.env.num_envs = 3
    a.reference.sampler.n_primitives = (1, 1)
    assert b.env.num_envs == Go2LocoJumpCfg.env.num_envs != 3           # a's edit stayed in a
    c = Go2LocoJumpCfg()
    c.update_from_dict(a.to_dict())
    assert c.to_dict() == a.to_dict() and c.reference.sampler.n_primitives == (1, 1)
    assert c.sampler_config().n_primitives == (1, 1)
    with pytest.raises(KeyError, match="no field 'bogus'"):
        c.update_from_dict({"env": {"bogus": 1}})


def test_unknown_reward_term_fails_before_building_the_sim():
    cfg = small_locojump_cfg()
    cfg.rewards.scales.not_a_term = 1.0
    with pytest.raises(ValueError, match="_reward_not_a_term"):
        Go2LocoJumpEnv(cfg, "cpu")


def test_observation_layout_and_values(env):
    obs = env.get_observations()
    layout = env.observation_layout()
    n_h = env.cfg.reference.horizon_steps
    sizes = dict(layout["policy"])
    assert sizes["horizon_states"] == 15 * n_h and sizes["horizon_contact"] == 4 * n_h
    assert sizes["last_actions"] == NUM_ACTIONS == env.num_actions
    assert obs["policy"].shape == (2, sum(sizes.values())) == (2, 50 + 19 + 19 * n_h + NUM_ACTIONS)
    assert obs["critic"].shape == (2, sum(s for _, s in layout["critic"]))
    assert layout == observation_layout_of(env.cfg)        # the checkpoint extender's layout, without an env
    assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all()
    # standing at its reference's start state, the robot's base is at standing height
    assert 0.2 < float(obs["policy"][0, 0]) < 0.45                  # base height above the ground
    assert env.reward_scales["tracking_pos"] == pytest.approx(env.cfg.rewards.scales.tracking_pos * env.dt)


def test_step_rewards_dones_extras_and_episode_length(env):
    env.reset()
    assert (env.episode_length_buf == 0).all()
    for k in range(1, 3):
        action = 0.3 * torch.randn(2, NUM_ACTIONS, generator=torch.Generator().manual_seed(k))
        obs, rew, dones, extras = env.step(action)
        assert rew.shape == (2,) and torch.isfinite(rew).all()
        assert dones.shape == (2,) and dones.dtype == torch.bool and not dones.any()
        assert extras["time_outs"].shape == (2,) and not extras["time_outs"].any()
        assert torch.equal(env.episode_length_buf, torch.full((2,), k))
    assert torch.isfinite(obs["policy"]).all()
    metrics = {"Metrics/position_error", "Metrics/velocity_error", "Metrics/orientation_error"}
    assert metrics <= extras["log"].keys()
    assert float(extras["log"]["Metrics/residual_norm"]) > 0


def test_reset_of_a_subset_leaves_the_others(env):
    env.reset()
    env.step(torch.zeros(2, NUM_ACTIONS))
    qpos0, length0 = env.sim.qpos[0].clone(), env.episode_length_buf[0].item()
    env.last_actions[:] = 1.0
    env.reset_idx(torch.tensor([1]))
    assert torch.equal(env.sim.qpos[0], qpos0) and env.episode_length_buf[0] == length0 == 1
    assert env.episode_length_buf[1] == 0
    assert (env.last_actions[1] == 0).all() and (env.last_actions[0] == 1).all()


def test_time_out_is_flagged_and_resets(env):
    env.reset()
    env.episode_log.clear()
    env.episode_length_buf[:] = env.max_episode_length - 1
    env.episode_length_buf[1] = 0
    _, _, dones, extras = env.step(torch.zeros(2, NUM_ACTIONS))
    assert extras["time_outs"].tolist() == [True, False] and dones.tolist() == [True, False]
    assert env.episode_length_buf.tolist() == [0, 1]                 # env 0 started a new episode
    episodes = extras["episode_log"].pop_means()                     # the one ended episode, env 0's
    assert episodes["Episode_Termination/time_out"] == 1.0
    assert episodes["Episode_Termination/fall"] == 0.0
    # statistics count the steps really taken, not the (rsl-rl randomised) time-out counter
    assert episodes["Episode/length_s"] == pytest.approx(env.dt)
    assert extras["episode_log"].pop_means() == {}                   # read once, then afresh


def test_zero_residual_is_the_model_based_controller():
    """Same library, reference and start: the env with a zero action and TrackedGo2 alone agree exactly."""
    cfg = small_locojump_cfg()
    cfg.for_evaluation()          # no randomisation: the env's robots are the nominal model
    library = build_library(cfg, cfg.reference.library_size_cpu, "cpu")
    env = Go2LocoJumpEnv(cfg, "cpu", library=library)
    world = TrackedGo2(library, SimConfig(num_envs=2, device="cpu", overflow=cfg.env.overflow), None,
                       tracking_config(cfg))
    world.tracker.ref.copy_(env.tracker.ref)
    world.reset(new_reference=False)
    assert torch.equal(world.sim.qpos, env.sim.qpos)
    for _ in range(2):
        env.step(torch.zeros(2, NUM_ACTIONS))
        for _ in range(env.decimation):
            world.physics_step()
        assert torch.equal(world.sim.qpos, env.sim.qpos) and torch.equal(world.tracker.ptr, env.tracker.ptr)
    assert int(env.tracker.ptr[0]) == 2 * env.decimation
    env.step(torch.ones(2, NUM_ACTIONS))      # and the comparison sees a residual
    for _ in range(env.decimation):
        world.physics_step()
    assert not torch.allclose(world.sim.qpos, env.sim.qpos, atol=1e-5)


def test_moving_the_target_onto_the_robot_earns_nothing(env):
    """The residual that sets the refined target onto the robot, dx = x - x_ref (the exploit of a reward
    on x_ref + dx), must not raise the reward over a zero residual in the same state: tracking is paid
    against the reference itself and the residual only costs."""
    env.reset()
    env.step(torch.zeros(2, NUM_ACTIONS))
    env.sim.qpos[:, 0:3] += torch.tensor([0.03, -0.02, 0.02])   # put the robot off its reference
    env.sim.qvel[:, 0:3] += 0.2
    env._update_robot_state()
    errors = env._reference_errors()
    assert float(errors["pos"].norm(dim=-1).min()) > 0.03      # room to cheat
    cheat = torch.zeros(2, NUM_ACTIONS)
    c = env.cfg.control
    cheat[:, 0:3] = errors["pos"] / c.delta_pos
    cheat[:, 3:6] = errors["rpy"] / c.delta_rpy
    cheat[:, 6:9] = errors["lin_vel"] / c.delta_vel
    cheat[:, 9:12] = errors["ang_vel"] / c.delta_omega

    def reward_with(action: torch.Tensor) -> torch.Tensor:
        env.raw_actions = action.clone()
        env.actions = action.clamp(-c.action_clip, c.action_clip)
        env._set_residual(env.actions)
        env.last_actions = env.actions.clone()                 # no action-rate difference between the two
        return env._compute_reward()

    honest, cheating = reward_with(torch.zeros(2, NUM_ACTIONS)), reward_with(cheat)
    assert (cheating < honest).all()
    tracking = sum(env.reward_scales[k] for k in env.reward_scales if k.startswith("tracking_"))
    assert tracking > 0 and "reference_pos" not in env.reward_scales


def test_tracking_pos_sq_is_linear_in_the_squared_error_the_evaluation_averages(env):
    """max(0, 1 - e^2 / sigma) for the same e^2 as the metric's position error, alike on every axis, 0 beyond."""
    env.reset()
    env.step(torch.zeros(2, NUM_ACTIONS))
    sigma = env.tracking_sigma["pos_sq"]
    ref = env.ref_state[:, 0:3].clone()
    for offset, expected in (([0.03, 0.0, 0.0], 1 - 0.0009 / sigma), ([0.0, 0.0, 0.03], 1 - 0.0009 / sigma),
                             ([0.02, 0.02, 0.01], 1 - 0.0009 / sigma), ([0.2, 0.0, 0.0], 0.0)):
        env.com_pos = ref + torch.tensor(offset)
        env._reward_errors = env._reference_errors()
        torch.testing.assert_close(env._reward_tracking_pos_sq(), torch.full((2,), expected), rtol=0, atol=1e-5)
        env.tracking_sq_errors = env._tracking_sq_errors()
        torch.testing.assert_close(env.tracking_sq_errors["position"], torch.full((2,), sum(o * o for o in offset)),
                                   rtol=1e-5, atol=1e-7)


def test_sim_faults_reset_only_those_worlds_and_are_counted():
    """A world whose velocity turns NaN, or whose contact buffers overflow (flags as MuJoCo Warp sets
    them), ends its episode and restarts, counted under Health/; the other world steps on untouched."""
    import mujoco_warp as mjw

    cfg = small_locojump_cfg()
    cfg.reference.random_start = False          # no reference ends within these few steps
    env = Go2LocoJumpEnv(cfg, "cpu", seed=4)
    env.step(torch.zeros(2, NUM_ACTIONS))
    env.sim.qvel[0, 7] = float("nan")
    _, _, dones, extras = env.step(torch.zeros(2, NUM_ACTIONS))
    assert dones.tolist() == [True, False] and env.episode_length_buf.tolist() == [0, 2]
    assert torch.isfinite(env.sim.qvel).all()                  # the NaN world was reset
    assert float(extras["log"]["Health/nan_worlds"]) == 1.0
    assert float(extras["log"]["Health/overflow_worlds"]) == 0.0
    assert not env.fall_buf.any()                              # a fault is not the policy's fall

    env.sim.overflow[1] = int(mjw._src.types.OverflowType.NARROWPHASE)
    _, _, dones, extras = env.step(torch.zeros(2, NUM_ACTIONS))
    assert dones.tolist() == [False, True] and env.episode_length_buf.tolist() == [1, 0]
    assert float(extras["log"]["Health/overflow_worlds"]) == 1.0
    assert int(env.sim.overflow.abs().sum()) == 0              # flags cleared: counted once
    _, _, dones, _ = env.step(torch.zeros(2, NUM_ACTIONS))
    assert not dones.any()


def test_same_seed_same_library_observations_and_rewards():
    """On the CPU one seed gives the same reference library, first observations and rewards."""
    runs = []
    for _ in range(2):
        cfg = small_locojump_cfg()
        env = Go2LocoJumpEnv(cfg, "cpu", seed=11)
        obs0 = env.get_observations()["policy"].clone()
        gen = torch.Generator().manual_seed(2)
        rewards = [env.step(0.3 * torch.randn(2, NUM_ACTIONS, generator=gen))[1].clone() for _ in range(3)]
        runs.append((env.tracker.states.clone(), env.tracker.ref.clone(), obs0, torch.stack(rewards)))
    (s0, r0, o0, w0), (s1, r1, o1, w1) = runs
    assert torch.equal(s0, s1) and torch.equal(r0, r1)
    assert torch.equal(o0, o1) and torch.equal(w0, w1)


@pytest.mark.slow
def test_soak_random_policy_200k_env_steps():
    """A long run under random residuals: it never crashes, every reward stays finite, and the fault
    counters report what happened (faulty worlds are reset, not fatal)."""
    cfg = small_locojump_cfg()
    cfg.env.num_envs = 16
    env = Go2LocoJumpEnv(cfg, "cpu", seed=5)
    gen = torch.Generator().manual_seed(0)
    steps = 200_000 // cfg.env.num_envs
    resets = 0
    for _ in range(steps):
        _, reward, dones, extras = env.step(cfg.control.action_clip * torch.randn(16, NUM_ACTIONS, generator=gen))
        assert torch.isfinite(reward).all()
        resets += int(dones.sum())
    log = extras["log"]
    print(f"soak: {steps * 16} env steps, {resets} resets, nan worlds {float(log['Health/nan_worlds'])}, "
          f"overflow worlds {float(log['Health/overflow_worlds'])}")
    assert resets > 0 and torch.isfinite(env.sim.qpos).all()


def test_a_real_contact_overflow_with_a_tiny_nconmax_resets_the_worlds_it_hit():
    """nconmax 4 per world (pooled: 8 contacts, the standing feet of two robots) and one robot's trunk put
    on the ground: MuJoCo Warp drops contacts and flags the worlds; those end their episode, are counted
    and reset, and stepping goes on without a further overflow."""
    cfg = small_locojump_cfg(nconmax=4)
    cfg.reference.random_start = False
    env = Go2LocoJumpEnv(cfg, "cpu", seed=4)
    env.step(torch.zeros(2, NUM_ACTIONS))
    env.sim.qpos[1, 2] = 0.12
    env.sim.forward()
    _, _, dones, extras = env.step(torch.zeros(2, NUM_ACTIONS))
    hit = env.overflow_buf.clone()
    assert hit.any() and float(extras["log"]["Health/overflow_worlds"]) == float(hit.sum())
    assert torch.equal(dones, hit | env.fall_buf | env.time_out_buf)
    assert (env.episode_length_buf[hit] == 0).all() and not env.fall_buf[hit].any()
    for _ in range(3):
        _, reward, _, extras = env.step(torch.zeros(2, NUM_ACTIONS))
        assert not env.overflow_buf.any() and torch.isfinite(reward).all()
    assert float(extras["log"]["Health/overflow_worlds"]) == float(hit.sum())


def test_lost_reference_terminates_as_a_failure_and_evaluation_does_not():
    cfg = small_locojump_cfg()
    cfg.reference.random_start = False
    env = Go2LocoJumpEnv(cfg, "cpu", seed=0)
    env.com_pos = env.ref_state[:, 0:3] + torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    assert env._lost_reference().tolist() == [False, True]
    env.rpy = env.ref_state[:, 9:12] + torch.tensor([[0.7, 0.0, 0.0], [0.0, 0.0, 0.0]])
    env.com_pos = env.ref_state[:, 0:3].clone()
    assert env._lost_reference().tolist() == [True, False]   # 40 deg of roll error > 35
    cfg.for_evaluation()
    assert not env._lost_reference().any()


def test_pushes_kick_the_base_at_the_interval_only():
    cfg = small_locojump_cfg()
    cfg.domain_rand.push_interval_s = 2 * cfg.env.decimation * cfg.env.physics_dt   # every 2 policy steps
    env = Go2LocoJumpEnv(cfg, "cpu", seed=0)
    env.episode_length_buf[:] = torch.tensor([2, 3])
    before = env.sim.qvel.clone()
    env.domain_rand.push(env.episode_length_buf)
    kick = env.sim.qvel - before
    assert kick[1].abs().max() == 0 and (kick[0, 2:] == 0).all()
    assert 0 < kick[0, :2].abs().max() <= cfg.domain_rand.max_push_vel_xy


def test_randomised_payload_and_motors_reach_the_simulation():
    cfg = small_locojump_cfg()
    env = Go2LocoJumpEnv(cfg, "cpu", seed=0)
    b = env.sim.base_body_id
    nominal = float(env.sim.mjm.body_mass[b])
    lo, hi = cfg.domain_rand.payload_mass_range
    dr = env.domain_rand
    assert torch.allclose(env.sim.body_mass[:, b], nominal + dr.payload_mass)
    assert ((dr.payload_mass >= lo) & (dr.payload_mass <= hi)).all() and dr.payload_mass.std() > 0
    assert torch.equal(env.sim.actuator_gainprm[:, :, 0], dr.motor_strength)
    lo, hi = cfg.domain_rand.motor_strength_range
    assert ((dr.motor_strength >= lo) & (dr.motor_strength <= hi)).all()
    # 0-10 ms of actuator delay in 2 ms physics steps: a delay line of 5, each env's delay within it
    assert env.world.tracking.max_torque_delay_steps == 5
    assert ((env.world.torque_delay >= 0) & (env.world.torque_delay <= 5)).all()
    cfg.for_evaluation()
    assert Go2LocoJumpEnv(cfg, "cpu", seed=0).world.tracking.max_torque_delay_steps == 0


def test_observation_noise_is_one_measurement_per_quantity():
    """The rpy term and the rpy reference error carry the same noise draw (they sum to the reference)."""
    cfg = small_locojump_cfg()
    cfg.noise.scales.rpy = 0.1
    env = Go2LocoJumpEnv(cfg, "cpu", seed=0)
    terms = env._policy_terms()
    from locojump.metrics import wrap_angle
    assert not torch.allclose(terms["rpy"], env.rpy)
    assert torch.allclose(wrap_angle(terms["rpy"] + terms["ref_rpy_error"]), wrap_angle(env.ref_state[:, 9:12]),
                          atol=1e-5)
    cfg.noise.scales.bogus = 0.1
    with pytest.raises(ValueError, match="names no measured quantity"):
        Go2LocoJumpEnv(cfg, "cpu", seed=0)


def test_curriculum_levels_and_the_references_they_allow():
    cfg = small_locojump_cfg()
    cfg.curriculum.levels, cfg.curriculum.start_level = 4, 0
    env = Go2LocoJumpEnv(cfg, "cpu", seed=0)
    lib, sampler = env.tracker.lib, cfg.reference.sampler
    difficulty = lib.jump_difficulty(sampler.jump_distance, sampler.jump_height[1], sampler.jump_gap[1])
    # each jump's score is the mean of its normalised distance, height and gap, from its own target
    for i, segs in enumerate(lib.segments):
        jumps = [s["target"] for s in segs if s["type"] == "jump"]
        lo, hi = sampler.jump_distance
        expected = max([((t["distance"] - lo) / (hi - lo) + t.get("height", 0.0) / sampler.jump_height[1]
                         + t.get("gap", 0.0) / sampler.jump_gap[1]) / 3 for t in jumps], default=0.0)
        assert float(difficulty[i]) == pytest.approx(expected, abs=1e-6)
    easiest = int(env.curriculum.order[0])
    assert float(difficulty[easiest]) == float(difficulty.min())
    ids = torch.arange(2)
    for _ in range(5):                     # level 0 of 4 levels over 4 references: only the easiest
        env.reset_idx(ids)
        assert env.tracker.ref.tolist() == [easiest, easiest]
    finished, failed = torch.tensor([True, False]), torch.tensor([False, True])
    curriculum = env.curriculum
    both = torch.tensor([True, True])
    curriculum.level[:] = torch.tensor([3, 0])
    curriculum.update(both, finished, failed)
    assert curriculum.level.tolist() == [3, 0]         # clamped at both ends
    curriculum.level[:] = torch.tensor([1, 2])
    curriculum.update(both, finished, failed)
    assert curriculum.level.tolist() == [2, 1]
    curriculum.update(torch.tensor([False, True]), finished, failed)
    assert curriculum.level.tolist() == [2, 0]         # only the episodes that end are judged
    with pytest.raises(ValueError, match="start_level"):
        type(curriculum)(difficulty, 2, levels=4, start_level=4, generator=torch.Generator())


def test_event_rewards_pay_in_the_step_that_passes_a_planned_lift_off_or_landing():
    """`lift_off_vel` and `landing` pay exp(-||x - planned||^2 / sigma) in the policy step whose tracker
    pointer passes the reference's first flight step (v_lo) or planned touchdown (p_d), nothing in other
    steps; in a real single-pronk rollout the landing term is the evaluation's landing error seen by it."""
    from pathlib import Path

    from locojump.metrics import crossed_events
    from locojump.reference import ReferenceLibrary, build_reference, load_sequence

    cfg = small_locojump_cfg()
    cfg.for_evaluation()
    sequence = Path(__file__).resolve().parents[1] / "examples/sequences/single_pronk.yaml"
    lib = ReferenceLibrary.from_references([build_reference(load_sequence(sequence), cfg=cfg.reference.builder)])
    env = Go2LocoJumpEnv(cfg, "cpu", library=lib, seed=0)
    (lift_off,), (v_lo,) = (x[0] for x in lib.jump_lift_offs())
    (touchdown,), (p_d,) = (x[0] for x in lib.jump_landings())
    k = int(lift_off)
    assert (~lib.contact[0, k]).all() and lib.contact[0, k - 1].any()
    sigma = cfg.rewards.tracking_sigma
    # env 0 passes the lift-off in this step, env 1 passed it a step before
    env.ptr_before_step.copy_(torch.tensor([k - 3, k]))
    env.tracker.ptr.copy_(torch.tensor([k + 2, k + 5]))
    env._update_events()
    lift = env._reward_lift_off_vel()
    assert torch.allclose(lift[0], torch.exp(-((env.com_vel[0] - v_lo) ** 2).sum() / sigma.lift_off_vel))
    assert lift[1] == 0 and (env._reward_landing() == 0).all()

    env.reset()
    zero = torch.zeros(env.num_envs, NUM_ACTIONS)
    for _ in range(env.max_episode_length):
        before = env.tracker.ptr.clone()
        sums_before = env.episode_sums["landing"].clone()
        env.step(zero)
        if crossed_events(before, env.tracker.ptr, touchdown.view(1, 1).expand(2, 1)).all():
            break
    else:
        raise AssertionError("the rollout never passed the planned touchdown")
    distance = (env.com_pos - p_d).norm(dim=-1)
    assert (distance < 0.15).all()                            # the controller lands near p_d
    paid = env.episode_sums["landing"] - sums_before
    expected = cfg.rewards.scales.landing * env.dt * torch.exp(-distance ** 2 / sigma.landing)
    assert torch.allclose(paid, expected, rtol=1e-5)


def test_compiled_step_math_steps_exactly_as_eager():
    """`cfg.env.compile_backend` traces the per-step tensor math as whole graphs (fullgraph: a graph break
    is an error), and with the aot_eager backend (the same aten ops, traced) the env steps bit-identically
    to the eager one across resets: observations with measurement noise (drawn eagerly, in the same
    order), rewards, dones and logged metrics. One graph per compiled method: no recompiles."""
    import torch._dynamo
    from torch._dynamo.utils import counters

    from locojump.envs.locojump_env import COMPILED_STEP_MATH

    torch._dynamo.reset()
    counters.clear()
    eager = Go2LocoJumpEnv(small_locojump_cfg(episode_length_s=0.1), "cpu", seed=3)
    compiled = Go2LocoJumpEnv(small_locojump_cfg(episode_length_s=0.1, compile_backend="aot_eager"), "cpu", seed=3)
    assert compiled.noise_half_widths and compiled.cfg.domain_rand.push_robots
    gen = torch.Generator().manual_seed(0)
    resets = 0
    for step in range(25):
        actions = 0.5 * torch.randn(2, NUM_ACTIONS, generator=gen)
        obs_e, rew_e, done_e, extras_e = eager.step(actions)
        obs_c, rew_c, done_c, extras_c = compiled.step(actions)
        for group in ("policy", "critic"):
            assert torch.equal(obs_e[group], obs_c[group]), (step, group)
        assert torch.equal(rew_e, rew_c) and torch.equal(done_e, done_c), step
        assert extras_e["log"].keys() == extras_c["log"].keys()
        for key, value in extras_e["log"].items():
            assert torch.equal(torch.as_tensor(value), torch.as_tensor(extras_c["log"][key])), (step, key)
        resets += int(done_c.sum())
    assert resets >= 4                                     # 10-step episodes: each env reset at least twice
    assert counters["stats"]["unique_graphs"] == len(COMPILED_STEP_MATH)
    assert not counters["graph_break"]


def test_an_unknown_compile_backend_is_one_clear_error():
    with pytest.raises(ValueError, match="cfg.env.compile_backend 'fast' is not a torch.compile backend; allowed: "
                                         "None, .*inductor"):
        Go2LocoJumpEnv(small_locojump_cfg(compile_backend="fast"), "cpu")


def test_curriculum_levels_load_from_a_checkpoint_of_any_env_count():
    """A resumed run takes the saved levels: the same envs get them back as saved; another env count gets
    the saved levels' distribution (sorted, evenly spread), and a level out of range is clamped."""
    from locojump.envs.curriculum import ReferenceCurriculum

    def curriculum(num_envs: int) -> ReferenceCurriculum:
        return ReferenceCurriculum(torch.arange(6.0), num_envs, levels=10, start_level=2,
                                   generator=torch.Generator().manual_seed(0))

    same = curriculum(4)
    same.load_levels(torch.tensor([7, 0, 9, 3]))
    assert same.level.tolist() == [7, 0, 9, 3]
    more = curriculum(8)
    more.load_levels(torch.tensor([9, 0, 5, 0]))
    assert more.level.tolist() == [0, 0, 0, 0, 5, 5, 9, 9]
    fewer = curriculum(2)
    fewer.load_levels(torch.tensor([1, 12, 4, -3]))
    assert fewer.level.tolist() == [0, 4]                       # sorted [0, 1, 4, 9] at 0 and 2
    with pytest.raises(ValueError, match="empty"):
        same.load_levels(torch.zeros(0, dtype=torch.long))


def test_curriculum_promotes_only_episodes_that_jumped():
    """A finished single pronk moves an env up a level only if its episode passed the lift-off: a random
    start after the jump that merely stands to the end earns nothing (and loses nothing)."""
    from pathlib import Path

    from locojump.reference import ReferenceLibrary, build_reference, load_sequence

    cfg = small_locojump_cfg(num_envs=8)
    cfg.curriculum.levels, cfg.curriculum.start_level = 50, 1
    cfg.domain_rand.push_robots = False
    sequence = Path(__file__).resolve().parents[1] / "examples/sequences/single_pronk.yaml"
    lib = ReferenceLibrary.from_references([build_reference(load_sequence(sequence), cfg=cfg.reference.builder)])
    env = Go2LocoJumpEnv(cfg, "cpu", library=lib, seed=2)
    lift_off = int(lib.jump_lift_offs()[0][0, 0])
    start = env.tracker.ptr.clone()
    zero = torch.zeros(env.num_envs, NUM_ACTIONS)
    finished_late = finished_early = 0
    for _ in range(600):
        level = env.curriculum.level.clone()
        env.step(zero)
        late = start >= lift_off
        finished = env.reference_end_buf
        assert torch.equal(env.curriculum.level > level, finished & ~late)
        finished_late += int((finished & late).sum())
        finished_early += int((finished & ~late).sum())
        start = torch.where(env.reset_buf, env.tracker.ptr, start)
    assert finished_late > 0 and finished_early > 0


def test_residual_filter_is_a_first_order_low_pass(env):
    """With f > 0 a constant action a reaches the controller as a (1 - f^k) after k policy steps (the
    closed form of a = f a_prev + (1 - f) a), clipped first, and the policy observes that filtered value."""
    env.reset()
    clip = env.cfg.control.action_clip
    action = torch.full((2, NUM_ACTIONS), 0.4 * clip)
    action[:, 0] = 3.0 * clip                                 # beyond the clip: filtered from the clip
    env.residual_filter = 0.5
    try:
        for k in range(1, 4):
            env.step(action)
            expected = action.clamp(-clip, clip) * (1.0 - 0.5 ** k)
            assert torch.allclose(env.actions, expected, atol=1e-6)
            assert torch.allclose(env.delta_state, (expected @ env.residual_map_t)[:, :12], atol=1e-6)
            layout = dict(env.observation_layout()["policy"])
            start = sum(list(layout.values())[:list(layout).index("last_actions")])
            assert torch.allclose(env.obs_buf["policy"][:, start:start + NUM_ACTIONS], expected, atol=1e-6)
    finally:
        env.residual_filter = 0.0


def test_residual_filter_outside_its_range_is_refused():
    cfg = small_locojump_cfg()
    cfg.control.residual_filter = 1.0
    with pytest.raises(ValueError, match=r"residual_filter must be in \[0, 1\)"):
        Go2LocoJumpEnv(cfg, "cpu")


def test_sagittal_action_space_drives_the_controller_in_the_x_z_plane_only():
    """With 10 sagittal outputs the policy observes 10 last actions, and the residual the controller holds
    has no lateral, roll or yaw part, and equal left and right feet."""
    cfg = small_locojump_cfg()
    cfg.control.action_space = "sagittal"
    env = Go2LocoJumpEnv(cfg, "cpu", seed=3)
    assert env.num_actions == 10 and dict(env.observation_layout()["policy"])["last_actions"] == 10
    obs, rew, *_ = env.step(0.5 * torch.randn(2, 10, generator=torch.Generator().manual_seed(0)))
    assert obs["policy"].shape[-1] == sum(s for _, s in env.observation_layout()["policy"])
    assert torch.isfinite(rew).all()
    state, feet = env.delta_state.reshape(2, 4, 3), env.delta_feet
    assert (state[:, :, 0] != 0).any() and (state[:, 0, 1] == 0).all() and (state[:, 2, 1] == 0).all()
    assert (state[:, 1, 0] == 0).all() and (state[:, 1, 2] == 0).all() and (state[:, 3, 0] == 0).all()
    assert (feet[..., 1] == 0).all() and torch.equal(feet[:, 0], feet[:, 1]) and torch.equal(feet[:, 2], feet[:, 3])


def test_one_envs_reset_leaves_the_others_trajectory_unchanged(env):
    """Envs share one MuJoCo Warp batch, but a reset of env 1 must not change env 0's next steps at all
    (it did: the reset's forward moved every world's sensors on by a step, so paired evaluations and
    batches of different sizes disagreed). The same start twice, once with env 1 reset on the way, after
    a first pass that captures the loop's graph (the eager first step differs from replay by rounding)."""
    paths = []
    for reset_at in (None, None, 2):
        env.generator.manual_seed(5)
        env.assign_references(torch.tensor([0, 1]))
        path = []
        for k in range(8):
            if k == reset_at:
                env.reset_idx(torch.tensor([1]))
            env.step(torch.zeros(2, NUM_ACTIONS))
            path.append(env.sim.qpos[0].clone())
        paths.append(torch.stack(path))
    assert torch.equal(paths[1], paths[2])


def test_a_policy_step_with_resets_never_waits_for_the_device():
    """A policy step in which envs time out and reset makes no host read: the reset is masked (no
    `reset_buf.nonzero()`, the last one), no host scalars written by index (each a synchronising copy on a
    GPU; the reset path had 40), no boolean-mask indexing, no `.item()` (the domain randomiser's ranges are
    checked when it is built), and the episode statistics stay on the device. Domain randomisation, random
    starts, the curriculum, pushes and noise on: their reset paths run too. A step without a reset is the
    same path (nothing depends on how many envs reset)."""
    from locojump.host_reads import HostReadCounter, waits_for_device

    ids, x = torch.tensor([1]), torch.zeros(3)
    with HostReadCounter() as probe:                      # the counter sees what it is meant to see
        x[ids] = 0.0
        x.index_fill_(0, ids, 0.0)
        x[x > 0] = 1.0
        x.nonzero()
    assert dict(probe.waits) == {"index_put_": 2, "nonzero": 1} and not waits_for_device("add", (x, x))
    cfg = small_locojump_cfg()
    cfg.env.num_envs = 4
    assert cfg.curriculum.enabled and cfg.reference.random_start and cfg.domain_rand.randomize_torque_delay
    env = Go2LocoJumpEnv(cfg, "cpu", seed=5)
    zero = torch.zeros(4, NUM_ACTIONS)
    env.step(zero)
    env.episode_length_buf[:2] = env.max_episode_length  # two time-outs in the next step
    with HostReadCounter() as counter:
        _, _, dones, _ = env.step(zero)
        _, _, later_dones, _ = env.step(zero)
    assert dones[:2].all() and not later_dones.any()
    assert dict(counter.waits) == {}, dict(counter.sites)


def test_a_payload_range_that_leaves_the_trunk_no_mass_is_refused_when_the_env_is_built():
    """The randomiser checks its range once (a per-reset check would read the GPU at every reset)."""
    cfg = small_locojump_cfg()
    cfg.domain_rand.payload_mass_range = (-8.0, 1.0)          # the trunk weighs 7.3 kg
    with pytest.raises(ValueError, match=r"payload_mass_range must stay above -\d"):
        Go2LocoJumpEnv(cfg, "cpu", seed=1)


def test_a_lift_off_output_of_zero_steps_exactly_as_the_env_without_it():
    """delta_liftoff > 0: one more output (and observed action); 0 on it is today's env bit for bit, with
    the same residual on the other 24; a value on it is the schedule's shift in reference entries."""
    cfg = small_locojump_cfg()
    library = build_library(cfg, cfg.reference.library_size_cpu, "cpu")
    plain = Go2LocoJumpEnv(cfg, "cpu", library=library, seed=2)
    cfg = small_locojump_cfg()
    cfg.control.delta_liftoff = 0.02                 # 10 entries of 2 ms per unit
    shifted = Go2LocoJumpEnv(cfg, "cpu", library=library, seed=2)
    assert shifted.num_actions == NUM_ACTIONS + 1 and plain.num_actions == NUM_ACTIONS
    assert dict(shifted.observation_layout()["policy"])["last_actions"] == NUM_ACTIONS + 1
    gen = torch.Generator().manual_seed(0)
    for _ in range(4):
        action = 0.5 * torch.randn(2, NUM_ACTIONS, generator=gen)
        obs, reward, _, _ = plain.step(action)
        obs_s, reward_s, _, _ = shifted.step(torch.cat([action, torch.zeros(2, 1)], dim=-1))
        assert (shifted.world.liftoff_shift == 0).all()
        for a, b in ((plain.sim.qpos, shifted.sim.qpos), (plain.sim.qvel, shifted.sim.qvel),
                     (plain.tracker.ptr, shifted.tracker.ptr), (reward, reward_s),
                     (obs["policy"], obs_s["policy"][:, :-1]), (obs["critic"][:, -10:], obs_s["critic"][:, -10:])):
            assert torch.equal(a, b)
        assert (obs_s["policy"][:, -1] == 0).all()
    shifted.step(torch.cat([torch.zeros(2, NUM_ACTIONS), torch.tensor([[0.36], [-2.0]])], dim=-1))
    assert shifted.world.liftoff_shift.tolist() == [4, -10]          # round(10 a), a clipped at 1
    shifted.reset_idx(torch.tensor([1]))
    assert shifted.world.liftoff_shift.tolist() == [4, 0]


def test_a_lift_off_scale_out_of_range_fails_before_building_the_sim():
    cfg = small_locojump_cfg()
    cfg.control.delta_liftoff = 0.05
    with pytest.raises(ValueError, match=r"delta_liftoff 0.05 s is out of range; allowed: 0 \(off\) to 0.04 s"):
        Go2LocoJumpEnv(cfg, "cpu")
