"""Frames of a running TrackedGo2 (the simulated worlds behind `locojump.evaluate`): env 0, the first K
envs, or any chosen envs (a zero-residual robot beside a policy's), tiled, each with its chase camera
and the reference overlays."""

from __future__ import annotations

import numpy as np
import torch

from locojump.errors import LocoJumpError
from locojump.render.frames import EnvState, SceneRenderer
from locojump.render.overlays import ReferenceOverlay


class WorldRecorder:
    """Reads worlds of `world` (a locojump.envs.tracking.TrackedGo2) and renders them: the first `envs`, or
    those of `env_ids`, each tile labelled with its name from `names` (default "env <i>")."""

    def __init__(self, world, reference=None, envs: int = 1, every: int = 1, width: int = 640, height: int = 360,
                 env_ids: list[int] | None = None, names: list[str] | None = None):
        if env_ids is None:
            if not 1 <= envs <= world.num_envs:
                raise LocoJumpError(f"cannot show {envs} envs of {world.num_envs} (--video_envs must be "
                                    "1..--num_envs)")
            env_ids = list(range(envs))
        if not env_ids or not all(0 <= i < world.num_envs for i in env_ids):
            raise LocoJumpError(f"cannot show envs {env_ids} of {world.num_envs}")
        if names is not None and len(names) != len(env_ids):
            raise LocoJumpError(f"{len(names)} names for {len(env_ids)} envs")
        self.world, self.env_ids, self.envs = world, list(env_ids), len(env_ids)
        self.names = names or [f"env {i}" for i in env_ids]
        self.frame_dt = every * world.sim.dt
        overlay = ReferenceOverlay.from_reference(reference) if reference is not None else None
        self.renderer = SceneRenderer(self.envs, width, height, overlay)
        sim_names = [world.sim.mjm.geom(i).name for i in world.sim.terrain_geom_ids]
        render_names = [self.renderer.model.geom(i).name for i in self.renderer.rm.terrain_geom_ids]
        if sim_names != render_names[: len(sim_names)]:
            raise LocoJumpError(f"simulated terrain geoms {sim_names} are not the render model's {render_names}")
        self.steps = 0

    def states(self) -> list[EnvState]:
        sim, k = self.world.sim, self.envs
        envs = torch.as_tensor(self.env_ids, device=sim.qpos.device)
        ids = list(sim.terrain_geom_ids)
        qpos = sim.qpos[envs].detach().cpu().numpy().astype(float)
        pos = sim.geom_pos[envs][:, ids].detach().cpu().numpy().astype(float)
        size = sim.geom_size[envs][:, ids].detach().cpu().numpy().astype(float)
        floor = sim.geom_pos[envs, sim.floor_geom_id, 2].detach().cpu().numpy().astype(float)
        ref = self.world.last_reference
        points = ref.pos[envs].detach().cpu().numpy().astype(float) if ref is not None else [None] * k
        return [EnvState(qpos[i], pos[i], size[i], float(floor[i]), points[i]) for i in range(k)]

    def render(self) -> np.ndarray:
        """The current picture (call it every `every` physics steps: the cameras' smoothing assumes so)."""
        t = self.steps * self.frame_dt
        self.steps += 1
        labels = [f"{name}  t = {t:5.2f} s" for name in self.names]
        return self.renderer.render(self.states(), self.frame_dt, labels)

    def close(self) -> None:
        self.renderer.close()
