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
