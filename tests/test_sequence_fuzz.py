"""Fuzzing the sequence-file parser and the builder: whatever YAML a user writes, building it either gives
a continuous reference or raises the package's SequenceError with a one-line message, nothing else.

Two kinds of documents: YAML-ish structures (mappings, lists and scalars with the schema's keys, near
misses of them and random ones) and raw text, which mostly stop in the parser; and structurally valid
sequences whose numbers are drawn in and out of range (NaN, inf, strings, huge values among them), which
reach the planner and the transition NLP. Sequences are short and durations small so that each build
stays cheap (a build may run a few CasADi solves). The examples are derandomized (CI sees the same ones
every run) and the hypothesis database is off, so nothing is written into the repository.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_checks import junction_errors

from locojump.reference.builder import Reference, ReferenceConfig, build_reference
from locojump.reference.sequence import SequenceError, load_sequence

CFG = ReferenceConfig()
FUZZ = settings(max_examples=100, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

KEYS = ["start", "primitives", "type", "speed", "duration", "distance", "height", "gap", "repeat",
        "strat", "sped", "heigth", "primitive", "Type", "distnce", "gaps", "repeats", "", "1"]
TYPES = ["stand", "trot", "jump", "Jump", "backflip", " jump", ""]
# values a user gets wrong: YAML's .nan and .inf, strings, lists, booleans, null, huge and negative numbers
SPECIAL = st.sampled_from([0, 0.0, -0.0, -1, -1e-9, math.nan, math.inf, -math.inf, 1e9, 1e308, 10**400,
                           "far", "1.0", [1.0], {"a": 1}, True, False, None, 601, 100.5])


_TMP = tempfile.TemporaryDirectory(prefix="locojump-fuzz-")   # removed when the test process ends


def _write(text: str) -> Path:
    """The document as a file (load_sequence reads files: the CLI's path, with line numbers)."""
    path = Path(_TMP.name) / "seq.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _assert_continuous(ref: Reference) -> None:
    """Finite, on a uniform grid, and continuous: positions advance by the mean velocity times dt, and
    velocities change by no more than the sampled accelerations allow (a jump in v would not)."""
    for a in (ref.t, ref.pos, ref.vel, ref.acc):
        assert np.isfinite(a).all()
    assert len(ref.t) >= 1 and np.allclose(np.diff(ref.t), ref.dt)
    err = junction_errors(ref)
    assert err.size == 0 or err.max() < 1e-6
    if len(ref.t) < 2:
        return
    dt = ref.dt
    # the largest |a| sampled around each step (k-1 .. k+2): inside a step the acceleration of a junction's
    # segment may run past both samples before it switches to the next one's; and a trot's speed ramp
    # (at TrotParams.accel) can be shorter than one step, so that no sample sees it
    a = np.abs(np.pad(ref.acc, ((1, 2), (0, 0)), mode="edge"))
    a_max = np.max([a[i:i + len(ref.t) - 1] for i in range(4)], axis=0) + CFG.trot.accel
    dv = np.abs(np.diff(ref.vel, axis=0))
    assert (dv <= 1.5 * a_max * dt + 1e-6).all()
    dp = np.abs(np.diff(ref.pos, axis=0) - 0.5 * (ref.vel[1:] + ref.vel[:-1]) * dt)
    assert (dp <= a_max * dt * dt + 1e-6).all()


def _build_or_refuse(text: str) -> Reference | None:
    """Load and build; a SequenceError must be one line in the file's terms. Anything else fails the test."""
    try:
        return build_reference(load_sequence(_write(text)), 0.002, CFG)
    except SequenceError as e:
        msg = str(e)
        assert msg and "\n" not in msg, msg
        # the planner's and solver's internal states stay out of the message
        assert not any(s in msg for s in ("p0=", "v0=", "s0=", "s_d=", "Traceback")), msg
        return None


# --------------------------------------------------------------------------------------------------
# arbitrary YAML-ish documents
# --------------------------------------------------------------------------------------------------

_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                     st.text(max_size=6), st.sampled_from(TYPES), SPECIAL)
_keys = st.one_of(st.sampled_from(KEYS), st.text(max_size=5), st.integers(-3, 3))
_yamlish = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(_keys, inner, max_size=5)),
    max_leaves=16)


def _entry() -> st.SearchStrategy[Any]:
    """A mapping that looks like a primitive: a type (or not) and keys of the schema, near misses, others."""
    return st.dictionaries(st.sampled_from(KEYS[2:] + ["type"] * 4), st.one_of(_scalars, st.floats(0.05, 1.0)),
                           max_size=4)


_near_sequences = st.fixed_dictionaries(
    {"primitives": st.one_of(st.lists(st.one_of(_entry(), _yamlish), max_size=3), _yamlish)},
    optional={"start": st.one_of(st.dictionaries(st.sampled_from(["speed", "sped", "Speed"]), _scalars,
                                                 max_size=2), _yamlish),
              "strat": _yamlish})


@FUZZ
@given(doc=st.one_of(_yamlish, _near_sequences))
def test_any_yaml_document_builds_or_is_refused(doc):
    try:
        text = yaml.safe_dump(doc, allow_unicode=True)
    except yaml.YAMLError:   # e.g. a mapping key yaml cannot write
        return
    ref = _build_or_refuse(text)
    if ref is not None:
        _assert_continuous(ref)


@FUZZ
@given(text=st.text(alphabet=list(":-{}[], \n.#&*!|>'\"?%@`0123456789naijtfpyestrugh\t\\"), max_size=60))
def test_raw_text_is_refused_in_one_line(text):
    ref = _build_or_refuse(text)
    if ref is not None:
        _assert_continuous(ref)


# --------------------------------------------------------------------------------------------------
# structurally valid sequences, numbers in and out of range
# --------------------------------------------------------------------------------------------------

_stand = st.fixed_dictionaries({"type": st.just("stand"), "duration": st.floats(0.05, 1.0)})
_trot = st.fixed_dictionaries({"type": st.just("trot"), "duration": st.floats(0.2, 2.5),
                               "speed": st.floats(0.0, 2.3)})
_jump = st.fixed_dictionaries(
    {"type": st.just("jump"), "distance": st.floats(0.05, 1.3)},
    optional={"height": st.floats(-0.4, 0.3), "gap": st.floats(0.0, 0.5), "repeat": st.integers(1, 2)})
NEAR_MISS = {"duration": "durations", "speed": "sped", "distance": "distnce", "height": "heigth", "gap": "gaps",
             "repeat": "repaet", "type": "typ", "start": "strat", "primitives": "primitive"}


@st.composite
def _valid_shape(draw: st.DrawFn) -> dict:
    """A sequence of the right shape, its numbers drawn where jumps and trots live (some out of reach);
    half the time with one slip: a value a user gets wrong (NaN, a string, -1 ...), or a key misspelt in
    an entry or at the top level."""
    doc: dict[str, Any] = {"primitives": draw(st.lists(st.one_of(_stand, _trot, _jump), min_size=1, max_size=3))}
    if draw(st.booleans()):
        doc["start"] = {"speed": draw(st.floats(0.0, 2.2))}
    slip = draw(st.integers(0, 5))
    if slip < 2:
        where = draw(st.sampled_from(doc["primitives"] + ([doc["start"]] if "start" in doc else [])))
        key = draw(st.sampled_from(sorted(where)))
        if slip == 0:
            where[key] = draw(st.one_of(SPECIAL, st.floats(-1e3, 1e3)))
        else:
            where[NEAR_MISS[key]] = where.pop(key)
    elif slip == 2:
        key = draw(st.sampled_from(sorted(doc)))
        doc[NEAR_MISS[key]] = doc.pop(key)
    return doc


@FUZZ
@given(doc=_valid_shape(), flow=st.booleans())
def test_valid_shaped_sequences_build_continuously_or_are_refused(doc, flow):
    ref = _build_or_refuse(yaml.safe_dump(doc, default_flow_style=None if flow else False))
    if ref is not None:
        _assert_continuous(ref)
