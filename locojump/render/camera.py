"""A side chase camera on the robot's centre of mass.

The camera looks along +y at the sagittal plane (the robot runs left to right), far enough back that
the view is `view_width` metres wide at the robot: a whole jump (up to 0.9 m in the examples) and the
next terrain block ahead fit in it. It follows a low-passed COM so the trot's bobbing does not shake
the picture, and leads the robot by `lead` metres so more of what is ahead is in view than behind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass
class ChaseCameraConfig:
    view_width: float = 3.0    # m, horizontal extent of the view in the robot's plane
    elevation: float = -16.0   # deg, looking slightly down
    azimuth: float = 90.0      # deg: the camera sits on the -y side, +x points right in the picture
    lead: float = 0.35         # m the view centre runs ahead of the COM
    height: float = 0.05       # m above the smoothed COM height the camera aims at
    tau_xy: float = 0.15       # s, low-pass time constants of the followed point
    tau_z: float = 0.6


def distance_for_width(width: float, fovy_deg: float, aspect: float) -> float:
    """Camera distance at which a perspective view of vertical field `fovy_deg` spans `width` metres."""
    half_h = math.tan(math.radians(fovy_deg) / 2.0)
    return width / (2.0 * half_h * aspect)


class ChaseCamera:
    """One MjvCamera per followed robot; `update` moves it towards the robot's COM."""

    def __init__(self, fovy_deg: float, aspect: float, cfg: ChaseCameraConfig | None = None):
        self.cfg = cfg or ChaseCameraConfig()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = self.cfg.azimuth, self.cfg.elevation
        self.camera.distance = distance_for_width(self.cfg.view_width, fovy_deg, aspect)
        self._target: np.ndarray | None = None

    def update(self, com: np.ndarray, dt: float) -> mujoco.MjvCamera:
        """Follow `com` [3] after `dt` seconds (the first call jumps straight to it)."""
        com = np.asarray(com, dtype=float)
        if self._target is None or not np.isfinite(self._target).all():
            self._target = com.copy()
        else:
            a_xy = 1.0 - math.exp(-dt / self.cfg.tau_xy)
            a_z = 1.0 - math.exp(-dt / self.cfg.tau_z)
            self._target[:2] += a_xy * (com[:2] - self._target[:2])
            self._target[2] += a_z * (com[2] - self._target[2])
        self.camera.lookat[:] = self._target + np.array([self.cfg.lead, 0.0, self.cfg.height])
        return self.camera
