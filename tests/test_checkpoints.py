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
