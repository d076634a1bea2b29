"""Project plumbing: the README's test command is what CI runs; the CLIs fail with one clear line."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_unknown_task_is_one_line():
    proc = _run("train.py", "--task", "go2_backflip")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "error: unknown task 'go2_backflip'; registered tasks: go2_locojump, go2_locojump_noref, "
        "go2_locojump_sagittal, go2_stand"]


def test_cuda_without_gpu_is_one_line():
    import torch

    if torch.cuda.is_available():
        return
    proc = _run("train.py", "--task", "go2_stand", "--device", "cuda")
    assert proc.returncode == 2
    assert [line for line in proc.stderr.splitlines() if line.startswith("error:")] == [
        "error: --device cuda was asked for but no CUDA GPU is visible to torch; use --device cpu or --device auto"]
    assert "Traceback" not in proc.stderr


def test_missing_model_file_is_one_line(tmp_path):
    code = ("import sys; from locojump.envs.sim import Go2Sim, SimConfig; from locojump.errors import LocoJumpError\n"
            "try:\n    Go2Sim(SimConfig(num_envs=1, device='cpu', model_path=sys.argv[1]))\n"
            "except LocoJumpError as e:\n    print(f'error: {e}', file=sys.stderr); sys.exit(2)\n")
    proc = _run("-c", code, str(tmp_path / "nope.xml"))
    assert proc.returncode == 2 and "nope.xml" in proc.stderr and "Traceback" not in proc.stderr


def test_help_names_each_tool_lists_the_tasks_and_explains_every_flag():
    import importlib.util

    from locojump import evaluate

    parsers = {"python -m locojump.evaluate": evaluate.build_parser()}
    for name in ("train", "play"):
        spec = importlib.util.spec_from_file_location(f"locojump_cli_{name}", ROOT / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        parsers[f"{name}.py"] = module.build_parser()
    for prog, parser in parsers.items():
        assert parser.prog == prog
        assert all(action.help for action in parser._actions), prog
    for script in ("train.py", "play.py"):
        proc = _run(script, "--help")
        assert proc.returncode == 0 and "go2_locojump" in proc.stdout and "go2_stand" in proc.stdout


def test_bad_env_count_is_one_line_and_leaves_no_run_folder(tmp_path):
    proc = _run("train.py", "--task", "go2_locojump", "--num_envs", "0", "--device", "cpu", "--log_root", str(tmp_path))
    assert proc.returncode == 2 and proc.stderr.strip().splitlines()[-1] == "error: --num_envs must be >= 1, got 0"
    assert "Traceback" not in proc.stderr and not any(tmp_path.iterdir())
