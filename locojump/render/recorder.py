"""Frames of a running TrackedGo2 (the simulated worlds behind `locojump.evaluate`): env 0, or the
first K envs tiled, each with its chase camera and the reference overlays."""

from __future__ import annotations

import numpy as np

from locojump.errors import LocoJumpError
from locojump.render.frames import EnvState, SceneRenderer
from locojump.render.overlays import ReferenceOverlay


class WorldRecorder:
    """Reads the first `envs` worlds of `world` (a locojump.envs.tracking.TrackedGo2) and renders them."""

    def __init__(self, world, reference=None, envs: int = 1, every: int = 1, width: int = 640, height: int = 360):
        if not 1 <= envs <= world.num_envs:
            raise LocoJumpError(f"cannot show {envs} envs of {world.num_envs} (--video_envs must be 1..--num_envs)")
        self.world, self.envs = world, envs
        self.frame_dt = every * world.sim.dt
        overlay = ReferenceOverlay.from_reference(reference) if reference is not None else None
        self.renderer = SceneRenderer(envs, width, height, overlay)
        sim_names = [world.sim.mjm.geom(i).name for i in world.sim.terrain_geom_ids]
        render_names = [self.renderer.model.geom(i).name for i in self.renderer.rm.terrain_geom_ids]
        if sim_names != render_names[: len(sim_names)]:
            raise LocoJumpError(f"simulated terrain geoms {sim_names} are not the render model's {render_names}")
        self.steps = 0

    def states(self) -> list[EnvState]:
        sim, k = self.world.sim, self.envs
        ids = list(sim.terrain_geom_ids)
        qpos = sim.qpos[:k].detach().cpu().numpy().astype(float)
        pos = sim.geom_pos[:k, ids].detach().cpu().numpy().astype(float)
        size = sim.geom_size[:k, ids].detach().cpu().numpy().astype(float)
        floor = sim.geom_pos[:k, sim.floor_geom_id, 2].detach().cpu().numpy().astype(float)
        ref = self.world.last_reference
        points = ref.pos[:k].detach().cpu().numpy().astype(float) if ref is not None else [None] * k
        return [EnvState(qpos[i], pos[i], size[i], float(floor[i]), points[i]) for i in range(k)]

    def render(self) -> np.ndarray:
        """The current picture (call it every `every` physics steps: the cameras' smoothing assumes so)."""
        t = self.steps * self.frame_dt
        self.steps += 1
        labels = [f"env {i}  t = {t:5.2f} s" for i in range(self.envs)]
        return self.renderer.render(self.states(), self.frame_dt, labels)

    def close(self) -> None:
        self.renderer.close()
