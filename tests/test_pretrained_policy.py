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


def test_paired_plot_draws_the_controller_alone_and_the_policy_as_their_envs_ran(tmp_path, capsys, monkeypatch):
    """`evaluate --policy pretrained --paired --plot`: the figure's two lines are env 0 (zero residual) and the
    first policy env. The zero line is, sample for sample, the first env of an unpaired zero-residual
    evaluation through the same env; each line's position errors are those the group's metrics average
    (all but the episode's last step, which env.step has reset by the time it returns)."""
    import numpy as np

    import locojump.evaluate_policy as ep
    from locojump.reference import ReferenceLibrary, build_reference, load_sequence
    from locojump.training.runs import PRETRAINED_RUN

    drawn = []
    plot_lines = ep.plot_lines
    monkeypatch.setattr(ep, "plot_lines", lambda lines, *args: drawn.append(lines) or plot_lines(lines, *args))
    seq = tmp_path / "trot.yaml"
    seq.write_text("primitives:\n  - {type: stand, duration: 0.2}\n  - {type: trot, duration: 0.8, speed: 0.6}\n"
                   "  - {type: stand, duration: 0.2}\n")
    png, out = tmp_path / "paired.png", tmp_path / "paired.json"
    assert evaluate_main(["--sequence", str(seq), "--policy", "pretrained", "--paired", "--num_envs", "1",
                          "--device", "cpu", "--json", str(out), "--plot", str(png)]) == 0
    metrics = json.loads(out.read_text())
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paired.json", "paired.png", "trot.yaml"]   # no temp files
    ((zero, policy),) = drawn
    assert (zero.label, zero.env, policy.label, policy.env) == ("controller alone", 0, "with the policy", 1)

    run_dir, checkpoint = ep.resolve_run(PRETRAINED_RUN, -1, tmp_path, None)
    env_cfg, train_cfg = ep._run_configs(run_dir, checkpoint)
    reference = build_reference(load_sequence(seq), cfg=env_cfg.reference.builder)
    library = ReferenceLibrary.from_references([reference], device="cpu")
    alone_metrics, (alone,) = ep._evaluate(library, env_cfg, train_cfg, run_dir, None, 1, "cpu", False, 1.5,
                                           "alone", per_jump=True, record=True)
    assert alone_metrics["zero"] == metrics["zero"]
    for name in ("t", "com", "com_ref", "vel", "vel_ref", "contact", "contact_ref"):
        np.testing.assert_array_equal(getattr(zero, name), getattr(alone, name), err_msg=name)

    assert not np.array_equal(policy.com, zero.com)              # the residual moved the robot
    for line, group in ((zero, metrics["zero"]), (policy, metrics["policy"])):
        assert group["completed"] == 1.0 and line.t[-1] > 1.1    # the whole reference, at the policy rate
        sq = ((line.com - line.com_ref) ** 2).sum(-1)[:, 0]
        assert sq.sum() / (len(sq) + 1) == pytest.approx(group["position_mse"], rel=0.02)

