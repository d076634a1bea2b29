"""The policy-to-residual map of each action space, against its closed form (action_spaces.py)."""

import pytest
import torch

from locojump import LEG_NAMES
from locojump.envs.action_spaces import (
    RESIDUAL_SIZE,
    liftoff_scale,
    liftoff_shift,
    num_liftoff_outputs,
    residual_map,
)
from locojump.envs.go2_locojump_config import Go2LocoJumpCfg


def _control(space: str):
    control = Go2LocoJumpCfg().control
    control.action_space = space
    (control.delta_pos, control.delta_rpy, control.delta_vel, control.delta_omega, control.delta_feet,
     control.delta_feet_z) = (0.05, 0.1, 0.3, 0.5, 0.07, 0.02)
    return control


def test_full_space_scales_each_entry_by_its_delta():
    action = torch.randn(5, RESIDUAL_SIZE, generator=torch.Generator().manual_seed(0))
    residual = action @ residual_map(_control("full")).T
    scales = torch.tensor([0.05] * 3 + [0.1] * 3 + [0.3] * 3 + [0.5] * 3 + [0.07, 0.07, 0.02] * 4)
    torch.testing.assert_close(residual, action * scales, rtol=0, atol=0)


def test_sagittal_space_moves_only_the_x_z_plane_and_mirrors_the_feet():
    action = torch.randn(5, 10, generator=torch.Generator().manual_seed(1))
    m = residual_map(_control("sagittal"))
    assert m.shape == (RESIDUAL_SIZE, 10)
    residual = action @ m.T
    state, feet = residual[:, :12].reshape(5, 4, 3), residual[:, 12:].reshape(5, 4, 3)   # (pos, rpy, vel, omega)
    # x, z of pos and vel; pitch of rpy and omega
    expected_state = torch.zeros(5, 4, 3)
    expected_state[:, 0, 0], expected_state[:, 0, 2] = 0.05 * action[:, 0], 0.05 * action[:, 1]
    expected_state[:, 1, 1] = 0.1 * action[:, 2]
    expected_state[:, 2, 0], expected_state[:, 2, 2] = 0.3 * action[:, 3], 0.3 * action[:, 4]
    expected_state[:, 3, 1] = 0.5 * action[:, 5]
    torch.testing.assert_close(state, expected_state, rtol=0, atol=0)
    legs = {name: feet[:, i] for i, name in enumerate(LEG_NAMES)}
    for pair, (cx, cz) in ((("FL", "FR"), (6, 7)), (("RL", "RR"), (8, 9))):
        for leg in pair:
            expected = torch.stack([0.07 * action[:, cx], torch.zeros(5), 0.02 * action[:, cz]], -1)
            torch.testing.assert_close(legs[leg], expected, rtol=0, atol=0)


def test_unknown_action_space_is_refused_with_the_allowed_ones():
    with pytest.raises(ValueError, match="action_space 'planar' is unknown; allowed: full, sagittal"):
        residual_map(_control("planar"))


def test_the_lift_off_output_is_a_last_zero_column_and_rounds_to_reference_entries():
    for space, outputs in (("full", 24), ("sagittal", 10)):
        control = _control(space)
        plain = residual_map(control)
        control.delta_liftoff = 0.02
        m = residual_map(control)
        assert m.shape == (RESIDUAL_SIZE, outputs + 1) and num_liftoff_outputs(control) == 1
        assert torch.equal(m[:, :-1], plain) and not m[:, -1].any()
    assert liftoff_scale(control, 0.002) == pytest.approx(10.0)
    shift = liftoff_shift(torch.tensor([0.0, 0.26, -0.26, 1.0, -1.0, 0.04]), 10.0)
    assert shift.dtype == torch.int32 and shift.tolist() == [0, 3, -3, 10, -10, 0]
    assert liftoff_scale(_control("full"), 0.002) == 0.0          # off by default: no extra output
    assert num_liftoff_outputs(_control("full")) == 0


@pytest.mark.parametrize("delta, clip", [(-0.01, 1.0), (0.041, 1.0), (0.03, 2.0), (float("nan"), 1.0)])
def test_a_lift_off_scale_beyond_20_entries_or_negative_is_one_clear_error(delta, clip):
    control = _control("full")
    control.delta_liftoff, control.action_clip = delta, clip
    with pytest.raises(ValueError, match=r"cfg.control.delta_liftoff .* out of range; allowed: 0 \(off\) to "
                                         rf"{0.04 / clip:.4g} s \(at most 20 reference entries"):
        liftoff_scale(control, 0.002)
