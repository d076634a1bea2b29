"""The no-reference gait sequencer: each env runs its pattern cycle by cycle, a whole cycle of each gait,
with the pronk's flight per env; bad patterns are one-line errors."""

from __future__ import annotations

import pytest
import torch

from locojump.controllers.gait import GaitParameters
from locojump.controllers.gait_sequence import PRONK, STAND, TROT, GaitSequencer

TROT_06 = GaitParameters("trot", frequency=2.5, duty=0.6, offsets=(0.0, 0.5, 0.5, 0.0))
STANCE = 0.25


def _runs(values: torch.Tensor) -> list[tuple[int, int]]:
    """(value, length) of each run of equal values, in order."""
    values, counts = torch.unique_consecutive(values, return_counts=True)
    return list(zip(values.tolist(), counts.tolist(), strict=True))


def test_each_env_runs_its_pattern_one_whole_cycle_per_gait():
    """Env 0 alternates trot and pronk (flight 0.2 s), env 1 pronks only (flight 0.3 s), env 2 stands then
    trots. Read every 1 ms, each gait runs for exactly its cycle (to the step, float32 rounding aside):
    trot 0.4 s, stand 0.4 s (the trot's rate), pronk stance + flight."""
    seq = GaitSequencer((("trot", "pronk"), ("pronk",), ("stand", "trot")), TROT_06, STANCE, 3)
    seq.reset(torch.arange(3), torch.tensor([0, 1, 2]), torch.tensor([0.2, 0.3, 0.25]))
    assert seq.gait.tolist() == [TROT, PRONK, STAND] and seq.next_gait.tolist() == [PRONK, PRONK, TROT]
    dt = 0.001
    gaits, cycles = [], []
    for _ in range(2000):
        gaits.append(seq.gait.clone())
        cycles.append(seq.clock.cycles.clone())
        seq.step(dt)
    gaits, cycles = torch.stack(gaits), torch.stack(cycles)                     # [T, 3]
    for env, expected in ((0, [(TROT, 0.4), (PRONK, 0.45), (TROT, 0.4), (PRONK, 0.45)]),
                          (1, [(PRONK, 0.55)] * 3),
                          (2, [(STAND, 0.4), (TROT, 0.4)] * 2 + [(STAND, 0.4)])):
        # a run of one gait is one cycle: split the gait sequence at the cycle ends
        per_cycle = [(int(gaits[cycles[:, env] == c, env][0]), int((cycles[:, env] == c).sum()))
                     for c in range(len(expected))]
        for (gait, n), (want, duration) in zip(per_cycle, expected, strict=True):
            assert gait == want and abs(n - duration / dt) <= 1, (env, per_cycle)


def test_a_pronk_cycle_has_its_stance_then_all_four_feet_in_flight():
    seq = GaitSequencer((("pronk",),), TROT_06, STANCE, 1)
    seq.reset(torch.arange(1), torch.tensor([0]), torch.tensor([0.3]))
    contacts = []
    for _ in range(550):
        contacts.append(seq.clock.schedule().contact[0])
        seq.step(0.001)
    contacts = torch.stack(contacts)                                            # [T, 4]
    assert (contacts == contacts[:, :1]).all()                                  # the four legs together
    runs = _runs(contacts[:, 0])
    assert [v for v, _ in runs] == [True, False] and abs(runs[0][1] - 250) <= 1 and sum(n for _, n in runs) == 550


@pytest.mark.parametrize("patterns, message", [
    ((), "at least one pattern"),
    ((("trot", "gallop"),), "names 'gallop'; allowed: stand, trot, pronk"),
    (((),), "pattern 0 must be a non-empty tuple"),
    (("trot",), "pattern 0 must be a non-empty tuple"),
])
def test_bad_patterns_are_one_line_errors(patterns, message):
    with pytest.raises(ValueError, match=message) as err:
        GaitSequencer(patterns, TROT_06, STANCE, 1)
    assert "\n" not in str(err.value)
