"""Sequence errors in the file's terms: schema errors, jumps out of reach with the ranges that build, trots
too short to ramp, and the CLI's one-line failures."""

from pathlib import Path

import pytest

from locojump.reference.builder import ReferenceConfig, build_reference
from locojump.reference.sequence import SequenceError, load_sequence, parse_sequence

EXAMPLES = sorted((Path(__file__).parents[1] / "examples" / "sequences").glob("*.yaml"))
CFG = ReferenceConfig()


STAND = "  - {type: stand, duration: 0.5}\n"


def _load_err(tmp_path, text: str) -> str:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(SequenceError) as e:
        build_reference(load_sequence(f), 0.002, CFG)
    msg = str(e.value)
    assert msg.startswith(str(f)) and "\n" not in msg
    return msg


def test_sequence_error_is_the_packages_error():
    from locojump import errors
    from locojump.reference import SequenceError as exported

    assert exported is SequenceError is errors.SequenceError
    assert issubclass(SequenceError, errors.LocoJumpError) and issubclass(SequenceError, ValueError)


@pytest.mark.parametrize("text,expect", [
    # the three: a misspelt optional key, top-level key and start key no longer pass silently
    ("primitives:\n  - {type: jump, distance: 0.5, heigth: 0.1}\n",
     ["primitives[0] (jump, line 2)", "unknown key 'heigth'", "did you mean 'height'?", "distance (", "gap (",
      "repeat ("]),
    ("strat: {speed: 0.5}\nprimitives:\n" + STAND,
     ["top level (line 1)", "unknown key 'strat'", "did you mean 'start'?", "primitives ("]),
    ("start: {sped: 0.5}\nprimitives:\n" + STAND, ["start (line 1)", "unknown key 'sped'", "'speed'"]),
    # block style: the line of the key itself
    ("primitives:\n" + STAND + "  - type: trot\n    duration: 1.0\n    speed: 0.5\n    sped: 1\n",
     ["primitives[1] (trot, line 6)", "unknown key 'sped'", "speed ("]),
    ("primitives:\n  - {type: jump, distance: 0.4, 3: 1}\n", ["unknown key 3", "jump takes type"]),
    # a misspelt required key: the misspelling is named, not just the missing key
    ("primitives:\n  - {type: jump, distnce: 0.4}\n", ["unknown key 'distnce'", "did you mean 'distance'?"]),
])
def test_unknown_keys_are_errors_that_list_the_allowed_keys(tmp_path, text, expect):
    msg = _load_err(tmp_path, text)
    assert all(s in msg for s in expect), msg


@pytest.mark.parametrize("text,expect", [
    ("primitives:\n  - {type: jump, distance: far}\n", ["primitives[0] (jump, line 2)", "distance = 'far'",
                                                       "a number > 0 (m)"]),
    ("primitives:\n  - {type: jump, distance: [1, 2]}\n", ["distance = [1, 2]", "a number > 0"]),
    ("primitives:\n  - {type: jump, distance: 0.4, height: .nan}\n", ["height = nan", "a finite number"]),
    ("primitives:\n  - {type: jump, distance: .inf}\n", ["distance = inf", "a finite number > 0"]),
    ("primitives:\n  - {type: trot, duration: 1, speed: -.inf}\n", ["speed = -inf", "finite number >= 0"]),
    ("primitives:\n  - {type: jump, distance: 1" + "0" * 400 + "}\n", ["distance = 1000", "finite number"]),
    ("primitives:\n  - {type: stand, duration: -1}\n", ["primitives[0] (stand, line 2)", "duration = -1",
                                                       "(0, 600] (s)"]),
    ("primitives:\n  - {type: stand, duration: 1.0e+9}\n", ["duration = 1000000000.0", "(0, 600]"]),
    ("primitives:\n  - {type: stand, duration: 1e3}\n", ["duration = '1e3'", "a number", "with a dot"]),
    ("primitives:\n  - {type: stand, duration: '0.5'}\n", ["duration = '0.5'", "remove the quotes"]),
    ("primitives:\n  - {type: trot, duration: 1, speed: yes}\n", ["speed = True", "a number >= 0"]),
    ("primitives:\n  - {type: jump, distance: 0.4, repeat: 1.5}\n", ["repeat = 1.5", "an integer in [1, 100]"]),
    ("primitives:\n  - {type: jump, distance: 0.4, repeat: 1000}\n", ["repeat = 1000", "[1, 100]"]),
    ("primitives:\n  - {type: jump, distance: 0.4, gap: -0.1}\n", ["gap = -0.1", ">= 0"]),
    ("primitives:\n  - {type: jump, distance: 0.4, height: -1000}\n", ["height = -1000", ">= -100"]),
    ("primitives:\n" + STAND + "  - stand\n", ["primitives[1] (line 3)", "must be a mapping", "'stand'"]),
    ("primitives:\n  - {type: [jump], distance: 0.4}\n", ["unknown type ['jump']", "allowed types"]),
    ("primitives:\n  - {type: Jump, distance: 0.4}\n", ["unknown type 'Jump'", "did you mean 'jump'?"]),
    ("primitives:\n  - {distance: 0.4}\n", ["primitives[0] (line 2)", "no 'type'"]),
    ("primitives: {type: stand, duration: 1}\n", ["primitives (line 1) = {", "a non-empty list"]),
    ("primitives: []\n", ["primitives (line 1) = []", "non-empty"]),
    ("start: {speed: 0}\n", ["no 'primitives'"]),
    ("start: 0.5\nprimitives:\n" + STAND, ["start (line 1) = 0.5", "a mapping like {speed: 0.0}"]),
    ("start: {speed: .nan}\nprimitives:\n" + STAND, ["start.speed (line 1) = nan", "finite number >= 0"]),
    ("primitives:\n  - {type: jump, distance: 0.4, distance: 0.6}\n", ["line 2", "'distance' appears twice"]),
    ("", ["got an empty document"]),
    ("- {type: stand, duration: 1}\n", ["must be a mapping", "got list"]),
    ("primitives:\n  - {type: stand, duration: 1}\n\t- x\n", ["(line 3): not valid YAML"]),
    # values yaml's own constructors fail on with a ValueError
    ("primitives:\n  - {type: jump, distance: 1" + "0" * 5000 + "}\n", ["not valid YAML", "cannot be read"]),
    ("primitives:\n  - {type: stand, duration: !!float abc}\n", ["not valid YAML", "cannot be read"]),
    ("start: 2020-13-45\nprimitives:\n" + STAND, ["not valid YAML", "month"]),
    ("primitives:\n  - {type: stand, duration: 2001-12-14}\n", ["duration = datetime.date(2001, 12, 14)"]),
    ("primitives:\n  - {type: stand, duration: !!python/object:os.system ls}\n", ["not valid YAML"]),
])
def test_wrong_types_and_values_are_one_line_errors(tmp_path, text, expect):
    msg = _load_err(tmp_path, text)
    assert all(s in msg for s in expect), msg


def test_unreadable_files_are_sequence_errors(tmp_path):
    f = tmp_path / "ref.npz"
    f.write_bytes(b"PK\x03\x04\xff\xfe\x00")
    with pytest.raises(SequenceError, match="not a text"):
        load_sequence(f)
    with pytest.raises(SequenceError, match="cannot read"):
        load_sequence(tmp_path)
    with pytest.raises(SequenceError, match="must be a mapping"):
        build_reference(["not", "a", "mapping"], 0.002, CFG)
    with pytest.raises(SequenceError, match="dt must be"):
        build_reference({"primitives": [{"type": "stand", "duration": 0.5}]}, float("nan"), CFG)
    with pytest.raises(SequenceError, match="too long to show"):   # not even repr() works on it
        parse_sequence({"primitives": [{"type": "jump", "distance": 10**5000}]})


def _bounds(msg: str, field: str, given: str = "") -> tuple[float, float]:
    """(lo, hi) of '<given>, <field> must be in [lo, hi] m' in a message ('(0, hi]': lo 0)."""
    import re

    m = re.search(re.escape(given) + rf"[^;]*?{field} must be in [\[(](-?[\d.]+), (-?[\d.]+)\] m", msg)
    assert m, msg
    return float(m.group(1)), float(m.group(2))


def _builds(prims: list[dict], start: float = 0.0) -> bool:
    try:
        build_reference({"start": {"speed": start}, "primitives": prims}, 0.002, CFG)
        return True
    except SequenceError:
        return False


def test_jump_height_message_gives_the_range_that_holds():
    """The check and the message agree. The old message used the first eq. (4) parameters of the ladder and
    the rise above lift-off, while the check tries the whole ladder up to pronk_steep and a step-up touches
    down at stance height over the step (step_up_touchdown_at_stance), 5 cm below lift-off + height; so
    0.10 and 0.15 m steps build although it said '<= 0.083 m'. Now the ranges come from the check itself."""
    for h in (0.10, 0.15):   # still accepted, where the distance leaves room for a step
        assert _builds([{"type": "jump", "distance": 0.6, "height": h}])
    with pytest.raises(SequenceError) as e:
        build_reference({"primitives": [{"type": "jump", "distance": 0.5, "height": 1.0}]}, 0.002, CFG)
    msg = str(e.value)
    assert "0.083" not in msg and "primitives[0] (jump)" in msg and "height 1 m" in msg
    assert "with distance 0.5 m, height must be 0 (no step fits)" in msg   # 0.5 m is too short for any step
    assert "the highest step from here is 0.2" in msg
    # and with a distance that takes steps, the upper bound is the real one: it builds, 3 mm more does not
    with pytest.raises(SequenceError) as e:
        build_reference({"primitives": [{"type": "jump", "distance": 0.7, "height": 0.25}]}, 0.002, CFG)
    lo, hi = _bounds(str(e.value), "height", "with distance 0.7 m")
    assert 0.15 < hi < 0.25 and lo < -1.0
    for h, ok in ((hi, True), (hi + 0.003, False), (lo, True), (lo - 0.003, False), (0.5 * (lo + hi), True)):
        assert _builds([{"type": "jump", "distance": 0.7, "height": h}]) == ok, h


def test_jump_errors_speak_in_the_files_terms(tmp_path):
    """The issue's 3.0 m jump from rest: no planner state (p0=[12.091, ...], v0=[5.39, ...]) but the entry,
    its line, the field and the range of distances that really build from there."""
    msg = _load_err(tmp_path, "primitives:\n" + STAND + "  - type: jump\n    distance: 3.0\n")
    assert msg.count("primitives[1] (jump, line 3)") == 1 and "distance 3 m" in msg
    assert "after primitives[0] (stand, line 2)" in msg
    assert not any(s in msg for s in ("p0", "v0", "12.091", "5.39", "beta", "pronk from"))
    lo, hi = _bounds(msg, "distance")
    assert lo == 0.0 and 0.5 < hi < 2.0
    assert _builds([{"type": "stand", "duration": 0.5}, {"type": "jump", "distance": hi}])
    assert not _builds([{"type": "stand", "duration": 0.5}, {"type": "jump", "distance": hi + 0.005}])
    # a step the distance leaves no room for: the real minimum distance for that height
    msg = _load_err(tmp_path, "primitives:\n  - {type: jump, distance: 0.5, height: 0.1}\n")
    assert "rear feet to land beyond" in msg
    lo, hi = _bounds(msg, "distance", "with height 0.1 m")
    assert _builds([{"type": "jump", "distance": lo, "height": 0.1}])
    assert not _builds([{"type": "jump", "distance": lo - 0.003, "height": 0.1}])
    # a gap too wide for the jump
    msg = _load_err(tmp_path, "primitives:\n  - {type: jump, distance: 0.3, gap: 2}\n")
    assert "the gap would reach past the touchdown" in msg and "with gap 2 m, no distance works" in msg
    lo, hi = _bounds(msg, "gap", "with distance 0.3 m")
    assert lo == 0.0 and _builds([{"type": "jump", "distance": 0.3, "gap": hi}])
    assert not _builds([{"type": "jump", "distance": 0.3, "gap": hi + 0.003}])


def test_a_landing_without_transition_names_the_jump_and_its_range(tmp_path):
    """A deep drop plans, but no landing transition keeps the COM in the height band: the jump is named
    with the heights whose landing has a transition (found with the transitions solved)."""
    msg = _load_err(tmp_path, "primitives:\n  - {type: jump, distance: 1.0, height: -5}\n" + STAND)
    assert "primitives[0] (jump, line 2)" in msg and "no transition from its landing" in msg
    assert "into primitives[1] (stand, line 3)" in msg and "s0=" not in msg
    lo, hi = _bounds(msg, "height", "with distance 1 m")
    assert -5 < lo < -0.5 < 0 < hi
    prims = [{"type": "jump", "distance": 1.0, "height": lo}, {"type": "stand", "duration": 0.5}]
    assert _builds(prims)
    prims[0]["height"] = lo - 0.003
    assert not _builds(prims)


def test_trot_and_repeat_errors_speak_in_the_files_terms(tmp_path):
    msg = _load_err(tmp_path, "primitives:\n  - {type: trot, duration: 0.1, speed: 1.5}\n" + STAND)
    assert "primitives[0] (trot, line 2): duration = 0.1 s is too short" in msg
    assert "then to 0.00 m/s (the speed primitives[1] (stand, line 3) starts with)" in msg
    need = float(msg.rsplit(">= ", 1)[1].split(" s")[0])
    assert need == pytest.approx(2 * 1.5 / CFG.trot.accel, abs=1e-3)
    assert _builds([{"type": "trot", "duration": need, "speed": 1.5}, {"type": "stand", "duration": 0.5}])
    msg = _load_err(tmp_path, "primitives:\n  - {type: trot, duration: 1, speed: 2.5}\n")
    assert "speed = 2.5 m/s is above the fastest trot" in msg and "[0, 2] m/s" in msg
    msg = _load_err(tmp_path, "start: {speed: 3}\nprimitives:\n" + STAND)
    assert "start.speed = 3 m/s" in msg and "[0, 2] m/s" in msg
    # which repetition of a repeated jump failed (without optimised transitions the second one takes off
    # from the first one's landing, higher than standing)
    with pytest.raises(SequenceError) as e:
        build_reference(EXAMPLES[[p.stem for p in EXAMPLES].index("continuous_jumping")], 0.002,
                        ReferenceConfig(optimize_transitions=False))
    msg = str(e.value)
    assert "primitives[1] (jump, line 6, repetition 2 of 5)" in msg and "not optimised" in msg


def test_planning_errors_are_cheap_until_read(monkeypatch):
    """The sampler redraws on every SequenceError and never reads the message: the ranges in it (dozens of
    what-if plans) are worked out only when it is read, once."""
    from locojump.reference import builder, jump_errors

    calls = []
    explain = jump_errors._explain_jump
    monkeypatch.setattr(jump_errors, "_explain_jump", lambda *a: calls.append(1) or explain(*a))
    with pytest.raises(jump_errors.JumpRangeError) as e:
        builder.check_sequence({"primitives": [{"type": "jump", "distance": 3.0}]}, CFG)
    assert calls == []
    assert "distance must be in (0, " in str(e.value) and str(e.value) == str(e.value)
    assert calls == [1]


def _cli(tmp_path, *args) -> tuple[int, str]:
    import contextlib
    import io

    from locojump.reference.__main__ import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["build", *map(str, args)])
    return rc, err.getvalue()


@pytest.mark.parametrize("text,expect", [
    ("primitives:\n  - {type: jump, distance: 0.5, heigth: 0.1}\n", "unknown key 'heigth'"),
    ("primitives:\n  - {type: jump, distance: .nan}\n", "distance = nan"),
    ("primitives:\n  - {type: jump, distance: far}\n", "distance = 'far'"),
    ("primitives: 3\n", "primitives (line 1) = 3"),
    ("primitives:\n" + STAND + "  - {type: jump, distance: 3.0}\n", "distance must be in (0, "),
    ("primitives:\n  - {type: jump, distance: 1.0, height: -5}\n", "no transition from its landing"),
    ("primitives: [\n", "not valid YAML"),
])
def test_cli_bad_sequence_one_line_exit_2_no_output(tmp_path, text, expect):
    seq = tmp_path / "seq.yaml"
    seq.write_text(text)
    rc, err = _cli(tmp_path, "--sequence", seq, "--out", tmp_path / "ref.npz", "--plot", tmp_path / "ref.png")
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1 and expect in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq.yaml"]


def test_cli_bad_arguments_leave_nothing_behind(tmp_path):
    seq = EXAMPLES[[p.stem for p in EXAMPLES].index("single_trot")]
    for args, expect in ((["--dt", "nan"], "--dt"), (["--plot", tmp_path / "no" / "ref.png"], "--plot"),
                         (["--plot", tmp_path / "ref.notaformat"], "--plot")):
        rc, err = _cli(tmp_path, "--sequence", seq, "--out", tmp_path / "ref.npz", *args)
        assert rc == 2 and err.startswith(f"error: {expect}") and err.count("\n") == 1, err
        assert list(tmp_path.iterdir()) == []   # not even the npz when only the plot failed
    rc, err = _cli(tmp_path, "--sequence", tmp_path / "missing.yaml", "--out", tmp_path / "ref.npz")
    assert rc == 2 and "cannot read" in err and list(tmp_path.iterdir()) == []


def test_cli_process_prints_no_traceback(tmp_path):
    import os
    import subprocess
    import sys

    seq = tmp_path / "seq.yaml"
    seq.write_text("primitives:\n  - {type: jump, distance: 3.0}\n")
    r = subprocess.run([sys.executable, "-m", "locojump.reference", "build", "--sequence", str(seq), "--out",
                        str(tmp_path / "ref.npz")], cwd=Path(__file__).parents[1], capture_output=True, text=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith(f"error: {seq}: primitives[0] (jump, line 2)") and r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr and sorted(p.name for p in tmp_path.iterdir()) == ["seq.yaml"]
