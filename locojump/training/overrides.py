"""`train.py --set KEY=VALUE`: change one field of a task's env or PPO config from the command line.

KEY is the field's dotted path in the nested config classes, e.g. ``rewards.tracking_sigma.pos`` (env
config) or ``algorithm.entropy_coef`` (PPO config); its first part names a section of exactly one of
the two. VALUE is read as YAML (``0.0025``, ``true``, ``[1, 1, 1]``, ``inductor``) and must have the
field's type: a number for a number, a list of the same length for a tuple. The run's saved configs hold
the result, so the run (and a resume of it) is rebuilt with it.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from dataclasses import fields, is_dataclass
from typing import Any

import yaml

from locojump.envs.go2_locojump_config import fields_of
from locojump.errors import LocoJumpError

__all__ = ["apply_overrides"]


def _field_names(value: object) -> set[str]:
    """The fields of a config section (a nested-class instance or a dataclass such as ControllerConfig)."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name for f in fields(value)}
    return set(fields_of(value))


def _current(cfg: object, path: list[str], key: str) -> Any:
    value = cfg
    for i, part in enumerate(path):
        names = _field_names(value) if hasattr(value, "__dict__") else set()
        if part not in names:
            where = ".".join(path[:i]) or "the config"
            raise LocoJumpError(f"--set {key}: {where} has no field {part!r}; it has {', '.join(sorted(names))}")
        value = getattr(value, part)
    return value


def _checked(current: Any, value: Any, key: str) -> Any:
    """`value` if it fits the field's `current` value's type (an int is a float's value too)."""
    def bad(kind: str) -> LocoJumpError:
        return LocoJumpError(f"--set {key}: expected {kind}, got {value!r}")

    if current is None or (isinstance(current, str) and value is None):
        return value
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise bad("true or false")
    elif isinstance(current, numbers.Integral):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise bad("an integer")
    elif isinstance(current, numbers.Real):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise bad("a number")
        value = float(value)
    elif isinstance(current, str):
        if not isinstance(value, str):
            raise bad("a string")
    elif isinstance(current, (tuple, list)):
        if not isinstance(value, list) or len(value) != len(current):
            raise bad(f"a list of {len(current)} values")
        value = [_checked(c, v, f"{key}[{i}]") for i, (c, v) in enumerate(zip(current, value, strict=True))]
    elif isinstance(value, dict) or hasattr(current, "__dict__"):
        raise LocoJumpError(f"--set {key}: that is a section; set one of its fields (KEY.field=VALUE)")
    return value


def _nested(path: list[str], value: Any) -> dict:
    out: Any = value
    for part in reversed(path):
        out = {part: out}
    return out


def apply_overrides(env_cfg: object, train_cfg: object, assignments: Iterable[str]) -> list[str]:
    """Apply each ``KEY=VALUE`` to the env config or the PPO config (whichever has KEY's first section);
    returns the keys set. A one-line LocoJumpError names what was wrong and what is allowed."""
    configs = {"env": env_cfg, "train": train_cfg}
    sections = {name: _field_names(cfg) for name, cfg in configs.items()}
    done = []
    for item in assignments:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise LocoJumpError(f"--set {item!r}: expected KEY=VALUE, e.g. rewards.tracking_sigma.pos=0.0025")
        path = key.split(".")
        owners = [name for name, names in sections.items() if path[0] in names]
        if len(owners) != 1:
            known = ", ".join(sorted(sections["env"] | sections["train"]))
            what = "is in both configs" if owners else "is no section of the env or PPO config"
            raise LocoJumpError(f"--set {key}: {path[0]!r} {what}; sections: {known}")
        cfg = configs[owners[0]]
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise LocoJumpError(f"--set {key}: {text!r} is not a YAML value ({e.__class__.__name__})") from e
        value = _checked(_current(cfg, path, key), value, key)
        try:
            cfg.update_from_dict(_nested(path, value))
        except (KeyError, TypeError, ValueError) as e:
            raise LocoJumpError(f"--set {key}: {e}") from e
        done.append(key)
    return done
