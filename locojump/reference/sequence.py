"""YAML sequence files: parse and validate them (with entry index, type and line in every error).

Schema (no other keys are allowed: a misspelt optional key would otherwise be dropped without a word):

    start: {speed: 0.0}                           # optional initial forward speed, m/s (0 <= speed <= trot_speed_max)
    primitives:                                   # non-empty list, each one of:
      - {type: stand, duration: 0.5}              # 0 < duration <= 600, s
      - {type: trot, duration: 2.0, speed: 1.0}   # 0 < duration <= 600 s, 0 <= speed <= trot_speed_max
      - {type: jump, distance: 0.6, height: 0.1}  # distance > 0: touchdown COM ahead of the jump's start;
                                                  # optional height (ground step, >= -100), gap >= 0,
                                                  # 1 <= repeat <= 100

What a jump can reach (distance, height, gap) depends on where it starts; the builder checks that and
names the ranges that hold for that jump. Every error here is a `SequenceError` with a one-line message.
"""

from __future__ import annotations

import difflib
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from locojump.errors import SequenceError

__all__ = ["PRIMITIVE_FIELDS", "PrimitiveSpec", "SequenceError", "SequenceSpec", "as_spec", "load_sequence",
           "parse_sequence"]

# Upper limits that keep a reference buildable at all: the reference is sampled at dt (a 600 s trot is
# 300 000 samples at 2 ms) and every repetition of a jump is planned and gets a transition solve.
DURATION_MAX = 600.0
REPEAT_MAX = 100
# A jump down a step of depth h flies about sqrt(2 h / g), sampled at dt: the builder names the range
# of heights each jump really reaches, but it cannot sample an unbounded flight (100 m: 4.5 s of it).
DROP_MAX = 100.0

PRIMITIVE_FIELDS: dict[str, dict[str, tuple[bool, str]]] = {
    # field: (required, what is allowed); every primitive also has its `type`. The limits here are the
    # file's; what a trot or jump really reaches depends on the robot and is checked by the builder.
    "stand": {"duration": (True, f"a number in (0, {DURATION_MAX:g}] (s)")},
    "trot": {"duration": (True, f"a number in (0, {DURATION_MAX:g}] (s)"),
             "speed": (True, "a number >= 0 (m/s)")},
    "jump": {"distance": (True, "a number > 0 (m)"),
             "height": (False, f"a number >= -{DROP_MAX:g} (m), default 0"),
             "gap": (False, "a number >= 0 (m), default 0"),
             "repeat": (False, f"an integer in [1, {REPEAT_MAX}], default 1")},
}
TOP_KEYS: dict[str, str] = {"start": "optional, a mapping like {speed: 0.0}",
                            "primitives": "a non-empty list of primitives"}
START_FIELDS: dict[str, str] = {"speed": "a number >= 0 (m/s), default 0"}


@dataclass(frozen=True)
class PrimitiveSpec:
    type: str
    params: dict[str, float]
    index: int          # position in the file's `primitives` list
    line: int | None    # 1-based line of the entry in the file, when known
    source: str = field(default="", compare=False)     # the file it came from ("" when not from a file)
    field_lines: dict[str, int] = field(default_factory=dict, compare=False, repr=False)
    repetition: tuple[int, int] | None = field(default=None, compare=False)   # (k, n) of a repeated jump

    def where(self, name: str | None = None, file: bool = True) -> str:
        """'file: primitives[i] (type, line n)', with the field's own line when it has one (`file`
        False: without the file, for naming another entry inside a message)."""
        line = self.field_lines.get(name, self.line) if name else self.line
        rep = f"repetition {self.repetition[0]} of {self.repetition[1]}" if self.repetition else ""
        prefix = f"{self.source}: " if self.source and file else ""
        return prefix + _entry_name(self.index, self.type, line, rep)


@dataclass(frozen=True)
class SequenceSpec:
    primitives: tuple[PrimitiveSpec, ...]
    start_speed: float = 0.0
    source: str = "<sequence>"
    extra: dict = field(default_factory=dict)   # kept for callers; always empty since unknown keys are errors


def _entry_name(index: int, ptype: Any, line: int | None, extra: str = "") -> str:
    """'primitives[i] (type, line n, extra)', leaving out what is not known."""
    parts = [str(ptype)] if isinstance(ptype, str) and ptype in PRIMITIVE_FIELDS else []
    parts += [f"line {line}"] if line else []
    parts += [extra] if extra else []
    return f"primitives[{index}]" + (f" ({', '.join(parts)})" if parts else "")


def _show(value: Any, limit: int = 40) -> str:
    """repr of a value from the file, cut short: a message stays one readable line."""
    try:
        text = repr(value)
    except ValueError:   # an int of more than 4300 digits has no repr
        text = f"<{type(value).__name__} too long to show>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _key_text(key: Any) -> str:
    """A key as yaml's node holds it (its text), to look up its line; '' when it has none."""
    try:
        return str(key)
    except ValueError:   # an int of more than 4300 digits, from a mapping built in Python
        return ""


def _number(value: Any) -> float | None:
    """The value as a finite float, or None (bools, strings, lists, NaN, inf, ints too big for a float)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        v = float(value)
    except (OverflowError, ValueError, TypeError):
        return None
    return v if math.isfinite(v) else None


def _unknown_key(key: Any, allowed: dict[str, str], what: str) -> str:
    """'unknown key 'heigth' (did you mean 'height'?); <what> takes a (..), b (..)'."""
    near = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6) if isinstance(key, str) else []
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    takes = ", ".join(f"{k} ({a})" for k, a in allowed.items())
    return f"unknown key {_show(key)}{hint}; {what} takes {takes}"


@dataclass
class _Marks:
    """Lines (1-based) of the document's parts, from yaml's node marks; empty when not known."""

    top: dict[str, int] = field(default_factory=dict)
    start: dict[str, int] = field(default_factory=dict)
    items: list[int] = field(default_factory=list)
    item_keys: list[dict[str, int]] = field(default_factory=list)
    duplicate: tuple[str, str, int] | None = None   # (mapping, key, line) of the first repeated key


def _key_lines(node: Any, where: str, marks: _Marks) -> dict[str, int]:
    """key -> line of a mapping node; notes the first key that appears twice (yaml keeps the last)."""
    import yaml

    out: dict[str, int] = {}
    if not isinstance(node, yaml.MappingNode):
        return out
    for key, _ in node.value:
        if not isinstance(key, yaml.ScalarNode) or key.value == "<<":   # merge keys are expanded by yaml
            continue
        if key.value in out and marks.duplicate is None:
            marks.duplicate = (where, key.value, key.start_mark.line + 1)
        out.setdefault(key.value, key.start_mark.line + 1)
    return out


def _marks(text: str) -> _Marks:
    import yaml  # lazily: simulation and control import this package without reading YAML

    marks = _Marks()
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except (yaml.YAMLError, RecursionError):
        return marks
    if not isinstance(root, yaml.MappingNode):
        return marks
    marks.top = _key_lines(root, "the top level", marks)
    for key, val in root.value:
        name = getattr(key, "value", None)
        if name == "start":
            marks.start = _key_lines(val, "start", marks)
        elif name == "primitives" and isinstance(val, yaml.SequenceNode):
            marks.items = [item.start_mark.line + 1 for item in val.value]
            marks.item_keys = [_key_lines(item, f"primitives[{i}]", marks) for i, item in enumerate(val.value)]
    return marks


def _text_number_hint(value: Any) -> str:
    """Why a number the user wrote is text: YAML 1.1 reads 1e9 (no dot) as a string, and quotes make one."""
    if not isinstance(value, str):
        return ""
    try:
        float(value)
    except ValueError:
        return ""
    if "e" in value.lower() and "." not in value:
        return " (YAML reads it as text: write the exponent with a dot, e.g. 1.0e+9)"
    return " (the file has it as text: remove the quotes)"


def _check_value(where: str, ptype: str, name: str, value: Any) -> float:
    allowed = PRIMITIVE_FIELDS[ptype][name][1]
    allowed = allowed.split(", default")[0]
    v = _number(value)
    if v is None:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            # NaN, inf (.nan, .inf in YAML) or an integer too big for a float: say why a number is refused
            allowed = allowed.replace("a number", "a finite number", 1)
        raise SequenceError(f"{where}: {name} = {_show(value)} is not allowed; it must be {allowed}"
                            f"{_text_number_hint(value)}")
    ok = True
    if name == "duration":
        ok = 0.0 < v <= DURATION_MAX
    elif name == "distance":
        ok = v > 0.0
    elif name in ("speed", "gap"):
        ok = v >= 0.0
    elif name == "height":
        ok = v >= -DROP_MAX
    elif name == "repeat":
        ok = 1 <= v <= REPEAT_MAX and v == int(v)
    if not ok:
        raise SequenceError(f"{where}: {name} = {_show(value)} is not allowed; it must be {allowed}")
    return v


def parse_sequence(data: Any, text: str | None = None, source: str = "<sequence>") -> SequenceSpec:
    """Validate an already-loaded YAML document (`text` only supplies line numbers for messages)."""
    marks = _marks(text) if text else _Marks()
    file = source if source != "<sequence>" else ""   # messages name the file when there is one
    pre = f"{file}: " if file else ""
    if marks.duplicate is not None:
        where, key, line = marks.duplicate
        raise SequenceError(f"{pre}line {line}: key {key!r} appears twice in {where}; give each key once")
    if not isinstance(data, dict):
        got = "an empty document" if data is None else f"{type(data).__name__} {_show(data)}"
        raise SequenceError(f"{pre}the sequence must be a mapping with a 'primitives' list (and optionally "
                            f"'start'), got {got}")
    for key in data:
        if key not in TOP_KEYS:
            line = marks.top.get(_key_text(key))
            at = f" (line {line})" if line else ""
            raise SequenceError(f"{pre}top level{at}: {_unknown_key(key, TOP_KEYS, 'a sequence')}")
    start = data.get("start")
    if start is None:   # absent, or `start:` with nothing after it
        start = {}
    s_line = marks.top.get("start")
    s_at = f" (line {s_line})" if s_line else ""
    if not isinstance(start, dict):
        raise SequenceError(f"{pre}start{s_at} = {_show(start)} is not allowed; it must be a mapping like "
                            "{speed: 0.0}")
    for key in start:
        if key not in START_FIELDS:
            line = marks.start.get(_key_text(key), s_line)
            at = f" (line {line})" if line else ""
            raise SequenceError(f"{pre}start{at}: {_unknown_key(key, START_FIELDS, 'start')}")
    raw_speed = start.get("speed", 0.0)
    speed = _number(raw_speed)
    if speed is None or speed < 0.0:
        line = marks.start.get("speed", s_line)
        at = f" (line {line})" if line else ""
        raise SequenceError(f"{pre}start.speed{at} = {_show(raw_speed)} is not allowed; "
                            "it must be a finite number >= 0 (m/s)")
    prims = data.get("primitives")
    if "primitives" not in data:
        raise SequenceError(f"{pre}the sequence has no 'primitives'; it needs a non-empty list of entries with "
                            f"a 'type' among {sorted(PRIMITIVE_FIELDS)}")
    if not isinstance(prims, list) or not prims:
        line = marks.top.get("primitives")
        at = f" (line {line})" if line else ""
        raise SequenceError(f"{pre}primitives{at} = {_show(prims)} is not allowed; it must be a non-empty list "
                            f"of entries with a 'type' among {sorted(PRIMITIVE_FIELDS)}")
    out = []
    for i, entry in enumerate(prims):
        line = marks.items[i] if i < len(marks.items) else None
        keys = marks.item_keys[i] if i < len(marks.item_keys) else {}
        if not isinstance(entry, dict):
            raise SequenceError(f"{pre}{_entry_name(i, None, line)}: an entry must be a mapping with a 'type' "
                                f"among {sorted(PRIMITIVE_FIELDS)}, got {_show(entry)}")
        ptype = entry.get("type")
        if not isinstance(ptype, str) or ptype not in PRIMITIVE_FIELDS:   # (a list is not hashable)
            what = "has no 'type'" if "type" not in entry else f"has unknown type {_show(ptype)}"
            near = difflib.get_close_matches(ptype, list(PRIMITIVE_FIELDS), n=1) if isinstance(ptype, str) else []
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise SequenceError(f"{pre}{_entry_name(i, None, line)}: the entry {what}{hint}; allowed types are "
                                f"{sorted(PRIMITIVE_FIELDS)}")
        fields = PRIMITIVE_FIELDS[ptype]
        spec = PrimitiveSpec(ptype, {}, i, line, file, keys)
        allowed = {"type": ptype, **{k: a for k, (_, a) in fields.items()}}
        for key in entry:
            if key not in allowed:
                raise SequenceError(f"{spec.where(_key_text(key))}: {_unknown_key(key, allowed, ptype)}")
        params = {}
        for name, (required, _) in fields.items():
            if name not in entry:
                if required:
                    takes = ", ".join(f"{k} ({a})" for k, (_, a) in fields.items())
                    raise SequenceError(f"{spec.where()}: {ptype} is missing the field {name!r}; "
                                        f"{ptype} takes {takes}")
                continue
            params[name] = _check_value(spec.where(name), ptype, name, entry[name])
        out.append(PrimitiveSpec(ptype, params, i, line, file, keys))
    return SequenceSpec(tuple(out), float(speed), source)


def load_sequence(path: str | Path) -> SequenceSpec:
    """Read and validate a YAML sequence file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise SequenceError(f"cannot read sequence file {path}: {e.strerror or e}") from e
    except UnicodeDecodeError as e:   # a ValueError, not an OSError: a binary file given by mistake
        raise SequenceError(f"{path}: not a text (UTF-8) file: byte {e.start} cannot be decoded") from e
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        parts = [getattr(e, "context", None), getattr(e, "problem", None)]   # yaml's own words, one line
        problem = ", ".join(str(p) for p in parts if p) or str(e)
        raise SequenceError(f"{path}{at}: not valid YAML: {' '.join(problem.split())}") from e
    except RecursionError as e:
        raise SequenceError(f"{path}: not a usable sequence: nested too deeply") from e
    except (ValueError, TypeError, OverflowError) as e:
        # yaml's constructors let these through: an int of more than 4300 digits, a timestamp with month 13,
        # '!!float abc'
        raise SequenceError(f"{path}: not valid YAML: a value cannot be read ({' '.join(str(e).split())})") from e
    return parse_sequence(data, text, str(path))


def as_spec(sequence: SequenceSpec | dict | str | Path) -> SequenceSpec:
    """Accept a spec, a loaded YAML mapping, or a file path (anything else is reported as not a mapping)."""
    if isinstance(sequence, SequenceSpec):
        return sequence
    if isinstance(sequence, (str, Path)):
        return load_sequence(sequence)
    return parse_sequence(sequence)
