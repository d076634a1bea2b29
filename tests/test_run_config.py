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


def test_a_run_saved_before_a_builder_field_existed_rebuilds_its_old_references():
    """`chain_restep_span`, `reach_margin_fallback`, `chain_crouch` and `chain_restep_both` came after runs had
    been saved: a saved builder config without them rebuilds the rules those runs were trained with, so a
    chained 0.3 m jump builds the old reference, while a config saved with the fields keeps their values."""
    import numpy as np

    from locojump.reference.builder import build_reference
    from locojump.reference.config import ReferenceConfig

    added = ReferenceConfig.FOR_CONFIGS_SAVED_WITHOUT
    saved = Go2LocoJumpCfg().to_dict()
    assert saved["reference"]["builder"]["chain_restep_span"] == 0.25
    assert _saved_and_loaded(Go2LocoJumpCfg()).reference.builder.chain_restep_span == 0.25
    for name in added:
        del saved["reference"]["builder"][name]
    saved["reference"]["builder"]["reach_margin"] = 0.0           # an older run's saved values
    saved["reference"]["builder"]["jump_restep_span"] = 0.3
    old = Go2LocoJumpCfg()
    old.update_from_dict(yaml.safe_load(yaml.safe_dump(saved)))
    assert {name: getattr(old.reference.builder, name) for name in added} == added
    assert old.reference.builder.jump_restep_span == 0.3           # a changed default: the saved value holds

    seq = {"primitives": [{"type": "trot", "duration": 1.0, "speed": 0.8}, {"type": "jump", "distance": 0.3},
                          {"type": "jump", "distance": 0.3}, {"type": "stand", "duration": 0.3}]}
    rebuilt = build_reference(seq, 0.002, old.reference.builder)
    before = build_reference(seq, 0.002, dataclasses.replace(Go2LocoJumpCfg().reference.builder, reach_margin=0.0,
                                                             jump_restep_span=0.3, **added))
    now = build_reference(seq, 0.002, Go2LocoJumpCfg().reference.builder)
    assert np.array_equal(rebuilt.contact, before.contact) and np.array_equal(rebuilt.pos, before.pos)
    assert not np.array_equal(now.contact, before.contact)     # the new default plans this jump differently


def test_a_saved_run_keeps_the_builder_fields_it_was_trained_with():
    """A saved env_cfg.yaml holds every ReferenceConfig field, so a default changed later (as
    `jump_restep_span` went 0.3 -> 0.25 after session 17's policy was shipped) leaves a saved run's references
    as they were trained: the value in the file wins. Only a field added later needs a
    FOR_CONFIGS_SAVED_WITHOUT entry. Checked on the shipped run's file."""
    from pathlib import Path

    from locojump.reference.config import ReferenceConfig

    path = Path(__file__).resolve().parents[1] / "resources" / "policies" / "go2_locojump" / "env_cfg.yaml"
    saved = yaml.safe_load(path.read_text())
    assert set(saved["reference"]["builder"]) == {f.name for f in dataclasses.fields(ReferenceConfig)}
    saved["reference"]["builder"]["jump_restep_span"] = 0.3          # as session 17's shipped run saved it
    cfg = Go2LocoJumpCfg()
    cfg.update_from_dict(saved)
    assert cfg.reference.builder.jump_restep_span == 0.3
    assert Go2LocoJumpCfg().reference.builder.jump_restep_span == 0.25
