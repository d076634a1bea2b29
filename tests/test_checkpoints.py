"""Checkpoints survive a kill, a full disk and a bad file (locojump/training/runner.py)."""

from __future__ import annotations

import errno
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from locojump.errors import LocoJumpError
from locojump.training.runner import read_checkpoint, save_checkpoint
from locojump.training.runs import checkpoints, find_checkpoint

WRITER = """
import sys, torch
from pathlib import Path
from locojump.training.runner import save_checkpoint
out = Path(sys.argv[1])
state = {"actor_state_dict": {"w": torch.randn(2000, 1000)}, "iter": 0}
for it in range(100000):
    state["iter"] = it
    save_checkpoint(state, out / f"model_{it % 3}.pt")
    print(it, flush=True)
"""


@pytest.mark.parametrize("delay", [0.3, 0.55, 0.8])
def test_a_process_killed_while_saving_leaves_only_complete_checkpoints(tmp_path, delay):
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "0"      # torch imported, one checkpoint written
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    found = checkpoints(tmp_path)
    assert found
    for path in found.values():                        # every file a resume or play would pick loads whole
        assert read_checkpoint(path)["actor_state_dict"]["w"].shape == (2000, 1000)
    assert find_checkpoint(tmp_path, -1) in found.values()


def test_a_failed_save_is_one_line_and_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "model_3.pt"
    save_checkpoint({"actor_state_dict": {}, "iter": 3}, path)

    def disk_full(obj, f, *a, **k):
        Path(f).write_bytes(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", disk_full)
    with pytest.raises(LocoJumpError, match="could not save checkpoint .*No space left on device") as e:
        save_checkpoint({"actor_state_dict": {}, "iter": 4}, path)
    assert "\n" not in str(e.value)
    monkeypatch.undo()
    assert read_checkpoint(path)["iter"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model_3.pt"]   # no temporary file left


def test_bad_files_are_one_line_errors(tmp_path):
    good = tmp_path / "model_1.pt"
    save_checkpoint({"actor_state_dict": {"w": torch.ones(100)}, "iter": 1}, good)
    truncated = tmp_path / "model_2.pt"
    truncated.write_bytes(good.read_bytes()[:200])
    text = tmp_path / "model_3.pt"
    text.write_text("not a checkpoint")
    foreign = tmp_path / "model_4.pt"
    torch.save({"weights": torch.ones(3)}, foreign)
    for path, message in ((truncated, "not a readable checkpoint"), (text, "not a readable checkpoint"),
                          (foreign, "not a policy checkpoint"), (tmp_path / "model_9.pt", "does not exist")):
        with pytest.raises(LocoJumpError, match=message) as e:
            read_checkpoint(path)
        assert "\n" not in str(e.value)


def _extender():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "extend_liftoff_checkpoint.py"
    spec = importlib.util.spec_from_file_location("locojump_script_extend_liftoff_checkpoint", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _models(env_cfg, rsl_rl: dict, num_actions: int):
    """rsl-rl's actor and critic for `env_cfg`'s observation layout, as the runner builds them."""
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict

    from locojump.envs.locojump_env import observation_layout_of

    layout = observation_layout_of(env_cfg)
    obs = TensorDict({g: torch.zeros(3, sum(s for _, s in terms)) for g, terms in layout.items()}, batch_size=[3])
    kwargs = {k: v for k, v in rsl_rl["actor"].items() if k != "class_name"}
    actor = MLPModel(obs, rsl_rl["obs_groups"], "actor", num_actions, **kwargs)
    kwargs = {k: v for k, v in rsl_rl["critic"].items() if k != "class_name"}
    critic = MLPModel(obs, rsl_rl["obs_groups"], "critic", 1, **kwargs)
    return actor, critic


def test_the_lift_off_extender_keeps_the_policy_and_the_value_and_adds_a_zero_mean_output(tmp_path):
    import json

    import yaml

    from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg

    env_cfg, train_cfg = Go2LocoJumpCfg(), Go2LocoJumpPPOCfg()
    train_cfg.policy.actor_hidden_dims = train_cfg.policy.critic_hidden_dims = [32, 16]
    rsl_rl = train_cfg.to_rsl_rl_dict()
    src = tmp_path / "src"
    src.mkdir()
    (src / "env_cfg.yaml").write_text(yaml.safe_dump(env_cfg.to_dict(), sort_keys=False))
    (src / "train_cfg.yaml").write_text(yaml.safe_dump(train_cfg.to_dict(), sort_keys=False))
    (src / "rsl_rl_cfg.json").write_text(json.dumps(rsl_rl))
    gen = torch.Generator().manual_seed(0)
    actor, critic = _models(env_cfg, rsl_rl, 24)
    for model in (actor, critic):        # a trained model: no zero layer, a normaliser away from (0, 1)
        for t in model.state_dict().values():
            if t.is_floating_point() and t.dim() > 0:
                t.copy_(torch.rand(t.shape, generator=gen) + 0.1)
    optimizer = torch.optim.Adam([*actor.parameters(), *critic.parameters()])
    sum(p.sum() for p in [*actor.parameters(), *critic.parameters()]).backward()
    optimizer.step()
    save_checkpoint({"actor_state_dict": actor.state_dict(), "critic_state_dict": critic.state_dict(),
                     "optimizer_state_dict": optimizer.state_dict(), "iter": 7, "infos": None,
                     "env_state": {"curriculum_level": torch.arange(4)}}, src / "model_7.pt")
    save_checkpoint({"actor_state_dict": actor.state_dict(), "iter": 9}, src / "model_9.pt")   # actor-only

    extender = _extender()
    out = tmp_path / "out"
    assert extender.main([str(src), str(out), "--delta_liftoff", "0.02"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["env_cfg.yaml", "model_7.pt", "rsl_rl_cfg.json", "train_cfg.yaml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "src"]            # no temporary folder left
    new_cfg = Go2LocoJumpCfg()
    new_cfg.update_from_dict(yaml.safe_load((out / "env_cfg.yaml").read_text()))
    assert new_cfg.control.delta_liftoff == 0.02
    assert (out / "train_cfg.yaml").read_text() == (src / "train_cfg.yaml").read_text()
    state = read_checkpoint(out / "model_7.pt")
    assert state["iter"] == 7 and state["optimizer_state_dict"]["state"] == {}
    assert state["optimizer_state_dict"]["param_groups"] == optimizer.state_dict()["param_groups"]
    assert torch.equal(state["env_state"]["curriculum_level"], torch.arange(4))
    new_actor, new_critic = _models(new_cfg, rsl_rl, 25)
    new_actor.load_state_dict(state["actor_state_dict"])          # strict: every shape fits the new task
    new_critic.load_state_dict(state["critic_state_dict"])

    from tensordict import TensorDict

    assert actor.obs_dim == 283 and critic.obs_dim == 293      # the shipped task's: 24 last actions, 10 privileged
    policy, critic_terms = torch.randn(5, 283, generator=gen), torch.randn(5, 10, generator=gen)
    old_obs = TensorDict({"policy": policy, "critic": critic_terms}, batch_size=[5])
    # the new entry (the lift-off output's last action, 0) at the end of the policy group
    new_obs = TensorDict({"policy": torch.cat([policy, torch.zeros(5, 1)], -1), "critic": critic_terms}, batch_size=[5])
    with torch.no_grad():
        mean, new_mean = actor(old_obs), new_actor(new_obs)
        assert new_mean.shape == (5, 25) and torch.equal(new_mean[:, 24], torch.zeros(5))
        torch.testing.assert_close(new_mean[:, :24], mean, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(new_critic(new_obs), critic(old_obs), rtol=1e-6, atol=1e-6)
    std = state["actor_state_dict"]["distribution.std_param"]
    assert torch.equal(std[:24], actor.state_dict()["distribution.std_param"])
    assert float(std[24]) == pytest.approx(rsl_rl["actor"]["distribution_cfg"]["init_std"])

    # bad SRC: one-line errors, nothing written
    with pytest.raises(SystemExit):
        extender.main([str(tmp_path / "missing"), str(tmp_path / "out2"), "--delta_liftoff", "0.02"])
    for bad, message in ((tmp_path / "missing", "is not a run folder"), (out, "already has control.delta_liftoff")):
        with pytest.raises(LocoJumpError, match=message) as e:
            extender.extend_run(bad, 0.02)
        assert "\n" not in str(e.value)
    (src / "model_7.pt").unlink()
    with pytest.raises(LocoJumpError, match="no full model_<N>.pt"):
        extender.extend_run(src, 0.02)
    assert not (tmp_path / "out2").exists()
