"""`train.py --task go2_locojump` and `play.py` on the CPU: a 2-iteration run, its saved configs and
checkpoints, resuming, playing and exporting it, and the one-line errors for a bad run or checkpoint."""

import json
import os
import subprocess
from pathlib import Path

import pytest
import yaml
from script_modules import load_script

from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg
from locojump.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]


train_script, play_script = load_script("train"), load_script("play")


# the tiny run's settings, as `--set` assignments: applied to the configs here, passed as flags to train_chunk.sh
SMALL_SETTINGS = ("reference.library_size_cpu=4", "reference.sampler.n_primitives=[1,2]",
                  "reference.sampler.trot_duration=[1.5,1.6]",
                  "env.episode_length_s=0.08",             # 8 policy steps: play's episode stays short
                  "runner.num_steps_per_env=4")


def _small_cfgs() -> tuple[Go2LocoJumpCfg, Go2LocoJumpPPOCfg]:
    from locojump.training.overrides import apply_overrides

    env_cfg, train_cfg = Go2LocoJumpCfg(), Go2LocoJumpPPOCfg()
    apply_overrides(env_cfg, train_cfg, SMALL_SETTINGS)
    return env_cfg, train_cfg


def _train(log_root: Path, *extra: str) -> int:
    args = train_script.build_parser().parse_args(
        ["--task", "go2_locojump", "--device", "cpu", "--num_envs", "2", "--log_root", str(log_root), *extra])
    env_cfg, train_cfg = _small_cfgs()
    return get_task("go2_locojump").train(args, env_cfg=env_cfg, train_cfg=train_cfg)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("logs")
    assert _train(root, "--max_iterations", "2", "--run_name", "tiny", "--seed", "7") == 0
    (run,) = (root / "go2_locojump").iterdir()
    return root, run


def test_training_writes_checkpoints_and_configs(trained_run):
    _, run = trained_run
    assert run.name.endswith("_tiny")
    assert {"model_0.pt", "model_1.pt", "env_cfg.yaml", "train_cfg.yaml", "rsl_rl_cfg.json"} <= {
        p.name for p in run.iterdir()}
    assert any(p.name.startswith("events.out.tfevents") for p in run.iterdir())
    env_cfg = yaml.safe_load((run / "env_cfg.yaml").read_text())
    assert env_cfg["env"]["num_envs"] == 2 and env_cfg["env"]["episode_length_s"] == 0.08
    train_cfg = yaml.safe_load((run / "train_cfg.yaml").read_text())
    assert train_cfg["seed"] == 7 and train_cfg["runner"]["max_iterations"] == 2
    rsl = json.loads((run / "rsl_rl_cfg.json").read_text())
    assert rsl["num_steps_per_env"] == 4 and rsl["actor"]["class_name"] == "MLPModel"
    assert not list(run.glob(".*"))                   # no temp files left from the atomic writes


def test_resume_continues_from_the_checkpoint(trained_run, capsys):
    root, run = trained_run
    assert _train(root, "--resume", "--load_run", run.name, "--checkpoint", "1", "--max_iterations", "1") == 0
    assert f"resuming from {run / 'model_1.pt'}" in capsys.readouterr().out
    new = [p for p in (root / "go2_locojump").iterdir() if p.name != run.name]
    # resuming from model_1 continues at iteration 2 (rsl-rl alone would rerun 1)
    assert len(new) == 1 and sorted(p.name for p in new[0].glob("model_*.pt")) == ["model_2.pt"]


def test_resume_keeps_the_runs_saved_config_and_set_changes_it(trained_run):
    """A resume rebuilds the env and PPO configs from the run's saved files (a chained run keeps what its
    first chunk was given, not today's defaults); --set changes a field on top, and both are saved."""
    root, run = trained_run
    other = _copy_run(run, "tuned_for_resume")
    (other / "model_1.pt").write_bytes((run / "model_1.pt").read_bytes())
    saved = yaml.safe_load((other / "env_cfg.yaml").read_text())
    saved["rewards"]["tracking_sigma"]["pos"] = 0.0031
    (other / "env_cfg.yaml").write_text(yaml.safe_dump(saved, sort_keys=False))
    before = {p.name for p in (root / "go2_locojump").iterdir()}
    assert _train(root, "--resume", "--load_run", other.name, "--checkpoint", "1", "--max_iterations", "1",
                  "--set", "rewards.scales.alive=0.3", "--set", "algorithm.entropy_coef=0.002") == 0
    (new,) = [root / "go2_locojump" / n for n in {p.name for p in (root / "go2_locojump").iterdir()} - before]
    env_cfg = yaml.safe_load((new / "env_cfg.yaml").read_text())
    assert env_cfg["rewards"]["tracking_sigma"]["pos"] == 0.0031 and env_cfg["rewards"]["scales"]["alive"] == 0.3
    assert env_cfg["reference"]["library_size_cpu"] == 4            # the run's, not the task default (16)
    assert yaml.safe_load((new / "train_cfg.yaml").read_text())["algorithm"]["entropy_coef"] == 0.002


def test_play_prints_metrics_and_exports(trained_run, capsys, caplog):
    root, run = trained_run
    rc = play_script.main(["--task", "go2_locojump", "--load_run", run.name, "--device", "cpu",
                           "--num_envs", "2", "--log_root", str(root), "--export"])
    out = capsys.readouterr().out
    assert rc == 0
    metrics = json.loads(out)                       # stdout is the JSON alone
    assert metrics["checkpoint"] == "model_1.pt" and metrics["num_envs"] == 2
    assert metrics["mean_episode_length_s"] <= 0.08 + 1e-9 and metrics["position_mse"] >= 0
    # the tracker can hold its pointer for at most the time that passed; it skips only ahead
    assert 0.0 <= metrics["reference_held_s"] <= metrics["mean_episode_length_s"] + 1e-9
    assert metrics["reference_skipped_s"] >= 0.0
    assert {"policy.pt", "policy.onnx"} <= set(metrics["exported"])
    assert (run / "exported" / "policy.pt").is_file()
    # torch.onnx logs one warning per torchvision op when torchvision is missing; the export silences them
    assert "torchvision" not in caplog.text and "torchvision" not in capsys.readouterr().err


def test_bad_run_and_checkpoint_are_one_line_errors(trained_run, capsys):
    root, run = trained_run
    rc = play_script.main(["--task", "go2_locojump", "--load_run", "nope", "--log_root", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "'nope' not found" in err and run.name in err
    rc = play_script.main(["--task", "go2_locojump", "--load_run", run.name, "--checkpoint", "9",
                           "--log_root", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and "model_9.pt" in err and "available: 0, 1" in err
    rc = train_script.main(["--task", "go2_locojump", "--resume", "--load_run", "nope", "--device", "cpu",
                            "--log_root", str(root)])
    assert rc == 2 and "existing runs" in capsys.readouterr().err


def _copy_run(run: Path, name: str) -> Path:
    other = run.parent / name
    other.mkdir()
    for cfg in ("env_cfg.yaml", "train_cfg.yaml", "rsl_rl_cfg.json"):
        (other / cfg).write_bytes((run / cfg).read_bytes())
    return other


def test_corrupted_and_foreign_checkpoints_are_one_line_errors(trained_run, capsys):
    import torch

    root, run = trained_run
    bad = _copy_run(run, "truncated_run")
    (bad / "model_1.pt").write_bytes((run / "model_1.pt").read_bytes()[:1000])
    rc = play_script.main(["--task", "go2_locojump", "--load_run", bad.name, "--device", "cpu",
                           "--num_envs", "2", "--log_root", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "not a readable checkpoint" in err

    other = _copy_run(run, "other_task_run")
    state = torch.load(run / "model_1.pt", weights_only=True)
    first = "mlp.0.weight"
    state["actor_state_dict"][first] = torch.zeros(512, 17)       # an actor for another observation size
    torch.save(state, other / "model_1.pt")
    rc = play_script.main(["--task", "go2_locojump", "--load_run", other.name, "--device", "cpu",
                           "--num_envs", "2", "--log_root", str(root)])
    err = capsys.readouterr().err.strip().splitlines()      # rsl-rl printed its models before the check
    assert rc == 2 and err[-1].startswith("error:") and sum(line.startswith("error:") for line in err) == 1
    assert "does not fit this task" in err[-1] and "(512, 17)" in err[-1]


def test_resume_restores_models_normalisers_and_optimiser(trained_run, tmp_path):
    """What a resume matches exactly: every parameter and normaliser statistic of the actor and critic,
    the optimiser state, the env's curriculum levels and the iteration (continued at N + 1). rsl-rl's
    action sampling and the env's own random streams start afresh, so a resumed run is not bit-identical
    to an uninterrupted one."""
    import torch

    from locojump.envs.locojump_env import Go2LocoJumpEnv
    from locojump.training.locojump_task import load_run_configs
    from locojump.training.runner import LocoJumpRunner, read_checkpoint

    _, run = trained_run
    env_cfg, train_cfg = load_run_configs(run)
    saved = read_checkpoint(run / "model_1.pt")
    assert saved["env_state"]["curriculum_level"].shape == (2,)   # both envs' levels beside the models
    # a checkpoint whose curriculum stood elsewhere than the start level: the resumed env takes it up
    saved["env_state"]["curriculum_level"] = torch.tensor([7, 4])
    torch.save(saved, tmp_path / "model_1.pt")
    env = Go2LocoJumpEnv(env_cfg, "cpu")
    assert env.curriculum.level.tolist() == [env_cfg.curriculum.start_level] * 2
    runner = LocoJumpRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device="cpu")
    runner.resume(str(tmp_path / "model_1.pt"))
    now = runner.alg.save()
    assert runner.current_learning_iteration == 2
    assert env.curriculum.level.tolist() == [7, 4]
    for key in ("actor_state_dict", "critic_state_dict"):
        assert saved[key].keys() == now[key].keys()
        assert any("normalizer" in k for k in now[key])
        for name, value in saved[key].items():
            assert torch.equal(value, now[key][name]), (key, name)
    opt_saved, opt_now = saved["optimizer_state_dict"], now["optimizer_state_dict"]
    assert opt_saved["state"].keys() == opt_now["state"].keys() and opt_now["state"]
    for k, v in opt_saved["state"].items():
        assert all(torch.equal(v[s], opt_now["state"][k][s]) for s in v)


SIGINT_DRIVER = """
import sys
sys.path.insert(0, {tests!r})
from test_train_play import _small_cfgs, train_script
from locojump.tasks import get_task
args = train_script.build_parser().parse_args(["--task", "go2_locojump", "--device", "cpu", "--num_envs", "2",
                                               "--log_root", sys.argv[1], "--max_iterations", "100000"])
env_cfg, train_cfg = _small_cfgs()
train_cfg.runner.save_interval = 1
sys.exit(get_task("go2_locojump").train(args, env_cfg=env_cfg, train_cfg=train_cfg))
"""


@pytest.mark.slow
def test_ctrl_c_saves_a_final_checkpoint_and_exits_130(tmp_path):
    import signal
    import sys
    import time

    driver = SIGINT_DRIVER.format(tests=str(ROOT / "tests"))
    proc = subprocess.Popen([sys.executable, "-c", driver, str(tmp_path)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while time.time() < deadline and not list(tmp_path.glob("go2_locojump/*/model_1.pt")):
        time.sleep(0.5)
    assert list(tmp_path.glob("go2_locojump/*/model_1.pt")), "training did not start"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "saved" in err and "Traceback" not in err
    (run,) = (tmp_path / "go2_locojump").iterdir()
    from locojump.training.runner import read_checkpoint
    from locojump.training.runs import checkpoints

    last = max(checkpoints(run))
    assert read_checkpoint(run / f"model_{last}.pt")["iter"] == last >= 1


def test_a_run_that_cannot_start_leaves_no_run_folder(trained_run):
    import torch

    from locojump.errors import LocoJumpError

    root, run = trained_run
    other = _copy_run(run, "foreign_for_resume")
    state = torch.load(run / "model_1.pt", weights_only=True)
    state["actor_state_dict"]["mlp.0.weight"] = torch.zeros(512, 17)
    torch.save(state, other / "model_1.pt")
    before = sorted(p.name for p in (root / "go2_locojump").iterdir())
    with pytest.raises(LocoJumpError, match="does not fit this task"):
        _train(root, "--resume", "--load_run", other.name, "--checkpoint", "1", "--max_iterations", "1")
    assert sorted(p.name for p in (root / "go2_locojump").iterdir()) == before


SHORT_TROT = "primitives:\n  - {type: stand, duration: 0.2}\n  - {type: trot, duration: 1.0, speed: 0.5}\n"


def _zeroed_copy(run: Path, name: str) -> Path:
    """A copy of the run whose actor's output layer is zero: its policy IS the zero residual."""
    import torch

    zeroed = _copy_run(run, name)
    state = torch.load(run / "model_1.pt", weights_only=True)
    last = max(k for k in state["actor_state_dict"] if k.startswith("mlp.") and k.endswith(".weight"))
    state["actor_state_dict"][last].zero_()
    state["actor_state_dict"][last.replace("weight", "bias")].zero_()
    torch.save(state, zeroed / "model_1.pt")
    return zeroed


def test_evaluate_a_run_paired_with_the_zero_residual(trained_run, tmp_path, capsys):
    """`evaluate --load_run R --paired` gives evaluate's metrics for the zero residual and the policy on
    the same reference from the same start. With the actor's output layer zeroed the policy IS the zero
    residual, so the two halves must agree exactly."""

    from locojump.evaluate import main as evaluate_main

    root, run = trained_run
    zeroed = _zeroed_copy(run, "zeroed_policy")
    seq = tmp_path / "trot.yaml"
    seq.write_text(SHORT_TROT)
    out = tmp_path / "paired.json"
    rc = evaluate_main(["--sequence", str(seq), "--load_run", zeroed.name, "--log_root", str(root), "--paired",
                        "--num_envs", "2", "--device", "cpu", "--json", str(out)])
    assert rc == 0
    metrics = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out) == metrics            # stdout is the JSON alone
    zero, policy = metrics["zero"], metrics["policy"]
    assert {"position_mse", "velocity_mse", "orientation_mse", "falls", "completed", "landing_errors"} <= set(zero)
    assert zero == policy and zero["num_envs"] == 2
    assert zero["falls"] == 0 and zero["completed"] == 1.0 and 0 < zero["position_mse"] < 0.0032
    # the position MSE's x, y and z parts: each a mean of per-episode means, so they add up to it
    parts = [zero[f"position_{axis}_mse"] for axis in "xyz"]
    assert min(parts) >= 0 and sum(parts) == pytest.approx(zero["position_mse"], rel=1e-6)


def test_a_run_with_a_bad_saved_config_or_no_checkpoints_is_one_line(trained_run, capsys):
    root, run = trained_run
    stale = _copy_run(run, "stale_config_run")
    (stale / "model_1.pt").write_bytes((run / "model_1.pt").read_bytes())
    cfg = yaml.safe_load((stale / "env_cfg.yaml").read_text())
    cfg["controller"]["kp_pso"] = [1.0, 1.0, 1.0]                 # a key this version does not know
    (stale / "env_cfg.yaml").write_text(yaml.safe_dump(cfg))
    rc = play_script.main(["--task", "go2_locojump", "--load_run", stale.name, "--device", "cpu",
                           "--log_root", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "kp_pso" in err and "Traceback" not in err
    empty = _copy_run(run, "no_checkpoints_run")
    rc = play_script.main(["--task", "go2_locojump", "--load_run", empty.name, "--log_root", str(root)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "has no checkpoints" in err


def test_a_shipped_policy_plays_as_the_run_it_came_from(trained_run, tmp_path, capsys, monkeypatch):
    """`python -m locojump.training.pretrained` keeps the actor and configs only (a smaller file), and
    `--load_run pretrained` then plays exactly as the original run's checkpoint does."""
    import locojump.training.runs as runs
    from locojump.training.pretrained import ship_policy

    root, run = trained_run
    dest = tmp_path / "policies" / "go2_locojump"
    ship_policy(run, run / "model_1.pt", dest)
    assert sorted(p.name for p in dest.iterdir()) == ["env_cfg.yaml", "model_1.pt", "rsl_rl_cfg.json",
                                                      "train_cfg.yaml"]
    assert (dest / "model_1.pt").stat().st_size < 0.6 * (run / "model_1.pt").stat().st_size
    monkeypatch.setattr(runs, "pretrained_dir", lambda task: dest)
    args = ["--task", "go2_locojump", "--device", "cpu", "--num_envs", "2", "--log_root", str(root)]
    assert play_script.main([*args, "--load_run", run.name]) == 0
    original = json.loads(capsys.readouterr().out)
    assert play_script.main([*args, "--load_run", "pretrained"]) == 0
    shipped = json.loads(capsys.readouterr().out)
    skip = {"run", "checkpoint", "policy_steps_per_s"}
    assert {k: v for k, v in shipped.items() if k not in skip} == {k: v for k, v in original.items() if k not in skip}
    ship_policy(run, run / "model_0.pt", dest)              # replacing a shipped policy leaves no old files
    assert sorted(p.name for p in dest.iterdir() if p.suffix == ".pt") == ["model_0.pt"]
    assert not [p for p in dest.parent.iterdir() if p.name.startswith(".")]


def test_playing_a_missing_shipped_policy_says_how_to_ship_one(tmp_path, capsys, monkeypatch):
    import locojump.training.runs as runs

    monkeypatch.setattr(runs, "pretrained_dir", lambda task: tmp_path / "policies" / task)
    rc = play_script.main(["--task", "go2_locojump", "--device", "cpu", "--num_envs", "2", "--log_root",
                           str(tmp_path), "--load_run", "pretrained"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "no pretrained policy for go2_locojump" in err
    assert "python -m locojump.training.pretrained --load_run RUN" in err


def test_held_out_sampled_evaluation_pairs_each_reference(trained_run, capsys, monkeypatch):
    """`--sampled N --paired`: N held-out references, each run by the zero residual and by the policy from
    the same start; a zeroed actor is the zero residual, so both halves agree exactly. The training
    library's own seed is refused: those references are not held out. Without a run, `--sampled N` is the
    controller alone on the task's sampler: the same numbers as the zero half."""

    from locojump.evaluate import main as evaluate_main

    root, run = trained_run
    zeroed = _zeroed_copy(run, "zeroed_for_sampled")
    args = ["--load_run", zeroed.name, "--log_root", str(root), "--device", "cpu", "--paired"]
    assert evaluate_main(["--sampled", "2", *args]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["sampled"] == 2 and metrics["zero"] == metrics["policy"] and metrics["zero"]["num_envs"] == 2
    assert metrics["zero"]["reference_skipped_s"] >= 0.0 and metrics["zero"]["reference_held_s"] >= 0.0
    rows = metrics["per_reference"]            # reference by reference: the same again, and their primitives
    assert [r["index"] for r in rows] == [0, 1] and all(r["zero"] == r["policy"] for r in rows)
    assert all(r["segments"].split(" | ")[0].split()[0] in ("stand", "trot", "approach", "jump") for r in rows)
    mse = sum(r["zero"]["position_mse"] for r in rows) / 2
    assert abs(mse - metrics["zero"]["position_mse"]) < 1e-12
    assert sum(r["zero"]["fell"] for r in rows) == metrics["zero"]["falls"]
    change = metrics["paired_position_change"]          # a zeroed actor changes nothing, on any resample
    assert change["change"] == change["ci95_low"] == change["ci95_high"] == 0.0 and change["references"] == 2
    assert evaluate_main(["--sampled", "2", "--sample_seed", "0", *args]) == 2
    assert "training library's seed" in capsys.readouterr().err
    # the task's default sampler, set to the tiny run's
    sampler = Go2LocoJumpCfg.reference.sampler
    monkeypatch.setattr(sampler, "n_primitives", _small_cfgs()[0].reference.sampler.n_primitives)
    monkeypatch.setattr(sampler, "trot_duration", _small_cfgs()[0].reference.sampler.trot_duration)
    assert evaluate_main(["--sampled", "2", "--device", "cpu"]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert alone["zero"] == metrics["zero"] and "policy" not in alone and alone["run"] is None
    assert [r["zero"] for r in alone["per_reference"]] == [r["zero"] for r in rows]
    # --sampler task: the task's sampler (here jumps only), not the run's, with the run's policy
    assert metrics["sampler"] == "run"
    monkeypatch.setattr(sampler, "type_weights", (0.0, 0.0, 1.0))
    assert evaluate_main(["--sampled", "2", "--sampler", "task", *args]) == 0
    task = json.loads(capsys.readouterr().out)
    assert task["sampler"] == "task" and all("jump" in r["segments"] for r in task["per_reference"])
    assert [r["segments"] for r in task["per_reference"]] != [r["segments"] for r in rows]


def test_exported_policies_compute_the_runners_actions(trained_run):
    """play --export's TorchScript and ONNX files give the inference policy's actions (the observation
    normaliser included) on observations the env really produces."""
    import contextlib
    import io

    import numpy as np
    import torch
    from onnx.reference import ReferenceEvaluator

    from locojump.envs.locojump_env import Go2LocoJumpEnv
    from locojump.training.locojump_task import load_run_configs
    from locojump.training.runner import LocoJumpRunner

    root, run = trained_run
    export = run / "exported"
    if not (export / "policy.onnx").is_file():
        assert play_script.main(["--task", "go2_locojump", "--load_run", run.name, "--device", "cpu",
                                 "--num_envs", "2", "--log_root", str(root), "--export"]) == 0
    env_cfg, train_cfg = load_run_configs(run)
    env_cfg.env.num_envs = 2
    env = Go2LocoJumpEnv(env_cfg, "cpu", seed=1)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = LocoJumpRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device="cpu")
    runner.load(str(run / "model_1.pt"), load_cfg={"actor": True}, map_location="cpu")
    policy = runner.get_inference_policy("cpu")
    obs = env.get_observations()
    for _ in range(3):                                    # a few steps: observations off the reset state
        obs, *_ = env.step(torch.randn(2, env.num_actions) * 0.1)
    with torch.inference_mode():
        expected = policy(obs)
    flat = obs["policy"]
    jit = torch.jit.load(str(export / "policy.pt"))
    torch.testing.assert_close(jit(flat), expected, atol=1e-5, rtol=1e-5)
    onnx_model = ReferenceEvaluator(str(export / "policy.onnx"))
    name = onnx_model.input_names[0]
    (onnx_out,) = onnx_model.run(None, {name: flat.numpy().astype(np.float32)})
    np.testing.assert_allclose(onnx_out, expected.numpy(), atol=1e-4, rtol=1e-4)
    assert expected.abs().max() > 0          # two PPO updates moved the zeroed last layer: not a comparison of zeros


def test_actor_only_checkpoints_act_as_the_full_ones(trained_run, tmp_path):
    """scripts/actor_checkpoints.py packs every checkpoint but the newest without critic and optimiser (a
    sixth of the size); loaded for inference, each gives the full checkpoint's actions."""
    import contextlib
    import io
    import sys
    import tarfile

    import torch

    from locojump.envs.locojump_env import Go2LocoJumpEnv
    from locojump.training.locojump_task import load_run_configs
    from locojump.training.runner import LocoJumpRunner

    root, run = trained_run
    newest = max(int(p.stem.split("_")[1]) for p in run.glob("model_*.pt"))
    out = tmp_path / "checkpoints.tar"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "actor_checkpoints.py"), str(run), str(out)], check=True,
                   capture_output=True)
    with tarfile.open(out) as tar:
        names = sorted(tar.getnames())
        tar.extractall(tmp_path / "unpacked", filter="data")
    expected = sorted(f"runs/{run.name}/{p.name}" for p in run.glob("model_*.pt") if p.name != f"model_{newest}.pt")
    assert names == expected and names
    env_cfg, train_cfg = load_run_configs(run)
    env_cfg.env.num_envs = 2
    env = Go2LocoJumpEnv(env_cfg, "cpu", seed=1)
    obs = env.get_observations()
    for _ in range(2):
        obs, *_ = env.step(torch.randn(2, env.num_actions) * 0.1)
    for name in names:
        small = tmp_path / "unpacked" / name
        full = run / small.name
        assert small.stat().st_size < full.stat().st_size / 4
        actions = []
        for path in (full, small):
            with contextlib.redirect_stdout(io.StringIO()):
                runner = LocoJumpRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device="cpu")
            runner.load(str(path), load_cfg={"actor": True}, map_location="cpu")
            with torch.inference_mode():
                actions.append(runner.get_inference_policy("cpu")(obs))
        torch.testing.assert_close(actions[0], actions[1], rtol=0, atol=0)


def test_a_warm_start_checkpoint_resumes_the_picked_actor_with_a_later_critic(trained_run, tmp_path):
    """scripts/warm_start_checkpoint.py: an actor-only iteration (what a chunk keeps of all but its newest
    checkpoint) made resumable. The resumed runner holds exactly that iteration's actor and normaliser, the
    full checkpoint's critic and curriculum, and continues at the actor's iteration + 1 with Adam's moments
    at zero; an actor-only file given as the full one is a one-line error."""
    import contextlib
    import io
    import sys

    import torch

    from locojump.envs.locojump_env import Go2LocoJumpEnv
    from locojump.training.locojump_task import load_run_configs
    from locojump.training.runner import LocoJumpRunner, actor_only_checkpoint, read_checkpoint

    _, run = trained_run
    picked, full = read_checkpoint(run / "model_0.pt"), read_checkpoint(run / "model_1.pt")
    torch.save(actor_only_checkpoint(picked), tmp_path / "actor_0.pt")
    script = [sys.executable, str(ROOT / "scripts" / "warm_start_checkpoint.py")]
    out = tmp_path / "model_0.pt"
    subprocess.run([*script, str(tmp_path / "actor_0.pt"), str(run / "model_1.pt"), str(out)], check=True,
                   capture_output=True)
    assert not any(torch.equal(picked["actor_state_dict"][k], full["actor_state_dict"][k])
                   for k in picked["actor_state_dict"] if k.startswith("mlp.0"))   # the two actors differ
    env_cfg, train_cfg = load_run_configs(run)
    env = Go2LocoJumpEnv(env_cfg, "cpu")
    with contextlib.redirect_stdout(io.StringIO()):
        runner = LocoJumpRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device="cpu")
    runner.resume(str(out))
    now = runner.alg.save()
    assert runner.current_learning_iteration == 1
    for key, source in (("actor_state_dict", picked), ("critic_state_dict", full)):
        for name, value in source[key].items():
            assert torch.equal(value, now[key][name]), (key, name)
    assert torch.equal(env.curriculum.level, full["env_state"]["curriculum_level"])
    assert not now["optimizer_state_dict"]["state"]
    assert now["optimizer_state_dict"]["param_groups"][0]["lr"] == full["optimizer_state_dict"]["param_groups"][0]["lr"]

    bad = subprocess.run([*script, str(tmp_path / "actor_0.pt"), str(tmp_path / "actor_0.pt"),
                          str(tmp_path / "never.pt")], capture_output=True, text=True)
    assert bad.returncode == 2 and "the full checkpoint lacks critic_state_dict" in bad.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "never.pt").exists()


def _train_chunk(root: Path, experiment: str, *flags: str) -> subprocess.CompletedProcess:
    """scripts/train_chunk.sh as a GPU command runs it, on the CPU with the tiny run's settings."""
    small = ["--device", "cpu", "--num_envs", "2", "--max_iterations", "1"]
    for assignment in SMALL_SETTINGS:
        small += ["--set", assignment]
    env = {**os.environ, "EXPERIMENT": experiment, "LOG_ROOT": str(root), "CHUNK_SECONDS": "300"}
    env.pop("OUT", None)
    return subprocess.run(["bash", str(ROOT / "scripts" / "train_chunk.sh"), *flags, *small], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_a_chunk_fine_tunes_another_runs_checkpoint_then_resumes_its_own(trained_run, tmp_path):
    """`train_chunk.sh --finetune_from RUN`: the first chunk of a new experiment copies RUN's configs and newest
    checkpoint in and resumes it (iteration 2 after RUN's model_1); the next chunk resumes the experiment's own
    newest run, not RUN again; a folder with no checkpoint is a one-line error that leaves nothing behind."""
    from locojump.training.runner import read_checkpoint

    _, source = trained_run
    first = _train_chunk(tmp_path, "ft", "--finetune_from", str(source))
    assert first.returncode == 0, first.stderr[-2000:]
    assert f"fine-tuning {source}/model_1.pt as ft" in first.stdout
    copy = tmp_path / "ft" / source.name
    assert sorted(p.name for p in copy.glob("model_*.pt")) == ["model_1.pt"]
    assert (copy / "env_cfg.yaml").read_text() == (source / "env_cfg.yaml").read_text()
    (chunk1,) = [p for p in (tmp_path / "ft").iterdir() if p != copy]
    assert read_checkpoint(chunk1 / "model_2.pt")["iter"] == 2

    second = _train_chunk(tmp_path, "ft", "--finetune_from", str(source))
    assert second.returncode == 0, second.stderr[-2000:]
    assert "fine-tuning" not in second.stdout and f"resuming from {chunk1 / 'model_2.pt'}" in second.stdout
    (chunk2,) = [p for p in (tmp_path / "ft").iterdir() if p not in (copy, chunk1)]
    assert read_checkpoint(chunk2 / "model_3.pt")["iter"] == 3

    empty = tmp_path / "empty_run"
    empty.mkdir()
    bad = _train_chunk(tmp_path, "ft_bad", "--finetune_from", str(empty))
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0
    assert f"--finetune_from {empty}: not a run folder" in bad.stderr
    assert not (tmp_path / "ft_bad").exists()
