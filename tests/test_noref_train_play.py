"""`train.py --task go2_locojump_noref` and `play.py` on the CPU: one PPO iteration with 8 envs end to end,
the saved configs rebuild the run, and play prints the metrics of its policy."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from script_modules import load_script

from locojump.envs.go2_noref_config import Go2NoRefCfg, Go2NoRefPPOCfg
from locojump.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]
TASK = "go2_locojump_noref"


train_script, play_script = load_script("train"), load_script("play")


def _cfgs() -> tuple[Go2NoRefCfg, Go2NoRefPPOCfg]:
    env_cfg = Go2NoRefCfg()
    env_cfg.env.episode_length_s = 0.1              # 10 policy steps: play's episode stays short
    env_cfg.commands.jump_height = (0.12, 0.14)     # a value off the default: the saved file must keep it
    train_cfg = Go2NoRefPPOCfg()
    train_cfg.runner.num_steps_per_env = 8
    return env_cfg, train_cfg


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("logs")
    args = train_script.build_parser().parse_args(
        ["--task", TASK, "--device", "cpu", "--num_envs", "8", "--max_iterations", "1", "--log_root", str(root),
         "--run_name", "one", "--seed", "3"])
    env_cfg, train_cfg = _cfgs()
    assert get_task(TASK).train(args, env_cfg=env_cfg, train_cfg=train_cfg) == 0
    (run,) = (root / TASK).iterdir()
    return root, run, env_cfg, train_cfg


def test_one_ppo_iteration_writes_a_checkpoint_and_configs_that_rebuild_the_run(trained_run):
    from locojump.training.noref_task import spec
    from locojump.training.runner import read_checkpoint
    from locojump.training.task_flow import load_run_configs

    _, run, env_cfg, train_cfg = trained_run
    assert run.name.endswith("_one")
    assert {"model_0.pt", "env_cfg.yaml", "train_cfg.yaml", "rsl_rl_cfg.json"} <= {p.name for p in run.iterdir()}
    state = read_checkpoint(run / "model_0.pt")
    assert state["iter"] == 0 and state["actor_state_dict"]["mlp.0.weight"].shape[1] > 0
    loaded_env, loaded_train = load_run_configs(spec(), run)
    assert loaded_env.to_dict() == env_cfg.to_dict() and loaded_env.env.num_envs == 8
    assert loaded_env.commands.jump_height == (0.12, 0.14)
    assert loaded_train.to_dict() == train_cfg.to_dict() and loaded_train.seed == 3
    assert json.loads((run / "rsl_rl_cfg.json").read_text())["num_steps_per_env"] == 8


def test_play_runs_the_policy_and_prints_command_tracking_metrics(trained_run, capsys):
    root, run, _, _ = trained_run
    rc = play_script.main(["--task", TASK, "--load_run", run.name, "--device", "cpu", "--num_envs", "2",
                           "--log_root", str(root)])
    assert rc == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["checkpoint"] == "model_0.pt" and metrics["num_envs"] == 2
    assert {"velocity_mse", "yaw_rate_mse", "height_mse"} <= metrics.keys()
    assert metrics["mean_episode_length_s"] == pytest.approx(0.1) and metrics["falls"] == 0
    assert metrics["completed"] == 1.0                 # both ran their command episode to its end
    # the env's own episode terms over the same episodes: its length agrees with play's count of steps
    episode = metrics["episode"]
    assert episode["Episode/length_s"] == pytest.approx(metrics["mean_episode_length_s"])
    assert episode["Episode_Termination/fall"] == 0.0 and episode["Episode/jumps"] >= 0.0


def test_play_names_the_task_in_its_errors(trained_run, capsys):
    root, _, _, _ = trained_run
    rc = play_script.main(["--task", TASK, "--load_run", "nope", "--log_root", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "'nope' not found" in err


def _run_with_output_layer(run: Path, log_root: Path, bias: float) -> None:
    """A copy of `run` under `log_root` whose actor's output layer is 0 weights and `bias`: its policy acts
    `bias` on every output, whatever it observes."""
    import shutil

    import torch

    copy = log_root / TASK / run.name
    shutil.copytree(run, copy)
    state = torch.load(run / "model_0.pt", weights_only=True)
    last = max(k for k in state["actor_state_dict"] if k.startswith("mlp.") and k.endswith(".weight"))
    state["actor_state_dict"][last].zero_()
    state["actor_state_dict"][last.replace("weight", "bias")].fill_(bias)
    torch.save(state, copy / "model_0.pt")


def test_play_with_a_zero_action_is_the_policy_whose_output_layer_is_zero(trained_run, tmp_path, capsys):
    """`--zero_action` plays the run's env on the same episodes with the controller alone (the nominal
    targets): exactly the metrics of the run with its actor's output layer zeroed, whatever the checkpoint
    (one that acts 0.5 on every output plays differently without the flag)."""
    root, run, _, _ = trained_run
    _run_with_output_layer(run, tmp_path / "zeroed", 0.0)
    _run_with_output_layer(run, tmp_path / "offset", 0.5)

    def play(log_root: Path, *extra: str) -> dict:
        rc = play_script.main(["--task", TASK, "--load_run", run.name, "--device", "cpu", "--num_envs", "2",
                               "--log_root", str(log_root), *extra])
        assert rc == 0
        metrics = json.loads(capsys.readouterr().out)
        metrics.pop("policy_steps_per_s")
        return metrics

    zero = play(tmp_path / "offset", "--zero_action")
    zeroed = play(tmp_path / "zeroed")
    offset = play(tmp_path / "offset")
    assert zero.pop("policy") == "zero" and zeroed.pop("policy") == offset.pop("policy") == "checkpoint"
    assert zero == zeroed
    assert offset["velocity_mse"] != zero["velocity_mse"]
    rc = play_script.main(["--task", TASK, "--load_run", run.name, "--log_root", str(root), "--zero_action",
                           "--export"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "nothing to --export" in err
