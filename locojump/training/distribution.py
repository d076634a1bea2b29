"""rsl-rl's Gaussian action distribution with a sample that does not wait for the GPU.

rsl-rl 5.5 samples with `torch.distributions.Normal.sample`, that is `torch.normal(loc, scale)`, and
`torch.normal` with a tensor std first checks that every std is >= 0 by reading `std.min()` on the host:
one synchronisation per PPO step (found by torch's sync-debug mode on an H200 in the device run of
tests/test_captured_loop.py), which keeps the host from queueing the next env step while the GPU works.
The std here is already clamped to `std_range`, whose lower end rsl-rl lifts to at least 1e-6, so the check
can never fail.

`torch.normal(loc, scale)` fills its output with standard normals from the generator and then scales and
shifts it in place (`out.mul_(std).add_(mean)`, ATen's normal_out_impl); `sample` below makes the same
calls, so it draws the same numbers from the same generator state (tested bit for bit against rsl-rl's).
"""

from __future__ import annotations

import torch
from rsl_rl.modules.distribution import GaussianDistribution


class SyncFreeGaussianDistribution(GaussianDistribution):
    """`GaussianDistribution` (same parameters, state dict and log-probabilities) whose `sample` reads
    nothing back from the device."""

    def sample(self) -> torch.Tensor:
        d = self._distribution
        with torch.no_grad():
            return torch.randn_like(d.loc).mul_(d.scale).add_(d.loc)
