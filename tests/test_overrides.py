"""`train.py --set KEY=VALUE`: fields of the env and PPO configs set by dotted path, type-checked, with
one-line errors that say what is allowed."""

import pytest

from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg
from locojump.errors import LocoJumpError
from locojump.training.overrides import apply_overrides


def test_fields_of_both_configs_and_of_the_controller_dataclass_are_set():
    env_cfg, train_cfg = Go2LocoJumpCfg(), Go2LocoJumpPPOCfg()
    done = apply_overrides(env_cfg, train_cfg, [
        "rewards.tracking_sigma.pos=0.0025", "rewards.tracking_weights.pos=[1, 1, 2]",
        "algorithm.entropy_coef=0.01", "controller.swing.kp=70", "env.compile_backend=inductor", "seed=3",
        "curriculum.enabled=false"])
    assert done[0] == "rewards.tracking_sigma.pos" and len(done) == 7
    assert env_cfg.rewards.tracking_sigma.pos == 0.0025
    assert env_cfg.rewards.tracking_weights.pos == (1.0, 1.0, 2.0)   # a tuple stays a tuple
    assert train_cfg.algorithm.entropy_coef == 0.01 and train_cfg.seed == 3
    assert env_cfg.controller.swing.kp == 70.0 and env_cfg.controller.swing.kd == Go2LocoJumpCfg().controller.swing.kd
    assert env_cfg.env.compile_backend == "inductor" and env_cfg.curriculum.enabled is False
    fresh = Go2LocoJumpCfg()                                      # class defaults untouched
    assert fresh.rewards.tracking_sigma.pos == Go2LocoJumpCfg.rewards.tracking_sigma.pos != 0.0025
    assert fresh.controller.swing.kp != 70.0


@pytest.mark.parametrize(("item", "message"), [
    ("rewards.tracking_sigma.pos=abc", "expected a number, got 'abc'"),
    ("rewards.nope=1", "rewards has no field 'nope'; it has scales, tracking_sigma, tracking_weights"),
    ("nosection.x=1", "'nosection' is no section of the env or PPO config; sections: algorithm, control"),
    ("rewards.scales=3", "that is a section"),
    ("rewards.tracking_weights.pos=[1, 1]", "expected a list of 3 values"),
    ("seed=1.5", "expected an integer"),
    ("curriculum.enabled=1", "expected true or false"),
    ("rewards.scales.alive", "expected KEY=VALUE"),
    ("controller.swing.kq=1", "controller.swing has no field 'kq'"),
])
def test_bad_overrides_are_one_line_errors(item, message):
    with pytest.raises(LocoJumpError, match=None) as info:
        apply_overrides(Go2LocoJumpCfg(), Go2LocoJumpPPOCfg(), [item])
    assert message in str(info.value) and "\n" not in str(info.value)
