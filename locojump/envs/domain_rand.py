"""Domain randomisation of the go2_locojump env (`cfg.domain_rand`): what the policy must be robust to.

Per env, drawn at each reset: foot-ground friction, a trunk payload (mass and COM shift), the motor
strength per joint, an actuator delay and the start velocity; during the episode, base pushes. The
values are written into the simulator's per-world model fields, TrackedGo2's delay line and the state
in place, so the captured physics loop sees them; the model-based controller keeps planning with the
nominal robot, as it would on hardware.
"""

from __future__ import annotations

import math

import torch

from locojump.env_masks import mask_of_ids
from locojump.envs.tracking import TrackedGo2


def max_torque_delay_steps(cfg, physics_dt: float) -> int:
    """Physics steps of the longest actuator delay `cfg` (a `domain_rand` section) may draw: the length of
    the delay line TrackedGo2 needs (TrackingConfig.max_torque_delay_steps)."""
    lo, hi = cfg.torque_delay_ms
    if not 0 <= lo <= hi:
        raise ValueError(f"cfg.domain_rand.torque_delay_ms must be 0 <= lo <= hi ms, got {(lo, hi)}")
    return math.ceil(hi * 1e-3 / physics_dt - 1e-9) if cfg.randomize_torque_delay else 0


class DomainRandomizer:
    def __init__(self, cfg, world: TrackedGo2, policy_dt: float, generator: torch.Generator) -> None:
        """`cfg`: the task config's `domain_rand` section; `policy_dt`: s per policy step (push timing)."""
        if cfg.push_interval_s <= 0:
            raise ValueError(f"cfg.domain_rand.push_interval_s must be > 0 s, got {cfg.push_interval_s}")
        sim = world.sim
        self.cfg, self.world, self.sim, self.generator = cfg, world, sim, generator
        n, dev = sim.num_envs, sim.qpos.device
        self.device = dev
        trunk = float(sim.mjm.body_mass[sim.base_body_id])
        if cfg.randomize_payload and cfg.payload_mass_range[0] <= -trunk:
            raise ValueError(f"cfg.domain_rand.payload_mass_range must stay above -{trunk:.3g} kg (the trunk's "
                             f"mass), got {tuple(cfg.payload_mass_range)}")
        model_friction = float(sim.geom_friction[0, sim.foot_geom_ids[0], 0])
        self.friction = torch.full((n,), model_friction, device=dev)
        self.payload_mass = torch.zeros(n, device=dev)               # kg on the trunk
        self.payload_com = torch.zeros(n, 3, device=dev)             # m, trunk frame
        self.motor_strength = torch.ones(n, sim.ctrl.shape[1], device=dev)
        self.push_interval = max(1, int(round(cfg.push_interval_s / policy_dt)))   # policy steps

    def uniform(self, shape: tuple[int, ...], lo: float, hi: float) -> torch.Tensor:
        return self.uniform_(torch.empty(shape, device=self.device), lo, hi)

    def uniform_(self, out: torch.Tensor, lo: float, hi: float) -> torch.Tensor:
        """`out` filled in place with uniform draws in [lo, hi) from the env's generator."""
        torch.rand(out.shape, generator=self.generator, device=self.device, out=out)
        return out.mul_(hi - lo).add_(lo)

    def start_velocity_offset(self) -> torch.Tensor | None:
        """[N, 6] drawn for every env, added to the base velocity of the envs a reset starts (world linear,
        body angular), or None."""
        c, n = self.cfg, self.sim.num_envs
        if c.start_lin_vel <= 0 and c.start_ang_vel <= 0:
            return None
        return torch.cat([self.uniform((n, 3), -c.start_lin_vel, c.start_lin_vel),
                          self.uniform((n, 3), -c.start_ang_vel, c.start_ang_vel)], dim=-1)

    def on_reset(self, env_ids: torch.Tensor) -> None:
        """Friction, payload and motor strength of these envs drawn afresh (`on_reset_masked`)."""
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device)
        self.on_reset_masked(mask_of_ids(ids, self.sim.num_envs))

    def _redraw(self, buf: torch.Tensor, mask: torch.Tensor, lo: float, hi: float) -> None:
        """`buf` [N, ...] drawn afresh, uniform in [lo, hi), in the rows of `mask`; the draw is made for
        every row (the generator moves on alike whichever envs reset)."""
        draw = self.uniform(tuple(buf.shape), lo, hi)
        torch.where(mask.view(-1, *([1] * (buf.dim() - 1))), draw, buf, out=buf)

    def on_reset_masked(self, mask: torch.Tensor) -> None:
        """`on_reset` of the envs of the bool `mask` [N]: every draw made for all envs and kept where the
        mask is set, written in place; no host sync."""
        c = self.cfg
        if c.randomize_friction:
            # MuJoCo takes the larger of two geoms' friction: feet and ground get the same value
            self._redraw(self.friction, mask, *c.friction_range)
            self.sim.set_foot_friction(self.friction)
            self.sim.set_ground_friction(self.friction)
        if c.randomize_payload:
            self._redraw(self.payload_mass, mask, *c.payload_mass_range)
            self._redraw(self.payload_com, mask, -c.payload_com_range, c.payload_com_range)
            self.sim.set_base_payload(self.payload_mass, self.payload_com, check=False)   # range checked above
        if c.randomize_motor_strength:
            self._redraw(self.motor_strength, mask, *c.motor_strength_range)
            self.sim.set_motor_strength(self.motor_strength)
        if c.randomize_torque_delay:
            # whole physics steps: the delay line runs at the 500 Hz of the controller
            lo, hi = (ms * 1e-3 / self.sim.dt for ms in c.torque_delay_ms)
            steps = torch.floor(self.uniform((self.sim.num_envs,), lo, hi) + 0.5).long()
            self.world.set_torque_delay_masked(mask, steps.clamp(0, self.world.tracking.max_torque_delay_steps))

    def push(self, episode_steps: torch.Tensor) -> None:
        """Every `push_interval` policy steps of its episode, an env's base gets a random horizontal kick
        (one masked update of all envs: no host sync)."""
        c = self.cfg
        if not c.push_robots:
            return
        due = (episode_steps % self.push_interval == 0) & (episode_steps > 0)
        kick = self.uniform((episode_steps.numel(), 2), -c.max_push_vel_xy, c.max_push_vel_xy)
        self.sim.qvel[:, 0:2] += kick * due[:, None]
