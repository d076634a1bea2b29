"""`go2_locojump`: residual PPO over the model-based controller, as an rsl-rl `VecEnv`.

Report section II.E: the policy sees the robot state x, the feet r and the reference ahead
x_1^ref..x_nh^ref, and outputs a residual [dx_1^ref, dr] that the controller adds to the current
reference state and to the swing landing targets. The residual is held for `decimation` physics
steps (500 Hz controller, 100 Hz policy).

Observations are translation invariant: positions are relative to the robot's COM (or to the ground
under the base), never absolute, so a policy trained on one stretch of floor works on any other.
The reward tracks the reference itself, exp(-||x - x_ref||^2_R / sigma) per component, never the
refined target x_ref + dx_ref: a reward on the refined target (the report's form) pays the policy for
moving its own goal (dx = x - x_ref earns full tracking reward, and in flight dx does not even act on
the robot). The residual is penalised as an input, on the raw, unclipped policy output. Each term is a
`_reward_<name>` method whose scale sits in `cfg.rewards.scales` (zero scales are skipped; all are
multiplied by the policy dt, as in legged_gym).

rsl-rl never calls `reset()`: every env is reset in `__init__` and terminated envs are reset inside
`step`, so the observation returned by `step` already belongs to the new episode of a reset env.

Domain randomisation and the curriculum live in their own modules (domain_rand.py, curriculum.py). The
file stays over 400 lines on purpose: legged_gym keeps an env's step, terminations, reward terms and
observation terms in one class, so that a reader sees every term the policy is trained on in one place.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from locojump.assets.go2_description import GRAVITY
from locojump.controllers.locojump_controller import com_from_base
from locojump.controllers.rotations import matrix_to_rpy, quat_to_matrix, rpy_to_matrix
from locojump.env_masks import mask_of_ids
from locojump.envs.action_spaces import RESIDUAL_SIZE, liftoff_scale, liftoff_shift, residual_map
from locojump.envs.curriculum import ReferenceCurriculum
from locojump.envs.domain_rand import DomainRandomizer, max_torque_delay_steps
from locojump.envs.episode_log import EpisodeLog, EpisodeTerm
from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, fields_of
from locojump.envs.sim import SimConfig
from locojump.envs.tracking import TrackedGo2, TrackingConfig
from locojump.errors import TrainingInterrupted
from locojump.metrics import crossed_events, fallen, reference_time_shift, tracking_sq_errors, wrap_angle
from locojump.progress import note
from locojump.reference.library import ACC, OMEGA, POS, RPY, VEL, ReferenceLibrary

NUM_ACTIONS = RESIDUAL_SIZE  # policy outputs of the default ("full") action space: one per residual entry


class MeasuredState(NamedTuple):
    """The robot's state as the policy measures it (with `cfg.noise` once per step, or exact)."""

    com_pos: torch.Tensor       # [N, 3] world
    rpy: torch.Tensor           # [N, 3]
    lin_vel: torch.Tensor       # [N, 3] COM velocity, world
    ang_vel: torch.Tensor       # [N, 3] body frame
    joint_pos: torch.Tensor     # [N, 12]
    joint_vel: torch.Tensor     # [N, 12]
    foot_pos: torch.Tensor      # [N, 4, 3] world


def build_library(cfg: Go2LocoJumpCfg, size: int, device: str) -> ReferenceLibrary:
    """The random references of one run (deterministic in cfg.reference.seed)."""
    note(f"sampling {size} random references (seed {cfg.reference.seed}) ...")
    return ReferenceLibrary.sample(size, cfg.reference.seed, cfg.sampler_config(), cfg=cfg.reference.builder,
                                   device=device)


def tracking_config(cfg: Go2LocoJumpCfg) -> TrackingConfig:
    """The controller's contact horizon and the tracker's progress rule, from the task config."""
    r = cfg.reference
    return TrackingConfig(r.controller_horizon_steps, r.controller_horizon_spacing, r.touchdown_window,
                          r.contact_threshold,
                          max_torque_delay_steps=max_torque_delay_steps(cfg.domain_rand, cfg.env.physics_dt))


def observation_layout_of(cfg: Go2LocoJumpCfg) -> dict[str, list[tuple[str, int]]]:
    """What `Go2LocoJumpEnv.observation_layout` gives for `cfg`, without building the env: the input layout
    of a run's checkpoint (scripts/extend_liftoff_checkpoint.py). The env's terms are the source; a test
    holds the two equal."""
    n_h = int(cfg.reference.horizon_steps)
    num_actions = residual_map(cfg.control).shape[1]
    policy = [("base_height", 1), ("rpy", 3), ("lin_vel_body", 3), ("ang_vel_body", 3), ("joint_pos", 12),
              ("joint_vel", 12), ("feet_rel_com", 12), ("foot_contact", 4), ("ref_pos_error", 3),
              ("ref_rpy_error", 3), ("ref_vel_error", 3), ("ref_omega_error", 3), ("ref_acc", 3), ("ref_contact", 4),
              ("horizon_states", 15 * n_h), ("horizon_contact", 4 * n_h), ("last_actions", num_actions)]
    critic = [("foot_friction", 1), ("foot_contact_force", 4), ("foot_clearance", 4), ("tracker_lag", 1)]
    return {"policy": policy, "critic": critic}


# The per-step methods `cfg.env.compile_backend` compiles: all of a policy step's tensor math after the
# physics except the masked resets and the episode log, which draw from the env's generator or run Warp's
# forward, and the draws of the measurement noise.
COMPILED_STEP_MATH = ("_update_robot_state", "_update_events", "_check_termination", "_compute_reward",
                      "_tracking_sq_errors", "_step_metrics", "_observation_tensors")


class Go2LocoJumpEnv(VecEnv):
    """`num_envs` Go2 robots tracking random references, with a learned residual on the controller."""

    def __init__(self, cfg: Go2LocoJumpCfg, device: str = "cpu", library: ReferenceLibrary | None = None,
                 seed: int = 0) -> None:
        self.cfg = cfg
        self.num_envs = int(cfg.env.num_envs)
        self._prepare_action_space()
        self.decimation = int(cfg.env.decimation)
        self.dt = self.decimation * cfg.env.physics_dt               # policy step, s
        self.max_episode_length = int(math.ceil(cfg.env.episode_length_s / self.dt))
        self._prepare_rewards()                       # config mistakes fail before the slow set-up
        self._prepare_noise()
        self._prepare_residual_filter()
        self._check_compile_backend()
        ref_cfg = cfg.reference
        if library is None:
            size = ref_cfg.library_size if str(device).startswith("cuda") else ref_cfg.library_size_cpu
            library = build_library(cfg, size, device)
        sim_cfg = SimConfig(num_envs=self.num_envs, device=device, nconmax=cfg.env.nconmax,
                            njmax=cfg.env.njmax, overflow=cfg.env.overflow)
        self.world = TrackedGo2(library, sim_cfg, cfg.controller, tracking_config(cfg))
        self.sim, self.tracker, self.controller = self.world.sim, self.world.tracker, self.world.controller
        self.device = self.world.device
        if abs(self.sim.dt - cfg.env.physics_dt) > 1e-12:
            raise ValueError(f"cfg.env.physics_dt {cfg.env.physics_dt} differs from the model's timestep "
                             f"{self.sim.dt}")
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)

        n, dev = self.num_envs, self.device
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        # Steps since the last reset, for episode statistics: rsl-rl randomises episode_length_buf at the
        # start of learning (to spread the time-outs), so it does not measure the episodes themselves.
        self.episode_steps = torch.zeros(n, dtype=torch.long, device=dev)
        self.reset_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        # raw_actions: before clipping, what the residual penalty sees
        self.actions, self.raw_actions, self.last_actions = self._allocate_action_buffers(self.num_actions)
        self.delta_state, self.delta_feet = self.world.delta_state, self.world.delta_feet  # held in place
        self.domain_rand = DomainRandomizer(cfg.domain_rand, self.world, self.dt, self.generator)
        sampler = cfg.reference.sampler
        difficulty = self.tracker.lib.jump_difficulty(sampler.jump_distance, sampler.jump_height[1],
                                                      sampler.jump_gap[1]).to(dev)
        self.curriculum = ReferenceCurriculum(difficulty, n, cfg.curriculum.levels, cfg.curriculum.start_level,
                                              self.generator)
        self.torque_sq, self.qp_failures = self.world.torque_sq_mean, self.world.qp_failure_rate
        # the library's jump events, (steps [refs, J], planned p_d or v_lo [refs, J, 3]), for the event
        # rewards, and the tracker's pointer before this step (an event is paid in the step that passes it)
        self.landing_events = self.tracker.lib.jump_landings()
        self.lift_off_events = self.tracker.lib.jump_lift_offs()
        self.ptr_before_step = torch.zeros_like(self.tracker.ptr)
        # [N, J] bool: the landings / lift-offs of each env's reference that its tracker passed in the last step
        self.passed_landings = torch.zeros(n, self.landing_events[0].shape[1], dtype=torch.bool, device=dev)
        self.passed_lift_offs = torch.zeros(n, self.lift_off_events[0].shape[1], dtype=torch.bool, device=dev)
        # {"skipped", "held"}: [N] s of reference the tracker skipped ahead / held back in the last step
        # (metrics.reference_time_shift), as the logs and the evaluation name them
        self.reference_time_shift_s = {k: torch.zeros(n, device=dev) for k in ("skipped", "held")}
        # lift-offs passed since the reset: the curriculum promotes only an episode that jumped (or whose
        # reference has no jump), not one that random-started after the last jump and trotted to the end
        self.episode_jumps = torch.zeros(n, dtype=torch.long, device=dev)
        self._has_jumps = (self.lift_off_events[0] >= 0).any(-1)     # [refs]
        self.default_joint_pos = self.sim.stand_qpos[7:19].to(dev)
        self._allocate_episode_sums()
        # worlds reset after a simulation fault since the start (device counters: no host sync per step)
        self.fault_counts = {name: torch.zeros((), dtype=torch.long, device=dev)
                             for name in ("nan_worlds", "overflow_worlds")}
        self._prepare_scales()
        self.extras: dict = {}
        self.stop_requested = False     # set by the trainer's SIGINT handler: the next step raises

        self.reset_idx(torch.arange(n, device=dev))
        self._update_robot_state()
        self.fall_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.tracking_failure_buf = torch.zeros_like(self.fall_buf)
        self.reference_end_buf = torch.zeros_like(self.fall_buf)
        self.nan_buf, self.overflow_buf = torch.zeros_like(self.fall_buf), torch.zeros_like(self.fall_buf)
        self.tracking_sq_errors = self._tracking_sq_errors()
        self.obs_buf = self._build_observations()
        self.episode_log = EpisodeLog(self._episode_terms(), dev)   # sums over the episodes that end
        self._compile_step_math()

    # ------------------------------------------------------------------ set-up
    def _check_compile_backend(self) -> None:
        backend = self.cfg.env.compile_backend
        if backend is not None and backend not in (allowed := torch._dynamo.list_backends(exclude_tags=())):
            raise ValueError(f"cfg.env.compile_backend {backend!r} is not a torch.compile backend; allowed: None, "
                             f"{', '.join(sorted(allowed))}")

    def _compile_step_math(self) -> None:
        """Compile the per-step tensor math with `cfg.env.compile_backend` (off: None). Each piece has
        fixed shapes and no host read or random draw, so it compiles as one graph (fullgraph: a break
        is an error, not a silent slow path); the resets and the generator's draws stay eager."""
        backend = self.cfg.env.compile_backend        # checked at the start of __init__
        if backend is None:
            return
        for name in COMPILED_STEP_MATH:
            setattr(self, name, torch.compile(getattr(self, name), backend=backend, fullgraph=True, dynamic=False))

    def _allocate_action_buffers(self, num_actions: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The clipped, raw and last actions [N, num_actions]: rows of one [3, N, num_actions] block, so that a
        reset zeroes all three with one masked write (shared with noref)."""
        self._action_block = torch.zeros(3, self.num_envs, num_actions, device=self.device)
        return self._action_block.unbind(0)

    def _allocate_episode_sums(self) -> None:
        """`episode_sums` {reward term, "total"}: [N] rows of one [K, N] block (`_episode_sum_block`), so that
        a reset zeroes them with one masked write and the episode log divides them by the duration in one
        op (shared with noref)."""
        names = [*self.reward_scales, "total"]
        self._episode_sum_block = torch.zeros(len(names), self.num_envs, device=self.device)
        self.episode_sums = dict(zip(names, self._episode_sum_block.unbind(0), strict=True))

    def _prepare_rewards(self) -> None:
        """Keep the non-zero terms, scaled by the policy dt so sums do not depend on the control rate."""
        self.reward_scales: dict[str, float] = {}
        for name, scale in fields_of(self.cfg.rewards.scales).items():
            if scale == 0:
                continue
            if not hasattr(self, f"_reward_{name}"):
                raise ValueError(f"cfg.rewards.scales.{name} has no _reward_{name} method")
            self.reward_scales[name] = float(scale) * self.dt

    def _prepare_noise(self) -> None:
        """Uniform noise half-widths per measured quantity (`cfg.noise`); empty when noise is off."""
        noise = self.cfg.noise
        scales = fields_of(noise.scales)
        unknown = set(scales) - set(MeasuredState._fields)
        if unknown:
            raise ValueError(f"cfg.noise.scales.{sorted(unknown)[0]} names no measured quantity; "
                             f"allowed: {', '.join(MeasuredState._fields)}")
        self.noise_half_widths: dict[str, float] = {}
        self.measurement_noise: dict[str, torch.Tensor] = {}   # this step's draw per noisy quantity
        if noise.add_noise:
            self.noise_half_widths = {name: float(scale) * noise.noise_level for name, scale in scales.items()
                                      if scale * noise.noise_level > 0}

    def _prepare_action_space(self) -> None:
        """The policy's outputs and their map to the residual (`cfg.control.action_space`), and the entries
        per unit of the lift-off output, the last one (`cfg.control.delta_liftoff`; 0: none)."""
        control = self.cfg.control
        self.liftoff_scale = liftoff_scale(control, float(self.cfg.env.physics_dt))
        self.residual_map_t = residual_map(control).T.contiguous()   # [num_actions, 24], moved later
        self.num_actions = self.residual_map_t.shape[0]

    def _prepare_residual_filter(self) -> None:
        f = self.cfg.control.residual_filter
        if not 0.0 <= f < 1.0:
            raise ValueError(f"cfg.control.residual_filter must be in [0, 1) (0: no filter), got {f}")
        self.residual_filter = float(f)

    def _prepare_scales(self) -> None:
        r = self.cfg.rewards
        dev = self.device
        self.residual_map_t = self.residual_map_t.to(dev)
        self.residual = torch.zeros(self.num_envs, RESIDUAL_SIZE, device=dev)   # physical units, written in place
        self.tracking_weights = {k: torch.tensor(getattr(r.tracking_weights, k), device=dev)
                                 for k in ("pos", "rpy", "lin_vel", "ang_vel")}
        self.tracking_sigma = {k: float(getattr(r.tracking_sigma, k))
                               for k in ("pos", "pos_sq", "rpy", "lin_vel", "ang_vel", "landing", "lift_off_vel")}

    # ------------------------------------------------------------------ VecEnv
    def get_observations(self) -> TensorDict:
        return self.obs_buf

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Hold the action for `decimation` controller steps, then reward, terminate, reset, observe. Shared
        with go2_locojump_noref, which overrides what an action means (`_set_residual`) and the hooks
        (`_before_physics`, `_update_events`, `_on_episodes_end`) but keeps this order of the steps."""
        if self.stop_requested:
            raise TrainingInterrupted("stop requested")
        clip = self.cfg.control.action_clip
        self.raw_actions.copy_(actions)                      # buffers written in place, never rebound
        torch.clamp(self.raw_actions, -clip, clip, out=self.actions)
        if self.residual_filter > 0.0:                        # a = f a_prev + (1 - f) a_clip
            self.actions.lerp_(self.last_actions, self.residual_filter)
        self._set_residual(self.actions)
        self._before_physics()
        self.world.step(self.decimation, check_overflow=False)   # one graph replay after the first call
        self.episode_length_buf += 1
        self.episode_steps += 1
        self.domain_rand.push(self.episode_length_buf)
        self._update_robot_state()
        self._update_events()
        self._check_termination()
        reward = self._compute_reward()
        self.tracking_sq_errors = self._tracking_sq_errors()   # before resets: play reads them per env
        self.extras = {"time_outs": self.time_out_buf.clone(), "log": self._step_metrics(),
                       "episode_log": self.episode_log}
        self.last_actions.copy_(self.actions)
        # the episodes that end are a mask, never a list of ids: its length would be a host read, which
        # waits for the GPU (the last sync of a policy step); every env takes part in the masked reset
        done = self.reset_buf
        self.episode_log.add(done, self._episode_terms())
        self._on_episodes_end(done)
        self.reset_masked(done)
        self._update_robot_state()
        self.obs_buf = self._build_observations()
        return self.obs_buf, reward, self.reset_buf.clone(), self.extras

    def _before_physics(self) -> None:
        """The tracker's pointer before the physics moves it: an event is paid in the step that passes it."""
        self.ptr_before_step.copy_(self.tracker.ptr)

    def _update_events(self) -> None:
        """Which planned landings and lift-offs the tracker passed in this step (before any reset)."""
        ref, before, now = self.tracker.ref, self.ptr_before_step, self.tracker.ptr
        self.passed_landings.copy_(crossed_events(before, now, self.landing_events[0][ref]))   # in place
        self.passed_lift_offs.copy_(crossed_events(before, now, self.lift_off_events[0][ref]))
        shifts = reference_time_shift(before, now, self.decimation, self.sim.dt)
        for buf, value in zip(self.reference_time_shift_s.values(), shifts, strict=True):
            buf.copy_(value)
        self.episode_jumps += self.passed_lift_offs.sum(-1)

    def _on_episodes_end(self, done: torch.Tensor) -> None:
        """The curriculum's verdict on the episodes of the bool mask `done` [N] that end in this step,
        before their reset."""
        if self.cfg.curriculum.enabled:
            earned = self.reference_end_buf & ((self.episode_jumps > 0) | ~self._has_jumps[self.tracker.ref])
            self.curriculum.update(done, earned, self.fall_buf | self.tracking_failure_buf)

    def reset(self) -> TensorDict:
        """Reset every env (rsl-rl does not call this; scripts may)."""
        self.reset_idx(torch.arange(self.num_envs, device=self.device))
        self._update_robot_state()
        self.obs_buf = self._build_observations()
        return self.obs_buf

    def reset_idx(self, env_ids: torch.Tensor, new_reference: bool = True) -> None:
        """New reference (or the same again), start and randomised dynamics for these envs; their buffers
        start afresh. `reset_masked` on the mask of `env_ids` (the API's form: evaluation, `reset`)."""
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device).reshape(-1)
        if ids.numel() == 0:
            return
        self.reset_masked(mask_of_ids(ids, self.num_envs), new_reference)

    def reset_masked(self, mask: torch.Tensor, new_reference: bool = True) -> None:
        """`reset_idx` of the envs of the bool mask `mask` [num_envs]: fixed-shape tensor ops and masked
        writes only, so no host sync and nothing whose shape depends on the mask (CUDA-graph capturable).
        Every random draw is made for all envs and kept where the mask is set: the generator moves on by
        the same amount at every step, so training draws differ from those of the index resets before."""
        if new_reference and self.cfg.curriculum.enabled:
            torch.where(mask, self.curriculum.draw(), self.tracker.ref, out=self.tracker.ref)
            new_reference = False
        self.world.reset_masked(mask, random_start=self.cfg.reference.random_start, new_reference=new_reference,
                                generator=self.generator, base_velocity_offset=self.domain_rand.start_velocity_offset())
        self.domain_rand.on_reset_masked(mask)
        self._clear_episode_buffers(mask)
        self.episode_jumps.masked_fill_(mask, 0)

    def _clear_episode_buffers(self, mask: torch.Tensor) -> None:
        """Zero the episode counters, actions, residuals and reward sums of the envs of the bool `mask`
        (shared with noref); masked_fill_ with a Python scalar, which copies nothing from the host. The
        actions and the reward sums are blocks (`_allocate_action_buffers`, `_allocate_episode_sums`): one
        write each, whatever the number of reward terms."""
        rows = mask[:, None]
        for buf in (self.episode_length_buf, self.episode_steps, self._episode_sum_block):   # [..., N]
            buf.masked_fill_(mask, 0)
        for buf in (self._action_block, self.delta_state):                                # [..., N, k]
            buf.masked_fill_(rows, 0)
        self.delta_feet.masked_fill_(rows[..., None], 0)
        self.world.liftoff_shift.masked_fill_(mask, 0)

    def assign_references(self, reference_ids: torch.Tensor) -> None:
        """Restart every env on the given library reference [num_envs] (evaluation: env i runs
        reference_ids[i] from its start); later resets draw random references again."""
        ids = torch.as_tensor(reference_ids, dtype=torch.long, device=self.device)
        if ids.shape != (self.num_envs,) or int(ids.min()) < 0 or int(ids.max()) >= self.tracker.lib.num_refs:
            raise ValueError(f"assign_references needs {self.num_envs} ids in [0, {self.tracker.lib.num_refs}), "
                             f"got shape {tuple(ids.shape)}")
        self.tracker.ref.copy_(ids)
        self.reset_idx(torch.arange(self.num_envs, device=self.device), new_reference=False)
        self._update_robot_state()
        self.obs_buf = self._build_observations()

    def training_state(self) -> dict[str, torch.Tensor]:
        """What a checkpoint keeps of the env beside the models, so that a resumed run carries on: the
        curriculum levels (without them every chunk of a chained run climbed again from `start_level`)."""
        return {"curriculum_level": self.curriculum.level.clone()} if self.cfg.curriculum.enabled else {}

    def load_training_state(self, state: dict[str, torch.Tensor]) -> None:
        """Take back `training_state()` from a checkpoint (one from before it existed has none). The
        episodes running now keep their references; each next one is drawn at the loaded level."""
        if self.cfg.curriculum.enabled and "curriculum_level" in state:
            self.curriculum.load_levels(state["curriculum_level"])

    # ------------------------------------------------------------------ residual
    def _set_residual(self, actions: torch.Tensor) -> None:
        """Policy units -> (d pos, d rpy, d vel, d omega) on the reference, d feet on the landing targets,
        and with `delta_liftoff` the lift-off shift in reference entries from the last output (its
        residual column is zero, so the matmul is the same either way)."""
        torch.matmul(actions, self.residual_map_t, out=self.residual)
        shift = liftoff_shift(actions[:, -1], self.liftoff_scale) if self.liftoff_scale > 0 else None
        self.world.set_residual(self.residual[:, :12], self.residual[:, 12:], shift)

    # ------------------------------------------------------------------ state
    def _update_base_state(self) -> None:
        """The trunk's orientation, rpy, world angular velocity, body linear velocity and the COM."""
        sim = self.sim
        self.rot = quat_to_matrix(sim.base_quat)
        self.rpy = matrix_to_rpy(self.rot)
        self.ang_vel_world = (self.rot @ sim.base_ang_vel.unsqueeze(-1)).squeeze(-1)
        self.lin_vel_body = (self.rot.transpose(-1, -2) @ sim.base_lin_vel.unsqueeze(-1)).squeeze(-1)
        self.com_pos, self.com_vel = com_from_base(sim.base_pos, self.rot, self.ang_vel_world,
                                                   sim.base_lin_vel, self.controller.com_offset)

    def _update_robot_state(self) -> None:
        """Quantities shared by observations, rewards and terminations, computed once per step."""
        sim = self.sim
        self._update_base_state()
        current = self.tracker.current()
        self.ref_state, self.ref_contact = current["state"], current["contact"]
        self.foot_contact = sim.foot_contact(self.cfg.reference.contact_threshold)
        ground = self.world.ground_height(sim.base_pos[:, None, :2]).squeeze(-1)
        self.base_height = sim.base_pos[:, 2] - ground

    def _reference_errors(self) -> dict[str, torch.Tensor]:
        """Robot minus reference (COM position and velocity, rpy wrapped, world angular velocity)."""
        s = self.ref_state
        return {"pos": self.com_pos - s[:, POS], "rpy": wrap_angle(self.rpy - s[:, RPY]),
                "lin_vel": self.com_vel - s[:, VEL], "ang_vel": self.ang_vel_world - s[:, OMEGA]}

    # ------------------------------------------------------------------ terminations
    def _check_termination(self) -> None:
        """Falls, finished references and time-outs, plus simulation faults: a world whose state is not
        finite or whose contact/constraint buffers overflowed (contacts were dropped, so what follows is
        not physics) ends its episode and is reset, counted in `fault_counts`; the others go on."""
        fault = self._simulation_faults()
        fall = self._fallen()
        self.fall_buf = fall & ~fault
        self.tracking_failure_buf = self._lost_reference() & ~fall & ~fault
        failed = fall | fault | self.tracking_failure_buf
        self.reference_end_buf = self.tracker.done & ~failed
        time_out = (self.episode_length_buf >= self.max_episode_length) & ~failed
        if self.cfg.termination.reference_end_is_time_out:
            time_out |= self.reference_end_buf
        self.time_out_buf = time_out
        self.reset_buf = failed | self.reference_end_buf | time_out

    def _simulation_faults(self) -> torch.Tensor:
        """[N] bool: worlds whose state is not finite or whose contact buffers overflowed since the last
        step (`nan_buf`, `overflow_buf`); their flags are cleared and they are counted in `fault_counts`."""
        sim = self.sim
        self.nan_buf = ~(torch.isfinite(sim.qpos).all(-1) & torch.isfinite(sim.qvel).all(-1))
        self.overflow_buf = sim.buffer_overflow() & ~self.nan_buf
        fault = self.nan_buf | self.overflow_buf
        sim.clear_overflow(fault)
        self.fault_counts["nan_worlds"] += self.nan_buf.sum()
        self.fault_counts["overflow_worlds"] += self.overflow_buf.sum()
        return fault

    def _fallen(self) -> torch.Tensor:
        """[N] bool: fallen by the config's criteria (locojump.metrics.fallen)."""
        criteria = self.cfg.termination.fall
        touching = self.sim.base_touches_ground() if criteria.base_contact else None
        return fallen(criteria, self.rpy, self.base_height, touching)

    def _lost_reference(self) -> torch.Tensor:
        """[N] bool: the COM or the roll/pitch is beyond the termination limits from the reference."""
        t = self.cfg.termination
        lost = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        if t.max_position_error > 0:
            lost |= (self.com_pos - self.ref_state[:, POS]).norm(dim=-1) > t.max_position_error
        if t.max_tilt_error_deg > 0:
            tilt = wrap_angle(self.rpy[:, :2] - self.ref_state[:, RPY][:, :2]).abs().amax(-1)
            lost |= tilt > math.radians(t.max_tilt_error_deg)
        return lost

    # ------------------------------------------------------------------ rewards
    def _compute_reward(self) -> torch.Tensor:
        self._reward_errors = self._reference_errors()
        reward = torch.zeros(self.num_envs, device=self.device)
        for name, scale in self.reward_scales.items():
            raw = getattr(self, f"_reward_{name}")()
            term = torch.nan_to_num(raw, nan=0.0, posinf=0.0, neginf=0.0) * scale
            reward += term
            self.episode_sums[name] += term
        self.episode_sums["total"] += reward
        return reward

    def _tracking(self, key: str, error: torch.Tensor) -> torch.Tensor:
        return torch.exp(-(self.tracking_weights[key] * error ** 2).sum(-1) / self.tracking_sigma[key])

    def _reward_tracking_pos(self) -> torch.Tensor:
        return self._tracking("pos", self._reward_errors["pos"])

    def _reward_tracking_pos_sq(self) -> torch.Tensor:
        """max(0, 1 - ||p - p_ref||^2 / sigma): linear in the squared COM error whose episode mean is the
        evaluation's position MSE (locojump.metrics.tracking_sq_errors), so each m^2 of it is worth the same
        on every axis and at every error up to sqrt(sigma). exp(-e^2 / sigma) of the summed error pays
        little for x once z is off. Never negative: no reward for ending an episode early."""
        return (1.0 - (self._reward_errors["pos"] ** 2).sum(-1) / self.tracking_sigma["pos_sq"]).clamp(min=0.0)

    def _reward_tracking_rpy(self) -> torch.Tensor:
        return self._tracking("rpy", self._reward_errors["rpy"])

    def _reward_tracking_lin_vel(self) -> torch.Tensor:
        return self._tracking("lin_vel", self._reward_errors["lin_vel"])

    def _reward_tracking_ang_vel(self) -> torch.Tensor:
        return self._tracking("ang_vel", self._reward_errors["ang_vel"])

    def _reward_contact_match(self) -> torch.Tensor:
        return (self.foot_contact == self.ref_contact).float().mean(-1)

    def _reward_alive(self) -> torch.Tensor:
        return torch.ones(self.num_envs, device=self.device)

    def _reward_residual(self) -> torch.Tensor:
        """||a||^2 of the raw output: on the clipped one nothing pulls the policy back from beyond the clip."""
        return (self.raw_actions ** 2).sum(-1)

    def _reward_action_rate(self) -> torch.Tensor:
        return ((self.actions - self.last_actions) ** 2).sum(-1)

    def _reward_torques(self) -> torch.Tensor:
        return self.torque_sq

    def _reward_qp_failure(self) -> torch.Tensor:
        return self.qp_failures

    def _event_errors(self, passed: torch.Tensor, planned: torch.Tensor, actual: torch.Tensor) -> torch.Tensor:
        """[N, J] squared errors of `actual` [N, 3] from the `planned` values [refs, J, 3] of the reference
        events `passed` in this step; +inf where none was passed, so that exp(-error / sigma) is 0 there."""
        sq_error = ((actual[:, None] - planned[self.tracker.ref]) ** 2).sum(-1)
        return torch.where(passed, sq_error, torch.inf)

    def _reward_landing(self) -> torch.Tensor:
        """At each planned touchdown the tracker passes: how close the COM is to the planned landing p_d
        (the errors the controller alone leaves are 5-24 cm; tracking terms average them away)."""
        sq = self._event_errors(self.passed_landings, self.landing_events[1], self.com_pos)
        return torch.exp(-sq / self.tracking_sigma["landing"]).sum(-1)

    def _reward_lift_off_vel(self) -> torch.Tensor:
        """At each planned lift-off the tracker passes: how close the COM velocity is to the planned v_lo,
        which fixes the flight (ballistic from there on, nothing can correct it in the air)."""
        sq = self._event_errors(self.passed_lift_offs, self.lift_off_events[1], self.com_vel)
        return torch.exp(-sq / self.tracking_sigma["lift_off_vel"]).sum(-1)

    def _reward_completion(self) -> torch.Tensor:
        """The reference tracked to its end (without a fall or a lost reference)."""
        return self.reference_end_buf.float()

    def _reward_termination(self) -> torch.Tensor:
        """Falls and lost references (not time-outs, finished references or simulation faults)."""
        return (self.fall_buf | self.tracking_failure_buf).float()

    # ------------------------------------------------------------------ observations
    def _exact_state(self) -> MeasuredState:
        sim = self.sim
        return MeasuredState(self.com_pos, self.rpy, self.com_vel, sim.base_ang_vel, sim.joint_pos, sim.joint_vel,
                             sim.foot_pos)

    def _draw_measurement_noise(self) -> None:
        """This step's measurement noise (`cfg.noise`), one uniform draw per noisy quantity, into buffers
        kept from step to step. Drawn eagerly, before the observation math, so that the env's generator
        stays outside a compiled graph (`cfg.env.compile_backend`)."""
        if not self.noise_half_widths:
            return
        for name, x in self._exact_state()._asdict().items():
            half_width = self.noise_half_widths.get(name, 0.0)
            if half_width > 0:
                if name not in self.measurement_noise:
                    self.measurement_noise[name] = torch.empty_like(x)
                self.domain_rand.uniform_(self.measurement_noise[name], -half_width, half_width)

    def _measured_state(self) -> MeasuredState:
        """The robot's state with this step's measurement noise (`_draw_measurement_noise`)."""
        exact = self._exact_state()
        if not self.noise_half_widths:
            return exact
        noisy = {name: x + self.measurement_noise[name] if name in self.measurement_noise else x
                 for name, x in exact._asdict().items()}
        # the feet are measured relative to the measured COM: they inherit its noise
        noisy["foot_pos"] = noisy["foot_pos"] + (noisy["com_pos"] - self.com_pos)[:, None]
        return MeasuredState(**noisy)

    def _proprioception(self, m: MeasuredState) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The robot's own measured terms (body frame, feet relative to the COM, contacts) that every task
        observes, and the measured orientation matrix they were rotated with."""
        rot = rpy_to_matrix(m.rpy) if m.rpy is not self.rpy else self.rot   # the measured orientation
        rot_t = rot.transpose(-1, -2)
        feet = (rot_t.unsqueeze(1) @ (m.foot_pos - m.com_pos[:, None]).unsqueeze(-1)).squeeze(-1)
        return {
            "lin_vel_body": (rot_t @ m.lin_vel.unsqueeze(-1)).squeeze(-1),
            "ang_vel_body": m.ang_vel,
            "joint_pos": m.joint_pos - self.default_joint_pos,
            "joint_vel": m.joint_vel,
            "feet_rel_com": feet.reshape(self.num_envs, 12),
            "foot_contact": self.foot_contact.float(),
        }, rot

    def _measured_base_height(self, m: MeasuredState) -> torch.Tensor:
        """[N, 1] base height over the ground with the measured COM's height noise."""
        return (self.base_height + (m.com_pos[:, 2] - self.com_pos[:, 2])).unsqueeze(-1)

    def _policy_terms(self, measured: MeasuredState | None = None) -> dict[str, torch.Tensor]:
        """Named pieces of the policy observation, in order (see `observation_layout`), all computed
        from one measured state."""
        m = measured if measured is not None else self._measured_state()
        n = self.num_envs
        proprio, rot = self._proprioception(m)
        ang_vel_world = (rot @ m.ang_vel.unsqueeze(-1)).squeeze(-1)
        ref = self.ref_state
        h_states, h_contact = self._observation_horizon()
        h_rel = torch.cat([h_states[..., POS] - m.com_pos[:, None], h_states[..., VEL], h_states[..., ACC],
                           wrap_angle(h_states[..., RPY] - m.rpy[:, None]), h_states[..., OMEGA]], dim=-1)
        return {
            "base_height": self._measured_base_height(m),
            "rpy": m.rpy,
            **proprio,
            "ref_pos_error": ref[:, POS] - m.com_pos,
            "ref_rpy_error": wrap_angle(ref[:, RPY] - m.rpy),
            "ref_vel_error": ref[:, VEL] - m.lin_vel,
            "ref_omega_error": ref[:, OMEGA] - ang_vel_world,
            "ref_acc": ref[:, ACC],
            "ref_contact": self.ref_contact.float(),
            "horizon_states": h_rel.reshape(n, -1),
            "horizon_contact": h_contact.float().reshape(n, -1),
            "last_actions": self.last_actions,
        }

    def _critic_terms(self) -> dict[str, torch.Tensor]:
        """Privileged terms the robot cannot measure: friction, contact forces, ground under the feet."""
        sim = self.sim
        feet = sim.foot_pos
        ground = self.world.ground_height(feet[..., :2])
        return {
            "foot_friction": self.domain_rand.friction.unsqueeze(-1),
            "foot_contact_force": sim.foot_contact_force / (self.sim.mass * GRAVITY),
            "foot_clearance": feet[..., 2] - ground,
            "tracker_lag": self.tracker.lag.float().unsqueeze(-1) * self.sim.dt,
        }

    def _observation_horizon(self) -> tuple[torch.Tensor, torch.Tensor]:
        """n_h reference states and contacts, `horizon_spacing` steps apart, held at the reference's end."""
        ref_cfg = self.cfg.reference
        return self.tracker.horizon(ref_cfg.horizon_steps, ref_cfg.horizon_spacing)

    def _build_observations(self) -> TensorDict:
        self._draw_measurement_noise()
        policy, critic = self._observation_tensors()
        return TensorDict({"policy": policy, "critic": critic}, batch_size=[self.num_envs], device=self.device)

    def _observation_tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The policy and critic observations, clipped, from this step's state and measurement noise."""
        clip = self.cfg.normalization.clip_observations
        policy = torch.cat(list(self._policy_terms().values()), dim=-1)
        critic = torch.cat(list(self._critic_terms().values()), dim=-1)
        return (torch.clamp(torch.nan_to_num(policy, nan=0.0), -clip, clip),
                torch.clamp(torch.nan_to_num(critic, nan=0.0), -clip, clip))

    def observation_layout(self) -> dict[str, list[tuple[str, int]]]:
        """(term, size) per observation group, in the order they are concatenated."""
        return {"policy": [(k, v.shape[-1]) for k, v in self._policy_terms(self._exact_state()).items()],
                "critic": [(k, v.shape[-1]) for k, v in self._critic_terms().items()]}

    # ------------------------------------------------------------------ logging
    def _tracking_sq_errors(self) -> dict[str, torch.Tensor]:
        """Squared errors [N] against the reference itself (not the refined target), as evaluation reports."""
        ref = self.ref_state
        return tracking_sq_errors(self.com_pos, self.com_vel, self.rpy, ref[:, POS], ref[:, VEL], ref[:, RPY])

    def _common_step_metrics(self) -> dict[str, torch.Tensor]:
        """Mean over envs of this step's tracking errors (m, m/s, rad), residual size and QP failures: what
        every task logs at every step."""
        out = {f"Metrics/{k}_error": v.sqrt().mean() for k, v in self.tracking_sq_errors.items()}
        out["Metrics/residual_norm"] = self.actions.norm(dim=-1).mean()
        out["Metrics/qp_failure_rate"] = self.qp_failures.mean()
        # how often the stance QP's warm start is taken: it needs no interior point iteration where it is
        out["Metrics/qp_interior_point_iterations"] = self.world.qp_iterations_mean.mean()
        # the fraction of the step's time the tracker skipped ahead of the plan or held back (early and
        # late touchdowns), mean over envs
        out.update({f"Metrics/reference_{k}_fraction": shift.mean() / self.dt
                    for k, shift in self.reference_time_shift_s.items()})
        out.update({f"Health/{name}": count.float() for name, count in self.fault_counts.items()})
        return out

    def _step_metrics(self) -> dict[str, torch.Tensor]:
        """The common step metrics and the curriculum's mean level over the envs (a property of the
        population, not of the episodes that end: logged at every step, its mean over the iteration's)."""
        out = self._common_step_metrics()
        if self.cfg.curriculum.enabled:
            out["Curriculum/mean_level"] = self.curriculum.level.float().mean()
        return out

    def _episode_common_terms(self) -> dict[str, EpisodeTerm]:
        """Per env, what every task logs of an episode that ends now (`EpisodeLog`: means over the ended
        episodes): per-term reward rates (episode sum / duration, per s), falls, simulation faults and the
        episode length."""
        duration = self.episode_steps.float().clamp(min=1) * self.dt
        rates = (self._episode_sum_block / duration).unbind(0)     # one division for every reward term
        out: dict[str, EpisodeTerm] = {f"Episode_Reward/{name}": (rate, None)
                                       for name, rate in zip(self.episode_sums, rates, strict=True)}
        out["Episode_Termination/fall"] = (self.fall_buf.float(), None)
        out["Episode_Termination/sim_fault"] = ((self.nan_buf | self.overflow_buf).float(), None)
        out["Episode/length_s"] = (duration, None)
        return out

    def _episode_terms(self) -> dict[str, EpisodeTerm]:
        """The common episode terms and this task's termination causes."""
        out = self._episode_common_terms()
        out["Episode_Termination/tracking_failure"] = (self.tracking_failure_buf.float(), None)
        out["Episode_Termination/reference_end"] = (self.reference_end_buf.float(), None)
        out["Episode_Termination/time_out"] = ((self.time_out_buf & ~self.reference_end_buf).float(), None)
        return out
