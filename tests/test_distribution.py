"""The actor's sync-free Gaussian (locojump.training.distribution) against rsl-rl's own."""

from __future__ import annotations

import torch
from rsl_rl.modules.distribution import GaussianDistribution
from rsl_rl.utils.utils import resolve_callable

from locojump.envs.go2_locojump_config import SYNC_FREE_GAUSSIAN, Go2LocoJumpPPOCfg
from locojump.host_reads import HostReadCounter
from locojump.training.distribution import SyncFreeGaussianDistribution


def _pair(std_type: str) -> tuple[GaussianDistribution, SyncFreeGaussianDistribution]:
    stock = GaussianDistribution(24, init_std=0.3, std_type=std_type)
    with torch.no_grad():                       # a std that differs per action, as after training
        for p in stock.parameters():
            p.mul_(torch.linspace(0.5, 1.5, 24))
    ours = SyncFreeGaussianDistribution(24, init_std=1.0, std_type=std_type)
    ours.load_state_dict(stock.state_dict())    # a run saved with rsl-rl's class loads into ours
    return stock, ours


def test_samples_are_rsl_rls_bit_for_bit_from_the_same_generator_state():
    for std_type in ("scalar", "log"):
        stock, ours = _pair(std_type)
        mean = torch.randn(64, 24)
        stock.update(mean)
        ours.update(mean)
        torch.manual_seed(11)
        expected = stock.sample()
        torch.manual_seed(11)
        got = ours.sample()
        assert torch.equal(got, expected)
        assert torch.equal(ours.log_prob(got), stock.log_prob(got))     # the PPO ratio is unchanged
        assert not torch.equal(got, mean)                               # a draw, not the mean


def test_sampling_reads_nothing_back_while_rsl_rls_reads_the_std():
    stock, ours = _pair("scalar")
    mean = torch.randn(8, 24)
    stock.update(mean)
    ours.update(mean)
    with HostReadCounter() as counter:
        stock.sample()
    assert dict(counter.waits) == {"normal": 1}      # torch.normal's std >= 0 check: a sync on a GPU
    with HostReadCounter() as counter:
        ours.sample()
    assert dict(counter.waits) == {}


def test_the_task_config_names_it():
    cfg = Go2LocoJumpPPOCfg().to_rsl_rl_dict()
    assert cfg["actor"]["distribution_cfg"]["class_name"] == SYNC_FREE_GAUSSIAN
    assert resolve_callable(SYNC_FREE_GAUSSIAN) is SyncFreeGaussianDistribution
