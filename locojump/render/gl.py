"""An OpenGL context for offscreen rendering, checked before anything is simulated.

MuJoCo picks its GL backend from MUJOCO_GL when `mujoco` is first imported; unset, it tries GLFW,
which needs a display. Headless machines (CI, GPU servers) have EGL or OSMesa instead, so we default
to EGL when nothing is set yet, and say what to do when no context can be made.
"""

from __future__ import annotations

import os
import sys

from locojump.errors import LocoJumpError

_HINT = ("install EGL (Debian/Ubuntu: apt-get install libegl1) and set MUJOCO_GL=egl, or OSMesa "
         "(libosmesa6) and set MUJOCO_GL=osmesa; on a desktop MUJOCO_GL=glfw")


def prefer_headless_gl() -> None:
    """MUJOCO_GL=egl on Linux when it is unset and mujoco is not imported yet (later it has no effect)."""
    if sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = "egl"


def check_gl(width: int = 64, height: int = 64) -> None:
    """Make (and free) one offscreen MuJoCo renderer; a LocoJumpError that says what to install if it fails."""
    prefer_headless_gl()
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as e:  # every backend fails its own way (ImportError, mujoco.FatalError, ...)
        backend = os.environ.get("MUJOCO_GL", "unset")
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise LocoJumpError(f"no OpenGL context for offscreen rendering (MUJOCO_GL={backend}: {first}); {_HINT}") from e
    renderer.close()
