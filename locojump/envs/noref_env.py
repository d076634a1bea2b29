"""`go2_locojump_noref`: PPO picks the model-based controller's targets itself, without a reference.

Report section II.E, "training without reference". Per policy step (100 Hz) the action sets, around
nominal values, the COM velocity (heading-frame x, y; world z), the angular velocity, the COM height, the
roll and pitch, and an offset for each foot's landing point; the controller (500 Hz) tracks them under a
phase-clock gait that switches gait only after a whole cycle (locojump/envs/commanded_world.py). A zero
action is the nominal command: the commanded velocity at standing height, level, on Raibert's footholds.

Commands are drawn per episode (locojump/envs/noref_commands.py): a gait pattern, a forward velocity and
a jump height. The rewards track them as CAJun's do: horizontal velocity and yaw rate every step, the
standing height in stand and trot cycles, the apex of every pronk cycle against the jump height, and the
feet's contacts against the schedule (a jump's flight only matches with the feet off the ground).

The randomisation (`DomainRandomizer`), the sensor noise, the reward loop and the observation assembly
are go2_locojump's (shared or inherited), and so is the step, through its hooks (`_update_events` here
follows the gait cycles). The set-up, resets and terminations are this class's own: the parent's are
built around its reference library (tracker, curriculum, lost-reference terminations).
A command episode that runs to its end is counted as completed, as a finished reference is
(`reference_end_buf`), so `play` reports the same metrics for both tasks.
"""

from __future__ import annotations

import math

import torch

from locojump.assets.go2_description import GRAVITY
from locojump.controllers.gait_sequence import GAIT_NAMES, PRONK, STAND, GaitSequencer
from locojump.envs.commanded_world import CommandedGo2
from locojump.envs.domain_rand import DomainRandomizer, max_torque_delay_steps
from locojump.envs.episode_log import EpisodeLog, EpisodeTerm
from locojump.envs.go2_locojump_config import fields_of
from locojump.envs.go2_noref_config import Go2NoRefCfg
from locojump.envs.locojump_env import Go2LocoJumpEnv, MeasuredState
from locojump.envs.noref_commands import CommandSampler
from locojump.envs.sim import SimConfig
from locojump.envs.tracking import TrackingConfig
from locojump.errors import LocoJumpError
from locojump.reference.library import POS, STATE_DIM, VEL
from locojump.reference.srb import planning_model_from_go2

# (name, size) of the action, in order: heading-frame x, y and world z velocity; world angular velocity;
# COM height; roll and pitch; landing offsets of FL, FR, RL, RR (heading frame)
ACTION_LAYOUT = (("lin_vel", 3), ("ang_vel", 3), ("height", 1), ("roll_pitch", 2), ("feet", 12))
NUM_ACTIONS = sum(size for _, size in ACTION_LAYOUT)


def heading_to_world(xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Rotate heading-frame x, y (the last axis' first two entries, [..., >=2]) about z by yaw [B]."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    while c.dim() < xy.dim() - 1:
        c, s = c.unsqueeze(-1), s.unsqueeze(-1)
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y, *xy[..., 2:].unbind(-1)], dim=-1)


class Go2NoRefEnv(Go2LocoJumpEnv):
    """`num_envs` Go2s following per-episode commands; the policy sets the controller's targets."""

    def __init__(self, cfg: Go2NoRefCfg, device: str = "cpu", seed: int = 0) -> None:
        # go2_locojump's lift-off offset shifts a reference's contact flags; here the schedule is the gait
        # clock's and the policy sets no residual on a reference, so there is nothing for it to move
        delta_liftoff = getattr(cfg.control, "delta_liftoff", 0.0)
        if delta_liftoff != 0.0:
            raise ValueError(f"cfg.control.delta_liftoff {delta_liftoff} does not apply to go2_locojump_noref (its "
                             "schedule is the gait clock's, with no reference to shift); allowed: 0")
        self.cfg = cfg
        self.num_envs = n = int(cfg.env.num_envs)
        self.num_actions = NUM_ACTIONS
        self.decimation = int(cfg.env.decimation)
        self.dt = self.decimation * cfg.env.physics_dt
        self.reference_time_shift_s: dict[str, torch.Tensor] = {}   # no reference: no tracker to skip or hold
        self.max_episode_length = int(math.ceil(cfg.env.episode_length_s / self.dt))
        self._prepare_rewards()                       # config mistakes fail before the slow set-up
        self._prepare_noise()
        self._prepare_residual_filter()
        self._check_compile_backend()
        planning = planning_model_from_go2(mu=cfg.controller.mu)
        self.stand_height = float(planning.stance_height)            # COM above the ground, standing
        g = cfg.gait
        self.gaits = GaitSequencer(tuple(tuple(p) for p in cfg.commands.patterns), g.trot, g.pronk_stance_time,
                                   n, device)
        self.commands = CommandSampler(cfg.commands, self.stand_height, float(planning.z_max), GRAVITY, n, device)
        sim_cfg = SimConfig(num_envs=n, device=device, nconmax=cfg.env.nconmax, njmax=cfg.env.njmax,
                            overflow=cfg.env.overflow)
        tracking = TrackingConfig(g.horizon_steps, g.horizon_spacing, contact_threshold=g.contact_threshold,
                                  max_torque_delay_steps=max_torque_delay_steps(cfg.domain_rand, cfg.env.physics_dt))
        self.world = CommandedGo2(self.gaits, sim_cfg, cfg.env.physics_dt, cfg.controller, tracking)
        self.sim, self.tracker, self.controller = self.world.sim, self.world.tracker, self.world.controller
        self.device = dev = self.world.device
        if abs(self.sim.dt - cfg.env.physics_dt) > 1e-12:
            raise ValueError(f"cfg.env.physics_dt {cfg.env.physics_dt} differs from the model's timestep "
                             f"{self.sim.dt}")
        self.generator = torch.Generator(device=dev)
        self.generator.manual_seed(seed)

        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.episode_steps = torch.zeros(n, dtype=torch.long, device=dev)  # not randomised by rsl-rl
        self.reset_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.actions, self.raw_actions, self.last_actions = self._allocate_action_buffers(NUM_ACTIONS)
        self.delta_state, self.delta_feet = self.world.delta_state, self.world.delta_feet
        self.domain_rand = DomainRandomizer(cfg.domain_rand, self.world, self.dt, self.generator)
        self.torque_sq, self.qp_failures = self.world.torque_sq_mean, self.world.qp_failure_rate
        self.default_joint_pos = self.sim.stand_qpos[7:19].to(dev)
        self._allocate_episode_sums()
        self.fault_counts = {name: torch.zeros((), dtype=torch.long, device=dev)
                             for name in ("nan_worlds", "overflow_worlds")}
        # the highest COM of the running cycle, and the cycle count and gait at the last policy step: a
        # pronk cycle that ended in between is paid on its apex
        self.cycle_apex = torch.zeros(n, device=dev)
        self.seen_cycles = torch.zeros(n, dtype=torch.long, device=dev)
        self.seen_gait = torch.zeros(n, dtype=torch.long, device=dev)
        self.jump_apex_error = torch.zeros(n, device=dev)
        self.jump_ended = torch.zeros(n, dtype=torch.bool, device=dev)
        self.jump_count = torch.zeros(n, dtype=torch.long, device=dev)        # this episode's jumps
        self.jump_error_sum = torch.zeros(n, device=dev)                       # and their |apex error|, m
        self._prepare_scales()
        self.extras: dict = {}
        self.stop_requested = False

        self.fall_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.tracking_failure_buf = torch.zeros_like(self.fall_buf)   # no reference to lose: always False
        self.reference_end_buf = torch.zeros_like(self.fall_buf)      # an episode run to its end
        self.nan_buf, self.overflow_buf = torch.zeros_like(self.fall_buf), torch.zeros_like(self.fall_buf)
        self.reset_idx(torch.arange(n, device=dev))
        self._update_robot_state()
        self.tracking_sq_errors = self._tracking_sq_errors()
        self.obs_buf = self._build_observations()
        self.episode_log = EpisodeLog(self._episode_terms(), dev)   # sums over the episodes that end
        self._compile_step_math()

    def _prepare_scales(self) -> None:
        c = self.cfg.control
        per_part = {"lin_vel": list(c.lin_vel), "ang_vel": [c.ang_vel] * 3, "height": [c.height],
                    "roll_pitch": [c.roll_pitch] * 2, "feet": [c.feet] * 12}
        self.action_scale = torch.tensor([s for name, _ in ACTION_LAYOUT for s in per_part[name]], device=self.device)
        self.sigma = {k: float(v) for k, v in fields_of(self.cfg.rewards.sigma).items()}

    # ------------------------------------------------------------------ VecEnv: the parent's step, with these hooks
    def _before_physics(self) -> None:
        """Nothing to note: the cycles are compared with the last policy step's (`seen_cycles`)."""

    def _on_episodes_end(self, done: torch.Tensor) -> None:
        """No curriculum: commands are drawn afresh at each reset."""

    def training_state(self) -> dict[str, torch.Tensor]:
        """No curriculum, so nothing of the env to resume."""
        return {}

    def load_training_state(self, state: dict[str, torch.Tensor]) -> None:
        """No curriculum, so nothing of the env to resume."""

    def reset_masked(self, mask: torch.Tensor, new_reference: bool = True) -> None:
        """New commands and a fresh start for the envs of the bool `mask` [num_envs] (`new_reference`:
        False keeps their commands); masked writes only, no host sync (`reset_idx` is the index form)."""
        if new_reference:
            self.commands.sample(mask, self.generator)
        self._restart(mask)

    def assign_commands(self, pattern: torch.Tensor, velocity: torch.Tensor, jump_height: torch.Tensor) -> None:
        """Restart every env on the given commands ([num_envs] each: pattern index, forward velocity m/s,
        jump height m); later resets draw random commands again."""
        c = self.commands
        pattern = torch.as_tensor(pattern, dtype=torch.long, device=self.device)
        velocity = torch.as_tensor(velocity, dtype=torch.float32, device=self.device)
        jump_height = torch.as_tensor(jump_height, dtype=torch.float32, device=self.device)
        shape = (self.num_envs,)
        if pattern.shape != shape or int(pattern.min()) < 0 or int(pattern.max()) >= len(c.patterns):
            raise ValueError(f"assign_commands needs {self.num_envs} pattern indices in [0, {len(c.patterns)}), "
                             f"got {pattern.tolist()}")
        if velocity.shape != shape or jump_height.shape != shape or not bool((jump_height > c.reach).all()):
            raise ValueError(f"assign_commands needs {self.num_envs} velocities and {self.num_envs} jump heights "
                             f"above the legs' reach {c.reach:.3f} m, got {velocity.tolist()}, {jump_height.tolist()}")
        c.pattern.copy_(pattern)
        c.velocity.copy_(velocity * c.moves[pattern])
        c.jump_height.copy_(jump_height)
        self.reset_idx(torch.arange(self.num_envs, device=self.device), new_reference=False)
        self._update_robot_state()
        self.obs_buf = self._build_observations()

    def _restart(self, mask: torch.Tensor) -> None:
        """A standing start at the commanded velocity (0 for a first stand cycle) for the envs of the bool
        `mask`; their buffers start afresh. Masked writes of fixed shape: no host sync."""
        self.gaits.reset_masked(mask, self.commands.pattern, self.commands.pronk_flight_time())
        start = torch.zeros(self.num_envs, STATE_DIM, device=self.device)
        start[:, POS.start + 2].fill_(self.stand_height)      # fill_: `= float` makes a host tensor
        moving = self.gaits.gait != STAND
        start[:, VEL.start] = self.commands.velocity * moving
        self.world.reset_masked(mask, generator=self.generator,
                                base_velocity_offset=self.domain_rand.start_velocity_offset(), start_state=start)
        self.domain_rand.on_reset_masked(mask)
        self._clear_episode_buffers(mask)
        self.cycle_apex.masked_fill_(mask, float(self.stand_height))
        for buf in (self.jump_count, self.jump_error_sum, self.seen_cycles):
            buf.masked_fill_(mask, 0)
        torch.where(mask, self.gaits.gait, self.seen_gait, out=self.seen_gait)

    def assign_references(self, reference_ids: torch.Tensor) -> None:
        """The parent's evaluation hook has nothing to act on here."""
        raise LocoJumpError("go2_locojump_noref has no references to assign; use assign_commands")

    # ------------------------------------------------------------------ targets
    def velocity_command(self) -> torch.Tensor:
        """[B] commanded forward velocity now, m/s (0 in a stand cycle)."""
        return self.commands.velocity * (self.gaits.gait != STAND)

    def _set_residual(self, actions: torch.Tensor) -> None:
        """Policy units -> the controller's targets around the nominal command, from the measured pose."""
        a = actions * self.action_scale
        yaw = self.rpy[:, 2]
        lin = a[:, 0:3] + torch.nn.functional.pad(self.velocity_command().unsqueeze(-1), (0, 2))
        vel = heading_to_world(lin, yaw)
        pos = torch.cat([self.com_pos[:, :2], (self.stand_height + a[:, 6]).unsqueeze(-1)], dim=-1)
        rpy = torch.cat([a[:, 7:9], yaw.unsqueeze(-1)], dim=-1)
        feet = heading_to_world(a[:, 9:21].reshape(-1, 4, 3), yaw)
        self.world.set_targets(pos, vel, rpy, a[:, 3:6], feet)

    # ------------------------------------------------------------------ state
    def _update_robot_state(self) -> None:
        """The parent's robot quantities; the ground is flat at 0 and the schedule is the gait clock's."""
        sim = self.sim
        self._update_base_state()
        self.schedule = self.gaits.clock.schedule()
        self.foot_contact = sim.foot_contact(self.cfg.gait.contact_threshold)
        self.base_height = sim.base_pos[:, 2]
        self.lin_vel_heading = heading_to_world(self.com_vel, -self.rpy[:, 2])

    def _update_events(self) -> None:
        """Track each cycle's apex; where a pronk cycle ended since the last policy step, its apex error."""
        ended = self.gaits.clock.cycles != self.seen_cycles
        self.jump_ended = ended & (self.seen_gait == PRONK)
        target = self.stand_height + self.commands.jump_height
        self.jump_apex_error = torch.where(self.jump_ended, self.cycle_apex - target, torch.zeros_like(target))
        z = self.com_pos[:, 2]
        self.cycle_apex = torch.where(ended, z, torch.maximum(self.cycle_apex, z))
        self.jump_count += self.jump_ended.long()
        self.jump_error_sum += self.jump_apex_error.abs()
        self.seen_cycles.copy_(self.gaits.clock.cycles)
        self.seen_gait.copy_(self.gaits.gait)

    def _check_termination(self) -> None:
        """Falls and time-outs, and simulation faults as the parent handles them (a world that went
        non-finite or dropped contacts is reset and counted in `fault_counts`)."""
        fault = self._simulation_faults()
        self.fall_buf = self._fallen() & ~fault
        self.time_out_buf = (self.episode_length_buf >= self.max_episode_length) & ~self.fall_buf & ~fault
        self.reference_end_buf = self.time_out_buf & (self.episode_steps >= self.max_episode_length)
        self.reset_buf = self.fall_buf | fault | self.time_out_buf

    # ------------------------------------------------------------------ rewards
    def _reference_errors(self) -> dict[str, torch.Tensor]:
        """Errors against the commands: heading-frame velocity [B,2], yaw rate [B], standing height [B]."""
        command = torch.stack([self.velocity_command(), torch.zeros_like(self.com_vel[:, 0])], dim=-1)
        return {"lin_vel": self.lin_vel_heading[:, :2] - command, "yaw_rate": self.ang_vel_world[:, 2],
                "height": self.com_pos[:, 2] - self.stand_height}

    def _reward_tracking_lin_vel(self) -> torch.Tensor:
        return torch.exp(-(self._reward_errors["lin_vel"] ** 2).sum(-1) / self.sigma["lin_vel"])

    def _reward_tracking_yaw_rate(self) -> torch.Tensor:
        return torch.exp(-self._reward_errors["yaw_rate"] ** 2 / self.sigma["yaw_rate"])

    def _reward_height(self) -> torch.Tensor:
        level = self.gaits.gait != PRONK
        return torch.exp(-self._reward_errors["height"] ** 2 / self.sigma["height"]) * level

    def _reward_jump_apex(self) -> torch.Tensor:
        """Paid once per pronk cycle (divided by dt: the scale is per jump)."""
        paid = torch.exp(-self.jump_apex_error ** 2 / self.sigma["jump_apex"]) * self.jump_ended
        return paid / self.dt

    def _reward_contact_match(self) -> torch.Tensor:
        return (self.foot_contact == self.schedule.contact).float().mean(-1)

    def _reward_orientation(self) -> torch.Tensor:
        return (self.rpy[:, :2] ** 2).sum(-1)

    # ------------------------------------------------------------------ observations
    def _policy_terms(self, measured: MeasuredState | None = None) -> dict[str, torch.Tensor]:
        """Named pieces of the policy observation, in order, from one measured (noisy) state."""
        m = measured if measured is not None else self._measured_state()
        proprio, _ = self._proprioception(m)
        clock = self.gaits.clock
        angle = 2 * math.pi * clock.phase
        one_hot = torch.eye(len(GAIT_NAMES), device=self.device)
        return {
            "base_height": self._measured_base_height(m),
            "roll_pitch": m.rpy[:, :2],
            **proprio,
            "velocity_command": self.velocity_command().unsqueeze(-1),
            "jump_height_command": self.commands.jump_height.unsqueeze(-1),
            "gait": one_hot[self.gaits.gait],
            "next_gait": one_hot[self.gaits.next_gait],
            "phase": torch.stack([torch.sin(angle), torch.cos(angle)], dim=-1),
            "time_to_cycle_end": clock.time_to_cycle_end().unsqueeze(-1),
            "scheduled_contact": self.schedule.contact.float(),
            "swing_progress": self.schedule.swing_progress,
            "last_actions": self.last_actions,
        }

    def _critic_terms(self) -> dict[str, torch.Tensor]:
        """Privileged terms: friction, contact forces, foot heights, the payload and the running apex."""
        sim = self.sim
        return {
            "foot_friction": self.domain_rand.friction.unsqueeze(-1),
            "foot_contact_force": sim.foot_contact_force / (self.sim.mass * GRAVITY),
            "foot_clearance": sim.foot_pos[..., 2],
            "payload_mass": self.domain_rand.payload_mass.unsqueeze(-1),
            "cycle_apex": (self.cycle_apex - self.stand_height).unsqueeze(-1),
        }

    # ------------------------------------------------------------------ logging
    def _tracking_sq_errors(self) -> dict[str, torch.Tensor]:
        """Squared errors [N] against the commands, as play reports them: horizontal velocity, yaw rate, and
        the height in stand and trot cycles (0 in pronk cycles)."""
        e = self._reference_errors()
        level = self.gaits.gait != PRONK
        return {"velocity": (e["lin_vel"] ** 2).sum(-1), "yaw_rate": e["yaw_rate"] ** 2,
                "height": e["height"] ** 2 * level}

    def _step_metrics(self) -> dict[str, torch.Tensor]:
        """The common step metrics (no curriculum here)."""
        return self._common_step_metrics()

    def _episode_terms(self) -> dict[str, EpisodeTerm]:
        """Per-term reward rates and termination causes, plus the jumps: their number per episode and
        their |apex error| as a mean over the jumps of the ended episodes (a ratio of sums, weighted by
        each episode's jump count; not logged while no ended episode jumped)."""
        out = self._episode_common_terms()
        out["Episode_Termination/completed"] = (self.reference_end_buf.float(), None)
        out["Episode/jumps"] = (self.jump_count.float(), None)
        out["Episode/jump_apex_error"] = (self.jump_error_sum, self.jump_count.float())
        return out
