"""The bool mask [num_envs] of a list of env ids: the index APIs (`reset(env_ids)`, `reset_idx`, ...) are
thin wrappers over the masked resets, which take the mask, so that a policy step never reads back which
envs end (see `Go2LocoJumpEnv.reset_masked`)."""

from __future__ import annotations

import torch


def mask_of_ids(env_ids: torch.Tensor, num_envs: int) -> torch.Tensor:
    """[num_envs] bool on `env_ids`' device, True at `env_ids` (long, any shape)."""
    return torch.zeros(num_envs, dtype=torch.bool, device=env_ids.device).index_fill_(0, env_ids.reshape(-1), True)
