"""Periodic gait schedules (trot, pronk, stand) and contact timing read from a reference horizon."""

from __future__ import annotations

import pytest
import torch

from locojump.controllers.gait import (
    PRONK,
    STAND,
    TROT,
    ContactTiming,
    GaitParameters,
    PeriodicGait,
    ReferenceContactSchedule,
    contact_from_phase,
    contact_timing_from_horizon,
    gait_phase_step,
    liftoff_shifted_flags,
    progress_from_times,
    shift_liftoff,
)

FL, FR, RL, RR = range(4)
STEPS_PER_CYCLE = 1000


def one_cycle(gait, num_envs: int = 3):
    """Contact [T,B,4] and swing progress [T,B,4] sampled over one gait cycle, envs at staggered phases."""
    scheduler = PeriodicGait(gait, num_envs, dtype=torch.float64)
    scheduler.phase = torch.linspace(0.0, 0.6, num_envs, dtype=torch.float64)
    dt = 1.0 / (gait.frequency * STEPS_PER_CYCLE)
    contacts, progress = [], []
    for _ in range(STEPS_PER_CYCLE):
        schedule = scheduler.step(dt)
        contacts.append(schedule.contact)
        progress.append(schedule.swing_progress)
    return torch.stack(contacts), torch.stack(progress), scheduler


def test_phase_step_wraps_and_scales_with_frequency():
    phase = torch.tensor([0.0, 0.9, 0.5])
    stepped = gait_phase_step(phase, 0.1, torch.tensor([2.0, 2.0, 1.0]))
    torch.testing.assert_close(stepped, torch.tensor([0.2, 0.1, 0.6]))
    assert ((stepped >= 0) & (stepped < 1)).all()


def test_trot_moves_diagonal_pairs_together_and_opposite():
    contacts, _, _ = one_cycle(TROT)
    assert torch.equal(contacts[..., FL], contacts[..., RR])
    assert torch.equal(contacts[..., FR], contacts[..., RL])
    # with duty 0.5 exactly one diagonal pair is down at any time
    assert torch.equal(contacts[..., FL], ~contacts[..., FR])


def test_duty_factor_is_the_stance_fraction_of_a_cycle():
    for gait in (TROT, PRONK):
        contacts, _, _ = one_cycle(gait)
        fraction = contacts.double().mean(dim=0)
        torch.testing.assert_close(fraction, torch.full_like(fraction, gait.duty), atol=2.0 / STEPS_PER_CYCLE,
                                   rtol=0)
    phase = torch.linspace(0, 1, 2001, dtype=torch.float64)[:-1]
    schedule = contact_from_phase(phase, torch.tensor([0.0, 0.25, 0.5, 0.75]), 0.7, 2.0)
    torch.testing.assert_close(schedule.contact.double().mean(0), torch.full((4,), 0.7, dtype=torch.float64),
                               atol=1e-3, rtol=0)


def test_pronk_moves_all_four_legs_together():
    contacts, _, _ = one_cycle(PRONK)
    for leg in (FR, RL, RR):
        assert torch.equal(contacts[..., leg], contacts[..., FL])
    assert contacts.any() and not contacts.all()


def test_stand_never_swings():
    contacts, progress, scheduler = one_cycle(STAND)
    assert contacts.all()
    assert (progress == 0).all()
    assert (scheduler.schedule().swing_duration == 0).all()


def test_swing_progress_runs_from_zero_to_one_during_each_swing():
    contacts, progress, _ = one_cycle(TROT, num_envs=1)
    leg_progress = progress[:, 0, FL]
    swinging = ~contacts[:, 0, FL]
    assert swinging.any()
    assert (leg_progress[~swinging] == 0).all()
    inside = leg_progress[swinging]
    assert ((inside >= 0) & (inside <= 1)).all()
    assert inside.min() < 0.01 and inside.max() > 0.99
    # monotone within one contiguous swing: roll so the cycle starts at the first swing sample
    first = int(torch.nonzero(swinging)[0])
    rolled = torch.roll(leg_progress, -first)[: int(swinging.sum())]
    assert (rolled[1:] >= rolled[:-1]).all()


def test_durations_follow_frequency_and_duty():
    phase = torch.tensor([0.1, 0.7])
    schedule = contact_from_phase(phase, torch.tensor(TROT.offsets), TROT.duty, torch.tensor([2.0, 4.0]))
    torch.testing.assert_close(schedule.stance_duration, torch.tensor([[0.25] * 4, [0.125] * 4]))
    torch.testing.assert_close(schedule.swing_duration, torch.tensor([[0.25] * 4, [0.125] * 4]))
    # phase 0.1: FL, RR in stance, FR, RL 60 % through a swing (leg phase 0.6, duty 0.5)
    assert schedule.contact[0].tolist() == [True, False, False, True]
    torch.testing.assert_close(schedule.swing_progress[0], torch.tensor([0.0, 0.2, 0.2, 0.0]))


def test_contact_timing_from_horizon():
    dt = 0.02
    # legs: FL stance 3 steps, swing 4, stance again; FR swing 2 then stance to the end;
    # RL stance the whole horizon; RR swing 5 then stance 2 then swing
    columns = [
        [1, 1, 1, 0, 0, 0, 0, 1, 1, 1],
        [0, 0, 1, 1, 1, 1, 1, 1, 1, 1],
        [1] * 10,
        [0, 0, 0, 0, 0, 1, 1, 0, 0, 0],
    ]
    horizon = torch.tensor(columns, dtype=torch.bool).T[None]  # [1, H, 4]
    timing = contact_timing_from_horizon(horizon, dt)
    assert isinstance(timing, ContactTiming)
    assert timing.contact[0].tolist() == [True, False, True, False]
    torch.testing.assert_close(timing.time_to_switch[0], torch.tensor([3, 2, 10, 5]) * dt)
    assert timing.switches_in_horizon[0].tolist() == [True, True, False, True]
    torch.testing.assert_close(timing.next_state_duration[0], torch.tensor([4, 8, 0, 2]) * dt)
    assert timing.next_state_complete[0].tolist() == [True, False, False, True]


def test_progress_from_times_is_safe_at_zero():
    progress = progress_from_times(torch.tensor([0.0, 0.1, 0.3]), torch.tensor([0.0, 0.3, 0.0]))
    torch.testing.assert_close(progress, torch.tensor([0.0, 0.25, 1.0]))


def test_reference_schedule_counts_swing_progress():
    """A 5-step swing seen through a sliding horizon: progress 0, 0.2, ..., 0.8, full duration each step."""
    dt = 0.02
    timeline = torch.tensor([1] * 3 + [0] * 5 + [1] * 20, dtype=torch.bool)
    schedule = ReferenceContactSchedule(num_envs=1, dtype=torch.float64)
    seen = []
    for t in range(8):
        window = timeline[t:t + 10]
        horizon = window[None, :, None].expand(1, 10, 4)
        seen.append(schedule.update(horizon, dt, dt))
    for k, step in enumerate(seen[3:8]):
        assert not step.contact[0, 0]
        assert step.swing_progress[0, 0].item() == pytest.approx(k / 5)
        assert step.swing_duration[0, 0].item() == pytest.approx(5 * dt)
    # in stance before the swing, the coming swing lasts 5 steps and the stance 3
    assert seen[0].contact[0, 0] and seen[0].swing_duration[0, 0].item() == pytest.approx(5 * dt)
    assert seen[0].stance_duration[0, 0].item() == pytest.approx(3 * dt)


# ---- switching gaits (the no-reference scheduler)
TROT_06 = GaitParameters("trot", frequency=2.5, duty=0.6, offsets=(0.0, 0.5, 0.5, 0.0))


def _params(gait: GaitParameters, n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    f64 = dict(dtype=torch.float64)
    return (torch.full((n,), gait.frequency, **f64), torch.full((n,), gait.duty, **f64),
            torch.tensor(gait.offsets, **f64).expand(n, 4))


def test_a_gait_asked_for_mid_cycle_starts_when_the_cycle_ends():
    """Closed form: from phase p0 the running trot lasts (1 - p0)/f more, then the pronk runs from phase 0.
    The request comes a third of the way into the cycle; the stepped schedule matches the closed form at
    every step, and the cycle counter moves once, at the cycle's end."""
    phase0, dt = 0.3037, 0.001                # no leg's switch falls on a step: no rounding ties
    clock = PeriodicGait(TROT_06, 1, dtype=torch.float64)
    clock.phase.fill_(phase0)
    pronk = GaitParameters("pronk", frequency=1.0 / 0.5, duty=0.5, offsets=(0.0,) * 4)
    t_end = (1.0 - phase0) / TROT_06.frequency                      # 0.2785 s
    for k in range(1, 600):
        if k == 100:
            clock.set_next(*_params(pronk, 1))
        schedule = clock.step(dt)
        t = k * dt
        if t < t_end - 1e-9:
            expected = contact_from_phase(torch.tensor([phase0 + t * TROT_06.frequency], dtype=torch.float64),
                                          torch.tensor(TROT_06.offsets), TROT_06.duty, TROT_06.frequency)
        else:
            expected = contact_from_phase(torch.tensor([(t - t_end) * pronk.frequency], dtype=torch.float64),
                                          torch.zeros(4), pronk.duty, pronk.frequency)
        assert torch.equal(schedule.contact, expected.contact), t
        torch.testing.assert_close(schedule.swing_progress, expected.swing_progress, atol=1e-9, rtol=0)
        assert int(clock.cycles) == (t >= t_end)
    assert not clock.schedule().contact.any()    # 0.32 s into the pronk: all four feet in its flight


def test_contact_horizon_is_what_stepping_the_clock_gives_through_a_switch():
    clock = PeriodicGait(TROT_06, 3, dtype=torch.float64)
    clock.phase.copy_(torch.tensor([0.0, 0.55, 0.9], dtype=torch.float64))
    clock.set_next(*_params(STAND, 3))
    dt = 0.01
    horizon = clock.contact_horizon(dt * torch.arange(60, dtype=torch.float64))
    stepped = [clock.schedule().contact]
    for _ in range(59):
        stepped.append(clock.step(dt).contact)
    assert torch.equal(horizon, torch.stack(stepped, dim=1))
    assert horizon[:, -1].all()              # 0.59 s on, every env is standing (its trot cycle ended)


def _edges(flags: torch.Tensor) -> tuple[list[int], list[int]]:
    """(lift-off, touchdown) entries of a [T] flag sequence: where True -> False and False -> True."""
    f = flags.int()
    change = f[1:] - f[:-1]
    return ((change == -1).nonzero().flatten() + 1).tolist(), ((change == 1).nonzero().flatten() + 1).tolist()


def test_shifted_lift_off_comes_exactly_k_entries_earlier_or_later_and_touchdowns_stay():
    # per leg: stance and swing runs of 55-130 entries (references' are >= 50), starting in either state
    T, B = 900, 7
    gen = torch.Generator().manual_seed(4)
    contact = torch.zeros(T, 4, dtype=torch.bool)
    for leg in range(4):
        edges = torch.cumsum(torch.randint(55, 130, (16,), generator=gen), 0)
        contact[:, leg] = (torch.searchsorted(edges, torch.arange(T), right=True) % 2) == leg % 2
    shifts = torch.tensor([0, 1, 7, 20, -1, -9, -20])
    shifted = shift_liftoff(contact.expand(B, T, 4), shifts)
    for b, k in enumerate(shifts.tolist()):
        for leg in range(4):
            lift, touch = _edges(contact[:, leg])
            lift_k, touch_k = _edges(shifted[b, :, leg])
            assert touch_k == touch, (k, leg)
            # a lift-off moved before entry 1 or past the end leaves the sequence (the end is clamped)
            assert lift_k == [t - k for t in lift if 0 < t - k < T], (k, leg)
    assert len(_edges(contact[:, 0])[0]) >= 3


def test_shifted_flags_and_or_by_the_sign_of_the_shift():
    now = torch.tensor([[True, True, False, False]] * 2)
    ahead = torch.tensor([[True, False, True, False]] * 2)
    out = liftoff_shifted_flags(now, ahead, torch.tensor([3, -3], dtype=torch.int32))
    assert out.tolist() == [[True, False, False, False], [True, True, True, False]]
    assert torch.equal(shift_liftoff(now[:, None].expand(2, 5, 4), torch.zeros(2, dtype=torch.int64)),
                       now[:, None].expand(2, 5, 4))
