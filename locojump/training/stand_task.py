"""The go2_stand demo task: joint PD + gravity compensation, no learning (a physics smoke test)."""

from __future__ import annotations

import argparse
import json


def train(args: argparse.Namespace) -> int:
    from locojump.envs.device import resolve_device
    from locojump.envs.stand_demo import run_stand
    from locojump.errors import LocoJumpError

    if getattr(args, "set", None) or getattr(args, "compile_backend", None):
        raise LocoJumpError("--set / --compile_backend: go2_stand is a fixed demo with no config; leave them out")
    device = resolve_device(args.device)
    n = args.num_envs or (4096 if device.startswith("cuda") else 4)
    print(json.dumps(run_stand(n, args.seconds, device), indent=2))
    return 0
