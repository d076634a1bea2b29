"""`go2_locojump_noref` on the CPU: steps and rewards, the controller driven by the gait clock through a
gait switch, a zero action holding the commanded stand and trot, the saved config rebuilding the env, and
one-line errors for bad commands."""

from __future__ import annotations

import re

import pytest
import torch
import yaml
from graph_safety import OpRecorder, graph_unsafe

from locojump.controllers.gait import GaitParameters
from locojump.controllers.gait_sequence import PRONK, TROT
from locojump.envs.go2_noref_config import Go2NoRefCfg
from locojump.envs.noref_env import NUM_ACTIONS, Go2NoRefEnv

PATTERNS = (("stand",), ("trot",), ("pronk",), ("trot", "pronk"))
STAND_ONLY, TROT_ONLY, TROT_PRONK = 0, 1, 3


def small_cfg(evaluation: bool = False) -> Go2NoRefCfg:
    cfg = Go2NoRefCfg()
    cfg.env.num_envs = 2
    cfg.commands.patterns = PATTERNS
    if evaluation:
        cfg.for_evaluation()
    return cfg


@pytest.fixture(scope="module")
def env_and_first_obs():
    env = Go2NoRefEnv(small_cfg(), "cpu", seed=5)
    return env, env.get_observations().clone()


@pytest.fixture(scope="module")
def eval_env():
    return Go2NoRefEnv(small_cfg(evaluation=True), "cpu", seed=0)


def test_steps_give_finite_rewards_and_observations(env_and_first_obs):
    env, _ = env_and_first_obs
    layout = env.observation_layout()
    obs = env.get_observations()
    assert obs["policy"].shape == (2, sum(s for _, s in layout["policy"]))
    assert obs["critic"].shape == (2, sum(s for _, s in layout["critic"]))
    assert env.num_actions == NUM_ACTIONS == 21
    for k in range(3):
        action = 0.5 * torch.randn(2, NUM_ACTIONS, generator=torch.Generator().manual_seed(k))
        obs, rew, dones, extras = env.step(action)
        assert rew.shape == (2,) and torch.isfinite(rew).all()
        assert dones.dtype == torch.bool and extras["time_outs"].shape == (2,)
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all()
    assert {"Metrics/velocity_error", "Metrics/yaw_rate_error", "Metrics/height_error"} <= extras["log"].keys()


def test_the_controller_runs_the_gait_clock_through_a_switch(eval_env):
    """Trot, then pronk (flights of 0.19 and 0.32 s): at every physics step the controller's schedule is
    the clock's, the switch comes after one whole trot cycle (0.4 s), and the controller reads the
    durations from the contact horizon (a trot swing 0.16 s, the pronk's flight), to the horizon's 0.01 s."""
    env = eval_env
    env.assign_commands(torch.tensor([TROT_PRONK] * 2), torch.tensor([0.5, 0.5]), torch.tensor([0.10, 0.18]))
    env._set_residual(torch.zeros(2, NUM_ACTIONS))
    world, clock, kernel = env.world, env.gaits.clock, env.world.warp_controller
    flight = env.commands.pronk_flight_time()
    gaits = []
    for _ in range(300):
        expected = clock.schedule().contact.clone()
        gaits.append(env.gaits.gait.clone())
        world.physics_step(world.delta_state, world.delta_feet)
        assert torch.equal(kernel.contact, expected)
        swinging = ~expected
        if (env.gaits.gait == TROT).all() and swinging.any():
            torch.testing.assert_close(kernel.swing_duration[swinging], torch.full_like(kernel.swing_duration[swinging],
                                       0.16), atol=0.0105, rtol=0)
    gaits = torch.stack(gaits)
    for env_id in range(2):
        switch = int((gaits[:, env_id] == PRONK).nonzero()[0])
        assert (gaits[:switch, env_id] == TROT).all() and abs(switch - 200) <= 1    # 0.4 s of trot
    # in the pronk's stance the coming swing is its flight
    in_stance = kernel.contact.all(-1)
    assert in_stance.all()
    torch.testing.assert_close(kernel.swing_duration[:, 0], flight, atol=0.0105, rtol=0)


def test_the_commanded_physics_step_adds_only_warp_launches(eval_env):
    """A captured physics loop replays Warp launches only. The commanded step dispatches exactly the torch
    ops of TrackedGo2's own step (none of them graph-unsafe), in a trot step and in the steps around the
    switch to the pronk at step 200, yet its clock and command move: its updates are Warp kernels."""
    from locojump.envs.tracking import TrackedGo2

    env = eval_env
    env.assign_commands(torch.tensor([TROT_PRONK] * 2), torch.tensor([0.5, 0.5]), torch.tensor([0.12, 0.12]))
    env._set_residual(torch.zeros(2, NUM_ACTIONS))
    world = env.world

    def ops_of(step) -> list[str]:
        rec = OpRecorder()
        with rec:
            step(world.delta_state, world.delta_feet)
        return rec.ops

    base = ops_of(lambda *a: TrackedGo2.physics_step(world, *a))
    assert not graph_unsafe(base)
    for k in range(1, 206):
        phase, x = world.gaits.clock.phase.clone(), world.command[:, 0].clone()
        if k < 5 or k >= 195:
            assert ops_of(world.physics_step) == base, k
        else:
            world.physics_step(world.delta_state, world.delta_feet)
        assert not torch.equal(world.gaits.clock.phase, phase) and (world.command[:, 0] > x).all()
    assert int(env.gaits.clock.cycles[0]) == 1 and (env.gaits.gait == PRONK).all()


def test_a_zero_action_holds_the_commanded_stand_and_trot(eval_env):
    """Physics: 2 s of a zero action (the nominal command) standing and trotting at 0.8 m/s. Nobody falls,
    the COM stays within 3 cm of its standing height, the body level once the trot runs, the stander in
    place, the trotter near its commanded speed (without position feedback it runs ~7 % slow) and really
    stepping."""
    env = eval_env
    env.assign_commands(torch.tensor([STAND_ONLY, TROT_ONLY]), torch.tensor([0.8, 0.8]), torch.tensor([0.12, 0.12]))
    assert env.velocity_command().tolist() == pytest.approx([0.0, 0.8])
    start = env.com_pos[:, :2].clone()
    zero = torch.zeros(2, NUM_ACTIONS)
    heights, speeds, tilts, contacts = [], [], [], []
    for _ in range(200):
        _, _, dones, _ = env.step(zero)
        assert not dones.any()
        heights.append(env.com_pos[:, 2].clone())
        speeds.append(env.lin_vel_heading[:, 0].clone())
        tilts.append(env.rpy[:, :2].abs().amax(-1))
        contacts.append(env.foot_contact.clone())
    heights, speeds, tilts = torch.stack(heights), torch.stack(speeds), torch.stack(tilts)
    assert ((heights - env.stand_height).abs() < 0.03).all()
    assert (tilts < 0.2).all() and (tilts[100:] < 0.05).all()   # the first trot steps from standing roll it ~8 deg
    assert (env.com_pos[0, :2] - start[0]).norm() < 0.05 and speeds[:, 0].abs().max() < 0.1
    assert speeds[100:, 1].mean() == pytest.approx(0.8, abs=0.1)
    trotter = torch.stack(contacts)[:, 1]
    assert (trotter[1:] != trotter[:-1]).sum() >= 4 * 2 * 4       # >= 4 cycles of each foot down and up
    assert (env.com_pos[1, 0] - start[1, 0]) == pytest.approx(1.6, abs=0.2)


def test_the_saved_config_rebuilds_the_env(env_and_first_obs):
    env, first_obs = env_and_first_obs
    cfg = small_cfg()
    text = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
    loaded = Go2NoRefCfg()
    loaded.update_from_dict(yaml.safe_load(text))
    assert loaded.to_dict() == cfg.to_dict()
    assert isinstance(loaded.gait.trot, GaitParameters) and loaded.gait.trot == cfg.gait.trot
    assert loaded.commands.patterns == PATTERNS and loaded.controller == cfg.controller
    assert loaded.domain_rand.friction_range == cfg.domain_rand.friction_range    # go2_locojump's, saved
    rebuilt = Go2NoRefEnv(loaded, "cpu", seed=5)
    assert torch.equal(rebuilt.get_observations()["policy"], first_obs["policy"])
    assert torch.equal(rebuilt.commands.pattern, env.commands.pattern)
    with pytest.raises(KeyError, match="no field 'bogus'"):
        Go2NoRefCfg().update_from_dict({"commands": {"bogus": 1}})


@pytest.mark.parametrize("section, field, value, message", [
    ("commands", "patterns", (("trot", "canter"),), "names 'canter'; allowed: stand, trot, pronk"),
    ("commands", "jump_height", (0.03, 0.1), "jump_height must be (lo, hi) with 0.056 <= lo <= hi"),
    ("commands", "pattern_weights", (1.0, 1.0), "must be 4 weights >= 0"),
    ("commands", "forward_velocity", (1.0, 0.5), "forward_velocity must be (lo, hi)"),
])
def test_bad_commands_are_one_line_errors_before_the_sim(section, field, value, message):
    cfg = small_cfg()
    setattr(getattr(cfg, section), field, value)
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        Go2NoRefEnv(cfg, "cpu")
    assert "\n" not in str(err.value)


def test_the_torch_controller_reads_the_same_command():
    """ControllerConfig.backend = "torch" (the Warp kernel's readable twin, stepping eagerly) reads the
    command rows through the tracker: 0.3 s of trot from the same start gives the same robots."""
    states = {}
    for backend in ("warp", "torch"):
        cfg = small_cfg(evaluation=True)
        cfg.controller.backend = backend
        env = Go2NoRefEnv(cfg, "cpu")
        env.assign_commands(torch.tensor([TROT_PRONK] * 2), torch.tensor([0.5, 0.8]), torch.tensor([0.12, 0.15]))
        for _ in range(30):
            env.step(torch.zeros(2, NUM_ACTIONS))
        states[backend] = env.sim.qpos.clone()
    assert (states["warp"][:, 0] > 0.1).all()                     # they moved
    torch.testing.assert_close(states["torch"], states["warp"], atol=1e-4, rtol=0)


def test_a_step_with_a_reset_restarts_only_the_masked_env_and_never_waits_for_the_device():
    """A time-out in env 0: its gait, commands and episode buffers start afresh through the masked reset,
    env 1 goes on untouched, and the step makes no op that would wait for a GPU (torch's dispatcher)."""
    from locojump.host_reads import HostReadCounter

    env = Go2NoRefEnv(small_cfg(), "cpu", seed=7)
    zero = torch.zeros(2, NUM_ACTIONS)
    for _ in range(3):
        env.step(zero)
    env.episode_length_buf[0] = env.max_episode_length
    gaits, commands = env.gaits, env.commands
    kept = {"phase": gaits.clock.phase[1].clone(), "pattern": gaits.pattern[1].clone(),
            "velocity": commands.velocity[1].clone(), "apex": env.cycle_apex[1].clone(),
            "length": env.episode_length_buf[1].clone()}
    with HostReadCounter() as counter:
        _, _, dones, extras = env.step(zero)
    assert dict(counter.waits) == {}, dict(counter.sites)
    assert dones.tolist() == [True, False]
    assert float(gaits.clock.phase[0]) == 0.0 and int(gaits.position[0]) == 0 and int(env.episode_length_buf[0]) == 0
    assert float(env.cycle_apex[0]) == pytest.approx(env.stand_height) and int(env.jump_count[0]) == 0
    assert gaits.clock.phase[1] != kept["phase"] and gaits.pattern[1] == kept["pattern"]
    assert commands.velocity[1] == kept["velocity"] and env.episode_length_buf[1] == kept["length"] + 1
    episodes = extras["episode_log"].pop_means()
    # a time-out of the counter rsl-rl randomises, after 4 steps: not an episode run to its end
    assert episodes["Episode_Termination/completed"] == 0.0 and episodes["Episode/jumps"] == 0.0
    assert episodes["Episode/length_s"] == pytest.approx(4 * env.dt)


def test_the_lift_off_offset_is_refused_without_a_reference():
    cfg = Go2NoRefCfg()
    cfg.control.delta_liftoff = 0.02
    with pytest.raises(ValueError, match="delta_liftoff 0.02 does not apply to go2_locojump_noref.*allowed: 0"):
        Go2NoRefEnv(cfg, "cpu")
