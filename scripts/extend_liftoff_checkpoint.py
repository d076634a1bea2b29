"""A go2_locojump run extended with the lift-off timing offset, to fine-tune from (issue 13).

    python scripts/extend_liftoff_checkpoint.py SRC_RUN_DIR OUT_RUN_DIR --delta_liftoff 0.02
    scripts/train_chunk.sh --finetune_from OUT_RUN_DIR ...

OUT gets SRC's configs with `control.delta_liftoff` set (env_cfg.yaml; train_cfg.yaml and rsl_rl_cfg.json as
they are) and SRC's newest full checkpoint (model_<N>.pt with critic and optimiser, same N) grown by the one
new policy output, the lift-off offset, and the one new observation entry, its value in `last_actions`.
The extended policy is exactly SRC's on the old outputs and its new output's mean is identically 0 (the
unshifted schedule): zero rows appended to the actor's last layer (its std extended with the configured
init std), zero input columns inserted into the actor's and the critic's first layers where the entry
enters their inputs (found from the two configs' observation layouts), the observation normalisers' mean 0
and var / std 1 there. The optimiser's moments start empty (they are of the old shapes), with SRC's
parameter groups; the iteration and the env state (curriculum levels) stay, so training resumes where SRC
stopped. OUT is written in a temporary folder and renamed: it is whole or absent.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from locojump.envs.action_spaces import liftoff_scale, num_liftoff_outputs  # noqa: E402
from locojump.envs.go2_locojump_config import Go2LocoJumpCfg  # noqa: E402
from locojump.envs.locojump_env import observation_layout_of  # noqa: E402
from locojump.errors import LocoJumpError  # noqa: E402
from locojump.training.runner import read_checkpoint  # noqa: E402
from locojump.training.runs import ENV_CFG_FILE, RSL_RL_CFG_FILE, TRAIN_CFG_FILE, checkpoints  # noqa: E402

_NORMALISER_FILL = {"obs_normalizer._mean": 0.0, "obs_normalizer._var": 1.0, "obs_normalizer._std": 1.0}
_LAYER = re.compile(r"^mlp\.(\d+)\.weight$")


def entry_labels(layout: dict[str, list[tuple[str, int]]], groups: list[str]) -> list[tuple[str, str, int]]:
    """(group, term, i) of every input entry of a model that reads the observation `groups` in this order."""
    return [(g, term, i) for g in groups for term, size in layout[g] for i in range(size)]


def inserted_index(old: list[tuple[str, str, int]], new: list[tuple[str, str, int]]) -> int:
    """Where `new` has the one entry that `old` lacks (each else the same, in order); an error otherwise."""
    if len(new) != len(old) + 1:
        raise LocoJumpError(f"the extended observation has {len(new)} entries for the old {len(old)}; "
                            "expected one more")
    index = next((i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b), len(old))
    if new[:index] + new[index + 1:] != old:
        raise LocoJumpError(f"the extended observation differs from the old one beyond its new entry {new[index]}")
    return index


def _linear_layers(state: dict[str, torch.Tensor]) -> list[str]:
    """The MLP's weight keys, first layer first (rsl-rl's MLP: `mlp.<index>.weight`)."""
    keys = [k for k in state if _LAYER.match(k)]
    if not keys:
        raise LocoJumpError("the checkpoint's model has no mlp.<i>.weight layers: not an rsl-rl MLPModel")
    return sorted(keys, key=lambda k: int(_LAYER.match(k).group(1)))


def _insert(t: torch.Tensor, index: int, value: float) -> torch.Tensor:
    """`t` with one `value` entry inserted at `index` of its last dim."""
    fill = torch.full((*t.shape[:-1], 1), value, dtype=t.dtype)
    return torch.cat([t[..., :index], fill, t[..., index:]], dim=-1)


def extend_inputs(state: dict[str, torch.Tensor], index: int, old_size: int) -> dict[str, torch.Tensor]:
    """A model's state with an input entry at `index` that it ignores: a zero column in the first layer,
    mean 0 and var / std 1 in the observation normaliser (which maps the entry to 0)."""
    first = _linear_layers(state)[0]
    if state[first].shape[-1] != old_size:
        raise LocoJumpError(f"the checkpoint's {first} reads {state[first].shape[-1]} inputs but the run's config "
                            f"gives {old_size}: the configs and the checkpoint are not of one run")
    out = dict(state)
    out[first] = _insert(state[first], index, 0.0)
    for key, value in _NORMALISER_FILL.items():
        if key in state:
            out[key] = _insert(state[key], index, value)
    return out


def extend_outputs(state: dict[str, torch.Tensor], init_std: float) -> dict[str, torch.Tensor]:
    """An actor's state with one more output of mean 0 (a zero row and bias in the last layer) and std
    `init_std` (rsl-rl's GaussianDistribution: `std_param`, or `log_std_param`)."""
    last = _linear_layers(state)[-1]
    bias = last[: -len("weight")] + "bias"
    out = dict(state)
    out[last] = torch.cat([state[last], torch.zeros(1, state[last].shape[1], dtype=state[last].dtype)])
    out[bias] = torch.cat([state[bias], torch.zeros(1, dtype=state[bias].dtype)])
    for key, value in (("distribution.std_param", init_std), ("distribution.log_std_param", math.log(init_std))):
        if key in state:
            out[key] = torch.cat([state[key], torch.full((1,), value, dtype=state[key].dtype)])
    if not any(k in state for k in ("distribution.std_param", "distribution.log_std_param")):
        raise LocoJumpError("the checkpoint's actor has no distribution.std_param or log_std_param to extend")
    return out


def newest_full_checkpoint(run_dir: Path) -> tuple[Path, dict]:
    """(path, state) of the run's highest model_<N>.pt that training saved whole (critic and optimiser)."""
    for _, path in sorted(checkpoints(run_dir).items(), reverse=True):
        state = read_checkpoint(path, "cpu")
        if "critic_state_dict" in state and "optimizer_state_dict" in state:
            return path, state
    raise LocoJumpError(f"{run_dir} has no full model_<N>.pt (with critic and optimiser) to extend")


def _run_configs(run_dir: Path) -> tuple[dict, dict]:
    """(env_cfg.yaml as data, rsl_rl_cfg.json as data) of a run folder; one-line errors for what is missing."""
    if not run_dir.is_dir():
        raise LocoJumpError(f"{run_dir} is not a run folder")
    for name in (ENV_CFG_FILE, TRAIN_CFG_FILE, RSL_RL_CFG_FILE):
        if not (run_dir / name).is_file():
            raise LocoJumpError(f"{run_dir} lacks {name}: not a run folder that train.py wrote")
    try:
        env_data = yaml.safe_load((run_dir / ENV_CFG_FILE).read_text()) or {}
        return env_data, json.loads((run_dir / RSL_RL_CFG_FILE).read_text())
    except (yaml.YAMLError, json.JSONDecodeError) as e:
        raise LocoJumpError(f"{run_dir}'s configs do not parse: {str(e).splitlines()[0]}") from e


def _env_cfg(data: dict, run_dir: Path) -> Go2LocoJumpCfg:
    cfg = Go2LocoJumpCfg()
    try:
        cfg.update_from_dict(data)
    except (KeyError, TypeError, ValueError) as e:
        raise LocoJumpError(f"{run_dir}/{ENV_CFG_FILE} is not a go2_locojump config of this version: {e}") from e
    return cfg


def extend_run(src: Path, delta_liftoff: float) -> tuple[dict, dict, Path]:
    """(the new env config data, the extended checkpoint, SRC's checkpoint path)."""
    env_data, rsl_rl = _run_configs(src)
    old_cfg = _env_cfg(env_data, src)
    if num_liftoff_outputs(old_cfg.control):
        raise LocoJumpError(f"{src} already has control.delta_liftoff {old_cfg.control.delta_liftoff}: "
                            "nothing to extend")
    new_data = {**env_data, "control": {**env_data.get("control", {}), "delta_liftoff": float(delta_liftoff)}}
    new_cfg = _env_cfg(new_data, src)
    try:
        if liftoff_scale(new_cfg.control, float(new_cfg.env.physics_dt)) <= 0:
            raise ValueError(f"--delta_liftoff must be > 0 to add the lift-off output, got {delta_liftoff}")
    except ValueError as e:
        raise LocoJumpError(str(e)) from e
    path, state = newest_full_checkpoint(src)
    groups = rsl_rl.get("obs_groups") or {}
    if not {"actor", "critic"} <= groups.keys():
        raise LocoJumpError(f"{src}/{RSL_RL_CFG_FILE} has no obs_groups for actor and critic")
    old_layout, new_layout = observation_layout_of(old_cfg), observation_layout_of(new_cfg)
    out = dict(state)
    for model in ("actor", "critic"):
        old = entry_labels(old_layout, groups[model])
        index = inserted_index(old, entry_labels(new_layout, groups[model]))
        out[f"{model}_state_dict"] = extend_inputs(state[f"{model}_state_dict"], index, len(old))
    init_std = float(rsl_rl.get("actor", {}).get("distribution_cfg", {}).get("init_std", 1.0))
    out["actor_state_dict"] = extend_outputs(out["actor_state_dict"], init_std)
    # Adam's moments are of the old shapes and of a policy without the new output: start them afresh
    out["optimizer_state_dict"] = {"state": {}, "param_groups": state["optimizer_state_dict"]["param_groups"]}
    return new_data, out, path


def write_run(src: Path, out_dir: Path, env_data: dict, state: dict, checkpoint_name: str) -> None:
    """OUT whole or not at all: its files go into a temporary folder beside it, renamed at the end."""
    if out_dir.exists():
        raise LocoJumpError(f"{out_dir} exists; give a new folder")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        (tmp / ENV_CFG_FILE).write_text(yaml.safe_dump(env_data, sort_keys=False))
        for name in (TRAIN_CFG_FILE, RSL_RL_CFG_FILE):
            shutil.copyfile(src / name, tmp / name)
        torch.save(state, tmp / checkpoint_name)
        os.rename(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("src", type=Path, help="a go2_locojump run folder (configs and a full model_<N>.pt)")
    parser.add_argument("out", type=Path, help="the run folder to write (must not exist)")
    parser.add_argument("--delta_liftoff", type=float, required=True,
                        help="s of lift-off shift per policy output unit (cfg.control.delta_liftoff), > 0")
    args = parser.parse_args(argv)
    try:
        env_data, state, path = extend_run(args.src, args.delta_liftoff)
        write_run(args.src, args.out, env_data, state, path.name)
    except LocoJumpError as e:
        parser.error(str(e))
    print(f"{args.out}: {path.name} of {args.src} with the lift-off output (delta_liftoff {args.delta_liftoff} s); "
          f"fine-tune with scripts/train_chunk.sh --finetune_from {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
