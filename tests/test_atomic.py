"""Whole-or-nothing writes: the target appears complete, with open()'s permissions, or not at all."""

import os
import stat

import pytest

from locojump.atomic import atomic_open, atomic_path, write_text_atomic


def test_write_lands_whole_with_the_permissions_open_gives(tmp_path):
    target = tmp_path / "sub" / "cfg.yaml"
    write_text_atomic(target, "a: 1\n")
    assert target.read_text() == "a: 1\n"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in target.parent.iterdir()] == ["cfg.yaml"]


def test_an_error_mid_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "ref.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_open(target, "wb") as f:
            f.write(b"half of the new")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["ref.npz"]


def test_the_temporary_keeps_the_suffix_and_modes_are_checked(tmp_path):
    with atomic_path(tmp_path / "plot.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name.startswith(".")
        tmp.write_bytes(b"png")
    assert (tmp_path / "plot.png").read_bytes() == b"png"
    with pytest.raises(ValueError, match="mode must start with 'w'"):
        with atomic_open(tmp_path / "x.txt", "a"):
            pass
