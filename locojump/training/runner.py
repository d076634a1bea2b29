"""rsl-rl's OnPolicyRunner with checkpoints that survive a kill, a full disk and a bad file.

* `save` writes a temporary file next to `model_<it>.pt` and renames it (locojump.atomic): a process
  killed at any moment leaves either the old set of checkpoints or the new one, never a truncated file
  that `--resume` or `play` would pick up. A disk-full or permission error is one `LocoJumpError` line.
* `load` reads with `weights_only=True` (no code runs from a checkpoint), and says in one line what is
  wrong with a file that is not a checkpoint, or one whose observation or action size is not the task's.
* `resume` continues at the iteration after the loaded one (rsl-rl alone runs the loaded one again), with
  the env's own training state (its curriculum levels, `env_state` in the checkpoint) as it was saved.
* TorchScript and ONNX exports are written atomically too.
* The logger keeps rsl-rl's per-step bookkeeping on the device (locojump.training.device_logger): a PPO
  step then reads nothing back from the GPU, and the iteration reads its statistics once, when it is logged.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from locojump.atomic import atomic_path
from locojump.errors import LocoJumpError
from locojump.training.device_logger import DeviceLogger


def save_checkpoint(state: dict, path: Path) -> None:
    """torch.save through a temporary file in the same folder; the previous file stays if this fails."""
    try:
        with atomic_path(Path(path)) as tmp:
            torch.save(state, tmp)
    except OSError as e:
        raise LocoJumpError(f"could not save checkpoint {path}: {e.strerror or e}; the previous checkpoints "
                            "are intact") from e


def read_checkpoint(path: Path, map_location: str | torch.device | None = None) -> dict:
    """A checkpoint's dict, loaded without running code from it; one clear error for a bad file."""
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except FileNotFoundError as e:
        raise LocoJumpError(f"checkpoint {path} does not exist") from e
    except Exception as e:  # noqa: BLE001  (torch raises many kinds for a truncated or foreign file)
        raise LocoJumpError(f"{path} is not a readable checkpoint ({type(e).__name__}); it may be truncated "
                            "or not a model_<it>.pt of this package") from e
    missing = [k for k in ("actor_state_dict", "iter") if not isinstance(state, dict) or k not in state]
    if missing:
        raise LocoJumpError(f"{path} is not a policy checkpoint: it lacks {', '.join(missing)}")
    return state


def actor_only_checkpoint(state: dict) -> dict:
    """The part of a checkpoint that evaluation and play load, the actor with its observation normaliser
    and the iteration: a sixth of the file, without the critic, the optimiser's moments or the env's
    training state. It cannot be resumed from."""
    return {"actor_state_dict": state["actor_state_dict"], "iter": state["iter"], "infos": None}


def zero_last_layer(actor: torch.nn.Module) -> None:
    """Zero the weights and bias of the actor's output layer, so that the untrained policy's mean residual
    is exactly 0 and training starts at the model-based controller (a default-initialised actor's mean
    was 0.08 on average, up to 0.37, in units of the residual scales)."""
    linear = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        linear[-1].weight.zero_()
        linear[-1].bias.zero_()


class LocoJumpRunner(OnPolicyRunner):
    """OnPolicyRunner with atomic, safely loaded checkpoints and a logger without per-step host reads (see
    the module docstring)."""

    def __init__(self, env, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
        super().__init__(env, train_cfg, log_dir, device)
        self.logger = DeviceLogger(log_dir=log_dir, cfg=self.cfg, env_cfg=self.env.cfg, num_envs=self.env.num_envs,
                                   is_distributed=self.is_distributed, gpu_world_size=self.gpu_world_size,
                                   gpu_global_rank=self.gpu_global_rank, device=self.device)

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        """rsl-rl's loop, with its per-step `check_nan` (four host reads per step) left to the logger, which
        checks on the device and raises when the iteration is logged."""
        check = self.cfg.get("check_for_nan", True)
        self.cfg["check_for_nan"] = False
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len)
        finally:
            self.cfg["check_for_nan"] = check

    def save(self, path: str, infos: dict | None = None) -> None:
        state = self.alg.save()
        state["iter"] = self.current_learning_iteration
        state["infos"] = infos
        training_state = getattr(self.env, "training_state", None)
        if training_state is not None:
            state["env_state"] = {k: v.detach().cpu() for k, v in training_state().items()}
        save_checkpoint(state, Path(path))
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        return self._load(Path(path), load_cfg, strict, map_location)["infos"]

    def _load(self, path: Path, load_cfg: dict | None, strict: bool, map_location: str | None) -> dict:
        """Read, check and load a checkpoint into the algorithm; the whole saved dict back."""
        state = read_checkpoint(path, map_location)
        self._check_shapes(state, path)
        load_iteration = self.alg.load(state, load_cfg, strict)
        if load_iteration:
            self.current_learning_iteration = state["iter"]
        return state

    def resume(self, path: str, map_location: str | None = None) -> None:
        """Load everything (models, normalisers, optimiser, the env's curriculum) and continue at the next
        iteration."""
        state = self._load(Path(path), None, True, map_location)
        self.current_learning_iteration += 1
        load_training_state = getattr(self.env, "load_training_state", None)
        if load_training_state is not None:
            load_training_state(state.get("env_state") or {})

    def _check_shapes(self, state: dict, path: Path) -> None:
        """The checkpoint's actor must take this task's observation and give its actions."""
        for key, model in (("actor_state_dict", self.alg.actor), ("critic_state_dict", self.alg.critic)):
            saved = state.get(key)
            if not isinstance(saved, dict):
                continue
            for name, tensor in model.state_dict().items():
                if name in saved and tuple(saved[name].shape) != tuple(tensor.shape):
                    raise LocoJumpError(
                        f"{path} does not fit this task: {key.split('_')[0]} parameter {name} is "
                        f"{tuple(saved[name].shape)} in the checkpoint but {tuple(tensor.shape)} here "
                        f"(observations {self.env.get_observations()['policy'].shape[-1]}, actions "
                        f"{self.env.num_actions}); was it trained with another task or version?")

    def _export_atomically(self, export, path: str, filename: str, **kwargs) -> None:
        """Export into a temporary folder next to `path`, then move the file(s) in (ONNX may write a
        separate .onnx.data file beside the model)."""
        os.makedirs(path, exist_ok=True)
        tmp = tempfile.mkdtemp(dir=path, prefix=".export.")
        try:
            export(tmp, filename, **kwargs)
            for name in sorted(os.listdir(tmp)):
                os.replace(os.path.join(tmp, name), os.path.join(path, name))
        except OSError as e:
            raise LocoJumpError(f"could not export the policy to {path}: {e.strerror or e}") from e
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def export_policy_to_jit(self, path: str, filename: str = "policy.pt") -> None:
        self._export_atomically(super().export_policy_to_jit, path, filename)

    def export_policy_to_onnx(self, path: str, filename: str = "policy.onnx", verbose: bool = False) -> None:
        # torch.onnx's exporter registers torchvision's detection ops when it loads, and without torchvision
        # (not a dependency: the policy is an MLP) it logs one warning per op: four lines of noise per export
        registry = logging.getLogger("torch.onnx._internal.exporter._registration")
        level = registry.level
        registry.setLevel(logging.ERROR)
        try:
            self._export_atomically(super().export_policy_to_onnx, path, filename, verbose=verbose)
        finally:
            registry.setLevel(level)
