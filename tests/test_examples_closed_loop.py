"""The examples that drove most of the tuning, tracked end to end on the CPU (the Warp controller makes a
whole sequence take seconds): continuous jumping and trot <-> jump transitions, 4 envs each. The bounds
are the README table's figures with a margin (4 envs start identical, so they trace one trajectory)."""

from __future__ import annotations

from pathlib import Path

import pytest

from locojump.evaluate import evaluate_sequence

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "sequences"


@pytest.mark.slow
@pytest.mark.parametrize("name, mse_max, landings", [
    ("continuous_jumping", 0.0012, 5),          # README: 0.00084 m^2, 5 landings within 6 cm
    ("trot_jump_transitions", 0.0030, 3),       # README: 0.00220 m^2
])
def test_example_completes_without_a_fall(name, mse_max, landings):
    m = evaluate_sequence(EXAMPLES / f"{name}.yaml", num_envs=4, device="cpu").metrics
    assert m["falls"] == 0 and m["completed"] == 1.0
    assert m["position_mse"] < mse_max
    assert m["qp_status_failures"] == 0 and m["overflow_worlds"] == 0
    errors = m["landing_errors"]
    assert len(errors) == landings and all(e is not None and e < 0.25 for e in errors)


def test_a_lift_off_shift_moves_the_measured_lift_offs_and_leaves_touchdowns_to_the_tracker():
    """single_pronk (trot steps, then a pronk) with the controller alone, lift-offs shifted by 0, +K and -K
    reference entries in three envs: each foot's measured lift-off (touch force falling below the threshold,
    read as the tracker's pointer then) of the trot steps comes K entries earlier / later, and the pronk's
    take-off (the last foot to leave) K earlier. A late take-off is bounded by physics (the legs cannot stay
    on the ground once the body flies), so it is only checked not to come early. The tracker never skips
    reference: its skip rule waits for a reference touchdown within touchdown_window entries, and the
    shortest swing here (40) outlasts that window plus K."""
    import torch

    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2
    from locojump.reference import ReferenceLibrary, build_reference, load_sequence

    K = 8
    library = ReferenceLibrary.from_references([build_reference(load_sequence(EXAMPLES / "single_pronk.yaml"))])
    world = TrackedGo2(library, SimConfig(num_envs=3, device="cpu", overflow="warn"))
    contact = library.contact[0, : int(library.lengths[0])]
    swings = []
    for leg in range(4):
        flags, lengths = torch.unique_consecutive(contact[:, leg], return_counts=True)
        swings += lengths[~flags].tolist()
    assert min(swings) > world.tracking.touchdown_window + K, swings
    world.reset()
    world.liftoff_shift.copy_(torch.tensor([0, K, -K], dtype=torch.int32))
    threshold = world.tracking.contact_threshold
    touching = world.foot_touch_force > threshold
    lift_offs = [[[] for _ in range(4)] for _ in range(3)]      # [env][leg]: pointer at each lift-off
    skipped = torch.zeros(3, dtype=torch.bool)
    for _ in range(960):                                         # past the pronk's take-off at entry 895
        before = world.tracker.ptr.clone()
        world.step(1)
        skipped |= world.tracker.ptr > before + 1
        now = world.foot_touch_force > threshold
        for env, leg in (touching & ~now).nonzero().tolist():
            lift_offs[env][leg].append(int(before[env]))
        touching = now
    assert not skipped.any()
    plain, early, late = (torch.tensor(env) for env in lift_offs)   # [4 legs, 3 trot lift-offs + the pronk's]
    assert plain.shape == early.shape == late.shape == (4, 4), lift_offs
    assert ((plain[:, :3] - early[:, :3] - K).abs() <= 2).all(), lift_offs
    assert ((late[:, :3] - plain[:, :3] - K).abs() <= 2).all(), lift_offs
    take_off = {name: int(x[:, 3].max()) for name, x in (("plain", plain), ("early", early), ("late", late))}
    assert abs(take_off["plain"] - take_off["early"] - K) <= 2 and take_off["late"] >= take_off["plain"], take_off
