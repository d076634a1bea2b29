"""The policy shipped in resources/policies/go2_locojump/ on a fresh clone, on the CPU: it loads as play and
evaluate load it, it is the slim actor-only file, and it tracks better than the controller alone."""

import json
from pathlib import Path

import pytest
import torch
from script_modules import load_script

from locojump.evaluate import main as evaluate_main
from locojump.training.runs import ENV_CFG_FILE, RSL_RL_CFG_FILE, TRAIN_CFG_FILE, pretrained_dir

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = pretrained_dir("go2_locojump")
play_script = load_script("play")


def test_the_shipped_policy_is_an_actor_with_the_configs_that_rebuild_its_env():
    checkpoints = sorted(SHIPPED.glob("model_*.pt"))
    assert len(checkpoints) == 1, f"expected one shipped checkpoint in {SHIPPED}, found {checkpoints}"
    for name in (ENV_CFG_FILE, TRAIN_CFG_FILE, RSL_RL_CFG_FILE):
        assert (SHIPPED / name).is_file()
    state = torch.load(checkpoints[0], map_location="cpu", weights_only=True)
    assert "actor_state_dict" in state and "critic_state_dict" not in state and "optimizer_state_dict" not in state
    assert checkpoints[0].stat().st_size < 5e6               # "a few MB at most"
    # a trained actor: its last layer moved away from the zero it starts at (`zero_init_last_layer`)
    last = [v for k, v in state["actor_state_dict"].items() if k.endswith("weight")][-1]
    assert last.abs().max() > 1e-3


def test_the_shipped_policy_tracks_the_single_trot_better_than_the_controller_alone(tmp_path, capsys):
    """`evaluate --policy pretrained --paired`: the same example, the same start, with and without the residual
    (16 envs, README: position MSE 0.00021 m^2 for the controller alone)."""
    out = tmp_path / "paired.json"
    rc = evaluate_main(["--sequence", str(ROOT / "examples/sequences/single_trot.yaml"), "--policy", "pretrained",
                        "--paired", "--num_envs", "1", "--device", "cpu", "--json", str(out)])
    assert rc == 0
    result = json.loads(out.read_text())
    zero, policy = result["zero"], result["policy"]
    assert zero["falls"] == policy["falls"] == 0
    assert zero["position_mse"] == pytest.approx(0.00021, rel=0.1)
    assert policy["position_mse"] < 0.8 * zero["position_mse"]


def test_play_loads_the_shipped_policy(capsys):
    assert play_script.main(["--task", "go2_locojump", "--load_run", "pretrained", "--device", "cpu",
                             "--num_envs", "2", "--headless"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    (shipped,) = SHIPPED.glob("model_*.pt")
    assert metrics["checkpoint"] == shipped.name and metrics["num_envs"] == 2
    assert 0.0 < metrics["position_mse"] < 0.01 and 0.0 < metrics["mean_episode_length_s"]
