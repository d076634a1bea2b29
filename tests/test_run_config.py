"""A run's saved config rebuilds it: every controller, reference-builder and sampler field is written to
env_cfg.yaml and read back, so a replay does not depend on today's code defaults."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import yaml

from locojump.controllers.locojump_controller import ControllerConfig, LocoJumpController
from locojump.envs.go2_locojump_config import Go2LocoJumpCfg


def _saved_and_loaded(cfg: Go2LocoJumpCfg) -> Go2LocoJumpCfg:
    text = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
    loaded = Go2LocoJumpCfg()
    loaded.update_from_dict(yaml.safe_load(text))
    return loaded


def test_every_dataclass_field_is_saved():
    saved = Go2LocoJumpCfg().to_dict()
    assert set(saved["controller"]) == {f.name for f in dataclasses.fields(ControllerConfig)}
    assert set(saved["controller"]["swing"]) == {f.name for f in dataclasses.fields(ControllerConfig().swing)}
    assert "gaps_clear_every_foot" in saved["reference"]["sampler"]
    assert "touchdown_margin" in saved["reference"]["builder"]
    assert "mass" in saved["reference"]["builder"]["model"]


def test_round_trip_rebuilds_the_same_controller():
    cfg = Go2LocoJumpCfg()
    cfg.controller.kp_pos = (30.0, 35.0, 120.0)
    cfg.controller.swing = dataclasses.replace(cfg.controller.swing, kp=55.0)
    cfg.reference.sampler.jump_gap = (0.06, 0.12)
    loaded = _saved_and_loaded(cfg)
    assert loaded.controller == cfg.controller and loaded.reference.sampler == cfg.reference.sampler
    assert loaded.reference.builder.model.mass == pytest.approx(cfg.reference.builder.model.mass)

    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from controller import synthetic_inputs

    robot, ref = synthetic_inputs(4, "cpu")
    a = LocoJumpController(4, cfg.controller).compute(robot, ref)
    b = LocoJumpController(4, loaded.controller).compute(robot, ref)
    c = LocoJumpController(4, ControllerConfig()).compute(robot, ref)
    assert torch.equal(a.torque, b.torque)
    assert not torch.allclose(a.torque, c.torque)      # the saved gains, not the code defaults, were used


def test_unknown_saved_fields_are_errors():
    data = Go2LocoJumpCfg().to_dict()
    data["controller"]["kp_pso"] = [1.0, 1.0, 1.0]
    with pytest.raises(KeyError, match="kp_pso"):
        Go2LocoJumpCfg().update_from_dict(data)
