"""Markers drawn into a MuJoCo scene (user geoms, never part of any model): the reference COM path,
the point the tracker is at now, and each jump's planned touchdown, so a viewer sees at once where the
robot was meant to be and to land."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

PATH_RGBA = np.array([1.0, 0.55, 0.1, 0.9], dtype=np.float32)       # orange: the reference
REFERENCE_RGBA = np.array([1.0, 0.35, 0.0, 1.0], dtype=np.float32)
TOUCHDOWN_RGBA = np.array([0.1, 0.8, 0.3, 0.75], dtype=np.float32)  # green: where a jump should land
_NO_MAT = np.eye(3).ravel()


@dataclass(frozen=True)
class ReferenceOverlay:
    """What to draw for one reference: its COM path and its jumps' touchdown COM targets."""

    path: np.ndarray                # [P, 3] reference COM, thinned to a few cm between points
    touchdowns: np.ndarray          # [J, 3] planned COM at each jump's touchdown
    touchdown_ground: np.ndarray    # [J] ground height under each touchdown

    @classmethod
    def from_reference(cls, reference, spacing_s: float = 0.04) -> ReferenceOverlay:
        """From a locojump.reference Reference (its pos, segments and terrain)."""
        step = max(1, int(round(spacing_s / reference.dt)))
        path = np.asarray(reference.pos, dtype=float)
        path = np.concatenate([path[::step], path[-1:]])
        targets = [np.asarray(s["target"]["p_d"], dtype=float) for s in reference.segments if s["type"] == "jump"]
        touchdowns = np.array(targets).reshape(-1, 3)
        blocks = np.asarray(reference.terrain.blocks, dtype=float).reshape(-1, 3)
        return cls(path, touchdowns, np.array([ground_top(blocks, x) for x in touchdowns[:, 0]]))


def ground_top(blocks: np.ndarray, x: float) -> float:
    """Top of the block [x0, x1, top] under x (the nearest block over a gap; 0 without blocks)."""
    if len(blocks) == 0:
        return 0.0
    distance = np.maximum(blocks[:, 0] - x, 0.0) + np.maximum(x - blocks[:, 1], 0.0)
    return float(blocks[int(np.argmin(distance)), 2])


def _next_geom(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None   # the scene is full: drop the marker rather than fail a whole video
    scene.ngeom += 1
    return scene.geoms[scene.ngeom - 1]


def _finish(geom: mujoco.MjvGeom) -> None:
    geom.castshadow = 0   # markers are not objects: a shadow of the path would read as a line on the ground
    geom.emission = 0.3   # and they stay bright whatever the light


def add_sphere(scene: mujoco.MjvScene, pos: np.ndarray, radius: float, rgba: np.ndarray) -> None:
    geom = _next_geom(scene)
    if geom is not None:
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius), np.asarray(pos, float),
                            _NO_MAT, rgba)
        _finish(geom)


def add_disc(scene: mujoco.MjvScene, pos: np.ndarray, radius: float, rgba: np.ndarray) -> None:
    """A flat cylinder lying on the ground at `pos` (its z is the ground top)."""
    geom = _next_geom(scene)
    if geom is not None:
        # 3 mm above the ground top, so the disc never shares a plane with the terrain face under it
        centre = np.asarray(pos, float) + np.array([0.0, 0.0, 0.004])
        # mjv_initGeom takes a cylinder's size as the model does, (radius, half height), and expands it
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CYLINDER, np.array([radius, 0.001, 0.0]), centre,
                            _NO_MAT, rgba)
        _finish(geom)


def add_polyline(scene: mujoco.MjvScene, points: np.ndarray, radius: float, rgba: np.ndarray) -> None:
    for a, b in zip(points[:-1], points[1:], strict=True):
        if np.linalg.norm(b - a) < 1e-6:
            continue
        geom = _next_geom(scene)
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), _NO_MAT, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
        _finish(geom)


def draw_reference(scene: mujoco.MjvScene, overlay: ReferenceOverlay, current: np.ndarray | None) -> None:
    """Path, planned touchdowns and (when given) the current reference point [3]."""
    add_polyline(scene, overlay.path, 0.004, PATH_RGBA)
    for target, ground in zip(overlay.touchdowns, overlay.touchdown_ground, strict=True):
        add_sphere(scene, target, 0.03, TOUCHDOWN_RGBA)
        add_disc(scene, np.array([target[0], target[1], ground]), 0.09, TOUCHDOWN_RGBA)
    if current is not None and np.isfinite(current).all():
        add_sphere(scene, current, 0.025, REFERENCE_RGBA)
