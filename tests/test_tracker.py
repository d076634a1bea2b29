"""ReferenceLibrary padding and ReferenceTracker: gathers against direct indexing, hold/skip rule."""

import numpy as np
import pytest
import torch

from locojump.reference.builder import Reference
from locojump.reference.library import ACC, OMEGA, POS, RPY, VEL, ReferenceLibrary
from locojump.reference.terrain import Terrain
from locojump.reference.tracker import ReferenceTracker


def _ref(contact: np.ndarray, offset: float = 0.0, n_blocks: int = 1) -> Reference:
    T = len(contact)
    t = 0.002 * np.arange(T)
    pos = np.stack([t + offset, np.zeros(T), 0.3 + 0.01 * np.sin(t)], 1)
    vel = np.stack([np.ones(T), np.zeros(T), 0.01 * np.cos(t)], 1)
    blocks = np.array([[i, i + 1.0, 0.1 * i] for i in range(n_blocks)])
    return Reference(dt=0.002, t=t, pos=pos, vel=vel, acc=np.full((T, 3), 0.5), rpy=np.zeros((T, 3)),
                     omega=np.zeros((T, 3)), contact=np.asarray(contact, bool), segment=np.zeros(T, int),
                     segments=[], terrain=Terrain(blocks))


def _jump_contacts(T=100, lo=30, td=60):
    c = np.ones((T, 4), bool)
    c[lo:td] = False
    return c


def test_library_padding_and_slices():
    a, b = _ref(_jump_contacts(100), 0.0, 2), _ref(_jump_contacts(60, 10, 40), 5.0, 3)
    lib = ReferenceLibrary.from_references([a, b])
    assert lib.states.shape == (2, 100, 15) and lib.contact.shape == (2, 100, 4)
    assert lib.lengths.tolist() == [100, 60]
    s = lib.states[1].numpy()
    assert np.allclose(s[:60, POS], b.pos) and np.allclose(s[:60, VEL], b.vel)
    assert np.allclose(s[:60, ACC], 0.5)
    assert not s[:, RPY].any() and not s[:, OMEGA].any()
    assert np.allclose(s[60:], s[59]) and (lib.contact[1, 60:] == lib.contact[1, 59]).all()
    assert lib.terrain.shape == (2, 3, 3) and lib.terrain_mask.tolist() == [[True, True, False], [True] * 3]
    assert np.allclose(lib.terrain[0, :2].numpy(), a.terrain.blocks)


def _tracker(contacts_list, **kw):
    lib = ReferenceLibrary.from_references([_ref(c, 10.0 * i) for i, c in enumerate(contacts_list)])
    return lib, ReferenceTracker(lib, len(contacts_list), "cpu", **kw)


def test_current_and_horizon_against_direct_indexing():
    lib, tr = _tracker([_jump_contacts(100), _jump_contacts(80, 20, 50)], horizon_steps=4, horizon_spacing=7)
    tr.ref[:] = torch.tensor([1, 0])
    tr.ptr[:] = torch.tensor([5, 90])
    cur = tr.current()
    assert torch.equal(cur["state"][0], lib.states[1, 5]) and torch.equal(cur["state"][1], lib.states[0, 90])
    states, contact = tr.horizon()
    assert states.shape == (2, 4, 15) and contact.shape == (2, 4, 4)
    for i, (r, p) in enumerate([(1, 5), (0, 90)]):
        for k in range(4):
            idx = min(p + 7 * (k + 1), int(lib.lengths[r]) - 1)
            assert torch.equal(states[i, k], lib.states[r, idx])
            assert torch.equal(contact[i, k], lib.contact[r, idx])


def test_plain_advance_and_done():
    _, tr = _tracker([_jump_contacts(100)], touchdown_window=5)
    foot = torch.ones(1, 4, dtype=torch.bool)
    tr.advance(10, ~foot)   # in stance in the reference, robot feet up: no touchdown pending -> plain
    assert tr.ptr.item() == 10
    tr.ptr[:] = 95
    tr.advance(10, foot)
    assert tr.done.item() and tr.current()["step"].item() == 99


def test_hold_at_late_touchdown_for_at_most_window():
    _, tr = _tracker([_jump_contacts(100, 30, 60)], touchdown_window=8)
    up = torch.zeros(1, 4, dtype=torch.bool)
    tr.ptr[:] = 55
    tr.advance(3, up)
    assert tr.ptr.item() == 58
    tr.advance(3, up)               # reference touchdown at 60, robot still in the air: held at 60
    assert tr.ptr.item() == 60
    tr.advance(3, up)
    assert tr.ptr.item() == 60      # lag 1 + 3 = 4
    tr.advance(3, up)
    assert tr.ptr.item() == 60      # lag 7
    tr.advance(3, up)               # only 1 step of hold left: 60 + 3 - 1 = 62 (8 behind time)
    assert tr.ptr.item() == 62
    assert tr.lag.item() == 0


def test_hold_released_by_touchdown():
    _, tr = _tracker([_jump_contacts(100, 30, 60)], touchdown_window=20)
    tr.ptr[:] = 58
    tr.advance(4, torch.zeros(1, 4, dtype=torch.bool))
    assert tr.ptr.item() == 60
    tr.advance(4, torch.ones(1, 4, dtype=torch.bool))
    assert tr.ptr.item() == 64


def test_skip_on_early_touchdown_within_window():
    _, tr = _tracker([_jump_contacts(100, 30, 60)] * 2, touchdown_window=10)
    down = torch.ones(2, 4, dtype=torch.bool)
    tr.ptr[:] = torch.tensor([46, 40])
    tr.advance(4, down)             # env 0 at 50 with touchdown 10 ahead: skip to 60; env 1 at 44: 16 ahead
    assert tr.ptr.tolist() == [60, 44]
    up = torch.zeros(2, 4, dtype=torch.bool)
    tr.ptr[:] = torch.tensor([46, 46])
    tr.advance(4, up)               # robot in the air as the reference: plain advance
    assert tr.ptr.tolist() == [50, 50]


def test_trot_per_leg_hold():
    c = np.zeros((100, 4), bool)
    c[:, [0, 3]] = True
    c[40:, [1, 2]] = True           # FR, RL touch down at 40
    _, tr = _tracker([c], touchdown_window=10)
    tr.ptr[:] = 36
    foot = torch.tensor([[True, False, True, True]])  # FR still up
    tr.advance(6, foot)
    assert tr.ptr.item() == 40


def test_reset_subset_and_random_start():
    lib, tr = _tracker([_jump_contacts(100), _jump_contacts(50, 10, 20), _jump_contacts(70)])
    tr.ptr[:] = 7
    g = torch.Generator().manual_seed(0)
    tr.reset(torch.tensor([0, 2]), random_start=True, generator=g)
    assert tr.ptr[1].item() == 7 and tr.ref[1].item() == 0
    L = lib.lengths[tr.ref[[0, 2]]]
    assert ((tr.ptr[[0, 2]] >= 0) & (tr.ptr[[0, 2]] < L)).all()
    g2 = torch.Generator().manual_seed(0)
    _, tr2 = _tracker([_jump_contacts(100), _jump_contacts(50, 10, 20), _jump_contacts(70)])
    tr2.reset(torch.tensor([0, 2]), random_start=True, generator=g2)
    assert torch.equal(tr.ref, tr2.ref) and torch.equal(tr.ptr[[0, 2]], tr2.ptr[[0, 2]])
    tr.reset(torch.tensor([1]), random_start=False, generator=g)
    assert tr.ptr[1].item() == 0


def test_random_start_is_in_a_stance_and_covers_it():
    # flight 30..60 and a one-foot swing 80..90: a standing robot cannot start there
    c = np.ones((120, 4), bool)
    c[30:60] = False
    c[80:90, 1:] = False
    lib, tr = _tracker([c])
    B = 4096
    tr = ReferenceTracker(lib, B, "cpu", horizon_steps=2, horizon_spacing=5, touchdown_window=10)
    tr.reset(torch.arange(B), random_start=True, generator=torch.Generator().manual_seed(3))
    ptr = tr.ptr.numpy()
    assert c[ptr].sum(-1).min() >= 2
    # uniform over the 80 stance steps of [0, 119): each of the three stance stretches gets its share
    for lo, hi in ((0, 30), (60, 80), (90, 119)):
        share = ((ptr >= lo) & (ptr < hi)).mean()
        assert abs(share - (hi - lo) / 79.0) < 0.04, (lo, hi, share)


def test_large_batch_gather():
    lib, _ = _tracker([_jump_contacts(100), _jump_contacts(80, 20, 50), _jump_contacts(60, 5, 30)])
    B = 16384
    tr = ReferenceTracker(lib, B, "cpu", horizon_steps=10, horizon_spacing=5, touchdown_window=10)
    g = torch.Generator().manual_seed(1)
    tr.reset(torch.arange(B), random_start=True, generator=g)
    states, contact = tr.horizon()
    assert states.shape == (B, 10, 15) and contact.shape == (B, 10, 4)
    i = torch.randint(0, B, (64,), generator=g)
    k = (tr.ptr[i, None] + 5 * torch.arange(1, 11)).minimum(lib.lengths[tr.ref[i]][:, None] - 1)
    assert torch.equal(states[i], lib.states[tr.ref[i][:, None], k])
    tr.advance(2, torch.ones(B, 4, dtype=torch.bool))
    assert tr.current()["state"].shape == (B, 15)


def test_invalid_args():
    lib, _ = _tracker([_jump_contacts(100)])
    with pytest.raises(ValueError):
        ReferenceTracker(lib, 0)


def test_library_from_sampled_sequences_batched():
    lib = ReferenceLibrary.sample(4, seed=5)
    assert lib.states.shape[0] == 4 and lib.states.shape[2] == 15 and lib.dt == 0.002
    assert int(lib.lengths.max()) == lib.states.shape[1]
    for i in range(4):
        L = int(lib.lengths[i])
        # all references start at stance height, at rest, on all four feet
        assert lib.contact[i, 0].all() and torch.allclose(lib.states[i, 0, VEL], torch.zeros(3), atol=1e-6)
        assert torch.isfinite(lib.states[i, :L]).all()
    assert lib.terrain_mask.any(1).all()


def test_a_smaller_library_is_the_first_references_of_a_larger_one_of_the_same_seed():
    """`play` samples only as many references as it has envs, which must then be the training library's
    first ones: a library is a prefix of its seed's sequence of references."""
    small, large = ReferenceLibrary.sample(2, seed=5), ReferenceLibrary.sample(4, seed=5)
    assert small.segments == large.segments[:2]
    n = int(small.lengths.max())
    assert torch.equal(small.states, large.states[:2, :n]) and torch.equal(small.lengths, large.lengths[:2])


def _trot_contacts(T=400, period=40, seed=0):
    """A diagonal trot with a flight gap and random-length phases, so holds and skips both happen."""
    rng = np.random.default_rng(seed)
    c = np.ones((T, 4), bool)
    t = 0
    while t < T:
        half = int(rng.integers(period // 4, period // 2))
        c[t:t + half, [0, 3]] = False
        c[t + half:t + 2 * half, [1, 2]] = False
        if rng.random() < 0.3:
            c[t + 2 * half:t + 2 * half + 5] = False          # a short flight
        t += 2 * half + 5
    return c


def test_warp_kernel_advance_is_the_torch_rule():
    """The Warp twin of `advance` (one launch per physics step) against the torch ops, step by step, on
    three references and random foot contacts (late, early and on-time touchdowns, flights)."""
    contacts = [_trot_contacts(400, seed=s) for s in range(3)]
    lib = ReferenceLibrary.from_references([_ref(c, 10.0 * i) for i, c in enumerate(contacts)])
    n = 12
    torch_rule = ReferenceTracker(lib, n, "cpu", touchdown_window=7, kernel=False)
    kernel = ReferenceTracker(lib, n, "cpu", touchdown_window=7, kernel=True)
    gen = torch.Generator().manual_seed(3)
    ids = torch.arange(n)
    for tr in (torch_rule, kernel):
        tr.reset(ids, random_start=True, generator=torch.Generator().manual_seed(1))
    assert torch.equal(torch_rule.ref, kernel.ref) and torch.equal(torch_rule.ptr, kernel.ptr)
    holds = skips = 0
    for step in range(300):
        ref_now = torch_rule.contact[torch_rule.ref, torch_rule._clamped(torch_rule.ptr)]
        # feet follow the reference, but a quarter of them are wrong at any step
        foot = ref_now ^ (torch.rand(n, 4, generator=gen) < 0.25)
        before = torch_rule.ptr.clone()
        steps = 1 + step % 5
        torch_rule.advance(steps, foot)
        kernel.advance(steps, foot)
        assert torch.equal(torch_rule.ptr, kernel.ptr), step
        assert torch.equal(torch_rule.lag, kernel.lag) and torch.equal(torch_rule.pending, kernel.pending)
        holds += int((torch_rule.ptr < before + steps).sum())
        skips += int((torch_rule.ptr > before + steps).sum())
    assert holds > 50 and skips > 50


def test_reference_time_shift_is_the_skip_and_the_hold_of_the_rule():
    """metrics.reference_time_shift reads the hold/skip rule's outcome off the pointer: an early touchdown
    10 steps ahead skips 10 steps; a late one holds the pointer at the touchdown; on the plan's timing
    both are zero."""
    from locojump.metrics import reference_time_shift

    dt = 0.002
    _, tr = _tracker([_jump_contacts(100, 30, 60)] * 3, touchdown_window=10)
    tr.ptr[:] = torch.tensor([46, 56, 10])
    before = tr.ptr.clone()
    feet = torch.tensor([[True] * 4, [False] * 4, [True] * 4])
    tr.advance(4, feet)   # env 0 lands early (50 -> skip to 60), env 1 still in the air (held at 60), env 2 stands
    assert tr.ptr.tolist() == [60, 60, 14]
    skipped, held = reference_time_shift(before, tr.ptr, 4, dt)
    assert skipped.tolist() == pytest.approx([10 * dt, 0.0, 0.0])
    assert held.tolist() == pytest.approx([0.0, 0.0, 0.0])    # env 1 moved 4 to the touchdown: on time so far
    before = tr.ptr.clone()
    tr.advance(4, feet)   # env 1 still in the air: held at 60 for all 4 steps
    skipped, held = reference_time_shift(before, tr.ptr, 4, dt)
    assert tr.ptr.tolist() == [64, 60, 18]
    assert held.tolist() == pytest.approx([0.0, 4 * dt, 0.0]) and skipped.tolist() == pytest.approx([0.0] * 3)
