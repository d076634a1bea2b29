"""Locations of the Go2 description (example-robot-data) and of our generated MuJoCo files."""

from __future__ import annotations

import sys
from pathlib import Path

from locojump.errors import LocoJumpError

REPO_ROOT = Path(__file__).resolve().parents[2]
GO2_RESOURCE_DIR = REPO_ROOT / "resources" / "robots" / "go2"


def example_robot_data_dir() -> Path:
    """The go2_description folder of the example-robot-data wheel (it installs under cmeel.prefix)."""
    candidates = [Path(p) / "cmeel.prefix" / "share" / "example-robot-data" / "robots" / "go2_description"
                  for p in sys.path if p]
    candidates.append(Path(sys.prefix) / "share" / "example-robot-data" / "robots" / "go2_description")
    for path in candidates:
        if (path / "urdf" / "go2.urdf").is_file():
            return path
    raise LocoJumpError("example-robot-data's go2_description was not found; install it with "
                        "`pip install example-robot-data>=6.0`")


def go2_urdf_path() -> Path:
    return example_robot_data_dir() / "urdf" / "go2.urdf"


def go2_srdf_path() -> Path:
    return example_robot_data_dir() / "srdf" / "go2.srdf"


def go2_mjcf_path() -> Path:
    """The generated robot MJCF (regenerate with `python -m locojump.assets.go2`)."""
    return GO2_RESOURCE_DIR / "go2.xml"


def go2_scene_path() -> Path:
    """Robot plus floor: what the simulator loads by default."""
    return GO2_RESOURCE_DIR / "scene.xml"


def require_file(path: Path, what: str) -> Path:
    """Raise a clear error when a model file is missing instead of a deep MuJoCo parse error."""
    path = Path(path)
    if not path.is_file():
        raise LocoJumpError(f"{what} not found at {path}; generate the Go2 model with "
                            "`python -m locojump.assets.go2` or pass an existing file")
    return path
