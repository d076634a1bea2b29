"""The go2_locojump task's entry points: `train` (residual PPO) and `play` (metrics of a trained run),
through the shared flow of locojump/training/task_flow.py (run folders, saved configs, checkpoints,
resume, Ctrl-C, play's JSON); `train_sagittal` / `play_sagittal` are go2_locojump_sagittal's, the same
task with 10 sagittal-plane outputs (`control.action_space`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from locojump.training import task_flow
from locojump.training.task_flow import TaskSpec

TASK = "go2_locojump"
SAGITTAL_TASK = "go2_locojump_sagittal"


def spec() -> TaskSpec:
    """The task's classes; imported here, not at module import, so the registry stays light."""
    from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg
    from locojump.envs.locojump_env import Go2LocoJumpEnv

    return TaskSpec(TASK, Go2LocoJumpCfg, Go2LocoJumpPPOCfg,
                    lambda cfg, device, seed: Go2LocoJumpEnv(cfg, device, seed=seed))


def sagittal_spec() -> TaskSpec:
    """go2_locojump_sagittal: the same env and flow, its own configs (action space, experiment folder)."""
    from locojump.envs.go2_locojump_config import Go2LocoJumpSagittalCfg, Go2LocoJumpSagittalPPOCfg

    return TaskSpec(SAGITTAL_TASK, Go2LocoJumpSagittalCfg, Go2LocoJumpSagittalPPOCfg, spec().make_env)


def train(args: argparse.Namespace, env_cfg=None, train_cfg=None) -> int:
    """Residual PPO. `env_cfg` / `train_cfg` (config objects) override the defaults, e.g. in tests."""
    return task_flow.train(spec(), args, env_cfg, train_cfg)


def play(args: argparse.Namespace) -> int:
    """One episode per env with the trained policy (`Go2LocoJumpCfg.for_evaluation`); metrics as JSON."""
    return task_flow.play(spec(), args)


def train_sagittal(args: argparse.Namespace, env_cfg=None, train_cfg=None) -> int:
    """Residual PPO with the sagittal action space."""
    return task_flow.train(sagittal_spec(), args, env_cfg, train_cfg)


def play_sagittal(args: argparse.Namespace) -> int:
    return task_flow.play(sagittal_spec(), args)


def load_run_configs(run_dir: Path) -> list:
    """[env_cfg, train_cfg] a go2_locojump run was trained with, rebuilt from its saved files."""
    return task_flow.load_run_configs(spec(), run_dir)
