"""Project plumbing: the README's test command is what CI runs; the CLIs fail with one clear line."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_exactly_the_readme_test_command():
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line.startswith("python3 -m venv")]
    assert len(ci) == 1
    assert ci[0] in (ROOT / "README.md").read_text()
    assert "torch==2.13.0" in ci[0] and "pytest" in ci[0]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_unknown_task_is_one_line():
    proc = _run("train.py", "--task", "go2_backflip")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "error: unknown task 'go2_backflip'; registered tasks: go2_locojump, go2_stand"]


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
