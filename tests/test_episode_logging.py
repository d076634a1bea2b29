"""Episode logging without host reads (CPU): the env's episode sums and LocoJumpRunner's logger.

The logged values must be what they mean: the iteration's episode statistics the means over its finished
episodes (closed form over a short rollout), rsl-rl's reward and length windows the ones its own logger
keeps, and a PPO collection step must read nothing back from the device."""

from __future__ import annotations

from collections import deque
from statistics import mean

import pytest
import torch
from rsl_rl.utils.logger import Logger
from small_configs import small_locojump_cfg

from locojump.envs.locojump_env import NUM_ACTIONS, Go2LocoJumpEnv
from locojump.training.device_logger import DeviceLogger, EpisodeWindow


def test_the_episode_window_holds_what_rsl_rls_deque_holds():
    """The device ring of the last 100 finished episodes against rsl-rl's deque(maxlen=100), fed the same
    steps (sometimes more than 100 episodes end in one step)."""
    gen = torch.Generator().manual_seed(0)
    window, reference = EpisodeWindow(100, "cpu"), deque(maxlen=100)
    assert window.read() == []
    for step in range(40):
        values = torch.randn(160, generator=gen)
        done = torch.rand(160, generator=gen) < (0.9 if step == 20 else 0.05)
        window.extend(values, done)
        reference.extend(values[done].tolist())
        assert sorted(window.read()) == sorted(reference), step


class RecordingWriter:
    """What `Logger.log` writes, by tag (a SummaryWriter's add_scalar)."""

    def __init__(self) -> None:
        self.scalars: dict[str, float] = {}

    def add_scalar(self, tag: str, value, step) -> None:
        self.scalars[tag] = float(value)


def _logged(logger: Logger) -> dict[str, float]:
    logger.writer = writer = RecordingWriter()
    logger.log(it=0, start_it=0, total_it=1, collect_time=1.0, learn_time=1.0, loss_dict={}, learning_rate=1e-3,
               action_std=torch.ones(1), rnd_weight=None)
    return writer.scalars


def test_logged_episode_means_are_the_means_over_the_finished_episodes(capsys):
    """A short CPU rollout with episodes of 1 to 3 steps: the iteration's logged episode statistics are
    the closed-form means over its finished episodes (each counted once), rsl-rl's reward and length
    windows are those its own logger keeps, and the per-step metrics are their means over the steps."""
    cfg = small_locojump_cfg(4)
    cfg.env.episode_length_s = 3 * cfg.env.decimation * cfg.env.physics_dt    # time-outs after 3 steps
    env = Go2LocoJumpEnv(cfg, "cpu", seed=4)
    env.episode_length_buf.copy_(torch.tensor([0, 1, 2, 2]))                  # endings spread over the steps
    rsl_cfg = {"algorithm": {}, "num_steps_per_env": 7}
    device_logger = DeviceLogger(None, rsl_cfg, cfg, 4, False, 1, 0, "cpu")
    stock_logger = Logger(None, rsl_cfg, cfg, 4, False, 1, 0, "cpu")
    for logger in (device_logger, stock_logger):
        logger.writer = RecordingWriter()
    gen = torch.Generator().manual_seed(0)
    reward_sum, steps = torch.zeros(4), torch.zeros(4, dtype=torch.long)
    finished: dict[str, list[float]] = {"total": [], "length": [], "time_out": [], "fall": [], "sum": []}
    position_errors = []
    for _ in range(7):
        _, reward, dones, extras = env.step(0.2 * torch.randn(4, NUM_ACTIONS, generator=gen))
        position_errors.append(float(extras["log"]["Metrics/position_error"]))
        for logger in (device_logger, stock_logger):
            logger.process_env_step(reward, dones, extras)
        reward_sum += reward
        steps += 1
        for i in dones.nonzero().flatten().tolist():
            duration = float(steps[i]) * env.dt
            finished["total"].append(float(reward_sum[i]) / duration)
            finished["length"].append(duration)
            finished["sum"].append(float(reward_sum[i]))
            finished["time_out"].append(float(env.time_out_buf[i] & ~env.reference_end_buf[i]))
            finished["fall"].append(float(env.fall_buf[i]))
        reward_sum[dones], steps[dones] = 0.0, 0
    assert len(finished["total"]) >= 6 and len(set(steps.tolist())) > 1
    logged, stock = _logged(device_logger), _logged(stock_logger)
    assert logged["Episode_Reward/total"] == pytest.approx(mean(finished["total"]), rel=1e-5)
    assert logged["Episode/length_s"] == pytest.approx(mean(finished["length"]), rel=1e-6)
    assert logged["Episode_Termination/time_out"] == pytest.approx(mean(finished["time_out"]))
    assert logged["Episode_Termination/fall"] == pytest.approx(mean(finished["fall"]))
    assert logged["Train/mean_reward"] == pytest.approx(mean(finished["sum"]), rel=1e-5)
    assert logged["Train/mean_reward"] == pytest.approx(stock["Train/mean_reward"], rel=1e-6)
    assert logged["Train/mean_episode_length"] == stock["Train/mean_episode_length"] == pytest.approx(
        mean(finished["length"]) / env.dt)
    assert logged["Metrics/position_error"] == pytest.approx(mean(position_errors), rel=1e-6)
    assert logged.keys() == stock.keys() | {k for k in logged if k.startswith(("Episode", "Curriculum"))}
    # the next iteration starts afresh: no episode ended in it, so no episode statistic is logged
    assert not any(k.startswith("Episode_") for k in _logged(device_logger))


def test_the_runners_logger_reads_nothing_from_the_device_in_ppo_steps():
    """PPO collection steps through LocoJumpRunner, with envs ending episodes: its logger makes no op that
    would wait for a GPU (rsl-rl's own made a `nonzero` and `.cpu()` copies per step, its check_nan four
    reads), nor does the env, counted by torch's dispatcher. The CPU twin of the CUDA sync-debug case
    in test_captured_loop.py."""
    from ppo_steps import NoWriter, ppo_collection_steps

    from locojump.envs.go2_locojump_config import Go2LocoJumpPPOCfg
    from locojump.host_reads import HostReadCounter
    from locojump.training.runner import LocoJumpRunner

    cfg = small_locojump_cfg(3)
    env = Go2LocoJumpEnv(cfg, "cpu", seed=6)
    runner = LocoJumpRunner(env, Go2LocoJumpPPOCfg().to_rsl_rl_dict(), log_dir=None, device="cpu")
    runner.logger.writer = NoWriter()
    ppo_collection_steps(env, runner, 1)
    env.episode_length_buf[:2] = env.max_episode_length
    with HostReadCounter() as counter:
        ppo_collection_steps(env, runner, 2)
    assert dict(counter.waits) == {}, dict(counter.sites)   # the env's masked resets read nothing either
    assert len(runner.logger.windows["length"].read()) >= 2


def test_a_first_episode_log_keeps_each_envs_first_episode_only():
    """`FirstEpisodeLog` (play's episode terms): env 0 ends an episode at the first step (value 2, one jump
    with error 0.3) and again later (value 5, three jumps of 0.9 in all), env 1 once (value 4, no jump);
    only the first episodes count, and the ratio term is a ratio of sums over them."""
    from locojump.envs.episode_log import FirstEpisodeLog

    active = torch.ones(2, dtype=torch.bool)
    log = FirstEpisodeLog(["value", "jump_error"], active)
    steps = [  # done, value, jump error sum, jumps
        (torch.tensor([True, False]), torch.tensor([2.0, 9.0]), torch.tensor([0.3, 7.0]), torch.tensor([1.0, 7.0])),
        (torch.tensor([False, True]), torch.tensor([7.0, 4.0]), torch.tensor([7.0, 0.0]), torch.tensor([7.0, 0.0])),
        (torch.tensor([True, False]), torch.tensor([5.0, 7.0]), torch.tensor([0.9, 7.0]), torch.tensor([3.0, 7.0])),
    ]
    for done, value, error, jumps in steps:
        log.add(done, {"value": (value, None), "jump_error": (error, jumps)})
        active &= ~done                       # as FirstEpisodeSums.add_step moves it on, after the env's step
    assert log.means() == pytest.approx({"value": 3.0, "jump_error": 0.3})
    assert log.means(slice(1, 2)) == {"value": 4.0}          # env 1 had no jump: that term is left out
    with pytest.raises(ValueError, match="differ from the log's"):
        log.add(torch.tensor([True, True]), {"value": (torch.ones(2), None)})
