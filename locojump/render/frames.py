"""Pictures of simulated Go2 states: one chase-camera view per env, tiled side by side.

A state is what the physics holds per world (qpos, and the terrain boxes and floor as placed there);
it is copied into the render-only model (locojump.render.scene_model), drawn with the overlays, and
labelled. Nothing here touches the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from locojump.errors import LocoJumpError
from locojump.render.camera import ChaseCamera, ChaseCameraConfig
from locojump.render.gl import check_gl
from locojump.render.overlays import ReferenceOverlay, draw_reference
from locojump.render.scene_model import RenderModel, build_render_model

MAX_COLUMNS = 4
# Render-only terrain boxes reach this far below the floor plane: in the physics a box's bottom face
# lies in the (lowered) floor plane, and two coplanar faces are what z-fights in a picture.
BOX_SINK_M = 0.3


@dataclass
class EnvState:
    """One world's state as the renderer needs it (numpy, world frame)."""

    qpos: np.ndarray                    # [nq]
    terrain_pos: np.ndarray             # [K, 3] box centres, in the order of the scene's terrain_<i> geoms
    terrain_size: np.ndarray            # [K, 3] half sizes
    floor_z: float
    reference_point: np.ndarray | None = None   # [3] where the tracker is on the reference


def tile_shape(count: int) -> tuple[int, int]:
    """(rows, columns) for `count` tiles: side by side up to MAX_COLUMNS, then more rows."""
    if count < 1:
        raise LocoJumpError(f"need at least one env to render, got {count}")
    cols = min(count, MAX_COLUMNS)
    return math.ceil(count / cols), cols


class SceneRenderer:
    """Renders EnvStates of the Go2 scene with a chase camera per tile."""

    def __init__(self, tiles: int = 1, width: int = 640, height: int = 360,
                 overlay: ReferenceOverlay | None = None, camera: ChaseCameraConfig | None = None,
                 render_model: RenderModel | None = None, labels: bool = True):
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise LocoJumpError(f"tile size must be even and at least 16 x 16 pixels (video encoders need even "
                                f"sizes), got {width} x {height}")
        check_gl(width, height)
        self.rm = render_model or build_render_model()
        self.model = self.rm.model
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, height, width, max_geom=20000)
        self.width, self.height, self.tiles = width, height, tiles
        self.rows, self.cols = tile_shape(tiles)
        self.overlay, self.labels = overlay, labels
        fovy = float(self.model.vis.global_.fovy)
        self.cameras = [ChaseCamera(fovy, width / height, camera) for _ in range(tiles)]
        self.option = mujoco.MjvOption()   # default groups: 0-2 shown, the hidden collision group 3 not

    def set_state(self, state: EnvState) -> None:
        """Copy one world's state into the render model and compute its kinematics."""
        m, d = self.model, self.data
        if state.qpos.shape != (m.nq,):
            raise LocoJumpError(f"state has {state.qpos.shape} qpos, the render model {m.nq}")
        ids = self.rm.terrain_geom_ids[: len(state.terrain_pos)]
        pos = np.asarray(state.terrain_pos, dtype=float).copy()
        size = np.asarray(state.terrain_size, dtype=float).copy()
        top, bottom = pos[:, 2] + size[:, 2], pos[:, 2] - size[:, 2]
        placed = top > state.floor_z   # the unused boxes are parked far below the floor: left as they are
        bottom = np.where(placed, np.minimum(bottom, state.floor_z - BOX_SINK_M), bottom)
        pos[:, 2], size[:, 2] = 0.5 * (top + bottom), 0.5 * (top - bottom)
        m.geom_pos[ids], m.geom_size[ids] = pos, size
        m.geom_rbound[ids] = np.linalg.norm(size, axis=1)
        m.geom_pos[self.rm.floor_geom_id, 2] = state.floor_z
        d.qpos[:] = state.qpos
        mujoco.mj_kinematics(m, d)
        # MuJoCo poses the world body's geoms once (a plane is never moved again by mj_kinematics), so the
        # terrain and the floor are placed by hand; the world frame is the identity
        static = [*ids, self.rm.floor_geom_id]
        d.geom_xpos[static] = m.geom_pos[static]
        d.geom_xmat[static] = np.eye(3).ravel()
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)

    def com(self) -> np.ndarray:
        """Whole-robot COM of the state last set, with the nominal masses (enough to aim a camera)."""
        base = self.rm.robot_body_ids["body"][0]
        return self.data.subtree_com[base].copy()

    def render_tile(self, index: int, state: EnvState, dt: float, label: str | None = None,
                    overlays: bool = True) -> np.ndarray:
        """[H, W, 3] uint8 view of `state` through tile `index`'s chase camera after `dt` seconds."""
        self.set_state(state)
        camera = self.cameras[index].update(self.com(), dt)
        self.renderer.update_scene(self.data, camera, self.option)
        if overlays and self.overlay is not None:
            draw_reference(self.renderer.scene, self.overlay, state.reference_point)
        image = self.renderer.render().copy()
        if label and self.labels:
            image = _label(image, label)
        return image

    def render(self, states: list[EnvState], dt: float, labels: list[str] | None = None) -> np.ndarray:
        """All tiles as one image: row by row, side by side, black where a grid cell has no env."""
        if len(states) != self.tiles:
            raise LocoJumpError(f"{len(states)} states for {self.tiles} tiles")
        canvas = np.zeros((self.rows * self.height, self.cols * self.width, 3), dtype=np.uint8)
        for i, state in enumerate(states):
            r, c = divmod(i, self.cols)
            tile = self.render_tile(i, state, dt, labels[i] if labels else None)
            canvas[r * self.height:(r + 1) * self.height, c * self.width:(c + 1) * self.width] = tile
        return canvas

    def close(self) -> None:
        self.renderer.close()


def _label(image: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    draw.rectangle((0, 0, 8 + 6 * len(text), 16), fill=(0, 0, 0))
    draw.text((4, 3), text, fill=(255, 255, 255))
    return np.asarray(picture)
