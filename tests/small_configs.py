"""The small `go2_locojump` config of the CPU env tests: a four-reference library of short sequences, so
that an env's set-up takes seconds."""

from __future__ import annotations

from locojump.envs.go2_locojump_config import Go2LocoJumpCfg


def small_locojump_cfg(num_envs: int = 2, **env) -> Go2LocoJumpCfg:
    """`num_envs` envs on four short references; `env` sets more `cfg.env` fields."""
    cfg = Go2LocoJumpCfg()
    cfg.env.num_envs = num_envs
    cfg.reference.library_size_cpu = 4
    cfg.reference.sampler.n_primitives = (1, 2)
    cfg.reference.sampler.trot_duration = (1.5, 1.6)
    for k, v in env.items():
        setattr(cfg.env, k, v)
    return cfg
