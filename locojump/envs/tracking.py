"""Go2 worlds that follow references: sim + per-env tracker + model-based controller + terrain.

`physics_step` is one 500 Hz step of the data flow reference -> tracker -> controller -> sim; the
residual policy (envs/locojump_env.py) and the model-based evaluation (locojump/evaluate.py) both
drive the robots through it, the policy holding its residual for several physics steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from locojump.controllers.locojump_controller import (
    ControllerConfig,
    ControllerOutput,
    LocoJumpController,
    ReferenceCommand,
    RobotState,
)
from locojump.envs.sim import Go2Sim, SimConfig
from locojump.envs.terrain import PIT_DEPTH, ground_height, terrain_boxes
from locojump.reference.library import ACC, OMEGA, POS, RPY, VEL, ReferenceLibrary
from locojump.reference.tracker import ReferenceTracker


@dataclass
class TrackingConfig:
    horizon_steps: int = 50        # controller contact horizon: 50 x 5 steps = 0.5 s ahead
    horizon_spacing: int = 5
    touchdown_window: int = 25     # steps the tracker may hold or skip for a late/early touchdown
    contact_threshold: float = 5.0  # N of normal force for a foot to count as touching


class TrackedGo2:
    """`num_envs` Go2 robots, each following its own reference of `library`."""

    def __init__(self, library: ReferenceLibrary, sim_cfg: SimConfig, controller_cfg: ControllerConfig | None = None,
                 tracking: TrackingConfig | None = None):
        self.sim = Go2Sim(sim_cfg)
        self.num_envs = sim_cfg.num_envs
        self.device = self.sim.qpos.device
        self.tracking = tracking or TrackingConfig()
        if abs(library.dt - self.sim.dt) > 1e-12:
            raise ValueError(f"reference dt {library.dt} must equal the physics dt {self.sim.dt}")
        self.library = library
        self.tracker = ReferenceTracker(library, self.num_envs, self.device, self.tracking.horizon_steps,
                                        self.tracking.horizon_spacing, self.tracking.touchdown_window)
        self.controller = LocoJumpController(self.num_envs, controller_cfg, device=str(self.device),
                                             control_dt=self.sim.dt)
        self.terrain = library.terrain.to(self.device)
        self.terrain_mask = library.terrain_mask.to(self.device)
        n_boxes = len(self.sim.terrain_geom_ids)
        if self.terrain.shape[1] > n_boxes:
            raise ValueError(f"references have up to {self.terrain.shape[1]} terrain blocks; the scene has "
                             f"{n_boxes} boxes")
        self.last_output: ControllerOutput | None = None
        self.last_reference: ReferenceCommand | None = None  # what the last physics_step tracked

    # ------------------------------------------------------------------ terrain
    def env_terrain(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.terrain[self.tracker.ref], self.terrain_mask[self.tracker.ref]

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        blocks, mask = self.env_terrain()
        return ground_height(blocks, mask, xy[..., 0])

    def _place_terrain(self) -> None:
        blocks, mask = self.env_terrain()
        centers, half = terrain_boxes(blocks, mask)
        self.sim.set_terrain(centers, half, mask, floor_height=PIT_DEPTH)

    # ------------------------------------------------------------------ resets
    def reset(self, env_ids: torch.Tensor | None = None, random_start: bool = False,
              new_reference: bool = True, generator: torch.Generator | None = None) -> None:
        """New reference (or restart) for these envs; the robot is put at the reference state, standing."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else env_ids.to(self.device)
        if ids.numel() == 0:
            return
        self.tracker.reset(ids, random_start=random_start, generator=generator, new_reference=new_reference)
        self._place_terrain()
        state = self.tracker.current()["state"][ids]
        qpos = self.sim.stand_qpos.to(self.device).expand(len(ids), -1).clone()
        offset = self.controller.com_offset
        qpos[:, 0:3] = state[:, POS] - offset
        qvel = torch.zeros(len(ids), self.sim.qvel.shape[1], device=self.device)
        qvel[:, 0:3] = state[:, VEL]
        self.sim.reset_worlds(ids, qpos, qvel)
        self.controller.reset(ids, self.sim.foot_pos[ids].clone())

    # ------------------------------------------------------------------ stepping
    def reference_command(self) -> ReferenceCommand:
        current = self.tracker.current()
        _, horizon_contact = self.tracker.horizon()
        s = current["state"]
        contact = torch.cat([current["contact"].unsqueeze(1), horizon_contact], dim=1)
        return ReferenceCommand(s[:, POS], s[:, VEL], s[:, ACC], s[:, RPY], s[:, OMEGA], contact,
                                self.tracking.horizon_spacing * self.sim.dt)

    def robot_state(self) -> RobotState:
        return RobotState.from_sim(self.sim, self.tracking.contact_threshold)

    def physics_step(self, delta_state: torch.Tensor | None = None,
                     delta_feet: torch.Tensor | None = None) -> ControllerOutput:
        """Controller -> torques -> one physics step -> tracker progress."""
        ref = self.last_reference = self.reference_command()
        out = self.controller.compute(self.robot_state(), ref, delta_state, delta_feet, self.ground_height)
        self.sim.ctrl.copy_(out.torque)
        self.sim.step(1)
        self.tracker.advance(1, self.sim.foot_contact(self.tracking.contact_threshold))
        self.last_output = out
        return out
