"""YAML sequence files: parse and validate them (with entry index and line in every error).

Schema (more keys are allowed and ignored):

    start: {speed: 0.0}                           # optional initial forward speed, m/s (>= 0)
    primitives:                                   # non-empty list, each one of:
      - {type: stand, duration: 0.5}              # duration > 0, s
      - {type: trot, duration: 2.0, speed: 1.0}   # duration > 0, 0 <= speed <= trot_speed_max
      - {type: jump, distance: 0.6, height: 0.1}  # distance > 0: touchdown COM ahead of the jump's start;
                                                  # optional height (ground step), gap >= 0, repeat >= 1
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PRIMITIVE_FIELDS: dict[str, dict[str, tuple[bool, str]]] = {
    # field: (required, what is allowed)
    "stand": {"duration": (True, "a number > 0 (s)")},
    "trot": {"duration": (True, "a number > 0 (s)"), "speed": (True, "a number >= 0 (m/s)")},
    "jump": {"distance": (True, "a number > 0 (m)"), "height": (False, "a finite number (m), default 0"),
             "gap": (False, "a number >= 0 (m), default 0"), "repeat": (False, "an integer >= 1, default 1")},
}


class SequenceError(ValueError):
    """A sequence file or entry the reference generator cannot use; says which entry and what is allowed."""


@dataclass(frozen=True)
class PrimitiveSpec:
    type: str
    params: dict[str, float]
    index: int          # position in the file's `primitives` list
    line: int | None    # 1-based line of the entry in the file, when known

    def where(self) -> str:
        return f"primitives[{self.index}]" + (f" (line {self.line})" if self.line else "")


@dataclass(frozen=True)
class SequenceSpec:
    primitives: tuple[PrimitiveSpec, ...]
    start_speed: float = 0.0
    source: str = "<sequence>"
    extra: dict = field(default_factory=dict)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def _entry_lines(text: str) -> list[int | None]:
    """1-based line of each item of `primitives`, from yaml's node marks (empty when not found)."""
    import yaml  # lazily: simulation and control import this package without reading YAML

    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return []
    if not isinstance(root, yaml.MappingNode):
        return []
    for key, val in root.value:
        if getattr(key, "value", None) == "primitives" and isinstance(val, yaml.SequenceNode):
            return [item.start_mark.line + 1 for item in val.value]
    return []


def _check_value(spec_where: str, ptype: str, name: str, value: Any) -> float:
    allowed = PRIMITIVE_FIELDS[ptype][name][1]
    bad = SequenceError(f"{spec_where}: {ptype} field '{name}' = {value!r} is not allowed; "
                        f"it must be {allowed}")
    if not _is_number(value):
        raise bad
    v = float(value)
    if name in ("duration", "distance") and not v > 0.0:
        raise bad
    if name in ("speed", "gap") and v < 0.0:
        raise bad
    if name == "repeat" and (v < 1 or v != int(v)):
        raise bad
    return v


def parse_sequence(data: Any, text: str | None = None, source: str = "<sequence>") -> SequenceSpec:
    """Validate an already-loaded YAML document (`text` only supplies line numbers for messages)."""
    lines = _entry_lines(text) if text else []
    if not isinstance(data, dict):
        raise SequenceError(f"{source}: the sequence must be a mapping with a 'primitives' list, got "
                            f"{type(data).__name__}")
    start = data.get("start", {}) or {}
    if not isinstance(start, dict):
        raise SequenceError(f"{source}: 'start' must be a mapping like {{speed: 0.0}}, got {start!r}")
    speed = start.get("speed", 0.0)
    if not _is_number(speed) or float(speed) < 0.0:
        raise SequenceError(f"{source}: start.speed = {speed!r} is not allowed; "
                            "it must be a number >= 0 (m/s)")
    prims = data.get("primitives")
    if not isinstance(prims, list) or not prims:
        raise SequenceError(f"{source}: 'primitives' must be a non-empty list of entries with a 'type' among "
                            f"{sorted(PRIMITIVE_FIELDS)}")
    out = []
    for i, entry in enumerate(prims):
        line = lines[i] if i < len(lines) else None
        where = f"{source}: primitives[{i}]" + (f" (line {line})" if line else "")
        if not isinstance(entry, dict):
            raise SequenceError(f"{where}: an entry must be a mapping with a 'type', got {entry!r}")
        ptype = entry.get("type")
        if ptype not in PRIMITIVE_FIELDS:
            raise SequenceError(f"{where}: unknown primitive type {ptype!r}; allowed types are "
                                f"{sorted(PRIMITIVE_FIELDS)}")
        params = {}
        for name, (required, _) in PRIMITIVE_FIELDS[ptype].items():
            if name not in entry:
                if required:
                    fields = ", ".join(f"{k} ({a})" for k, (_, a) in PRIMITIVE_FIELDS[ptype].items())
                    raise SequenceError(f"{where}: {ptype} is missing the field '{name}'; "
                                        f"{ptype} takes {fields}")
                continue
            params[name] = _check_value(where, ptype, name, entry[name])
        out.append(PrimitiveSpec(ptype, params, i, line))
    extra = {k: v for k, v in data.items() if k not in ("start", "primitives")}
    return SequenceSpec(tuple(out), float(speed), source, extra)


def load_sequence(path: str | Path) -> SequenceSpec:
    """Read and validate a YAML sequence file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise SequenceError(f"cannot read sequence file {path}: {e.strerror or e}") from e
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise SequenceError(f"{path}{at}: not valid YAML: {getattr(e, 'problem', e)}") from e
    return parse_sequence(data, text, str(path))


def as_spec(sequence: SequenceSpec | dict | str | Path) -> SequenceSpec:
    """Accept a spec, a loaded YAML mapping, or a file path."""
    if isinstance(sequence, SequenceSpec):
        return sequence
    if isinstance(sequence, dict):
        return parse_sequence(sequence)
    return load_sequence(sequence)


def build_reference(sequence: SequenceSpec | dict | str | Path, dt: float = 0.002, cfg: Any = None):
    """See `locojump.reference.builder.build_reference` (kept here as the sequence's entry point)."""
    from locojump.reference.builder import build_reference as _build

    return _build(sequence, dt, cfg)
