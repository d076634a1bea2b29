"""The gait kernel against the torch gait code it mirrors: the same clocks, pattern places, queued gaits
and contact horizons, step by step, through gait switches."""

from __future__ import annotations

import copy

import torch

from locojump.controllers.gait import GaitParameters
from locojump.controllers.gait_kernel import GaitStepKernel
from locojump.controllers.gait_sequence import GaitSequencer

TROT_06 = GaitParameters("trot", frequency=2.5, duty=0.6, offsets=(0.0, 0.5, 0.5, 0.0))
PATTERNS = (("stand",), ("trot",), ("pronk",), ("trot", "pronk"), ("stand", "trot", "pronk"))
STATE = ("phase", "frequency", "duty", "offsets", "next_frequency", "next_duty", "next_offsets", "cycles", "wrapped")


def _sequencer(n: int) -> GaitSequencer:
    seq = GaitSequencer(PATTERNS, TROT_06, 0.25, n)
    gen = torch.Generator().manual_seed(0)
    seq.reset(torch.arange(n), torch.arange(n) % len(PATTERNS), 0.19 + 0.13 * torch.rand(n, generator=gen))
    seq.clock.phase.copy_(torch.rand(n, generator=gen))      # every env somewhere inside its first cycle
    return seq


def test_the_kernel_steps_the_gaits_as_the_torch_code_does():
    n, dt, horizon_dt, entries = 10, 0.002, 0.01, 51
    torch_seq, kernel_seq = _sequencer(n), _sequencer(n)
    times = horizon_dt * torch.arange(entries)
    horizon = torch.zeros(n, entries, 4, dtype=torch.bool)
    kernel = GaitStepKernel(kernel_seq, horizon, horizon_dt)
    switches = 0
    for _ in range(1500):                                         # 3 s: several cycles of every pattern
        torch_seq.step(dt)
        kernel(dt)
        switches += int(torch_seq.clock.wrapped.sum())
        for name in STATE:
            assert torch.equal(getattr(kernel_seq.clock, name), getattr(torch_seq.clock, name)), name
        assert torch.equal(kernel_seq.position, torch_seq.position)
        assert torch.equal(horizon, torch_seq.clock.contact_horizon(times))
    assert switches >= 5 * n and len(set(torch_seq.gait.tolist())) == 3


def test_the_kernel_writes_a_strided_horizon_in_place():
    """The world hands it every 5th step of a [B, 251, 4] contact array: only those entries change."""
    seq = _sequencer(3)
    reference = copy.deepcopy(seq)
    contact = torch.ones(3, 251, 4, dtype=torch.bool)
    kernel = GaitStepKernel(seq, contact[:, ::5], 0.01)
    kernel(0.002)
    reference.step(0.002)
    assert torch.equal(contact[:, ::5], reference.clock.contact_horizon(0.01 * torch.arange(51)))
    untouched = torch.ones(251, dtype=torch.bool)
    untouched[::5] = False
    assert contact[:, untouched].all()
