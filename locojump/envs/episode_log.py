"""Episode statistics summed on the device over the episodes that end, read once per training iteration.

An env's step knows which episodes end (its `reset_buf`, a [N] bool mask) but reading which they are, or
how many, waits for the GPU: the `nonzero` that did it was the one host sync left in a policy step. So at
every step each metric's value for every env is multiplied by the mask and summed into a preallocated
device tensor; `pop_means` reads the sums once (rsl-rl's logger, once per iteration) and starts afresh.

What a logged value means: the mean over the episodes that ended since the last read, each episode counted
once (rsl-rl 5.5 averaged the per-step means over the steps in which some episode ended, so an episode
that ended beside many others weighed less than one that ended alone). A metric may also be a ratio of
sums, numerator and weight per episode (a mean over the jumps of the episodes rather than over the
episodes); a metric with no weight in any ended episode is left out, not logged as 0.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

# one episode metric: its value per env [N] and, for a ratio of sums, its weight per env [N] (None: 1)
EpisodeTerm = tuple[torch.Tensor, torch.Tensor | None]


def masked_terms(names: tuple[str, ...], done: torch.Tensor, terms: dict[str, EpisodeTerm],
                 dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """The values and weights [K, N] of the K episode `terms` (in the order of `names`) where the bool
    mask `done` [N] is set, 0 elsewhere."""
    if tuple(terms) != names:
        raise ValueError(f"episode terms {tuple(terms)} differ from the log's {names}")
    ended = done.to(dtype)
    values = torch.stack([value.to(ended) for value, _ in terms.values()])               # [K, N]
    weights = torch.stack([ended if w is None else w.to(ended) * ended for _, w in terms.values()])
    return torch.where(done, values, 0.0), weights    # where, not a product: 0 * inf of a running env


class EpisodeLog:
    """Masked sums [K] over ended episodes of the K metrics `names`, kept on `device`."""

    def __init__(self, names: Iterable[str], device: torch.device | str) -> None:
        self.names = tuple(names)
        if not self.names or len(set(self.names)) != len(self.names):
            raise ValueError(f"an episode log needs distinct metric names, got {self.names}")
        self.sums = torch.zeros(len(self.names), device=device)      # sum over ended episodes of the values
        self.weights = torch.zeros(len(self.names), device=device)   # and of their weights (1 per episode)

    def add(self, done: torch.Tensor, terms: dict[str, EpisodeTerm]) -> None:
        """Add the episodes of the bool mask `done` [N]: fixed-shape tensor math, no host sync."""
        values, weights = masked_terms(self.names, done, terms, self.sums.dtype)
        self.sums += values.sum(-1)
        self.weights += weights.sum(-1)

    def pop_means(self) -> dict[str, float]:
        """{name: mean over the episodes since the last call} (one host read), then start afresh. Names
        whose weights sum to 0 (no episode ended, or none of them had a jump) are left out."""
        sums, weights = torch.stack([self.sums, self.weights]).cpu()
        self.clear()
        return {name: float(s / w) for name, s, w in zip(self.names, sums, weights, strict=True) if w > 0}

    def clear(self) -> None:
        """Forget the episodes summed so far (in place)."""
        self.sums.zero_()
        self.weights.zero_()


class FirstEpisodeLog:
    """The episode terms of each env's first episode, per env: what `play` reports of a task's episodes
    (reward rates, termination causes, a task's own such as go2_locojump_noref's jumps and their apex error).

    A rollout installs it as the env's `episode_log` (`FirstEpisodeSums`): the env adds the episodes that
    end inside its step, before their resets clear the buffers the terms are read from, where `active`
    ([N] bool, updated in place by the rollout after each step) still marks the envs in their first
    episode. `means(ids)` is a term's mean over the first episodes of `ids` that ended, as `EpisodeLog`'s
    (a ratio of sums where a term has a weight)."""

    def __init__(self, names: Iterable[str], active: torch.Tensor) -> None:
        self.names = tuple(names)
        self.active = active
        self.sums = torch.zeros(len(self.names), active.shape[0], device=active.device)    # [K, N]
        self.weights = torch.zeros_like(self.sums)

    def add(self, done: torch.Tensor, terms: dict[str, EpisodeTerm]) -> None:
        """Add the first episodes that end now (`done` [N] and still `active`)."""
        values, weights = masked_terms(self.names, done & self.active, terms, self.sums.dtype)
        self.sums += values
        self.weights += weights

    def means(self, ids: slice = slice(None)) -> dict[str, float]:
        """{name: mean over the ended first episodes of `ids`}; terms with no weight there are left out."""
        sums, weights = torch.stack([self.sums[:, ids].sum(-1), self.weights[:, ids].sum(-1)]).cpu()
        return {name: float(s / w) for name, s, w in zip(self.names, sums, weights, strict=True) if w > 0}
