"""Built-in tasks. Each entry point imports its heavy modules only when it runs."""

from __future__ import annotations

import argparse
import json

from locojump.tasks import Task, register


def _train_stand(args: argparse.Namespace) -> int:
    from locojump.envs.device import resolve_device
    from locojump.envs.stand_demo import run_stand

    device = resolve_device(args.device)
    n = args.num_envs or (4096 if device.startswith("cuda") else 4)
    print(json.dumps(run_stand(n, args.seconds, device), indent=2))
    return 0


register(Task("go2_stand", "Go2 standing on joint PD + gravity compensation (no learning)", _train_stand))
