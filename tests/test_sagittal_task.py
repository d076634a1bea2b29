"""`train.py --task go2_locojump_sagittal` on the CPU: the 10-output action space end to end, from one PPO
iteration to the saved run, its actor and its paired evaluation."""

from __future__ import annotations

import json

from script_modules import load_script

from locojump.envs.go2_locojump_config import Go2LocoJumpSagittalCfg, Go2LocoJumpSagittalPPOCfg
from locojump.tasks import get_task

TASK = "go2_locojump_sagittal"
SHORT_TROT = "primitives:\n  - {type: stand, duration: 0.2}\n  - {type: trot, duration: 0.6, speed: 0.5}\n"

train_script, play_script = load_script("train"), load_script("play")


def test_a_sagittal_run_trains_saves_plays_and_evaluates_with_ten_outputs(tmp_path, capsys):
    import torch

    from locojump.evaluate import main as evaluate_main
    from locojump.training.locojump_task import load_run_configs

    env_cfg, train_cfg = Go2LocoJumpSagittalCfg(), Go2LocoJumpSagittalPPOCfg()
    env_cfg.reference.library_size_cpu = 4
    env_cfg.reference.sampler.n_primitives = (1, 2)
    env_cfg.reference.sampler.trot_duration = (1.5, 1.6)
    env_cfg.env.episode_length_s = 0.08                 # 8 policy steps: play's episode stays short
    train_cfg.runner.num_steps_per_env = 4
    root = tmp_path / "logs"
    args = train_script.build_parser().parse_args(
        ["--task", TASK, "--device", "cpu", "--num_envs", "2", "--max_iterations", "1", "--log_root", str(root)])
    assert get_task(TASK).train(args, env_cfg=env_cfg, train_cfg=train_cfg) == 0
    (run,) = (root / TASK).iterdir()                     # its own experiment folder
    actor = torch.load(run / "model_0.pt", weights_only=True)["actor_state_dict"]
    last = max((k for k in actor if k.endswith(".weight")), key=lambda k: int(k.split(".")[1]))
    assert actor[last].shape[0] == 10
    loaded_env, _ = load_run_configs(run)               # the go2_locojump flow rebuilds it as sagittal
    assert loaded_env.control.action_space == "sagittal"

    capsys.readouterr()                                  # training's own output
    assert play_script.main(["--task", TASK, "--load_run", run.name, "--device", "cpu", "--num_envs", "2",
                             "--log_root", str(root)]) == 0
    assert json.loads(capsys.readouterr().out)["checkpoint"] == "model_0.pt"

    seq = tmp_path / "trot.yaml"
    seq.write_text(SHORT_TROT)
    out = tmp_path / "paired.json"
    assert evaluate_main(["--sequence", str(seq), "--load_run", run.name, "--experiment_name", TASK,
                          "--log_root", str(root), "--paired", "--num_envs", "1", "--device", "cpu",
                          "--json", str(out)]) == 0
    metrics = json.loads(out.read_text())
    assert metrics["zero"]["falls"] == metrics["policy"]["falls"] == 0
