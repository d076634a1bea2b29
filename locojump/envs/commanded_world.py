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
So the controller runs unchanged: the default Warp kernel, and `TrackedGo2.step(k)`'s whole-loop Warp
graph, since the per-step updates are two Warp launches too (the gait clock and its horizon,
locojump/controllers/gait_kernel.py, and `advance_command_kernel`): a graph records Warp launches only,
no torch op. The torch backend (`ControllerConfig.backend = "torch"`) reads the same rows through the
tracker. The foot targets go through the existing `delta_feet` input (added to the Raibert landing points).

Why not a `ReferenceCommand` built each step for the torch controller: as short, but that controller is
~600 small torch ops per step, which the loop's graph cannot record, and the Warp kernel, the default,
would then have no no-reference mode. Why not new kernel inputs: that kernel is tested
against the torch controller step by step; this way neither changes. The cost: a [B, 1 + H*spacing, 15]
state array of which one row is read (62 MB at 4096 envs on the GPU).
"""

from __future__ import annotations

import torch
import warp as wp

from locojump.controllers.gait_kernel import GaitStepKernel
from locojump.controllers.gait_sequence import GaitSequencer
from locojump.controllers.locojump_controller import ControllerConfig, ControllerOutput
from locojump.env_masks import mask_of_ids
from locojump.envs.device import resolve_device
from locojump.envs.sim import SimConfig
from locojump.envs.tracking import TrackedGo2, TrackingConfig
from locojump.reference.library import OMEGA, POS, RPY, STATE_DIM, VEL, ReferenceLibrary

# state entries the command kernel moves (the library layout), as Warp constants
_X, _Y = wp.constant(POS.start), wp.constant(POS.start + 1)
_VX, _VY = wp.constant(VEL.start), wp.constant(VEL.start + 1)
_YAW, _YAW_RATE = wp.constant(RPY.start + 2), wp.constant(OMEGA.start + 2)


@wp.kernel(enable_backward=False)
def advance_command_kernel(dt: wp.float32, command: wp.array2d(dtype=wp.float32), ptr: wp.array(dtype=wp.int64)):
    """Env b's command after a physics step: x, y and yaw move on with the target velocity and yaw rate,
    and the tracker's pointer goes back to the command's step (0), which the tracker advanced."""
    b = wp.tid()
    command[b, _X] = command[b, _X] + command[b, _VX] * dt
    command[b, _Y] = command[b, _Y] + command[b, _VY] * dt
    command[b, _YAW] = command[b, _YAW] + command[b, _YAW_RATE] * dt
    ptr[b] = wp.int64(0)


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

    floor_height = 0.0     # flat ground: the floor plane at 0 (TrackedGo2 lowers it for gaps)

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
        # the per-step updates as Warp launches: a captured physics loop records nothing else
        self.gait_kernel = GaitStepKernel(gaits, self.command_contact, spacing_s)
        self._command_args = [wp.from_torch(self.command), wp.from_torch(self.tracker.ptr)]
        wp.load_module(advance_command_kernel.module, device=self.gait_kernel.wp_device)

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
        [n,15] (COM; the ground is at 0), and the command at that state (`reset_masked` on the mask of
        `env_ids`, with the rows of `start_state` and `base_velocity_offset` [n,6] in place)."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else torch.as_tensor(
            env_ids, dtype=torch.long, device=self.device).reshape(-1)
        if ids.numel() == 0:
            return
        mask = mask_of_ids(ids, self.num_envs)
        offset = None
        if base_velocity_offset is not None:      # row i belongs to env ids[i]
            offset = torch.zeros(self.num_envs, 6, device=self.device).index_copy_(
                0, ids, base_velocity_offset.to(self.device, torch.float32))
        start = None if start_state is None else self.command.index_copy(0, ids, start_state.to(self.command))
        self.reset_masked(mask, random_start, new_reference, generator, offset, start)

    def reset_masked(self, mask: torch.Tensor, random_start: bool = False, new_reference: bool = True,
                     generator: torch.Generator | None = None, base_velocity_offset: torch.Tensor | None = None,
                     start_state: torch.Tensor | None = None) -> None:
        """`reset` of the envs of the bool `mask` [B], from the rows of `start_state` [B,15] and
        `base_velocity_offset` [B,6]: masked writes only, no host sync. The gait is the caller's to reset
        (`gaits.reset_masked`) first. `random_start` and `new_reference` are TrackedGo2's and ignored: there
        is no reference to start in."""
        if start_state is not None:
            self.command.copy_(torch.where(mask[:, None], start_state.to(self.command), self.command))
        # the horizon of the gait's first step (later ones are written after each physics step)
        horizon = self.gaits.clock.contact_horizon(self.horizon_times)
        self.command_contact.copy_(torch.where(mask[:, None, None], horizon, self.command_contact))
        super().reset_masked(mask, random_start=False, new_reference=False, generator=generator,
                             base_velocity_offset=base_velocity_offset)

    def physics_step(self, *args, **kwargs) -> ControllerOutput:
        """TrackedGo2's step (same arguments) on the command, then two Warp launches: the gait clock moves
        on and writes the next step's contact horizon, and the command moves on. No host sync, no torch op."""
        out = super().physics_step(*args, **kwargs)
        self.gait_kernel(self.sim.dt)
        wp.launch(advance_command_kernel, dim=self.num_envs, device=self.gait_kernel.wp_device,
                  inputs=[float(self.sim.dt), *self._command_args])
        return out
