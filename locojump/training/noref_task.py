"""The go2_locojump_noref task's entry points (`train.py` / `play.py --task go2_locojump_noref`): the
no-reference ablation (locojump/envs/noref_env.py) through the shared train / play flow."""

from __future__ import annotations

import argparse

from locojump.training.task_flow import TaskSpec
from locojump.training.task_flow import play as play_task
from locojump.training.task_flow import train as train_task

TASK = "go2_locojump_noref"


def spec() -> TaskSpec:
    """The task's classes; imported here, not at module import, so the registry stays light."""
    from locojump.envs.go2_noref_config import Go2NoRefCfg, Go2NoRefPPOCfg
    from locojump.envs.noref_env import Go2NoRefEnv

    return TaskSpec(TASK, Go2NoRefCfg, Go2NoRefPPOCfg,
                    lambda cfg, device, seed: Go2NoRefEnv(cfg, device, seed=seed))


def train(args: argparse.Namespace, env_cfg=None, train_cfg=None) -> int:
    """PPO on the no-reference env; `env_cfg` / `train_cfg` override the defaults (tests)."""
    return train_task(spec(), args, env_cfg, train_cfg)


def play(args: argparse.Namespace) -> int:
    """One episode per env with a trained run's policy; metrics as JSON."""
    return play_task(spec(), args)
