"""Device selection shared by the simulator, the scripts and the tests."""

from __future__ import annotations

import torch

from locojump.errors import LocoJumpError


def resolve_device(device: str | None) -> str:
    """'auto'/None -> 'cuda:0' when a GPU is present, else 'cpu'. 'cuda' without a GPU is an error."""
    if device in (None, "auto"):
        return "cuda:0" if torch.cuda.is_available() else "cpu"
    if device == "cpu":
        return "cpu"
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise LocoJumpError(f"--device {device} was asked for but no CUDA GPU is visible to torch; "
                                "use --device cpu or --device auto")
        return "cuda:0" if device == "cuda" else device
    raise LocoJumpError(f"unknown device {device!r}; allowed: auto, cpu, cuda, cuda:N")
