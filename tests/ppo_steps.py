"""rsl-rl's PPO collection loop, step by step, for the tests that count what it reads from the device."""

from __future__ import annotations

import torch


class NoWriter:
    """Stands in for TensorBoard: the logger then does its per-step bookkeeping (no run folder written)."""

    def add_scalar(self, *args) -> None:
        pass


def ppo_collection_steps(env, runner, steps: int) -> None:
    """rsl-rl's collection loop (OnPolicyRunner.learn's inner loop, without its check_nan, which the
    DeviceLogger does on the device): act, step, store, log."""
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(steps):
            actions = runner.alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            runner.alg.process_env_step(obs, rewards, dones, extras)
            runner.logger.process_env_step(rewards, dones, extras, None)
