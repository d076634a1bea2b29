"""Config of the `go2_locojump_noref` task (report section II.E, "without reference"), legged_gym style.

The ablation of `go2_locojump`: the same robot, controller, PPO, randomisation and sensor noise, but no SRB
reference. The policy picks the controller's targets itself (COM velocity, height, roll/pitch, angular
velocity, foot landing offsets), a phase clock schedules the contacts and switches gait only after a whole
cycle, and the rewards track per-episode commands (forward velocity, jump height), as CAJun's do.

Every number of the task is here as plain nested classes (BaseConfig: written with a run as env_cfg.yaml,
read back by play). The randomisation, noise and normalisation sections are go2_locojump's, subclassed so
that the two tasks differ only in what the ablation changes; their values are saved with the run all the
same.
"""

from __future__ import annotations

from locojump.controllers.gait import GaitParameters
from locojump.controllers.locojump_controller import ControllerConfig
from locojump.envs.go2_locojump_config import BaseConfig, Go2LocoJumpCfg, Go2LocoJumpPPOCfg
from locojump.metrics import FallCriteria
from locojump.reference.pronk import PronkParams
from locojump.reference.trot import TrotParams

_TROT = TrotParams()


class Go2NoRefCfg(BaseConfig):
    """Environment: sim + model-based controller on commanded targets + phase-clock gait, no reference."""

    class env:
        num_envs = 4096              # GPU default
        num_envs_cpu = 8             # CPU default
        num_envs_play = 64
        episode_length_s = 10.0      # one command per episode, so the episode is the command's length
        decimation = 5               # physics (= controller) steps per policy step: 500 Hz / 100 Hz
        physics_dt = 0.002           # must equal the model's (checked)
        nconmax: int | None = None   # MuJoCo Warp buffers; None: sized from the model
        njmax: int | None = None
        overflow = "warn"
        compile_backend: str | None = None   # as Go2LocoJumpCfg.env.compile_backend

    class commands:
        """Drawn per episode (locojump/envs/noref_commands.py)."""

        # Gait patterns, each repeated cycle after cycle: the scheduler switches gait only at a cycle's end
        patterns = (("stand",), ("trot",), ("pronk",), ("trot", "pronk"))
        pattern_weights = (0.1, 0.4, 0.25, 0.25)
        forward_velocity = (0.0, 1.2)    # m/s in the heading frame; go2_locojump's trot speeds; 0 in stand cycles
        # COM apex above its standing height, m; above the legs' reach of 5.5 cm (lift-off height), so
        # 0.10-0.18 gives 0.19-0.32 s of flight (the reference pronk's is 0.3 s)
        jump_height = (0.10, 0.18)

    class gait:
        # The trot go2_locojump's references use (period 0.4 s, duty 0.6), which the controller is tuned
        # on (ControllerConfig.raibert_stance_max), not CAJun's 2 Hz / 0.5: duty 0.6 has both pairs down
        # briefly at every change of pair. Diagonal pairs FL+RR and FR+RL half a cycle apart.
        trot = GaitParameters("trot", frequency=1.0 / _TROT.period, duty=_TROT.duty, offsets=(0.0, 0.5, 0.5, 0.0))
        pronk_stance_time = PronkParams().stance_time   # s, eq. (4)'s t_LO; the flight comes from the jump height
        # The controller's contact horizon (as go2_locojump's: 50 x 5 steps = 0.5 s ahead) and touch threshold
        horizon_steps = 50
        horizon_spacing = 5
        contact_threshold = 5.0      # N

    controller = ControllerConfig()

    class control:
        """A policy output of 1 moves a target this far from its nominal value (the command, standing
        height, level body, no rotation, Raibert's footholds)."""

        lin_vel = (0.5, 0.5, 1.5)    # m/s, heading-frame x, y and world z (z: 1.5 m/s is a jump's lift-off speed)
        ang_vel = 1.0                # rad/s, world roll, pitch and yaw rate
        height = 0.05                # m of COM height
        roll_pitch = 0.2             # rad
        feet = 0.05                  # m per foot and axis (heading frame), as go2_locojump's delta_feet
        action_clip = 1.0            # raw outputs clipped to +-action_clip before scaling
        residual_filter = 0.0        # low-pass on the applied action, as go2_locojump's (0: off)

    class rewards:
        """Each term is `_reward_<name>` in locojump/envs/noref_env.py, times its scale and the policy dt."""

        class scales:
            tracking_lin_vel = 1.5   # exp(-|v_xy - v_cmd|^2 / sigma), heading frame
            tracking_yaw_rate = 0.5  # exp(-w_z^2 / sigma): hold the heading
            height = 0.5             # exp(-(z - z_stand)^2 / sigma) in stand and trot cycles
            # at the end of every pronk cycle, exp(-(apex - apex_cmd)^2 / sigma), paid once per jump (the
            # term is divided by the policy dt, so its scale is per jump, not per second)
            jump_apex = 1.0
            contact_match = 0.5      # fraction of feet whose contact agrees with the gait's schedule
            orientation = -2.0       # roll^2 + pitch^2 (rad^2)
            alive = 0.2
            residual = -0.02         # ||a||^2 of the raw action: targets away from their nominal values
            action_rate = -0.05      # ||a - a_prev||^2
            torques = -1e-6          # as go2_locojump's: it must not oppose a take-off
            qp_failure = -1.0
            termination = -200.0     # falls (not time-outs)

        class sigma:                 # an error of sqrt(sigma) gives exp(-1)
            lin_vel = 0.25           # (m/s)^2
            yaw_rate = 0.25          # (rad/s)^2
            height = 0.0025          # m^2 (5 cm)
            jump_apex = 0.0025       # m^2 (5 cm)

    class termination:
        fall = FallCriteria()        # the same falls as go2_locojump's (tilt, base height, trunk contact)

    class domain_rand(Go2LocoJumpCfg.domain_rand):
        pass

    class normalization(Go2LocoJumpCfg.normalization):
        pass

    class noise(Go2LocoJumpCfg.noise):
        pass

    def for_evaluation(self) -> None:
        """Measure the policy, not its training: no observation noise, randomisation or pushes."""
        self.noise.add_noise = False
        dr = self.domain_rand
        dr.randomize_friction = dr.randomize_payload = dr.randomize_motor_strength = dr.push_robots = False
        dr.start_lin_vel = dr.start_ang_vel = 0.0
        self.env.compile_backend = None   # as Go2LocoJumpCfg.for_evaluation


class Go2NoRefPPOCfg(Go2LocoJumpPPOCfg):
    """go2_locojump's PPO (CAJun's numbers), its own log folder and more exploration: a zero action only
    stands and trots, so a jump has to be found."""

    class runner(Go2LocoJumpPPOCfg.runner):
        experiment_name = "go2_locojump_noref"

    class policy(Go2LocoJumpPPOCfg.policy):
        init_std = 0.3               # in units of the control scales (0.45 m/s of vertical velocity target)

    class algorithm(Go2LocoJumpPPOCfg.algorithm):
        # Unlike the residual task, which starts at a working controller, this one must find its jumps:
        # it keeps an entropy bonus
        entropy_coef = 0.005
