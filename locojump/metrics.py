"""One definition of what LocoJump measures: tracking errors against the reference, a fall, and how
far the tracker moved off the plan's clock.

The RL env (rewards, terminations, logs), `play` and `python -m locojump.evaluate` all use these, so a
"fall" or a "position error" means the same wherever it is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles to (-pi, pi], so a yaw error of 2 pi - eps reads as -eps."""
    return torch.atan2(torch.sin(a), torch.cos(a))


def tracking_sq_errors(com_pos: torch.Tensor, com_vel: torch.Tensor, rpy: torch.Tensor, ref_pos: torch.Tensor,
                       ref_vel: torch.Tensor, ref_rpy: torch.Tensor) -> dict[str, torch.Tensor]:
    """Squared errors [N] of the COM against the reference itself: position (m^2), velocity ((m/s)^2) and
    orientation (roll-pitch-yaw, wrapped, rad^2). Position MSE over an episode is the report's figure;
    its x, y and z parts (they sum to it) show what a policy trades: the first GPU run gave up x for z."""
    position = (com_pos - ref_pos) ** 2
    return {"position": position.sum(-1),
            "velocity": ((com_vel - ref_vel) ** 2).sum(-1),
            "orientation": (wrap_angle(rpy - ref_rpy) ** 2).sum(-1),
            "position_x": position[..., 0], "position_y": position[..., 1], "position_z": position[..., 2]}


@dataclass
class FallCriteria:
    """When a robot has fallen. The task config's `termination` section holds the values a run uses."""

    max_tilt_deg: float = 60.0      # roll or pitch beyond this
    min_base_height: float = 0.05   # m of base above the ground under it (trunk down, or into a gap)
    base_contact: bool = True       # the trunk touching the ground or terrain


def crossed_events(ptr_before: torch.Tensor, ptr_after: torch.Tensor, event_steps: torch.Tensor) -> torch.Tensor:
    """[N, J] bool: which of each env's reference events (steps [N, J], -1: none) its tracker passed in
    this step, ptr_before < step <= ptr_after. The tracker holds at a touchdown until the foot lands (or
    its window ends), so passing a touchdown step is the moment the robot lands."""
    return (ptr_before[:, None] < event_steps) & (ptr_after[:, None] >= event_steps) & (event_steps >= 0)


def reference_time_shift(ptr_before: torch.Tensor, ptr_after: torch.Tensor, steps: int,
                         physics_dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """([N], [N]) seconds of reference the tracker skipped ahead (early touchdowns) and held back (late
    touchdowns), net, while the robot ran `steps` physics steps: a robot on the plan's timing moves the
    pointer exactly `steps`. Feet put down early move the reference ahead of the robot, and late ones
    leave it behind; both show up in the tracking errors, and these say which of the two it was."""
    shift = (ptr_after - ptr_before - steps).float() * physics_dt
    return shift.clamp(min=0.0), (-shift).clamp(min=0.0)


def fallen(criteria: FallCriteria, rpy: torch.Tensor, base_height: torch.Tensor,
           base_touches_ground: torch.Tensor | None) -> torch.Tensor:
    """[N] bool: the robot has fallen by `criteria` (tilt, base height, trunk contact)."""
    tilt = math.radians(criteria.max_tilt_deg)
    fall = (rpy[:, 0].abs() > tilt) | (rpy[:, 1].abs() > tilt) | (base_height < criteria.min_base_height)
    if criteria.base_contact and base_touches_ground is not None:
        fall = fall | base_touches_ground
    return fall


class FirstEpisodeSums:
    """Per env, over its first episode only: the sums of the env's squared tracking errors and reference
    time shifts, the steps it was active, and whether it fell or completed its reference. `play` and the
    evaluation both roll out this way, so their per-episode metrics are the same definition."""

    def __init__(self, env) -> None:
        n, dev = env.num_envs, env.device
        self.active = torch.ones(n, dtype=torch.bool, device=dev)
        self.fell, self.completed = torch.zeros_like(self.active), torch.zeros_like(self.active)
        self.steps = torch.zeros(n, dtype=torch.float64, device=dev)
        self.sq_error_sums = {k: torch.zeros_like(self.steps) for k in env.tracking_sq_errors}
        # s of reference the tracker skipped ahead / held back over the episode (reference_time_shift)
        self.time_shift_sums = {k: torch.zeros_like(self.steps) for k in env.reference_time_shift_s}
        # the env's own episode terms over these first episodes, in place of its training log, which a
        # rollout never reads (episode_log.FirstEpisodeLog: the env adds to it before its resets)
        from locojump.envs.episode_log import FirstEpisodeLog

        self.episode_terms = FirstEpisodeLog(env.episode_log.names, self.active)
        env.episode_log = self.episode_terms

    def add_step(self, env, dones: torch.Tensor) -> None:
        """Count the env's last step for the envs still in their first episode; `dones` ends it."""
        a = self.active
        for k, v in env.tracking_sq_errors.items():
            self.sq_error_sums[k] += torch.where(a, v, 0.0).double()
        for k, v in env.reference_time_shift_s.items():
            self.time_shift_sums[k] += torch.where(a, v, 0.0).double()
        self.steps += a.double()
        self.fell |= a & env.fall_buf
        self.completed |= a & env.reference_end_buf
        a &= ~dones

    def metrics(self, ids: slice = slice(None)) -> dict:
        """MSE of each tracking error, falls, completed fraction, env count and reference time shifts of `ids`."""
        count = self.steps[ids].clamp(min=1)
        out = {f"{k}_mse": float((v[ids] / count).mean()) for k, v in self.sq_error_sums.items()}
        out.update({"falls": int(self.fell[ids].sum()), "completed": float(self.completed[ids].float().mean()),
                    "num_envs": int(self.steps[ids].numel())})
        out.update({f"reference_{k}_s": float(v[ids].mean()) for k, v in self.time_shift_sums.items()})
        return out

    def episode_means(self, ids: slice = slice(None)) -> dict[str, float]:
        """The env's episode terms (`_episode_terms`: reward rates, termination causes, a task's own) as
        means over the ended first episodes of `ids`."""
        return self.episode_terms.means(ids)

    def per_env(self, ids: slice = slice(None)) -> dict[str, list]:
        """Two of the episode figures env by env (lists over `ids`): position MSE and fell."""
        count = self.steps[ids].clamp(min=1)
        return {"position_mse": (self.sq_error_sums["position"][ids] / count).tolist(),
                "fell": self.fell[ids].tolist()}


def paired_change(baseline: list[float] | np.ndarray, candidate: list[float] | np.ndarray, resamples: int = 2000,
                  seed: int = 0) -> dict[str, float]:
    """Relative change of the mean of `candidate` over the mean of `baseline` (per-reference values of the
    same references, e.g. position MSE with the zero residual and with a policy), with a 95 % bootstrap
    interval over the references (resampled in pairs, `resamples` times, from `seed`): how much of a
    held-out difference the choice of references alone could make. `better` is the fraction of references
    where the candidate's value is lower."""
    a, b = np.asarray(baseline, dtype=np.float64), np.asarray(candidate, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"paired values must be two equal, non-empty lists; got {a.shape} and {b.shape}")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, a.size, size=(resamples, a.size))
    ratios = b[picks].mean(1) / a[picks].mean(1) - 1.0
    low, high = np.quantile(ratios, [0.025, 0.975])
    return {"change": float(b.mean() / a.mean() - 1.0), "ci95_low": float(low), "ci95_high": float(high),
            "better": float((b < a).mean()), "references": int(a.size)}
