"""Go2 worlds driven by targets and a phase-clock gait instead of a reference (task go2_locojump_noref).

How the controller is driven. Both controller backends read the reference the way the tracker lays it
out: the state at the tracker's pointer and contact flags `horizon_spacing` steps after it, in library
arrays. Here every env owns one library reference whose first step is rewritten before every physics
step, and the pointer stays at 0:
  * the state from the policy's targets (COM velocity, height, roll/pitch, angular velocity; zero
    feed-forward acceleration). x, y and yaw start at the measured pose at each policy step and move with
    the target velocity and yaw rate, so the controller's position gains only hold the course within a
    policy step: there is no absolute position to fall behind (CAJun re-plans from the measured state);
  * the flags from the gait's closed-form horizon (`PeriodicGait.contact_horizon`, gait switches included).
So the controller runs unchanged: the default Warp kernel, one launch per step, and `TrackedGo2.step(k)`'s
CUDA graph, since every write is an in-place torch op on tensors made once; the torch backend
(`ControllerConfig.backend = "torch"`) reads the same rows through the tracker. The foot targets go
through the existing `delta_feet` input (added to the Raibert landing points).

Why not a `ReferenceCommand` built each step for the torch controller: as short, but that controller is
~600 small ops per step (launch-bound on a GPU, several ms per step on the CPU) and the Warp kernel,
the default, would then have no no-reference mode. Why not new kernel inputs: that kernel is tested
against the torch controller step by step; this way neither changes. The cost: a [B, 1 + H*spacing, 15]
state array of which one row is read (62 MB at 4096 envs on the GPU).
"""

from __future__ import annotations

import torch

from locojump.controllers.gait_sequence import GaitSequencer
from locojump.controllers.locojump_controller import ControllerConfig, ControllerOutput
from locojump.envs.device import resolve_device
from locojump.envs.sim import SimConfig
from locojump.envs.terrain import terrain_boxes
from locojump.envs.tracking import TrackedGo2, TrackingConfig
from locojump.reference.library import OMEGA, POS, RPY, STATE_DIM, VEL, ReferenceLibrary

YAW = RPY.start + 2
YAW_RATE = OMEGA.start + 2


def command_library(num_envs: int, length: int, dt: float, device: torch.device) -> ReferenceLibrary:
    """One reference per env, `length` steps of standing on all four feet on flat ground (no terrain
    blocks: the ground height is 0 everywhere), for `CommandedGo2` to overwrite."""
    return ReferenceLibrary(
        states=torch.zeros(num_envs, length, STATE_DIM, device=device),
        contact=torch.ones(num_envs, length, 4, dtype=torch.bool, device=device),
        lengths=torch.full((num_envs,), length, dtype=torch.long, device=device), dt=dt,
        terrain=torch.zeros(num_envs, 1, 3, device=device), terrain_mask=torch.zeros(num_envs, 1, dtype=torch.bool,
                                                                                       device=device),
        segments=[[] for _ in range(num_envs)])


class CommandedGo2(TrackedGo2):
    """`num_envs` Go2s on flat ground, each following its policy's targets under the gait of `gaits`."""

    def __init__(self, gaits: GaitSequencer, sim_cfg: SimConfig, dt: float,
                 controller_cfg: ControllerConfig | None = None, tracking: TrackingConfig | None = None) -> None:
        tracking = tracking or TrackingConfig()
        device = torch.device(resolve_device(sim_cfg.device))
        length = 1 + tracking.horizon_steps * tracking.horizon_spacing
        library = command_library(sim_cfg.num_envs, length, dt, device)
        super().__init__(library, sim_cfg, controller_cfg, tracking)
        if self.tracker.states.data_ptr() != library.states.data_ptr() or (
                self.warp_controller is not None
                and self.warp_controller.ref_states.data_ptr() != library.states.data_ptr()):
            raise RuntimeError("the controller copied the command arrays; their writes would not reach it")
        self.gaits = gaits
        self.tracker.ref.copy_(torch.arange(self.num_envs, device=self.device))
        self.command = library.states[:, 0]                              # [B,15] the state the controller tracks
        self.command_contact = library.contact[:, ::tracking.horizon_spacing]   # [B,1+H,4] the flags it reads
        spacing_s = tracking.horizon_spacing * self.sim.dt
        self.horizon_times = spacing_s * torch.arange(tracking.horizon_steps + 1, device=self.device)

    def _place_terrain(self) -> None:
        """Flat ground: every terrain box parked, the floor plane at 0 (TrackedGo2 lowers it for gaps)."""
        blocks, mask = self.env_terrain()
        centers, half = terrain_boxes(blocks, mask)
        self.sim.set_terrain(centers, half, mask, floor_height=0.0)

    def set_targets(self, pos: torch.Tensor, vel: torch.Tensor, rpy: torch.Tensor, omega: torch.Tensor,
                    feet: torch.Tensor) -> None:
        """The targets held until the next call ([B,3] each, world frame; feet [B,4,3] added to the landing
        points); x, y and yaw then move on with vel and omega at every physics step."""
        for part, value in ((POS, pos), (VEL, vel), (RPY, rpy), (OMEGA, omega)):
            self.command[:, part] = value
        self.delta_feet.copy_(feet)

    def reset(self, env_ids: torch.Tensor | None = None, random_start: bool = False, new_reference: bool = True,
              generator: torch.Generator | None = None, base_velocity_offset: torch.Tensor | None = None,
              start_state: torch.Tensor | None = None) -> None:
        """Put these envs standing, upright and facing +x, at the position and velocity of `start_state`
        [n,15] (COM; the ground is at 0), and the command at that state. The gait is the caller's to reset
        (`gaits.reset`). `random_start` and `new_reference` are TrackedGo2's and ignored: there is no
        reference to start in."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else env_ids.to(self.device)
        if start_state is not None:
            self.command[ids] = start_state.to(self.command)
        self.command_contact[ids] = True
        super().reset(ids, random_start=False, new_reference=False, generator=generator,
                      base_velocity_offset=base_velocity_offset)

    def physics_step(self, delta_state: torch.Tensor | None = None,
                     delta_feet: torch.Tensor | None = None) -> ControllerOutput:
        """The gait's contact horizon into the command, TrackedGo2's step, then the clock and the command
        move on. No host sync."""
        self.command_contact.copy_(self.gaits.clock.contact_horizon(self.horizon_times))
        out = super().physics_step(delta_state, delta_feet)
        self.tracker.ptr.zero_()            # the tracker advanced; the command is always step 0
        self.gaits.step(self.sim.dt)
        dt = self.sim.dt
        self.command[:, 0:2].add_(self.command[:, VEL.start:VEL.start + 2], alpha=dt)
        self.command[:, YAW].add_(self.command[:, YAW_RATE], alpha=dt)
        return out
