"""Files written whole or not at all: a temporary file next to the target, renamed over it at the end.

One helper for every writer in the package (models, run configs, references, evaluation JSON, plots
and videos), so an interrupted run never leaves half a file where a complete one is expected.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path next to `path` with the same suffix (writers that go by it pick the format);
    it replaces `path` when the block ends without an error and is removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    tmp = Path(name)
    try:
        # mkstemp creates the file 0600; the result should get what open() gives (0666 less the umask)
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def atomic_open(path: Path, mode: str = "w") -> Iterator[IO]:
    """`open(path, mode)` for writing, through :func:`atomic_path`."""
    if not mode.startswith("w"):
        raise ValueError(f"atomic_open writes whole files: mode must start with 'w', got {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode) as f:
        yield f


def write_text_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` whole or not at all."""
    with atomic_open(path) as f:
        f.write(text)
