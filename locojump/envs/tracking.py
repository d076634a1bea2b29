"""Go2 worlds that follow references: sim + per-env tracker + model-based controller + terrain.

`physics_step` is one 500 Hz step of the data flow reference -> tracker -> controller -> sim; the
residual policy (envs/locojump_env.py) and the model-based evaluation (locojump/evaluate.py) both
drive the robots through it, the policy holding its residual for several physics steps.

`step(k)` runs k of them with the residual held in `delta_state` / `delta_feet`. With the Warp
controller (the default) a physics step is Warp kernels only: the controller kernel, MuJoCo Warp's step,
`step_statistics_kernel` (foot contacts and the torque / QP-failure means) and the tracker kernel. The k
steps are then captured once as one Warp graph and replayed on every later call, on the CPU (Warp's
APIC graphs) as on CUDA: an eager controller step launched hundreds of tiny kernels and was launch-bound
(0.84 s per policy step whatever the env count). The capture is Warp's own, not torch's: MuJoCo Warp
allocates scratch arrays inside its collision step, which Warp can record as graph allocations only in
a capture it owns (under a torch capture they failed: "operation not permitted when stream is
capturing"). Everything a step reads or writes from one replay to the next lives in tensors made once
and written in place; a torch op inside the loop would not be recorded, which the CPU test of graph
replay against eager stepping would show.
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass

import torch
import warp as wp

from locojump.controllers.locojump_controller import (
    ControllerConfig,
    ControllerOutput,
    LocoJumpController,
    ReferenceCommand,
    RobotState,
)
from locojump.controllers.qp_solver import QPStatus
from locojump.controllers.warp_controller import WarpLocoJumpController
from locojump.env_masks import mask_of_ids
from locojump.envs.reset_kernels import place_terrain_masked_kernel
from locojump.envs.sim import Go2Sim, SimConfig, terrain_box_geoms
from locojump.envs.terrain import PIT_DEPTH, ground_height, terrain_boxes
from locojump.progress import note
from locojump.reference.library import ACC, OMEGA, POS, RPY, VEL, ReferenceLibrary
from locojump.reference.tracker import ReferenceTracker
from locojump.warp_streams import current_warp_stream


@dataclass
class TrackingConfig:
    horizon_steps: int = 50        # controller contact horizon: 50 x 5 steps = 0.5 s ahead
    horizon_spacing: int = 5
    touchdown_window: int = 25     # steps the tracker may hold or skip for a late/early touchdown
    contact_threshold: float = 5.0  # N of normal force for a foot to count as touching
    capture_graph: bool = True     # capture `step(k)` once as a Warp graph and replay it (Warp controller)
    # Longest actuator delay an env may be given (`torque_delay`), physics steps; 0: no delay line at all
    max_torque_delay_steps: int = 0


@wp.kernel
def torque_delay_kernel(torque: wp.array2d(dtype=wp.float32), delay: wp.array(dtype=wp.int64),
                        history: wp.array3d(dtype=wp.float32), head: wp.array(dtype=wp.int64),
                        filled: wp.array(dtype=wp.int64), ctrl: wp.array2d(dtype=wp.float32)):
    """Per env: push this step's commanded torque into a ring of the last L and apply the one `delay`
    steps old (fewer just after a reset, when the ring holds fewer: the oldest torque since the reset)."""
    b = wp.tid()
    length = wp.int64(history.shape[1])
    h = head[b]
    for j in range(12):
        history[b, h, j] = torque[b, j]
    d = wp.min(delay[b], filled[b])
    src = (h - d + length) % length
    for j in range(12):
        ctrl[b, j] = history[b, src, j]
    head[b] = (h + wp.int64(1)) % length
    filled[b] = wp.min(filled[b] + wp.int64(1), length - wp.int64(1))


@wp.kernel
def step_statistics_kernel(foot_touch_force: wp.array2d(dtype=wp.float32), threshold: float,
                           torque: wp.array2d(dtype=wp.float32), qp_status: wp.array(dtype=wp.int64),
                           solved: wp.int64, qp_iterations: wp.array(dtype=wp.int32), weight: float, first: int,
                           foot_contact: wp.array2d(dtype=wp.bool), torque_sq_mean: wp.array(dtype=wp.float32),
                           qp_failure_rate: wp.array(dtype=wp.float32),
                           qp_iterations_mean: wp.array(dtype=wp.float32)):
    """Per env, after a physics step: the feet touching (touch sensor above `threshold`, read by the
    tracker), and the running means over the physics steps of a policy step (`first`: the first of them)."""
    b = wp.tid()
    for leg in range(4):
        foot_contact[b, leg] = foot_touch_force[b, leg] > threshold
    sq = wp.float32(0.0)   # a dynamic variable: it changes in the loop
    for j in range(12):
        sq += torque[b, j] * torque[b, j]
    failed = wp.float32(0.0)
    if qp_status[b] != solved:
        failed = 1.0
    if first != 0:
        torque_sq_mean[b] = 0.0
        qp_failure_rate[b] = 0.0
        qp_iterations_mean[b] = 0.0
    torque_sq_mean[b] = torque_sq_mean[b] + weight * sq
    qp_failure_rate[b] = qp_failure_rate[b] + weight * failed
    qp_iterations_mean[b] = qp_iterations_mean[b] + weight * wp.float32(qp_iterations[b])


class TrackedGo2:
    """`num_envs` Go2 robots, each following its own reference of `library`."""

    floor_height = PIT_DEPTH     # the floor plane's height, m: a pit under the gaps between blocks

    def __init__(self, library: ReferenceLibrary, sim_cfg: SimConfig, controller_cfg: ControllerConfig | None = None,
                 tracking: TrackingConfig | None = None):
        note("loading the simulator and controller kernels (a first run compiles them into WARP_CACHE_PATH: "
             "about a minute on a CPU) ...")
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
            raise ValueError(f"a reference's terrain has {self.terrain.shape[1]} blocks but the scene has "
                             f"{n_boxes} terrain boxes; each step or gap starts a block, so a sequence may have "
                             f"at most {n_boxes - 1} (a sampler keeps to SamplerConfig.max_terrain_blocks)")
        self._terrain_args = self._terrain_tables()
        self._all_envs = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        self.last_output: ControllerOutput | None = None
        self.last_reference: ReferenceCommand | None = None  # what the last physics_step tracked
        # The controller step as one Warp kernel (the default), or the torch composition above
        self.warp_controller: WarpLocoJumpController | None = None
        if self.controller.cfg.backend == "warp":
            self.warp_controller = WarpLocoJumpController.from_tracked(self)
            tracked, schedule = self.warp_controller.reference, self.warp_controller.output.schedule
            # its outputs are tensors written in place: one ReferenceCommand over them serves every step
            self._warp_reference = ReferenceCommand(
                tracked.pos, tracked.vel, tracked.acc, tracked.rpy, tracked.omega, schedule.contact.unsqueeze(1),
                self.tracking.horizon_spacing * self.sim.dt)
        n, dev = self.num_envs, self.device
        # The residual held between policy steps; the policy writes it in place (`set_residual`).
        self.delta_state = torch.zeros(n, 12, device=dev)
        self.delta_feet = torch.zeros(n, 4, 3, device=dev)
        # reference entries by which the controller's schedule lifts each env's legs off earlier (< 0: later),
        # held like the residual; zeros: the reference's own schedule
        self.liftoff_shift = torch.zeros(n, dtype=torch.int32, device=dev)
        # Per-env means over the physics steps of the last `step(k)`, for rewards and logs.
        self.torque_sq_mean = torch.zeros(n, device=dev)   # sum of tau^2 over the joints, N^2 m^2
        self.qp_failure_rate = torch.zeros(n, device=dev)  # fraction of QP solves not SOLVED
        # interior point iterations per stance QP solve (0 where its warm start was accepted, and in flight);
        # the torch controller does not report them, so it reads 0
        self.qp_iterations_mean = torch.zeros(n, device=dev)
        self.foot_contact_buf = torch.zeros(n, 4, dtype=torch.bool, device=dev)   # after the last step
        adr = [int(a) for a in self.sim.touch_adr]
        if adr != list(range(adr[0], adr[0] + 4)):
            raise ValueError(f"the scene's foot touch sensors must be consecutive, got addresses {adr}")
        # [N, 4] N, a view of the touch sensors: what the controller and the step statistics read
        self.foot_touch_force = self.sim.sensordata[:, adr[0]:adr[0] + 4]
        self._wp_device = self.sim.wp_device
        self._stats_outputs = [wp.from_torch(t) for t in (self.foot_contact_buf, self.torque_sq_mean,
                                                           self.qp_failure_rate, self.qp_iterations_mean)]
        # the stance QP's interior point iterations of the last controller step (zeros: torch controller)
        self._qp_iterations = (wp.from_torch(self.warp_controller.qp_iterations) if self.warp_controller is not None
                               else wp.zeros(n, dtype=wp.int32, device=self._wp_device))
        self._foot_touch_force = wp.from_torch(self.foot_touch_force)
        self._sim_ctrl = wp.from_torch(self.sim.ctrl)
        wp.load_module(step_statistics_kernel.module, device=self._wp_device)
        # Whole-loop graphs need every op of a physics step to be a Warp launch: the Warp controller and
        # the tracker's kernel (the torch composition is the test oracle and runs eagerly).
        self.use_graph = (self.tracking.capture_graph and self.warp_controller is not None
                          and self.tracker._kernel is not None)
        self._graphs: dict[int, object] = {}
        self._capture_stream = wp.Stream(self._wp_device) if self.device.type == "cuda" else None
        # While a capture records, every launch must name Warp's own capture stream object: Warp keys a
        # capture (and MuJoCo Warp's conditional solver loop) by that object, not by the CUDA handle, so a
        # second wrapper of the same handle reads as "not capturing" and the solver tries to synchronise.
        self._recording_stream = None
        self._eager_steps_done: set[int] = set()
        # Actuator delay line (domain randomisation): the torque applied is the one `torque_delay` steps old
        max_delay = int(self.tracking.max_torque_delay_steps)
        if max_delay < 0:
            raise ValueError(f"max_torque_delay_steps must be >= 0, got {max_delay}")
        self.torque_delay = torch.zeros(n, dtype=torch.int64, device=dev)      # physics steps, per env
        self._delay_args = None
        if max_delay > 0:
            history = torch.zeros(n, max_delay + 1, 12, device=dev)
            self._delay_head = torch.zeros(n, dtype=torch.int64, device=dev)
            self._delay_filled = torch.zeros(n, dtype=torch.int64, device=dev)
            self._delay_args = [wp.from_torch(t) for t in (self.torque_delay, history, self._delay_head,
                                                            self._delay_filled)]
            wp.load_module(torque_delay_kernel.module, device=self._wp_device)

    # ------------------------------------------------------------------ terrain
    def env_terrain(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.terrain[self.tracker.ref], self.terrain_mask[self.tracker.ref]

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        blocks, mask = self.env_terrain()
        return ground_height(blocks, mask, xy[..., 0])

    def _terrain_tables(self) -> tuple[list, list]:
        """The Warp inputs of `place_terrain_masked_kernel` but the mask, and its outputs: per library
        reference [R, K] the boxes' positions, sizes and radii as Go2Sim.set_terrain computes them from
        its blocks (parked where a block is not valid, and beyond the reference's blocks), made once
        rather than for every env at every reset."""
        sim = self.sim
        centers, half = terrain_boxes(self.terrain, self.terrain_mask)       # [R, m, 3]
        parked = sim._parked_terrain_pos.to(centers.device)
        pos, size, rbound = terrain_box_geoms(centers, half, self.terrain_mask, parked)
        refs, m = self.terrain_mask.shape
        k = len(sim.terrain_geom_ids)
        if m < k:            # boxes no reference uses stay parked (their size is never written)
            pos = torch.cat([pos, parked.expand(refs, k - m, 3)], dim=1)
            size = torch.cat([size, torch.zeros(refs, k - m, 3, device=self.device)], dim=1)
            rbound = torch.cat([rbound, torch.zeros(refs, k - m, device=self.device)], dim=1)
        tables = [t.to(sim.geom_pos.dtype).contiguous() for t in (pos, size, rbound)]
        self._terrain_table_tensors = tables       # kept alive: the Warp views below do not own them
        inputs = [wp.from_torch(self.tracker.ref), *(wp.from_torch(t) for t in tables), m,
                  wp.from_torch(sim._terrain_geom_index), int(sim.floor_geom_id), float(self.floor_height)]
        outputs = [wp.from_torch(t) for t in (sim.geom_pos, sim.geom_size, sim.geom_aabb, sim.geom_rbound,
                                              sim.geom_xpos)]
        return inputs, outputs

    def _place_terrain(self, mask: torch.Tensor | None = None) -> None:
        """The terrain of each env's reference in its world, for the envs of the bool `mask` [N] (all:
        None). One kernel launch: what Go2Sim.set_terrain writes, read from the per-reference tables."""
        mask = self._all_envs if mask is None else mask
        inputs, outputs = self._terrain_args
        wp.launch(place_terrain_masked_kernel, dim=self.num_envs, device=self._wp_device, stream=self._stream(),
                  inputs=[wp.from_torch(mask), *inputs], outputs=outputs)

    # ------------------------------------------------------------------ resets
    def reset(self, env_ids: torch.Tensor | None = None, random_start: bool = False,
              new_reference: bool = True, generator: torch.Generator | None = None,
              base_velocity_offset: torch.Tensor | None = None) -> None:
        """New reference (or restart) for these envs (all by default); the robot is put at the reference
        state, standing, with `base_velocity_offset` [n, 6] (world linear, body angular) added to its
        velocity. `reset_masked` on the mask of `env_ids`."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else torch.as_tensor(
            env_ids, device=self.device, dtype=torch.long).reshape(-1)
        if ids.numel() == 0:
            return
        offset = None
        if base_velocity_offset is not None:      # row i belongs to env ids[i]
            offset = torch.zeros(self.num_envs, 6, device=self.device).index_copy_(
                0, ids, base_velocity_offset.to(self.device, torch.float32))
        mask = mask_of_ids(ids, self.num_envs)
        self.reset_masked(mask, random_start, new_reference, generator, offset)

    def reset_masked(self, mask: torch.Tensor, random_start: bool = False, new_reference: bool = True,
                     generator: torch.Generator | None = None,
                     base_velocity_offset: torch.Tensor | None = None) -> None:
        """`reset` of the envs of the bool `mask` [N], with `base_velocity_offset` [N, 6] (rows of the
        other envs unused): tensors of fixed shape and masked writes only, so no host sync and nothing
        that depends on how many envs reset (an empty mask moves no state)."""
        self.tracker.reset_masked(mask, random_start=random_start, generator=generator, new_reference=new_reference)
        self._place_terrain(mask)
        state = self.tracker.current()["state"]
        qpos = self.sim.stand_qpos.to(self.device).expand(self.num_envs, -1).clone()
        qpos[:, 0:3] = state[:, POS] - self.controller.com_offset
        qvel = torch.zeros_like(self.sim.qvel)
        qvel[:, 0:3] = state[:, VEL]
        if base_velocity_offset is not None:
            qvel[:, 0:6] += base_velocity_offset.to(qvel)
        self.sim.reset_worlds_masked(mask, qpos, qvel)
        feet = self.sim.foot_pos       # a gather of the sites: a tensor of its own, no clone needed
        if self.warp_controller is not None:
            self.warp_controller.reset(mask, feet)
        else:
            self.controller.reset_masked(mask, feet)
        if self._delay_args is not None:
            self._delay_filled.masked_fill_(mask, 0)   # the delay line starts empty: no torque from before

    def set_torque_delay(self, env_ids: torch.Tensor, steps: torch.Tensor) -> None:
        """Actuator delay of these envs, in physics steps (0 .. TrackingConfig.max_torque_delay_steps). The
        range check reads the values on the host (a GPU sync); the domain randomiser sets its clamped draws
        with `set_torque_delay_masked` instead."""
        limit = int(self.tracking.max_torque_delay_steps)
        if bool(((steps < 0) | (steps > limit)).any()):
            raise ValueError(f"torque delays must be 0..{limit} physics steps (TrackingConfig."
                             f"max_torque_delay_steps), got {steps.min().item()}..{steps.max().item()}")
        self.torque_delay[env_ids] = steps.to(self.torque_delay)

    def set_torque_delay_masked(self, mask: torch.Tensor, steps: torch.Tensor) -> None:
        """Actuator delay [N] (physics steps, already in 0 .. max_torque_delay_steps) of the envs of the bool
        `mask` [N]; no range check and no host sync."""
        torch.where(mask, steps.to(self.torque_delay), self.torque_delay, out=self.torque_delay)

    # ------------------------------------------------------------------ stepping
    def reference_command(self) -> ReferenceCommand:
        """The reference state at the pointer and the contact schedule ahead, its lift-offs moved by the
        held `liftoff_shift` (the Warp controller's kernel reads the same from the library)."""
        s = self.tracker.current()["state"]
        contact = self.tracker.schedule_contact(self.liftoff_shift)
        return ReferenceCommand(s[:, POS], s[:, VEL], s[:, ACC], s[:, RPY], s[:, OMEGA], contact,
                                self.tracking.horizon_spacing * self.sim.dt)

    def robot_state(self) -> RobotState:
        return RobotState.from_sim(self.sim, self.tracking.contact_threshold)

    def physics_step(self, delta_state: torch.Tensor | None = None, delta_feet: torch.Tensor | None = None,
                     weight: float = 1.0, first: bool = True, in_capture: bool = False) -> ControllerOutput:
        """Controller -> torques -> one physics step -> foot contacts and step statistics -> tracker
        progress. No host sync. `weight` / `first`: this step's share of `torque_sq_mean` and
        `qp_failure_rate`, and whether it starts them afresh. `in_capture`: inside a whole-loop graph."""
        delayed = self._delay_args is not None
        if self.warp_controller is not None:   # one kernel; it writes the torques into sim.ctrl itself
            out = self.warp_controller.step_tracked(self, delta_state, delta_feet, write_ctrl=not delayed)
            self.last_reference = self._warp_reference
        else:
            ref = self.last_reference = self.reference_command()
            out = self.controller.compute(self.robot_state(), ref, delta_state, delta_feet, self.ground_height)
            if not delayed:
                self.sim.ctrl.copy_(out.torque)
        torque = wp.from_torch(out.torque if out.torque.is_contiguous() else out.torque.contiguous())
        if delayed:
            wp.launch(torque_delay_kernel, dim=self.num_envs, device=self._wp_device, stream=self._stream(),
                      inputs=[torque, self._delay_args[0]], outputs=[*self._delay_args[1:], self._sim_ctrl])
        self.sim.step_raw(replay_graph=not in_capture)
        wp.launch(step_statistics_kernel, dim=self.num_envs, device=self._wp_device, stream=self._stream(),
                  inputs=[self._foot_touch_force, float(self.tracking.contact_threshold),
                          torque, wp.from_torch(out.qp_status), int(QPStatus.SOLVED), self._qp_iterations,
                          float(weight), int(first)], outputs=self._stats_outputs)
        self.tracker.advance(1, self.foot_contact_buf)
        self.last_output = out
        return out

    def _stream(self):
        """Torch's current stream as Warp's (None on the CPU): every launch keeps one order with torch's."""
        if self._recording_stream is not None:
            return self._recording_stream
        return current_warp_stream(self.device)

    def set_residual(self, delta_state: torch.Tensor, delta_feet: torch.Tensor,
                     liftoff_shift: torch.Tensor | None = None) -> None:
        """Hold this residual ([N,12] reference state, [N,4,3] landing targets and, if given, [N] int
        reference entries by which the schedule's lift-offs come earlier) for the coming steps."""
        self.delta_state.copy_(delta_state)
        self.delta_feet.copy_(delta_feet.reshape(self.delta_feet.shape))
        if liftoff_shift is not None:
            self.liftoff_shift.copy_(liftoff_shift)

    def step(self, substeps: int, check_overflow: bool = True) -> ControllerOutput:
        """`substeps` physics steps holding the residual; fills `torque_sq_mean` and `qp_failure_rate`.
        With `check_overflow` the simulator's overflow flags are then checked (the one host read of the
        call); the RL env reads them per world instead and resets the worlds that overflowed."""
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if self.warp_controller is not None and self.warp_controller.group_threads:
            self.warp_controller.group_alike()   # outside the graph: torch's sort, once per policy step
        if not self.use_graph:
            out = self._steps(substeps)
        elif substeps not in self._eager_steps_done:
            # The first call runs eagerly: it loads every kernel and initialises lazy state, which must
            # not happen during capture. Capture itself records and moves no state (CPU and CUDA).
            out = self._steps(substeps)
            self._eager_steps_done.add(substeps)
        else:
            graph = self._graphs.get(substeps)
            if graph is None:
                try:
                    graph = self._graphs[substeps] = self._capture(substeps)
                except RuntimeError as e:  # a driver or library that refuses the capture: run eagerly
                    warnings.warn(f"graph capture of the control loop failed ({e}); stepping eagerly, "
                                  "which is much slower", RuntimeWarning, stacklevel=2)
                    self.use_graph = False
                    out = self._steps(substeps)
            if graph is not None:
                wp.capture_launch(graph, stream=self._stream())
                out = self.last_output
        if check_overflow:
            self.sim.check_overflow()
        return out

    def _steps(self, substeps: int, in_capture: bool = False) -> ControllerOutput:
        """The k physics steps, every launch on torch's current stream (on CUDA)."""
        context = contextlib.nullcontext()
        if self.device.type == "cuda":
            context = wp.ScopedStream(self._stream(), sync_enter=False)
        with wp.ScopedDevice(self._wp_device), context:
            for i in range(substeps):
                out = self.physics_step(self.delta_state, self.delta_feet, 1.0 / substeps, i == 0, in_capture)
        return out

    def _capture(self, substeps: int):
        """Record `_steps(substeps)` as one Warp graph (Warp's own capture, on its own stream on CUDA, with
        torch's current stream pointed at it so that the launches that follow torch's stream land there)."""
        if self._capture_stream is None:
            with wp.ScopedDevice(self._wp_device), wp.ScopedCapture(device=self._wp_device) as capture:
                self._steps(substeps, in_capture=True)
            return capture.graph
        stream = self._capture_stream
        torch_stream = wp.stream_to_torch(stream)
        torch_stream.wait_stream(torch.cuda.current_stream(self.device))
        self._recording_stream = stream
        try:
            with torch.cuda.stream(torch_stream), wp.ScopedCapture(device=self._wp_device, stream=stream,
                                                                    force_module_load=False) as capture:
                self._steps(substeps, in_capture=True)
        finally:
            self._recording_stream = None
        torch.cuda.current_stream(self.device).wait_stream(torch_stream)
        return capture.graph

