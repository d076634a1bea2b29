"""rsl-rl's training logger with its per-step bookkeeping kept on the device, read once per iteration.

rsl-rl 5.5's `Logger.process_env_step` runs at every PPO step and reads the GPU there: `(dones > 0).nonzero()`
and `.cpu()` of the finished episodes' reward sums and lengths, to extend its 100-episode windows; and the
runner's `check_nan` reads `isfinite(...).all()` of the observations, rewards and dones. Each read waits for
the GPU, which then idles while the host catches up. `DeviceLogger` keeps the same quantities on the device:

* the rewards and lengths of the last 100 finished episodes in a device ring (`EpisodeWindow`), written by
  masked, fixed-shape ops, the same values as rsl-rl's `deque(maxlen=100)`s (`Train/mean_reward`,
  `Train/mean_episode_length`);
* the env's episode statistics (`extras["episode_log"]`, locojump.envs.episode_log), means over the
  episodes that ended in the iteration, each episode counted once (rsl-rl averaged per-step means over the
  steps, which weighed an episode by 1 / the episodes that ended in its step);
* the per-step metrics (`extras["log"]`, 0-dim device tensors) as rsl-rl keeps them: one dict per step,
  averaged over the iteration's steps when logged;
* whether any step returned a non-finite reward or done (rsl-rl's `check_nan`), raised as a `ValueError`
  when the iteration is logged, before its checkpoint is saved. The observations are not checked: the
  LocoJump envs replace NaN by 0 and clip every observation (`_observation_tensors`), so they are finite.

`log` turns them into what rsl-rl's `Logger.log` reads (one host read per quantity per iteration) and lets it
write and print them: the TensorBoard tags are rsl-rl's and the env's, unchanged.
"""

from __future__ import annotations

from collections import deque

import torch
from rsl_rl.utils.logger import Logger

from locojump.envs.episode_log import EpisodeLog

WINDOW = 100   # finished episodes in rsl-rl's reward and length windows (its deques' maxlen)


class EpisodeWindow:
    """The values of the last `size` finished episodes in a device ring, as rsl-rl's `deque(maxlen=size)`
    of them, filled in env order at each step, holds them."""

    def __init__(self, size: int, device: torch.device | str) -> None:
        if size < 1:
            raise ValueError(f"an episode window needs size >= 1, got {size}")
        self.size = size
        self.values = torch.zeros(size + 1, device=device)   # slot `size` takes the writes of unfinished envs
        self.head = torch.zeros((), dtype=torch.long, device=device)     # the next slot to write
        self.filled = torch.zeros((), dtype=torch.long, device=device)   # slots holding an episode

    def extend(self, values: torch.Tensor, done: torch.Tensor) -> None:
        """Append `values` [N] of the envs of the bool mask `done` [N], in env order (of more than `size`,
        only the last `size` stay, as in a deque); fixed-shape ops, no host sync."""
        rank = torch.cumsum(done.long(), 0)          # 1, 2, .. along the finished envs
        total = rank[-1]
        keep = done & (total - rank < self.size)
        slot = torch.where(keep, (self.head + rank - 1) % self.size, self.size)
        self.values.scatter_(0, slot, values.to(self.values))
        self.head.copy_((self.head + total) % self.size)
        self.filled.copy_((self.filled + total).clamp(max=self.size))

    def read(self) -> list[float]:
        """The values held (oldest slots first once the ring has wrapped: the order does not matter to a
        mean); one host read."""
        both = torch.cat([self.values[:self.size], self.filled.to(self.values).unsqueeze(0)]).cpu()
        return both[:int(both[-1])].tolist()


class DeviceLogger(Logger):
    """rsl-rl's `Logger` with `process_env_step` free of host reads (module docstring)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.windows = {"reward": EpisodeWindow(WINDOW, self.device), "length": EpisodeWindow(WINDOW, self.device)}
        if self.cfg["algorithm"].get("rnd_cfg"):
            self.windows.update(extrinsic=EpisodeWindow(WINDOW, self.device),
                                intrinsic=EpisodeWindow(WINDOW, self.device))
        self.episode_log: EpisodeLog | None = None
        # rsl-rl's check_nan, on the device (LocoJumpRunner.learn turns the runner's per-step one off)
        self.check_finite = bool(self.cfg.get("check_for_nan", True))
        self.non_finite = {name: torch.zeros((), dtype=torch.bool, device=self.device) for name in ("rewards", "dones")}

    def process_env_step(self, rewards: torch.Tensor, dones: torch.Tensor, extras: dict,
                         intrinsic_rewards: torch.Tensor | None = None) -> None:
        """rsl-rl's bookkeeping of one step, as device ops only (no host read)."""
        if self.check_finite:
            self.non_finite["rewards"] |= ~torch.isfinite(rewards).all()
            self.non_finite["dones"] |= ~torch.isfinite(dones.float()).all()
        if self.writer is None:
            return
        if "episode" in extras:
            self.ep_extras.append(extras["episode"])
        elif "log" in extras:
            self.ep_extras.append(extras["log"])
        self.episode_log = extras.get("episode_log", self.episode_log)
        total = rewards if intrinsic_rewards is None else rewards + intrinsic_rewards
        self.cur_reward_sum += total
        self.cur_episode_length += 1
        done = dones > 0
        self.windows["reward"].extend(self.cur_reward_sum, done)
        self.windows["length"].extend(self.cur_episode_length, done)
        self.cur_reward_sum.masked_fill_(done, 0.0)
        self.cur_episode_length.masked_fill_(done, 0.0)
        if intrinsic_rewards is not None:
            self.cur_ereward_sum += rewards
            self.cur_ireward_sum += intrinsic_rewards
            self.windows["extrinsic"].extend(self.cur_ereward_sum, done)
            self.windows["intrinsic"].extend(self.cur_ireward_sum, done)
            self.cur_ereward_sum.masked_fill_(done, 0.0)
            self.cur_ireward_sum.masked_fill_(done, 0.0)

    def raise_if_not_finite(self) -> None:
        """rsl-rl's `check_nan` error for the iteration's steps (one host read), then start afresh."""
        flags = torch.stack(list(self.non_finite.values())).cpu().tolist()
        for flag in self.non_finite.values():
            flag.zero_()
        bad = [name for name, flag in zip(self.non_finite, flags, strict=True) if flag]
        if bad:
            raise ValueError(f"the {' and '.join(bad)} returned by the environment in this iteration contain NaN "
                             "or Inf values; this usually indicates a bug in the environment's step or reset")

    def episode_values(self) -> None:
        """Read the device sums into what rsl-rl's `Logger.log` reads: the windows into its deques, the
        env's episode means as one more entry of its per-step extras (a key there only: its mean is it)."""
        self.rewbuffer = deque(self.windows["reward"].read(), maxlen=WINDOW)
        self.lenbuffer = deque(self.windows["length"].read(), maxlen=WINDOW)
        if "extrinsic" in self.windows:
            self.erewbuffer = deque(self.windows["extrinsic"].read(), maxlen=WINDOW)
            self.irewbuffer = deque(self.windows["intrinsic"].read(), maxlen=WINDOW)
        if self.episode_log is not None:
            means = self.episode_log.pop_means()
            if means:
                self.ep_extras.append({name: torch.tensor(value) for name, value in means.items()})

    def log(self, *args, **kwargs) -> None:
        """rsl-rl's `Logger.log`, after the iteration's one read of the device-side bookkeeping."""
        self.raise_if_not_finite()
        if self.writer is not None:
            self.episode_values()
        super().log(*args, **kwargs)
