"""The model-based controller: reference (+ residual) -> stance QP forces and swing legs -> torques.

One call per physics step (500 Hz). The policy's residuals are held between its steps (100 Hz):
  * `delta_state` [B,12] = (d pos, d rpy, d vel, d omega) added to the current reference state;
  * `delta_feet` [B,4,3] added to the swing legs' landing targets (world frame).
Pieces, each usable alone: gait (contact schedule from the reference), centroidal QP (stance
forces), swing legs (Raibert + IK + joint PD), kinematics (tau = -J^T f), limits (torque-speed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import torch

from locojump.assets.go2_description import go2_description
from locojump.controllers.centroidal_qp import (
    CentroidalQPController,
    CentroidalQPParams,
    PDGains,
    StanceProblem,
    TorqueRows,
    desired_acceleration,
    torque_map_from_blocks,
)
from locojump.controllers.gait import LegSchedule, ReferenceContactSchedule
from locojump.controllers.kinematics import Go2LegKinematics, joint_torques_from_forces
from locojump.controllers.limits import available_torque, torque_speed_limits
from locojump.controllers.rotations import quat_to_matrix
from locojump.controllers.stance_qp_kernel import FusedStanceQP
from locojump.controllers.stance_qp_lanes import LanesStanceQP
from locojump.controllers.stance_qp_tiled import TiledStanceQP
from locojump.controllers.swing import SwingLegConfig, SwingLegController, raibert_foothold
from locojump.env_masks import mask_of_ids
from locojump.reference.srb import PlanningModel, planning_model_from_go2


class RobotState(NamedTuple):
    """Measured state, world frame unless said otherwise."""

    base_pos: torch.Tensor        # [B,3]
    base_quat: torch.Tensor       # [B,4] wxyz
    base_lin_vel: torch.Tensor    # [B,3] world
    base_ang_vel: torch.Tensor    # [B,3] base frame (MuJoCo free joint)
    joint_pos: torch.Tensor       # [B,12]
    joint_vel: torch.Tensor       # [B,12]
    # Joint torques that hold the leg links themselves (MuJoCo's qfrc_bias joint rows). -J^T f only
    # carries a force at the foot; without this the heavy Go2 legs (8.8 of 16 kg) make it rise.
    bias_torque: torch.Tensor | None = None
    # Measured foot contact [B,4]. A leg the schedule puts in stance before it touches the ground
    # gets no QP force (it would only push the air and kick the body up when it lands); it keeps
    # reaching down for the ground instead.
    foot_contact: torch.Tensor | None = None

    @classmethod
    def from_sim(cls, sim, contact_threshold: float = 1.0) -> RobotState:
        return cls(sim.base_pos, sim.base_quat, sim.base_lin_vel, sim.base_ang_vel, sim.joint_pos, sim.joint_vel,
                   sim.joint_bias_torque, sim.foot_contact(contact_threshold))


class ReferenceCommand(NamedTuple):
    """The reference at this instant (COM, world frame) and its contact schedule ahead."""

    pos: torch.Tensor             # [B,3]
    vel: torch.Tensor             # [B,3]
    acc: torch.Tensor             # [B,3] kinematic COM acceleration (no gravity)
    rpy: torch.Tensor             # [B,3]
    omega: torch.Tensor           # [B,3] world
    contact_horizon: torch.Tensor  # [B,H,4] bool, first entry = now
    horizon_dt: float             # spacing of contact_horizon, s


class ControllerOutput(NamedTuple):
    torque: torch.Tensor          # [B,12] after all limits
    forces: torch.Tensor          # [B,4,3] ground reaction forces the QP asked for
    qp_status: torch.Tensor       # [B] QPStatus
    desired_acc: torch.Tensor     # [B,6]
    schedule: LegSchedule
    foot_target: torch.Tensor     # [B,4,3] swing landing targets (world)
    com_pos: torch.Tensor         # [B,3] estimated from the base pose (SRB COM)
    com_vel: torch.Tensor         # [B,3]


@dataclass
class ControllerConfig:
    """Gains and limits; defaults are CAJun's where it has one (see ../shared/NOTES.md)."""

    # CAJun: Kp_pos 0, Kd_vel 10, lin acc in [-30, 30] x [-30, 30] x [-10, 30]. CAJun re-plans from the
    # measured state; LocoJump tracks an absolute reference, so position is fed back on every axis. The
    # Go2's heavy legs and the landings need a stiff vertical and a higher z ceiling to catch the body
    # after a touchdown, and x/y gains of 40 stop the post-landing slide and the sideways drift that a
    # zero lateral gain leaves (single pronk position MSE 0.0018 -> 0.0011 m^2). Stiffer (50, kd 14) was
    # better still for one pronk but lost the double jump of trot_jump_transitions.
    kp_pos: tuple[float, float, float] = (40.0, 40.0, 150.0)
    kd_vel: tuple[float, float, float] = (12.0, 12.0, 25.0)
    kp_rot: tuple[float, float, float] = (50.0, 50.0, 50.0)
    kd_rot: tuple[float, float, float] = (10.0, 10.0, 10.0)
    lin_acc_min: tuple[float, float, float] = (-30.0, -30.0, -10.0)
    lin_acc_max: tuple[float, float, float] = (30.0, 30.0, 40.0)
    ang_acc_max: float = 20.0
    mu: float = 0.6
    f_min: float = 10.0
    f_max: float | None = None        # None: f_max_scale x the planning model's torque-derived per-leg limit
    # That limit is the force a leg holds at the standing pose; the joint-torque rows of the QP bind the
    # real one in every pose. A higher cap (1.35) landed the single pronk a little better but let the
    # diagonal that leaves the ground last push harder at take-off, which rolls the body in flight
    # (trot_jump_transitions fell after its first landing), so the cap stays at the planning limit.
    f_max_scale: float = 1.0
    # SRB acceleration error weights (x, y, z, roll, pitch, yaw). Roll 100 and pitch 30 (were 10, 10):
    # in a jump's four-foot stance the pair that landed last pushes less, and with roll at 10 the QP let
    # the parkour gap jump's body roll 20 deg before lift-off (it landed on one side); single pronk
    # position MSE 0.00122 -> 0.00103 m^2 with them.
    qp_weights: tuple[float, ...] = (1.0, 1.0, 10.0, 100.0, 30.0, 1.0)
    qp_reg: float = 1e-4
    qp_torque_limits: bool = True     # joint torque-speed limits as QP rows (not only f_max)
    # Warp backend: each env's stance QP first tries the previous step's active set (stance_qp_kernel,
    # "warm start"): the same optimum, without the interior point when the set is still right, as it is at
    # most 500 Hz steps. The torch composition (the test oracle) always solves cold.
    qp_warm_start: bool = True
    # Warp backend with qp_warm_start: True makes a controller step two launches, a warm pass over all envs
    # that defers each env whose QP needs the interior point (no warm set that fits, or a rejected try), then
    # a cold pass over the deferred envs alone, so that a GPU warp of warm envs does not wait for one cold
    # solve. The same answers bit for bit (tests/test_warp_controller.py). Off: it costs more than it saves
    # (benchmarks/RESULTS.md). On an H200 at 4096 envs (e55410c, zero actions) the warm pass alone cost as
    # much as the one launch and the cold pass added 1.1 ms; at 16384 envs with random actions (a169aec) the
    # controller took 30.3 against 24.6 ms per policy step: the cold pass over ~5 % of the envs alone lasts
    # longer than the single launch's median (4.2 ms).
    qp_deferred_cold_solves: bool = False
    # Warp backend with qp_warm_start: where a touchdown or lift-off changed the stance legs, try the previous
    # active set on the legs still down (stance_qp_kernel.warm_set_on_legs) instead of solving cold. The answer
    # is still a verified KKT point (the polish's acceptance test), so the optimum to rounding; what it changes
    # is how many solves of a step run the interior point. Off: on an H200 at 16384 envs with random actions
    # (a169aec) the controller took 24.0 against 24.6 ms per policy step, within the run-to-run spread
    # (benchmarks/RESULTS.md): on the CPU it turns 4.6 % cold solves into 0.2 % but rejects 2.9 % more tries.
    qp_warm_across_leg_switches: bool = False
    # Warp backend: at the start of each policy step, order the kernel's threads so that the 32 envs of a GPU
    # warp are alike (by the schedule's contact pattern, then by the last step's QP iterations), since a warp
    # runs the union of its threads' branches one after another. Each env computes the same either way (bit
    # for bit, tests/test_warp_controller.py). Off: on an H100 at f34d92b, 16384 random QPs grouped by their
    # own contact pattern and iterations ran 2.1x faster (`benchmarks/stance_qp.py --grouped`), but in the
    # loop the last step's iterations do not predict this step's cold solves, and the controller kernel took
    # as long at 16384 envs and 15 % longer at 4096 (`profile_env_step.py --group-threads`, RESULTS.md).
    qp_group_threads: bool = False
    qp_max_iter: int = 20           # torch interior point: 11-13 iterations on these problems
    # "lanes": the stance QP as a Warp kernel of its own, four lanes of a GPU warp per env, one per leg,
    # coupled by warp shuffles through the 6-D wrench (stance_qp_lanes.py; its CPU build is the same kernel
    # with one lane that owns the four legs), between two passes of the controller kernel. On an H100
    # (3c5f9f7, benchmarks/RESULTS.md) 16 384 random cold QPs take 0.74 ms against 5.5 ms for "fused", and
    # the loop runs 947k against 634k policy steps/s at 16 384 envs; on the CPU a 16-env controller step
    # takes 0.24 ms ("fused": 0.17 ms at 0639e14). The same optimum (the same algorithm; only the Newton
    # systems are solved through the wrench), warm-started like it; needs qp_reg > 0.
    # "fused": one thread per env (stance_qp_kernel.py), the QP inside the controller kernel.
    # "tiled": one block of 32 threads per env (stance_qp_tiled.py: the rows over the lanes, the Newton system
    # factored by the block; no warm start); slower than both on a GPU (H200, f7d094f: 9.3 ms against 4.9 ms
    # for "fused" at 16 384 random cold QPs) and 3x slower on the CPU.
    # "torch": the batched torch solver (qp_solver.solve_qp), the general solver the kernels are tested
    # against; it launches ~17,000 small ops per solve and made the loop launch-bound.
    qp_solver: str = "lanes"
    # "warp": the whole step (reference lookup, schedule, PD law, fused QP, swing legs, limits) is one Warp
    # kernel, one thread per env (warp_controller.py), on the CPU and CUDA alike. "torch": this module's
    # composition of the torch kernels, the readable reference the Warp kernel is tested against step by
    # step; on a GPU its ~600 small ops per step are launch-bound even inside a CUDA graph.
    backend: str = "warp"
    # CAJun's swing PD (kp 30, kd 1) was tuned for Go1's lighter legs; the Go2's lag behind the curve.
    swing: SwingLegConfig = field(default_factory=lambda: SwingLegConfig(kp=60.0, kd=2.0, clearance=0.07))
    flight_clearance: float = 0.03    # swing apex during a pronk flight (all four legs in the air), m
    raibert_stance_max: float = 0.24  # s, the trot's stance (period 0.4 x duty 0.6)
    reach_down: float = 0.03          # how far below its target a late (scheduled, not touching) foot reaches, m
    torque_speed_limit: bool = True
    # s before a scheduled lift-off within which a foot that loses contact is taken out of the QP (None: never)
    early_lift_off_window: float | None = 0.06


def check_controller_config(cfg: ControllerConfig) -> None:
    """ValueError for a backend or QP solver name that no controller has (both controllers check it)."""
    if cfg.backend not in ("warp", "torch"):
        raise ValueError(f"ControllerConfig.backend must be 'warp' or 'torch', got {cfg.backend!r}")
    if cfg.qp_solver not in ("fused", "tiled", "lanes", "torch"):
        raise ValueError(f"ControllerConfig.qp_solver must be 'fused', 'tiled', 'lanes' or 'torch', "
                         f"got {cfg.qp_solver!r}")
    if cfg.qp_deferred_cold_solves and cfg.qp_solver != "fused":
        raise ValueError(f"ControllerConfig.qp_deferred_cold_solves needs qp_solver 'fused' (the controller kernel's "
                         f"own QP), got qp_solver {cfg.qp_solver!r}")


def stance_force_max(cfg: ControllerConfig, planning: PlanningModel) -> float | tuple[float, ...]:
    """The QP's per-leg f_max: the config's, or f_max_scale x the planning model's torque-derived limit."""
    return cfg.f_max_scale * planning.f_max if cfg.f_max is None else cfg.f_max


def com_from_base(base_pos: torch.Tensor, base_rot: torch.Tensor, ang_vel_world: torch.Tensor,
                  lin_vel: torch.Tensor, com_offset: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """SRB COM position and velocity from the base pose: the COM sits at a fixed base-frame offset."""
    lever = base_rot @ com_offset
    return base_pos + lever, lin_vel + torch.linalg.cross(ang_vel_world, lever)


class LocoJumpController:
    """Composes gait, centroidal QP, swing legs and limits for `num_envs` robots."""

    def __init__(self, num_envs: int, cfg: ControllerConfig | None = None, device: str = "cpu",
                 dtype: torch.dtype = torch.float32, control_dt: float = 0.002):
        self.cfg = cfg = cfg or ControllerConfig()
        self.num_envs, self.device, self.dtype, self.control_dt = num_envs, torch.device(device), dtype, control_dt
        desc = go2_description()
        planning = planning_model_from_go2(mu=cfg.mu)
        as_t = lambda a: torch.as_tensor(np.asarray(a), dtype=dtype, device=self.device)  # noqa: E731
        self.kinematics = Go2LegKinematics(desc, device=device, dtype=dtype)
        self.com_offset = as_t(desc.com_offset_stand)
        self.torque_max = as_t(desc.torque_limits)
        self.speed_max = as_t(desc.velocity_limits)
        check_controller_config(cfg)
        self.qp = CentroidalQPController(
            # gains and bounds as tensors made here, once: compute() must not copy host data (CUDA graphs)
            params=CentroidalQPParams(mass=desc.mass, mu=cfg.mu, f_min=cfg.f_min,
                                      f_max=as_t(stance_force_max(cfg, planning)), weights=as_t(cfg.qp_weights),
                                      reg=cfg.qp_reg),
            inertia_body=as_t(desc.com_inertia_stand),
            gains=PDGains(kp_pos=as_t(cfg.kp_pos), kd_vel=as_t(cfg.kd_vel), kp_rot=as_t(cfg.kp_rot),
                          kd_rot=as_t(cfg.kd_rot), lin_acc_min=as_t(cfg.lin_acc_min),
                          lin_acc_max=as_t(cfg.lin_acc_max), ang_acc_max=cfg.ang_acc_max),
            solver_options={"max_iter": cfg.qp_max_iter})
        # Built at the first compute(): with the Warp backend (the default) this composition is only the
        # oracle, and loading the QP module here would add a kernel compile to every start-up.
        self._stance_qp: FusedStanceQP | TiledStanceQP | LanesStanceQP | None = None
        self._last_qp_call: Callable[[], object] | None = None
        self.swing = SwingLegController(num_envs, cfg.swing, desc, device=device, dtype=dtype)
        self.schedule = ReferenceContactSchedule(num_envs, device=device, dtype=dtype)
        self.last_forces = torch.zeros(num_envs, 4, 3, dtype=dtype, device=self.device)
        self.landed = torch.ones(num_envs, 4, dtype=torch.bool, device=self.device)

    def reset(self, env_ids: torch.Tensor | None = None, foot_pos_world: torch.Tensor | None = None) -> None:
        """Start these envs (all by default) afresh, their feet [n,4,3] (world) as lift-off points:
        `reset_masked` on the mask of `env_ids`."""
        if env_ids is None:
            self.reset_masked(torch.ones(self.num_envs, dtype=torch.bool, device=self.device), foot_pos_world)
            return
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device).reshape(-1)
        feet = None
        if foot_pos_world is not None:        # row i belongs to env ids[i]; the other rows are not read
            feet = foot_pos_world.new_zeros(self.num_envs, 4, 3).index_copy_(0, ids, foot_pos_world)
        self.reset_masked(mask_of_ids(ids, self.num_envs), feet)

    def reset_masked(self, mask: torch.Tensor, foot_pos_world: torch.Tensor | None = None) -> None:
        """`reset` of the envs of the bool `mask` [B], with their feet in the rows of `foot_pos_world`
        [B,4,3]: masked writes only, no host sync."""
        self.schedule.reset_masked(mask)
        self.last_forces.masked_fill_(mask[:, None, None], 0.0)
        self.landed.masked_fill_(mask[:, None], True)
        if foot_pos_world is not None:
            self.swing.reset_masked(foot_pos_world, mask)

    def _torque_rows(self, jacobian: torch.Tensor, rot: torch.Tensor,
                     robot: RobotState) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """tau_leg = M_leg f_leg with M_leg = -J_leg^T R^T ([B,4,3,3]), and the envelope left after the
        bias torque ([B,12] lower, upper)."""
        per_leg = -jacobian.transpose(-1, -2) @ rot.transpose(-1, -2).unsqueeze(1)
        lower, upper = available_torque(robot.joint_vel, self.torque_max, self.speed_max)
        if robot.bias_torque is not None:
            lower, upper = lower - robot.bias_torque, upper - robot.bias_torque
        return per_leg, lower, upper

    def _stance_forces(self, foot_rel: torch.Tensor, stance: torch.Tensor, com_pos: torch.Tensor,
                       com_vel: torch.Tensor, rot: torch.Tensor, ang_vel_world: torch.Tensor,
                       ref_pos: torch.Tensor, ref_vel: torch.Tensor, ref_acc: torch.Tensor, ref_rpy: torch.Tensor,
                       ref_omega: torch.Tensor,
                       torque_rows: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None,
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """PD law, then the stance QP with the configured solver: (forces [B,4,3], status [B], acc [B,6])."""
        qp = self.qp
        acc = desired_acceleration(com_pos, com_vel, rot, ang_vel_world, ref_pos, ref_vel, ref_acc, ref_rpy, ref_omega,
                                   gains=qp.gains)
        inertia = qp.inertia_world(rot)
        if self.cfg.qp_solver == "torch":
            rows = None
            if torque_rows is not None:
                blocks, lower, upper = torque_rows
                rows = TorqueRows(torque_map_from_blocks(blocks), lower, upper)
            sol = qp.solve(StanceProblem(foot_rel, stance, acc, inertia, ang_vel_world, rows), x0=self.last_forces)
            return sol.forces, sol.status, acc
        blocks, lower, upper = torque_rows if torque_rows is not None else (None, None, None)
        solve = self.stance_qp.solve
        self._last_qp_call = lambda: solve(foot_rel, stance, acc, inertia, blocks, lower, upper)
        forces, status = solve(foot_rel, stance, acc, inertia, blocks, lower, upper)
        return forces, status, acc

    @property
    def stance_qp(self) -> FusedStanceQP | TiledStanceQP | LanesStanceQP:
        """The fused (or tiled, or lanes, by ``qp_solver``) stance QP of this controller's constants (built on
        first use)."""
        if self._stance_qp is None:
            p = self.qp.params
            solver = {"tiled": TiledStanceQP, "lanes": LanesStanceQP}.get(self.cfg.qp_solver, FusedStanceQP)
            self._stance_qp = solver(self.num_envs, device=self.device, mass=p.mass, mu=p.mu, f_min=p.f_min,
                                     f_max=p.f_max, weights=p.weights, reg=p.reg, gravity=p.gravity)
        return self._stance_qp

    def last_qp_call(self) -> Callable[[], object] | None:
        """The last fused stance-QP solve as a call with its inputs bound (for benchmarks); None before
        the first step or with the torch solver."""
        return self._last_qp_call

    def _predicted_landing_xy(self, shoulders: torch.Tensor, ref_vel: torch.Tensor,
                              swing_schedule: LegSchedule) -> torch.Tensor:
        """[B,4,2] where each swing foot will land: Raibert's target from the hip at touchdown (moved on
        at the reference velocity), with the swing controller's clamp and clip, so the ground height is
        read where the foot really goes. An unclipped look-ahead read the top of a step the foot fell
        short of, and the late front foot of a step-up jump then hovered at the step's height."""
        swing_cfg = self.cfg.swing
        remaining = (1.0 - swing_schedule.swing_progress) * swing_schedule.swing_duration
        hip_at_touchdown = shoulders + ref_vel.unsqueeze(-2) * remaining.unsqueeze(-1)
        landing = raibert_foothold(hip_at_touchdown, ref_vel, ref_vel, swing_schedule.stance_duration, 0.0,
                                   k_v=0.0, clip_x=swing_cfg.landing_clip_x, clip_y=swing_cfg.landing_clip_y)
        return landing[..., :2]

    def compute(self, robot: RobotState, ref: ReferenceCommand, delta_state: torch.Tensor | None = None,
                delta_feet: torch.Tensor | None = None,
                ground_height: Callable[[torch.Tensor], torch.Tensor] | None = None) -> ControllerOutput:
        """Joint torques for one physics step. `ground_height(xy [B,4,2]) -> [B,4]` lands swing feet
        on the terrain; without it they land at their lift-off height."""
        cfg = self.cfg
        rot = quat_to_matrix(robot.base_quat)
        ang_vel_world = (rot @ robot.base_ang_vel.unsqueeze(-1)).squeeze(-1)
        com_pos, com_vel = com_from_base(robot.base_pos, rot, ang_vel_world, robot.base_lin_vel, self.com_offset)

        ref_pos, ref_rpy, ref_vel, ref_omega = ref.pos, ref.rpy, ref.vel, ref.omega
        if delta_state is not None:
            d = delta_state
            ref_pos, ref_rpy = ref_pos + d[:, 0:3], ref_rpy + d[:, 3:6]
            ref_vel, ref_omega = ref_vel + d[:, 6:9], ref_omega + d[:, 9:12]

        schedule = self.schedule.update(ref.contact_horizon, ref.horizon_dt, self.control_dt)
        stance = schedule.contact
        late = torch.zeros_like(stance)
        if robot.foot_contact is not None:
            # A foot counts as landed once it has touched in this stance phase; a bounce later in the
            # phase does not turn it back into a swing leg.
            self.landed.copy_(stance & (self.landed | robot.foot_contact))  # in place: graph-safe state
            late = stance & ~self.landed
            stance = stance & self.landed

        qp_stance = stance
        if robot.foot_contact is not None and cfg.early_lift_off_window is not None:
            # A foot that loses contact just before its scheduled lift-off has lifted off early: at the end
            # of a push-off a leg that started far behind reaches its knee limit first. Its force is gone,
            # so the QP must share the wrench among the others; asking it for force would leave that leg's
            # moment missing (the roll that tipped the Go2 after trot -> jump). Elsewhere in the stance a
            # loss of contact is a bounce or a slip, and the leg keeps its share.
            remaining = schedule.stance_duration - self.schedule.time_in_state
            lifted = stance & ~robot.foot_contact & (remaining < cfg.early_lift_off_window)
            qp_stance = stance & ~lifted

        # Stance legs: the centroidal QP on the measured foot positions.
        foot_world = self.kinematics.foot_position_in_world(robot.base_pos, rot, robot.joint_pos)
        jacobian = self.kinematics.jacobian(robot.joint_pos)
        torque_rows = None
        if cfg.qp_torque_limits:
            torque_rows = self._torque_rows(jacobian, rot, robot)
        forces, status, desired_acc = self._stance_forces(
            foot_world - com_pos.unsqueeze(-2), qp_stance, com_pos, com_vel, rot, ang_vel_world,
            ref_pos, ref_vel, ref.acc, ref_rpy, ref_omega, torque_rows)
        self.last_forces.copy_(forces)
        tau_stance = joint_torques_from_forces(jacobian, forces, rot)

        # Swing legs: Raibert target (+ residual) on the terrain, smooth curve, IK, joint PD.
        in_flight = (~stance).all(dim=-1)
        clearance = torch.where(in_flight, cfg.flight_clearance, cfg.swing.clearance).to(self.dtype)
        # Late legs finish their swing (progress 1) and reach below the target until they touch.
        # The Raibert step uses at most `raibert_stance_max`: a diagonal stance that runs on into a jump
        # or a stand would otherwise put the feet so far ahead that the COM sits off the diagonal's
        # support line for the whole two-legged part, which rolls the body over.
        swing_schedule = schedule._replace(
            contact=stance, swing_progress=torch.where(late, torch.ones_like(schedule.swing_progress),
                                                       schedule.swing_progress),
            stance_duration=schedule.stance_duration.clamp(max=cfg.raibert_stance_max))
        shoulders = self.kinematics.shoulder_position_in_world(robot.base_pos, rot)
        ground = None
        if ground_height is not None:
            ground = ground_height(self._predicted_landing_xy(shoulders, ref_vel, swing_schedule))
        offset = torch.zeros(self.num_envs, 4, 3, dtype=self.dtype, device=self.device)
        offset[..., 2] = -cfg.reach_down * late
        if delta_feet is not None:
            offset = offset + delta_feet
        swing_cmd = self.swing.compute(
            robot.base_pos, rot, robot.base_lin_vel, ang_vel_world, robot.joint_pos, robot.joint_vel,
            swing_schedule, ref_vel, ref_omega, ground_height=ground, clearance=clearance, target_offset=offset,
            foot_pos_world=foot_world, shoulder_pos_world=shoulders, path_ground_height=ground_height)

        torque = torch.where(stance.repeat_interleave(3, dim=-1), tau_stance, swing_cmd.torque)
        if robot.bias_torque is not None:
            torque = torque + robot.bias_torque
        if cfg.torque_speed_limit:
            torque = torque_speed_limits(torque, robot.joint_vel, self.torque_max, self.speed_max)
        torque = torch.maximum(torch.minimum(torque, self.torque_max), -self.torque_max)
        return ControllerOutput(torque, forces, status, desired_acc, schedule, swing_cmd.foot_target,
                                com_pos, com_vel)
