"""Test setup: warp kernels compile once into the project's ignored cache and are reused."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".cache" / "warp"))
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def go2_mjcf():
    import mujoco

    from locojump.assets import go2_scene_path

    model = mujoco.MjModel.from_xml_path(str(go2_scene_path()))
    return model
